"""Display names of parts from a ``parts.json`` beside the model (only the names).

A model's parts are named by their node (or group, or file) names, which are usually ids such
as ``body_shell``. An author's ``parts.json`` (``{"model", "parts": [{"id", "name", "node",
...}], ...}``, see assets/toy_car/parts.json) gives the names a user should read ("Body
shell"). Only ``model`` (which file it describes) and each entry's ``id``/``node``/``name``
are read: units, colours and steps are other code's business.

The file is untrusted: the read is bounded, and anything wrong with it (too large, not JSON,
wrong shapes, ids the model does not have) only costs the names, said in a note; it never
stops a model from loading.
"""

from __future__ import annotations

import json
import unicodedata
from dataclasses import dataclass
from pathlib import Path

PARTS_JSON = "parts.json"
MAX_PARTS_JSON_BYTES = 4 * 1024 * 1024
# A manifest allows 200 characters per part name; names longer than a line help nobody.
MAX_NAME_CHARS = 120
MAX_ENTRIES = 10_000


class PartsJsonError(ValueError):
    """A parts.json that gives no names, with a one-line reason."""


@dataclass(frozen=True)
class NameEntry:
    """One part's display name, keyed by the part id and/or the node name it gives."""

    name: str
    id: str | None = None
    node: str | None = None


@dataclass(frozen=True)
class PartsNames:
    model: str | None  # the file the parts.json says it describes, if it says
    entries: tuple[NameEntry, ...]
    skipped: int  # entries without a usable name or key


def clean_name(raw: object) -> str | None:
    """A display name fit to show on one line: control and format characters become spaces,
    runs of white space one space, trimmed, at most :data:`MAX_NAME_CHARS` characters; None
    when nothing is left or it is not a string."""
    if not isinstance(raw, str):
        return None
    chars = [" " if unicodedata.category(c)[0] in "CZ" else c for c in raw[:4 * MAX_NAME_CHARS]]
    name = " ".join("".join(chars).split())
    if len(name) > MAX_NAME_CHARS:
        name = name[:MAX_NAME_CHARS - 1].rstrip() + "\u2026"
    return name or None


def _key(raw: object) -> str | None:
    # ids and node names are short identifiers; a huge "id" cannot match any part
    return raw if isinstance(raw, str) and 0 < len(raw) <= 1000 else None


def parse_parts_names(raw: bytes) -> PartsNames:
    """The names a parts.json gives; :class:`PartsJsonError` when it gives none at all."""
    if len(raw) > MAX_PARTS_JSON_BYTES:
        raise PartsJsonError(f"larger than {MAX_PARTS_JSON_BYTES // (1024 * 1024)} MB")
    try:
        doc = json.loads(raw)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        reason = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise PartsJsonError(f"not JSON ({reason})") from None
    if not isinstance(doc, dict):
        raise PartsJsonError("not a JSON object")
    parts = doc.get("parts")
    if not isinstance(parts, list):
        raise PartsJsonError('no "parts" list')
    model = doc.get("model")
    entries: list[NameEntry] = []
    skipped = 0
    for item in parts[:MAX_ENTRIES]:
        name = clean_name(item.get("name")) if isinstance(item, dict) else None
        pid = _key(item.get("id")) if isinstance(item, dict) else None
        node = _key(item.get("node")) if isinstance(item, dict) else None
        if name is None or (pid is None and node is None):
            skipped += 1
            continue
        entries.append(NameEntry(name=name, id=pid, node=node))
    skipped += max(0, len(parts) - MAX_ENTRIES)
    return PartsNames(model=model if isinstance(model, str) else None,
                      entries=tuple(entries), skipped=skipped)


def parts_json_of(model_path: Path) -> Path:
    """Where a model's parts.json is: beside a model file, inside a folder of part files."""
    return model_path / PARTS_JSON if model_path.is_dir() else model_path.parent / PARTS_JSON


def read_bounded(path: Path, limit: int = MAX_PARTS_JSON_BYTES) -> bytes:
    """At most ``limit + 1`` bytes of a regular file (one more than allowed tells "too big"
    without trusting the size the file system reports)."""
    if not path.is_file():  # not a FIFO or a device, which could block or never end
        raise OSError(f"{path.name} is not a regular file")
    with path.open("rb") as f:
        return f.read(limit + 1)


def match_names(names: PartsNames, parts: list[tuple[str, str]]) -> tuple[dict[str, str], int]:
    """Display name by part id for ``parts`` as (id, source name) pairs, and how many entries
    named no part of the model. An entry's ``node`` is matched against the part's source
    (node) name, then its id; its ``id`` against the part id. The first entry for a part wins."""
    by_id = {part_id: part_id for part_id, _ in parts}
    by_source: dict[str, str] = {}
    for part_id, source in parts:
        by_source.setdefault(source, part_id)
    out: dict[str, str] = {}
    unknown = 0
    for e in names.entries:
        pid: str | None = None
        if e.node is not None:
            pid = by_source.get(e.node) or by_id.get(e.node)
        if pid is None and e.id is not None:
            pid = by_id.get(e.id)
        if pid is None:
            unknown += 1
        elif pid not in out:
            out[pid] = e.name
    return out, unknown


def display_names(model_path: Path, parts: list[tuple[str, str]]
                  ) -> tuple[dict[str, str], list[str]]:
    """Display names by part id from the parts.json of ``model_path`` (empty when there is
    none or it is unusable) and notes for the user saying what was used or why not."""
    path = parts_json_of(model_path)
    try:
        if not path.exists():
            return {}, []
        names = parse_parts_names(read_bounded(path))
    except (OSError, PartsJsonError) as exc:
        return {}, [f"{PARTS_JSON} ignored ({exc}): parts are named by their ids"]
    if (names.model is not None and not model_path.is_dir()
            and Path(names.model).name.lower() != model_path.name.lower()):
        return {}, [f"{PARTS_JSON} describes {clean_name(names.model)!r}, not "
                    f"{model_path.name!r}: parts are named by their ids"]
    found, unknown = match_names(names, parts)
    notes = [f"part names from {PARTS_JSON} ({len(found)} of {len(parts)} parts)" if found
             else f"{PARTS_JSON} names no part of this model: parts are named by their ids"]
    if unknown:
        notes.append(f"{PARTS_JSON}: {unknown} entries name no part of the model (ignored)")
    if names.skipped:
        notes.append(f"{PARTS_JSON}: {names.skipped} entries without a usable name or "
                     f"id (ignored)")
    return found, notes
