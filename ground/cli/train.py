"""``eomarl train`` and ``eomarl eval``: register them on the main CLI with :func:`register`.

``python -m ground.cli.train ...`` runs the train command alone (see :func:`main`).
Every :class:`interfaces.errors.EomarlError` (bad config, missing/corrupt/mismatched
checkpoint) is printed as one red line and exits with status 2: never a traceback.
"""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import typer

from ground.cli.common import (
    console,
    friendly,
    input_dir,
    input_file,
    input_path,
    number,
    output_dir,
    output_file,
    task_progress,
)
from ground.rl.algo_names import ALGOS
from interfaces.baselines import ALL_RULE_CHOICES

_friendly = friendly("the last checkpoint is intact; continue with --resume")


@_friendly
def train_command(
    algo: str = typer.Option(None, "--algo", help=" | ".join(ALGOS)),
    scenario: str = typer.Option(None, "--scenario", help="scenario preset name or .toml file"),
    scenario_mix: str = typer.Option(
        None,
        "--scenario-mix",
        help="domain randomisation: train on these scenarios at once, comma-separated names or globs "
        "(e.g. 'cluster*'); --scenario (default: the first) names the run's own",
    ),
    steps: int = typer.Option(None, "--steps", help="total env steps (default: from the config)"),
    seed: int = typer.Option(1, "--seed"),
    num_envs: int = typer.Option(None, "--num-envs", help="parallel simulator envs"),
    config: Path = typer.Option(None, "--config", help="TOML file of hyperparameter overrides"),
    preset: str = typer.Option(None, "--preset", help="hyperparameter preset (e.g. 'paper')"),
    set_: list[str] = typer.Option([], "--set", help="override one hyperparameter: key=value (repeatable)"),
    no_share: bool = typer.Option(False, "--no-share", help="mappo: one actor per satellite"),
    device: str = typer.Option(None, "--device", help="cpu (default) | cuda | auto: where networks and updates run"),
    out: Path = typer.Option(None, "--out", help="run directory (default runs/<algo>-<scenario>-s<seed>)"),
    resume: Path = typer.Option(None, "--resume", help="continue this run directory from checkpoints/last.pt"),
    force: bool = typer.Option(False, "--force", help="overwrite an existing run in --out"),
    no_progress: bool = typer.Option(False, "--no-progress", help="no progress bar"),
    no_tensorboard: bool = typer.Option(False, "--no-tensorboard", help="skip TensorBoard event files"),
    tracker: str = typer.Option(
        "none",
        "--tracker",
        help="also log to: none | mlflow (the tracking extra; offline file store RUN/mlruns or MLFLOW_TRACKING_URI)",
    ),
    baseline_episodes: int = typer.Option(
        4,
        "--baseline-episodes",
        min=0,
        help="random/greedy episodes measured for the learning curve's reference lines (0: no lines)",
    ),
) -> None:
    """Train a policy; writes config, metrics.csv, TensorBoard logs, checkpoints and learning_curve.png
    to the run directory."""
    from ground.rl import train as training
    from ground.rl.config import parse_override
    from sim.config import ConfigError

    number(steps, "--steps", ge=1, integer=True)
    number(seed, "--seed", ge=0, integer=True)
    number(num_envs, "--num-envs", ge=1, integer=True)
    input_file(config, "--config")
    input_dir(resume, "--resume")
    output_dir(out, "--out")
    progress, tb = not no_progress, not no_tensorboard
    if resume is not None:
        if algo or scenario or scenario_mix or config or preset or set_ or num_envs or no_share or out:
            raise ConfigError("--resume continues a run with its saved config; only --steps and --device may change")
        result = training.resume(resume, steps=steps, device=device, progress=progress, tensorboard=tb, tracker=tracker)
    else:
        if algo is None or (scenario is None and scenario_mix is None):
            raise ConfigError("train needs --algo and --scenario or --scenario-mix (or --resume RUN)")
        overrides = dict(parse_override(s) for s in set_)
        if no_share:
            overrides["share_actor"] = False
        if device is not None:
            overrides["device"] = device
        result = training.train(
            algo,
            scenario,
            steps=steps,
            seed=seed,
            num_envs=num_envs,
            preset=preset,
            config_file=config,
            overrides=overrides,
            out=out,
            progress=progress,
            tensorboard=tb,
            force=force,
            tracker=tracker,
            scenario_mix=scenario_mix,
        )
    console.print(summary_table(result))
    if result.run_dir is not None and (result.run_dir / "metrics.csv").exists():
        from ground.viz.learning_curve import write_learning_curve

        console.print(f"wrote {write_learning_curve(result.run_dir, baseline_episodes)}")
        from ground.rl.trackers import log_run_artifacts

        if logged := log_run_artifacts(tracker, result.run_dir):
            console.print(f"{tracker}: logged {', '.join(logged)}")


def _num(x: float) -> str:
    return f"{x:.2f}" if math.isfinite(x) else "-"


def summary_table(result):
    from rich.table import Table

    from ground.rl.train import summary

    s = summary(result)
    last = s["last"]
    table = Table(title=f"training summary: {result.run_dir}", show_header=False)
    table.add_column("metric")
    table.add_column("value", justify="right")
    rows = [
        (
            "env steps",
            f"{s['env_steps']:,}"
            + (f" (requested {s['requested_env_steps']:,}: whole updates)" if s["budget_rounding"] else ""),
        ),
        ("updates", str(s["updates"])),
        ("wall time", f"{s['wall_s']:.1f} s"),
        ("steps/s", f"{s['steps_per_s']:.0f}"),
        ("mean return (last 32 episodes)", _num(s["recent_return"])),
        (
            "best held-out return" if s.get("best_eval") else "best rolling return",
            _num(s["best_return"]) + (f" (update {s['best_eval']['update']})" if s.get("best_eval") else ""),
        ),
    ]
    for key in (
        "ep_unique_captures",
        "ep_priority_captured",
        "ep_failure_rate",
        "entropy",
        "approx_kl",
        "explained_variance",
    ):
        if key in last:
            rows.append((key.removeprefix("ep_").replace("_", " "), f"{last[key]:.3f}"))
    for k, v in rows:
        table.add_row(k, v)
    return table


@_friendly
def eval_command(
    run: Path = typer.Argument(None, help="run directory (or a .pt checkpoint)"),
    policy: str = typer.Option(
        None,
        "--baseline",
        "--policy",
        help=f"instead of a run: {ALL_RULE_CHOICES} | bundle:PATH | checkpoint:RUN",
    ),
    baselines: bool = typer.Option(False, "--baselines", help="also play every rule baseline on the same episodes"),
    supervisor: bool = typer.Option(False, "--supervisor", help="pass every action through the flight supervisor"),
    flight_config: Path = typer.Option(None, "--flight-config", help="flight.toml whose [supervisor] to apply"),
    scenario: str = typer.Option(None, "--scenario", help="scenario (default: the run's own)"),
    episodes: int = typer.Option(32, "--episodes"),
    seed: int = typer.Option(0, "--seed"),
    num_envs: int = typer.Option(16, "--num-envs"),
    checkpoint: str = typer.Option("last", "--checkpoint", help="last | best"),
    stochastic: bool = typer.Option(False, "--stochastic", help="sample actions instead of the argmax"),
    json_out: Path = typer.Option(None, "--json", help="where to write the JSON results"),
    bound: Path = typer.Option(None, "--bound", help="eomarl bound --json file of the same episodes: adds % of bound"),
    on_ray: bool = typer.Option(False, "--ray", help="fan the episodes out on Ray (a local Ray, or --address)"),
    address: str = typer.Option(None, "--address", help="with --ray: join this Ray cluster (auto | HOST:PORT)"),
    chunk_episodes: int = typer.Option(50, "--chunk-episodes", help="with --ray: episodes per Ray task (>= 1)"),
) -> None:
    """Evaluate a run, a bundle or a baseline (optionally beside every baseline): table of mean ± std, JSON file."""
    from flight.config import load_config
    from ground.evaluate import BASELINES, evaluate, results_table, write_json
    from ground.policies import parse_policy
    from sim.config import ConfigError

    input_path(run, "RUN")
    input_file(flight_config, "--flight-config")
    number(episodes, "--episodes", ge=1, integer=True)
    number(seed, "--seed", ge=0, integer=True)
    number(num_envs, "--num-envs", ge=1, integer=True)
    number(chunk_episodes, "--chunk-episodes", ge=1, integer=True)
    output_file(json_out, "--json")
    if (run is None) == (policy is None):
        raise ConfigError(f"eval needs exactly one of RUN or --baseline {'|'.join(BASELINES)}|bundle:PATH")
    if policy is not None:
        parse_policy(policy)  # a clear error for an unknown name
    if policy is not None and scenario is None:
        raise ConfigError("--baseline needs --scenario")
    if address is not None and not on_ray:
        raise ConfigError("--address needs --ray")
    if on_ray and bound is not None:
        raise ConfigError("--bound needs the single-process evaluation (its episodes come from one seed); drop --ray")
    sup = load_config(flight_config).supervisor if (supervisor or flight_config is not None) else None
    kwargs = {"episodes": episodes, "seed": seed, "num_envs": num_envs, "supervisor": sup}
    play, session = evaluate, contextlib.nullcontext()
    if on_ray:  # every policy (baselines too) fans out in the same chunks, hence on the same episodes
        from functools import partial

        from ground.experiments.ray_eval import evaluate_on_ray
        from ground.experiments.runner import ray_session

        play = partial(evaluate_on_ray, chunk_episodes=chunk_episodes, address=address, progress=_chunk_progress)
        session = ray_session(address)  # one Ray for the policy and its baselines
    with session:
        result = play(policy or run, scenario, deterministic=not stochastic, which=checkpoint, **kwargs)
        if baselines and scenario is None:  # the run's own scenario
            from ground.rl.checkpoint import load_policy
            from sim import validate_config

            scenario = validate_config(load_policy(run, checkpoint).scenario_config)
        others = [play(name, scenario, **kwargs) for name in BASELINES if baselines and name != policy]
    if json_out is None:
        tag = f"{result['scenario']}-seed{seed}-e{episodes}" + (f"-ray{chunk_episodes}" if on_ray else "")
        stem = (policy or Path(run).stem).replace(":", "-").replace("/", "-")
        json_out = (
            (Path(run) / f"eval-{checkpoint}-{tag}.json")
            if run is not None and Path(run).is_dir()
            else Path("runs") / "eval" / f"{stem}-{tag}.json"
        )
    if bound is not None:
        from ground.planning.bound import load_bounds, percent_of_bound

        if result["num_envs"] != episodes:
            raise ConfigError(f"--bound needs --num-envs {episodes} (the bound's episodes are each env's first)")
        bounds = load_bounds(bound, result["scenario"], episodes, seed)
        result["bound"] = bounds
        for r in (result, *others):  # the baselines played the same episodes
            r["percent_of_bound"] = percent_of_bound(r["per_episode"]["return"], bounds)
    if others:
        result = {**result, "baselines": others}
    console.print(results_table([result, *others], title=f"{episodes} episodes, seed {seed}"))
    if bound is not None:
        console.print(
            f"{result['policy']}: {result['percent_of_bound']:.1f} % of the bound "
            f"(mean bound {sum(result['bound']) / episodes:.2f})"
        )
    if "ci95" in result:
        console.print(
            f"mean return {result['mean']['return']:.2f} ± {result['ci95']['return']:.2f} "
            f"(95 % CI over {episodes} episodes, {len(result['chunks'])} Ray tasks)"
        )
    console.print(f"wrote {write_json(result, json_out)}")


def _chunk_progress(done: int, total: int) -> None:
    """One line per tenth of the evaluation chunks (readable when piped)."""
    if done == total or done % max(1, total // 10) == 0:
        console.print(f"  {done}/{total} evaluation chunks done")


def _shown(scenario: str) -> str:
    """A scenario as results files record it: a .toml file inside the working directory by its
    relative path (no machine-specific absolute path in committed results), anything else as given."""
    path = Path(scenario)
    if path.suffix == ".toml" and path.is_absolute() and path.resolve().is_relative_to(Path.cwd().resolve()):
        return path.resolve().relative_to(Path.cwd().resolve()).as_posix()
    return scenario


@_friendly
def baselines_command(
    scenario: list[str] = typer.Option(None, "--scenario", help="preset or .toml (repeatable; default: the table's)"),
    episodes: int = typer.Option(32, "--episodes", help="episodes per row (>= 1)"),
    seed: int = typer.Option(0, "--seed"),
    num_envs: int = typer.Option(16, "--num-envs", help="parallel envs (>= 1)"),
    out: Path = typer.Option(Path("results/baselines"), "--out", help="writes baselines.json and baselines.md here"),
) -> None:
    """Every rule baseline without and with the flight supervisor: return, failures, duplicates, supervisor cost."""
    number(episodes, "--episodes", ge=1, integer=True)
    number(seed, "--seed", ge=0, integer=True)
    number(num_envs, "--num-envs", ge=1, integer=True)
    output_dir(out, "--out")

    from ground.experiments.baselines import TABLE_SCENARIOS, baseline_table, table_markdown
    from ground.io import write_bytes_atomic, write_json_atomic
    from interfaces.baselines import RULE_NAMES

    scenarios = tuple(scenario) if scenario else TABLE_SCENARIOS
    with task_progress() as bar:
        task = bar.add_task("baselines", total=2 * len(scenarios) * len(RULE_NAMES))
        rows = baseline_table(
            scenarios,
            episodes=episodes,
            seed=seed,
            num_envs=num_envs,
            progress=lambda text: bar.update(task, advance=1, description=text),
        )
    text = table_markdown(rows)
    write_json_atomic(
        out / "baselines.json",
        {
            "episodes": episodes,
            "seed": seed,
            "num_envs": num_envs,
            "scenarios": [_shown(s) for s in scenarios],
            "rows": rows,
        },
    )
    write_bytes_atomic(out / "baselines.md", text.encode())
    console.print(text)
    console.print(f"wrote {out / 'baselines.json'} and {out / 'baselines.md'}")


@_friendly
def ablate_command(
    config: Path = typer.Argument(..., help="ablation file (e.g. ground/configs/ablation-robust.toml)"),
    out: Path = typer.Option(Path("results/robust"), "--out", help="evaluations and ablation.{json,csv,md} go here"),
    runs: Path = typer.Option(Path("runs/robust"), "--runs", help="run directories of the arms"),
    arm: list[str] = typer.Option([], "--arm", help="only this arm (repeatable; default: every arm)"),
    report_only: bool = typer.Option(False, "--report-only", help="only tabulate the evaluations already on disk"),
    part: str = typer.Option("all", "--part", help="all | rules | arms: what this process works through"),
) -> None:
    """Train every arm of an ablation, evaluate each best.pt and every rule on held-out episodes
    through the supervisor, and tabulate; a rerun skips what is done and resumes a killed run."""
    from ground.experiments.ablation import load_ablation, run_ablation, write_report

    input_file(config, "CONFIG")
    output_dir(out, "--out")
    output_dir(runs, "--runs")
    ab = load_ablation(config)
    record = (
        write_report(ab, out) if report_only else run_ablation(ab, out, runs, tuple(arm), log=console.print, part=part)
    )
    console.print(f"{len(record['rows'])} rows; wrote {out / 'ablation.md'}")


def register(app: typer.Typer) -> None:
    """Add the ``train``, ``eval``, ``baselines`` and ``ablate`` commands to ``app`` (the lead's ``eomarl`` CLI)."""
    app.command("train")(train_command)
    app.command("eval")(eval_command)
    app.command("baselines")(baselines_command)
    app.command("ablate")(ablate_command)


def main() -> None:
    """``python -m ground.cli.train``: the train command on its own."""
    app = typer.Typer(add_completion=False, pretty_exceptions_enable=False)
    app.command()(train_command)
    app()


if __name__ == "__main__":
    main()
