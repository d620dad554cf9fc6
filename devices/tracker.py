"""The API the player uses: ``open_tracker(source) -> Tracker``.

The reader thread decodes, processes and publishes; the player's frame only reads attributes
(``latest()``, ``state``), so it never blocks and never sees a queue. ``drain_samples()`` hands
the session logger every raw sample since the last call from a bounded ring (oldest dropped and
counted when the logger falls behind).
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Protocol, overload

from devices.config import ConfigError, TrackerConfig, load_config
from devices.processing import Orientation, Processor
from devices.samples import DeviceSample
from devices.sources import RateMeter, SenderInfo, Source, SourceError, open_source

if TYPE_CHECKING:
    from devices.isolated import IsolatedTracker

RAW_RING_SIZE = 8192  # 8 s at 1 kHz: a logger that reads once per frame never loses one


class TrackerState(StrEnum):
    NONE = "none"  # no tracker configured
    WAITING = "waiting"  # source open, nothing received yet
    LIVE = "live"
    LOST = "lost"  # nothing for lost_after_s (0.5 s); live again on the next sample


PublishHook = Callable[[DeviceSample, Orientation, int], None]


class Tracker:
    def __init__(self, source: str, protocol: str | None = None,
                 config: TrackerConfig | str | Path | None = None, *,
                 on_publish: PublishHook | None = None,
                 on_raw: Callable[[DeviceSample], None] | None = None,
                 replay_speed: float = 1.0) -> None:
        from devices.parsers import PROTOCOLS

        if protocol is not None and protocol not in PROTOCOLS:
            raise SourceError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
        if config is None or isinstance(config, str | Path):
            config = load_config(config)
        self.config = config
        self.processor = Processor(config)
        self._process = self.processor.process
        self.on_publish = on_publish  # (sample, orientation, published_ns), reader thread
        self.on_raw = on_raw  # every decoded sample before processing, reader thread
        self._latest: Orientation | None = None
        self._raw_latest: DeviceSample | None = None
        self._last_mono: float | None = None
        # No lock: the reader thread only appends and drain_samples() only pops from the other
        # end; deque.append and deque.popleft are each atomic (one C call under the GIL; the
        # collections docs: "thread-safe ... appends and pops from either side").
        self._ring: deque[DeviceSample] = deque(maxlen=RAW_RING_SIZE)
        self._drain_lock = threading.Lock()  # two drainers at once must not split the ring
        self.ring_dropped = 0
        self._proc_rejects: dict[str, int] = {}
        self.accepted = 0
        self.meter = RateMeter()
        self._closed = False
        self.source_name = source
        self.source: Source = open_source(source, self._on_sample, config, protocol,
                                          replay_speed=replay_speed)
        self.source.start()

    # reader thread --------------------------------------------------------------------------
    def _on_sample(self, s: DeviceSample) -> None:
        ring = self._ring
        if len(ring) == RAW_RING_SIZE:
            # only this thread writes it; a drain between this check and the append makes it
            # count one drop too many (a statistic: the ring itself loses nothing uncounted)
            self.ring_dropped += 1
        ring.append(s)  # atomic, see __init__; a full ring drops its oldest
        if self.on_raw is not None:
            self.on_raw(s)
        if s.quat_wxyz is None:
            return  # raw sensors between orientations (logged, nothing to show)
        result = self._process(s)
        if result.__class__ is str:  # a reject reason (an attribute load, not a call)
            self._proc_rejects[result] = self._proc_rejects.get(result, 0) + 1
            return
        self._raw_latest = s
        self._latest = result  # type: ignore[assignment]  # (mypy does not narrow __class__)
        self._last_mono = time.monotonic()
        self.accepted += 1  # with _last_mono, the rate (RateMeter reads them)
        if self.on_publish is not None:
            self.on_publish(s, result, time.time_ns())  # type: ignore[arg-type]

    # the player's side ----------------------------------------------------------------------
    @property
    def state(self) -> TrackerState:
        if self._closed or self.source.kind == "none":
            return TrackerState.NONE
        last = self._last_mono
        if last is None:
            return TrackerState.WAITING
        if time.monotonic() - last > self.config.lost_after_s:
            return TrackerState.LOST
        return TrackerState.LIVE

    def latest(self) -> Orientation | None:
        """The newest processed orientation (model frame), or None before the first one."""
        return self._latest

    def latest_raw(self) -> DeviceSample | None:
        """The newest accepted sample as decoded (and fused), before calibration and mapping."""
        return self._raw_latest

    def calibrate(self) -> None:
        """The current orientation becomes the reference (no-op before the first sample)."""
        self.processor.calibrate()

    def drain_samples(self) -> list[DeviceSample]:
        # One popleft per sample, never list() + clear(): the reader may append between those
        # two and that sample would be lost. The reader only appends, so len() is a lower
        # bound of what is there to pop.
        ring = self._ring
        pop = ring.popleft
        with self._drain_lock:
            return [pop() for _ in range(len(ring))]

    def senders(self) -> list[SenderInfo]:
        return self.source.senders()

    @property
    def stats(self) -> dict[str, Any]:
        rejected = self.source.rejects()
        for k, v in list(self._proc_rejects.items()):
            rejected[k] = rejected.get(k, 0) + v
        sender = self._raw_latest.sender if self._raw_latest else self.source.sender
        return {
            "rate_hz": round(self.meter.read(self.accepted, self._last_mono, time.monotonic()),
                             2),
            "received": self.accepted,
            "samples": self.source.samples,
            "packets": self.source.packets,
            "rejected_by_reason": rejected,
            "rejected": sum(rejected.values()),
            "sender": sender,
            "protocol": self.source.protocol,
            "source": self.source.name,
            "state": self.state.value,
            "connected": self.source.connected,
            "calibrations": self.processor.calibrations,
            "cpu_s": self._thread_cpu_s(),
            "log_ring_dropped": self.ring_dropped,
        }

    def _thread_cpu_s(self) -> float | None:
        ident = self.source.thread_ident
        if ident is None:
            return None
        try:
            return time.clock_gettime(time.pthread_getcpuclockid(ident))
        except (OSError, AttributeError):
            return None

    def close(self) -> None:
        self._closed = True
        self.source.close()

    def __enter__(self) -> Tracker:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TrackerLike(Protocol):
    """What the player may rely on, whichever tracker ``open_tracker`` returned."""

    @property
    def state(self) -> TrackerState: ...

    def latest(self) -> Orientation | None: ...

    def calibrate(self) -> None: ...

    @property
    def stats(self) -> dict[str, Any]: ...

    def drain_samples(self) -> list[DeviceSample]: ...

    def senders(self) -> list[SenderInfo]: ...

    def close(self) -> None: ...


@overload
def open_tracker(source: str, protocol: str | None = None,
                 config: TrackerConfig | str | Path | None = None, *,
                 isolate: Literal[False] = False, **kwargs: Any) -> Tracker: ...


@overload
def open_tracker(source: str, protocol: str | None = None,
                 config: TrackerConfig | str | Path | None = None, *,
                 isolate: Literal[True], **kwargs: Any) -> IsolatedTracker: ...


def open_tracker(source: str, protocol: str | None = None,
                 config: TrackerConfig | str | Path | None = None, *, isolate: bool = False,
                 **kwargs: Any) -> Tracker | IsolatedTracker:
    """Open a tracker source and start its reader thread.

    ``source``: ``udp:[HOST:]PORT``, ``serial:DEVICE[@BAUD]``, ``replay:SESSION.mcap``, ``sim``
    or ``none``. ``protocol``: a name from ``devices.parsers.PROTOCOLS`` to skip detection.
    ``config``: a TrackerConfig, a path to a tracker.json, or None for the user's config.
    ``isolate=True``: run the bridge in a child process (``devices.isolated``), same API
    without the hooks; a datagram flood then never competes for the player's GIL.
    Raises ``SourceError`` / ``ConfigError`` (ValueErrors with a one-line message).
    """
    if isolate:
        from devices.isolated import IsolatedTracker

        return IsolatedTracker(source, protocol, config, **kwargs)
    return Tracker(source, protocol, config, **kwargs)


__all__ = ["ConfigError", "Orientation", "SourceError", "Tracker", "TrackerLike",
           "TrackerState", "open_tracker"]
