"""``eomarl bound``: per-episode optimality bound and offline plan, replayed in the simulator."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.markup import escape
from rich.table import Table

from ground.cli.common import console, friendly, number, output_file, task_progress


@friendly(interrupted="nothing written")
def bound_command(
    scenario: str = typer.Argument(..., help="preset name or .toml file"),
    episodes: int = typer.Option(1, help="episodes (env i's first episode, as eval --num-envs EPISODES)"),
    seed: int = typer.Option(0),
    time_limit: float = typer.Option(60.0, "--time-limit", help="solver time per episode [s]"),
    workers: int = typer.Option(1, help="CP-SAT threads"),
    json_out: Path | None = typer.Option(None, "--json", help="write the results here"),
) -> None:
    """Bound, plan and replay each episode: the plan's model and simulator returns beside the bound."""
    from ground.planning.bound import bound_episodes

    number(episodes, "--episodes", ge=1, integer=True)
    number(seed, "--seed", ge=0, integer=True)
    number(time_limit, "--time-limit", gt=0)
    number(workers, "--workers", ge=1, integer=True)
    output_file(json_out, "--json")
    with task_progress() as bar:
        task = bar.add_task(f"bound {scenario}", total=episodes)
        result = bound_episodes(
            scenario,
            episodes,
            seed=seed,
            time_limit_s=time_limit,
            workers=workers,
            progress=lambda n: bar.advance(task, n),
        )
    table = Table(title=f"{result['scenario']}: {episodes} episodes, seed {seed}, {time_limit:g} s each")
    for col in (
        "episode",
        "windows",
        "edges",
        "bound",
        "plan (model)",
        "plan (simulator)",
        "gap %",
        "sim % of bound",
        "images",
        "downlinks",
        "charges",
        "sim min SoC %",
        "solve s",
    ):
        table.add_column(col, justify="right")
    for r in result["per_episode"]:
        pct = 100.0 * r["sim_return"] / r["bound"] if r["bound"] > 0 else float("nan")
        table.add_row(
            str(r["episode"]),
            str(r["windows"]),
            str(r["edges"]),
            f"{r['bound']:.2f}",
            f"{r['model_return']:.2f}",
            f"{r['sim_return']:.2f}",
            f"{100 * r['gap']:.1f}",
            f"{pct:.1f}",
            str(r["images"]),
            str(r["downlinks"]),
            str(r["charges"]),
            f"{100 * r['sim_min_soc']:.0f}",
            f"{r['solve_s']:.1f}",
        )
    console.print(table)
    for r in result["per_episode"]:
        for note in r["notes"]:
            console.print(f"[yellow]episode {r['episode']}[/]: {escape(str(note))}")
    if json_out is not None:
        from ground.io import write_json_atomic

        write_json_atomic(json_out, result)
        console.print(f"wrote {json_out}")


def register(app: typer.Typer) -> None:
    """Add ``bound`` to the ``eomarl`` CLI."""
    app.command("bound")(bound_command)
