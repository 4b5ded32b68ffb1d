"""``eomarl experiment STUDY``: the paper's studies as commands (see :mod:`ground.experiments`).

Each command runs the study's sweep file (``ground/configs/sweeps/STUDY.toml``: condition x
algorithm x seed) on Ray Tune like ``eomarl sweep`` (a local Ray by default, ``--address``
joins a cluster; finished trials are skipped, interrupted ones resume), then writes CSVs and
PNG figures in the paper's layouts into ``--out`` (default ``results/STUDY``). Budgets:
``--config smoke`` (CI), ``--config full`` (the committed results) or a TOML file of sweep
keys laid over the full budget (flat, or in a ``[STUDY]`` table).
"""

from __future__ import annotations

import math
from pathlib import Path

import typer
from rich.table import Table

from ground.cli.common import console, friendly, input_file, number, output_dir
from ground.cli.sweep import baseline_cell, bound_means, bound_percent, outcome_table, run_with_progress

experiment_app = typer.Typer(
    help="Reproduce the paper's studies on Ray: training grids, CSVs and figures.", no_args_is_help=True
)
_friendly = friendly("finished runs and checkpoints are kept; rerun to continue")


def _num(text: str, spec: str = ".1f") -> str:
    try:
        value = float(text)
    except (TypeError, ValueError):
        return "-"
    return format(value, spec) if math.isfinite(value) else "-"


def _run(
    name: str,
    config: str,
    jobs: int | None,
    out: Path | None,
    runs: Path | None,
    no_train: bool,
    address: str | None,
    bound: list[Path] | None = None,
) -> None:
    from ground.experiments import load_study, run_study
    from ground.experiments.aggregate import BASELINE_POLICIES, baseline_column, read_csv

    sweep = load_study(name, config)
    if bound:  # check the bound files against the study's scenarios before anything trains
        bound_percent(
            [{"scenario": c.scenario, "final_return_mean": ""} for c in sweep.conditions],
            bound,
            sweep.baseline_episodes,
        )
    result = run_with_progress(
        lambda on_event: run_study(
            name,
            config,
            out=out,
            runs_root=runs,
            train=not no_train,
            max_concurrent=jobs,
            address=address,
            log=lambda m: console.print(m),
            on_event=on_event,
        ),
        sweep.metric,
    )
    console.print(
        f"[bold]{name}[/] ({result.config}): {len(result.outcomes)} runs, "
        f"{sweep.total_env_steps or 0:,} env steps each, seeds {list(sweep.seeds)}; runs in {result.runs}, "
        f"outputs in {result.out}"
    )
    rows = read_csv(result.files["summary"])
    pct = bound_percent(rows, bound, sweep.baseline_episodes) if bound else None
    means = bound_means(rows, bound, sweep.baseline_episodes) if bound else None
    table = Table(title=f"{name}: final return (mean ± std over seeds, 95% CI)")
    for col in (
        "condition",
        "algo",
        "seeds",
        "final return",
        "95% CI ±",
        "at 20k",
        *(["% of bound"] if pct else []),
        "fail rate",
        *BASELINE_POLICIES,
        "wall s",
    ):
        table.add_column(col, justify="right" if col not in ("condition", "algo") else "left")
    for i, r in enumerate(rows):
        table.add_row(
            r["condition"],
            r["algo"],
            r["n_seeds"],
            f"{_num(r['final_return_mean'])} ± {_num(r['final_return_std'])}",
            _num(r["final_return_ci95"]),
            _num(r["return_20k_mean"]),
            *([pct[i]] if pct else []),
            _num(r["train_failure_rate"], ".2f"),
            *(baseline_cell(r.get(baseline_column(p)), r["scenario"], means, ".1f") for p in BASELINE_POLICIES),
            _num(r["wall_s_mean"], ".0f"),
        )
    console.print(table)
    if pct:
        console.print(
            f"% of bound: mean final training return / mean bound of {', '.join(map(str, bound))} "
            f"({sweep.baseline_episodes} episodes, seed 0: the rule baselines' episodes)"
        )
    for path in result.figures:
        console.print(f"wrote {path}")
    if result.failed:
        from ground.experiments.runner import SweepResult

        console.print(outcome_table(SweepResult(sweep, result.runs, result.failed), f"{name}: failed runs"))
        raise typer.Exit(code=1)
    if no_train and any(o.before not in ("done", "stopped") for o in result.outcomes):
        console.print("[yellow]some runs are unfinished[/]: run without --no-train to continue them")


def _command(name: str, doc: str):
    @_friendly
    def command(
        config: str = typer.Option("smoke", "--config", help="smoke | full | path to a .toml of sweep keys"),
        jobs: int = typer.Option(
            None, "--jobs", "--max-concurrent", help="trials at once, >= 1 (default: as the Ray cluster's CPUs allow)"
        ),
        address: str = typer.Option(None, "--address", help="join a Ray cluster: auto | HOST:PORT (default: local)"),
        out: Path = typer.Option(None, "--out", help=f"output folder (default results/{name})"),
        runs: Path = typer.Option(None, "--runs", help="run directories root (default runs/experiments)"),
        no_train: bool = typer.Option(False, "--no-train", help="only aggregate and plot the runs that exist"),
        bound: list[Path] = typer.Option(
            None, "--bound", help="eomarl bound --json file of a study scenario (repeat: one per scenario): % of bound"
        ),
    ) -> None:
        if config not in ("smoke", "full"):
            input_file(Path(config), "--config")
        number(jobs, "--jobs", ge=1, integer=True)
        output_dir(out, "--out")
        output_dir(runs, "--runs")
        for b in bound or []:
            input_file(b, "--bound")
        _run(name, config, jobs, out, runs, no_train, address, bound or None)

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


@_friendly
def page(
    path: Path = typer.Option(Path("docs/results.md"), "--page", help="the results page whose tables to render"),
    results: Path = typer.Option(Path("results"), "--results", help="folder of the studies' CSV folders"),
    check: bool = typer.Option(False, "--check", help="only list stale tables; exit 1 if there are any"),
) -> None:
    """Render the results page's marked tables from the studies' committed CSVs (no hand-copied numbers)."""
    from ground.experiments.results_page import marked_tables, refresh_page
    from ground.io import write_bytes_atomic

    input_file(path, "--page")
    text = path.read_text()
    new, changed = refresh_page(text, results)
    names = marked_tables(text)
    if check:
        for name in names:
            console.print(f"{name}: {'[red]stale[/]' if name in changed else 'up to date'}")
        if changed:
            raise typer.Exit(code=1)
        return
    if changed:
        write_bytes_atomic(path, new.encode())
    console.print(f"{path}: {len(names)} tables, {len(changed)} rewritten ({', '.join(changed) or 'none'})")


experiment_app.command("page")(page)


def register(app: typer.Typer) -> None:
    """Add the ``experiment`` command group to ``app`` (the ``eomarl`` CLI)."""
    app.add_typer(experiment_app, name="experiment")
