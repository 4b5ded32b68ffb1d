"""Mission timelines: per-satellite resources and an action Gantt chart with faults, restarts and
safe mode marked.

- :func:`plot_satellite_timeline` (one PNG per satellite): battery, storage and fastest wheel
  as fractions of their limits, eclipses and station windows shaded; below, the decisions as a
  Gantt lane per action (``broken_barh``: each bar lasts from the decision to the next one).
- :func:`plot_fleet_gantt` (one PNG): a lane per satellite, bars coloured by action.

Both mark, where the mission recorded them (:class:`SatelliteMarks`): safe-mode spans (hatched),
flight-process restarts (a vertical line), fault events (red ticks, e.g. a rejected snapshot or
a lost link), missed decisions (a command that never arrived: red crosses) and, in a real-time
mission, late commands (orange triangles), held tasks (grey dots) and safe fallbacks to charge
(red squares). Times are mission time [min] on the x axis.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ground.viz.figures import plt, save_png
from interfaces.actions import action_names

FAULT_SEVERITIES = ("EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING")
"""Flight events at least this severe are drawn as fault ticks (safe-mode events are drawn as spans)."""
_SAFE_EVENTS = ("SAFE_MODE_ENTERED", "SAFE_MODE_EXITED")
_MISSED = {"marker": "x", "color": "#c0392b", "ms": 5, "mew": 1.2, "at": 0.5, "label": "missed decision"}
_LATE = {
    "marker": "v",
    "color": "#e67e22",
    "mec": "black",
    "mew": 0.4,
    "ms": 5,
    "at": 0.3,
    "label": "late command (real time)",
}
_HELD = {"marker": "o", "color": "0.35", "ms": 3, "at": 0.7, "label": "task held, no command (real time)"}
_SAFE_FALLBACK = {
    "marker": "s",
    "color": "none",
    "mec": "#c0392b",
    "mew": 1.0,
    "ms": 5,
    "at": 0.85,
    "label": "safe fallback to charge (real time)",
}


@dataclass
class SatelliteMarks:
    """What happened to one satellite's flight software, in mission time [s]."""

    restarts: list[float] = field(default_factory=list)
    safe_spans: list[tuple[float, float]] = field(default_factory=list)
    faults: list[tuple[float, str]] = field(default_factory=list)  # (time, event name)
    missed: list[float] = field(default_factory=list)  # decisions whose command never arrived
    late: list[float] = field(default_factory=list)  # real time: command after its decision window
    held: list[float] = field(default_factory=list)  # real time: no command in time, previous task went on
    safe_fallback: list[float] = field(default_factory=list)  # real time: no command in time, charged


def _decision_marks(marks: SatelliteMarks) -> tuple[tuple[list[float], dict], ...]:
    """(times, marker style) of each kind of decision mark: missed, late, held, safe fallback."""
    return (
        (marks.missed, _MISSED),
        (marks.late, _LATE),
        (marks.held, _HELD),
        (marks.safe_fallback, _SAFE_FALLBACK),
    )


def _time(value) -> float:
    try:
        t = float(value)
    except (TypeError, ValueError):
        return math.nan
    return t


def restart_times(kill_times_s, decision_times_s) -> list[float]:
    """Mission times [s] of the restarts that kills at ``kill_times_s`` caused in an episode.

    The SITL harness kills and restarts a flight process just before the first decision at or
    after the kill time, so each restart is placed at that decision (kills after the episode's
    last decision did not happen in it).
    """
    times = np.asarray(decision_times_s, dtype=float)
    out = []
    for kill in kill_times_s:
        idx = int(np.searchsorted(times, float(kill), side="left"))
        if idx < times.size:
            out.append(float(times[idx]))
    return out


def marks_from_event_log(path: str | Path, end_s: float) -> SatelliteMarks:
    """Safe-mode spans and fault events from a flight process's JSON-lines event log.

    Records without a finite ``mission_time_s`` (before the first telemetry) are skipped; a
    safe-mode span still open at the end lasts to ``end_s``. Unreadable lines are ignored.
    """
    marks = SatelliteMarks()
    path = Path(path)
    if not path.exists():
        return marks
    entered: float | None = None
    for line in path.read_text(errors="replace").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue
        if not isinstance(rec, dict):
            continue
        t, name = _time(rec.get("mission_time_s")), str(rec.get("name", ""))
        if not math.isfinite(t):
            continue
        if name == "SAFE_MODE_ENTERED" and entered is None:
            entered = t
        elif name == "SAFE_MODE_EXITED" and entered is not None:
            marks.safe_spans.append((entered, t))
            entered = None
        elif name not in _SAFE_EVENTS and rec.get("severity") in FAULT_SEVERITIES:
            marks.faults.append((t, name))
    if entered is not None:
        marks.safe_spans.append((entered, max(end_s, entered)))
    return marks


def decision_spans(time_s, end_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Start and duration [s] of every decision: it lasts until the next one (the last until ``end_s``)."""
    t = np.asarray(time_s, dtype=float)
    if t.size == 0:
        return t, t
    stop = np.append(t[1:], max(end_s, t[-1]))
    return t, np.maximum(stop - t, 0.0)


def action_colors(k: int) -> list:
    """One colour per action: captures in blues (slot 0 darkest), downlink green, desaturate purple,
    charge orange."""
    blues = plt.get_cmap("Blues")
    caps = [blues(0.9 - 0.5 * j / max(k - 1, 1)) for j in range(k)]
    return [*caps, "#2ca02c", "#9467bd", "#ff7f0e"]


def _draw_marks(ax, marks: SatelliteMarks, y0: float, height: float) -> None:
    """Safe-mode spans, restarts, fault ticks and missed decisions over the lane(s) [y0, y0 + height]."""
    for a, b in marks.safe_spans:
        ax.broken_barh(
            [(a / 60, max(b - a, 1.0) / 60)],
            (y0, height),
            facecolors="none",
            edgecolors="#c0392b",
            hatch="////",
            lw=0.8,
            zorder=4,
        )
    for t in marks.restarts:
        ax.vlines(t / 60, y0, y0 + height, color="black", lw=1.4, ls="--", zorder=5)
        ax.annotate(
            "restart", (t / 60, y0 + height), xytext=(2, -2), textcoords="offset points", fontsize=6, va="top", zorder=5
        )
    if marks.faults:
        ft = np.array([f[0] for f in marks.faults]) / 60
        ax.plot(ft, np.full(ft.size, y0 + height * 0.05), "|", color="#c0392b", ms=9, mew=1.2, zorder=5)
    for times, style in _decision_marks(marks):
        if times:
            tt = np.array(times) / 60
            ax.plot(
                tt,
                np.full(tt.size, y0 + height * style["at"]),
                ls="none",
                zorder=6,
                **{k: v for k, v in style.items() if k not in ("at", "label")},
            )


def _mark_handles(any_marks: SatelliteMarks) -> list:
    """Legend entries for the kinds of marks present."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    handles = []
    if any_marks.safe_spans:
        handles.append(Patch(facecolor="none", edgecolor="#c0392b", hatch="////", label="safe mode"))
    if any_marks.restarts:
        handles.append(Line2D([], [], color="black", ls="--", label="flight process restart"))
    if any_marks.faults:
        names = sorted({f[1] for f in any_marks.faults})
        text = ", ".join(names[:3]) + (" ..." if len(names) > 3 else "")
        handles.append(Line2D([], [], color="#c0392b", marker="|", ls="none", ms=9, label=f"fault event ({text})"))
    for times, style in _decision_marks(any_marks):
        if times:
            handles.append(Line2D([], [], ls="none", **{k: v for k, v in style.items() if k != "at"}))
    return handles


def _merged(marks: list[SatelliteMarks]) -> SatelliteMarks:
    out = SatelliteMarks()
    for m in marks:
        out.restarts += m.restarts
        out.safe_spans += m.safe_spans
        out.faults += m.faults
        out.missed += m.missed
        out.late += m.late
        out.held += m.held
        out.safe_fallback += m.safe_fallback
    return out


def plot_satellite_timeline(
    path: str | Path, ep, sat: int, k: int, end_s: float, marks: SatelliteMarks | None = None
) -> Path:
    """Resources and the action Gantt of satellite ``sat`` of an episode record (``EpisodeRecord``)."""
    marks = marks or SatelliteMarks()
    names = action_names(k)
    colors = action_colors(k)
    t = np.asarray(ep.time_s, dtype=float)
    acts = np.asarray(ep.actions, dtype=np.int64).reshape(len(t), -1)[:, sat] if len(t) else np.zeros(0, int)
    fig, (ax, axg) = plt.subplots(2, 1, figsize=(11, 5.8), sharex=True, gridspec_kw={"height_ratios": [3, 2]})
    for j, (a, b) in enumerate(ep.eclipses[sat] if ep.eclipses else []):
        ax.axvspan(a / 60, b / 60, color="0.85", lw=0, label="eclipse" if j == 0 else None)
    for j, (a, b) in enumerate(ep.stations[sat] if ep.stations else []):
        ax.axvspan(a / 60, b / 60, color="tab:green", alpha=0.15, lw=0, label="station window" if j == 0 else None)
    if len(t):
        ax.plot(t / 60, np.asarray(ep.battery_fraction)[:, sat], label="battery")
        ax.plot(t / 60, np.asarray(ep.storage_fraction)[:, sat], label="storage")
        ax.plot(t / 60, np.asarray(ep.wheel_fraction)[:, sat], label="max |wheel| / limit")
    ax.set_ylabel("fraction of limit")
    ax.set_ylim(-0.02, 1.05)
    ax.set_xlim(0, max(end_s / 60, 1e-3))
    ax.legend(loc="upper left", fontsize=7, ncol=5)
    ax.set_title(f"satellite {sat}")
    start, dur = decision_spans(t, end_s)
    for a in range(len(names)):
        sel = acts == a
        if sel.any():
            axg.broken_barh(
                list(zip(start[sel] / 60, dur[sel] / 60, strict=True)),
                (a - 0.4, 0.8),
                facecolors=colors[a],
                edgecolors="white",
                linewidth=0.3,
            )
    _draw_marks(axg, marks, -0.5, len(names))
    handles = _mark_handles(marks)
    if handles:
        axg.legend(handles=handles, fontsize=7, loc="upper right", framealpha=0.9)
    axg.set_yticks(range(len(names)), names, fontsize=7)
    axg.set_ylim(-0.6, len(names) - 0.4)
    axg.invert_yaxis()
    axg.set_xlabel("mission time [min]")
    axg.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return save_png(fig, path)


def plot_fleet_gantt(path: str | Path, ep, k: int, end_s: float, marks: list[SatelliteMarks] | None = None) -> Path:
    """One Gantt lane per satellite: every decision as a bar coloured by its action."""
    from matplotlib.patches import Patch

    names = action_names(k)
    colors = action_colors(k)
    t = np.asarray(ep.time_s, dtype=float)
    acts = np.asarray(ep.actions, dtype=np.int64).reshape(len(t), -1) if len(t) else np.zeros((0, 0), int)
    n = acts.shape[1]
    marks = marks or [SatelliteMarks() for _ in range(n)]
    start, dur = decision_spans(t, end_s)
    handles = [Patch(color=c, label=nm) for nm, c in zip(names, colors, strict=True)] + _mark_handles(_merged(marks))
    legend_in = 0.22 * math.ceil(len(handles) / 6) + 0.1  # legend height below the axes [inch]
    height = 1.6 + 0.6 * max(n, 1) + legend_in
    fig, ax = plt.subplots(figsize=(11, height))
    for i in range(n):
        for a in range(len(names)):
            sel = acts[:, i] == a
            if sel.any():
                ax.broken_barh(
                    list(zip(start[sel] / 60, dur[sel] / 60, strict=True)),
                    (i - 0.35, 0.7),
                    facecolors=colors[a],
                    edgecolors="white",
                    linewidth=0.3,
                )
        _draw_marks(ax, marks[i], i - 0.45, 0.9)
    ax.set_yticks(range(n), [f"sat {i}" for i in range(n)])
    ax.set_ylim(n - 0.5, -0.5)
    ax.set_xlim(0, max(end_s / 60, 1e-3))
    ax.set_xlabel("mission time [min]")
    ax.grid(axis="x", alpha=0.3)
    ax.set_title("actions per satellite")
    fig.legend(handles=handles, fontsize=7, loc="lower center", ncol=min(len(handles), 6), frameon=False)
    fig.tight_layout(rect=(0, legend_in / height, 1, 1))
    return save_png(fig, path)
