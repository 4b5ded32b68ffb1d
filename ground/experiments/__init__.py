"""Paper-reproduction studies: grids of training runs, a process scheduler, CSVs and figures.

``eomarl experiment STUDY --config smoke|full|FILE --jobs N --out results/STUDY`` runs
:func:`run_study`: expand the study (:mod:`.studies`), train every unfinished run in its own
process (:mod:`.scheduler`, :mod:`.worker`), compute the random/greedy baselines
(:mod:`.baselines`), write the CSVs (:mod:`.aggregate`) and the figures (:mod:`.plots`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ground.experiments.studies import STUDIES, Budget, Study, get_study, load_budget

DEFAULT_RUNS_ROOT = Path("runs") / "experiments"


@dataclass
class StudyResult:
    study: Study
    budget: Budget
    out: Path
    outcomes: list = field(default_factory=list)
    files: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)

    @property
    def failed(self) -> list:
        return [o for o in self.outcomes if o.result in ("failed", "busy")]

    @property
    def complete(self) -> bool:
        return all(o.spec.status() == "done" for o in self.outcomes)


def run_study(
    name: str,
    config: str | Path = "smoke",
    jobs: int = 2,
    out: str | Path | None = None,
    runs_root: str | Path | None = None,
    train: bool = True,
    log=print,
    worker_args: tuple[str, ...] = (),
) -> StudyResult:
    """Run (or, with ``train=False``, only aggregate) a study; returns what it did and wrote."""
    from ground.experiments import aggregate, plots, scheduler

    study = get_study(name)
    budget = load_budget(name, config)
    out = Path(out) if out is not None else Path("results") / name
    root = Path(runs_root) if runs_root is not None else DEFAULT_RUNS_ROOT / budget.config
    specs = scheduler.expand(study, budget, root)
    result = StudyResult(study, budget, out)
    if train:
        result.outcomes = scheduler.run_all(specs, jobs=jobs, log=log, worker_args=worker_args)
    else:
        result.outcomes = [scheduler.RunOutcome(s, s.status(), "skipped") for s in specs]
    result.files = aggregate.write_all(study, budget, specs, out, root / "baselines", log=log)
    if any((s.run_dir / "metrics.csv").exists() for s in specs):
        result.figures = plots.plot_study(study, out)
    return result


__all__ = ["STUDIES", "DEFAULT_RUNS_ROOT", "StudyResult", "get_study", "load_budget", "run_study"]
