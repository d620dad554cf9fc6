"""Sources by name: ``udp:[HOST:]PORT``, ``serial:DEVICE[@BAUD]``, ``replay:SESSION.mcap``, ``sim``.

Each source runs one daemon reader thread that decodes bytes (detecting the format unless one
is forced), fuses raw-only streams, and hands every decoded sample to ``sink`` in that thread.
Nothing here queues: the consumer keeps only what it needs (the tracker keeps the newest).
Every packet, frame or line that yields nothing usable is counted by reason; no exception leaves
the thread (a bug costs one packet, counted as ``internal_error``).
"""

from __future__ import annotations

import contextlib
import json
import re
import socket
import threading
import time
from collections import Counter, OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from devices.config import Pairing, TrackerConfig
from devices.fusion import Fuser
from devices.parsers import PROTOCOLS, Detector, FnParser, ParserOptions, make_parser
from devices.parsers.base import MAX_DATAGRAM_BYTES, Parsed, Parser
from devices.samples import DEVICE_SAMPLE_TOPIC, DeviceSample, Quat

Sink = Callable[[DeviceSample], None]
DEFAULT_BAUD = 115_200
DEFAULT_UDP_HOST = "0.0.0.0"  # phones on the LAN send to this machine's address
MAX_SENDERS = 32
RECONNECT_INTERVAL_S = 0.05
SILENCE_BEFORE_WAKE_S = 0.5


class SourceError(ValueError):
    """A source name that cannot be parsed or opened; the message is one human line."""


@dataclass(frozen=True)
class SourceSpec:
    kind: str  # udp | serial | replay | sim | none
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD
    path: str = ""

    @property
    def name(self) -> str:
        if self.kind == "udp":
            return f"udp:{self.host}:{self.port}"
        if self.kind == "serial":
            return f"serial:{self.device}@{self.baud}"
        if self.kind == "replay":
            return f"replay:{self.path}"
        return self.kind


def parse_source(name: str) -> SourceSpec:
    if name in ("sim", "none"):
        return SourceSpec(kind=name)
    kind, sep, rest = name.partition(":")
    if not sep or not rest:
        raise SourceError(f"bad tracker source {name!r}: use udp:[HOST:]PORT, "
                          "serial:DEVICE[@BAUD], replay:SESSION.mcap or sim")
    if kind == "udp":
        host, _, port_s = rest.rpartition(":")
        host = host.strip("[]") or DEFAULT_UDP_HOST
        if not port_s.isdigit() or not 0 <= int(port_s) <= 65535:
            raise SourceError(f"bad UDP port in {name!r} (0-65535)")
        return SourceSpec(kind="udp", host=host, port=int(port_s))
    if kind == "serial":
        device, baud = rest, DEFAULT_BAUD
        m = re.fullmatch(r"(.+)@(\d+)", rest)
        if m:
            device, baud = m.group(1), int(m.group(2))
        if not 50 <= baud <= 10_000_000:
            raise SourceError(f"bad baud rate {baud} in {name!r}")
        return SourceSpec(kind="serial", device=device, baud=baud)
    if kind == "replay":
        return SourceSpec(kind="replay", path=rest)
    raise SourceError(f"unknown tracker source kind {kind!r} in {name!r}")


class RateMeter:
    """Samples per second from a count and a last-sample time the producer keeps anyway.

    Nothing is called per sample (at 1 kHz a method call per sample costs more than the count):
    ``read`` computes the rate over the window since the read that opened it, once that window
    is at least half a second long, and reads 0 after two silent seconds.
    """

    def __init__(self) -> None:
        self._start = time.monotonic()
        self._count0 = 0
        self.rate_hz = 0.0

    def read(self, count: int, last_mono: float | None, now: float) -> float:
        if last_mono is None or now - last_mono > 2.0:
            self._start, self._count0, self.rate_hz = now, count, 0.0  # silent: start over
            return 0.0
        dt = now - self._start
        if dt >= 0.5:
            self.rate_hz = (count - self._count0) / dt
            self._start, self._count0 = now, count
        return self.rate_hz


@dataclass
class SenderInfo:
    """One sender heard: what the pairing screen lists."""

    address: str
    port: int
    device_id: str | None = None
    protocol: str | None = None
    rate_hz: float = 0.0
    quat_wxyz: Quat | None = None  # latest decoded (raw) orientation
    last_heard_mono: float = 0.0
    packets: int = 0
    samples: int = 0

    @property
    def key(self) -> str:
        return f"{self.address}:{self.port}"


class Channel:
    """Bytes from one sender -> decoded (and where needed fused) samples."""

    def __init__(self, transport: str, protocol: str | None, config: TrackerConfig) -> None:
        self.config = config

        def options(name: str) -> ParserOptions:
            return ParserOptions(order=config.quat_order.get(name),
                                 hyperimu_sensors=config.hyperimu_sensors)

        self.forced = protocol
        self.parser: Parser | Detector = (make_parser(protocol, transport, options(protocol))
                                          if protocol else Detector(transport, options))
        self.protocol: str | None = protocol  # the detected one once detection has locked
        # What feed() calls: the parser, or once detection has locked the chosen parser itself
        # (a pure datagram function without its wrapper: feed() has the same guard).
        self._parse: Callable[[bytes, int, str], Parsed] = self._direct(self.parser)
        self._detecting = isinstance(self.parser, Detector)
        self.fuser: Fuser | None = None
        self.has_quat = False
        # True once detection has locked and the stream carries orientation: from then on the
        # parser's samples pass as they are, and UdpSource.run calls ``_parse`` itself.
        self.direct = False
        self.meter = RateMeter()
        self.sender_key = ""  # "ADDRESS:PORT", formatted once per sender

    @staticmethod
    def _direct(p: Parser | Detector) -> Callable[[bytes, int, str], Parsed]:
        return p.fn if isinstance(p, FnParser) else p.feed

    def feed(self, data: bytes, t_ns: int, sender: str, rejects: Counter[str]
             ) -> list[DeviceSample]:
        try:
            parsed = self._parse(data, t_ns, sender)
        except Exception:  # a parser bug costs one packet (FnParser's guard, inlined)
            rejects["internal_error"] += 1
            return []
        if self._detecting:
            det = self.parser
            if isinstance(det, Detector) and det.parser is not None:
                self.protocol = det.chosen
                self._parse = self._direct(det.parser)
                self._detecting = False
                self.direct = self.has_quat
        if parsed.rejects:
            for r in parsed.rejects:
                rejects[r] += 1
        samples = parsed.samples
        if self.has_quat:
            return samples  # the device reports orientation: raw samples pass as they are
        out = []
        for s in samples:
            if s.quat_wxyz is not None:
                self.has_quat = True
                self.direct = not self._detecting
            elif not self.has_quat and s.has_raw:
                if self.fuser is None:
                    self.fuser = Fuser(gain=self.config.fusion_gain)
                fused = self.fuser.update(s)
                s = fused if fused is not None else s
            out.append(s)
        return out

    def reset(self) -> None:
        """A reconnect: drop half-received frames (the format stays detected)."""
        p = self.parser
        if isinstance(p, Detector):
            if p.parser is not None:
                p.parser.reset()
        else:
            p.reset()


class Source:
    """Base: a reader thread, counters, and the sink it feeds."""

    kind = ""

    def __init__(self, sink: Sink, config: TrackerConfig, protocol: str | None) -> None:
        if protocol is not None and protocol not in PROTOCOLS and protocol != "sim":
            raise SourceError(f"unknown protocol {protocol!r} (known: {', '.join(PROTOCOLS)})")
        spec = PROTOCOLS.get(protocol or "")
        if spec is not None and self.kind in ("udp", "serial") and (
                self.kind not in spec.transports):
            raise SourceError(f"protocol {protocol!r} does not run over {self.kind} (it is a "
                              f"{'/'.join(sorted(spec.transports))} format)")
        self.sink = sink
        self.config = config
        self.forced_protocol = protocol
        self.packets = 0
        self.samples = 0
        self._rejects: Counter[str] = Counter()
        self._rej_lock = threading.Lock()
        self.protocol: str | None = protocol
        self.sender: str | None = None
        self.connected = False
        self.finished = False
        self._stop = threading.Event()
        self._closing = False  # = _stop.is_set(), read per datagram without a method call
        self._thread: threading.Thread | None = None
        self.name = self.kind

    # counters -------------------------------------------------------------------------------
    def reject(self, reason: str, n: int = 1) -> None:
        with self._rej_lock:
            self._rejects[reason] += n

    def merge_rejects(self, c: Counter[str]) -> None:
        if c:
            with self._rej_lock:
                self._rejects.update(c)

    def rejects(self) -> dict[str, int]:
        with self._rej_lock:
            return dict(self._rejects)

    def emit(self, s: DeviceSample) -> None:
        self.samples += 1
        self.sender = s.sender
        try:
            self.sink(s)
        except Exception:  # the consumer's bug must not kill the reader
            self.reject("sink_error")

    # thread ---------------------------------------------------------------------------------
    def start(self) -> None:
        self._thread = threading.Thread(target=self._guarded_run, name=f"tracker-{self.kind}",
                                        daemon=True)
        self._thread.start()

    def _guarded_run(self) -> None:
        while not self._stop.is_set():
            try:
                self.run()
                return
            except Exception:
                self.reject("internal_error")
                self._stop.wait(RECONNECT_INTERVAL_S)

    def run(self) -> None:
        raise NotImplementedError

    @property
    def thread_ident(self) -> int | None:
        return self._thread.ident if self._thread else None

    def close(self) -> None:
        self._closing = True
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def senders(self) -> list[SenderInfo]:
        return []

    def set_pairing(self, pairing: Pairing | None) -> None:
        pass


class UdpSource(Source):
    kind = "udp"

    def __init__(self, spec: SourceSpec, sink: Sink, config: TrackerConfig,
                 protocol: str | None) -> None:
        super().__init__(sink, config, protocol)
        self.pairing = config.paired
        self.accept_unpaired = config.accept_unpaired
        self.list_all = False  # the pairing screen turns this on to hear everyone
        self._channels: OrderedDict[tuple[str, int], tuple[Channel, SenderInfo]] = OrderedDict()
        self._chan_lock = threading.Lock()
        self._last_addr: tuple[str, int] | None = None  # the last key of _channels
        self._last_got: tuple[Channel, SenderInfo] | None = None  # and its value
        self.sock = socket.socket(socket.AF_INET6 if ":" in spec.host else socket.AF_INET,
                                  socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
            self.sock.bind((spec.host, spec.port))
        except OSError as exc:
            self.sock.close()
            raise SourceError(f"cannot listen on UDP {spec.host}:{spec.port}: "
                              f"{exc.strerror or exc}") from None
        # Blocking without a timeout: one syscall per datagram instead of poll + recv. close()
        # wakes the thread with an empty datagram to our own (loopback) address.
        self.sock.settimeout(None)
        self.host, self.port = spec.host, self.sock.getsockname()[1]
        self.name = f"udp:{self.host}:{self.port}"
        self.connected = True

    def set_pairing(self, pairing: Pairing | None) -> None:
        self.pairing = pairing

    def senders(self) -> list[SenderInfo]:
        now = time.monotonic()
        with self._chan_lock:
            chans = list(self._channels.values())
        out = []
        for ch, info in chans:
            info.rate_hz = ch.meter.read(info.samples, info.last_heard_mono or None, now)
            info.protocol = ch.protocol
            out.append(SenderInfo(**info.__dict__))
        return out

    def _channel(self, addr: tuple[str, int]) -> tuple[Channel, SenderInfo]:
        """The sender's channel, made the most recently heard (``_last_addr``)."""
        got = self._channels.get(addr)
        if got is not None:
            with self._chan_lock:
                self._channels.move_to_end(addr)
            self._last_addr, self._last_got = addr, got
            return got
        with self._chan_lock:
            if len(self._channels) >= MAX_SENDERS:
                # forget the least recently heard sender that never produced a sample (a flood
                # from many source ports), else the least recently heard one
                victim = next((k for k, (_, inf) in self._channels.items() if inf.samples == 0),
                              next(iter(self._channels)))
                del self._channels[victim]
                self.reject("sender_evicted")
            ch = Channel("udp", self.forced_protocol, self.config)
            ch.sender_key = f"{addr[0]}:{addr[1]}"
            got = (ch, SenderInfo(address=addr[0], port=addr[1]))
            self._channels[addr] = got
            self._last_addr, self._last_got = addr, got
            return got

    def run(self) -> None:
        # The per-datagram path, written out in one frame: it runs at 1 kHz and more, and on a
        # busy machine each extra function it touches costs a cache refill per datagram (the
        # thread sleeps between datagrams, so every datagram starts cold).
        recvfrom = self.sock.recvfrom
        time_ns = time.time_ns
        monotonic = time.monotonic
        sink = self.sink
        rejects: Counter[str] = Counter()
        while not self._closing:
            try:
                data, addr = recvfrom(MAX_DATAGRAM_BYTES + 1)
            except OSError:
                if self._closing:
                    return
                self.reject("socket_error")
                self._stop.wait(RECONNECT_INTERVAL_S)
                continue
            t_ns = time_ns()
            if self._closing:
                return
            self.packets += 1
            if len(addr) != 2:
                addr = addr[:2]  # IPv6: (host, port, flowinfo, scope_id)
            pairing = self.pairing
            if pairing is not None and addr[0] != pairing.address and not self.list_all:
                rejects["unpaired_sender"] += 1  # cheap: never parse what we will not use
            elif len(data) > MAX_DATAGRAM_BYTES:
                rejects["oversized"] += 1
            else:
                # the same sender as last time (the usual case): its channel without a lookup
                got = self._last_got if addr == self._last_addr else None
                ch, info = got if got is not None else self._channel(addr)
                info.packets += 1
                info.last_heard_mono = monotonic()
                samples: list[DeviceSample]
                if ch.direct:  # Channel.feed for a locked orientation stream, inlined
                    try:
                        parsed = ch._parse(data, t_ns, ch.sender_key)
                        if parsed.rejects:
                            for r in parsed.rejects:
                                rejects[r] += 1
                        samples = parsed.samples
                    except Exception:  # a parser bug costs one packet
                        rejects["internal_error"] += 1
                        samples = []
                else:
                    try:
                        samples = ch.feed(data, t_ns, ch.sender_key, rejects)
                    except Exception:
                        rejects["internal_error"] += 1
                        samples = []
                for s in samples:
                    info.samples += 1  # with last_heard_mono, the sender's rate (RateMeter)
                    if s.device_id is not None:
                        info.device_id = s.device_id
                    if s.quat_wxyz is not None:
                        info.quat_wxyz = s.quat_wxyz
                    if pairing is None:
                        if not self.accept_unpaired:
                            rejects["not_paired"] += 1  # listed for pairing, never used before
                            continue
                    elif addr[0] != pairing.address:
                        rejects["unpaired_sender"] += 1
                        continue
                    elif pairing.device_id is not None and s.device_id != pairing.device_id:
                        rejects["unpaired_device"] += 1
                        continue
                    self.protocol = ch.protocol
                    # emit(), inlined
                    self.samples += 1
                    self.sender = s.sender
                    try:
                        sink(s)
                    except Exception:  # the consumer's bug must not kill the reader
                        rejects["sink_error"] += 1
            if rejects:
                self.merge_rejects(rejects)
                rejects.clear()

    def close(self) -> None:
        self._closing = True
        self._stop.set()
        wake_host = "127.0.0.1" if self.host in ("0.0.0.0", "") else self.host
        if wake_host == "::":
            wake_host = "::1"
        try:
            with socket.socket(self.sock.family, socket.SOCK_DGRAM) as w:
                w.sendto(b"", (wake_host, self.port))
        except OSError:
            pass
        super().close()
        self.sock.close()


class SerialSource(Source):
    kind = "serial"

    def __init__(self, spec: SourceSpec, sink: Sink, config: TrackerConfig,
                 protocol: str | None) -> None:
        super().__init__(sink, config, protocol)
        self.device, self.baud = spec.device, spec.baud
        self.name = f"serial:{self.device}"
        self.port: Any = None
        self.connects = 0
        self.disconnects = 0
        self.channel = Channel("serial", protocol, config)

    def _open(self) -> Any:
        import serial

        return serial.serial_for_url(self.device, baudrate=self.baud, timeout=0.05,
                                     write_timeout=0.2)

    def write(self, data: bytes) -> None:
        """Send bytes to the device (teapot's start byte; loop:// tests)."""
        port = self.port
        if port is not None:
            port.write(data)

    def _wake(self) -> None:
        spec = PROTOCOLS.get(self.channel.protocol or "teapot")
        wake = spec.start_bytes if spec is not None else b""
        if wake:
            with contextlib.suppress(Exception):
                self.write(wake)

    def run(self) -> None:
        import serial

        while not self._stop.is_set():
            try:
                self.port = self._open()
            except (serial.SerialException, OSError, ValueError):
                self.connected = False
                self._stop.wait(RECONNECT_INTERVAL_S)
                continue
            self.connected = True
            self.connects += 1
            self.channel.reset()
            if self.forced_protocol == "teapot":
                self._wake()
            woke = self.forced_protocol is not None
            opened = time.monotonic()
            rejects: Counter[str] = Counter()
            try:
                while not self._stop.is_set():
                    port = self.port
                    data = port.read(max(1, min(port.in_waiting, 4096)))
                    if not data:
                        if not woke and self.samples == 0 and (
                                time.monotonic() - opened > SILENCE_BEFORE_WAKE_S):
                            self._wake()  # a silent device may be a teapot waiting for a byte
                            woke = True
                        continue
                    self.packets += 1
                    t_ns = time.time_ns()
                    for s in self.channel.feed(data, t_ns, self.name, rejects):
                        self.protocol = self.channel.protocol
                        self.emit(s)
                    self.merge_rejects(rejects)
                    rejects.clear()
            except (serial.SerialException, OSError, TypeError, AttributeError):
                # unplugged (a pty's other end closed, a USB adapter pulled): reopen it
                self.disconnects += 1
            finally:
                self.connected = False
                try:
                    if self.port is not None:
                        self.port.close()
                except Exception:
                    pass
                self.port = None
            self._stop.wait(RECONNECT_INTERVAL_S)


class ReplaySource(Source):
    """Plays ``DEVICE_SAMPLE_TOPIC`` of a session log back at recorded speed."""

    kind = "replay"

    def __init__(self, spec: SourceSpec, sink: Sink, config: TrackerConfig,
                 protocol: str | None, speed: float = 1.0) -> None:
        super().__init__(sink, config, protocol)
        self.path = Path(spec.path)
        if not self.path.is_file():
            raise SourceError(f"no such session log: {self.path}")
        if not speed > 0:
            raise SourceError("replay speed must be positive")
        self.speed = speed
        self.name = f"replay:{self.path}"
        self.connected = True

    def run(self) -> None:
        from mcap.reader import make_reader

        t0_log: int | None = None
        t0_mono = time.monotonic()
        with open(self.path, "rb") as f:
            try:
                reader = make_reader(f)
                messages = reader.iter_messages(topics=[DEVICE_SAMPLE_TOPIC])
                for _schema, _channel, message in messages:
                    if self._stop.is_set():
                        return
                    self.packets += 1
                    if len(message.data) > MAX_DATAGRAM_BYTES:
                        self.reject("oversized")
                        continue
                    try:
                        s = DeviceSample.from_json_dict(json.loads(message.data))
                    except (ValueError, RecursionError):
                        self.reject("bad_record")
                        continue
                    if t0_log is None:
                        t0_log = message.log_time
                    due = t0_mono + (message.log_time - t0_log) * 1e-9 / self.speed
                    wait = due - time.monotonic()
                    if wait > 0 and self._stop.wait(wait):
                        return
                    self.protocol = s.protocol
                    self.emit(s)
            except Exception:  # a truncated or corrupt log ends the replay, it does not crash
                self.reject("bad_log")
        self.finished = True


class SimSource(Source):
    """A smooth scripted motion at ``rate_hz``: the demo source."""

    kind = "sim"

    def __init__(self, sink: Sink, config: TrackerConfig, rate_hz: float = 100.0) -> None:
        super().__init__(sink, config, None)
        self.rate_hz = rate_hz
        self.protocol = "sim"
        self.name = "sim"
        self.connected = True

    def run(self) -> None:
        from devices.examples import motion

        t0 = time.monotonic()
        k = 0
        period = 1.0 / self.rate_hz
        while not self._stop.is_set():
            k += 1
            due = t0 + k * period
            wait = due - time.monotonic()
            if wait > 0 and self._stop.wait(wait):
                return
            t_s = time.monotonic() - t0
            self.packets += 1
            self.emit(DeviceSample(t_ns=time.time_ns(), sender="sim", protocol="sim",
                                   device_t_ns=int(t_s * 1e9), quat_wxyz=motion(t_s)))


class NoSource(Source):
    kind = "none"

    def start(self) -> None:
        pass


def open_source(name: str, sink: Sink, config: TrackerConfig, protocol: str | None = None,
                replay_speed: float = 1.0) -> Source:
    spec = parse_source(name)
    src: Source
    if spec.kind == "udp":
        src = UdpSource(spec, sink, config, protocol)
    elif spec.kind == "serial":
        src = SerialSource(spec, sink, config, protocol)
    elif spec.kind == "replay":
        src = ReplaySource(spec, sink, config, protocol, speed=replay_speed)
    elif spec.kind == "sim":
        src = SimSource(sink, config)
    else:
        src = NoSource(sink, config, None)
    return src


__all__ = ["Channel", "SenderInfo", "Source", "SourceError", "SourceSpec", "open_source",
           "parse_source"]
