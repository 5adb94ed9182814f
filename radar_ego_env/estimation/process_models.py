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
    "propagation",
]

PROCESS_MODELS = ("random_walk", "constant_acceleration", "piecewise_constant")
#: s: a time this close to a motion change is at that change
MOTION_CHANGE_TOLERANCE_S = 1e-9
#: Process noise per vehicle and model, (yaw_rate, vx, vy) components per sqrt(s): random
#: walk and piecewise constant in (rad/s, m/s, m/s)/sqrt(s); constant acceleration (white
#: jerk) in (rad/s^2, m/s^2, m/s^2)/sqrt(s). ``TrackerSettings.filter_process`` picks the
#: model: piecewise constant where the source says when the motion changes (the env: its
#: sub-steps), else constant acceleration (recordings).
#:
#: ``"car"`` (the filter's default, and ``radar-ego replay``'s): tuned on a simulated drive
#: weaving +-0.15 rad/s at 7-15 m/s (radar_ego_env.datasets.sample); its piecewise-constant
#: entry is its random walk's (a real car has no sub-steps).
#:
#: ``"highway-env"`` (the env's). highway-env's kinematic car moves with constant speed,
#: steering and so yaw rate within each simulation sub-step of ``T`` s (explicit Euler) and
#: changes them at once at the next sub-step, where its controllers recompute the command:
#: piecewise-constant motion, a jump of variance ``sigma_J**2`` at each change and none in
#: between (``"piecewise_constant"``, with the sub-steps' times); the random walk spreads
#: the same variance over the sub-step, ``q = sigma_J**2 / T``, and both models take that
#: ``q`` (the piecewise-constant one adds ``q**2 T = sigma_J**2`` at each change). With the
#: jumps ``J`` bounded as below and spread uniformly over ``[-J, J]`` (the maximum-entropy
#: law given only the bound), ``sigma_J**2 = J**2 / 3``, at highway-fast's ``T = 0.2`` s:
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
#: Constant acceleration: white jerk of (5 rad/s^2, 5 m/s^2, 2 m/s^2) per sqrt(s), tuned on
#: highway-env's ego (``benchmarks/async_radars.py``). Measured
#: (``benchmarks/async_lane_changes.py``, default radars, 3 DOF, random meta-actions on
#: highway-fast; a straight road, 2 DOF, ``tests/wrappers/test_async_radars.py``'s
#: setting), piecewise constant / random walk / constant acceleration: yaw-rate RMSE
#: 0.13 / 0.12 / 0.39 rad/s, vx 0.14 / 0.19 / 0.52 m/s, NEES per DOF at 99 % 6.1 / 3.9 /
#: 47; on the straight road 0.025-0.030 / 0.054-0.057 / 0.028-0.032 rad/s. The
#: piecewise-constant model follows the changes as the random walk does and, averaging
#: every cycle of a sub-step, keeps the lane as precisely as constant acceleration
#: (docs/environments.md, "Unsynchronised radars").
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
    """``(B, 3)`` how many jumps the yaw rate, vx and vy of a piecewise-constant motion
    make from each ``previous`` to each ``times`` (s, ``times >= previous``), the changes
    at ``phase + k T`` (``T``: ``period_s``): one per change in between; a time at a
    change (within :data:`MOTION_CHANGE_TOLERANCE_S`) has the yaw rate and vy of the
    segment that ends there and the vx of the one that starts.

    That is highway-env's explicit Euler step: a vehicle moves a sub-step with the speed
    and steering of its start, then updates its speed (``speed += a dt``); its steering is
    recomputed at the next sub-step's start. Its state at a sub-step's end (the truth of a
    cycle there) therefore has the next segment's speed and the last one's steering (its
    yaw rate, ``speed sin(beta) / (L / 2)``, off by the speed's change, under 7 % at
    highway-fast's largest vx jump).
    """
    tol = MOTION_CHANGE_TOLERANCE_S / period_s
    u1 = (np.asarray(previous, dtype=float) - phase_s) / period_s
    u2 = (np.asarray(times, dtype=float) - phase_s) / period_s
    steering = np.ceil(u2 - tol) - np.ceil(u1 - tol)  # segments (k - 1, k]
    speed = np.floor(u2 + tol) - np.floor(u1 + tol)  # segments [k, k + 1)
    jumps = np.empty((*steering.shape, 3))  # (steering, speed, steering) in the last axis
    jumps[..., 0] = jumps[..., 2] = steering
    jumps[..., 1] = speed
    return jumps


def propagation(
    times: ArrayLike,
    start: float | None,
    changes: tuple[float, float] | None,
    variance_rate: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """How the filter propagates to each of ``times`` (``(B,)`` s, non-decreasing) from the
    time before it (``start``, the filter's time, for the first; ``None``: the first is not
    propagated): ``dt`` ``(B,)`` s of the continuous process and ``jumps`` ``(B, d)`` the
    variance added to the motion's diagonal at once.

    Continuous models (``changes`` ``None``): ``dt`` the time elapsed, no jumps.
    ``"piecewise_constant"`` (``changes = (period_s, phase_s)``): ``dt = 0`` and for each
    jump (:func:`motion_jumps`) the random walk's noise over a period, ``variance_rate *
    period`` (``q**2 T = sigma_J**2``, ``variance_rate``: ``(d,)`` ``q**2``), so nothing
    is added within a segment, where every cycle sees the same motion.
    """
    times = np.asarray(times, dtype=float).reshape(-1)
    rate = np.asarray(variance_rate, dtype=float)
    previous = np.empty_like(times)
    if times.size:
        previous[0] = times[0] if start is None else start
        previous[1:] = times[:-1]
    if changes is None:
        return times - previous, np.zeros((times.size, rate.size))
    period, phase = changes
    counts = motion_jumps(previous, times, period, phase)[:, : rate.size]
    return np.zeros(times.size), counts * (rate * period)
