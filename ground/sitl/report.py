"""Mission report: report.json, report.md and PNG plots under reports/NAME/.

report.json holds, per satellite and in total: return (capture reward credited to the
satellite; the team return is their sum plus failure penalties), unique captures, priority
captured, downlinked data, failures, supervisor overrides by reason, missed decisions,
policy latency p50/p99, and the faults injected with their effects.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ground.io import write_bytes_atomic, write_json_atomic
from ground.sitl.driver import EpisodeRecord
from interfaces.actions import action_names


def _stopped_stats(log: Path) -> list[dict]:
    """The final counters of every boot that shut down cleanly (STOPPED events)."""
    out = []
    if log.exists():
        for line in log.read_text(errors="replace").splitlines():
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:
                continue
            if rec.get("name") == "STOPPED" and isinstance(rec.get("stats"), dict):
                out.append(rec["stats"])
    return out


def build_report(name: str, scenario: str, seed: int, episodes: list[EpisodeRecord], *, k: int,
                 sitl=None, faults: str = "none", policy: str = "") -> dict:
    """Assemble the report dictionary (see the module docstring)."""
    n = len(episodes[0].actions[0]) if episodes and episodes[0].actions else 0
    names = action_names(k)
    sats = []
    for i in range(n):
        acts = np.concatenate([np.array(e.actions)[:, i] for e in episodes if e.actions])
        missed = int(sum(np.array(e.missed)[:, i].sum() for e in episodes if e.missed))
        sat_reward = float(sum(np.array(e.sat_reward)[:, i].sum() for e in episodes if e.sat_reward))
        # first-time captures credited to this satellite (a target shared in one tick counts for each sharer)
        rewarded = int(sum((np.array(e.sat_reward)[:, i] > 0).sum() for e in episodes if e.sat_reward))
        down = float(sum(np.array(e.downlinked_bits)[:, i].sum() for e in episodes if e.downlinked_bits))
        entry = {
            "sat_id": i,
            "capture_reward": sat_reward,
            "rewarded_captures": rewarded,
            "priority_captured": sat_reward,
            "downlinked_gb": down / 8e9,
            "failures": int(sum(bool(e.failed[i]) for e in episodes)),
            "missed_decisions": missed,
            "action_counts": {names[a]: int((acts == a).sum()) for a in range(len(names))},
        }
        if sitl is not None:
            boots = _stopped_stats(sitl.event_logs[i])
            overrides: dict[str, int] = {}
            for b in boots:
                for rule, c in b.get("counters", {}).get("overrides_by_rule", {}).items():
                    overrides[rule] = overrides.get(rule, 0) + int(c)
            health = sitl.health.get(i)
            entry.update({
                "supervisor_overrides": overrides,
                "policy_latency_p50_ms": health.policy_latency_p50_s * 1e3 if health else None,
                "policy_latency_p99_ms": health.policy_latency_p99_s * 1e3 if health else None,
                "decision_latency_p99_ms": (boots[-1]["decision_latency"]["p99_s"] * 1e3 if boots else None),
                "flight_mode_at_end": health.mode.name if health else None,
                "flight_rx_rejected": asdict(health.link) if health else None,
                "restarts": sitl.restarts.get(i, 0),
                "sim_link_rx": sitl.link_counters.get(i),
                "faults": sitl.fault_counters.get(i),
                "exit_code": sitl.exit_codes.get(i),
            })
        sats.append(entry)
    returns = [e.stats.get("return", float(np.sum(e.reward))) for e in episodes]
    total = {
        "episodes": len(episodes),
        "return_mean": float(np.mean(returns)) if returns else 0.0,
        "return_std": float(np.std(returns)) if returns else 0.0,
        "returns": returns,
        "unique_captures": int(sum(e.stats.get("unique_captures", 0) for e in episodes)),
        "priority_captured": float(sum(e.stats.get("priority_captured", 0) for e in episodes)),
        "downlinked_gb": float(sum(e.stats.get("downlinked_bits", 0) for e in episodes)) / 8e9,
        "failures": int(sum(e.stats.get("failures", 0) for e in episodes)),
        "decisions": int(sum(len(e.actions) for e in episodes)),
        "missed_decisions": int(sum(s["missed_decisions"] for s in sats)),
    }
    report = {"name": name, "scenario": scenario, "seed": seed, "policy": policy, "faults": faults,
              "total": total, "satellites": sats}
    if sitl is not None:
        total["wall_s"] = sitl.wall_s
        total["decisions_per_s"] = total["decisions"] / sitl.wall_s if sitl.wall_s else None
        total["forged_sent"] = sitl.forged_sent
        total["forged_rejected_by_sim"] = sitl.forged_rejected_by_sim
        total["forged_accepted_by_sim"] = sitl.forged_accepted_by_sim
        total["flight_processes_exit_codes"] = sitl.exit_codes
    return report


def write_report(out: Path, report: dict, episodes: list[EpisodeRecord], k: int) -> list[Path]:
    """Write report.json, report.md and the PNG plots; returns the files written."""
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "report.json", report)
    files = [out / "report.json"]
    files += plot_timelines(out, episodes[0], k)
    files.append(plot_world_map(out / "world_map.png", episodes[0]))
    write_bytes_atomic(out / "report.md", markdown(report, [f.name for f in files[1:]]).encode())
    files.append(out / "report.md")
    return files


def markdown(report: dict, images: list[str]) -> str:
    t = report["total"]
    lines = [f"# Mission report: {report['name']}", "",
             f"Scenario `{report['scenario']}`, seed {report['seed']}, policy `{report['policy']}`, "
             f"faults `{report['faults']}`.", "",
             f"Team return {t['return_mean']:.2f} ± {t['return_std']:.2f} over {t['episodes']} episode(s); "
             f"{t['unique_captures']} unique captures, priority {t['priority_captured']:.2f}, "
             f"{t['downlinked_gb']:.3f} GB downlinked, {t['failures']} failure(s), {t['decisions']} decisions, "
             f"{t['missed_decisions']} missed.", ""]
    if "wall_s" in t:
        lines += [f"Wall time {t['wall_s']:.1f} s ({t['decisions_per_s']:.1f} decisions/s); forged messages sent "
                  f"{t['forged_sent']}, rejected by signing at the simulator {t['forged_rejected_by_sim']}.", ""]
    cols = ["sat", "capture reward", "rewarded captures", "downlinked GB", "failures", "missed", "overrides",
            "restarts",
            "policy p50/p99 ms"]
    lines += ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for s in report["satellites"]:
        ov = s.get("supervisor_overrides") or {}
        lat = (f"{s['policy_latency_p50_ms']:.3f} / {s['policy_latency_p99_ms']:.3f}"
               if s.get("policy_latency_p50_ms") is not None else "-")
        lines.append(f"| {s['sat_id']} | {s['capture_reward']:.2f} | {s['rewarded_captures']} | "
                     f"{s['downlinked_gb']:.3f} | {s['failures']} | {s['missed_decisions']} | "
                     f"{', '.join(f'{k}: {v}' for k, v in ov.items()) or '0'} | {s.get('restarts', 0)} | {lat} |")
    lines += [""]
    for s in report["satellites"]:
        if s.get("faults"):
            f = s["faults"]
            lines.append(f"- sat {s['sat_id']} faults to flight {f['to_flight']}, from flight {f['from_flight']}; "
                         f"simulator link rejected {s['sim_link_rx']}")
    lines += [""] + [f"![{img}]({img})" for img in images] + [""]
    return "\n".join(lines)


def plot_timelines(out: Path, ep: EpisodeRecord, k: int) -> list[Path]:
    """One PNG per satellite: battery, storage, wheel speeds over time, eclipses and station windows
    shaded, actions marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array(ep.time_s) / 60.0
    acts = np.array(ep.actions)
    names = action_names(k)
    files = []
    for i in range(acts.shape[1]):
        fig, (ax, axa) = plt.subplots(2, 1, figsize=(10, 5), sharex=True, gridspec_kw={"height_ratios": [3, 1]})
        for a, b in ep.eclipses[i]:
            ax.axvspan(a / 60, b / 60, color="0.85", lw=0, label="eclipse" if a == ep.eclipses[i][0][0] else None)
        for a, b in ep.stations[i]:
            ax.axvspan(a / 60, b / 60, color="tab:green", alpha=0.15, lw=0,
                       label="station window" if a == ep.stations[i][0][0] else None)
        ax.plot(t, np.array(ep.battery_fraction)[:, i], label="battery")
        ax.plot(t, np.array(ep.storage_fraction)[:, i], label="storage")
        ax.plot(t, np.array(ep.wheel_fraction)[:, i], label="max |wheel| / limit")
        ax.set_ylabel("fraction")
        ax.set_ylim(-0.02, 1.05)
        ax.set_xlim(0, max(t[-1] if t.size else 1, 1e-3))
        ax.legend(loc="upper right", fontsize=7, ncol=3)
        ax.set_title(f"satellite {i}")
        axa.scatter(t, acts[:, i], s=4, c=acts[:, i], cmap="tab10", vmin=0, vmax=9)
        axa.set_yticks(range(len(names)), names, fontsize=6)
        axa.set_xlabel("mission time [min]")
        fig.tight_layout()
        path = out / f"timeline_sat{i}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(path)
    return files


def plot_world_map(path: Path, ep: EpisodeRecord) -> Path:
    """Captured targets coloured by satellite, with the ground tracks (equirectangular)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(10, 5))
    colors = plt.get_cmap("tab10")
    if ep.track_latlon is not None:
        for i, track in enumerate(ep.track_latlon):
            lon = track[:, 1].copy()
            lon[np.abs(np.diff(lon, prepend=lon[0])) > 180] = np.nan  # no lines across the date line
            ax.plot(lon, track[:, 0], color=colors(i), lw=0.6, alpha=0.5)
    caps = np.array(ep.captured_latlon) if ep.captured_latlon else np.zeros((0, 3))
    for i in np.unique(caps[:, 0]).astype(int) if caps.size else []:
        sel = caps[:, 0] == i
        ax.scatter(caps[sel, 2], caps[sel, 1], s=10, color=colors(i), label=f"sat {i} ({sel.sum()})")
    ax.set_xlim(-180, 180)
    ax.set_ylim(-90, 90)
    ax.set_xlabel("longitude [deg]")
    ax.set_ylabel("latitude [deg]")
    ax.set_title("captured targets and ground tracks")
    if caps.size:
        ax.legend(fontsize=7, loc="lower left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
