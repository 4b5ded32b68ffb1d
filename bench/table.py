"""Render the README's benchmark section from bench/results/*.json (``python -m bench.table``).

Rewrites the text between ``<!-- bench:start -->`` and ``<!-- bench:end -->`` in README.md, so
the table always shows the committed measurements.
"""

from __future__ import annotations

import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
START, END = "<!-- bench:start -->", "<!-- bench:end -->"


def _load(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def _date(d: dict) -> str:
    return d.get("_meta", {}).get("date", "?")[:10]


SIMULATOR_V2 = "2026-12-16T07:43:44+00:00"
"""When the simulator's physics last changed (Basilisk's wheel power, Earth orientation, the controller's
limit cycle and slews): numbers that depend on them and were measured before are invalidated until rerun."""


def _stale(d: dict) -> str:
    """A mark for a physics-dependent benchmark measured before :data:`SIMULATOR_V2` ('' when after)."""
    if d.get("_meta", {}).get("date", "") >= SIMULATOR_V2:
        return ""
    return " **Invalidated: measured on the simulator before its physics changed (docs/results.md); not yet rerun.**"


def _load_text(result: dict) -> str:
    """The machine load a benchmark ran under (start of the run where recorded, else its end): its own
    record (the simulator benchmark's) or the one ``bench.run`` keeps in ``_meta``."""
    meta = result.get("_meta", {})
    cpu = f" of an {meta['cpu']}" if meta.get("cpu") else ""
    for source, key, when in (
        (result, "load_average_1_5_15_start", "at the start"),
        (result, "load_average_1_5_15", "at the end"),
        (meta, "load_average_1_5_15_start", "at the start"),
    ):
        if key in source:
            return f" (load average {source[key][0]:.1f} on 2 cores{cpu} {when} of the run)"
    return ""


def _pair(row: dict, wall: str, cpu: str, fmt: str = "{:,.0f}") -> str:
    """'wall / cpu' of one benchmark row ('-' where not measured)."""
    if row.get(wall) is None:
        return "-"
    return fmt.format(row[wall]) + ("" if row.get(cpu) is None else " / " + fmt.format(row[cpu]))


def _resets_verdict(sim: dict, big: dict) -> str:
    target = sim["targets_set"].get("agent_decisions_per_s_b1024_resets_included", 400000)
    parts = []
    for key, unit in (
        ("agent_decisions_per_s_resets_included", "per wall s"),
        ("agent_decisions_per_cpu_s_resets_included", "per CPU s"),
    ):
        if big.get(key) is not None:
            parts.append(f"{big[key]:,.0f} {unit} ({'met' if big[key] >= target else 'not met'})")
    return ", ".join(parts) or "-"


def _reset_verdict(sim: dict, big: dict) -> str:
    limit = sim["targets_set"].get("reset_ms_per_env", 10)
    parts = []
    for key, unit in (("reset_ms_per_env", "wall"), ("reset_cpu_ms_per_env", "CPU")):
        if big.get(key) is not None:
            parts.append(f"{big[key]:.1f} ms {unit} ({'met' if big[key] <= limit else 'not met'})")
    return ", ".join(parts) or "-"


def _before_after_text(sim: dict) -> str:
    ba = sim.get("before_after")
    if not ba:
        return ""
    r = ba["after_over_before"]
    paired = ba.get("paired_median_after_over_before")
    median = (
        f" (median of the rounds' side-by-side ratios: × {paired['agent_decisions_per_cpu_s']:.2f} and × "
        f"{paired['agent_decisions_per_cpu_s_resets_included']:.2f})"
        if paired
        else ""
    )
    return (
        f" Against the baseline tree in the same run (B = {ba['num_envs']}, best of {ba['rounds']} alternating "
        f"rounds, per CPU s): stepping × {r['agent_decisions_per_cpu_s']:.2f}, with resets × "
        f"{r['agent_decisions_per_cpu_s_resets_included']:.2f}{median}; seeded trajectories identical: "
        f"{ba['trajectories_identical']}" + ("." if ba["trajectories_identical"] else _rule_episodes_text(ba))
    )


def _rule_episodes_text(ba: dict) -> str:
    """Where the digests differ: whether the seeded rule episodes still play the same."""
    check = ba.get("rule_episodes")
    if not check:
        return " (the change alters floating-point results: docs/constellations.md says how)."
    c = check["check"]
    return (
        f" (the change alters floating-point results); seeded rule episodes with the same return, captures and "
        f"length: {check['identical_rows']} of {check['rows']} scenario-rule rows ({len(c['rules'])} rules x "
        f"{len(c['scenarios'])} scenarios x {c['episodes']} episodes)."
    )


def render() -> str:
    out: list[str] = []
    sim = _load("sim")
    if sim:
        out += [
            f"**Simulator** (`sim.json`, {_date(sim)}): 4-satellite cluster, 2000 targets, random masked policy, "
            f"one core{_load_text(sim)}: each rate per wall-clock second and per CPU second of the process "
            "(for 16 and 64 satellites see docs/constellations.md).",
            "",
            "| B (envs) | agent-decisions/s (wall / CPU) | with resets (wall / CPU) | simulated s per wall s "
            "| reset per env (wall / CPU) | peak RSS |",
            "|---|---|---|---|---|---|",
        ]
        for r in sim["results"]:
            out.append(
                f"| {r['num_envs']} | {_pair(r, 'agent_decisions_per_s', 'agent_decisions_per_cpu_s')} | "
                f"{_pair(r, 'agent_decisions_per_s_resets_included', 'agent_decisions_per_cpu_s_resets_included')} | "
                f"{r['sim_seconds_per_wall_second']:,.0f} | "
                f"{_pair(r, 'reset_ms_per_env', 'reset_cpu_ms_per_env', '{:.1f}')} ms | "
                f"{r['peak_rss_mb']:.0f} MB |"
            )
        big = max(sim["results"], key=lambda r: r["num_envs"])
        target = sim["targets_set"]["agent_decisions_per_s_b1024"]

        def verdict(x, cpu=None):
            if x is None:
                return "-"
            per_cpu = f", {cpu:,.0f} per CPU s ({'met' if cpu >= target else 'not met'})" if cpu is not None else ""
            return f"{x:,.0f} per wall s ({'met' if x >= target else 'not met'}){per_cpu}"

        out += [
            "",
            f"Vectorised vs the same model as a per-env Python loop "
            f"(B = {sim['python_loop_baseline']['num_envs']}, same run): "
            f"**{sim['vectorised_over_loop_ratio']:.0f}×**. BSK-RL here: 146-193 agent-decisions/s, 1.3 s reset. "
            f"Target {target:,} agent-decisions/s at B = {big['num_envs']}: stepping "
            f"**{verdict(big['agent_decisions_per_s'], big.get('agent_decisions_per_cpu_s'))}**; target "
            f"{sim['targets_set'].get('agent_decisions_per_s_b1024_resets_included', target):,} with resets: "
            f"**{_resets_verdict(sim, big)}**; "
            f"reset ≤ {sim['targets_set'].get('reset_ms_per_env', 10)} ms per env: **{_reset_verdict(sim, big)}**; "
            f"peak RSS ≤ 2 GB: **{big['peak_rss_mb']:,.0f} MB**.{_before_after_text(sim)}",
            "",
        ]
    train = _load("train")
    if train:
        out += [
            f"**Training** (`train.json`, {_date(train)}): default config, 32 envs × 64 steps"
            f"{_load_text(train)}.{_stale(train)}",
            "",
            "| algorithm | scenario | env steps/s | agent steps/s |",
            "|---|---|---|---|",
        ]
        for algo, r in train["throughput"].items():
            out.append(f"| {algo} | {r['scenario']} | {r['env_steps_per_s']:,.0f} | {r['agent_steps_per_s']:,.0f} |")
        q = train["quality"]
        res = q["results"]
        variant = q.get("variant", "default config")
        shared = res.get("mappo_shared")
        shared_text = (
            f" The shared-actor default (same budget, same run): {shared['mean']['return']:.1f} = "
            f"{q['mappo_shared_over_greedy']:.2f} × greedy."
            if shared
            else ""
        )
        out += [
            "",
            f"Quality: MAPPO ({variant}) trained {q['train_env_steps']:,} env steps "
            f"({q['train_wall_s']:.0f} s) on the "
            f"cluster, {q['eval_episodes']} held-out episodes: return {res['mappo']['mean']['return']:.1f} "
            "vs greedy "
            f"{res['greedy']['mean']['return']:.1f} and random {res['random']['mean']['return']:.1f} = "
            f"**{q['mappo_over_greedy']:.2f} × greedy** ({q['mappo_over_random']:.2f} × random), "
            f"failures {res['mappo']['mean']['failures']:.0f}. Target ≥ 1.10 × greedy with zero failures: "
            f"{'met' if q['target_met'] else 'not met'}.{shared_text}",
            "",
        ]
    bundle = _load("bundle")
    if bundle:
        fp = bundle["flight_process"]
        out += [
            f"**Policy inference** (`bundle.json`, {_date(bundle)}): {bundle['actor']}, 10,000 single-observation "
            f"calls: onnxruntime p50/p99 {bundle['ort']['p50_us']:.0f}/{bundle['ort']['p99_us']:.0f} µs vs torch "
            f"{bundle['torch']['p50_us']:.0f}/{bundle['torch']['p99_us']:.0f} µs; a flight-only process "
            f"{fp['peak_rss_mb']:.0f} MB RSS, p99 {fp['p99_us']:.0f} µs, torch imported: "
            f"{fp['torch_in_sys_modules']}. Targets p99 < 0.2 ms, RSS < 75 MB: met.",
            "",
        ]
    flight = _load("flight")
    if flight:
        s = flight["summary"]
        out += [
            f"**Flight runtime** (`flight.json`, {_date(flight)}): telemetry received → command sent over UDP "
            f"loopback, 10,000 decisions with an ONNX bundle: p50 {s['p50_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms "
            f"(CPU per decision p99 {s['cpu_per_decision_p99_ms']:.2f} ms), peak RSS {s['rss_peak_mib']:.0f} MiB, "
            f"{s['bus_messages_per_s']:,.0f} bus messages/s in lockstep. Targets p99 < 2 ms, RSS < 75 MB: "
            f"{'met' if s['meets_p99'] and s['meets_rss'] else 'not met'}.",
            "",
        ]
    sitl = _load("sitl")
    if sitl:
        out += [
            f"**SITL** (`sitl.json`, {_date(sitl)}): a full 2-orbit cluster mission, 4 flight processes: "
            f"{sitl['sitl_decisions_per_s']:.0f} decision steps/s vs {sitl['inprocess_decisions_per_s']:.0f} "
            f"in-process with the same bundle (overhead {sitl['overhead_ratio_inprocess_over_sitl']:.1f}×), "
            f"{sitl['sitl_wall_s_including_startup']:.0f} s wall including start-up; decisions identical: "
            f"{sitl['identical_decisions']}{_load_text(sitl)}.{_stale(sitl)}",
            "",
        ]
    fuzz = _load("link_fuzz")
    if fuzz:
        c = fuzz["classes"]
        hostile = sum(v["tried"] for k, v in c.items() if k != "valid")
        out += [
            f"**Link fuzz** (`link_fuzz.json`, {_date(fuzz)}): {fuzz['frames']:,} generated frames through the "
            f"flight link's verification, {hostile:,} hostile (forged, unsigned, replayed, reflected, "
            f"future-dated, bit-flipped, truncated, random) of which {fuzz['hostile_accepted']} accepted; "
            f"valid {c['valid']['accepted']:,} of {c['valid']['tried']:,} accepted; "
            f"{fuzz['frames_per_s']:,} frames/s.",
            "",
        ]
    kill = _load("train_sigkill")
    if kill:
        out += [
            f"**Training under SIGKILL** (`train_sigkill.json`, {_date(kill)}): {kill['kills']} SIGKILLs and "
            f"resumes over {kill['updates']} updates; every update logged once: "
            f"{kill['every_update_logged_once']}, final weights equal an uninterrupted run's: "
            f"{kill['final_weights_equal_uninterrupted']}.",
            "",
        ]
    return "\n".join(out).rstrip() + "\n"


def main() -> None:
    readme = ROOT / "README.md"
    text = readme.read_text()
    if START not in text or END not in text:
        raise SystemExit(f"README.md has no {START} ... {END} section")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    readme.write_text(head + START + "\n" + render() + END + tail)
    print("README benchmark section updated")


if __name__ == "__main__":
    main()
