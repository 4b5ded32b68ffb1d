"""Step phase 1, tasks and slews: turn each satellite's action into a task, start new tasks.

Re-selecting the task a satellite is already doing continues it (a fixed-duration action's end
moves to now + its duration); anything else starts a new
one: a pointing mode (BSK-RL: capture points the imager at the target, downlink holds the Hill frame,
charge and desaturate point the solar panel at the Sun), an eigen-axis slew to it
(:mod:`sim.attitude`; slower where the wheels must re-point much stored momentum), its wheel
motor energy (:mod:`sim.wheel_power`, paid when the slew starts) and the task's completion
time: a capture when its image fires (when the slew brings the pointing error inside the
tolerance, on the event tick, with room in storage) or its window closes; a fixed-duration
action after ``fixed_action_duration_s``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from interfaces.actions import Action
from sim.kernels import tasking as kt

if TYPE_CHECKING:
    from sim.core import VectorConstellation

CAPTURE, DOWNLINK, DESATURATE, CHARGE = kt.CAPTURE, kt.DOWNLINK, kt.DESATURATE, kt.CHARGE
"""Task kinds (internal); CAPTURE covers every capture slot."""
_KIND = {Action.DOWNLINK: DOWNLINK, Action.DESATURATE: DESATURATE, Action.CHARGE: CHARGE}
IMAGE_STORE_TICKS = kt.IMAGE_STORE_TICKS
"""Ticks from the instrument controller's image command to the stored image (Basilisk's
``simpleInstrumentController`` commands on one step, the instrument and storage unit record on the
next, and BSK-RL's imaging event tests the stored data: an image tasked at t0 ends the step at
t0 + 2 ticks at the earliest)."""
TASK_OF_ACTION = np.array([_KIND[a] for a in sorted(Action)], dtype=np.int64)
"""Task kind of each non-capture :class:`interfaces.actions.Action` (indexed by its value)."""


@dataclass(frozen=True)
class TaskStart:
    """What later phases need from the start of this step's tasks, (B, N) each."""

    invalid: np.ndarray  # a capture of an empty slot (charges instead)
    slew_energy_j: np.ndarray  # wheel motor energy of the slews started now
    slew_wheel_fail: np.ndarray  # a wheel would reach its limit during the slew


def decode_actions(
    env: VectorConstellation, act: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(task kind, target id or -1, capture window open, close [s], invalid) of actions (B, N) in [0, K + 3)
    (one compiled pass, :func:`sim.kernels.tasking.decode`)."""
    plane = act.shape
    kind, tgt = np.empty(plane, dtype=np.int64), np.empty(plane, dtype=np.int64)
    cap_open, cap_close, invalid = np.empty(plane), np.empty(plane), np.empty(plane, dtype=np.bool_)
    kt.decode(
        np.ascontiguousarray(act, dtype=np.int64), env.k, TASK_OF_ACTION, env._up_tgt, env._up_open, env._up_close,
        kind, tgt, cap_open, cap_close, invalid,
    )  # fmt: skip
    return kind, tgt, cap_open, cap_close, invalid


def start_tasks(env: VectorConstellation, act: np.ndarray) -> TaskStart:
    """Start the new tasks of this step at the env times (updates the task, mode and slew state).

    Per satellite that starts a task (compiled, :mod:`sim.kernels.tasking`): its pointing mode and frame
    (:meth:`sim.frames.FramesMixin._frames`), the eigen-axis rotation to it from the attitude now
    (:func:`sim.attitude.rotation_angle_axis`), the slew time, bang-coast-bang or longer where the wheels
    must re-point much stored momentum (:func:`sim.attitude.momentum_transfer_time_s`; where that bound
    exceeds the rest-to-rest time the wheels saturate, and the slew takes as long as BSK-RL's closed
    steering loop needs to bring the pointing inside the tolerance, :mod:`sim.kernels.steering`, from the
    boresight's smallest rotation, or the whole frame's for the Hill frame), the peak rate,
    the wheel speeds at the slew's start and end (a wheel reaching its limit fails the satellite), the
    slew's wheel motor energy, charged when it starts: settled -> spun up with the slew rate -> same
    rate at the new attitude -> settled at the new attitude (:func:`sim.wheel_power.path_energy_j`; a
    wheel in the controller's holding limit cycle pays only the cycle's duty shift,
    :func:`sim.wheel_power.duty_shift_energy_j`: its time-based activity is charged every step,
    :mod:`sim.wheels`), and the completion time: an image fires when the slew brings the pointing
    error inside the tolerance (:func:`sim.attitude.image_ready_s`), on a tick inside the window with
    room in storage; the instrument controller runs on the flight-software ticks after the action is
    set, so it commands the image one tick after t0 at the earliest, and the instrument stores it on
    the next dynamics tick (:data:`IMAGE_STORE_TICKS`), when BSK-RL's imaging event ends the step;
    with no room the imager keeps trying until the window closes (BSK-RL). A fixed-duration action
    runs for its duration from each time it is selected, also when it continues (BSK-RL's
    ``DiscreteFSWAction.set_action`` resets its timed terminal event to now + duration).
    """
    sat, cfg = env.sat, env.config
    kind, tgt, cap_open, cap_close, invalid = decode_actions(env, act)
    plane = act.shape
    slew_energy, slew_wheel_fail = np.empty(plane), np.empty(plane, dtype=np.bool_)
    r_hat, v_hat, sun, cos_t, sin_t, radius = env._geo_args(env._geo)  # the geometry at t0
    kt.start(
        env.t, env.alive, kind, tgt, cap_open, cap_close, env.tgt_ecef, env._h, env._sat_f, sat.inertia,
        sat.hold_torque, float(cfg.event_time_step_s), float(cfg.fixed_action_duration_s), env.storage_bits, r_hat,
        v_hat, sun, cos_t, sin_t, radius, env._mean_motion, env.task_active, env.task_kind, env.task_tgt,
        env.task_done_t, env.task_image_t, env.task_close_t, env.mode, env.mode_tgt, env._mode_ecef, env._att,
        env._c0, env.slew_start, env.slew_dur, env.slew_rate_peak, env._axis, env._wheel_ref, slew_energy,
        slew_wheel_fail,
    )  # fmt: skip
    return TaskStart(invalid=invalid, slew_energy_j=slew_energy, slew_wheel_fail=slew_wheel_fail)
