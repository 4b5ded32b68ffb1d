"""The study tables of ``docs/results.md``, rendered from the committed CSVs of each study.

The page marks each table with a pair of HTML comments, ``<!-- table:STUDY -->`` and
``<!-- /table:STUDY -->`` (``STUDY`` a folder under ``results/``; ``coordination-eval`` for the
coordination study's evaluation statistics, ``basilisk`` for the trained runs played in BSK-RL).
:func:`refresh_page` replaces what lies between them with the table rendered from that folder's
``summary.csv`` (or ``coordination.csv``, or ``results/basilisk-eval/*/transfer.json``), so no
number in a table is copied by hand; ``eomarl experiment page`` runs it (``--check`` only reports
stale tables), and a test keeps the committed page equal to its CSVs. Prose may quote a table's
``mean ± std`` cells; :func:`quoted_pairs` and :func:`table_pairs` let a test check every quote.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ground.experiments.aggregate_csv import read_csv
from ground.experiments.aggregate_stats import nanmean, nanstd
from ground.experiments.errors import SweepError
from ground.rl.algo_names import LABELS

OTHER_RULES = ("earliest", "spread", "resource_greedy")
"""The rule baselines the study tables show in their "best other rule" column (summary.csv columns)."""

_MARK = re.compile(r"<!-- table:(?P<name>[a-z0-9-]+) -->\n(?P<body>.*?)<!-- /table:(?P=name) -->", re.S)
_EVAL_DIR = re.compile(r"(?P<scenario>[a-z0-9-]+)-(?P<algo>[a-z]+)-s(?P<seed>\d+)")
_PAIR = re.compile(r"(?<![\d.])(-?\d+(?:\.\d+)?) ± (\d+(?:\.\d+)?)")


def _f(row: dict, key: str) -> float:
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return math.nan


def _num(value: float, spec: str = ".1f") -> str:
    return format(value, spec) if math.isfinite(value) else "-"


def _pm(mean: float, std: float, spec: str = ".1f") -> str:
    return f"{_num(mean, spec)} ± {_num(std, spec)}" if math.isfinite(mean) else "-"


def _ci(half_width: float) -> str:
    return "± " + _num(half_width) if math.isfinite(half_width) else "-"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def study_table(study_dir: Path) -> str:
    """One row per condition x algorithm of ``study_dir/summary.csv``: final return mean ± std over
    the seeds (population std, as summary.csv) and its 95 % confidence half-width, the return at 20k
    env steps, drops per run, the share of training episodes that ended in a failure, the rule
    baselines (random, greedy and the best of the other rules) and the mean training wall time per
    run [s]."""
    path = Path(study_dir) / "summary.csv"
    if not path.is_file():
        raise SweepError(f"{path}: no summary.csv (run `eomarl experiment {Path(study_dir).name}` first)")
    header = [
        "condition", "algorithm", "seeds", "final return", "95 % CI", "return at 20k", "drops/run",
        "failed train. episodes", "random", "greedy", "best other rule", "wall s/run",
    ]  # fmt: skip
    rows = []
    for r in read_csv(path):
        others = [(rule, _f(r, f"{rule}_return")) for rule in OTHER_RULES]
        others = [(rule, v) for rule, v in others if math.isfinite(v)]
        best = max(others, key=lambda o: o[1]) if others else None
        rows.append(
            [
                r["condition"],
                LABELS.get(r["algo"], r["algo"]),
                r["n_seeds"],
                _pm(_f(r, "final_return_mean"), _f(r, "final_return_std")),
                _ci(_f(r, "final_return_ci95")),
                _pm(_f(r, "return_20k_mean"), _f(r, "return_20k_std")),
                _num(_f(r, "drops_per_run")),
                _num(_f(r, "train_failure_rate"), ".3f"),
                _num(_f(r, "random_return")),
                _num(_f(r, "greedy_return")),
                f"{best[0].replace('_', '-')} {_num(best[1])}" if best else "-",
                _num(_f(r, "wall_s_mean"), ".0f"),
            ]
        )
    return _table(header, rows)


def coordination_eval_table(study_dir: Path) -> str:
    """Per algorithm, mean ± std over the seeds of ``study_dir/coordination.csv`` (evaluation episodes of
    each trained run): return, unique and all images, duplicate share, specialisation, images per satellite."""
    path = Path(study_dir) / "coordination.csv"
    if not path.is_file():
        raise SweepError(f"{path}: no coordination.csv (run `eomarl experiment coordination` first)")
    rows = read_csv(path)
    sats = sorted(k for k in rows[0] if k.startswith("images_sat")) if rows else []
    header = ["algorithm", "seeds", "eval return", "unique images", "all images", "duplicate share", "specialisation"]
    header.append("images " + " / ".join(s.removeprefix("images_") for s in sats))
    out = []
    for algo in dict.fromkeys(r["algo"] for r in rows):
        mine = [r for r in rows if r["algo"] == algo]

        def col(key: str, mine: list[dict] = mine) -> np.ndarray:
            return np.array([_f(r, key) for r in mine])

        def stat(key: str, spec: str = ".1f") -> str:
            return _pm(nanmean(col(key)), nanstd(col(key)), spec)  # population std, as summary.csv's

        out.append(
            [
                LABELS.get(algo, algo),
                str(len(mine)),
                stat("return"),
                stat("unique_images", ".0f"),
                stat("images", ".0f"),
                stat("duplicate_share", ".2f"),
                stat("specialisation", ".2f"),
                " / ".join(_num(float(np.mean(col(s))), ".0f") for s in sats),
            ]
        )
    return _table(header, out)


def basilisk_table(eval_dir: Path) -> str:
    """Per study, scenario and algorithm, the trained runs' exported bundles played in both simulators
    (``eval_dir/<study>-<scenario>-<algo>-s<seed>/transfer.json``, written by ``make crosscheck-studies``:
    one episode each, seed 0, greedy actions): return mean ± std over the seeds in ours and in BSK-RL,
    the mean gap (ours - BSK-RL) and the episodes with a failed satellite in each."""
    cells: dict[tuple[str, str, str], list[dict]] = {}
    for path in sorted(Path(eval_dir).glob("*/transfer.json")):
        parts = path.parent.name.split("-", 1)
        named = _EVAL_DIR.fullmatch(parts[1]) if len(parts) == 2 else None
        if named is None:
            raise SweepError(f"{path.parent}: not named <study>-<scenario>-<algo>-s<seed> (study_basilisk_eval.sh)")
        try:
            rows = json.loads(path.read_text())["rows"]
        except (ValueError, KeyError, TypeError) as exc:
            raise SweepError(f"{path}: not a crosscheck transfer result ({exc})") from None
        cells.setdefault((parts[0], named["scenario"], named["algo"]), []).extend(rows)
    if not cells:
        raise SweepError(f"{eval_dir}: no transfer.json (run `make crosscheck-studies` first)")
    header = [
        "study",
        "scenario",
        "algorithm",
        "seeds",
        "return, ours",
        "return, BSK-RL",
        "gap",
        "failed ep., ours / BSK",
    ]
    out = []
    algo_order = list(LABELS)

    def order(key: tuple[str, str, str]) -> tuple:
        return key[0] != "multi", key[1], algo_order.index(key[2]) if key[2] in algo_order else len(algo_order)

    for (study, scenario, algo), rows in sorted(cells.items(), key=lambda kv: order(kv[0])):
        ours = np.array([r["ours"]["return"][0] for r in rows])
        bsk = np.array([r["bsk"]["return"][0] for r in rows])
        fail_ours = sum(r["ours"]["failures"][0] > 0 for r in rows)
        fail_bsk = sum(r["bsk"]["failures"][0] > 0 for r in rows)
        out.append(
            [
                study, scenario, LABELS.get(algo, algo), str(len(rows)), _pm(nanmean(ours), nanstd(ours)),
                _pm(nanmean(bsk), nanstd(bsk)), f"{nanmean(ours - bsk):+.1f}", f"{fail_ours} / {fail_bsk}",
            ]
        )  # fmt: skip
    return _table(header, out)


RENDERERS: dict[str, Callable[[Path], str]] = {
    "coordination-eval": lambda root: coordination_eval_table(root / "coordination"),
    "basilisk": lambda root: basilisk_table(root / "basilisk-eval"),
}
"""Tables that are not a study's summary table: marker name -> renderer of the results root."""


def render(name: str, results_root: Path) -> str:
    """The table a marker names, from the CSVs under ``results_root``."""
    if name in RENDERERS:
        return RENDERERS[name](Path(results_root))
    return study_table(Path(results_root) / name)


def refresh_page(text: str, results_root: Path) -> tuple[str, list[str]]:
    """``text`` with every marked table rendered afresh from ``results_root``, and the markers whose table changed."""
    changed: list[str] = []

    def replace(m: re.Match) -> str:
        body = render(m["name"], results_root)
        if body != m["body"]:
            changed.append(m["name"])
        return f"<!-- table:{m['name']} -->\n{body}<!-- /table:{m['name']} -->"

    new = _MARK.sub(replace, text)
    return new, changed


def marked_tables(text: str) -> list[str]:
    """The names of the tables the page marks, in order."""
    return [m["name"] for m in _MARK.finditer(text)]


def table_pairs(text: str) -> set[str]:
    """Every ``mean ± std`` cell of the page's marked tables."""
    return {f"{a} ± {b}" for m in _MARK.finditer(text) for a, b in _PAIR.findall(m["body"])}


def quoted_pairs(text: str) -> set[str]:
    """Every ``mean ± std`` the page quotes outside its marked tables."""
    return {f"{a} ± {b}" for a, b in _PAIR.findall(_MARK.sub("", text))}
