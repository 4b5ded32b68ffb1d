"""A policy's episode in our simulator, replayed decision for decision in BSK-RL: where the resources part.

The transfer table plays a policy closed-loop in each simulator, so once one capture differs the two
episodes part, and a failure in one and not the other says little about the physics. Here the policy
plays our episode, and the decisions it took there are sent to BSK-RL reset into the same episode
(targets, orbits, initial resources; :mod:`ground.crosscheck.bsk_env`), by time: at each of BSK-RL's
decision steps, the decision our episode had in force at that moment. The two simulators' steps end
at their own events, so the same schedule of tasks (capture, downlink, charge, desaturate) runs in
both, which is what the power and momentum budgets follow. A capture is sent as the slot that lists
the same target in BSK-RL's next-K list; one whose target BSK-RL does not list (imaged there already,
or its window closed) is sent as a capture of the target in the same slot (or the last listed one;
charging where it lists none), so the task schedule and the reach of each slew stay those our policy
chose, and counted. Each simulator's battery [Wh], stored data
[Mbit] and wheel speeds [rpm] of every satellite are recorded at every step end and compared on a 10 s
grid, with each satellite's lowest charge and first failure; so are each side's team return and unique
images, and, where both decide at the same time, the observation each policy saw, field by field.

Needs ``bsk`` and ``bsk-rl``; ``eomarl crosscheck replay`` runs it.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ground.crosscheck import compare

RPM = 2.0 * math.pi / 60.0
WH = 3600.0


def _ours(cfg, seed: int, bundle: Path) -> dict:
    """Our episode under the bundle's policy: per step end time, the actions, the captures' target ids
    and every satellite's battery [J], storage [bit], wheel speeds [rad/s]; failure times; the energy
    [J] each satellite took in (solar), spent (loads and wheels) and spent on its wheels' motors; the
    episode's team return and unique captures."""
    from ground.crosscheck.transfer import make_factory
    from sim.core import VectorConstellation

    env = VectorConstellation(cfg, num_envs=1, seed=seed, autoreset=False)
    policy = make_factory("bundle", seed=seed, bundle=bundle)(env)
    rec: dict[str, list] = {"t": [0.0], "battery": [env.battery_j[0].copy()], "storage": [env.storage_bits[0].copy()]}
    rec["wheels"] = [env.wheel_speed[0].copy()]
    actions, targets, kinds, observations = [], [], [], []
    failed_at = np.full(env.n, np.nan)
    energy = {"solar_in": np.zeros(env.n), "out": np.zeros(env.n), "wheel_motor": np.zeros(env.n)}
    k = env.k
    total = 0.0
    while True:
        obs, mask = env._observe_and_mask()
        act = np.asarray(policy(obs[0], mask[0]), dtype=np.int64).reshape(env.n)
        observations.append(np.asarray(obs[0], dtype=np.float64).copy())
        targets.append([int(env.up_tgt[0, i, a]) if a < k else -1 for i, a in enumerate(act)])
        kinds.append(
            [task_kind(int(a), k) if live else TASKS.index("charge") for a, live in zip(act, env.alive[0], strict=True)]
        )
        actions.append(act.tolist())
        _, reward, term, trunc, info = env.step(act[None])
        total += float(reward[0])
        rec["t"].append(float(env.t[0]))
        rec["battery"].append(env.battery_j[0].copy())
        rec["storage"].append(env.storage_bits[0].copy())
        rec["wheels"].append(env.wheel_speed[0].copy())
        failed_at = np.where(np.isnan(failed_at) & info["sat_failed"][0], env.t[0], failed_at)
        energy["solar_in"] += info["energy_in_j"][0]
        energy["out"] += info["energy_out_j"][0]
        energy["wheel_motor"] += info["wheel_motor_energy_j"][0]
        if term[0] or trunc[0]:
            break
    out = {key: np.array(v, dtype=np.float64) for key, v in rec.items()}
    return {
        **out, "actions": actions, "targets": targets, "kinds": kinds, "failed_at": failed_at, "energy_j": energy,
        "env": env, "return": total, "unique_captures": int(env.imaged_any[0].sum()), "obs": np.array(observations),
    }  # fmt: skip


def slot_of(target: int, listed: np.ndarray) -> int:
    """The slot of ``target`` in a next-K list of target ids (-1 where it is not listed)."""
    hits = np.nonzero(np.asarray(listed) == target)[0]
    return int(hits[0]) if target >= 0 and hits.size else -1


TASKS = ("capture", "downlink", "desaturate", "charge")


def task_kind(action: int, k: int) -> int:
    """Index into :data:`TASKS` of an action (any of the K capture slots is a capture)."""
    from interfaces.actions import Action

    if action < k:
        return 0
    return 1 + [Action.DOWNLINK, Action.DESATURATE, Action.CHARGE].index(Action(action - k))


def time_shares(t: np.ndarray, kinds: list[list[int]]) -> list[dict[str, float]]:
    """Per satellite, the share of the time [0, t[-1]] spent in each task of :data:`TASKS` (step j runs
    from t[j] to t[j + 1] with the kinds of row j)."""
    dt = np.diff(np.asarray(t, float))[: len(kinds)]
    kind = np.asarray(kinds, dtype=np.int64).reshape(len(dt), -1)
    total = max(float(dt.sum()), 1e-9)
    return [
        {name: round(float(dt[kind[:, i] == j].sum() / total), 3) for j, name in enumerate(TASKS)}
        for i in range(kind.shape[1])
    ]


def fallback_slot(slot: int, listed: np.ndarray, charge: int) -> int:
    """The slot a capture of a target BSK-RL does not list goes to: ``slot`` itself where it lists a target,
    else its last listed slot; ``charge`` (the charge action) where it lists none."""
    filled = np.nonzero(np.asarray(listed) >= 0)[0]
    if not filled.size:
        return charge
    return slot if listed[slot] >= 0 else int(filled[-1])


def decision_at(starts: np.ndarray, t: float) -> int:
    """Index of our decision in force at time ``t`` [s]: the last whose step started at or before it."""
    return max(int(np.searchsorted(starts, t + 1e-6, side="right")) - 1, 0)


def _bsk(bsk, k: int, ours: dict, charge: int, spec) -> dict:
    """BSK-RL's episode under our episode's decisions, by time: at each of its steps it is sent the decision
    our episode had in force then (a capture as the slot listing the same target; charging where BSK-RL
    does not list it, imaged already or its window closed, the target in the same slot), until our episode's end."""
    from ground.crosscheck.adapter import satellite_telemetry, stack_telemetry
    from interfaces.observation import encode

    env, sats = bsk.env, bsk.satellites
    obs_t: list[float] = []
    observations: list[np.ndarray] = []
    starts, t_end = ours["t"][:-1], float(ours["t"][-1])
    rec: dict[str, list] = {"t": [], "battery": [], "storage": [], "wheels": []}

    def snap():
        rec["t"].append(float(env.simulator.sim_time))
        rec["battery"].append([max(float(s.dynamics.battery_charge), 0.0) for s in sats])
        rec["storage"].append([max(float(s.dynamics.storage_level), 0.0) for s in sats])
        rec["wheels"].append([np.asarray(s.dynamics.wheel_speeds, float) for s in sats])

    snap()
    failed_at = np.full(len(sats), np.nan)
    captures = unlisted = 0
    total = 0.0
    sent_kinds: list[list[int]] = []
    while rec["t"][-1] < t_end - 1e-6:
        j = decision_at(starts, rec["t"][-1])
        per_sat = [satellite_telemetry(s, env, k) for s in sats]
        obs_t.append(rec["t"][-1])
        observations.append(encode(stack_telemetry(per_sat), spec))
        sent = {}
        for i, s in enumerate(sats):
            if s.name not in env.agents:
                continue
            a = ours["actions"][j][i]
            if a < k:
                listed = per_sat[i].target_id
                slot = slot_of(ours["targets"][j][i], listed)
                captures += 1
                unlisted += slot < 0
                # a target BSK-RL does not list: the same slot (or the last listed one), so the task, and
                # its reach ahead along the track, stays what our policy chose; charging where none is listed
                a = slot if slot >= 0 else fallback_slot(a, listed, charge)
            sent[s.name] = int(a)
        sent_kinds.append([task_kind(sent.get(s.name, charge), k) for s in sats])
        _, reward, term, trunc, _ = env.step(sent)
        total += float(sum(reward.values()))
        snap()
        alive = np.array([s.is_alive() for s in sats])
        failed_at = np.where(np.isnan(failed_at) & ~alive, rec["t"][-1], failed_at)
        if any(term.values()) or any(trunc.values()) or not env.agents:
            break
    out = {key: np.array(v, dtype=np.float64) for key, v in rec.items()}
    return {
        **out, "failed_at": failed_at, "captures": captures, "unlisted": unlisted, "kinds": sent_kinds,
        "return": total, "unique_captures": len(env.rewarder.data.imaged), "obs_t": np.array(obs_t),
        "obs": np.array(observations),
    }  # fmt: skip


def observation_gap(ours: dict, bsk: dict, fields: tuple[str, ...], top: int = 8, tol_s: float = 0.5) -> dict:
    """What each policy saw where both simulators decide at the same time: BSK-RL decisions within
    ``tol_s`` [s] of one of ours; per observation field the mean |ours - BSK-RL| over those decisions and
    the satellites, the ``top`` largest (field, gap) pairs. Empty where either side (or ``fields``) has none."""
    none = {"matched_decisions": 0, "largest": []}
    if not fields or "obs" not in ours or "obs" not in bsk or not len(bsk["obs"]):
        return none
    starts = np.asarray(ours["t"][: len(ours["obs"])], dtype=np.float64)
    pick = np.clip(np.searchsorted(starts, bsk["obs_t"]), 0, len(starts) - 1)
    prev = np.clip(pick - 1, 0, len(starts) - 1)
    pick = np.where(np.abs(starts[prev] - bsk["obs_t"]) < np.abs(starts[pick] - bsk["obs_t"]), prev, pick)
    hit = np.abs(starts[pick] - bsk["obs_t"]) <= tol_s
    if not hit.any():
        return none
    gap = np.abs(ours["obs"][pick[hit]] - bsk["obs"][hit]).mean(axis=(0, 1))
    order = np.argsort(-gap)[:top]
    return {"matched_decisions": int(hit.sum()), "largest": [[fields[i], round(float(gap[i]), 4)] for i in order]}


def summarize(ours: dict, bsk: dict, scenario: str, seed: int, policy: str, fields: tuple[str, ...] = ()) -> dict:
    """The replay's comparison (pure: records in, summary and series out)."""
    t_end = min(ours["t"][-1], bsk["t"][-1])
    grid = np.arange(0.0, t_end + 1e-9, 10.0)
    n = ours["battery"].shape[1]

    def on(rec, key, scale):
        return compare.resample(rec["t"], rec[key].reshape(len(rec["t"]), -1), grid) / scale

    bat_o, bat_b = on(ours, "battery", WH), on(bsk, "battery", WH)
    sto_o, sto_b = on(ours, "storage", 1e6), on(bsk, "storage", 1e6)
    w_o, w_b = on(ours, "wheels", RPM), on(bsk, "wheels", RPM)

    def times(x):
        return [None if np.isnan(v) else float(v) for v in x]

    summary = {
        "scenario": scenario,
        "policy": policy,
        "seed": seed,
        "steps": {"ours": len(ours["t"]) - 1, "bsk": len(bsk["t"]) - 1},
        "task_time_share": {"ours": time_shares(ours["t"], ours["kinds"]), "bsk": time_shares(bsk["t"], bsk["kinds"])},
        "captures_sent": int(bsk["captures"]),
        # the team's return and unique images of the same schedule in each (BSK-RL's cut at our episode's end)
        "return": {
            "ours": round(float(ours.get("return", np.nan)), 2),
            "bsk": round(float(bsk.get("return", np.nan)), 2),
        },
        "unique_captures": {"ours": ours.get("unique_captures"), "bsk": bsk.get("unique_captures")},
        "ours_energy_wh": {key: (v / WH).round(1).tolist() for key, v in ours.get("energy_j", {}).items()},
        "captures_not_listed_in_bsk": int(bsk["unlisted"]),
        "failed_at_s": {"ours": times(ours["failed_at"]), "bsk": times(bsk["failed_at"])},
        "lowest_battery_wh": {
            "ours": (ours["battery"].min(0) / WH).round(2).tolist(),
            "bsk": (bsk["battery"].min(0) / WH).round(2).tolist(),
        },
        "battery_gap_wh": {  # ours - BSK-RL per satellite, on the grid
            "mean": (bat_o - bat_b).mean(0).round(2).tolist(),
            "at_end": (bat_o - bat_b)[-1].round(2).tolist(),
            "max_abs": np.abs(bat_o - bat_b).max(0).round(2).tolist(),
        },
        "storage_gap_mbit_max_abs": np.abs(sto_o - sto_b).max(0).round(1).tolist(),
        "wheel_speed_gap_rpm_max_abs": np.abs(w_o - w_b).reshape(len(grid), n, 3).max((0, 2)).round(0).tolist(),
        "observation_gap": observation_gap(ours, bsk, fields),
    }
    dec = max(1, len(grid) // 400)
    series = {
        "grid_t": grid[::dec].round(1).tolist(),
        "battery_ours_wh": bat_o[::dec].round(3).tolist(),
        "battery_bsk_wh": bat_b[::dec].round(3).tolist(),
    }
    return {"summary": summary, "series": series}


def run_replay(scenario: str, bundle: Path, seed: int = 0) -> dict:
    """Our episode ``seed`` of ``scenario`` under ``bundle``'s policy, replayed in BSK-RL: :func:`summarize`."""
    from ground.crosscheck.bsk_env import EpisodeDraw, build_env
    from interfaces.actions import Action
    from interfaces.observation import get_spec
    from sim.scenarios import get_scenario

    cfg = get_scenario(scenario)
    ours = _ours(cfg, seed, Path(bundle))
    env = ours.pop("env")
    fresh = type(env)(cfg, num_envs=1, seed=seed, autoreset=False)  # the episode as it starts
    bsk = build_env(cfg, fresh.orbits_j2000)
    bsk.reset(EpisodeDraw.from_sim(fresh, 0, seed=seed))
    charge = Action.CHARGE.index(cfg.k)
    spec = get_spec(cfg.observation, cfg.k)
    theirs = _bsk(bsk, cfg.k, ours, charge, spec)
    return summarize(ours, theirs, cfg.name, seed, f"bundle:{Path(bundle).name}", spec.fields)


def _score(summary: dict, side: str) -> str:
    """``return (unique images)`` of one side of a summary; ``-`` where the summary predates them."""
    ret, unique = summary.get("return", {}).get(side), summary.get("unique_captures", {}).get(side)
    return "-" if ret is None else f"{ret:.1f} ({unique})"


def replay_markdown(results: list[dict]) -> str:
    """One row per replayed episode: alignment, failures, lowest charge and battery gaps per satellite."""
    lines = [
        "# A policy's episode replayed decision for decision in BSK-RL",
        "",
        "Generated by `eomarl crosscheck replay` (docs/fidelity.md): our episode under the policy, its decisions "
        "sent to BSK-RL in the same episode by time (each BSK-RL step gets the one in force in ours then). "
        "Battery gap: ours - BSK-RL, per satellite, on a 10 s "
        "grid. Captures: those sent to BSK-RL, and how many targets it did not list (sent as the same slot's target). "
        "Return: the team's, of the same schedule in each (BSK-RL's cut at our episode's end).",
        "",
        "| scenario | policy | seed | steps ours / BSK | captures sent / unlisted | first failure [s] ours / BSK "
        "| lowest battery [Wh] ours / BSK | battery gap mean / end [Wh] | return (unique images) ours / BSK |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        s = r["summary"]
        gap = s["battery_gap_wh"]

        def per_sat(values, fmt="{:.1f}"):
            return " ".join("-" if v is None else fmt.format(v) for v in values)

        lines.append(
            f"| {s['scenario']} | {s['policy']} | {s['seed']} | {s['steps']['ours']} / {s['steps']['bsk']} "
            f"| {s['captures_sent']} / {s['captures_not_listed_in_bsk']} "
            f"| {per_sat(s['failed_at_s']['ours'], '{:.0f}')} / {per_sat(s['failed_at_s']['bsk'], '{:.0f}')} "
            f"| {per_sat(s['lowest_battery_wh']['ours'])} / {per_sat(s['lowest_battery_wh']['bsk'])} "
            f"| {per_sat(gap['mean'], '{:+.1f}')} / {per_sat(gap['at_end'], '{:+.1f}')} "
            f"| {_score(s, 'ours')} / {_score(s, 'bsk')} |"
        )
    return "\n".join(lines) + "\n"


def plot_replay(results: list[dict], path: Path) -> None:
    """Battery of every satellite in both simulators, one panel per replayed episode."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5 * len(results), 3.8), squeeze=False)
    for ax, r in zip(axes[0], results, strict=True):
        s, ser = r["summary"], r["series"]
        t = np.asarray(ser["grid_t"])
        bo, bb = np.asarray(ser["battery_ours_wh"]), np.asarray(ser["battery_bsk_wh"])
        for i in range(bo.shape[1]):
            ax.plot(t, bo[:, i], color=f"C{i}", label=f"sat {i}: ours")
            ax.plot(t, bb[:, i], color=f"C{i}", ls="--", label=f"sat {i}: BSK-RL")
        ax.set(title=f"{s['scenario']} {s['policy']} seed {s['seed']}", xlabel="time [s]", ylabel="battery [Wh]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
