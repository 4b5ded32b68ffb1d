"""``eomarl sitl``: run a software-in-the-loop mission and write its report."""

from __future__ import annotations

import shlex
from contextlib import contextmanager
from pathlib import Path

import typer
from rich.table import Table

from flight.rules import RULE_POLICIES
from ground.cli.common import console, fail, input_dir, number, output_dir
from ground.cli.errors import OptionError
from ground.cli.view import check_view_options
from ground.viz.web.live import DEFAULT_PORT
from interfaces.errors import EomarlError

CLOCKS = ("lockstep", "realtime")


def sitl_command(
    scenario: str = typer.Option("cluster", help="scenario preset or .toml"),
    bundle: Path | None = typer.Option(None, help="policy bundle directory (eomarl export)"),
    rule_policy: str | None = typer.Option(
        None, help="built-in rule policy instead of a bundle: " + " | ".join(sorted(RULE_POLICIES))
    ),
    seed: int = typer.Option(0, help="seed of the episodes and of the fault injector (>= 0)"),
    episodes: int = typer.Option(1, help="episodes to fly (>= 1)"),
    faults: str = typer.Option(
        "", help="e.g. loss=0.1,delay=50ms,dup=0.05,reorder=0.05,corrupt=0.01,kill=sat-2@600s,forge=3"
    ),
    clock: str = typer.Option(
        "lockstep",
        help="lockstep: simulated time waits for every command (parity "
        "reference); realtime: it runs with the wall clock and never waits",
    ),
    speed: float | None = typer.Option(None, help="realtime: simulated seconds per wall second (> 0; default 1)"),
    realtime: float | None = typer.Option(None, help="shorthand for --clock realtime --speed X"),
    deadline: float = typer.Option(2.0, help="realtime: mission seconds a satellite has to answer a snapshot"),
    reference: bool = typer.Option(True, help="realtime: compare with the lockstep reference (in-process)"),
    decision_timeout: float = typer.Option(2.0, help="lockstep: wall seconds to wait for a satellite's command"),
    inprocess: bool = typer.Option(False, help="no processes/bus: the in-process reference run"),
    flight_command: str | None = typer.Option(
        None,
        help="flight runtime to launch, e.g. an installed tarball's /opt/eomarl/current/bin/eomarl-flight "
        "(default: this Python's `-m flight`)",
    ),
    out: Path = typer.Option(Path("reports/sitl"), help="report directory"),
    base_port: int | None = typer.Option(
        None,
        help="fixed UDP ports: satellite I's flight link on P + 10*I, the simulator's end on P + 10*I + 1 "
        "(e.g. 14550; default: free ports)",
    ),
    view: bool = typer.Option(False, help="watch the mission live in the browser (http://localhost:VIEW-PORT/)"),
    view_port: int = typer.Option(DEFAULT_PORT, help="--view: port on localhost (0: any free port)"),
    view_for: float | None = typer.Option(
        None, help="--view: keep serving this many seconds after the mission (default: until Ctrl-C)"
    ),
) -> None:
    """Simulator + one eomarl-flight process per satellite over signed MAVLink on loopback."""
    from ground.sitl.faults import FaultSpec
    from ground.sitl.mission import SitlOptions
    from ground.sitl.report import build_report
    from ground.viz.sitl_report import write_report
    from ground.viz.web.live import MissionView
    from sim import get_scenario

    port = view_port if view else None
    with _flight_processes_stopped():
        check_view_options(port or 0, "127.0.0.1", view_for, ("--view-port", "--host", "--view-for"))
        clock, speed = _check(
            seed, episodes, clock, speed, realtime, deadline, decision_timeout, inprocess, bundle, out
        )
        spec = FaultSpec.parse(faults)
        number(base_port, "--base-port", ge=1, le=65535, integer=True)
        if inprocess and base_port is not None:
            raise OptionError("--inprocess opens no links: it cannot be combined with --base-port")
        if (bundle is None) == (rule_policy is None):
            fail(
                "give exactly one policy: --bundle DIR (eomarl export) or --rule-policy NAME "
                f"({', '.join(sorted(RULE_POLICIES))})"
            )
        cfg = get_scenario(scenario)
        if bundle is not None:
            _check_bundle_fits(bundle, cfg)
        policy = str(bundle) if bundle is not None else f"rule:{rule_policy}"
        mode = "in-process" if inprocess else ("lockstep" if clock == "lockstep" else f"real time x{speed:g}")
        options = None
        if not inprocess:
            options = SitlOptions(
                bundle=bundle,
                rule_policy=None if bundle is not None else rule_policy,
                decision_timeout_s=decision_timeout,
                clock=clock,
                speed=speed,
                deadline_s=deadline,
                faults=spec,
                fault_seed=seed,
                flight_command=shlex.split(flight_command) if flight_command else None,
                base_port=base_port,
            )
        watch = MissionView(cfg, seed, out, port=port)
        if watch.url:
            console.print(f"mission viewer: {watch.url}")
        try:
            status = (
                f"mission {cfg.name} ({mode}): {episodes} episode(s), {cfg.num_satellites} satellites, "
                f"policy {policy}, faults {spec.describe()} ..."
            )
            records, sitl, ref_records = _fly(
                cfg, seed, episodes, bundle, rule_policy, options, reference, out, status, watch
            )
            watch.finish(records)
        except BaseException:
            watch.stop()
            raise
        report = build_report(
            out.name,
            cfg.name,
            seed,
            records,
            k=cfg.k,
            sitl=sitl,
            faults=spec.describe(),
            policy=policy,
            reference=ref_records,
        )
        write_report(out, report, records, cfg.k, scenario=cfg, event_logs=sitl.event_logs if sitl else None)
        _print(report, cfg.name, mode, out)
        if watch.server is not None:
            _linger(watch, out, view_for)


@contextmanager
def _flight_processes_stopped():
    """Input and OS errors as one-line CLI errors; Ctrl-C or SIGTERM/SIGHUP stop the flight processes."""
    from ground.sitl.processes import HarnessTerminated, terminate_raises

    try:
        with terminate_raises():
            yield
    except EomarlError as exc:
        fail(exc)
    except OSError as exc:
        fail(f"{exc.filename}: {exc.strerror}" if exc.filename else exc)
    except KeyboardInterrupt:
        console.print("[yellow]interrupted: flight processes stopped[/]")
        raise typer.Exit(code=130) from None
    except HarnessTerminated as exc:
        console.print(f"[yellow]{exc}: flight processes stopped[/]")
        raise typer.Exit(code=128 + exc.signum) from None


def _check(seed, episodes, clock, speed, realtime, deadline, decision_timeout, inprocess, bundle, out):
    number(seed, "--seed", ge=0, integer=True)
    number(episodes, "--episodes", ge=1, integer=True)
    number(decision_timeout, "--decision-timeout", gt=0)
    number(deadline, "--deadline", gt=0)
    number(speed, "--speed", gt=0)
    number(realtime, "--realtime", gt=0)
    if clock not in CLOCKS:
        raise OptionError(f"--clock must be one of {', '.join(CLOCKS)}, got {clock!r}")
    if realtime is not None:
        if speed is not None:
            raise OptionError("--realtime X is short for --clock realtime --speed X: give one or the other")
        clock, speed = "realtime", realtime
    if speed is not None and clock != "realtime":
        raise OptionError("--speed needs --clock realtime")
    if inprocess and clock == "realtime":
        raise OptionError("--inprocess runs no clock: it cannot be combined with --clock realtime")
    input_dir(bundle, "--bundle")
    output_dir(out, "--out")
    return clock, 1.0 if speed is None else speed


def _linger(watch, out: Path, seconds: float | None) -> None:
    """After a --view mission: a screenshot into the report (where Chromium is installed), then serve on."""
    from ground.viz.web.live import SCREENSHOT_FILE, serve_until, try_screenshot

    try:
        shot = try_screenshot(watch.url, out / SCREENSHOT_FILE)
    except EomarlError as exc:
        console.print(f"[yellow]no viewer screenshot: {exc}[/]")
        shot = None
    if shot is not None:
        console.print(f"viewer screenshot: {shot}")
    console.print(
        f"mission over; the viewer stays at {watch.url} "
        + ("(Ctrl-C to stop)" if seconds is None else f"for {seconds:g} s")
    )
    serve_until(watch.server, seconds)


def _fly(cfg, seed, episodes, bundle, rule_policy, options, reference, out, status, watch):
    """Fly the mission (in-process when ``options`` is None, else with flight processes) with
    ``watch`` observing it; returns (records, SITL result or None, real-time reference records or None)."""
    from ground.sitl.inprocess import run_inprocess
    from ground.sitl.mission import run_mission

    ref_records = None
    with console.status(status):
        if options is None:
            records = run_inprocess(cfg, seed, episodes, bundle=bundle, rule=rule_policy, observer=watch.observer)
            return records, None, None
        options.observer = watch.observer
        sitl = run_mission(cfg, seed, episodes, out, options)
        if options.clock == "realtime" and reference:
            ref_records = run_inprocess(cfg, seed, episodes, bundle=bundle, rule=rule_policy)
    return sitl.episodes, sitl, ref_records


def _check_bundle_fits(bundle: Path, cfg) -> None:
    """A bundle flies only the constellation it was exported for (as ``eomarl eval`` requires)."""
    from flight.bundle_manifest import read_manifest
    from ground.bundle_signing import ground_trust

    satellites = read_manifest(bundle, ground_trust())["satellites"]
    if len(satellites) != cfg.num_satellites:
        fail(
            f"--bundle {bundle} has {len(satellites)} satellite(s), scenario {cfg.name} has "
            f"{cfg.num_satellites}: export a bundle for this scenario"
        )


def _print(report: dict, name: str, mode: str, out: Path) -> None:
    t = report["total"]
    ref = report.get("reference")
    table = Table(title=f"mission {name} ({mode})")
    cols = [
        "sat",
        "capture reward",
        "rewarded captures",
        "downlinked GB",
        "failures",
        "missed",
        "late",
        "overrides",
        "restarts",
    ] + (["reward vs lockstep"] if ref else [])
    for col in cols:
        table.add_column(col, justify="right")
    for s in report["satellites"]:
        row = [
            str(s["sat_id"]),
            f"{s['capture_reward']:.2f}",
            str(s["rewarded_captures"]),
            f"{s['downlinked_gb']:.3f}",
            str(s["failures"]),
            str(s["missed_decisions"]),
            str(s.get("late_decisions", 0)),
            str(sum((s.get("supervisor_overrides") or {}).values())),
            str(s.get("restarts", 0)),
        ]
        if ref:
            row.append(f"{s['capture_reward'] - ref['satellites'][s['sat_id']]['capture_reward']:+.2f}")
        table.add_row(*row)
    console.print(table)
    console.print(
        f"team return {t['return_mean']:.2f} ± {t['return_std']:.2f}, {t['decisions']} decisions"
        + (f", {t['decisions_per_s']:.1f} decisions/s" if t.get("decisions_per_s") else "")
        + (
            f"; lockstep reference {ref['return_mean']:.2f} ({t['return_mean'] - ref['return_mean']:+.2f})"
            if ref
            else ""
        )
        + f"; report in {out}/report.md"
    )


def register(app: typer.Typer) -> None:
    app.command("sitl")(sitl_command)
