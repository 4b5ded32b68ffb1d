"""The transfer table: verdicts, resume, markdown (no Basilisk: run_transfer is replaced)."""

import json

import pytest

from ground.crosscheck import table


def _row(scenario, policy, ours, bsk, fail_o=(0,), fail_b=(0,), seed=0):
    def stats(r, f):
        return {
            "return": list(r),
            "unique_captures": [1.0] * len(r),
            "failures": list(f),
            "steps": [10.0] * len(r),
        }

    return {
        "scenario": scenario,
        "policy": policy,
        "episodes": len(ours),
        "seed": seed,
        "ours": stats(ours, fail_o * len(ours) if len(fail_o) == 1 else fail_o),
        "bsk": stats(bsk, fail_b * len(bsk) if len(fail_b) == 1 else fail_b),
        "wall_s": {"ours": 0, "bsk": 0},
    }


def test_verdict_return_tolerance_is_the_larger_of_10_percent_and_the_std():
    # BSK mean 100, std 0: 10 % -> a gap of 9 passes, 11 fails
    assert table.row_verdict(_row("s", "g", [91.0], [100.0]))["return_ok"]
    assert not table.row_verdict(_row("s", "g", [89.0], [100.0]))["return_ok"]
    # BSK std 20 (episodes 80, 120): a gap of 15 passes though it is above 10 %
    v = table.row_verdict(_row("s", "g", [85.0, 85.0], [80.0, 120.0]))
    assert v["return_tol"] == pytest.approx(20.0) and v["return_ok"]


def test_verdict_failure_fraction_within_20_points():
    five = [1.0] * 5
    assert table.row_verdict(_row("s", "r", five, five, (0, 0, 0, 0, 1), (0, 0, 0, 0, 0)))["failure_ok"]  # 20 pts
    v = table.row_verdict(_row("s", "r", five, five, (0, 0, 0, 0, 0), (1, 2, 0, 0, 0)))  # 0 % vs 40 %
    assert v["failure_frac_bsk"] == pytest.approx(0.4) and not v["failure_ok"]


def test_scenario_order_covers_every_preset_once():
    from sim.scenarios import scenario_names

    names = table.table_scenarios()
    assert sorted(names) == sorted(scenario_names()) and len(names) == 40
    assert names[:3] == ["single", "cluster", "walker"]


def test_run_table_writes_each_row_and_resumes(tmp_path, monkeypatch):
    calls = []

    def fake_transfer(scenario, policies, episodes, seed=0, progress=None, on_row=None, **_):
        rows = []
        for p in policies:
            calls.append((scenario, p))
            row = _row(scenario, p, [50.0] * episodes, [52.0] * episodes, seed=seed)
            on_row(row)
            rows.append(row)
        return rows

    import ground.crosscheck.transfer as transfer

    monkeypatch.setattr(transfer, "run_transfer", fake_transfer)
    table.run_table(tmp_path, scenarios=["single", "cluster"], episodes=2)
    assert calls == [("single", "random"), ("single", "greedy"), ("cluster", "random"), ("cluster", "greedy")]
    data = json.loads((tmp_path / table.TABLE_JSON).read_text())
    assert len(data["rows"]) == 4 and all(r["verdict"]["return_ok"] for r in data["rows"])
    assert "4 of 4 rows agree" in (tmp_path / table.TABLE_MD).read_text()
    # a rerun skips what is there; more episodes or a new scenario runs again
    calls.clear()
    table.run_table(tmp_path, scenarios=["single", "cluster", "walker"], episodes=2)
    assert calls == [("walker", "random"), ("walker", "greedy")]
    calls.clear()
    table.run_table(tmp_path, scenarios=["single"], policies=["greedy"], episodes=3)
    assert calls == [("single", "greedy")]
    assert len(json.loads((tmp_path / table.TABLE_JSON).read_text())["rows"]) == 6
    # remeasure runs the named rows again, in both simulators, and replaces them in place
    calls.clear()
    monkeypatch.setattr(
        transfer,
        "run_transfer",
        lambda scenario, policies, episodes, seed=0, progress=None, on_row=None, **_: [
            (calls.append((scenario, p)), on_row(_row(scenario, p, [40.0] * episodes, [60.0] * episodes)))
            for p in policies
        ],
    )
    table.run_table(tmp_path, scenarios=["cluster"], policies=["random"], episodes=2, remeasure=True)
    assert calls == [("cluster", "random")]
    rows = {(r["scenario"], r["policy"]): r for r in json.loads((tmp_path / table.TABLE_JSON).read_text())["rows"]}
    assert len(rows) == 6 and rows[("cluster", "random")]["bsk"]["return"] == [60.0, 60.0]
    assert (
        not rows[("cluster", "random")]["verdict"]["return_ok"] and rows[("cluster", "greedy")]["verdict"]["return_ok"]
    )


def test_remeasure_needs_named_rows():
    from typer.testing import CliRunner

    from ground.cli.crosscheck import crosscheck_app

    res = CliRunner().invoke(crosscheck_app, ["table", "--remeasure"])
    assert res.exit_code == 2 and "--remeasure needs the rows named with --scenario" in res.output
    res = CliRunner().invoke(crosscheck_app, ["table", "--remeasure", "--scenario", "single", "--refresh-ours"])
    assert res.exit_code == 2 and "not --refresh-ours" in res.output


def test_wheel_trace_markdown_reads_a_summary():
    from ground.crosscheck.wheel_trace import trace_markdown

    s = {
        "wheel_rpm_start": [3000.0, -3000.0, 3000.0],
        "battery_max_abs_wh": 4.2,
        "battery_final_wh": -1.0,
        "wheel_cost_final_wh": {"ours": 12.0, "bsk": 10.0},
        "wheel_cost_by_phase_wh": {"charge": {"ours_wh": 1.0, "bsk_wh": 2.0}},
        "wheel_speed_max_abs_rpm": 800.0,
        "wheel_speed_rms_rpm": 300.0,
        "peak_wheel_rpm": {"ours": 5000, "bsk": 4900},
        "failed_at_s": {"ours": [None], "bsk": [None]},
        "steps": {"ours": 200, "bsk": 210},
    }
    md = trace_markdown({"single": {"summary": s}})
    assert "| start wheel speeds [rpm] | +3000 / -3000 / +3000 |" in md
    assert "12.0 / 10.0" in md and "charge +1.0 / +2.0" in md


def test_committed_table_pairs_both_simulators_and_its_verdicts_recompute():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "results" / "crosscheck" / table.TABLE_JSON
    if not path.exists():
        pytest.skip("no committed transfer table yet (make crosscheck-table)")
    rows = json.loads(path.read_text())["rows"]
    assert {r["policy"] for r in rows} == {"random", "greedy"}
    for r in rows:
        assert len(r["ours"]["return"]) == len(r["bsk"]["return"]) >= 5, r["scenario"]
        assert r["verdict"] == table.row_verdict(r), r["scenario"]
