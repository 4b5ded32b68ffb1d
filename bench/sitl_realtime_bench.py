"""Real-time SITL: what bus faults cost when simulated time does not wait for commands.

One 4-satellite cluster mission (greedy rule policy, shortened to ``EPISODE_S``) per fault
setting, flown with ``clock=realtime`` at ``SPEED`` times the wall clock, beside the lockstep
reference of the same mission (computed in-process: lockstep SITL makes exactly these
decisions, tested) and one lockstep SITL mission with the harshest faults (time stands still,
so they cost nothing there). Per row: team return and its difference to the reference, missed
decisions (no command within the window), late ones (the command came after it), held (the
previous task went on) and safe fallbacks (charge), what each kill cost, the harness's lag.

``python -m bench.run sitl_realtime_bench`` writes bench/results/sitl_realtime.json;
``python -m bench.sitl_realtime_bench --render`` rewrites the table in docs/reliability.md.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from bench.doc_block import render_main, write_block

ROOT = Path(__file__).resolve().parent.parent
RESULT = ROOT / "bench" / "results" / "sitl_realtime.json"
DOC = ROOT / "docs" / "reliability.md"
START, END = "<!-- sitl-realtime:start -->", "<!-- sitl-realtime:end -->"

EPISODE_S = 3600.0
SPEED = 50.0
DEADLINE_S = 5.0
SEED = 0
KILLS = "kill=sat-1@900s,kill=sat-3@2400s"
DELAY = "delay=10ms"
SETTINGS = [
    ("none", ""),
    ("loss 10 %", "loss=0.1"),
    ("loss 30 %", "loss=0.3"),
    ("loss 50 %", "loss=0.5"),
    ("10 ms delay, 2 kills", f"{DELAY},{KILLS}"),
    ("loss 10 %, 10 ms delay, 2 kills", f"loss=0.1,{DELAY},{KILLS}"),
    ("loss 30 %, 10 ms delay, 2 kills", f"loss=0.3,{DELAY},{KILLS}"),
    ("loss 50 %, 10 ms delay, 2 kills", f"loss=0.5,{DELAY},{KILLS}"),
]
LOCKSTEP_FAULTS = f"loss=0.5,{DELAY},{KILLS}"


def _row(label: str, faults: str, clock: str, report: dict, sitl) -> dict:
    t = report["total"]
    sats = report["satellites"]
    row = {
        "faults": label,
        "spec": faults,
        "clock": clock,
        "return": t["return_mean"],
        "return_delta": t.get("return_delta_vs_reference", 0.0),
        "decision_steps": t["decisions"],
        "agent_decisions": t["decisions"] * len(sats),
        "missed": t["missed_decisions"],
        "late": t.get("late_decisions", 0),
        "held": sum(s["held_decisions"] for s in sats),
        "safe": sum(s["safe_fallbacks"] for s in sats),
        "missed_per_satellite": [s["missed_decisions"] for s in sats],
        "failures": t["failures"],
        "wall_s": sitl.wall_s,
    }
    row["missed_fraction"] = row["missed"] / row["agent_decisions"] if row["agent_decisions"] else 0.0
    if sitl.realtime is not None:
        rt = sitl.realtime
        row.update(
            harness_lag_p99_ms=rt["harness_lag_p99_s"] * 1e3,
            window_p50_ms=rt["window_p50_s"] * 1e3,
            kills=[
                {
                    k: kl[k]
                    for k in ("sat_id", "decision_seq", "answered_before_kill", "missed_until_back", "back_after_s")
                }
                for kl in rt["kills"]
            ],
        )
    return row


def run(quick: bool = False) -> dict:
    from ground.sitl.faults import FaultSpec
    from ground.sitl.inprocess import run_inprocess
    from ground.sitl.mission import SitlOptions, run_mission
    from ground.sitl.report import build_report
    from sim import get_scenario

    episode_s = 900.0 if quick else EPISODE_S
    settings = SETTINGS[:2] if quick else SETTINGS
    cfg = get_scenario("cluster").model_copy(update={"episode_duration_s": episode_s})
    ref = run_inprocess(cfg, SEED, 1, rule="greedy")
    ref_report = build_report("reference", cfg.name, SEED, ref, k=cfg.k, policy="rule:greedy")
    rows = []
    with tempfile.TemporaryDirectory() as d:
        for i, (label, faults) in enumerate(settings):
            t0 = time.perf_counter()
            res = run_mission(
                cfg,
                SEED,
                1,
                Path(d) / f"rt{i}",
                SitlOptions(
                    rule_policy="greedy",
                    clock="realtime",
                    speed=SPEED,
                    deadline_s=DEADLINE_S,
                    faults=FaultSpec.parse(faults),
                    fault_seed=SEED,
                ),
            )
            rep = build_report(
                label, cfg.name, SEED, res.episodes, k=cfg.k, sitl=res, reference=ref, policy="rule:greedy"
            )
            rows.append(_row(label, faults, "realtime", rep, res))
            print(
                f"  {label}: return {rows[-1]['return']:.2f} ({rows[-1]['return_delta']:+.2f}), "
                f"missed {rows[-1]['missed']}/{rows[-1]['agent_decisions']} ({time.perf_counter() - t0:.0f} s)",
                flush=True,
            )
        res = run_mission(
            cfg,
            SEED,
            1,
            Path(d) / "lockstep",
            SitlOptions(rule_policy="greedy", faults=FaultSpec.parse(LOCKSTEP_FAULTS), fault_seed=SEED),
        )
        rep = build_report(
            "lockstep", cfg.name, SEED, res.episodes, k=cfg.k, sitl=res, reference=ref, policy="rule:greedy"
        )
        lockstep = _row("loss 50 %, 10 ms delay, 2 kills", LOCKSTEP_FAULTS, "lockstep", rep, res)
    return {
        "scenario": "cluster",
        "episode_s": episode_s,
        "policy": "rule:greedy",
        "seed": SEED,
        "speed": SPEED,
        "deadline_s": DEADLINE_S,
        "window_ms": DEADLINE_S / SPEED * 1e3,
        "reference": {
            "return": ref_report["total"]["return_mean"],
            "decision_steps": ref_report["total"]["decisions"],
            "agent_decisions": ref_report["total"]["decisions"] * cfg.num_satellites,
        },
        "realtime": rows,
        "lockstep_with_faults": lockstep,
    }


def render(result: dict) -> str:
    """The markdown table of docs/reliability.md (between the sitl-realtime markers)."""
    ref = result["reference"]
    meta = result.get("_meta", {})
    lines = [
        f"Measured {meta.get('date', '?')[:10]} on the 2-core shared development machine "
        f"(`bench/results/sitl_realtime.json`): 4-satellite cluster, {result['episode_s']:g} s mission, "
        f"greedy rule policy, seed {result['seed']}, real time x{result['speed']:g} (a window of "
        f"{result['deadline_s']:g} mission s = {result['window_ms']:.0f} ms wall per decision). Lockstep "
        f"reference return **{ref['return']:.2f}** over {ref['decision_steps']} decision steps "
        f"({ref['agent_decisions']} satellite decisions).",
        "",
        "| faults (both directions) | clock | return | vs lockstep | missed / decisions | late | held | "
        "safe (charge) | kills: missed until back | harness lag p99 |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in [*result["realtime"], result["lockstep_with_faults"]]:
        kills = ", ".join(f"sat {k['sat_id']}: {k['missed_until_back']}" for k in r.get("kills", [])) or "-"
        lag = f"{r['harness_lag_p99_ms']:.0f} ms" if "harness_lag_p99_ms" in r else "-"
        lines.append(
            f"| {r['faults']} | {r['clock']} | {r['return']:.2f} | {r['return_delta']:+.2f} | "
            f"{r['missed']} / {r['agent_decisions']} ({100 * r['missed_fraction']:.1f} %) | {r['late']} | "
            f"{r['held']} | {r['safe']} | {kills} | {lag} |"
        )
    return "\n".join(lines)


def write_doc(result: dict, doc: Path = DOC) -> None:
    """Replace the block between the markers in ``doc`` (appending a "Real-time SITL" section if absent)."""
    write_block(doc, START, END, render(result), "Real-time SITL", empty="# Reliability\n")


def main() -> None:
    render_main(__doc__.splitlines()[0], RESULT, DOC, render, write_doc)


if __name__ == "__main__":
    main()
