"""The asynchronous filter's process models and their noise, per kind of vehicle.

:class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter` propagates the motion
state ``(yaw_rate, vx, vy)`` between one-radar cycles with one of :data:`PROCESS_MODELS`;
:data:`PROCESS_NOISE` gives the noise for a real car (``"car"``) and for highway-env's
kinematic car (``"highway-env"``).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "MOTION_CHANGE_TOLERANCE_S",
    "PROCESS_MODELS",
    "PROCESS_NOISE",
    "check_process",
    "motion_jumps",
    "propagation_intervals",
]

PROCESS_MODELS = ("random_walk", "constant_acceleration", "piecewise_constant")
#: s: a time this close to a motion change is at that change
MOTION_CHANGE_TOLERANCE_S = 1e-9
#: Process noise per vehicle and model, (yaw_rate, vx, vy) components per sqrt(s): random
#: walk in (rad/s, m/s, m/s)/sqrt(s); constant acceleration (white jerk) in (rad/s^2, m/s^2,
#: m/s^2)/sqrt(s). Both profiles default to constant acceleration (``TrackerSettings.
#: filter_process``).
#:
#: ``"car"`` (the filter's default, and ``radar-ego replay``'s): tuned on a simulated drive
#: weaving +-0.15 rad/s at 7-15 m/s (radar_ego_env.datasets.sample).
#:
#: ``"highway-env"`` (the env's). Random walk: highway-env's kinematic car moves with
#: constant speed, steering and so yaw rate within each simulation sub-step of ``T`` s
#: (explicit Euler) and changes them at once at the next sub-step, where its controllers
#: recompute the command: a random walk whose variance per sub-step is that of the jumps,
#: ``q = sigma_J**2 / T``. With the jumps ``J`` bounded as below and spread uniformly over
#: ``[-J, J]`` (the maximum-entropy law given only the bound), ``sigma_J**2 = J**2 / 3``,
#: at highway-fast's ``T = 0.2`` s:
#:
#: * yaw rate: the rear-axle yaw rate is ``v tan(delta) / L`` (wheelbase ``L = 5`` m), and
#:   ``ControlledVehicle.steering_control`` commands ``KP_HEADING * (heading_ref -
#:   heading)``; a lane change moves the lateral error by a lane width ``w = 4`` m, so
#:   ``heading_ref`` jumps by ``arcsin(KP_LATERAL w / v)`` and the yaw rate by
#:   ``J = KP_HEADING arcsin(KP_LATERAL w / v) = 5 arcsin(6.67 / 25) = 1.35`` rad/s at the
#:   speed highway-env gives its ego, 25 m/s, the middle of its target speeds 20-30 m/s
#:   (1.70 at 20 m/s; all within ``v tan(pi/3) / L``, the steering limit); with
#:   ``KP_HEADING T = 1`` the heading loop is dead-beat, so jumps of that size recur at
#:   every sub-step of the change: ``sqrt(1.35**2 / (3 * 0.2)) = 1.74`` rad/s/sqrt(s);
#: * vx: ``speed_control`` accelerates by ``KP_A (v_target - v)``; a speed decision moves
#:   ``v_target`` by 5 m/s, so ``J = T * 5 / TAU_ACC = 0.2 * 5 / 0.6 = 1.67`` m/s:
#:   ``sqrt(1.67**2 / 0.6) = 2.15`` m/s/sqrt(s);
#: * vy: zero at the rear axle of the kinematic car; 0.5 m/s/sqrt(s) leaves room for the
#:   side slip the radar can inject.
#:
#: Faster changes (a crash: highway-env decelerates a crashed car by its own speed per
#: second) are caught by the filter's fading and re-acquisition, not by the process model.
#: Constant acceleration (the default): white jerk of (5 rad/s^2, 5 m/s^2, 2 m/s^2) per
#: sqrt(s), tuned on highway-env's ego (``benchmarks/async_radars.py``). The random walk
#: follows lane changes with a consistent covariance (``benchmarks/async_lane_changes.py``,
#: random meta-actions on highway-fast: yaw-rate RMSE 0.12 against 0.39 rad/s, NEES per
#: DOF at 99 % 3.9 against 47), the constant-acceleration model is twice as precise while
#: the car keeps its lane (0.03 against 0.055 rad/s on a straight road, 2 DOF): one model
#: cannot be both (docs/environments.md, "Unsynchronised radars").
PROCESS_NOISE = {
    "car": {
        "random_walk": (0.1, 0.3, 0.1),
        "constant_acceleration": (0.5, 1.0, 0.3),
        "piecewise_constant": (0.1, 0.3, 0.1),
    },
    "highway-env": {
        "random_walk": (1.74, 2.15, 0.5),
        "constant_acceleration": (5.0, 5.0, 2.0),
        "piecewise_constant": (1.74, 2.15, 0.5),
    },
}


def check_process(
    process_model: str,
    process_noise: ArrayLike | None,
    period_s: float | None = None,
    phase_s: float = 0.0,
) -> tuple[NDArray[np.float64], tuple[float, float] | None]:
    """The ``(3,)`` process noise (``None``: the ``"car"`` profile's) and the ``(period_s,
    phase_s)`` of a ``"piecewise_constant"`` process (``None`` for the continuous ones).

    Raises:
        ValueError: an unknown model, noise not 3 finite values >= 0,
            ``"piecewise_constant"`` without a finite period > 0, a non-finite phase, or a
            period given to a continuous model.
    """
    if process_model not in PROCESS_MODELS:
        raise ValueError(f"unknown process_model {process_model!r}; choose one of {PROCESS_MODELS}")
    given = process_noise
    noise = np.asarray(PROCESS_NOISE["car"][process_model] if given is None else given, float)
    if noise.shape != (3,) or not np.all(np.isfinite(noise)) or np.any(noise < 0):
        raise ValueError(f"process_noise must be 3 finite values >= 0, got {process_noise!r}")
    return noise, _motion_changes(process_model, period_s, phase_s)


def _motion_changes(
    process_model: str, period_s: float | None, phase_s: float
) -> tuple[float, float] | None:
    if process_model != "piecewise_constant":
        if period_s is not None:
            raise ValueError(
                "motion_change_period_s belongs to the 'piecewise_constant' process model, "
                f"not {process_model!r}"
            )
        return None
    if period_s is None:
        raise ValueError(
            "the 'piecewise_constant' process model needs motion_change_period_s: the "
            "interval (s) at which the motion may change (a simulation's sub-step; a "
            "recorded car changes continuously: use 'constant_acceleration')"
        )
    period, phase = float(period_s), float(phase_s)
    if not (math.isfinite(period) and period > 0.0) or not math.isfinite(phase):
        raise ValueError(
            f"motion_change_period_s must be finite and > 0 and motion_change_phase_s finite, "
            f"got {period_s!r}, {phase_s!r}"
        )
    return period, phase


def motion_jumps(
    previous: ArrayLike, times: ArrayLike, period_s: float, phase_s: float
) -> NDArray[np.float64]:
    """How many jumps a piecewise-constant motion makes from each ``previous`` to each
    ``times`` (s, ``times >= previous``), the changes at ``phase + k T`` (``T``:
    ``period_s``): one per change strictly between the two, and one for each of the two
    that is at a change (within :data:`MOTION_CHANGE_TOLERANCE_S`) unless they coincide.

    At a change the motion is that of neither segment: highway-env's state at a
    sub-step's end (the truth of a cycle there) has the next segment's speed, already
    updated, and the last segment's steering, which the next sub-step recomputes; it
    differs from each side by at most one jump.
    """
    tol = MOTION_CHANGE_TOLERANCE_S / period_s
    u1 = (np.asarray(previous, dtype=float) - phase_s) / period_s
    u2 = (np.asarray(times, dtype=float) - phase_s) / period_s
    between = np.maximum(np.ceil(u2 - tol) - np.floor(u1 + tol) - 1.0, 0.0)
    apart = u2 - u1 > tol
    at_change = (np.abs(u1 - np.round(u1)) <= tol).astype(float)
    at_change += np.abs(u2 - np.round(u2)) <= tol
    return np.where(apart, between + at_change, 0.0)


def propagation_intervals(
    times: ArrayLike, start: float | None, changes: tuple[float, float] | None
) -> NDArray[np.float64]:
    """``(B,)`` s by which the process model propagates to each of ``times`` (``(B,)`` s,
    non-decreasing) from the time before it (``start``, the filter's time, for the first;
    ``None``: the first is not propagated).

    Continuous models (``changes`` ``None``): the time elapsed. ``"piecewise_constant"``
    (``changes = (period_s, phase_s)``): the period times the number of jumps in between
    (:func:`motion_jumps`), so the random walk's noise ``q**2 * period`` (the jump
    variance ``sigma_J**2``) is added once per jump and nothing within a segment, where
    every cycle sees the same motion.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    previous = np.empty_like(times)
    if times.size:
        previous[0] = times[0] if start is None else start
        previous[1:] = times[:-1]
    if changes is None:
        return times - previous
    period, phase = changes
    return period * motion_jumps(previous, times, period, phase)
