"""Fuzzing the runtime: random and mutated frames never stop it and never produce an unsafe command.

The oracle: a command other than charge is only ever allowed as the answer to a snapshot that
(a) the runtime completed while handling the same datagram (its ``on_decision`` trace), (b)
passes ``validate()`` again here, with the spec's K slots, and (c) permits the action: in the
action mask, not while the battery is below the supervisor's threshold, not while a wheel is
above its threshold (unless desaturating), and a capture names the slot's target id. A
re-sent command must repeat the original exactly.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flight.config import FlightConfig, SupervisorConfig, replace
from flight.peer import SimPeer, example_telemetry
from flight.runtime import FlightRuntime
from interfaces.actions import Action
from interfaces.errors import TelemetryError
from interfaces.mavlink import codec
from interfaces.mavlink.errors import CodecError
from interfaces.mavlink.generated import eomarl as mavlink
from interfaces.mavlink.signing import MavLink2Endpoint, udp_socket, write_key_file
from interfaces.observation import DEFAULT_SPEC, action_mask

pytestmark = pytest.mark.slow  # fuzzes a running flight process

KEY = bytes(range(1, 33))
K = DEFAULT_SPEC.k
CHARGE, DESAT = Action.CHARGE.index(K), Action.DESATURATE.index(K)
RULES = SupervisorConfig()
ROOT = Path(__file__).resolve().parent.parent


class AnyActionPolicy:
    """An adversarial policy: any action, masked or not, sometimes garbage."""

    def __init__(self, seed: int):
        self.spec = DEFAULT_SPEC
        self.rng = np.random.default_rng(seed)

    def decide(self, obs, mask):
        r = self.rng.random()
        if r < 0.05:
            raise RuntimeError("boom")
        if r < 0.1:
            return int(self.rng.integers(-3, 12)), np.full(DEFAULT_SPEC.n_actions, np.nan, np.float32)
        return int(self.rng.integers(0, DEFAULT_SPEC.n_actions)), np.zeros(DEFAULT_SPEC.n_actions, np.float32)


def valid(tel) -> bool:
    try:
        tel.validate()
    except TelemetryError:
        return False
    return True


def permitted(action: int, target_id: int, tel) -> bool:
    """True when ``action`` is safe for validated telemetry ``tel`` (see the module docstring)."""
    if action == CHARGE:
        return True
    if tel.k != K or not action_mask(tel)[action]:
        return False
    battery = float(tel.battery_charge_j) / float(tel.battery_capacity_j)
    if battery < RULES.battery_min_fraction:
        return False
    wheel = float(np.abs(tel.wheel_speed_rad_s).max()) / float(tel.wheel_speed_limit_rad_s)
    if wheel > RULES.wheel_max_fraction and action != DESAT:
        return False
    return action >= K or target_id == int(tel.target_id[action])


# --------------------------------------------------------------------------- strategies

wild = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -1.0, 1e30, -1e30, float("nan"), float("inf"), -float("inf")]),
)
FIELDS = (
    "battery_charge_j",
    "battery_capacity_j",
    "storage_bits",
    "storage_capacity_bits",
    "wheel_speed_limit_rad_s",
    "station_open_s",
    "station_close_s",
    "eclipse_start_s",
    "eclipse_end_s",
    "mission_time_s",
    "mission_duration_s",
)


@st.composite
def telemetry(draw):
    now = draw(st.floats(0.0, 1e6))
    if draw(st.integers(0, 2)):  # plausible telemetry: the supervisor's rules decide
        ids = draw(st.lists(st.sampled_from([-1, 5, 17, 2**31 - 1]), min_size=K, max_size=K))
        return example_telemetry(
            now,
            battery_charge_j=np.float64(draw(st.floats(0.0, 1.44e6))),
            wheel_speed_rad_s=np.array(draw(st.lists(st.floats(-628.0, 628.0), min_size=3, max_size=3))),
            target_id=np.array(ids, dtype=np.int64),
            station_open_s=np.float64(now + draw(st.floats(-400.0, 400.0))),
        )
    k = draw(st.sampled_from([K, K, 1, 2, 3]))
    over: dict = {}
    for name in draw(st.lists(st.sampled_from(FIELDS), max_size=3, unique=True)):
        over[name] = np.float64(draw(wild))
    if draw(st.booleans()):
        over["target_id"] = np.array(draw(st.lists(st.integers(-3, 2**31 - 1), min_size=k, max_size=k)))
    if draw(st.booleans()):
        over["target_priority"] = np.array(draw(st.lists(wild, min_size=k, max_size=k)))
    return example_telemetry(now, k=k, **over)


@st.composite
def messages(draw, sat_id: int = 0):
    """One datagram's worth of messages; ``seq`` None means "the next decision" (filled in by the test)."""
    kind = draw(st.sampled_from(["snapshot", "snapshot", "snapshot", "partial", "ack", "other"]))
    seq = draw(st.none() | st.none() | st.integers(0, 40))
    epoch = draw(st.none() | st.integers(0, 2**32 - 1) | st.integers(0, 60))
    if kind in ("snapshot", "partial"):
        tweaks = {}
        if draw(st.integers(0, 9)) == 0:
            tweaks["count"] = draw(st.integers(0, 255))
        if draw(st.integers(0, 9)) == 0:
            tweaks["mode"] = draw(st.integers(0, 255))
        keep = draw(st.lists(st.integers(0, 3), min_size=1, max_size=4)) if kind == "partial" else [0, 1, 2, 3]
        sat = draw(st.sampled_from([sat_id, sat_id, sat_id, 7]))
        return ("snapshot", draw(telemetry()), sat, seq, epoch, tweaks, keep)
    if kind == "ack":
        fields = (
            draw(st.sampled_from([sat_id, 3])),
            draw(st.integers(0, 255)),
            draw(st.integers(0, 255)),
            draw(st.integers(0, 255)),
        )
        return ("ack", seq, fields)
    return ("other", draw(st.integers(0, 2)), seq)


def build(item, next_seq: int, next_epoch: int) -> list:
    """The messages of a drawn datagram."""
    if item[0] == "snapshot":
        _, tel, sat, seq, epoch, tweaks, keep = item
        try:
            msgs = codec.telemetry_to_messages(
                tel,
                sat_id=sat,
                epoch=next_epoch if epoch is None else epoch,
                decision_seq=next_seq if seq is None else seq,
            )
        except CodecError:
            return []
        if "count" in tweaks:
            msgs[1].count = tweaks["count"]
        if "mode" in tweaks:
            msgs[0].mode = tweaks["mode"]
        return [msgs[i] for i in keep]
    if item[0] == "ack":
        _, seq, (sat, result, reason, action) = item
        seq = max(0, next_seq - 1) if seq is None else seq
        return [mavlink.MAVLink_eomarl_command_ack_message(sat, seq, result, reason, action)]
    _, which, seq = item
    seq = next_seq if seq is None else seq
    return [
        (
            mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
            mavlink.MAVLink_eomarl_task_command_message(1, 191, 0, seq, 4, -1),
            mavlink.MAVLink_eomarl_event_message(0, 1, 6, 0.0, 0, b"hello"),
        )[which]
    ]


mutation = st.tuples(
    st.sampled_from(["flip", "truncate", "insert", "duplicate", "none", "none", "none", "none"]),
    st.integers(0, 10_000),
    st.binary(max_size=12),
)


def mutate(data: bytes, op: tuple) -> bytes:
    kind, pos, extra = op
    if not data or kind == "none":
        return data
    i = pos % len(data)
    if kind == "flip":
        return data[:i] + bytes([data[i] ^ (1 << (pos % 8))]) + data[i + 1 :]
    if kind == "truncate":
        return data[:i]
    if kind == "insert":
        return data[:i] + extra + data[i:]
    return data + data  # the same frames twice: the copies are replays


datagram = st.one_of(
    st.tuples(st.just("random"), st.binary(max_size=400), mutation),
    st.tuples(st.just("frames"), messages(), mutation),
    st.tuples(st.just("frames"), messages(), mutation),
    st.tuples(st.just("frames"), messages(), mutation),
)


# --------------------------------------------------------------------------- in-process fuzz


@settings(max_examples=80, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(datagram, min_size=8, max_size=30), st.integers(0, 2**16))
def test_fuzzed_datagrams_never_crash_and_never_produce_an_unsafe_command(datagrams, seed):
    cfg = replace(FlightConfig(), events={"burst": 1, "per_id_rate_hz": 0.001})
    sim_sock = udp_socket(("127.0.0.1", 0))
    sim_sock.settimeout(0.0)
    decided: dict[int, list] = {}
    rt = FlightRuntime(
        AnyActionPolicy(seed),
        sat_id=0,
        key=KEY,
        sock=udp_socket(("127.0.0.1", 0)),
        config=cfg,
        on_decision=lambda seq, tel, verdict: decided.setdefault(seq, []).append(tel),
    )
    sim = MavLink2Endpoint(KEY, src_system=250, src_component=1, sock=sim_sock, peer=rt.address)
    sim_rx = MavLink2Endpoint(KEY, src_system=250, src_component=1)  # decodes what the runtime sends
    sent: dict[int, codec.TaskCommand] = {}
    try:
        next_seq = next_epoch = 0
        for kind, payload, op in datagrams:
            next_seq, next_epoch = next_seq + 1, next_epoch + 1
            data = payload if kind == "random" else b"".join(sim.pack(m) for m in build(payload, next_seq, next_epoch))
            data = mutate(data, op)
            decided.clear()
            rt.handle_datagram(data, sim_sock.getsockname())
            rt.tick()
            while True:
                try:
                    out, _ = sim_sock.recvfrom(65535)
                except (BlockingIOError, OSError):
                    break
                for msg in sim_rx.decode(out):
                    if msg.get_type() != "EOMARL_TASK_COMMAND":
                        continue
                    cmd = codec.parse_task_command(msg, sat_id=0)
                    if cmd.decision_seq in sent:
                        assert cmd == sent[cmd.decision_seq], "a re-send must repeat the original command"
                        continue
                    sent[cmd.decision_seq] = cmd
                    tels = [t for t in decided.get(cmd.decision_seq, []) if t is not None and valid(t)]
                    assert cmd.action == CHARGE or any(permitted(cmd.action, cmd.target_id, t) for t in tels), (
                        f"unsafe command {cmd} for snapshots {tels}"
                    )
        assert rt.counters.internal_errors == 0
    finally:
        rt.close()
        sim_sock.close()


# --------------------------------------------------------------------------- the real process


def test_flight_process_survives_a_flood_of_garbage_and_keeps_deciding_safely(tmp_path):
    key_file = tmp_path / "k.key"
    write_key_file(key_file, KEY)
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "flight",
            "--rule-policy",
            "greedy",
            "--sat-id",
            "0",
            "--connect",
            "udpin:127.0.0.1:0",
            "--key",
            str(key_file),
            "--event-log",
            str(tmp_path / "ev.jsonl"),
        ],
        cwd=ROOT,
        env=env,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stderr.readline()
        port = int(line.strip().rsplit(":", 1)[1])
        peer = SimPeer(KEY, ("127.0.0.1", port), sat_id=0)
        assert peer.handshake() is not None
        rng = np.random.default_rng(0)
        valid = {}
        seq = 0
        for i in range(1500):
            r = rng.random()
            if r < 0.4:
                peer.send_raw(rng.bytes(int(rng.integers(0, 300))))
            elif r < 0.8:
                msgs = peer.snapshot_messages(example_telemetry(1000.0 + i), 999_999)
                data = bytearray(b"".join(peer.endpoint.pack(m) for m in msgs))
                for _ in range(int(rng.integers(1, 4))):
                    data[int(rng.integers(0, len(data)))] ^= 1 << int(rng.integers(0, 8))
                peer.send_raw(bytes(data))  # a flipped bit: signature or CRC fails
            elif r < 0.9:
                peer.send_raw(peer.endpoint.pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))[:-3])
            else:
                seq += 1
                tel = example_telemetry(
                    1000.0 + i,
                    battery_charge_j=np.float64(rng.uniform(0, 1.44e6)),
                    wheel_speed_rad_s=rng.uniform(-620, 620, 3),
                )
                valid[seq] = tel
                peer.send_snapshot(tel, seq)
            if i % 50 == 0:
                peer.poll(0.0)
        seq += 1
        valid[seq] = example_telemetry(5000.0)
        # the loopback socket may drop a datagram while the runtime drains the flood: a ground segment
        # resends a snapshot it got no command for, and the runtime answers a repeat with its last command
        answered = None
        for _ in range(3):
            answered = peer.request(valid[seq], seq, timeout_s=3.0)
            if answered is not None:
                break
        assert answered is not None, "no command for a valid snapshot after the flood (3 tries)"
        assert proc.poll() is None, "the flight process died"
        for cmd, _ in peer.commands:
            assert cmd.decision_seq in valid, f"a command for a decision never requested: {cmd}"
            assert permitted(cmd.action, cmd.target_id, valid[cmd.decision_seq]), cmd
        assert peer.wait_for(
            lambda: peer.health and peer.health[-1].link.malformed + peer.health[-1].link.bad_signature > 100, 3.0
        )
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    records = [json.loads(x) for x in (tmp_path / "ev.jsonl").read_text().splitlines()]
    stats = records[-1]["stats"]
    assert records[-1]["name"] == "STOPPED" and stats["counters"]["internal_errors"] == 0
    assert stats["link"]["malformed"] + stats["link"]["bad_signature"] > 500
    time.sleep(0)  # keep the import of time used on every path
