"""The holding limit cycle's wheel power in Basilisk against ours (docs/fidelity.md, "A learned policy's
schedule replayed in BSK-RL").

Runs in the cross-check venv: ``BSK_SUPPORT_DATA_CACHE=.bsk-cache .venv-bsk/bin/python scripts/bsk_hold_power.py``.
One spacecraft of :mod:`ground.crosscheck.slew` holds its pointing (a frame fixed in inertial space, and
a boresight) for 600 s from given wheel speeds; after the first 100 s, per wheel the mean applied
|motor torque| and, summed over the wheels, ReactionWheelPower's electrical power without the base load,
max(Omega u, 0) / eta_e2m (BSK-RL: eta_e2m = 0.5, nothing recovered), against ours, the holding cycle's
u_hold |Omega| / (2 eta_e2m) per wheel (:func:`sim.wheel_power.dither_activity_j` over one second,
u_hold the cycle's torque limit times :func:`sim.attitude_control.limit_cycle_torque_fraction` at the
hold's wheel-speed norm).
"""

from __future__ import annotations

import numpy as np

from ground.crosscheck import offline
from ground.crosscheck.slew import run_basilisk_slew
from sim.attitude_control import limit_cycle_torque_fraction
from sim.satellites import SatelliteArrays
from sim.scenarios import get_scenario

WHEEL_RPM = ((3000, -3000, 3000), (1500, 1500, -1500), (-2000, 500, 2500), (1000, -700, 400))
SWEEP_RPM = (250, 500, 1000, 1500, 2000, 2500, 2750, 3000, 3250, 3500, 4000, 5000)
"""Wheel speeds s of the sweep, all three wheels at (s, -s, s) rpm."""
RANDOM_CASES = 24
"""Boresight holds from wheel speeds drawn as the paper's randomisation does, U(-3000, 3000) rpm each (seed 0)."""
SETTLE_S = 100


def main() -> None:
    offline.activate()
    sat = SatelliteArrays.from_config(get_scenario("single"))
    e2m = float(sat.wheel_e2m[0])

    def ours_w(w: np.ndarray) -> float:
        mean_speed = np.abs(w).mean(0)
        fraction = limit_cycle_torque_fraction(
            sat.hold_fraction_low[0], np.linalg.norm(w.mean(0)), sat.hold_band_rad_s[0]
        )
        return float((sat.hold_torque[0] * fraction * mean_speed / (2.0 * e2m)).sum())

    print(
        "| guidance | wheels [rpm] | mean applied abs(u) per wheel [N m] | Basilisk [W] | ours [W] | ours / Basilisk |"
    )
    print("|---|---|---|---|---|---|")
    for guidance in ("frame", "boresight"):
        for rpm in WHEEL_RPM:
            case = {"axis": [0.0, 1.0, 0.0], "theta_deg": 1e-6, "wheel_rpm": list(rpm), "guidance": guidance}
            run = run_basilisk_slew(case, horizon_s=600.0, record_wheels=True)
            u, w = run["wheel_torque_n_m"][SETTLE_S:], run["wheel_speed_rad_s"][SETTLE_S:]
            theirs = float((np.maximum(w * u, 0.0) / e2m).sum(1).mean())
            ours = ours_w(w)
            mean_u = " ".join(f"{x:.3f}" for x in np.abs(u).mean(0))
            print(f"| {guidance} | {rpm} | {mean_u} | {theirs:.1f} | {ours:.1f} | {ours / theirs:.2f} |")
    print()
    print("Sweep, boresight hold from (s, -s, s) rpm: the mean applied |u| of each wheel [N m] against s.")
    print()
    print("| s [rpm] | " + " | ".join(str(r) for r in SWEEP_RPM) + " |")
    print("|---|" + "---|" * len(SWEEP_RPM))
    cells = []
    for rpm in SWEEP_RPM:
        case = {"axis": [0.0, 1.0, 0.0], "theta_deg": 1e-6, "wheel_rpm": [rpm, -rpm, rpm], "guidance": "boresight"}
        u = run_basilisk_slew(case, horizon_s=600.0, record_wheels=True)["wheel_torque_n_m"][SETTLE_S:]
        cells.append(" / ".join(f"{x:.3f}" for x in np.abs(u).mean(0)))
    print("| mean abs(u), wheels 1 / 2 / 3 | " + " | ".join(cells) + " |")
    print()
    print(f"{RANDOM_CASES} boresight holds from U(-3000, 3000) rpm per wheel (seed 0), sorted by |Omega| (rpm).")
    print()
    print("| wheels [rpm] | abs(Omega) [rpm] | mean applied abs(u) per wheel [N m] | Basilisk [W] | ours [W] | ratio |")
    print("|---|---|---|---|---|---|")
    rng = np.random.default_rng(0)
    draws = sorted(
        (rng.uniform(-3000.0, 3000.0, 3) for _ in range(RANDOM_CASES)), key=lambda w: float(np.linalg.norm(w))
    )
    for rpm in draws:
        case = {"axis": [0.0, 1.0, 0.0], "theta_deg": 1e-6, "wheel_rpm": rpm.tolist(), "guidance": "boresight"}
        run = run_basilisk_slew(case, horizon_s=600.0, record_wheels=True)
        u, w = run["wheel_torque_n_m"][SETTLE_S:], run["wheel_speed_rad_s"][SETTLE_S:]
        theirs = float((np.maximum(w * u, 0.0) / e2m).sum(1).mean())
        ours = ours_w(w)
        mean_u = " ".join(f"{x:.3f}" for x in np.abs(u).mean(0))
        speeds = ", ".join(f"{x:+.0f}" for x in rpm)
        print(f"| {speeds} | {np.linalg.norm(rpm):.0f} | {mean_u} | {theirs:.1f} | {ours:.1f} | {ours / theirs:.2f} |")


if __name__ == "__main__":
    main()
