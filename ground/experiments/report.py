"""``eomarl sweep report DIR``: one table and one learning-curve figure for any sweep.

Reads the sweep's ledger (``DIR/sweep.json``) and its trials' run directories and writes,
into ``DIR/report/`` (the files of :mod:`.aggregate`):

- ``summary.csv``: per condition x algorithm, the final return mean ± std and 95 % CI over
  seeds, the rule baselines (every rule of interfaces.baselines.RULE_NAMES) of the condition's scenario
  beside it;
- ``curves.csv``, ``baselines.csv``, ``runs.csv``, ``run_curves/``;
- ``learning_curves.png``: mean ± std over seeds against env steps, a panel per scenario,
  baselines as horizontal lines (:func:`ground.experiments.plots.plot_sweep`).

Trials that have not logged an update yet are left out of the statistics (``runs.csv``
says which); baselines are cached in ``DIR/baselines/``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ground.experiments.sweepfile import Trial

REPORT_DIR = "report"


@dataclass
class Report:
    name: str
    out: Path
    trials: list[Trial]
    states: dict = field(default_factory=dict)  # trial name -> ledger state
    files: dict = field(default_factory=dict)
    figure: Path | None = None
    baseline_episodes: int = 32  # episodes of each rule baseline (seed 0), as the sweep file set them


def write_report(sweep_dir: str | Path, out: str | Path | None = None, log=print) -> Report:
    """Aggregate the sweep in ``sweep_dir`` into ``out`` (default ``sweep_dir/report``)."""
    from ground.experiments import aggregate, plots
    from ground.experiments.runner import ledger_trials

    sweep_dir = Path(sweep_dir)
    ledger, trials = ledger_trials(sweep_dir)
    out = Path(out) if out is not None else sweep_dir / REPORT_DIR
    states = {name: s.get("state", "pending") for name, s in ledger.get("states", {}).items()}
    report = Report(ledger["name"], out, trials, states, baseline_episodes=int(ledger.get("baseline_episodes", 32)))
    report.files = aggregate.write_all(
        trials, out, sweep_dir / "baselines", int(ledger.get("curve_bins", 20)), None, report.baseline_episodes, log=log
    )
    if any((t.run_dir / "metrics.csv").exists() for t in trials):
        n_seeds = len({t.seed for t in trials})
        title = f"sweep {ledger['name']}: mean ± std over {n_seeds} seed{'s' if n_seeds != 1 else ''}"
        report.figure = plots.plot_sweep(trials, out, title)
    return report
