"""Tracker bridge benchmark: latency, loss and CPU at 1 kHz, parser throughput, flood cost.

    .venv/bin/python benchmarks/tracker.py [--seconds 10] [--flood-rate 50000]

1. A sender in a second process sends plain-JSON quaternions over loopback at 1 kHz for
   ``--seconds`` with its send time (ns) in every packet. The bridge (``open_tracker``, format
   auto-detected) publishes each one; we print send->available and arrival->available latency
   (p50/p99), samples lost and the reader thread's CPU share of one core (over the sender's
   sending time) and per datagram. Baseline in the same run (before and after the bridge): a
   bare loop of the same blocking recvfrom + json.loads on the same traffic (the kernel +
   wake-up + decode floor); the floor: the recvfrom alone. Printed: the bridge's own Python
   cost per datagram (bridge - baseline) and the shares of floor, decode and bridge. On a busy
   machine most of a datagram's CPU is cache refill after the wake-up (the bare loop's
   json.loads costs several times its warm cost), so per-datagram figures vary with the load:
   compare the bridge with the baseline of the same run. ``--sections 1`` runs only this.
2. Parser throughput per format on one core (packets/s), with ``json.loads`` of a ZIG SIM
   packet as the same-run baseline.
3. A CPU-bound stand-in frame loop (fixed Python work + ``tracker.latest()`` per frame) with the
   1 kHz sender: median/p95 frame time unflooded, then while a third process floods the port
   with ``--flood-rate`` garbage datagrams/s, and, to separate the flooder's own CPU use on this
   2-core machine from the bridge's, while the flood goes to a port nobody reads.
Goals (issue 4): p99 < 1 ms, no sample lost, bridge CPU < 5 % of a core, frame time within 10 %.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import socket
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


from devices import open_tracker
from devices.config import TrackerConfig
from devices.examples import encode, motion
from devices.parsers import PROTOCOLS, make_parser
from devices.samples import DeviceSample


# --- helper processes -----------------------------------------------------------------------
def run_sender(port: int, rate_hz: float, seconds: float) -> None:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    period = 1.0 / rate_hz
    n = int(rate_hz * seconds)
    t0 = time.perf_counter()
    sent = 0
    for k in range(n):
        due = t0 + k * period
        while True:
            wait = due - time.perf_counter()
            if wait <= 0:
                break
            time.sleep(wait if wait > 0.0005 else 0)  # sleep, then yield for the last 0.5 ms
        w, x, y, z = motion(k * period)
        pkt = json.dumps({"t_ns": time.time_ns(), "seq": k, "w": w, "x": x, "y": y, "z": z})
        s.sendto(pkt.encode(), ("127.0.0.1", port))
        sent += 1
    with contextlib.suppress(BrokenPipeError):
        print(json.dumps({"sent": sent, "elapsed_s": time.perf_counter() - t0}), flush=True)


def run_flood(ports: list[int], rate_hz: float, seconds: float) -> None:
    """Send garbage at rate_hz to ports[target]; the target (or -1: pause) comes on stdin."""
    import select

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rng = random.Random(7)
    pool = [rng.randbytes(rng.randrange(20, 200)) for _ in range(4096)]
    batch = 250  # bursts with sleeps between them keep the rate per 5 ms
    target = -1
    sent = {p: 0 for p in ports}
    busy_s = {p: 0.0 for p in ports}
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        if select.select([sys.stdin], [], [], 0)[0]:
            line = sys.stdin.readline()
            if not line:
                break
            target = int(line)
        if target < 0:
            time.sleep(0.005)
            continue
        port = ports[target]
        t0 = time.perf_counter()
        for i in range(batch):
            with contextlib.suppress(OSError):
                s.sendto(pool[(sent[port] + i) & 4095], ("127.0.0.1", port))
        sent[port] += batch
        wait = batch / rate_hz - (time.perf_counter() - t0)
        if wait > 0:
            time.sleep(wait)
        busy_s[port] += time.perf_counter() - t0
    print(json.dumps({str(p): sent[p] / busy_s[p] if busy_s[p] else 0.0 for p in ports}),
          flush=True)


def spawn(role: str, port: int | str, rate: float, seconds: float) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, __file__, "--role", role, "--port", str(port),
                             "--rate", str(rate), "--seconds", str(seconds)],
                            stdout=subprocess.PIPE, stdin=subprocess.PIPE, text=True)


def pct(values: list[float], p: float) -> float:
    v = sorted(values)
    return v[min(len(v) - 1, round(p / 100 * (len(v) - 1)))]


# --- 1. latency, loss, CPU ------------------------------------------------------------------
def baseline_latency(seconds: float, decode: bool = True) -> tuple[list[float], float, float]:
    """The same blocking recvfrom the bridge uses (no timeout: one syscall per datagram), then
    json.loads: the kernel + wake-up + decode floor. ``decode=False``: the recvfrom alone, what
    any Python receiver on this machine pays before doing anything with a datagram. CPU is
    this thread's, over the sender's sending time (the bridge's figure is measured the same
    way)."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    port = rx.getsockname()[1]
    lat: list[float] = []
    proc = spawn("sender", port, 1000, seconds)
    done: list[str] = []

    def wake_when_done() -> None:  # the receive loop blocks: an empty datagram ends it
        done.append(proc.communicate()[0])
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as w:
            w.sendto(b"", ("127.0.0.1", port))

    waiter = threading.Thread(target=wake_when_done, daemon=True)
    waiter.start()
    cpu0 = time.thread_time()
    while True:
        data, _ = rx.recvfrom(65536)
        if not data:
            break
        if decode:
            now = time.time_ns()
            lat.append((now - json.loads(data)["t_ns"]) / 1000)
        else:
            lat.append(0.0)
    cpu = time.thread_time() - cpu0
    waiter.join()
    rx.close()
    elapsed = json.loads(done[0])["elapsed_s"]
    return lat, cpu / elapsed, cpu / max(1, len(lat))


def bridge_run(seconds: float) -> dict[str, float]:
    cfg = TrackerConfig(accept_unpaired=True)
    published: list[tuple[DeviceSample, int]] = []
    keep = published.append

    def hook(s, o, published_ns):  # reader thread: one append, like the baseline's per packet
        keep((s, published_ns))

    with open_tracker("udp:127.0.0.1:0", config=cfg, on_publish=hook) as t:
        cpu0 = t.stats["cpu_s"] or 0.0
        w0 = time.monotonic()
        proc = spawn("sender", t.source.port, 1000, seconds)
        out, _ = proc.communicate()
        time.sleep(0.2)
        wall = time.monotonic() - w0
        st = t.stats
        cpu = (st["cpu_s"] or 0.0) - cpu0
    sent = json.loads(out)["sent"]
    elapsed = json.loads(out)["elapsed_s"]
    send_lat = [ns - (s.device_t_ns or 0) for s, ns in published]
    arrival_lat = [ns - s.t_ns for s, ns in published]
    seen = {s.device_t_ns for s, _ in published}
    return {
        "sent": sent, "published": len(seen), "lost": sent - len(seen),
        "send_p50_us": statistics.median(send_lat) / 1000,
        "send_p99_us": pct(send_lat, 99) / 1000,
        "arrival_p50_us": statistics.median(arrival_lat) / 1000,
        "arrival_p99_us": pct(arrival_lat, 99) / 1000,
        # over the sender's sending time, like the baseline (the thread sleeps otherwise)
        "cpu_share": cpu / elapsed, "cpu_per_packet_s": cpu / max(1, st["packets"]),
        "cpu_share_wall": cpu / wall, "protocol": st["protocol"],
        "rejected": st["rejected"],
    }


def warm_cost(n: int = 20_000) -> tuple[float, float]:
    """Back to back in one process (caches warm, no socket): the bridge's decode + process +
    publish per datagram on the sender's packets, and json.loads of the same packets."""
    from collections import Counter

    from devices.sources import Channel
    from devices.tracker import Tracker

    pkts = []
    for k in range(n):
        w, x, y, z = motion(k * 0.001)
        pkts.append(json.dumps({"t_ns": 10**18 + k * 10**6, "seq": k, "w": w, "x": x, "y": y,
                                "z": z}).encode())
    cfg = TrackerConfig(accept_unpaired=True)
    tracker = Tracker("none", config=cfg)
    ch = Channel("udp", "json", cfg)
    rejects: Counter[str] = Counter()
    sink = tracker._on_sample
    t = time.thread_time()
    for k, d in enumerate(pkts):
        for smp in ch.feed(d, k, "bench", rejects):
            sink(smp)
    bridge = (time.thread_time() - t) / n
    assert tracker.accepted == n, (tracker.accepted, rejects)
    t = time.thread_time()
    for d in pkts:
        json.loads(d)
    return bridge, (time.thread_time() - t) / n


# --- 2. parser throughput -------------------------------------------------------------------
def parser_throughput(n: int = 3000) -> tuple[float, list[tuple[str, str, float]]]:
    pkt = encode("zigsim-json", motion(0.3))
    t = time.perf_counter()
    for _ in range(n):
        json.loads(pkt)
    base = n / (time.perf_counter() - t)
    rows = []
    for name, spec in PROTOCOLS.items():
        for transport in sorted(spec.transports):
            pkts = [encode(name, motion(k * 0.01), k, 10 + k * 0.01) for k in range(n)]
            p = make_parser(name, transport)
            t = time.perf_counter()
            got = 0
            for k, d in enumerate(pkts):
                got += len(p.feed(d, k, "bench").samples)
            rate = n / (time.perf_counter() - t)
            assert got >= n - 1, (name, transport, got)
            rows.append((name, transport, rate))
    return base, rows


# --- 3. frame time under a garbage flood ----------------------------------------------------
def frame_loop(tracker, seconds: float) -> list[float]:
    """A stand-in for the player's frame: fixed pure-Python work, then read the tracker."""
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t = time.perf_counter()
        acc = 0.0
        for i in range(20_000):  # about the Python work of a real frame (a few ms)
            acc += i * 0.5
        tracker.latest()
        _ = tracker.state
        times.append((time.perf_counter() - t) * 1000)
    return times


def flood_run(seconds: float, flood_rate: float, rounds: int = 8,
              isolate: bool = False) -> dict[str, float]:
    """Conditions interleaved in short rounds (A B C A B C ...) so that the load other programs
    put on this shared machine drifts over all three alike."""
    cfg = TrackerConfig(accept_unpaired=True)
    with open_tracker("udp:127.0.0.1:0", config=cfg, isolate=isolate) as t:
        port = t.port if isolate else t.source.port
        unread = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        unread.bind(("127.0.0.1", 0))
        unread.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        sender = spawn("sender", port, 1000, 3 * seconds + 6)
        flood = spawn("flood", f"{unread.getsockname()[1]},{port}", flood_rate,
                      3 * seconds + 6)
        assert flood.stdin is not None
        time.sleep(1.5)
        per: dict[str, list[float]] = {"base": [], "unread": [], "flood": []}
        round_meds: dict[str, list[float]] = {k: [] for k in per}
        rej0 = t.stats.get("rejected", 0)
        for _ in range(rounds):
            for name, target in (("base", -1), ("unread", 0), ("flood", 1)):
                flood.stdin.write(f"{target}\n")
                flood.stdin.flush()
                time.sleep(0.05)  # let the flood reach its rate
                times = frame_loop(t, seconds / rounds)
                per[name] += times
                round_meds[name].append(statistics.median(times))
        flood.stdin.write("-1\n")
        flood.stdin.flush()
        st = t.stats
        flood.stdin.close()
        assert flood.stdout is not None
        rates = json.loads(flood.stdout.read())
        flood.wait()
        sender.kill()
    res = {f"{k}_med_ms": statistics.median(v) for k, v in per.items()}
    res.update({f"{k}_p95_ms": pct(v, 95) for k, v in per.items()})
    res["flood_rate"] = rates[str(port)]
    res["unread_rate"] = rates[str(unread.getsockname()[1])]
    res["flood_rejected"] = st.get("rejected", 0) - rej0
    res["state_after"] = st["state"]
    # paired per-round ratios: robust to load drift between rounds
    res["ratio_flood"] = statistics.median(
        f / b for f, b in zip(round_meds["flood"], round_meds["base"], strict=True))
    res["ratio_unread"] = statistics.median(
        f / b for f, b in zip(round_meds["unread"], round_meds["base"], strict=True))
    # the quietest round of each condition: on a shared machine the least disturbed figure
    res["best_flood"] = min(round_meds["flood"]) / min(round_meds["base"])
    res["best_unread"] = min(round_meds["unread"]) / min(round_meds["base"])
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--flood-rate", type=float, default=50_000)
    ap.add_argument("--flood-seconds", type=float, default=4.0)
    ap.add_argument("--sections", default="123",
                    help="which sections to run, e.g. 1 or 13 (default: all)")
    ap.add_argument("--role", choices=["sender", "flood"], help=argparse.SUPPRESS)
    ap.add_argument("--port", dest="port_list", help=argparse.SUPPRESS)
    ap.add_argument("--rate", type=float, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role == "sender":
        run_sender(int(args.port_list), args.rate, args.seconds)
        return 0
    if args.role == "flood":
        run_flood([int(p) for p in str(args.port_list).split(",")], args.rate, args.seconds)
        return 0

    load = os.getloadavg()[0]
    print(f"machine: {os.cpu_count()} cores, load average {load:.1f} at start")
    if "1" in args.sections:
        print(f"\n1. 1 kHz over loopback for {args.seconds:.0f} s")
        # The baseline runs before and after the bridge (load on a shared machine drifts);
        # the floor (recvfrom alone) once before.
        base_s = min(args.seconds, 3.0) / 2
        _, floor_cpu, floor_pkt = baseline_latency(base_s, decode=False)
        base_a, cpu_a, pkt_a = baseline_latency(base_s)
        r = bridge_run(args.seconds)
        base_b, cpu_b, pkt_b = baseline_latency(base_s)
        base = base_a + base_b
        base_cpu, base_pkt = (cpu_a + cpu_b) / 2, (pkt_a + pkt_b) / 2
        b50, b99 = statistics.median(base), pct(base, 99)
        print(f"   floor (bare blocking recvfrom, nothing else): CPU {100 * floor_cpu:.2f} % of a "
              f"core ({1e6 * floor_pkt:.1f} us per datagram)   <- the kernel's wake-up and "
              "one syscall, what any Python receiver here pays")
        print(f"   baseline (bare blocking recvfrom + json.loads), before / after the bridge: "
              f"CPU {100 * cpu_a:.2f} / {100 * cpu_b:.2f} % of a core, mean "
              f"{1e6 * base_pkt:.1f} us per datagram; send->received p50 {b50:7.1f} us  "
              f"p99 {b99:7.1f} us")
        print(f"   bridge ({r['protocol']}):   send->available p50 {r['send_p50_us']:7.1f} us  "
              f"p99 {r['send_p99_us']:7.1f} us  ({r['send_p50_us'] / b50:.2f}x / "
              f"{r['send_p99_us'] / b99:.2f}x baseline)")
        print(f"   arrival->available (decode + process + publish): p50 "
              f"{r['arrival_p50_us']:.1f} us  p99 {r['arrival_p99_us']:.1f} us   "
              "goal p99 < 1000 us")
        print(f"   samples sent {r['sent']}, published {r['published']}, lost {r['lost']} "
              f"(goal 0); rejected {r['rejected']}")
        print(f"   bridge thread CPU: {100 * r['cpu_share']:.2f} % of one core (goal < 5 %), "
              f"{r['cpu_share'] / base_cpu:.2f}x the baseline, "
              f"{r['cpu_share'] / floor_cpu:.2f}x the floor; "
              f"{1e6 * r['cpu_per_packet_s']:.1f} us per datagram "
              f"({100 * r['cpu_share_wall']:.2f} % over the whole run incl. start-up)")
        own_us = 1e6 * (r["cpu_per_packet_s"] - base_pkt)
        print(f"   the bridge's own Python cost (bridge - baseline): {own_us:.1f} us per "
              f"datagram = {own_us / 10:.2f} % of a core at 1 kHz; beyond the floor: "
              f"{1e6 * (r['cpu_per_packet_s'] - floor_pkt):.1f} us "
              f"({1e6 * (r['cpu_per_packet_s'] - floor_pkt) / 10:.2f} %)")
        warm_bridge, warm_json = warm_cost()
        print(f"   warm, back to back in one process: bridge decode + process + publish "
              f"{1e6 * warm_bridge:.1f} us, json.loads {1e6 * warm_json:.1f} us per datagram "
              "(at 1 kHz the thread sleeps between datagrams and each one starts cold)")
        print(f"   of the bridge's {100 * r['cpu_share']:.2f} %: {100 * floor_cpu:.2f} % floor "
              f"(kernel + wake-up), {100 * (base_cpu - floor_cpu):.2f} % a bare json.loads, "
              f"{own_us / 10:.2f} % the rest of the bridge; the baseline alone is "
              f"{base_cpu / 0.05:.2f}x the 5 % goal")

    if "2" in args.sections:
        print("\n2. parser throughput, packets/s on one core")
        jbase, rows = parser_throughput()
        print(f"   baseline json.loads of a ZIG SIM packet: {jbase:10.0f} /s")
        for name, transport, rate in rows:
            print(f"   {name:<13} {transport:<6} {rate:10.0f} /s  ({rate / jbase:.2f}x "
                  f"baseline, {rate / 1000:.0f}x a 1 kHz stream)")

    for isolate in (False, True) if "3" in args.sections else ():
        mode = "child process (isolate=True)" if isolate else "reader thread (default)"
        print(f"\n3{'b' if isolate else 'a'}. stand-in frame loop, bridge in a {mode}: "
              f"{args.flood_seconds:.0f} s per condition in 8 interleaved rounds, 1 kHz on")
        f = flood_run(args.flood_seconds, args.flood_rate, isolate=isolate)
        print(f"   unflooded:                          median {f['base_med_ms']:.3f} ms  "
              f"p95 {f['base_p95_ms']:.3f} ms")
        print(f"   flood to an unread port ({f['unread_rate']:.0f}/s): median "
              f"{f['unread_med_ms']:.3f} ms  p95 {f['unread_p95_ms']:.3f} ms  round ratio "
              f"{f['ratio_unread']:.2f}x, best rounds {f['best_unread']:.2f}x"
              "   <- the flooder's own CPU on this 2-core machine")
        print(f"   flood into the bridge ({f['flood_rate']:.0f}/s):  median "
              f"{f['flood_med_ms']:.3f} ms  p95 {f['flood_p95_ms']:.3f} ms  round ratio "
              f"{f['ratio_flood']:.2f}x, best rounds {f['best_flood']:.2f}x   goal within 1.10x")
        print(f"   {f['flood_rejected']} garbage datagrams counted as rejected; tracker state "
              f"{f['state_after']} at the end")
    print(f"\nload average at end {os.getloadavg()[0]:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
