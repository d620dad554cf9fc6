"""Read a video once, forwards, at a working resolution, and serve its frames in any order.

The pipeline watches the video backwards (a disassembly: parts disappear rather than appear),
but codecs only decode forwards. :class:`FrameStore` decodes the file exactly once, resizes
each frame to the working width (640 by default, never upscaled) and keeps it

* raw in memory while the frames held stay under ``memory_budget_bytes`` (short clips), and
* beyond that, JPEG-encoded (quality 95) in one temporary file, with only the offsets in memory,

so a long video never sits in memory whole; reverse reading then costs one JPEG decode per
frame (about 2 ms at 640x360). Frames are BGR uint8 as OpenCV returns them.

Both JPEG directions run beside the caller, on the second core (OpenCV releases the GIL):
while decoding, the frames to spill are encoded by a small pool, in order, and written as
they come back; when the frames are read one after the other (backwards, as the pipeline's
pass does, or forwards), the next ``prefetch`` spilled frames are decoded by a worker thread
ahead of the request. The bytes are the same either way (the same imencode / imdecode of the
same data); only when the work is done changes.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
from collections import deque
from collections.abc import Callable, Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import cv2
import numpy as np

DEFAULT_WORK_WIDTH = 640
DEFAULT_MEMORY_BUDGET_BYTES = 256 * 1024 * 1024
MIN_DURATION_S = 1.0
_JPEG_QUALITY = 95
DEFAULT_PREFETCH = 3  # spilled frames decoded ahead of a sequential reader
_ENCODE_WORKERS = 2
_ENCODE_AHEAD = 8  # frames encoded ahead of the writer, at most (bounded memory)


class VideoError(ValueError):
    """The video cannot be used (unreadable, empty, too short); the message is one line."""


@dataclass(frozen=True)
class VideoInfo:
    path: Path
    width: int  # original pixels
    height: int
    fps: float
    frame_count: int  # frames actually decoded
    work_width: int
    work_height: int

    @property
    def duration_s(self) -> float:
        return self.frame_count / self.fps


def working_size(width: int, height: int, work_width: int = DEFAULT_WORK_WIDTH) -> tuple[int, int]:
    """Working (width, height): ``work_width`` wide unless the video is narrower."""
    if width <= work_width:
        return width, height
    return work_width, max(1, round(height * work_width / width))


ProgressFn = Callable[[int, int], None]


def stderr_progress(label: str) -> ProgressFn:
    """A progress callback printing ``label: done/total`` on one refreshed stderr line."""
    def report(done: int, total: int) -> None:
        if done == total or done % 25 == 0:
            end = "\n" if done >= total else ""
            sys.stderr.write(f"\r{label}: {done}/{total}{end}")
            sys.stderr.flush()
    return report


class FrameStore:
    """All frames of one video at working resolution, decoded once; see the module doc."""

    def __init__(self, path: Path | str, *, work_width: int = DEFAULT_WORK_WIDTH,
                 memory_budget_bytes: int = DEFAULT_MEMORY_BUDGET_BYTES,
                 min_duration_s: float = MIN_DURATION_S,
                 progress: ProgressFn | None = None, prefetch: int = DEFAULT_PREFETCH) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise VideoError(f"video {self.path} does not exist or is not a file")
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise VideoError(f"cannot open video {self.path} (not a video or unsupported codec)")
        self._raw: list[np.ndarray | None] = []
        self._spill: IO[bytes] | None = None
        self._offsets: dict[int, tuple[int, int]] = {}
        self._prefetch = max(0, int(prefetch))
        self._reader: ThreadPoolExecutor | None = None
        self._ahead: dict[int, Future[np.ndarray]] = {}
        # per reading thread: a thread reading frames here and there (a worker sampling
        # frames) does not break another's sequential run
        self._last_read = threading.local()
        self._lock = threading.Lock()  # __getitem__ may be called from several threads
        encoder: ThreadPoolExecutor | None = None
        encoding: deque[tuple[int, Future[bytes]]] = deque()
        try:
            fps = float(cap.get(cv2.CAP_PROP_FPS))
            if not np.isfinite(fps) or fps <= 0 or fps > 1000:
                fps = 30.0  # containers without a rate: assume the common one
            expected = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
            held = 0
            orig = (0, 0)
            work = (0, 0)
            n = 0
            while True:
                ok, frame = cap.read()
                if not ok or frame is None:
                    break
                if n == 0:
                    orig = (frame.shape[1], frame.shape[0])
                    work = working_size(orig[0], orig[1], work_width)
                if (frame.shape[1], frame.shape[0]) != orig:
                    raise VideoError(f"video {self.path} changes frame size at frame {n}")
                if work != orig:
                    frame = cv2.resize(frame, work, interpolation=cv2.INTER_AREA)
                if held + frame.nbytes <= memory_budget_bytes:
                    self._raw.append(frame)
                    held += frame.nbytes
                else:
                    self._raw.append(None)
                    if encoder is None:
                        encoder = ThreadPoolExecutor(_ENCODE_WORKERS,
                                                     thread_name_prefix="framestore-encode")
                    encoding.append((n, encoder.submit(_encode, frame)))
                    while len(encoding) > _ENCODE_AHEAD:
                        self._write_spilled(*encoding.popleft())
                n += 1
                if progress is not None:
                    progress(n, max(expected, n))
            while encoding:
                self._write_spilled(*encoding.popleft())
            if self._spill is not None:
                self._spill.flush()  # reads go to the file itself (pread), not its buffer
        finally:
            cap.release()
            if encoder is not None:
                for _, fut in encoding:
                    fut.cancel()
                encoder.shutdown(wait=True)
        if n == 0:
            self.close()
            raise VideoError(f"video {self.path} has no decodable frames")
        if n / fps < min_duration_s:
            self.close()
            raise VideoError(f"video {self.path} is {n / fps:.2f} s long; at least "
                             f"{min_duration_s:g} s is needed")
        if progress is not None and expected != n:
            progress(n, n)  # the container's count was off: close the progress line
        self.info = VideoInfo(self.path, orig[0], orig[1], fps, n, work[0], work[1])

    def _write_spilled(self, index: int, encoded: Future[bytes]) -> None:
        data = encoded.result()
        if not data:
            raise VideoError(f"cannot buffer frame {index} of {self.path}")
        if self._spill is None:
            self._spill = tempfile.TemporaryFile(prefix="stepmirror-frames-")  # noqa: SIM115 - lives as long as the store
        self._spill.seek(0, 2)
        self._offsets[index] = (self._spill.tell(), len(data))
        self._spill.write(data)

    def _decode(self, index: int) -> np.ndarray:
        """A spilled frame, read with pread (no shared file position: thread-safe)."""
        spill = self._spill
        if spill is None:
            raise VideoError(f"frame {index} of {self.path} is no longer buffered")
        offset, size = self._offsets[index]
        data = os.pread(spill.fileno(), size, offset)
        decoded = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        if decoded is None or len(data) != size:
            raise VideoError(f"buffered frame {index} is corrupt")
        return decoded

    def _schedule(self, index: int) -> None:
        """After a read of ``index`` right after its neighbour: decode the next spilled frames
        in that direction ahead; drop what was decoded for frames the reader left behind."""
        step = index - getattr(self._last_read, "index", -2)
        self._last_read.index = index
        if not self._prefetch or step not in (-1, 1):
            return
        want = [j for j in range(index + step, index + step * (self._prefetch + 1), step)
                if 0 <= j < len(self._raw) and self._raw[j] is None]
        for j in [j for j in self._ahead if j not in want]:
            self._ahead.pop(j).cancel()
        if self._reader is None:
            self._reader = ThreadPoolExecutor(1, thread_name_prefix="framestore-read")
        for j in want:
            if j not in self._ahead:
                self._ahead[j] = self._reader.submit(self._decode, j)

    def __len__(self) -> int:
        return self.info.frame_count

    def __getitem__(self, index: int) -> np.ndarray:
        if index < 0:
            index += len(self)
        if not 0 <= index < len(self):
            raise IndexError(index)
        with self._lock:
            frame = self._raw[index]
            ahead = self._ahead.pop(index, None) if frame is None else None
            self._schedule(index)
        if frame is not None:
            return frame
        # a frame decoded ahead is handed over once (the caller owns it, as a fresh decode)
        return ahead.result() if ahead is not None else self._decode(index)

    @property
    def spilled_frames(self) -> int:
        return len(self._offsets)

    def backward(self, start: int | None = None, stop: int = 0) -> Iterator[tuple[int, np.ndarray]]:
        """(index, frame) from ``start`` (default: the last frame) down to ``stop`` inclusive."""
        first = len(self) - 1 if start is None else start
        for i in range(first, stop - 1, -1):
            yield i, self[i]

    def forward(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, np.ndarray]]:
        last = len(self) - 1 if stop is None else stop
        for i in range(start, last + 1):
            yield i, self[i]

    def close(self) -> None:
        with self._lock:
            for fut in self._ahead.values():
                fut.cancel()
            self._ahead.clear()
            reader, self._reader = self._reader, None
        if reader is not None:
            reader.shutdown(wait=True)  # nothing reads the file once it is closed
        if self._spill is not None:
            self._spill.close()
            self._spill = None
        self._raw = []

    def __enter__(self) -> FrameStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _encode(frame: np.ndarray) -> bytes:
    """One frame as JPEG bytes (empty when OpenCV cannot encode it)."""
    ok, buf = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, _JPEG_QUALITY])
    return buf.tobytes() if ok else b""
