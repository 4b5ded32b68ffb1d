"""Closed-loop slews, Basilisk against :mod:`sim.kernels.steering`: the time to the imaging tolerance.

One spacecraft in free space (no orbit, no disturbance) with BSK-RL's hub inertia, its three HR16 wheels
(u_max 0.2 N m) and its attitude flight software (``inertial3D`` reference, ``attTrackingError``,
``mrpSteering`` K1 = 0.25, K3 = 3, omega_max = 3 deg/s, ``rateServoFullNonlinear`` P = 150, Ki = 5,
``rwMotorTorque``) at BSK-RL's 1 s rate, starting at rest with given wheel speeds and a reference a
rotation ``theta`` about a body axis away. Recorded each second: the principal-angle error; the slew is
*ready* at the first second the error is inside the imaging tolerance (BSK-RL's image condition on
|sigma_B/R|). Our side: :func:`sim.kernels.steering.ready_time` with the scenario's spacecraft, and for
contrast the eigen-axis model it replaces where the wheels bind (rest-to-rest bang-coast-bang or the
momentum bound of :func:`sim.attitude.momentum_transfer_time_s`, :func:`sim.attitude.image_ready_s`).

``eomarl crosscheck slew`` runs it (needs ``bsk``); the committed results/crosscheck/slew.json is what
``tests/test_crosscheck.py`` holds the kernel to.
"""

from __future__ import annotations

import math

import numpy as np

from sim.config import SatelliteConfig

RPM = 2.0 * math.pi / 60.0
HORIZON_S = 1200.0
"""Seconds each slew is run for (the simulator's ``SLEW_HORIZON_S``)."""
FIXED_CASES = (
    # (axis, theta [deg], wheel speeds [rpm])
    ((0.0, 1.0, 0.0), 62.0, (0.0, 0.0, 0.0)),
    ((1.0, 0.0, 0.0), 120.0, (0.0, 0.0, 0.0)),
    ((0.0, 1.0, 0.0), 62.0, (3000.0, -3000.0, 3000.0)),
    ((1.0, 1.0, 0.0), 90.0, (3000.0, -3000.0, 3000.0)),
    ((0.0, 0.0, 1.0), 45.0, (1500.0, 1500.0, -1500.0)),
)
RANDOM_CASES = 12


GUIDANCE = ("frame", "boresight")
"""``frame``: a whole reference frame fixed in inertial space (Basilisk ``inertial3D``; BSK-RL's Hill-frame
downlink); ``boresight``: body +z pointed at a fixed direction (``locationPointing`` as BSK-RL runs it for
targets and the Sun); its case axis lies in the body x-y plane."""


def slew_cases(seed: int = 0) -> list[dict]:
    """The fixed cases, then :data:`RANDOM_CASES` drawn from ``seed`` (a uniform axis, theta in [20, 160]
    deg, each wheel in the paper's random range U(-3000, 3000) rpm), each case once per :data:`GUIDANCE`."""
    base = [{"axis": list(a), "theta_deg": t, "wheel_rpm": list(w)} for a, t, w in FIXED_CASES]
    rng = np.random.default_rng(seed)
    for _ in range(RANDOM_CASES):
        base.append(
            {
                "axis": rng.normal(size=3).tolist(),
                "theta_deg": float(rng.uniform(20.0, 160.0)),
                "wheel_rpm": rng.uniform(-3000.0, 3000.0, 3).tolist(),
            }
        )
    cases = []
    for guidance in GUIDANCE:
        for c in base:
            a = np.asarray(c["axis"], dtype=np.float64)
            if guidance == "boresight":
                a = a * (1.0, 1.0, 0.0) if np.hypot(a[0], a[1]) > 1e-6 else np.array([1.0, 0.0, 0.0])
            cases.append({**c, "guidance": guidance, "axis": (a / np.linalg.norm(a)).tolist()})
    return cases


def first_inside_s(error_rad: np.ndarray, tolerance_rad: float, step_s: float = 1.0) -> float:
    """Time [s] of the first sample (one per ``step_s``) with the error inside the tolerance; inf if none."""
    inside = np.nonzero(np.asarray(error_rad) < tolerance_rad)[0]
    return float(inside[0] * step_s) if inside.size else math.inf


def our_ready_s(case: dict, sat: SatelliteConfig | None = None) -> dict[str, float]:
    """Our two models of the case: the closed loop (``closed_loop_s``) and the eigen-axis model
    (``eigen_axis_s``), both the time [s] to the imaging tolerance."""
    from sim import attitude
    from sim.kernels.steering import NO_TRACK, ready_time

    sat = sat or SatelliteConfig()
    inertia = np.asarray(sat.inertia_kg_m2, dtype=np.float64)
    js, u_max = sat.wheel_spin_inertia_kg_m2, sat.slew_accel_rad_s2 * float(inertia.max())
    theta, axis = math.radians(case["theta_deg"]), np.asarray(case["axis"], dtype=np.float64)
    h = js * np.asarray(case["wheel_rpm"], dtype=np.float64) * RPM
    tol = sat.imaging_pointing_tolerance_rad
    closed = ready_time(
        case["guidance"] == "boresight", theta, *axis, *h, *inertia, js, u_max, sat.steering_gain_k1,
        sat.steering_gain_k3, sat.slew_rate_rad_s, sat.rate_servo_gain_n_m_s, sat.rate_servo_integral_gain,
        sat.control_step_s, tol, HORIZON_S, NO_TRACK,
    )  # fmt: skip
    th = np.array([theta])
    transfer = attitude.momentum_transfer_time_s(h[:, None], axis[:, None], th, u_max)
    eigen = attitude.image_ready_s(th, tol, sat.slew_rate_rad_s, sat.slew_accel_rad_s2, transfer)
    return {"closed_loop_s": float(closed), "eigen_axis_s": float(eigen[0])}


def run_basilisk_slew(
    case: dict, sat: SatelliteConfig | None = None, horizon_s: float = HORIZON_S, record_wheels: bool = False
) -> dict:
    """The case in Basilisk: the principal-angle error [rad] each second and the wheel speeds at the end;
    with ``record_wheels`` also each wheel's applied motor torque [N m] and speed [rad/s] each second
    (``wheel_torque_n_m``, ``wheel_speed_rad_s``, (T, 3) arrays: what ``ReactionWheelPower`` prices)."""
    from Basilisk.architecture import messaging
    from Basilisk.fswAlgorithms import (
        attTrackingError,
        inertial3D,
        locationPointing,
        mrpSteering,
        rateServoFullNonlinear,
        rwMotorTorque,
    )
    from Basilisk.simulation import reactionWheelStateEffector, simpleNav, spacecraft
    from Basilisk.utilities import SimulationBaseClass, macros, simIncludeRW

    sat = sat or SatelliteConfig()
    sim = SimulationBaseClass.SimBaseClass()
    sim.CreateNewProcess("slew").addTask(sim.CreateNewTask("fsw", macros.sec2nano(sat.control_step_s)))
    inertia = [float(v) for v in sat.inertia_kg_m2]
    i_mat = [inertia[0], 0.0, 0.0, 0.0, inertia[1], 0.0, 0.0, 0.0, inertia[2]]
    sc = spacecraft.Spacecraft()
    sc.hub.IHubPntBc_B = np.reshape(i_mat, (3, 3)).tolist()
    sc.hub.sigma_BNInit = [[0.0], [0.0], [0.0]]
    sc.hub.omega_BN_BInit = [[0.0], [0.0], [0.0]]
    factory = simIncludeRW.rwFactory()
    max_momentum = 50.0  # BSK-RL's HR16 (J_s = 50 N m s / 6000 rpm = 0.0796 kg m^2, our default)
    for k, spin_axis in enumerate(((1, 0, 0), (0, 1, 0), (0, 0, 1))):
        wheel = factory.create(
            "Honeywell_HR16", list(spin_axis), maxMomentum=max_momentum, Omega=float(case["wheel_rpm"][k])
        )
        wheel.u_max = 0.2
    wheels = reactionWheelStateEffector.ReactionWheelStateEffector()
    factory.addToSpacecraft("wheels", wheels, sc)
    nav = simpleNav.SimpleNav()
    nav.scStateInMsg.subscribeTo(sc.scStateOutMsg)
    theta, axis = math.radians(case["theta_deg"]), np.asarray(case["axis"], dtype=np.float64)
    if case["guidance"] == "boresight":  # BSK-RL: locationPointing's reference, then attTrackingError
        ref = locationPointing.locationPointing()
        ref.pHat_B = [0.0, 0.0, 1.0]
        ref.useBoresightRateDamping = 1
        ref.scAttInMsg.subscribeTo(nav.attOutMsg)
        ref.scTransInMsg.subscribeTo(nav.transOutMsg)
        body = messaging.EphemerisMsgPayload()  # a point far away along the rotated boresight
        direction = math.cos(theta) * np.array([0.0, 0.0, 1.0]) + math.sin(theta) * np.cross(axis, [0.0, 0.0, 1.0])
        body.r_BdyZero_N = (1e12 * direction).tolist()
        target_msg = messaging.EphemerisMsg().write(body)
        ref.celBodyInMsg.subscribeTo(target_msg)
    else:
        ref = inertial3D.inertial3D()
        ref.sigma_R0N = (np.tan(theta / 4.0) * axis).tolist()
    err = attTrackingError.attTrackingError()
    err.attNavInMsg.subscribeTo(nav.attOutMsg)
    err.attRefInMsg.subscribeTo(ref.attRefOutMsg)
    steer = mrpSteering.mrpSteering()
    steer.guidInMsg.subscribeTo(err.attGuidOutMsg)
    steer.K1, steer.K3, steer.omega_max = sat.steering_gain_k1, sat.steering_gain_k3, math.radians(3.0)
    steer.ignoreOuterLoopFeedforward = False
    servo = rateServoFullNonlinear.rateServoFullNonlinear()
    servo.guidInMsg.subscribeTo(err.attGuidOutMsg)
    vehicle = messaging.VehicleConfigMsgPayload()
    vehicle.ISCPntB_B = i_mat
    vehicle_msg = messaging.VehicleConfigMsg().write(vehicle)
    servo.vehConfigInMsg.subscribeTo(vehicle_msg)
    wheel_cfg = factory.getConfigMessage()
    servo.rwParamsInMsg.subscribeTo(wheel_cfg)
    servo.rwSpeedsInMsg.subscribeTo(wheels.rwSpeedOutMsg)
    servo.rateSteeringInMsg.subscribeTo(steer.rateCmdOutMsg)
    servo.Ki, servo.P = sat.rate_servo_integral_gain, sat.rate_servo_gain_n_m_s
    servo.integralLimit = 2.0 / servo.Ki * 0.1  # BSK-RL
    motor = rwMotorTorque.rwMotorTorque()
    motor.rwParamsInMsg.subscribeTo(wheel_cfg)
    motor.vehControlInMsg.subscribeTo(servo.cmdTorqueOutMsg)
    motor.controlAxes_B = [1, 0, 0, 0, 1, 0, 0, 0, 1]
    wheels.rwMotorCmdInMsg.subscribeTo(motor.rwMotorTorqueOutMsg)
    # dynamics first, then the flight software on the state it produced (BSK-RL's order)
    for priority, model in enumerate((sc, wheels, nav, ref, err, steer, servo, motor)):
        sim.AddModelToTask("fsw", model, 100 - priority)
    guid = err.attGuidOutMsg.recorder()
    speeds = wheels.rwSpeedOutMsg.recorder()
    sim.AddModelToTask("fsw", guid)
    sim.AddModelToTask("fsw", speeds)
    applied = [wheels.rwOutMsgs[k].recorder() for k in range(3)] if record_wheels else []
    for rec in applied:
        sim.AddModelToTask("fsw", rec)
    sim.InitializeSimulation()
    sim.ConfigureStopTime(macros.sec2nano(horizon_s))
    sim.ExecuteSimulation()
    sigma = np.asarray(guid.sigma_BR)
    error = 4.0 * np.arctan(np.linalg.norm(sigma, axis=1))
    out = {"error_rad": error.tolist(), "wheel_rpm_end": (np.asarray(speeds.wheelSpeeds)[-1, :3] / RPM).tolist()}
    if record_wheels:
        out["wheel_torque_n_m"] = np.stack([np.asarray(rec.u_current) for rec in applied], axis=1)
        out["wheel_speed_rad_s"] = np.asarray(speeds.wheelSpeeds)[:, :3]
    return out


def run_slews(seed: int = 0, progress=None) -> dict:
    """Every case in Basilisk and in both of our models; the results as written to slew.json."""
    sat = SatelliteConfig()
    tol = sat.imaging_pointing_tolerance_rad
    rows = []
    for case in slew_cases(seed):
        bsk = run_basilisk_slew(case, sat)
        row = {
            **case,
            "bsk_s": first_inside_s(np.asarray(bsk["error_rad"]), tol, sat.control_step_s),
            **our_ready_s(case, sat),
            "bsk_error_deg": np.round(np.degrees(bsk["error_rad"]), 3).tolist(),
            "bsk_wheel_rpm_end": bsk["wheel_rpm_end"],
        }
        rows.append(row)
        if progress is not None:
            progress(row)
    return {"seed": seed, "tolerance_deg": math.degrees(tol), "horizon_s": HORIZON_S, "cases": rows}


def _fmt(t: float) -> str:
    return "never" if not math.isfinite(t) else f"{t:.0f}"


def slew_markdown(data: dict, meta: dict | None = None) -> str:
    """The committed table: per case, the three ready times and our errors against Basilisk."""
    lines = [
        "# Closed-loop slews: time to the imaging tolerance, Basilisk vs ours",
        "",
        f"Tolerance {data['tolerance_deg']:.1f} deg, {data['horizon_s']:.0f} s per slew, seed {data['seed']}"
        + (f"; Basilisk {meta['bsk']}, {meta['date_utc']}" if meta else "")
        + ". Generated by `eomarl crosscheck slew`.",
        "",
        "| guidance | theta [deg] | wheels [rpm] | Basilisk [s] | ours, closed loop [s] | ours, eigen-axis model [s] |",
        "|---|---|---|---|---|---|",
    ]
    for c in data["cases"]:
        rpm = ", ".join(f"{w:.0f}" for w in c["wheel_rpm"])
        lines.append(
            f"| {c['guidance']} | {c['theta_deg']:.0f} | {rpm} | {_fmt(c['bsk_s'])} | {_fmt(c['closed_loop_s'])} |"
            f" {_fmt(c['eigen_axis_s'])} |"
        )
    s = slew_summary(data)
    lines += [
        "",
        "| model | guidance | median abs error [s] | largest [s] | never inside, one side only |",
        "|---|---|---|---|---|",
    ]
    for model, name in (("closed_loop", "closed loop"), ("eigen_axis", "eigen-axis")):
        for guidance in (*GUIDANCE, "all"):
            g = s[model][guidance]
            lines.append(
                f"| {name} | {guidance} | {g['median_abs_s']:.1f} | {g['max_abs_s']:.1f} | {g['never_disagrees']} |"
            )
    lines.append("")
    return "\n".join(lines)


def slew_summary(data: dict) -> dict:
    """Per model (``closed_loop``, ``eigen_axis``) and guidance (``frame``, ``boresight``, ``all``): the
    median and largest |ours - Basilisk| [s] over the cases both get inside, and how many cases one gets
    inside and the other does not (``never_disagrees``)."""
    out: dict = {}
    for model in ("closed_loop", "eigen_axis"):
        out[model] = {}
        for guidance in (*GUIDANCE, "all"):
            diff, disagree = [], 0
            for c in data["cases"]:
                if guidance != "all" and c["guidance"] != guidance:
                    continue
                ours, bsk = c[f"{model}_s"], c["bsk_s"]
                if math.isfinite(bsk) and math.isfinite(ours):
                    diff.append(abs(ours - bsk))
                elif math.isfinite(bsk) != math.isfinite(ours):
                    disagree += 1
            out[model][guidance] = {
                "median_abs_s": float(np.median(diff)) if diff else 0.0,
                "max_abs_s": float(np.max(diff)) if diff else 0.0,
                "never_disagrees": disagree,
            }
    return out


def write_slews(data: dict, out, meta: dict | None = None) -> list:
    """slew.json (never-inside times as null) and slew.md under ``out``; the paths written."""
    import json
    from pathlib import Path

    def finite(v):
        return v if not isinstance(v, float) or math.isfinite(v) else None

    rows = [{k: finite(v) for k, v in c.items()} for c in data["cases"]]
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    js, md = out / "slew.json", out / "slew.md"
    js.write_text(json.dumps({"meta": meta or {}, **data, "cases": rows}, indent=1) + "\n")
    md.write_text(slew_markdown(data, meta))
    return [js, md]


def load_slews(path) -> dict:
    """slew.json with its null times back as +inf."""
    import json
    from pathlib import Path

    data = json.loads(Path(path).read_text())
    for c in data["cases"]:
        for key in ("bsk_s", "closed_loop_s", "eigen_axis_s"):
            c[key] = math.inf if c[key] is None else float(c[key])
    return data
