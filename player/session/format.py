"""The session log on the wire: an MCAP file written to and read from a binary IO object.

Writing is synchronous here (``SessionWriter``); ``player.session.log`` runs it on a thread.
Reading (``scan``) is sequential and tolerant: a log cut short by a crash yields every record
of every complete chunk before the cut, and the reader says it was truncated. Input may be
hostile: record and chunk sizes are bounded, only zstd or uncompressed chunks are accepted,
nothing is executed.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Collection, Iterator, Mapping
from dataclasses import dataclass, field
from typing import IO, Any

import zstandard
from mcap.exceptions import McapError
from mcap.records import (
    Channel,
    Chunk,
    Footer,
    Message,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, Writer

from player import __version__
from player.session import schemas as s
from player.session.records import Record, SessionMetadata, decode

# Bounds for hostile files: one record (chunk) and one decompressed chunk.
MAX_RECORD_BYTES = 64 * 1024 * 1024
MAX_CHUNK_UNCOMPRESSED_BYTES = 256 * 1024 * 1024
# Chunks are closed by time (the caller flushes), this only caps a chunk that grows too fast.
CHUNK_SIZE_BYTES = 4 * 1024 * 1024


class SessionWriter:
    """Writes one session as an MCAP file on ``stream`` (a binary IO object, never closed here).

    Every topic of ``schemas.TOPICS`` gets its schema and channel at start, so a reader of a
    truncated file finds them in the first chunk. ``flush()`` closes the chunk in progress and
    flushes the stream; ``finish()`` writes the summary and index (a valid, indexed file).
    """

    def __init__(self, stream: IO[bytes], metadata: SessionMetadata,
                 schema_overrides: Mapping[str, dict[str, Any]] | None = None) -> None:
        self._stream = stream
        self._writer = Writer(stream, chunk_size=CHUNK_SIZE_BYTES,
                              compression=CompressionType.ZSTD)
        self._writer.start(profile="", library=f"stepmirror {__version__}")
        self._channels: dict[str, int] = {}
        self._sequence: dict[int, int] = {}
        for topic, spec in s.TOPICS.items():
            schema = (schema_overrides or {}).get(topic, spec.schema)
            schema_id = self._writer.register_schema(
                spec.schema_name, s.SCHEMA_ENCODING,
                json.dumps(schema, separators=(",", ":")).encode())
            channel_id = self._writer.register_channel(topic, s.MESSAGE_ENCODING, schema_id)
            self._channels[topic] = channel_id
            self._sequence[channel_id] = 0
        self._writer.add_metadata(s.METADATA_SESSION, metadata.to_mcap())
        self.message_count = 0
        self.data_bytes = 0

    def write(self, topic: str, t_ns: int, payload: Mapping[str, Any]) -> None:
        # allow_nan=False: NaN is not JSON; such a message is refused (ValueError), not written.
        data = json.dumps(payload, separators=(",", ":"), allow_nan=False).encode()
        self.write_encoded(topic, t_ns, data)

    def write_encoded(self, topic: str, t_ns: int, data: bytes) -> None:
        channel_id = self._channels[topic]
        seq = self._sequence[channel_id] = self._sequence[channel_id] + 1
        self._writer.add_message(channel_id, log_time=int(t_ns), data=data,
                                 publish_time=int(t_ns), sequence=seq)
        self.message_count += 1
        self.data_bytes += len(data)

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        self._writer.add_metadata(name, dict(data))

    def flush(self) -> None:
        self._writer.flush()

    def finish(self) -> None:
        self._writer.finish()
        self._stream.flush()


@dataclass
class ScanResult:
    """Raw records of an MCAP stream, as far as it could be read."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    complete: bool = False  # the footer was reached
    truncated: bool = False  # reading stopped at damaged or missing bytes
    error: str = ""


def _open_chunk(chunk: Chunk) -> list[Any]:
    if chunk.uncompressed_size > MAX_CHUNK_UNCOMPRESSED_BYTES:
        raise ValueError(f"chunk of {chunk.uncompressed_size} bytes exceeds the bound")
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk size does not match its header")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    plain = Chunk(compression="", data=data, message_start_time=chunk.message_start_time,
                  message_end_time=chunk.message_end_time, uncompressed_crc=0,
                  uncompressed_size=len(data))
    return list(breakup_chunk(plain))


class Scanner:
    """Streams the schema, channel, message and metadata records of an MCAP stream, in file
    order, without holding them: a long session need not fit in memory. After iterating,
    ``complete`` / ``truncated`` / ``error`` say how far the stream could be read."""

    def __init__(self, stream: IO[bytes]) -> None:
        self._reader = StreamReader(stream, emit_chunks=True, record_size_limit=MAX_RECORD_BYTES)
        self.complete = False
        self.truncated = False
        self.error = ""

    def __iter__(self) -> Iterator[Schema | Channel | Message | Metadata]:
        wanted = (Schema, Channel, Message, Metadata)
        try:
            for record in self._reader.records:
                if isinstance(record, Chunk):
                    # A chunk is taken whole or not at all: it is the unit a crash can cut.
                    for inner in _open_chunk(record):
                        if isinstance(inner, wanted):
                            yield inner
                elif isinstance(record, Footer):
                    self.complete = True
                elif isinstance(record, wanted):
                    yield record
        except (McapError, struct.error, ValueError, zstandard.ZstdError, EOFError,
                MemoryError, UnicodeDecodeError, OverflowError) as exc:
            # OverflowError: a damaged length field the mcap reader passes on to read()
            self.truncated = True
            self.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__


def scan(stream: IO[bytes]) -> ScanResult:
    """Every schema, channel, message and metadata record readable from ``stream``."""
    result = ScanResult()
    scanner = Scanner(stream)
    for record in scanner:
        if isinstance(record, Schema):
            result.schemas[record.id] = record
        elif isinstance(record, Channel):
            result.channels[record.id] = record
        elif isinstance(record, Message):
            result.messages.append(record)
        else:
            result.metadata.append(record)
    result.complete, result.truncated, result.error = (
        scanner.complete, scanner.truncated, scanner.error)
    return result


@dataclass(frozen=True)
class LoggedMessage:
    topic: str
    schema_name: str
    log_time_ns: int
    data: Mapping[str, Any]


@dataclass
class SessionData:
    """A session log read back: metadata and decoded messages in log-time order."""

    metadata: SessionMetadata
    end_metadata: dict[str, str] | None
    messages: list[LoggedMessage]
    complete: bool
    truncated: bool
    error: str = ""
    undecodable: int = 0
    # Over every message read, kept or filtered out: a crashed session ends at its last one.
    first_message_ns: int = 0
    last_message_ns: int = 0

    def on(self, topic: str) -> Iterator[LoggedMessage]:
        return (m for m in self.messages if m.topic == topic)

    def records(self, topic: str) -> list[Record]:
        out = []
        for m in self.on(topic):
            rec = decode(topic, m.log_time_ns, m.data)
            if rec is not None:
                out.append(rec)
        return out

    @property
    def start_ns(self) -> int:
        if self.metadata.start_t_ns:
            return self.metadata.start_t_ns
        return self.first_message_ns

    @property
    def end_ns(self) -> int:
        """The session's end: the clean-close record if there is one, else the last message."""
        if self.end_metadata and self.end_metadata.get("end_t_ns", "").isdigit():
            return int(self.end_metadata["end_t_ns"])
        return max(self.last_message_ns, self.start_ns)


def read_session(stream: IO[bytes], topics: Collection[str] | None = None) -> SessionData:
    """The session in ``stream``; with ``topics``, only messages of those topics are decoded
    and kept (a report needs no device samples: at 2 kHz they are most of a long log)."""
    scanner = Scanner(stream)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    meta = SessionMetadata()
    end: dict[str, str] | None = None
    messages: list[LoggedMessage] = []
    undecodable = 0
    first: int | None = None
    last = 0
    for record in scanner:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Metadata):
            if record.name == s.METADATA_SESSION:
                meta = SessionMetadata.from_mcap(record.metadata)
            elif record.name == s.METADATA_END:
                end = dict(record.metadata)
        else:
            first = record.log_time if first is None else min(first, record.log_time)
            last = max(last, record.log_time)
            channel = channels.get(record.channel_id)
            if channel is not None and topics is not None and channel.topic not in topics:
                continue
            data = _decode_json(record.data) if channel is not None else None
            if channel is None or channel.message_encoding != s.MESSAGE_ENCODING or data is None:
                undecodable += 1
                continue
            schema = schemas.get(channel.schema_id)
            messages.append(LoggedMessage(channel.topic, schema.name if schema else "",
                                          record.log_time, data))
    messages.sort(key=lambda m: m.log_time_ns)  # stable: equal times keep file order
    return SessionData(meta, end, messages, scanner.complete, scanner.truncated, scanner.error,
                       undecodable, first or 0, last)


def _decode_json(data: bytes) -> dict[str, Any] | None:
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    return obj if isinstance(obj, dict) else None


def read_session_file(path: str, topics: Collection[str] | None = None) -> SessionData:
    with open(path, "rb") as f:
        return read_session(f, topics)
