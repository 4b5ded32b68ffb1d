"""docs/results.md's tables are rendered from the committed study CSVs (ground.experiments.results_page)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from ground.cli import app
from ground.experiments.aggregate import SUMMARY_HEADER
from ground.experiments.errors import SweepError
from ground.experiments.results_page import (
    marked_tables,
    quoted_pairs,
    refresh_page,
    study_table,
    table_pairs,
)

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "results.md"
STUDIES = ("single-resources", "single-randomness", "multi", "coordination")


def _summary(path: Path, rows: list[dict]) -> None:
    path.mkdir(parents=True, exist_ok=True)
    lines = [",".join(SUMMARY_HEADER)]
    for r in rows:
        lines.append(",".join(str(r.get(k, "")) for k in SUMMARY_HEADER))
    (path / "summary.csv").write_text("\n".join(lines) + "\n")


ROW = {
    "condition": "cluster",
    "scenario": "cluster",
    "algo": "mappo",
    "n_seeds": 3,
    "env_steps": 20224,
    "final_return_mean": 101.26,
    "final_return_std": 3.04,
    "final_return_ci95": 8.1,
    "return_20k_mean": 99.94,
    "return_20k_std": 2.5,
    "drops_per_run": 0.333333,
    "train_failure_rate": 0.0125,
    "wall_s_mean": 91.4,
    "wall_s_max": 95,
    "random_return": 95.5,
    "greedy_return": 93.6,
    "earliest_return": 97.25,
    "spread_return": 104.04,
    "resource_greedy_return": 90.0,
}


def test_study_table_renders_the_summary_cells(tmp_path):
    _summary(tmp_path / "multi", [ROW, {**ROW, "algo": "ippo", "final_return_ci95": "", "spread_return": ""}])
    lines = study_table(tmp_path / "multi").splitlines()
    assert lines[0].startswith("| condition | algorithm | seeds | final return | 95 % CI |")
    assert lines[2] == (
        "| cluster | MAPPO | 3 | 101.3 ± 3.0 | ± 8.1 | 99.9 ± 2.5 | 0.3 | 0.013 | 95.5 | 93.6 | spread 104.0 | 91 |"
    )
    # a missing CI (one seed) and a missing rule are shown as such, the best of the rest is named
    assert "| IPPO | 3 | 101.3 ± 3.0 | - |" in lines[3] and "earliest 97.2" in lines[3]


def test_refresh_rewrites_only_marked_tables_and_reports_which(tmp_path):
    _summary(tmp_path / "multi", [ROW])
    text = "intro 1.0 ± 2.0\n<!-- table:multi -->\n| stale |\n<!-- /table:multi -->\noutro\n"
    new, changed = refresh_page(text, tmp_path)
    assert changed == ["multi"] and new.startswith("intro 1.0 ± 2.0\n<!-- table:multi -->\n| condition")
    assert new.endswith("<!-- /table:multi -->\noutro\n")
    assert refresh_page(new, tmp_path) == (new, [])  # idempotent
    assert marked_tables(new) == ["multi"]
    assert "101.3 ± 3.0" in table_pairs(new) and quoted_pairs(new) == {"1.0 ± 2.0"}


def test_a_missing_study_is_a_typed_error(tmp_path):
    with pytest.raises(SweepError, match="no summary.csv"):
        refresh_page("<!-- table:multi -->\n<!-- /table:multi -->\n", tmp_path)


def test_page_command_checks_and_rewrites(tmp_path):
    _summary(tmp_path / "results" / "multi", [ROW])
    page = tmp_path / "results.md"
    page.write_text("<!-- table:multi -->\n| stale |\n<!-- /table:multi -->\n")
    runner = CliRunner()
    args = ["experiment", "page", "--page", str(page), "--results", str(tmp_path / "results")]
    res = runner.invoke(app, [*args, "--check"], terminal_width=200)
    assert res.exit_code == 1 and "multi: stale" in res.output
    assert "| stale |" in page.read_text()  # --check writes nothing
    res = runner.invoke(app, args, terminal_width=200)
    assert res.exit_code == 0 and "1 rewritten" in res.output and "101.3 ± 3.0" in page.read_text()
    assert runner.invoke(app, [*args, "--check"], terminal_width=200).exit_code == 0
    res = runner.invoke(app, ["experiment", "page", "--page", str(tmp_path / "nope.md")], terminal_width=200)
    assert res.exit_code == 2 and "nope.md" in res.output


def test_committed_page_tables_equal_the_committed_csvs():
    text = PAGE.read_text()
    names = marked_tables(text)
    for study in STUDIES:
        assert study in names, f"docs/results.md has no table of {study}"
    new, changed = refresh_page(text, ROOT / "results")
    assert changed == [], f"stale tables in docs/results.md (run `eomarl experiment page`): {changed}"


def test_every_mean_and_std_the_page_quotes_is_a_table_cell():
    """The claims table and the prose quote numbers from the tables, never numbers of their own."""
    text = PAGE.read_text()
    stray = quoted_pairs(text) - table_pairs(text)
    assert not stray, f"docs/results.md quotes mean ± std pairs that no table holds: {sorted(stray)}"


def test_basilisk_table_averages_the_seeds_of_each_cell(tmp_path):
    import json

    from ground.experiments.results_page import basilisk_table

    def row(ours, bsk, fail_bsk=0.0):
        return {"ours": {"return": [ours], "failures": [0.0]}, "bsk": {"return": [bsk], "failures": [fail_bsk]}}

    cases = {"multi-cluster-random-mappo-s1": row(50.0, 40.0, 1.0), "multi-cluster-random-mappo-s2": row(70.0, 60.0)}
    cases["coordination-cluster-hetero-storage-ippo-s1"] = row(100.0, 101.0)
    for name, r in cases.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "transfer.json").write_text(json.dumps({"meta": {}, "rows": [r]}))
    lines = basilisk_table(tmp_path).splitlines()
    assert "| coordination | cluster-hetero-storage | IPPO | 1 | 100.0 ± 0.0 | 101.0 ± 0.0 | -1.0 | 0 / 0 |" in lines
    assert "| multi | cluster-random | MAPPO | 2 | 60.0 ± 10.0 | 50.0 ± 10.0 | +10.0 | 0 / 1 |" in lines
    with pytest.raises(SweepError, match="no transfer.json"):
        basilisk_table(tmp_path / "empty")
    (tmp_path / "multi-cluster-ippo-s9").mkdir()
    (tmp_path / "multi-cluster-ippo-s9" / "transfer.json").write_text("{not json")
    with pytest.raises(SweepError, match="not a crosscheck transfer result"):
        basilisk_table(tmp_path)
    (tmp_path / "multi-cluster-ippo-s9" / "transfer.json").unlink()
    (tmp_path / "stray").mkdir()
    (tmp_path / "stray" / "transfer.json").write_text("{}")
    with pytest.raises(SweepError, match="not named"):
        basilisk_table(tmp_path)
