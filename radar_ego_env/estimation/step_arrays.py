"""Whole-batch array helpers of :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`.

The tracker handles every radar cycle of a batch at once (an env step's: five a step in
``highway-fast-v0``); these helpers do with a few array operations or plain floats what
:func:`~radar_ego_env.estimation.stack_cycles`,
:func:`~radar_ego_env.kinematics.hold_last_valid`,
:func:`~radar_ego_env.kinematics.substep_motion` and
:func:`~radar_ego_env.kinematics.euler_step_iso` do one cycle at a time, with the same
values bit for bit (tested against them in ``tests/estimation/test_step_arrays.py``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.kinematics import HeldEstimates, hold_last_valid

__all__ = ["dead_reckon", "finite_non_decreasing", "hold_valid", "stack_radar_cycles"]

FloatArray = NDArray[np.float64]


def stack_radar_cycles(
    cycles: Sequence[Any],
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, NDArray[np.bool_]]:
    """``stack_cycles`` for cycles with 1-D ``sensor, azimuth, radial_velocity`` arrays.

    The same padded ``(B, N)`` arrays (zeros and mask False in the padding), filled in one
    masked assignment per array instead of one per cycle.
    """
    lengths = np.array([c.sensor.shape[0] for c in cycles], dtype=np.intp)
    n = int(lengths.max()) if lengths.size else 0
    mask = np.arange(n) < lengths[:, None]
    sensor = np.zeros(mask.shape, dtype=np.int64)
    azimuth = np.zeros(mask.shape)
    radial = np.zeros(mask.shape)
    sensor[mask] = np.concatenate([c.sensor for c in cycles]) if n else []
    azimuth[mask] = np.concatenate([c.azimuth for c in cycles]) if n else []
    radial[mask] = np.concatenate([c.radial_velocity for c in cycles]) if n else []
    return sensor, azimuth, radial, mask


def finite_non_decreasing(times: list[float]) -> bool:
    """Whether the (few) ``times`` are finite and non-decreasing (plain floats: a push's
    check costs no array operation)."""
    return all(map(math.isfinite, times)) and all(b >= a for a, b in itertools.pairwise(times))


def hold_valid(
    states: FloatArray,
    valid: NDArray[np.bool_],
    covariances: FloatArray,
    **hold: Any,
) -> HeldEstimates:
    """:func:`hold_last_valid`, with a shortcut when every cycle is valid and finite.

    Then nothing is held: the states and covariances themselves (copies), zero hold
    cycles, exactly what :func:`hold_last_valid` returns in that case.
    """
    if valid.all() and np.isfinite(states).all() and np.isfinite(covariances).all():
        n = states.shape[0]
        return HeldEstimates(states.copy(), covariances.copy(), np.zeros(n, dtype=np.int64))
    return hold_last_valid(states, valid, covariances, **hold)


def dead_reckon(
    pose: FloatArray,
    previous: FloatArray,
    held_states: FloatArray,
    dt: float | FloatArray,
    rear_to_centre: float,
    synchronous: bool | None = None,
) -> FloatArray:
    """The body-centre pose after each cycle, explicit Euler as the simulator integrates.

    Synchronised cycles (``synchronous``; default: a scalar ``dt``): each cycle's pose is
    ``euler_step_iso`` with the ``substep_motion`` between the previous held state and
    this one. Irregular cycles (default for ``(C,)`` durations): ``euler_step_iso`` with
    the state held since the previous cycle. A zero duration (reset) leaves the pose.

    Args:
        pose: ``(3,)`` body-centre pose ``(x, y, yaw)`` before the first cycle, ISO world.
        previous: ``(3,)`` held motion state before the first cycle.
        held_states: ``(C, 3)`` held motion states of the cycles.
        dt: sub-step (s), or ``(C,)`` durations of the cycles.
        rear_to_centre: distance from the rear axle to the body centre, m.
        synchronous: the motion rule (see above); ``None`` picks it from ``dt``.

    Returns:
        ``(C, 3)`` poses after each cycle (the last is the new pose).
    """
    states = held_states.tolist()
    x, y, yaw = np.asarray(pose, dtype=float).tolist()
    prev = np.asarray(previous, dtype=float).tolist()
    irregular = np.ndim(dt) > 0 if synchronous is None else not synchronous
    if np.ndim(dt) == 1 and len(dt) == len(states):
        steps = np.asarray(dt, dtype=float).tolist()
    else:
        steps = np.broadcast_to(np.asarray(dt, dtype=float), (len(states),)).tolist()
    a = rear_to_centre
    poses = []
    for b, current in enumerate(states):
        motion = None
        step = steps[b]
        if step > 0:
            motion = prev if irregular else _substep_motion(prev, current, a)
        if motion is not None:
            omega, vx, vy = motion
            vy += omega * a
            c, s = math.cos(yaw), math.sin(yaw)
            x, y, yaw = (
                x + (vx * c - vy * s) * step,
                y + (vx * s + vy * c) * step,
                yaw + omega * step,
            )
        prev = current
        poses.append((x, y, yaw))
    out = np.array(poses, dtype=float)
    return out if out.ndim == 2 else out.reshape(-1, 3)  # (C, 3) owning its memory


def _substep_motion(previous: list[float], current: list[float], a: float) -> list[float]:
    """:func:`~radar_ego_env.kinematics.substep_motion` on plain floats."""
    omega, vx, vy = current
    speed_now = math.copysign(math.hypot(vx, vy + omega * a), vx)
    if abs(speed_now) < 1e-9:
        return previous
    p_omega, p_vx, p_vy = previous
    scale = math.copysign(math.hypot(p_vx, p_vy + p_omega * a), p_vx) / speed_now
    return [omega * scale, vx * scale, vy * scale]
