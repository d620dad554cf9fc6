"""Every supported format by name, parser construction, and auto-detection.

``make_parser(name, transport)`` gives an object with ``feed(bytes, t_ns, sender) -> Parsed``:
a datagram parser for ``udp`` (each datagram on its own) or a stream framer for ``serial``.
``Detector`` feeds the first packets to every candidate and locks onto the format that decodes
plausible samples (a near-unit quaternion or sane raw sensors) first; ``--protocol`` skips it.
"""

from __future__ import annotations

import functools
import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from devices import quat as Q
from devices.parsers import binary, jsonfmt, osc, text
from devices.parsers.base import QUAT_ORDERS, Parsed, Parser, Reject
from devices.samples import DeviceSample

__all__ = ["PROTOCOLS", "Detector", "Parsed", "Parser", "ParserOptions", "ProtocolSpec",
           "make_parser", "plausible"]


@dataclass(frozen=True)
class ParserOptions:
    order: str | None = None  # None: the protocol's documented default
    hyperimu_sensors: tuple[str, ...] = ("rotation_vector",)


class FnParser:
    """A pure datagram function as a Parser; the last guard so no exception ever escapes."""

    def __init__(self, name: str, fn: Callable[[bytes, int, str], Parsed]) -> None:
        self.name = name
        self.fn = fn

    def reset(self) -> None:
        pass

    def feed(self, data: bytes, t_ns: int, sender: str) -> Parsed:
        try:
            return self.fn(data, t_ns, sender)
        except Exception:  # a bug must cost one packet, never the reader thread
            return Parsed(rejects=["internal_error"])


class GuardedParser:
    def __init__(self, inner: Parser) -> None:
        self.inner = inner
        self.name = inner.name

    def reset(self) -> None:
        self.inner.reset()

    def feed(self, data: bytes, t_ns: int, sender: str) -> Parsed:
        try:
            return self.inner.feed(data, t_ns, sender)
        except Exception:
            self.inner.reset()
            return Parsed(rejects=["internal_error"])


@dataclass(frozen=True)
class ProtocolSpec:
    name: str
    transports: frozenset[str]
    build: Callable[[str, ParserOptions], Parser]  # (transport, options) -> parser
    default_order: str | None = None  # set for formats whose quaternion order is positional
    summary: str = ""
    start_bytes: bytes = b""  # sent to a serial device after opening (teapot needs one)
    family: str = "text"  # json | osc | text | binary: lets detection skip hopeless parsers


def _dgram(name: str, fn: Callable[..., Parsed], ordered: bool = False
           ) -> Callable[[str, ParserOptions], Parser]:
    def build(transport: str, opts: ParserOptions) -> Parser:
        if ordered and opts.order not in (None, "wxyz"):  # "wxyz" is the function's default
            # C-level, no extra frame (a partial with a keyword builds a dict per call, so
            # the default order calls the function itself)
            return FnParser(name, functools.partial(fn, order=opts.order))
        return FnParser(name, fn)
    return build


def _lines(name: str, make_fn: Callable[[ParserOptions], text.LineFn]
           ) -> Callable[[str, ParserOptions], Parser]:
    def build(transport: str, opts: ParserOptions) -> Parser:
        return GuardedParser(text.LineParser(name, make_fn(opts), stream=transport == "serial"))
    return build


def _framer(cls: type) -> Callable[[str, ParserOptions], Parser]:
    def build(transport: str, opts: ParserOptions) -> Parser:
        return GuardedParser(cls())
    return build


def _json_lines_build(transport: str, opts: ParserOptions) -> Parser:
    order = opts.order or "wxyz"

    def line(data: bytes, t_ns: int, sender: str) -> DeviceSample | None:
        p = jsonfmt.parse_plain_json(data, t_ns, sender, order=order)
        if p.rejects:
            raise Reject(p.rejects[0])
        return p.samples[0] if p.samples else None

    if transport == "serial":
        return GuardedParser(text.LineParser("json", line, stream=True))
    if order == "wxyz":  # parse_plain_json's default: no partial (see _dgram)
        return FnParser("json", jsonfmt.parse_plain_json)
    return FnParser("json", functools.partial(jsonfmt.parse_plain_json, order=order))


UDP = frozenset({"udp"})
SERIAL = frozenset({"serial"})
BOTH = frozenset({"udp", "serial"})

# Order matters: it is the detection priority when two formats decode the same bytes equally.
PROTOCOLS: dict[str, ProtocolSpec] = {s.name: s for s in (
    ProtocolSpec("zigsim-json", UDP, _dgram("zigsim-json", jsonfmt.parse_zigsim_json),
                 summary="ZIG SIM, JSON mode", family="json"),
    ProtocolSpec("sensagram", UDP, _dgram("sensagram", jsonfmt.parse_sensagram),
                 summary="SensaGram, JSON per Android sensor event", family="json"),
    ProtocolSpec("zigsim-osc", UDP, _dgram("zigsim-osc", osc.parse_zigsim_osc),
                 summary="ZIG SIM, OSC mode", family="osc"),
    ProtocolSpec("gyrosc", UDP, _dgram("gyrosc", osc.parse_gyrosc, ordered=True),
                 default_order="wxyz", summary="GyrOSC (/gyrosc/quat)", family="osc"),
    ProtocolSpec("ngimu", UDP, _dgram("ngimu", osc.parse_ngimu),
                 summary="x-io NGIMU OSC (/quaternion w,x,y,z)", family="osc"),
    ProtocolSpec("sensors2osc", UDP, _dgram("sensors2osc", osc.parse_sensors2osc),
                 summary="Sensors2OSC (/rotationvector)", family="osc"),
    ProtocolSpec("sensorstream", UDP, _lines("sensorstream", lambda o:
                                             text.parse_sensorstream_line),
                 summary="Sensorstream IMU+GPS CSV"),
    ProtocolSpec("teapot", SERIAL, _framer(binary.TeapotFramer),
                 summary="MPU6050 DMP teapot frames", family="binary",
                 start_bytes=binary.TeapotFramer.start_bytes),
    ProtocolSpec("wt901", SERIAL, _framer(binary.Wt901Framer),
                 summary="WitMotion WT901 binary frames", family="binary"),
    ProtocolSpec("bno08x-rvc", SERIAL, _framer(binary.Bno08xRvcFramer),
                 summary="BNO08x UART-RVC frames", family="binary"),
    ProtocolSpec("ximu3", BOTH, _lines("ximu3", lambda o: text.parse_ximu3_line),
                 summary="x-IMU3 ASCII (Q,ts,w,x,y,z / I,...)"),
    ProtocolSpec("adafruit", BOTH, _lines("adafruit", lambda o: text.parse_adafruit_line),
                 summary="Adafruit BNO055/AHRS text lines"),
    ProtocolSpec("json", BOTH, _json_lines_build, default_order="wxyz",
                 summary="plain JSON quaternion, one object per datagram or line", family="json"),
    ProtocolSpec("csv", BOTH, _lines("csv", lambda o: text.make_csv_line(o.order or "wxyz")),
                 default_order="wxyz", summary="plain CSV quaternion [t,]w,x,y,z"),
    ProtocolSpec("hyperimu", UDP, _lines("hyperimu", lambda o:
                                         text.HyperImuLines(o.hyperimu_sensors)),
                 summary="HyperIMU CSV"),
)}


def protocols_for(transport: str) -> list[str]:
    return [n for n, s in PROTOCOLS.items() if transport in s.transports]


def make_parser(name: str, transport: str, options: ParserOptions | None = None) -> Parser:
    spec = PROTOCOLS.get(name)
    if spec is None:
        raise ValueError(f"unknown protocol {name!r} (known: {', '.join(PROTOCOLS)})")
    if transport not in spec.transports:
        raise ValueError(f"protocol {name!r} does not run over {transport}")
    opts = options or ParserOptions()
    if opts.order is not None and opts.order not in QUAT_ORDERS:
        raise ValueError(f"unknown quaternion order {opts.order!r} (use {', '.join(QUAT_ORDERS)})")
    return spec.build(transport, opts)


def plausible(s: DeviceSample) -> bool:
    """Would a real device have sent this? Used to choose between formats, not to filter."""
    if s.quat_wxyz is not None:
        return Q.near_unit(s.quat_wxyz)
    ok = False
    if s.accel_g is not None:
        a = math.sqrt(sum(c * c for c in s.accel_g))
        if not (math.isfinite(a) and a < 16.0):
            return False
        ok = True
    if s.gyro_dps is not None:
        if not all(math.isfinite(c) and abs(c) < 4000.0 for c in s.gyro_dps):
            return False
        ok = True
    return ok


@dataclass
class Detector:
    """Locks onto the first format that yields ``needed`` plausible samples, ahead of all others.

    Until then every candidate sees every packet (streams: the same bytes). Packets that no
    candidate can decode count as one ``undetected`` reject each; the samples of packets that
    some candidate decodes are held (at most 8 packets) and the winner's are delivered when it
    wins, so detection loses no sample.
    """

    transport: str
    options_for: Callable[[str], ParserOptions] = field(default=lambda name: ParserOptions())
    candidates: Sequence[str] | None = None
    needed: int = 2
    chosen: str | None = None
    parser: Parser | None = None

    def __post_init__(self) -> None:
        names = list(self.candidates or protocols_for(self.transport))
        self._parsers = {n: make_parser(n, self.transport, self.options_for(n)) for n in names}
        self._scores = dict.fromkeys(names, 0)
        self._families = {n: PROTOCOLS[n].family for n in names}
        self._pending: deque[dict[str, list[DeviceSample]]] = deque(maxlen=8)

    def feed(self, data: bytes, t_ns: int, sender: str) -> Parsed:
        if self.parser is not None:
            return self.parser.feed(data, t_ns, sender)
        outs = {}
        if self.transport == "udp":
            # Cheap screening so a flood of garbage costs microseconds per datagram: JSON
            # starts with a brace, OSC with '/' or '#bundle', the text formats are ASCII.
            first = data.lstrip()[:1]
            families = set()
            if first in (b"{", b"["):
                families.add("json")
            if first in (b"/", b"#"):
                families.add("osc")
            if data.isascii():
                families.add("text")
            if not families:
                return Parsed(rejects=["undetected"])
        for name, p in self._parsers.items():
            if self.transport == "udp" and self._families[name] not in families:
                continue
            out = p.feed(data, t_ns, sender)
            outs[name] = out
            good = sum(1 for s in out.samples if plausible(s))
            bad = len(out.samples) - good
            self._scores[name] = max(0, self._scores[name] + good - bad)
        best = max(self._scores, key=lambda n: self._scores[n])  # first on ties: the priority
        top = self._scores[best]
        runner_up = max((v for n, v in self._scores.items() if n != best), default=0)
        # A format that decodes everything another one does (CSV quaternions also read as a
        # HyperIMU timestamp + rotation vector) would tie for ever: after a while, priority wins.
        if top >= self.needed and (top > runner_up or top >= 3 * self.needed):
            self.chosen, self.parser = best, self._parsers[best]
            self._parsers = {}
            cur = outs.get(best, Parsed())
            held = [s for entry in self._pending for s in entry.get(best, [])]
            self._pending.clear()
            return Parsed(samples=held + cur.samples, rejects=cur.rejects, ignored=cur.ignored)
        if any(o.samples for o in outs.values()):
            # Hold the candidates' samples: once a format wins, its samples from the packets
            # that decided it are delivered too, so detection loses nothing.
            if len(self._pending) == self._pending.maxlen:
                self._pending.popleft()
                dropped = Parsed(rejects=["undetected"])
            else:
                dropped = Parsed(ignored=1)
            self._pending.append({n: o.samples for n, o in outs.items() if o.samples})
            return dropped
        return Parsed(rejects=["undetected"])
