"""The replay comparison (ground.crosscheck.replay) on hand-built records: no Basilisk needed."""

import numpy as np

from ground.crosscheck import replay


def _record(t, battery_wh, failed_at=(np.nan, np.nan), kinds=None):
    t = np.asarray(t, float)
    n = len(battery_wh[0])
    return {
        "kinds": kinds if kinds is not None else [[0] * n] * (t.size - 1),
        "t": t,
        "battery": np.asarray(battery_wh, float) * replay.WH,
        "storage": np.zeros((t.size, n)),
        "wheels": np.zeros((t.size, n * 3)),
        "failed_at": np.asarray(failed_at, float),
    }


def test_a_capture_goes_to_the_slot_that_lists_its_target():
    assert replay.slot_of(17, np.array([4, 17, 9, -1])) == 1
    assert replay.slot_of(17, np.array([4, 9, -1, -1])) == -1  # not listed: sent as charging
    assert replay.slot_of(-1, np.array([-1, -1, -1, -1])) == -1  # an empty slot is no target
    # an unlisted target: the same slot, else the last listed one, else charging (action 6 with K = 4)
    assert replay.fallback_slot(3, np.array([4, 9, 2, 8]), 6) == 3
    assert replay.fallback_slot(3, np.array([4, 9, -1, -1]), 6) == 1
    assert replay.fallback_slot(0, np.array([-1, -1, -1, -1]), 6) == 6


def test_bsk_rl_gets_the_decision_in_force_at_its_time():
    starts = np.array([0.0, 24.0, 184.0])
    assert [replay.decision_at(starts, t) for t in (0.0, 23.9, 24.0, 27.0, 183.0, 184.0, 500.0)] == [
        0,
        0,
        1,
        1,
        1,
        2,
        2,
    ]


def test_summary_gives_failures_lowest_charge_and_the_battery_gap():
    # satellite 0 loses 1 Wh more here than in BSK-RL by the end; satellite 1 agrees
    kinds = [[0, 3], [0, 0], [2, 0], [0, 1]]  # per step: capture, downlink, desaturate, charge (TASKS)
    ours = _record([0, 20, 40, 90, 120], [[10, 10], [9, 10], [8, 9], [7, 8], [6, 8]], (120.0, np.nan), kinds)
    ours["energy_j"] = {"wheel_motor": np.array([7200.0, 0.0])}
    ours.update({"return": 12.5, "unique_captures": 20})
    bsk = _record([0, 20, 41, 60, 120], [[10, 10], [9.5, 10], [8.5, 9], [8, 8.5], [7, 8]])
    bsk.update(captures=5, unlisted=2, **{"return": 11.0, "unique_captures": 18})
    out = replay.summarize(ours, bsk, "cluster-random", 3, "bundle:b")
    s = out["summary"]
    assert s["steps"] == {"ours": 4, "bsk": 4}
    assert s["failed_at_s"] == {"ours": [120.0, None], "bsk": [None, None]}
    assert s["lowest_battery_wh"] == {"ours": [6.0, 8.0], "bsk": [7.0, 8.0]}
    assert s["battery_gap_wh"]["at_end"] == [-1.0, 0.0]
    assert s["battery_gap_wh"]["max_abs"][0] == 1.0
    assert (s["captures_sent"], s["captures_not_listed_in_bsk"]) == (5, 2)
    # steps of 20, 20, 50 and 30 s
    assert s["task_time_share"]["ours"][0] == {"capture": 0.583, "downlink": 0.0, "desaturate": 0.417, "charge": 0.0}
    assert s["task_time_share"]["ours"][1] == {"capture": 0.583, "downlink": 0.25, "desaturate": 0.0, "charge": 0.167}
    assert s["ours_energy_wh"] == {"wheel_motor": [2.0, 0.0]}
    assert len(out["series"]["grid_t"]) == 13  # 0..120 s every 10 s
    assert s["return"] == {"ours": 12.5, "bsk": 11.0} and s["unique_captures"] == {"ours": 20, "bsk": 18}
    table = replay.replay_markdown([out])
    assert "| cluster-random | bundle:b | 3 | 4 / 4 | 5 / 2 | 120 - / - - | 6.0 8.0 / 7.0 8.0 |" in table
    assert table.rstrip().endswith("| 12.5 (20) / 11.0 (18) |")
    # a summary written before returns were recorded renders them as '-'
    del s["return"], s["unique_captures"]
    assert replay.replay_markdown([out]).rstrip().endswith("| - / - |")


def test_observation_gap_compares_decisions_taken_at_the_same_time():
    ours = {"t": np.array([0.0, 10.0, 20.0, 30.0]), "obs": np.array([[[0.0, 1.0]], [[0.5, 1.0]], [[1.0, 1.0]]])}
    # BSK-RL decides at 0.2 s (ours at 0), 15 s (none of ours within 0.5 s) and 20.4 s (ours at 20)
    bsk = {"obs_t": np.array([0.2, 15.0, 20.4]), "obs": np.array([[[0.2, 1.0]], [[9.0, 9.0]], [[0.6, 1.1]]])}
    gap = replay.observation_gap(ours, bsk, ("a", "b"))
    assert gap["matched_decisions"] == 2
    assert gap["largest"] == [["a", 0.3], ["b", 0.05]]  # mean of |0 - 0.2|, |1 - 0.6|; of 0, 0.1
    assert replay.observation_gap(ours, bsk, ()) == {"matched_decisions": 0, "largest": []}
    assert replay.observation_gap({"t": ours["t"]}, bsk, ("a", "b"))["matched_decisions"] == 0
