"""The bridge in a child process: same API, orientation through shared memory."""

from __future__ import annotations

import socket

import pytest

from devices import SourceError, TrackerState, open_tracker
from devices import quat as Q
from devices.config import Pairing, TrackerConfig
from devices.examples import encode, motion


def test_isolated_udp_tracker_has_the_same_api(wait_for):
    cfg = TrackerConfig(accept_unpaired=True)
    with open_tracker("udp:127.0.0.1:0", config=cfg, isolate=True) as t:
        assert t.state is TrackerState.WAITING and t.latest() is None
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for i in range(30):
            tx.sendto(encode("ngimu", motion(i * 0.01), i, 5 + i * 0.01), ("127.0.0.1", t.port))
            tx.sendto(b"\xffgarbage", ("127.0.0.1", t.port))
        assert wait_for(lambda: t.stats.get("received", 0) == 30, 10.0)
        assert t.state is TrackerState.LIVE
        assert Q.near_unit(t.latest().quat_wxyz, 1e-9)
        st = t.stats
        assert st["protocol"] == "ngimu" and st["rejected"] >= 30 and st["isolated"]
        assert st["sender"] == f"127.0.0.1:{tx.getsockname()[1]}"
        assert [s.protocol for s in t.senders()] == ["ngimu"]
        raw = []
        assert wait_for(lambda: len(raw.__iadd__(t.drain_samples()) or raw) >= 30, 10.0)
        assert [s.device_t_ns for s in raw] == sorted(s.device_t_ns for s in raw)
        t.calibrate()
        assert wait_for(lambda: t.stats.get("calibrations") == 1, 10.0)
        t.set_pairing(Pairing(address="127.0.0.9"))
        before = t.stats["rejected_by_reason"].get("unpaired_sender", 0)
        # the pairing reaches the child through its command pipe, the datagrams through the
        # socket: which arrives first is not defined, so keep sending until one is refused
        sent = [0]

        def refused() -> bool:
            if sent[0] % 10 == 0:  # one datagram per 50 ms
                tx.sendto(encode("ngimu", motion(1.0), 99, 9.0), ("127.0.0.1", t.port))
            sent[0] += 1
            return t.stats["rejected_by_reason"].get("unpaired_sender", 0) > before

        assert wait_for(refused, 10.0)
        received = t.stats["received"]
        tx.sendto(encode("ngimu", motion(1.0), 100, 9.1), ("127.0.0.1", t.port))
        assert wait_for(lambda: t.stats["rejected_by_reason"].get("unpaired_sender", 0)
                        > before + 1, 10.0)
        assert t.stats["received"] == received  # nothing from the unpaired sender got in
    assert t.state is TrackerState.NONE


def test_isolated_open_errors_are_source_errors():
    with pytest.raises(SourceError):
        open_tracker("sim", protocol="nope", isolate=True, config=TrackerConfig())
    with pytest.raises(SourceError):
        open_tracker("tcp:5", isolate=True, config=TrackerConfig())
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    with pytest.raises(SourceError, match="cannot listen"):
        open_tracker(f"udp:127.0.0.1:{busy.getsockname()[1]}", isolate=True,
                     config=TrackerConfig())
