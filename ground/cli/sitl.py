"""``eomarl sitl``: run a software-in-the-loop mission and write its report."""

from __future__ import annotations

import shlex
from pathlib import Path

import typer
from rich.table import Table

from ground.cli.common import console
from interfaces.errors import EomarlError


def sitl_command(
    scenario: str = typer.Option("cluster", help="scenario preset or .toml"),
    bundle: Path | None = typer.Option(None, help="policy bundle directory (eomarl export)"),
    rule_policy: str | None = typer.Option(None, help="built-in rule policy instead of a bundle: greedy|charge"),
    seed: int = typer.Option(0), episodes: int = typer.Option(1, min=1),
    faults: str = typer.Option("", help="e.g. loss=0.1,delay=50ms,dup=0.05,reorder=0.05,corrupt=0.01,"
                                        "kill=sat-2@600s,forge=3"),
    realtime: float | None = typer.Option(None, help="pace simulated time at X times the wall clock"),
    decision_timeout: float = typer.Option(2.0, help="seconds to wait for a satellite's command"),
    inprocess: bool = typer.Option(False, help="no processes/bus: the in-process reference run"),
    flight_command: str | None = typer.Option(
        None, help="flight runtime to launch, e.g. an installed tarball's /opt/eomarl/current/bin/eomarl-flight "
                   "(default: this Python's `-m flight`)"),
    out: Path = typer.Option(Path("reports/sitl"), help="report directory"),
) -> None:
    """Simulator + one eomarl-flight process per satellite over signed MAVLink on loopback."""
    from ground.sitl.faults import FaultSpec
    from ground.sitl.inprocess import run_inprocess
    from ground.sitl.mission import SitlOptions, run_mission
    from ground.sitl.report import build_report, write_report
    from sim import get_scenario

    if bundle is None and rule_policy is None:
        rule_policy = "greedy"
    try:
        spec = FaultSpec.parse(faults)
        cfg = get_scenario(scenario)
        policy = str(bundle) if bundle is not None else f"rule:{rule_policy}"
        with console.status(f"mission {cfg.name}: {episodes} episode(s), {cfg.num_satellites} satellites, "
                            f"policy {policy}, faults {spec.describe()} ..."):
            if inprocess:
                records, sitl = run_inprocess(cfg, seed, episodes, bundle=bundle, rule=rule_policy), None
            else:
                sitl = run_mission(cfg, seed, episodes, out, SitlOptions(
                    bundle=bundle, rule_policy=None if bundle is not None else rule_policy,
                    decision_timeout_s=decision_timeout, realtime=realtime, faults=spec, fault_seed=seed,
                    flight_command=shlex.split(flight_command) if flight_command else None))
                records = sitl.episodes
        report = build_report(out.name, cfg.name, seed, records, k=cfg.k, sitl=sitl, faults=spec.describe(),
                              policy=policy)
        write_report(out, report, records, cfg.k, scenario=cfg, event_logs=sitl.event_logs if sitl else None)
    except EomarlError as exc:
        console.print(f"[bold red]error:[/] {exc}")
        raise typer.Exit(code=2) from None
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: flight processes stopped[/]")
        raise typer.Exit(code=130) from None
    t = report["total"]
    table = Table(title=f"mission {cfg.name} ({'in-process' if inprocess else 'SITL'})")
    for col in ("sat", "capture reward", "rewarded captures", "downlinked GB", "failures", "missed", "overrides",
                "restarts"):
        table.add_column(col, justify="right")
    for s in report["satellites"]:
        table.add_row(str(s["sat_id"]), f"{s['capture_reward']:.2f}", str(s["rewarded_captures"]),
                      f"{s['downlinked_gb']:.3f}", str(s["failures"]), str(s["missed_decisions"]),
                      str(sum((s.get("supervisor_overrides") or {}).values())), str(s.get("restarts", 0)))
    console.print(table)
    console.print(f"team return {t['return_mean']:.2f} ± {t['return_std']:.2f}, {t['decisions']} decisions"
                  + (f", {t['decisions_per_s']:.1f} decisions/s" if t.get("decisions_per_s") else "")
                  + f"; report in {out}/report.md")


def register(app: typer.Typer) -> None:
    app.command("sitl")(sitl_command)
