"""Flight runtime: decision latency telemetry-received -> command-sent, bus throughput, RSS.

A real ``python -m flight`` process (its own OS process, as on board) serves one signed UDP
loopback link; :class:`flight.peer.SimPeer` plays the simulator in this process.

- **lockstep**: ``decisions`` snapshots one at a time (send, wait for the TASK_COMMAND, ACK).
  Reported: the runtime's own latency from the datagram's arrival to the command's send
  (p50/p99/max, from its STOPPED event: ``decision_latency``) and the simulator-side round
  trip (snapshot sent -> command received), the policy latency, and decisions/s.
- **throughput**: ``window`` decisions kept in flight (pipelined) for ``seconds``: decisions/s
  and bus messages/s (6 signed frames per decision: 4 telemetry parts, command, ACK); the
  receive path alone (signed HEARTBEATs sent as fast as one Python sender can: sent/s and
  accepted/s); and the link-layer ceiling in memory (sign + verify + decode of one SAT_STATE).
- **cpu**: the CPU time (``time.thread_time``) of the same receive -> command path in process:
  its cost without the preemption a loaded shared machine adds to the wall-clock numbers.
- **rss**: the flight process's peak RSS (VmHWM) with the rule policy and, when a bundle can
  be exported here (torch + ground.export present), with an ONNX bundle (onnxruntime loaded).

Targets (the flight runtime's latency and memory budget): p99 < 2 ms end to end, RSS < 75 MB.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bench.flight_process import bench_env, start_flight

ROOT = Path(__file__).resolve().parent.parent


def _rss_kib(pid: int, field: str = "VmHWM") -> int | None:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def _start_flight(tmp: Path, key_file: Path, policy_args: list[str], window: int) -> tuple[subprocess.Popen, tuple]:
    cfg = tmp / "flight.toml"
    from ground.bundle_signing import ground_trust, trusted_key_strings  # the bundle's exporter signed it

    cfg.write_text(
        f'[housekeeping]\nlatency_window = {window}\n[events]\nbus_min_severity = "WARNING"\n'
        f"[bundle]\ntrusted_keys = {json.dumps(trusted_key_strings(ground_trust()))}\n"
    )
    proc, host, port = start_flight(key_file, cfg, *policy_args, "--event-log", str(tmp / "events.jsonl"))
    return proc, (host, port)


def _stop_flight(proc: subprocess.Popen, tmp: Path) -> dict:
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=10)
    stopped = [json.loads(x) for x in (tmp / "events.jsonl").read_text().splitlines()]
    return next(e for e in reversed(stopped) if e["name"] == "STOPPED")["stats"]


def _telemetry(n: int):
    from flight.peer import example_telemetry

    return [example_telemetry(1000.0 + 7.0 * (i % 500)) for i in range(n)]


def _lockstep(peer, tels, first_seq: int) -> tuple[np.ndarray, int]:
    rtt = np.empty(len(tels))
    seq = first_seq
    for i, tel in enumerate(tels):
        seq += 1
        t_send = peer.send_snapshot(tel, seq)
        while not peer.commands or peer.commands[-1][0].decision_seq != seq:
            if not peer.poll(1.0):
                raise RuntimeError(f"no command for decision {seq}")
        rtt[i] = peer.commands[-1][1] - t_send
    return rtt, seq


def _pipelined(peer, tels, first_seq: int, seconds: float, window: int) -> tuple[int, float, int]:
    seq = first_seq
    sent: dict[int, float] = {}
    done = 0
    n_cmds = len(peer.commands)
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        while len(sent) < window:
            seq += 1
            sent[seq] = peer.send_snapshot(tels[seq % len(tels)], seq)
        peer.poll(0.5)
        for cmd, _ in peer.commands[n_cmds:]:
            if sent.pop(cmd.decision_seq, None) is not None:
                done += 1
        n_cmds = len(peer.commands)
    elapsed = time.perf_counter() - t0
    peer.wait_for(lambda: False, 0.3)  # drain
    return done, elapsed, seq


def _blast(peer, seconds: float) -> tuple[int, float, int]:
    """Send signed HEARTBEATs as fast as possible; returns (sent, elapsed, rx_accepted before the blast)."""
    from interfaces.mavlink.generated import eomarl as mavlink

    n_health = len(peer.health)
    peer.wait_for(lambda: len(peer.health) > n_health, 3.0)  # a fresh counter reading, then silence
    before = peer.health[-1].link.accepted
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
    sent = 0
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        for _ in range(64):
            peer.endpoint.send(hb)
        sent += 64
    return sent, time.perf_counter() - t0, before


def _cpu_per_decision(n: int) -> dict[str, float]:
    """CPU time (this thread, so preemption by other processes is excluded) of the runtime's whole
    receive -> command path, in process: what the decision costs on an unloaded core."""
    import gc

    from flight.config import FlightConfig, replace
    from flight.peer import example_telemetry
    from flight.rules import GreedyPolicy
    from flight.runtime import FlightRuntime
    from interfaces.mavlink import codec
    from interfaces.mavlink.signing import MavLink2Endpoint, udp_socket

    key = bytes(range(1, 33))
    cfg = replace(FlightConfig(), decision={"telemetry_max_age_s": 1e6})  # datagrams are packed ahead
    rt = FlightRuntime(GreedyPolicy(), sat_id=0, key=key, sock=udp_socket(("127.0.0.1", 0)), config=cfg)
    tx = MavLink2Endpoint(key, src_system=250, src_component=1)
    sink = udp_socket(("127.0.0.1", 0))
    sink.setblocking(False)
    tels = [example_telemetry(1000.0 + i) for i in range(100)]
    datas = [
        b"".join(
            tx.pack(m) for m in codec.telemetry_to_messages(tels[i % 100], sat_id=0, epoch=i + 1, decision_seq=i + 1)
        )
        for i in range(n + 200)
    ]
    gc.collect()
    cpu = np.empty(n)
    try:
        for i, data in enumerate(datas):
            t0 = time.thread_time()
            rt.handle_datagram(data, sink.getsockname())
            if i >= 200:
                cpu[i - 200] = time.thread_time() - t0
            try:
                while True:
                    sink.recv(65535)
            except BlockingIOError:
                pass
    finally:
        rt.close()
        sink.close()
    return _pct(cpu)


def _codec_ceiling(n: int) -> float:
    from flight.peer import example_telemetry
    from interfaces.mavlink import codec
    from interfaces.mavlink.signing import MavLink2Endpoint

    key = bytes(range(1, 33))
    tx = MavLink2Endpoint(key, src_system=250, src_component=1)
    rx = MavLink2Endpoint(key, src_system=1, src_component=191)
    state = codec.telemetry_to_messages(example_telemetry(), sat_id=0, epoch=1, decision_seq=1)[0]
    t0 = time.perf_counter()
    for _ in range(n):
        rx.decode(tx.pack(state))
    return n / (time.perf_counter() - t0)


def _export_bundle(out: Path) -> Path | None:
    """A small untrained ONNX bundle (needs torch and ground.export); None when unavailable."""
    code = (
        "import sys, numpy as np, torch\n"
        "from ground.export import StaticPolicy, export_policy\n"
        "from ground.rl.nets import Actor\n"
        "from interfaces import DEFAULT_SPEC as S\n"
        "torch.manual_seed(0)\n"
        "a = Actor(S.obs_dim, S.n_actions, hidden=(64, 64)).eval()\n"
        "p = StaticPolicy.for_scenario('single', [a], algo='ippo')\n"
        "r = np.random.default_rng(0)\n"
        "obs = r.uniform(0, 1, (64, 1, S.obs_dim)).astype(np.float32)\n"
        "export_policy(p, sys.argv[1], observations=(obs, np.ones((64, 1, S.n_actions), bool)))\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", code, str(out)], cwd=ROOT, env=bench_env(), capture_output=True, text=True
    )
    return out if res.returncode == 0 and (out / "manifest.json").exists() else None


def _pct(values: np.ndarray) -> dict[str, float]:
    return {
        "p50_ms": round(float(np.percentile(values, 50)) * 1e3, 4),
        "p99_ms": round(float(np.percentile(values, 99)) * 1e3, 4),
        "max_ms": round(float(values.max()) * 1e3, 4),
    }


def _one(tmp: Path, key_file: Path, key: bytes, policy_args: list[str], decisions: int, seconds: float) -> dict:
    from flight.peer import SimPeer

    proc, addr = _start_flight(tmp, key_file, policy_args, window=decisions)
    peer = SimPeer(key, addr, sat_id=0)
    try:
        if peer.handshake(10.0) is None:
            raise RuntimeError("no HEARTBEAT from the flight process")
        tels = _telemetry(500)
        _, seq = _lockstep(peer, tels[:200], 0)  # warm-up
        done, elapsed, seq = _pipelined(peer, tels, seq, seconds, window=8)
        # last: the runtime's latency window holds the last `decisions` decisions, i.e. these
        rtt, seq = _lockstep(peer, [tels[i % 500] for i in range(decisions)], seq)
        lock_s = float(rtt.sum())
        blast_sent, blast_s, accepted_before = _blast(peer, seconds)
        rss_kib = _rss_kib(proc.pid)
        rss_now = _rss_kib(proc.pid, "VmRSS")
    finally:
        peer.close()
        stats = _stop_flight(proc, tmp)
    dl, pl = stats["decision_latency"], stats["policy_latency"]
    blast_accepted = stats["link"]["accepted"] - accepted_before
    return {
        "policy": " ".join(policy_args),
        "decisions": decisions,
        "runtime_latency_ms": {
            "p50_ms": round(dl["p50_s"] * 1e3, 4),
            "p99_ms": round(dl["p99_s"] * 1e3, 4),
            "max_ms": round(dl["max_s"] * 1e3, 4),
            "window": min(dl["count"], decisions),
        },
        "round_trip_ms": _pct(rtt),
        "policy_latency_ms": {"p50_ms": round(pl["p50_s"] * 1e3, 4), "p99_ms": round(pl["p99_s"] * 1e3, 4)},
        "lockstep_decisions_per_s": round(decisions / lock_s, 1),
        "pipelined_decisions_per_s": round(done / elapsed, 1),
        "bus_messages_per_s": round(6 * done / elapsed, 1),
        "receive_only": {
            "sent_per_s": round(blast_sent / blast_s, 1),
            "accepted_per_s": round(blast_accepted / blast_s, 1),
            "accepted_fraction": round(blast_accepted / max(blast_sent, 1), 3),
        },
        "rss_peak_mib": None if rss_kib is None else round(rss_kib / 1024, 1),
        "rss_mib": None if rss_now is None else round(rss_now / 1024, 1),
        "overrides": stats["counters"]["overrides"],
        "internal_errors": stats["counters"]["internal_errors"],
        "decision_overruns": stats["counters"]["decision_overruns"],
    }


def run(quick: bool = False) -> dict:
    """Measure (see the module docstring); ``quick`` shrinks every size for a smoke run."""
    from interfaces.mavlink.signing import write_key_file

    decisions = 1_000 if quick else 10_000
    seconds = 1.0 if quick else 3.0
    result: dict = {
        "targets": {"p99_ms": 2.0, "rss_mib": 75.0},
        "load_average_before": [round(x, 2) for x in os.getloadavg()],
    }
    with tempfile.TemporaryDirectory(prefix="flight-bench-") as d:
        tmp = Path(d)
        key_file = tmp / "sat-0.key"
        key = write_key_file(key_file)
        result["link_ceiling_frames_per_s"] = round(_codec_ceiling(2_000 if quick else 20_000), 1)
        result["cpu_per_decision_ms"] = _cpu_per_decision(1_000 if quick else 5_000)
        result["rule_policy"] = _one(tmp, key_file, key, ["--rule-policy", "greedy"], decisions, seconds)
        bundle = None if quick else _export_bundle(tmp / "bundle")
        if bundle is not None:
            (tmp / "events.jsonl").unlink(missing_ok=True)
            result["onnx_bundle"] = _one(tmp, key_file, key, ["--bundle", str(bundle)], decisions, seconds)
        else:
            result["onnx_bundle"] = None
    result["load_average_after"] = [round(x, 2) for x in os.getloadavg()]
    main = result["onnx_bundle"] or result["rule_policy"]
    result["summary"] = {
        "policy": main["policy"],
        "p50_ms": main["runtime_latency_ms"]["p50_ms"],
        "p99_ms": main["runtime_latency_ms"]["p99_ms"],
        "round_trip_p99_ms": main["round_trip_ms"]["p99_ms"],
        "rss_peak_mib": main["rss_peak_mib"],
        "cpu_per_decision_p99_ms": result["cpu_per_decision_ms"]["p99_ms"],
        "bus_messages_per_s": main["bus_messages_per_s"],
        "receive_only_accepted_per_s": main["receive_only"]["accepted_per_s"],
        "meets_p99": main["runtime_latency_ms"]["p99_ms"] < 2.0,
        "meets_rss": main["rss_peak_mib"] is not None and main["rss_peak_mib"] < 75.0,
    }
    return result


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2))
