"""Intent sharing contract: the Intent message, the claim table, the eomarl-v2 spec and encoder."""

from __future__ import annotations

import numpy as np
import pytest

from interfaces.errors import SpecError
from interfaces.intent import (
    CLAIMS_PER_SENDER,
    DEFAULT_CLAIM_GRACE_S,
    Intent,
    NeighbourClaims,
    claim_features,
    standing_claims,
)
from interfaces.observation import (
    DEFAULT_SPEC,
    PAPER18_SPEC,
    TIME_HIGH,
    default_spec,
    encode,
    field_bounds,
    get_spec,
    uses_claims,
)
from interfaces.telemetry import SatelliteTelemetry

V1_HASH = "f1375e0ac7bb0f79ba52c021dc3afb153a735148729a22842b6e3c82825e4510"
PAPER18_HASH = "3aa2ba78e571a51edf722bc75e933a20bb663fc74847fa9d69ba09d3e24afec1"


def _tel(target_id, now=100.0) -> SatelliteTelemetry:
    ids = np.asarray(target_id, dtype=np.int64)
    k = ids.shape[-1]
    return SatelliteTelemetry(
        battery_charge_j=np.array(5e5),
        battery_capacity_j=np.array(1e6),
        storage_bits=np.array(0.0),
        storage_capacity_bits=np.array(1e10),
        wheel_speed_rad_s=np.zeros(3),
        wheel_speed_limit_rad_s=np.array(600.0),
        target_id=ids,
        target_priority=np.full(k, 0.5),
        target_open_s=np.full(k, now + 10.0),
        target_close_s=np.full(k, now + 200.0),
        station_open_s=np.array(np.inf),
        station_close_s=np.array(np.inf),
        eclipse_start_s=np.array(np.inf),
        eclipse_end_s=np.array(np.inf),
        mission_time_s=np.array(now),
        mission_duration_s=np.array(11400.0),
    )


def test_v1_and_paper18_hashes_do_not_move():
    assert DEFAULT_SPEC.hash == get_spec("eomarl-v1").hash
    assert DEFAULT_SPEC.hash == V1_HASH and PAPER18_SPEC.hash == PAPER18_HASH
    assert not uses_claims(DEFAULT_SPEC) and not uses_claims(PAPER18_SPEC)


def test_v2_layout_extends_v1():
    v2 = get_spec("eomarl-v2")
    assert v2.version == 2 and v2.obs_dim == DEFAULT_SPEC.obs_dim + 2 * v2.k == 30
    assert uses_claims(v2) and v2.hash != DEFAULT_SPEC.hash
    assert set(DEFAULT_SPEC.fields) < set(v2.fields)
    assert get_spec("eomarl-v2-k6", 6).obs_dim == 5 + 5 * 6 + 5
    low, high = field_bounds(v2)
    i = v2.index("target_2_claim_capture")
    assert (low[i], high[i]) == (-1.0, 2.0)
    j = v2.index("target_2_claimed")
    assert (low[j], high[j]) == (0.0, 1.0)
    assert default_spec(4).hash == V1_HASH


def test_intent_rejects_bad_values():
    with pytest.raises(SpecError, match="sender"):
        Intent(sender=-1, target_id=3, capture_time_s=1.0, sent_time_s=0.0)
    with pytest.raises(SpecError, match="target_id"):
        Intent(sender=0, target_id=-2, capture_time_s=1.0, sent_time_s=0.0)
    with pytest.raises(SpecError, match="capture_time_s"):
        Intent(sender=0, target_id=1, capture_time_s=float("nan"), sent_time_s=0.0)
    with pytest.raises(SpecError, match="grace"):
        NeighbourClaims.from_intents([], grace_s=-1.0)


def test_from_intents_newest_per_sender_wins_and_own_ignored():
    intents = [
        Intent(1, 7, 150.0, 90.0),
        Intent(1, 9, 170.0, 95.0),  # supersedes sender 1's claim on 7
        Intent(2, 5, 300.0, 80.0),
        Intent(0, 3, 120.0, 99.0),  # our own: ignored
    ]
    table = NeighbourClaims.from_intents(intents, own_id=0)
    assert table.target_id.tolist() == [9, 5]
    assert table.expires_s.tolist() == [170.0 + DEFAULT_CLAIM_GRACE_S, 300.0 + DEFAULT_CLAIM_GRACE_S]
    claimed, when = claim_features(np.array([3, 7, 9, 5]), np.array(100.0), table, 5700.0)
    assert claimed.tolist() == [0.0, 0.0, 1.0, 1.0]
    assert when[0] == when[1] == TIME_HIGH
    assert when[2] == pytest.approx(70.0 / 5700.0) and when[3] == pytest.approx(200.0 / 5700.0)


def test_a_newer_intent_supersedes_only_claims_still_ahead():
    done = Intent(1, 4, 100.0, 90.0)  # imaged at 100 s
    ahead = Intent(1, 5, 200.0, 110.0)  # announced at 110 s for 200 s ...
    changed = Intent(1, 6, 180.0, 120.0)  # ... abandoned at 120 s for target 6
    assert standing_claims([changed, done, ahead]) == [done, changed]  # any order in
    table = NeighbourClaims.from_intents([ahead, changed, done, Intent(2, 9, 300.0, 100.0)])
    assert table.target_id.tolist() == [4, 6, 9] and table.sender.tolist() == [1, 1, 2]
    again = Intent(1, 4, 210.0, 200.0)  # target 4 announced again: the newer claim replaces it
    assert standing_claims([done, changed, again]) == [changed, again]
    many = [Intent(3, t, 10.0 * t, 10.0 * t) for t in range(CLAIMS_PER_SENDER + 3)]
    assert standing_claims(many) == many[-CLAIMS_PER_SENDER:]


def test_claims_expire_after_grace_and_empty_slots_never_match():
    table = NeighbourClaims.from_intents([Intent(1, 4, 100.0, 50.0)], grace_s=60.0)
    at = lambda t: claim_features(np.array([4, -1]), np.array(t), table, 5700.0)[0].tolist()  # noqa: E731
    assert at(160.0) == [1.0, 0.0]
    assert at(160.5) == [0.0, 0.0]
    # past the expected capture but within the grace: negative time until capture
    _, when = claim_features(np.array([4]), np.array(130.0), table, 5700.0)
    assert when[0] == pytest.approx(-30.0 / 5700.0)
    claimed, when = claim_features(np.array([4, -1]), np.array(0.0), NeighbourClaims.empty((), 3), 5700.0)
    assert claimed.tolist() == [0.0, 0.0] and when.tolist() == [TIME_HIGH, TIME_HIGH]


def test_batched_table_matches_one_receiver_tables():
    """The simulator's (B, N, M) table and the flight runtime's per-receiver tables encode alike."""
    rng = np.random.default_rng(3)
    b, n, k = 5, 4, 4
    slots = rng.integers(-1, 6, size=(b, n, k))
    now = rng.uniform(0, 200, size=(b, n))
    tgt = rng.integers(-1, 6, size=(b, n, n))
    cap = rng.uniform(0, 300, size=(b, n, n))
    batched = NeighbourClaims(tgt, cap, cap + DEFAULT_CLAIM_GRACE_S)
    claimed, when = claim_features(slots, now, batched, 5700.0)
    for e in range(b):
        for r in range(n):
            intents = [Intent(s, int(tgt[e, r, s]), float(cap[e, r, s]), 0.0) for s in range(n) if tgt[e, r, s] >= 0]
            one = NeighbourClaims.from_intents(intents)
            c1, w1 = claim_features(slots[e, r], now[e, r], one, 5700.0)
            np.testing.assert_array_equal(c1, claimed[e, r])
            np.testing.assert_allclose(w1, when[e, r])


def test_encode_v2_no_claims_equals_v1_plus_unclaimed():
    tel = _tel([3, 7, -1, 9])
    v1, v2 = encode(tel, DEFAULT_SPEC), encode(tel, get_spec("eomarl-v2"))
    spec2 = get_spec("eomarl-v2")
    for j, name in enumerate(DEFAULT_SPEC.fields):
        assert v2[spec2.index(name)] == v1[j]
    for i in range(4):
        assert v2[spec2.index(f"target_{i}_claimed")] == 0.0
        assert v2[spec2.index(f"target_{i}_claim_capture")] == TIME_HIGH
    table = NeighbourClaims.from_intents([Intent(2, 7, 400.0, 99.0)])
    obs = encode(tel, spec2, table)
    assert obs[spec2.index("target_1_claimed")] == 1.0
    assert obs[spec2.index("target_1_claim_capture")] == pytest.approx(300.0 / 5700.0)
    assert obs.dtype == np.float32 and obs.shape == (30,)
    # v1 ignores claims entirely
    np.testing.assert_array_equal(encode(tel, DEFAULT_SPEC, table), v1)


def test_claim_table_batch_must_match_telemetry():
    with pytest.raises(SpecError, match="batch shape"):
        claim_features(np.zeros((2, 4), dtype=np.int64), np.zeros(2), NeighbourClaims.empty((3,), 2), 5700.0)


def test_claim_precedence_earlier_capture_then_lower_id():
    from interfaces.intent import CLAIM_TIE_S, claim_beats

    tgt = np.array([5, 5, 5, 6])
    cap = np.array([100.0, 100.0 + CLAIM_TIE_S / 2, 90.0, 500.0])
    snd = np.array([1, 3, 4, 0])
    # receiver 2 captures target 5 at 100 s: sender 1 ties and is lower (wins), 3 ties and is higher
    # (loses), 4 is earlier (wins), a claim on another target always counts
    assert claim_beats(tgt, cap, snd, np.array(5), np.array(100.0), np.array(2)).tolist() == [True, False, True, True]
    assert claim_beats(tgt, cap, snd, np.array(-1), np.array(np.inf), np.array(2)).all()
    own = Intent(2, 5, 100.0, 50.0)
    intents = [Intent(int(s), int(t), float(c), 40.0) for s, t, c in zip(snd, tgt, cap, strict=True)]
    table = NeighbourClaims.from_intents(intents, own_id=2, own_intent=own)
    assert table.target_id.tolist() == [6, 5, 5]  # senders 0, 1, 4; sender 3 yields to us


def test_claim_greedy_skips_claimed_targets_and_needs_claims():
    from interfaces.baselines import ALL_RULE_NAMES, RULE_NAMES, claim_greedy_actions, rule_policy

    spec = get_spec("eomarl-v2")
    tel = _tel([3, 7, 9, 5])
    tel = SatelliteTelemetry(**{**tel.__dict__, "target_priority": np.array([0.2, 0.9, 0.8, 0.1])})
    mask = np.array([True] * 4 + [False, True, True])
    none = encode(tel, spec)
    assert claim_greedy_actions(none, mask, spec) == 1  # nothing claimed: greedy's best
    obs = encode(tel, spec, NeighbourClaims.from_intents([Intent(1, 7, 150.0, 90.0)]))
    assert claim_greedy_actions(obs, mask, spec) == 2  # 7 claimed: the next best, 9
    every = NeighbourClaims.from_intents([Intent(s, t, 150.0, 90.0) for s, t in enumerate((3, 7, 9, 5))])
    assert claim_greedy_actions(encode(tel, spec, every), mask, spec) == 6  # all claimed: charge
    assert "claim-greedy" in ALL_RULE_NAMES and "claim-greedy" not in RULE_NAMES
    with pytest.raises(SpecError, match="eomarl-v2"):
        rule_policy("claim-greedy", DEFAULT_SPEC)
