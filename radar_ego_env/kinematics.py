"""Planar rigid-body kinematics of a vehicle: motion states to poses, pure NumPy.

One module for every integrator of the package (the wrappers' odometry, the evaluation's
drift, the paper study's end poses) so that they cannot disagree.

Conventions (ISO 8855):

* a *motion state* is ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` of the vehicle's
  reference point, the middle of the rear axle, in the vehicle frame (x forward, y left);
* a *pose* is ``(x [m], y [m], yaw [rad])`` in the ISO world frame (y left of the
  initial x axis, yaw counter-clockwise). Every function here works in this frame only;
  converting to a simulator's frame (highway-env's world has y down) is the adapter's job
  (:mod:`radar_ego_env.highway`).

Example:
    >>> import numpy as np
    >>> from radar_ego_env.kinematics import integrate_poses_iso
    >>> quarter_turn = np.tile([np.pi / 2, np.pi / 2, 0.0], (4, 1))  # R = 1 m, 1 s in all
    >>> integrate_poses_iso(quarter_turn, dt=0.25)[-1].round(12).tolist()
    [1.0, 1.0, 1.570796326795]
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "BODY_FEATURES",
    "STATE_NAMES",
    "HeldEstimates",
    "body_centre_speed",
    "body_motion_features",
    "euler_step_iso",
    "hold_last_valid",
    "integrate_end_pose_iso",
    "integrate_poses_iso",
    "point_velocity",
    "substep_motion",
    "wrap_angle",
]

FloatArray = NDArray[np.float64]

STATE_NAMES: tuple[str, str, str] = ("yaw_rate", "vx", "vy")
"""Names of the motion-state components, in order (rad/s, m/s, m/s)."""

BODY_FEATURES: tuple[str, ...] = ("yaw_rate", "vx_body", "vy_body", "slip_angle")
"""Body-frame motion features, ISO 8855 at the body centre (rad/s, m/s, m/s, rad)."""


def wrap_angle(angle: ArrayLike) -> Any:
    """Angle(s) wrapped to ``[-pi, pi)`` (rad): the one angle wrap of the package (a
    floored modulo, the same value for a Python float and a NumPy array)."""
    if isinstance(angle, float):  # plain floats: the same IEEE operations without NumPy
        return (angle + math.pi) % (2.0 * math.pi) - math.pi
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def _as_states(states: ArrayLike, name: str = "states") -> FloatArray:
    arr = np.asarray(states, dtype=float)
    if arr.ndim < 1 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3) as (yaw_rate, vx, vy); got {arr.shape}")
    return arr


# --------------------------------------------------------------------------- rigid body


def point_velocity(state: ArrayLike, point: ArrayLike) -> FloatArray:
    """Velocity (m/s, vehicle frame) of a point fixed to the vehicle.

    Rigid body: ``v_p = v + omega x r`` with ``r = (px, py)`` from the rear axle, i.e.
    ``(vx - yaw_rate * py, vy + yaw_rate * px)``.

    Args:
        state: ``(..., 3)`` motion state(s) of the rear axle.
        point: ``(..., 2)`` point(s) ``(px, py)`` in the vehicle frame, m.

    Returns:
        ``(..., 2)`` velocity of the point(s) in the vehicle frame.
    """
    s = _as_states(state, "state")
    p = np.asarray(point, dtype=float)
    omega = s[..., 0]
    return np.stack([s[..., 1] - omega * p[..., 1], s[..., 2] + omega * p[..., 0]], axis=-1)


def body_centre_speed(state: ArrayLike, rear_to_centre: float) -> float:
    """Signed speed (m/s) of the body centre ``rear_to_centre`` m ahead of the rear axle.

    The centre moves with ``(vx, vy + yaw_rate * rear_to_centre)`` (rigid body); the
    result is the magnitude of that velocity, negative when reversing (``vx < 0``): what
    highway-env's kinematic ``Vehicle.speed`` holds.
    """
    omega, vx, vy = (float(v) for v in np.asarray(state, dtype=float).reshape(3))
    return math.copysign(math.hypot(vx, vy + omega * rear_to_centre), vx)


def substep_motion(previous: ArrayLike, current: ArrayLike, rear_to_centre: float) -> FloatArray:
    """The motion state that moved an explicit-Euler vehicle during the sub-step just seen.

    A simulator that integrates with explicit Euler (highway-env) moves a vehicle with
    the steering it holds during the sub-step (seen by the scan at its end, ``current``)
    and the speed at the start of it (seen by the previous scan). For fixed steering the
    whole rigid-body motion scales with the speed, so ``current`` is rescaled to the
    body-centre speed of ``previous``; a standing ``current`` returns ``previous``.
    """
    speed_now = body_centre_speed(current, rear_to_centre)
    if abs(speed_now) < 1e-9:
        return np.asarray(previous, dtype=float)
    return np.asarray(current, dtype=float) * (
        body_centre_speed(previous, rear_to_centre) / speed_now
    )


# --------------------------------------------------------------------------- integration


def euler_step_iso(
    pose: ArrayLike, state: ArrayLike, dt: float, point_ahead: float = 0.0
) -> FloatArray:
    """One explicit-Euler step of the pose of a point ``point_ahead`` m ahead of the rear axle.

    The point moves with its rigid-body velocity ``(vx, vy + yaw_rate * point_ahead)``
    rotated into the ISO world at the pose's yaw at the start of the step; the yaw changes
    by ``yaw_rate * dt``. This is how highway-env integrates its vehicles (its body centre
    is ``LENGTH / 2`` ahead of the rear axle), so a pose tracked with it follows the
    simulator's own; :func:`integrate_poses_iso` is the exact integrator.

    Args:
        pose: ``(x, y, yaw)`` of the point, ISO world (m, m, rad).
        state: motion state ``(yaw_rate, vx, vy)`` of the rear axle.
        dt: step, s.
        point_ahead: distance (m) of the tracked point ahead of the rear axle on the x axis.

    Returns:
        The pose after ``dt``.
    """
    x, y, yaw = (float(v) for v in np.asarray(pose, dtype=float).reshape(3))
    omega, vx, vy = (float(v) for v in np.asarray(state, dtype=float).reshape(3))
    vy += omega * point_ahead
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([x + (vx * c - vy * s) * dt, y + (vx * s + vy * c) * dt, yaw + omega * dt])


def integrate_poses_iso(
    states: ArrayLike, dt: ArrayLike, initial_pose: ArrayLike = (0.0, 0.0, 0.0)
) -> FloatArray:
    """Integrate motion states held constant per cycle into rear-axle poses, exactly.

    Each cycle's ``(yaw_rate, vx, vy)`` is held for its ``dt``: the rear axle moves on an
    exact circular arc (a straight line when ``yaw_rate * dt`` vanishes; the sinc forms
    used need no special case).

    Args:
        states: ``(..., N, 3)`` motion per cycle (rad/s, m/s, m/s), vehicle frame.
        dt: durations of the cycles, s, broadcastable to ``(..., N)`` (finite, >= 0).
        initial_pose: ``(3,)`` or ``(..., 3)`` start pose, ISO world.

    Returns:
        ``(..., N + 1, 3)`` poses, the first being ``initial_pose``.

    Raises:
        ValueError: wrong shapes, negative or non-finite ``dt``.
    """
    s = _as_states(states)
    if s.ndim < 2:
        raise ValueError(f"states must have shape (..., N, 3); got {s.shape}")
    step = np.broadcast_to(np.asarray(dt, dtype=float), s.shape[:-1])
    if not np.all(np.isfinite(step)) or np.any(step < 0):
        raise ValueError("dt must be finite and non-negative")
    pose0 = np.asarray(initial_pose, dtype=float)
    if pose0.shape[-1:] != (3,):
        raise ValueError(f"initial_pose must be (x, y, yaw); got shape {pose0.shape}")
    pose0 = np.broadcast_to(pose0, (*s.shape[:-2], 3))
    omega, vx, vy = s[..., 0], s[..., 1], s[..., 2]
    dpsi = omega * step
    # Displacement in the frame at the start of the cycle: the integral of R(omega t) v dt.
    sin_term = np.sinc(dpsi / np.pi)  # sin(d) / d
    cos_term = 0.5 * dpsi * np.sinc(dpsi / (2.0 * np.pi)) ** 2  # (1 - cos d) / d
    local_x = (vx * sin_term - vy * cos_term) * step
    local_y = (vx * cos_term + vy * sin_term) * step
    yaw_end = pose0[..., 2:3] + np.cumsum(dpsi, axis=-1)
    yaw_start = yaw_end - dpsi
    c, sn = np.cos(yaw_start), np.sin(yaw_start)
    poses = np.empty((*s.shape[:-2], s.shape[-2] + 1, 3))
    poses[..., 0, :] = pose0
    poses[..., 1:, 0] = pose0[..., 0:1] + np.cumsum(c * local_x - sn * local_y, axis=-1)
    poses[..., 1:, 1] = pose0[..., 1:2] + np.cumsum(sn * local_x + c * local_y, axis=-1)
    poses[..., 1:, 2] = yaw_end
    return poses


def integrate_end_pose_iso(states: ArrayLike, dt: ArrayLike) -> FloatArray:
    """End pose ``(..., 3)`` of :func:`integrate_poses_iso` started at the origin.

    Args:
        states: ``(..., N, 3)`` motion per cycle.
        dt: cycle durations, s, broadcastable to ``(..., N)``.
    """
    return integrate_poses_iso(states, dt)[..., -1, :]


# --------------------------------------------------------------------------- holding


class HeldEstimates(NamedTuple):
    """Estimates after the hold-last-valid rule (see :func:`hold_last_valid`).

    Attributes:
        states: ``(N, 3)`` held motion states.
        covariances: ``(N, 3, 3)`` held covariances (``None`` if none were given).
        hold_cycles: ``(N,)`` cycles since the last valid one (0 on a valid cycle).
    """

    states: FloatArray
    covariances: FloatArray | None
    hold_cycles: NDArray[np.int64]


def hold_last_valid(
    estimates: ArrayLike,
    valid: ArrayLike,
    covariances: ArrayLike | None = None,
    *,
    initial_state: ArrayLike = (0.0, 0.0, 0.0),
    initial_covariance: ArrayLike | None = None,
    initial_hold_cycles: int = 0,
    variance_rate: ArrayLike = (0.0, 0.0, 0.0),
    dt: float | ArrayLike = 0.0,
) -> HeldEstimates:
    """Replace invalid (or non-finite) cycles by the last valid estimate.

    Before the first valid cycle the ``initial_*`` values are held (the state defaults to
    zero). While held, the covariance grows by ``diag(variance_rate) * dt`` per cycle
    (``variance_rate`` in (rad/s)^2/s, (m/s)^2/s, (m/s)^2/s). The initial values let a
    caller carry the hold across calls (one env step after another).

    Args:
        estimates: ``(N, 3)`` estimated motion states.
        valid: ``(N,)`` estimator success flags.
        covariances: ``(N, 3, 3)`` reported covariances, or ``None``.
        initial_state: state held before the first valid cycle.
        initial_covariance: covariance held before the first valid cycle (default zero).
        initial_hold_cycles: hold count carried in.
        variance_rate: growth of the held covariance's diagonal per second.
        dt: duration of one cycle, s, or ``(N,)`` durations of each (irregular cycles,
            e.g. unsynchronised radars).

    Returns:
        :class:`HeldEstimates`.
    """
    est = _as_states(estimates, "estimates").reshape(-1, 3)
    ok = np.asarray(valid, dtype=bool).reshape(-1) & np.all(np.isfinite(est), axis=1)
    n = est.shape[0]
    hold = np.zeros(n, dtype=np.int64)
    index = np.where(ok, np.arange(n), -1)
    last = np.maximum.accumulate(index) if n else index
    if covariances is None:
        states = np.where((last >= 0)[:, None], est[np.clip(last, 0, None)], 0.0)
        states[last < 0] = np.asarray(initial_state, dtype=float)
        positions = np.arange(n)
        hold = np.where(last >= 0, positions - last, positions + 1 + int(initial_hold_cycles))
        return HeldEstimates(states, None, hold.astype(np.int64))
    cov = np.asarray(covariances, dtype=float).reshape(-1, 3, 3)
    ok &= np.all(np.isfinite(cov), axis=(1, 2))
    rate = np.asarray(variance_rate, dtype=float)
    steps = np.asarray(dt, dtype=float)
    growth = np.diag(rate * float(dt)) if steps.ndim == 0 else None
    state = np.asarray(initial_state, dtype=float).copy()
    covariance = (
        np.zeros((3, 3))
        if initial_covariance is None
        else np.asarray(initial_covariance, dtype=float).copy()
    )
    cycles = int(initial_hold_cycles)
    states = np.empty((n, 3))
    held_cov = np.empty((n, 3, 3))
    for b in range(n):
        if ok[b]:
            state, covariance, cycles = est[b].copy(), cov[b].copy(), 0
        else:
            covariance = covariance + (np.diag(rate * steps[b]) if growth is None else growth)
            cycles += 1
        states[b], held_cov[b], hold[b] = state, covariance, cycles
    return HeldEstimates(states, held_cov, hold)


def body_motion_features(state: ArrayLike, rear_to_centre: float) -> dict[str, float]:
    """Body-centre features :data:`BODY_FEATURES` from a rear-axle motion state (ISO).

    Rigid body: the centre, ``rear_to_centre`` m ahead of the rear axle, moves with
    ``(vx, vy + yaw_rate * rear_to_centre)`` in the vehicle frame (x forward, y left);
    ``slip_angle = atan2(vy_body, vx_body)`` is the direction of that velocity relative to
    the heading (rad, positive to the left; 0 at standstill). Used for the truth and the
    estimate alike.

    Example:
        >>> f = body_motion_features([0.1, 10.0, -0.25], 2.5)
        >>> f["vy_body"], f["slip_angle"]
        (0.0, 0.0)
    """
    omega, vx, vy = (float(v) for v in _as_states(state).ravel()[:3])
    vy_body = vy + omega * float(rear_to_centre)
    slip = math.atan2(vy_body, vx) if (vx != 0.0 or vy_body != 0.0) else 0.0
    return {"yaw_rate": omega, "vx_body": vx, "vy_body": vy_body, "slip_angle": slip}
