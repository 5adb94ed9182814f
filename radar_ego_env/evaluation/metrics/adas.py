"""Metrics an ADAS engineer reads: centring and tracking error, comfort, overshoot, time gap.

Pure functions on the per-policy-step arrays of one episode (``info["control"]`` and what
the policy aimed at, see :data:`~radar_ego_env.evaluation.loop.rollout.POLICY_KEYS`):

* :func:`lateral_position` -- the lane offset made continuous across lane crossings;
* :func:`centring_tracking_errors` -- RMS lateral error against the policy's reference,
  split into *centring* (no lane change under way: the lane-keeping error) and *tracking*
  (during a lane change: the error against the lane-change reference);
* :func:`lane_change_overshoot` -- how far the car swings past the target lane centre in
  the 3 s after a lane change ends, m (the largest of the episode);
* :func:`lateral_acceleration` -- ``v^2 sin(beta) / (L / 2)`` with ``beta = atan(tan(delta)
  / 2)`` at the applied steering (highway-env's kinematic bicycle; ISO 11270 limits lane
  keeping to 3 m/s^2 and 5 m/s^3), whose RMS and the RMS of its rate (jerk) are comfort;
* :func:`time_gap_error_rms` -- RMS of the time-gap error ``(gap - g0 - T v) / v`` while
  following (gap below twice the desired one), after the spawn transient;
* :func:`longest_offroad` -- the longest time off the road, s (> 1 s: a catastrophic
  episode).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "OVERSHOOT_WINDOW",
    "TIME_GAP_SETTLE",
    "centring_tracking_errors",
    "lane_change_overshoot",
    "lateral_acceleration",
    "lateral_position",
    "longest_offroad",
    "time_gap_error_rms",
]

FloatArray = NDArray[np.float64]

LANE_WIDTH = 4.0  # m, highway-env's default lane width
VEHICLE_LENGTH = 5.0  # m, highway-env's kinematic bicycle: lf = lr = L / 2
OVERSHOOT_WINDOW = 3.0
"""s after a lane change ends in which an overshoot is looked for."""
TIME_GAP_SETTLE = 10.0
"""s after reset before the time gap is judged (highway-env spawns at random gaps)."""


def _rms(values: FloatArray) -> float:
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values**2))) if values.size else math.nan


def lateral_position(lateral_offset: ArrayLike, lane_width: float = LANE_WIDTH) -> FloatArray:
    """Lane offset (m, positive right) made continuous: a jump of more than half a lane
    between steps is a crossing into the next lane, undone by ``lane_width``."""
    offset = np.asarray(lateral_offset, dtype=float).ravel()
    if offset.size == 0:
        return offset
    jumps = np.diff(offset, prepend=offset[0])
    crossings = np.where(jumps < -0.5 * lane_width, 1, np.where(jumps > 0.5 * lane_width, -1, 0))
    return offset + lane_width * np.cumsum(crossings)


def centring_tracking_errors(
    lateral_offset: ArrayLike,
    reference: ArrayLike | None = None,
    lane_change_active: ArrayLike | None = None,
) -> tuple[float, float]:
    """``(centring_error_rms, tracking_error_rms)``, m.

    Step ``k``'s position (after the step) is compared with the reference the policy aims
    at when it decides step ``k + 1`` (the reference for the same instant). Without a
    reference (a policy that only keeps its lane) the centring error is the RMS lane
    offset and the tracking error NaN.
    """
    offset = np.asarray(lateral_offset, dtype=float).ravel()
    if reference is None or lane_change_active is None:
        return _rms(offset), math.nan
    position = lateral_position(offset)
    ref = np.asarray(reference, dtype=float).ravel()
    active = np.asarray(lane_change_active, dtype=float).ravel() > 0.5
    if ref.shape != offset.shape or active.shape != offset.shape:
        raise ValueError("lateral_offset, reference and lane_change_active need one value a step")
    error = position[:-1] - ref[1:]
    changing = active[1:]
    return _rms(error[~changing]), _rms(error[changing])


def lane_change_overshoot(
    lateral_offset: ArrayLike,
    reference: ArrayLike,
    lane_change_active: ArrayLike,
    dt: float,
    window: float = OVERSHOOT_WINDOW,
) -> float:
    """Largest swing past the target lane centre after a lane change, m (0: none; NaN: no
    lane change finished in the episode)."""
    position = lateral_position(lateral_offset)
    ref = np.asarray(reference, dtype=float).ravel()
    active = np.asarray(lane_change_active, dtype=float).ravel() > 0.5
    steps = max(round(window / dt), 1)
    worst = math.nan
    k = 1
    while k < active.size:
        if active[k] and not active[k - 1]:
            start = ref[k - 1]
            end = k
            while end < active.size and active[end]:
                end += 1
            if end >= active.size:
                break
            target = ref[end]
            direction = math.copysign(1.0, target - start) if target != start else 0.0
            window_positions = position[end - 1 : end - 1 + steps]  # aligned with ref[end:]
            past = direction * (window_positions - target)
            swing = float(max(np.nanmax(past), 0.0)) if past.size else 0.0
            worst = swing if math.isnan(worst) else max(worst, swing)
            k = end
        k += 1
    return worst


def lateral_acceleration(speed: ArrayLike, steering: ArrayLike) -> FloatArray:
    """Per step ``v^2 sin(beta) / (L / 2)`` (m/s^2), ``beta = atan(tan(delta) / 2)``."""
    v = np.asarray(speed, dtype=float).ravel()
    delta = np.asarray(steering, dtype=float).ravel()
    beta = np.arctan(0.5 * np.tan(delta))
    return v * v * np.sin(beta) / (0.5 * VEHICLE_LENGTH)


def comfort(speed: ArrayLike, steering: ArrayLike, dt: float) -> tuple[float, float]:
    """``(lateral_acceleration_rms m/s^2, lateral_jerk_rms m/s^3)``."""
    a = lateral_acceleration(speed, steering)
    jerk = np.diff(a) / dt if a.size > 1 else np.zeros(0)
    return _rms(a), _rms(jerk)


def time_gap_error_rms(
    gap: ArrayLike,
    speed: ArrayLike,
    time_gap: float,
    standstill_gap: float = 0.0,
    skip_steps: int = 0,
) -> float:
    """RMS of ``(gap - standstill_gap - time_gap v) / v`` (s) while following.

    Following: a lead in the lane (finite gap), speed above 1 m/s and a gap below twice the
    desired ``standstill_gap + time_gap v``; the first ``skip_steps`` (the spawn transient)
    are left out. NaN when the car never follows.
    """
    g = np.asarray(gap, dtype=float).ravel()[int(skip_steps) :]
    v = np.asarray(speed, dtype=float).ravel()[int(skip_steps) :]
    desired = standstill_gap + time_gap * v
    following = np.isfinite(g) & np.isfinite(v) & (v > 1.0) & (g < 2.0 * desired)
    return _rms((g[following] - desired[following]) / v[following])


def longest_offroad(on_road: ArrayLike, dt: float) -> float:
    """The longest run of steps off the road, s."""
    off = ~(np.asarray(on_road, dtype=float).ravel() > 0.5)
    longest = run = 0
    for flag in off:
        run = run + 1 if flag else 0
        longest = max(longest, run)
    return float(longest * dt)
