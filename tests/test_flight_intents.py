"""Intent sharing on board: EOMARL_INTENT codec, the claim table, the signed inter-satellite link, the runtime."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from flight.claims import ClaimTable, Offer, capture_intent
from flight.config import FlightConfig, replace
from flight.errors import ConfigError
from flight.events import EventId, EventLog
from flight.intent_link import IntentLink
from flight.peer import SimPeer, example_telemetry
from flight.rules import ClaimGreedyPolicy, GreedyPolicy
from flight.runtime import FlightRuntime
from interfaces.intent import Intent
from interfaces.mavlink import codec
from interfaces.mavlink.dialect import Mode, SafeModeReason
from interfaces.mavlink.errors import CodecError
from interfaces.mavlink.generated import eomarl as mavlink
from interfaces.mavlink.intents import IntentFrame, intent_message, parse_intent
from interfaces.mavlink.signing import MavLink2Endpoint, udp_socket, write_key_file
from interfaces.observation import get_spec

KEY = bytes(range(1, 33))
ISL_KEY = bytes(range(50, 82))
WRONG_KEY = bytes(range(150, 182))
V2 = get_spec("eomarl-v2")


def _frame(sender=1, target=7, capture=120.0, sent=100.0, seq=1):
    return IntentFrame(Intent(sender, target, capture, sent), seq)


# --------------------------------------------------------------------------- codec


def test_intent_message_round_trip_and_refusals():
    intent = Intent(3, 1234, 456.5, 400.25)
    msg = intent_message(intent, 99)
    tx, rx = (MavLink2Endpoint(ISL_KEY, src_system=s, src_component=191) for s in (4, 9))
    (back,) = rx.decode(tx.pack(msg))
    assert parse_intent(back) == IntentFrame(intent, 99)
    with pytest.raises(CodecError, match="sender"):
        intent_message(Intent(300, 1, 1.0, 0.0), 1)
    with pytest.raises(CodecError, match="seq"):
        intent_message(intent, -1)
    with pytest.raises(CodecError, match="capture_time_s"):
        parse_intent(mavlink.MAVLink_eomarl_intent_message(1, 1, 5, -3.0, 0.0))
    with pytest.raises(CodecError, match="expected EOMARL_INTENT"):
        parse_intent(codec.task_command_message(codec.TaskCommand(0, 1, 6)))


def test_health_carries_the_intent_counters():
    counters = codec.IntentCounters(sent=5, accepted=4, forged=3, replayed=2, stale=1, expired=6)
    report = codec.HealthReport(sat_id=1, mode=Mode.NOMINAL, safe_mode_reason=SafeModeReason.NONE, uptime_s=1.0)
    msg = codec.health_message(codec.HealthReport(**{**vars(report), "intents": counters}))
    assert codec.parse_health(msg).intents == counters and counters.rejected == 6


# --------------------------------------------------------------------------- claim table


def test_claim_table_accepts_supersedes_and_refuses_replays_and_stale():
    table = ClaimTable(0, grace_s=60.0)
    table.observe_time(100.0)
    assert table.offer(_frame(seq=5)) is Offer.ACCEPTED
    assert table.offer(_frame(seq=5, target=8)) is Offer.REPLAYED  # same seq again
    assert table.offer(_frame(seq=4, target=9)) is Offer.REPLAYED  # older
    assert table.offer(_frame(seq=6, target=10, capture=130.0, sent=101.0)) is Offer.ACCEPTED  # supersedes
    assert [f.intent.target_id for f in table.held[1]] == [7, 10]  # 10 sent at 101 < 120: 7 was still ahead
    table.observe_time(102.0)  # 10 is seen by every decision from now: 7 is superseded, not expired
    assert [f.intent.target_id for f in table.held[1]] == [10]
    assert table.offer(_frame(sender=2, capture=30.0, sent=20.0, seq=1)) is Offer.STALE  # expired at 90 < 100
    assert table.offer(_frame(sender=0, seq=99)) is Offer.OWN
    c = table.counters
    assert (c.accepted, c.replayed, c.stale, c.expired) == (2, 2, 1, 0)
    table.observe_time(200.0)  # 130 + 60 < 200: the claim expires, its sequence floor stays
    assert not table.held and table.counters.expired == 1
    assert table.offer(_frame(seq=6, capture=500.0, sent=199.0)) is Offer.REPLAYED


def test_a_decision_sees_only_claims_sent_before_it_and_wins_its_own_ties():
    table = ClaimTable(2, grace_s=60.0)
    table.observe_time(100.0)
    table.offer(_frame(sender=1, target=7, capture=150.0, sent=100.0, seq=1))
    table.offer(_frame(sender=3, target=8, capture=150.0, sent=90.0, seq=1))
    claims = table.claims(100.0)  # sender 1's intent is of this very decision time: not yet
    assert claims.target_id.tolist() == [8]
    claims = table.claims(110.0, own_intent=Intent(2, 8, 150.0, 105.0))  # tie on 8: sat 2 loses to 3 only if 3 < 2
    assert sorted(claims.target_id.tolist()) == [7]  # 3 > 2: our own capture of 8 wins the tie
    table.claims(10.0)  # mission time went back: a new episode, no claim carries over
    assert not table.held


# --------------------------------------------------------------------------- the signed link


def _link(sat_id, neighbours=(), key=ISL_KEY, grace=60.0):
    return IntentLink(
        sat_id,
        key,
        udp_socket(("127.0.0.1", 0)),
        list(neighbours),
        system_id=sat_id + 1,
        component_id=191,
        events=EventLog(sat_id),
        grace_s=grace,
    )


def _pump(link, timeout=1.0):
    """Read what arrived on ``link``'s socket; returns the raw datagrams."""
    got, end = [], time.monotonic() + timeout
    link.sock.settimeout(0.05)
    while time.monotonic() < end:
        try:
            data, addr = link.sock.recvfrom(65535)
        except (TimeoutError, BlockingIOError):
            if got:
                break
            continue
        got.append(data)
        link.handle_datagram(data, addr)
    return got


def test_link_delivers_intents_and_rejects_forged_replayed_and_stale():
    rx = _link(1)
    tx = _link(0, [rx.address])
    forger = _link(0, [rx.address], key=WRONG_KEY)
    try:
        tel = example_telemetry(1000.0)
        tx.announce(5, 0, tel)  # capture slot 0: target 100, window opened 10 s ago
        (datagram,) = _pump(rx)
        assert rx.table.held[0] == [IntentFrame(capture_intent(tel, 0, 0), 5)]
        assert rx.table.held[0][-1].intent.capture_time_s == 1000.0
        forger.announce(6, 1, tel)
        _pump(rx)
        rx.handle_datagram(datagram, tx.address)  # the very frame again: the signing layer refuses it
        tx.announce(5, 1, tel)  # freshly signed, but an old sequence number
        _pump(rx)
        rx.table.observe_time(1000.0)
        tx.announce(7, 0, example_telemetry(0.0))  # a claim that expired long before the receiver's now
        _pump(rx)
        tx.announce(8, tel.k, tel)  # downlink: no intent
        assert not _pump(rx, timeout=0.2)
        c = rx.counters
        assert (c.accepted, c.forged, c.replayed, c.stale) == (1, 1, 2, 1) and c.rejected == 4
        assert tx.counters.sent == 3
        assert [e.fields.get("reason") for e in rx.events.recent if e.event_id.name == "INTENT_REJECTED"].count(
            "stale"
        ) == 1
    finally:
        for link in (rx, tx, forger):
            link.close()


def test_a_winning_claim_on_our_own_target_asks_for_a_new_decision():
    rx = _link(1)
    tx = _link(0, [rx.address])
    try:
        tel = example_telemetry(1000.0)
        assert rx.table.record_decision(tel, 0) is not None  # sat 1 is going to image slot 0's target
        tx.announce(5, 1, tel)  # sat 0 claims another target: nothing to give up
        _pump(rx)
        assert not [e for e in rx.events.recent if e.event_id is EventId.INTENT_YIELD]
        tx.announce(6, 0, tel)  # sat 0 claims ours at the same time: the lower id wins the tie
        _pump(rx)
        (event,) = [e for e in rx.events.recent if e.event_id is EventId.INTENT_YIELD]
        assert event.arg == 0 and event.fields["target_id"] == int(tel.target_id[0])
        rx.table.record_decision(tel, tel.k)  # we downlink now: no capture in progress to yield
        assert not rx.table.yields_to(Intent(0, int(tel.target_id[0]), 1000.0, 1000.0))
        # a higher id never makes us yield a tie
        tables = ClaimTable(0)
        tables.record_decision(tel, 0)
        assert not tables.yields_to(Intent(1, int(tel.target_id[0]), 1000.0, 1000.0))
    finally:
        rx.close()
        tx.close()


def test_intent_config_is_checked(tmp_path):
    with pytest.raises(ConfigError, match="key_file"):
        replace(FlightConfig(), intent={"enabled": True})
    cfg = replace(FlightConfig(), intent={"enabled": True, "key_file": str(tmp_path / "none"), "bind": "nohost"})
    with pytest.raises(ConfigError):
        IntentLink.from_config(cfg, 0, 1, 191, EventLog(0))


# --------------------------------------------------------------------------- the runtime


def _runtime(tmp_path, policy, neighbours=()):
    write_key_file(tmp_path / "isl.key", ISL_KEY, overwrite=True)
    cfg = replace(
        FlightConfig(),
        intent={"enabled": True, "key_file": str(tmp_path / "isl.key"), "neighbours": list(neighbours)},
        decision={"link_timeout_s": 30.0},
    )
    rt = FlightRuntime(policy, sat_id=policy.sat_id, key=KEY, sock=udp_socket(("127.0.0.1", 0)), config=cfg)
    thread = threading.Thread(target=rt.run, daemon=True)
    thread.start()
    return rt, thread, SimPeer(KEY, rt.address, sat_id=policy.sat_id)


def test_runtime_shares_intents_and_a_v2_policy_yields_to_a_neighbours_claim(tmp_path):
    """Sat 0 (claim-greedy, eomarl-v2) hears sat 1's claim on its best target and takes the next one;
    with no intent heard it decides like plain greedy; a v1 policy ignores claims."""
    sink = udp_socket(("127.0.0.1", 0))
    rt, thread, peer = _runtime(
        tmp_path, ClaimGreedyPolicy(sat_id=0), neighbours=[f"127.0.0.1:{sink.getsockname()[1]}"]
    )
    neighbour = _link(1, [rt.intents.address])
    try:
        assert peer.handshake() is not None
        tel = example_telemetry(1000.0)
        alone = peer.request(tel, 1)
        assert alone is not None and alone.action == GreedyPolicy().decide(*_v1_inputs(tel))[0] == 0
        sink.settimeout(2.0)
        data, _ = sink.recvfrom(65535)  # sat 0 announced its capture of slot 0 to its neighbour
        frame = parse_intent(MavLink2Endpoint(ISL_KEY, src_system=9, src_component=1).decode(data)[0])
        assert frame == IntentFrame(capture_intent(tel, 0, 0), 1)
        neighbour.announce(2, 0, example_telemetry(1001.0))  # sat 1 claims target 100, capture at 1001 s
        deadline = time.monotonic() + 2.0
        while rt.intents.counters.accepted < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        later = peer.request(example_telemetry(1002.0), 3)
        assert later is not None and later.action == 1 and later.target_id == 101  # yielded target 100
        deadline = time.monotonic() + 2.0  # the intent goes out right after the command
        while rt.intents.counters.sent < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        health = rt.stats()["intents"]
        assert health["sent"] == 2 and health["accepted"] == 1 and health["forged"] == 0
    finally:
        rt.stop()
        thread.join(5)
        peer.close()
        neighbour.close()
        sink.close()


def _v1_inputs(tel):
    from interfaces.observation import DEFAULT_SPEC, action_mask, encode

    return encode(tel, DEFAULT_SPEC), action_mask(tel)


def test_every_intent_lost_is_the_no_sharing_decision():
    """A v2 policy with no claim heard sees claimed = 0 everywhere: it decides what greedy decides."""
    from flight.decision import decide
    from flight.supervisor import Supervisor

    for t in (1000.0, 2500.0, 7000.0):
        tel = example_telemetry(t)
        shared = decide(tel, ClaimGreedyPolicy(), Supervisor(V2), claims=ClaimTable(0).claims(t))
        alone = decide(tel, GreedyPolicy(), Supervisor(get_spec("eomarl-v1")))
        assert shared.verdict.action == alone.verdict.action
        assert np.all(shared.obs[[V2.index(f"target_{i}_claimed") for i in range(V2.k)]] == 0)


@pytest.mark.slow
def test_flight_cli_refuses_a_bad_intent_table_in_one_line(tmp_path):
    """eomarl-flight (and --check): a missing inter-satellite key or a bad neighbour address is a one-line error."""
    import subprocess
    import sys

    write_key_file(tmp_path / "k.key", KEY)
    cases = {
        'key_file = "%s"' % (tmp_path / "missing.key"): (4, "missing.key"),
        'key_file = "%s"\nneighbours = ["nohost"]' % (tmp_path / "k.key"): (2, "intent.neighbours"),
    }
    for body, (code, text) in cases.items():
        (tmp_path / "f.toml").write_text("[intent]\nenabled = true\n" + body + "\n")
        args = ["--rule-policy", "greedy", "--sat-id", "0", "--connect", "udpin:127.0.0.1:0"]
        args += ["--key", str(tmp_path / "k.key"), "--config", str(tmp_path / "f.toml"), "--check"]
        proc = subprocess.run([sys.executable, "-m", "flight", *args], capture_output=True, text=True, timeout=60)
        assert proc.returncode == code and text in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
