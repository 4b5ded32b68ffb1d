"""eomarl-flight as an OS process: start-up refusals, SIGTERM, restart resume, the import rule, a real bundle."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from flight.__main__ import main
from flight.health import decode_custom_mode
from flight.peer import SimPeer, example_telemetry
from flight.state import RuntimeState, StateStore
from interfaces.mavlink.dialect import Mode, SafeModeReason
from interfaces.mavlink.generated import eomarl as mavlink
from interfaces.mavlink.signing import write_key_file
from interfaces.observation import DEFAULT_SPEC, action_mask, encode

ROOT = Path(__file__).resolve().parent.parent
KEY = bytes(range(1, 33))
ENV = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")


@pytest.fixture
def key_file(tmp_path) -> Path:
    path = tmp_path / "sat.key"
    write_key_file(path, KEY)
    return path


def flight_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "flight", *args]


class FlightProcess:
    """``python -m flight`` on a free port; ``.peer`` is a SimPeer connected to it."""

    def __init__(self, key_file: Path, *extra: str, sat_id: int = 0):
        self.proc = subprocess.Popen(
            flight_cmd("--sat-id", str(sat_id), "--connect", "udpin:127.0.0.1:0", "--key", str(key_file), *extra),
            cwd=ROOT,
            env=ENV,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stderr.readline()
        assert f"sat {sat_id} listening on udpin:127.0.0.1:" in line, line + self.proc.stderr.read()
        self.port = int(line.strip().rsplit(":", 1)[1])
        self.peer = SimPeer(KEY, ("127.0.0.1", self.port), sat_id=sat_id)
        assert self.peer.handshake(10.0) is not None

    def stop(self) -> int:
        self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout=10)
        finally:
            self.peer.poll(0.2)
            self.peer.close()


# --------------------------------------------------------------------------- import rule


@pytest.mark.slow
def test_flight_imports_no_torch_sim_ground_or_mavutil():
    code = (
        "import sys, flight, flight.runtime, flight.__main__, flight.supervisor, flight.peer, flight.rules\n"
        "import importlib.util\n"
        "if importlib.util.find_spec('flight.policy'): import flight.policy\n"
        "banned = {'torch', 'sim', 'ground', 'pydantic', 'onnx', 'gymnasium', 'pettingzoo', 'matplotlib'}\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in banned or m == 'pymavlink.mavutil')\n"
        "assert not bad, bad\n"
        "print('ok')\n"
    )
    res = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and res.stdout.strip() == "ok", res.stderr


# --------------------------------------------------------------------------- refusals


@pytest.mark.slow
def test_help_and_check(key_file, capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--bundle" in out and "--connect" in out
    assert (
        main(
            [
                "--rule-policy",
                "greedy",
                "--sat-id",
                "1",
                "--connect",
                "udpin:127.0.0.1:0",
                "--key",
                str(key_file),
                "--check",
            ]
        )
        == 0
    )
    assert "check passed" in capsys.readouterr().err
    res = (
        subprocess.run(
            [str(Path(sys.executable).with_name("eomarl-flight")), "--help"], capture_output=True, text=True, timeout=30
        )
        if Path(sys.executable).with_name("eomarl-flight").exists()
        else None
    )
    assert res is None or (res.returncode == 0 and "--rule-policy" in res.stdout)


def test_refusals_have_distinct_exit_codes(tmp_path, key_file, capsys):
    base = ["--sat-id", "0", "--connect", "udpin:127.0.0.1:0", "--key", str(key_file), "--check"]
    loose = tmp_path / "loose.key"
    loose.write_bytes(KEY)
    loose.chmod(0o644)
    bad_cfg = tmp_path / "bad.toml"
    bad_cfg.write_text("[decision]\npolicy_budget = 1\n")
    other_state = tmp_path / "state.json"
    StateStore(other_state, 3).save(RuntimeState(sat_id=3))
    busy = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    busy.bind(("127.0.0.1", 0))
    try:
        cases = [
            (["--rule-policy", "greedy", *base[:5], str(loose), "--check"], 4, "wider than 0600"),
            (["--rule-policy", "greedy", *base, "--config", str(bad_cfg)], 2, "unknown key(s) ['policy_budget']"),
            (
                ["--rule-policy", "greedy", "--sat-id", "0", "--connect", "bogus:x:1", "--key", str(key_file)],
                2,
                "udpin:HOST:PORT",
            ),
            (["--rule-policy", "greedy", *base[2:], "--sat-id", "300"], 2, "--sat-id: must be in [0, 255]"),
            (["--bundle", str(tmp_path / "nope"), *base], 3, "policy bundle refused"),
            (["--rule-policy", "greedy", *base, "--state-file", str(other_state)], 5, "belongs to satellite 3"),
            (
                [
                    "--rule-policy",
                    "greedy",
                    "--sat-id",
                    "0",
                    "--connect",
                    f"udpin:127.0.0.1:{busy.getsockname()[1]}",
                    "--key",
                    str(key_file),
                    "--check",
                ],
                6,
                "cannot bind",
            ),
        ]
        for args, code, message in cases:
            assert main(args) == code, (args, capsys.readouterr().err)
            assert message in capsys.readouterr().err
    finally:
        busy.close()


# --------------------------------------------------------------------------- serve, SIGTERM, resume


@pytest.mark.slow
def test_sigterm_shuts_down_cleanly_and_a_restart_resumes(tmp_path, key_file):
    state, log = tmp_path / "sat-0.state", tmp_path / "sat-0.jsonl"
    files = ["--state-file", str(state), "--event-log", str(log)]
    fp = FlightProcess(key_file, "--rule-policy", "greedy", *files)
    tel = example_telemetry(1000.0)
    expected = int(np.argmax(np.where(action_mask(tel)[:4], tel.target_priority, -1)))  # greedy: best target
    for seq in (1, 2, 3):
        cmd = fp.peer.request(example_telemetry(1000.0 + seq), seq)
        assert cmd is not None and cmd.action == expected
    assert fp.peer.wait_for(lambda: fp.peer.heartbeats[-1].system_status == mavlink.MAV_STATE_ACTIVE, 3.0)
    assert fp.stop() == 0
    assert fp.peer.heartbeats[-1].system_status == mavlink.MAV_STATE_POWEROFF  # the last word
    saved = json.loads(state.read_text())
    assert saved["last_decision_seq"] == 3 and saved["boots"] == 1
    assert Path(str(state) + ".signing").exists()  # the signing clock survives restarts too
    names = [json.loads(x)["name"] for x in log.read_text().splitlines()]
    assert names[0] == "STARTED" and names[-1] == "STOPPED"

    fp = FlightProcess(key_file, "--rule-policy", "greedy", *files)
    fp.peer.send_snapshot(example_telemetry(1000.0), 3)  # already answered before the restart
    assert fp.peer.request(example_telemetry(1004.0), 4) is not None
    assert {c.decision_seq for c, _ in fp.peer.commands} == {4}  # (a re-send under load repeats 4)
    assert fp.stop() == 0
    records = [json.loads(x) for x in log.read_text().splitlines()]
    assert any(r["name"] == "STATE_RESTORED" and r["arg"] == 3 for r in records)
    assert records[-1]["stats"]["counters"]["seq_rejected"] == {"duplicate": 1}


@pytest.mark.slow
def test_sigusr1_enters_safe_mode_visible_in_heartbeat(tmp_path, key_file):
    fp = FlightProcess(key_file, "--rule-policy", "greedy")
    try:
        fp.proc.send_signal(signal.SIGUSR1)
        assert fp.peer.wait_for(lambda: fp.peer.heartbeats[-1].system_status == mavlink.MAV_STATE_CRITICAL, 3.0)
        mode = decode_custom_mode(fp.peer.heartbeats[-1].custom_mode)
        assert mode == (Mode.SAFE, SafeModeReason.GROUND_COMMAND)
        assert fp.peer.request(example_telemetry(1000.0), 1).action == DEFAULT_SPEC.n_actions - 1  # charge
        fp.proc.send_signal(signal.SIGUSR2)
        assert fp.peer.wait_for(lambda: decode_custom_mode(fp.peer.heartbeats[-1].custom_mode)[0] is Mode.NOMINAL)
    finally:
        assert fp.stop() == 0


# --------------------------------------------------------------------------- a real policy bundle


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    """A one-satellite ONNX bundle exported from a small untrained actor (needs torch and ground.export)."""
    export = pytest.importorskip("ground.export")
    torch = pytest.importorskip("torch")
    from ground.rl.nets import Actor

    torch.manual_seed(0)
    actor = Actor(DEFAULT_SPEC.obs_dim, DEFAULT_SPEC.n_actions, hidden=(32, 32)).eval()
    with torch.no_grad():  # sharp logits: no near-ties between torch and onnxruntime
        actor.head.weight.mul_(300.0)
    policy = export.StaticPolicy.for_scenario("single", [actor], algo="ippo")
    rng = np.random.default_rng(0)
    obs = rng.uniform(0.0, 1.0, (64, 1, DEFAULT_SPEC.obs_dim)).astype(np.float32)
    mask = np.ones((64, 1, DEFAULT_SPEC.n_actions), dtype=bool)
    out = tmp_path_factory.mktemp("bundles") / "single"
    export.export_policy(policy, out, source_run="runs/test", observations=(obs, mask))
    return out


@pytest.mark.slow
def test_end_to_end_with_a_real_bundle(bundle, key_file, tmp_path):
    from flight.policy import load_bundle
    from ground.bundle_signing import ground_trust, trusted_key_strings

    trust = ground_trust()  # the test session's signing key (tests/conftest.py)
    reference = load_bundle(bundle, 0, trust=trust)
    log = tmp_path / "ev.jsonl"
    cfg = tmp_path / "flight.toml"
    cfg.write_text(f"[bundle]\ntrusted_keys = {json.dumps(trusted_key_strings(trust))}\n")
    fp = FlightProcess(key_file, "--bundle", str(bundle), "--event-log", str(log), "--config", str(cfg))
    rng = np.random.default_rng(5)
    # battery readings that only rise (charging): a fall between snapshots 1 s apart would read as a
    # drain of kW, which the supervisor's energy rule rightly acts on; here only the policy is compared
    charges = np.sort(rng.uniform(0.3, 1.0, 30)) * 1.44e6
    try:
        for seq in range(1, 31):
            tel = example_telemetry(
                1000.0 + seq,
                battery_charge_j=np.float64(charges[seq - 1]),
                storage_bits=np.float64(rng.uniform(0, 4e12)),
                target_id=np.where(rng.random(4) < 0.3, -1, np.arange(4) + 100),
                station_open_s=np.float64(1000.0 + seq + rng.uniform(-300, 300)),
            )
            cmd = fp.peer.request(tel, seq)
            want, _ = reference.decide(encode(tel, reference.spec), action_mask(tel))
            assert cmd is not None and cmd.action == want, (seq, cmd, want)
    finally:
        assert fp.stop() == 0
    records = [json.loads(x) for x in log.read_text().splitlines()]
    started = records[0]
    assert started["policy"]["type"] == "FlightPolicy" and started["spec_hash"] == DEFAULT_SPEC.hash
    stats = records[-1]["stats"]
    assert stats["counters"]["decisions"] == 30 and stats["counters"]["overrides"] == 0
    assert stats["policy_latency"]["count"] == 30 and stats["policy_latency"]["p99_s"] > 0  # timing: bench/, not here


# --------------------------------------------------------------------------- options and --check


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--duration", "-1"], "--duration: must be a finite number of seconds > 0"),
        (["--duration", "nan"], "--duration: must be a finite number of seconds > 0"),
        (["--duration", "soon"], "is not a number of seconds"),
        (["--sat-id", "x"], "is not an integer"),
    ],
)
def test_numeric_options_are_validated_in_one_line(key_file, capsys, extra, message):
    args = ["--rule-policy", "greedy", "--sat-id", "0", "--connect", "udpin:127.0.0.1:0", "--key", str(key_file)]
    assert main([*args, *extra, "--check"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_wildcard_bind_is_refused_unless_configured(tmp_path, key_file, capsys):
    args = [
        "--rule-policy",
        "greedy",
        "--sat-id",
        "0",
        "--connect",
        "udpin:0.0.0.0:0",
        "--key",
        str(key_file),
        "--check",
    ]
    assert main(args) == 2 and "allow_any_address" in capsys.readouterr().err
    cfg = tmp_path / "any.toml"
    cfg.write_text("[link]\nallow_any_address = true\n")
    assert main([*args, "--config", str(cfg)]) == 0


def test_check_verifies_writability_and_changes_nothing(tmp_path, key_file, capsys):
    base = [
        "--rule-policy",
        "greedy",
        "--sat-id",
        "0",
        "--connect",
        "udpin:127.0.0.1:0",
        "--key",
        str(key_file),
        "--check",
    ]
    state_dir = tmp_path / "state"
    state_dir.mkdir()
    (state_dir / "s.state").write_bytes(b"{torn")
    before = sorted(p.name for p in state_dir.iterdir())
    assert main([*base, "--state-file", str(state_dir / "s.state"), "--event-log", str(tmp_path / "e.jsonl")]) == 0
    err = capsys.readouterr().err
    assert "check passed" in err and "safe mode GROUND_COMMAND" in err
    assert sorted(p.name for p in state_dir.iterdir()) == before and not (tmp_path / "e.jsonl").exists()
    assert main([*base, "--state-file", str(tmp_path / "s2"), "--event-log", str(tmp_path / "no" / "e.jsonl")]) == 5
    assert "event log" in capsys.readouterr().err
    if os.geteuid() == 0:
        pytest.skip("root writes everywhere: the permission half needs an unprivileged user")
    state_dir.chmod(0o500)
    try:
        assert main([*base, "--state-file", str(state_dir / "s.state")]) == 5
        assert "not writable" in capsys.readouterr().err
    finally:
        state_dir.chmod(0o700)


def test_preflight_reports_an_unwritable_state_directory(tmp_path, monkeypatch):
    from flight import preflight

    monkeypatch.setattr(preflight.os, "access", lambda path, mode: Path(path) != tmp_path)  # as for a non-root user
    problems, _ = preflight.preflight(0, state_file=tmp_path / "s.state", event_log=None, signing_state=None)
    assert problems and "is not writable" in problems[0]
