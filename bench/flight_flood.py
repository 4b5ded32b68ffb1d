"""Flight link under a datagram flood: offered datagrams/s vs decisions/s and decision latency.

A real ``python -m flight`` process (rule policy) serves one signed UDP loopback link. A
flooder process sends datagrams at a fixed offered rate from one socket (``junk``: random
bytes that start like a MAVLink 2 frame; ``forged``: well-formed signed frames with a wrong
key, the costlier kind to refuse), while :class:`flight.peer.SimPeer` runs lockstep decisions
on its own socket (re-sending a snapshot every 0.25 s until its command arrives, as the SITL
harness does; a decision without a command after 2 s is missed). Each rate is measured with
the runtime's admission control as shipped (token buckets before any parsing) and with it
opened up (rates 10^7/s), so the JSON shows what the buckets buy.

Reported per point: the flooder's achieved rate, decisions/s, the simulator-side round trip
(snapshot sent -> command received) p50/p99/max, the runtime's own EOMARL_HEALTH
``decision_latency_p99`` (kernel receive time -> command sent), ``rx_rate_limited`` and the
frames it refused after parsing. The deadline a SITL mission allows for a command is 2 s.
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.flight_process import bench_env, start_flight

ROOT = Path(__file__).resolve().parent.parent
KEY = bytes(range(1, 33))

_FLOODER = r"""
import os, socket, sys, time
from interfaces.mavlink.signing import MavLink2Endpoint
from interfaces.mavlink.generated import eomarl as mavlink
port, rate, kind, seconds = int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], float(sys.argv[4])
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
if kind == "forged":
    ep = MavLink2Endpoint(os.urandom(32), src_system=99, src_component=1)
    hb = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    pool = [ep.pack(hb) for _ in range(2000)]
else:
    pool = [b"\xfd" + os.urandom(40) for _ in range(2000)]
sent, t0 = 0, time.perf_counter()
end = t0 + seconds
while True:
    now = time.perf_counter()
    if now >= end:
        break
    due = int((now - t0) * rate)
    while sent < due:
        try:
            s.sendto(pool[sent % 2000], ("127.0.0.1", port))
        except OSError:
            pass
        sent += 1
    time.sleep(0.0005)
print(sent / (time.perf_counter() - t0))
"""


def _flight(tmp: Path, key_file: Path, admission: bool) -> tuple[subprocess.Popen, int]:
    cfg = tmp / f"flight-{admission}.toml"
    link = "" if admission else "source_rate_hz = 10000000.0\nsource_burst = 1000000\ntotal_rate_hz = 10000000.0\n"
    cfg.write_text(
        f"[link]\n{link}[housekeeping]\nheartbeat_period_s = 0.5\n"
        '[events]\nbus_min_severity = "CRITICAL"\n[decision]\nlink_timeout_s = 60.0\n'
    )
    proc, _, port = start_flight(key_file, cfg, "--rule-policy", "greedy")
    return proc, port


def _point(tmp: Path, key_file: Path, rate: float, kind: str, admission: bool, seconds: float) -> dict:
    from flight.peer import SimPeer, example_telemetry

    proc, port = _flight(tmp, key_file, admission)
    peer = SimPeer(KEY, ("127.0.0.1", port), sat_id=0)
    flooder = None
    try:
        assert peer.handshake(10.0) is not None
        if rate > 0:
            flooder = subprocess.Popen(
                [sys.executable, "-c", _FLOODER, str(port), str(rate), kind, str(seconds + 1.0)],
                cwd=ROOT,
                env=bench_env(),
                stdout=subprocess.PIPE,
                text=True,
            )
            time.sleep(0.5)  # the flood is on before the first decision
        rtt, missed, seq = [], 0, 0
        t_end = time.perf_counter() + seconds
        t0 = time.perf_counter()
        while time.perf_counter() < t_end:
            seq += 1
            tel = example_telemetry(1000.0 + seq)
            t_send = peer.send_snapshot(tel, seq)
            cmd, deadline = None, t_send + 2.0
            while cmd is None and time.perf_counter() < deadline:  # re-sent every 0.25 s, as SITL does
                cmd = peer.wait_command(seq, timeout_s=min(0.25, max(0.0, deadline - time.perf_counter())))
                if cmd is None and time.perf_counter() < deadline:
                    peer.send_snapshot(tel, seq)
            if cmd is None:
                missed += 1
                continue
            t_cmd = next(t for c, t in peer.commands if c.decision_seq == seq)
            rtt.append(t_cmd - t_send)
        elapsed = time.perf_counter() - t0
        achieved = float(flooder.communicate(timeout=30)[0].strip() or 0) if flooder is not None else 0.0
        peer.wait_for(lambda: False, 0.6)  # one more HEALTH after the flood
        health = peer.health[-1] if peer.health else None
        r = np.asarray(rtt) if rtt else np.zeros(1)
        return {
            "offered_per_s": rate,
            "kind": kind,
            "admission": admission,
            "achieved_per_s": round(achieved),
            "decisions_per_s": round(len(rtt) / elapsed, 1),
            "missed_2s_deadline": missed,
            "rtt_p50_ms": round(float(np.percentile(r, 50)) * 1e3, 3),
            "rtt_p99_ms": round(float(np.percentile(r, 99)) * 1e3, 3),
            "rtt_max_ms": round(float(r.max()) * 1e3, 3),
            "health_decision_latency_p99_ms": None if health is None else round(health.decision_latency_p99_s * 1e3, 3),
            "health_rx_rate_limited": None if health is None else health.rx_rate_limited,
            "health_rx_rejected": None if health is None else health.link.rejected,
        }
    finally:
        if flooder is not None and flooder.poll() is None:
            flooder.kill()
        peer.close()
        proc.terminate()
        proc.wait(15)


def run(quick: bool = False) -> dict:
    from interfaces.mavlink.signing import write_key_file

    rates = [0.0, 10_000.0, 50_000.0] if quick else [0.0, 10_000.0, 50_000.0, 150_000.0]
    seconds = 2.0 if quick else 4.0
    points = []
    with tempfile.TemporaryDirectory(prefix="eomarl-flood-") as tmp:
        key_file = Path(tmp) / "k.key"
        write_key_file(key_file, KEY)
        for kind in ("junk", "forged"):
            for rate in rates:
                if rate == 0 and kind == "forged":
                    continue
                for admission in (True, False):
                    point = _point(Path(tmp), key_file, rate, kind, admission, seconds)
                    print(json.dumps(point), flush=True)
                    points.append(point)
    base = next(p for p in points if p["offered_per_s"] == 0 and p["admission"])
    worst = {a: max((p for p in points if p["admission"] == a), key=lambda p: p["rtt_p99_ms"]) for a in (True, False)}
    return {
        "points": points,
        "summary": {
            "no_flood_decisions_per_s": base["decisions_per_s"],
            "no_flood_rtt_p99_ms": base["rtt_p99_ms"],
            "worst_rtt_p99_ms_with_admission": worst[True]["rtt_p99_ms"],
            "worst_rtt_p99_ms_without_admission": worst[False]["rtt_p99_ms"],
            "deadline_ms": 2000.0,
        },
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
