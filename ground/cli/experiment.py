"""``eomarl experiment STUDY``: the paper's studies as commands (see :mod:`ground.experiments`).

Each command runs a grid of training runs (condition x algorithm x seed) as separate
processes, ``--jobs`` at a time, skipping finished runs and resuming interrupted ones, then
writes CSVs and PNG figures into ``--out`` (default ``results/STUDY``). Budgets:
``--config smoke`` (CI), ``--config full`` (the committed results) or a TOML budget file
(layout of ``ground/configs/studies.toml``).
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from ground.cli.common import fail, input_file, number, output_dir
from interfaces.errors import EomarlError

console = Console(width=None if sys.stdout.isatty() else 160)
experiment_app = typer.Typer(help="Reproduce the paper's studies: training grids, CSVs and figures.",
                             no_args_is_help=True)


def _friendly(fn):
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except EomarlError as exc:
            fail(exc)
        except KeyboardInterrupt:
            console.print("[yellow]interrupted[/]: finished runs and checkpoints are kept; rerun to continue")
            raise typer.Exit(code=130) from None

    return wrapper


def _run(name: str, config: str, jobs: int, out: Path | None, runs: Path | None, no_train: bool) -> None:
    from ground.experiments import run_study
    from ground.experiments.aggregate import read_csv

    result = run_study(name, config, jobs=jobs, out=out, runs_root=runs, train=not no_train,
                       log=lambda m: console.print(m, highlight=False))
    b = result.budget
    console.print(f"[bold]{name}[/] ({b.config}): {len(result.outcomes)} runs, {b.total_env_steps:,} env steps "
                  f"each, seeds {list(b.seeds)}; outputs in {result.out}")
    table = Table(title=f"{name}: final return (mean ± std over seeds)")
    for col in ("condition", "algo", "seeds", "final return", "at 20k", "fail rate", "random", "greedy", "wall s"):
        table.add_column(col, justify="right" if col not in ("condition", "algo") else "left")
    for r in read_csv(result.files["summary"]):
        table.add_row(r["condition"], r["algo"], r["n_seeds"],
                      f"{float(r['final_return_mean']):.1f} ± {float(r['final_return_std']):.1f}",
                      f"{float(r['return_20k_mean'] or 'nan'):.1f}", f"{float(r['train_failure_rate'] or 'nan'):.2f}",
                      f"{float(r['random_return']):.1f}", f"{float(r['greedy_return']):.1f}",
                      f"{float(r['wall_s_mean']):.0f}")
    console.print(table)
    for path in result.figures:
        console.print(f"wrote {path}")
    if result.failed:
        for o in result.failed:
            console.print(f"[bold red]{o.result}:[/] {o.spec.run_id} ({o.spec.run_dir}/worker.log)")
        raise typer.Exit(code=1)
    if not result.complete:
        console.print("[yellow]some runs are unfinished[/]: rerun the same command to continue them")


def _command(name: str, doc: str):
    @_friendly
    def command(
        config: str = typer.Option("smoke", "--config", help="smoke | full | path to a budget .toml"),
        jobs: int = typer.Option(2, "--jobs", help="training processes at once (>= 1)"),
        out: Path = typer.Option(None, "--out", help=f"output folder (default results/{name})"),
        runs: Path = typer.Option(None, "--runs", help="run directories root (default runs/experiments/CONFIG)"),
        no_train: bool = typer.Option(False, "--no-train", help="only aggregate and plot the runs that exist"),
    ) -> None:
        if config not in ("smoke", "full"):
            input_file(Path(config), "--config")
        number(jobs, "--jobs", ge=1, integer=True)
        output_dir(out, "--out")
        output_dir(runs, "--runs")
        _run(name, config, jobs, out, runs, no_train)

    command.__doc__ = doc
    command.__name__ = name.replace("-", "_")
    return command


_DOCS = {
    "single-resources": "PPO on one satellite: default vs limited battery, storage, baud rate, image size.",
    "single-randomness": "PPO on one satellite with each randomisation factor alone, and wheels + storage.",
    "multi": "Cent. PPO, IPPO, MAPPO, HAPPO on 4 satellites: cluster default/limited/random, Walker-delta.",
    "coordination": "The four algorithms on cluster-hetero-storage; capture-action frequency heatmaps.",
}
for _name, _doc in _DOCS.items():
    experiment_app.command(_name)(_command(_name, _doc))


def register(app: typer.Typer) -> None:
    """Add the ``experiment`` command group to ``app`` (the lead's ``eomarl`` CLI)."""
    app.add_typer(experiment_app, name="experiment")
