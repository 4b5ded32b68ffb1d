"""``eomarl sim``: inspect a scenario, play baseline episodes, and dump a preset as an editable TOML file.

``eomarl sim dump cluster > my.toml`` writes the preset ``cluster`` as a scenario file; edit it
(e.g. ``targets_file = "targets.csv"``, see :mod:`sim.scenario_files`) and use it anywhere a
scenario is asked for (``--scenario my.toml``). Loading it back gives the same config.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import typer
from rich.table import Table

from ground.cli.common import console, number, output_file, task_progress
from interfaces.baselines import RULE_CHOICES
from interfaces.errors import EomarlError

sim_app = typer.Typer(help="Inspect and run the simulator.", no_args_is_help=True)


def _fail(exc: Exception) -> None:
    console.print(f"[bold red]error:[/] {exc}")
    raise typer.Exit(code=2)


@sim_app.command("info")
def sim_info(
    scenario: str = typer.Argument(..., help="preset name or .toml file"),
    seed: int = typer.Option(0, help="seed of the episode used for window counts"),
) -> None:
    """Describe a scenario: satellites, orbits, resources, windows, observation spec."""
    from sim import VectorConstellation, get_scenario

    try:
        number(seed, "--seed", ge=0, integer=True)
        cfg = get_scenario(scenario)
        env = VectorConstellation(cfg, num_envs=1, seed=seed)
    except EomarlError as exc:
        _fail(exc)
    table = Table(title=f"scenario {cfg.name}", show_header=True)
    for col in (
        "sat",
        "alt km",
        "inc deg",
        "RAAN deg",
        "u0 deg",
        "period s",
        "battery Wh",
        "storage GB",
        "baud Mbit/s",
        "image Mbit",
        "target windows",
        "station windows",
        "eclipses",
    ):
        table.add_column(col, justify="right")
    orb = env.orbits
    for i, s in enumerate(cfg.satellites()):
        table.add_row(
            str(i),
            f"{(orb.a_m[i] - 6378.1366e3) / 1e3:.0f}",
            f"{np.rad2deg(orb.inc_rad[i]):.1f}",
            f"{np.rad2deg(orb.raan0_rad[i]):.1f}",
            f"{np.rad2deg(orb.u0_rad[i]) % 360:.4f}",
            f"{orb.period_s[i]:.0f}",
            f"{s.battery_capacity_wh:g}",
            f"{s.storage_capacity_gb:g}",
            f"{s.downlink_rate_bps / 1e6:g}",
            f"{s.image_bits / 1e6:g}",
            str(env.w_count[0, i]),
            str(int(np.isfinite(env.gs_open[i]).sum())),
            str(int(np.isfinite(env.ecl_start[i]).sum())),
        )
    console.print(table)
    from sim.stations import station_sites

    console.print(
        f"targets {cfg.num_targets} ({'fixed, from the scenario' if cfg.targets else 'drawn each episode'}), "
        f"stations {len(station_sites(cfg))}, episode {cfg.episode_duration_s:g} s, K={cfg.k}, "
        f"observation {env.spec.name} ({env.obs_dim} floats, hash {env.spec.hash[:12]}), "
        f"actions {env.n_actions}, randomisation {cfg.randomization.model_dump()}"
    )


@sim_app.command("rollout")
def sim_rollout(
    scenario: str = typer.Argument(..., help="preset name or .toml file"),
    policy: list[str] = typer.Option(["random"], help=f"{RULE_CHOICES} (repeat to compare)"),
    episodes: int = typer.Option(4, help="episodes per policy (>= 1)"),
    seed: int = typer.Option(0),
    num_envs: int = typer.Option(0, help="parallel envs (0: one per episode)"),
    json_out: Path | None = typer.Option(None, "--json", help="write the results here"),
) -> None:
    """Play whole episodes with baseline policies and print their results side by side."""
    from sim.rollout import run_episodes

    results = {}
    try:
        number(episodes, "--episodes", ge=1, integer=True)
        number(seed, "--seed", ge=0, integer=True)
        number(num_envs, "--num-envs", ge=0, integer=True)
        output_file(json_out, "--json")
        with task_progress() as bar:
            for name in policy:
                task = bar.add_task(f"{scenario} / {name}", total=episodes)
                results[name] = run_episodes(
                    scenario,
                    name,
                    episodes,
                    seed=seed,
                    num_envs=num_envs or None,
                    progress=lambda n, task=task: bar.advance(task, n),
                )
    except EomarlError as exc:
        _fail(exc)
    console.print(results_table(f"{scenario}: {episodes} episodes, seed {seed}", results))
    if json_out is not None:
        from ground.io import write_json_atomic

        write_json_atomic(json_out, {p: {k: v.tolist() for k, v in r.items()} for p, r in results.items()})


def results_table(title: str, results: dict[str, dict[str, np.ndarray]]) -> Table:
    """Mean ± std per policy of the standard episode statistics."""
    table = Table(title=title)
    table.add_column("policy")
    cols = [
        ("return", "return", 1.0),
        ("unique_captures", "unique captures", 1.0),
        ("priority_captured", "priority", 1.0),
        ("downlinked_bits", "downlinked GB", 1 / 8e9),
        ("failures", "failures/ep", 1.0),
        ("steps", "decisions/ep", 1.0),
    ]
    for _, label, _ in cols:
        table.add_column(label, justify="right")
    for name, r in results.items():
        table.add_row(name, *[f"{np.mean(r[k]) * s:.2f} ± {np.std(r[k]) * s:.2f}" for k, _, s in cols])
    return table


DUMP_HEADER = """eomarl scenario file, written by `eomarl sim dump {name}` (every field, SI units unless
a name says _deg, _wh, _gb, _rpm). Edit it and pass it as --scenario FILE.toml.
Your own targets: delete `targets = []` and `num_targets`, add  targets_file = "targets.csv"
  (CSV header lat,lon,priority; or a GeoJSON of Points; path relative to this file).
Your own ground stations: delete `stations = "bsk"`, add  stations_file = "stations.csv"  (name,lat,lon)."""


@sim_app.command("dump")
def sim_dump(
    scenario: str = typer.Argument(..., help="preset name or .toml file"),
    out: Path | None = typer.Option(None, "--out", "-o", help="write here instead of standard output"),
) -> None:
    """Print a scenario (a preset, or a file with its targets/stations inlined) as a scenario TOML file."""
    from sim import get_scenario
    from sim.scenario_files import scenario_to_toml

    try:
        output_file(out, "--out")
        cfg = get_scenario(scenario)
    except EomarlError as exc:
        _fail(exc)
    text = scenario_to_toml(cfg, header=DUMP_HEADER.format(name=scenario))
    if out is None:
        sys.stdout.write(text)
        sys.stdout.flush()
    else:
        from ground.io import write_bytes_atomic

        write_bytes_atomic(out, text.encode())
        console.print(f"wrote {out}", style="dim")


def register(app: typer.Typer) -> None:
    """Add the ``sim`` command group to ``app``."""
    app.add_typer(sim_app, name="sim")
