"""How :class:`~radar_ego_env.wrappers.EgoMotionObservation` estimates unsynchronised cycles.

Two ways (``ego_motion={"async_estimator": ...}``):

* ``"filter"`` (default): :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter`,
  one radar's cycle at a time, the motion propagated to each cycle's time;
* ``"groups"``: each cycle with the other radars' latest ones
  (:class:`~radar_ego_env.estimation.grouping.LatestCycleGroups`) through the multi-radar
  estimator, then the innovation gate.

This module holds the filter's side (the groups' side is the wrapper's batch path).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.async_filter import (
    PROCESS_NOISE,
    AsyncEgoMotionFilter,
    virtual_mounts,
)
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.wrappers.settings import EgoMotionSettings

__all__ = ["FilterStep", "build_filter", "run_filter"]


class FilterStep(NamedTuple):
    """The filter's output for the cycles of one env step (``C`` cycles).

    Attributes:
        estimate, covariance: ``(C, 3)``, ``(C, 3, 3)``; NaN where not valid.
        valid: ``(C,)``.
        held_states, held_covariances: ``(C, 3)``, ``(C, 3, 3)``: the filter's state at
            every cycle (the prediction where not valid).
        hold_cycles: ``(C,)`` invalid cycles in a row (0 where valid).
        stationary: ``C`` masks; reason, n_inliers: ``C`` each.
        dt: ``(C,)`` s since the previous cycle (0 at reset).
    """

    estimate: NDArray[np.float64]
    covariance: NDArray[np.float64]
    valid: NDArray[np.bool_]
    held_states: NDArray[np.float64]
    held_covariances: NDArray[np.float64]
    hold_cycles: NDArray[np.int64]
    stationary: tuple[NDArray[np.bool_], ...]
    reason: tuple[str, ...]
    n_inliers: NDArray[np.int64]
    dt: NDArray[np.float64]


def fit_estimator(settings: EstimatorSettings, mounts: NDArray, rng: np.random.Generator) -> Any:
    """The per-radar velocity fit with the estimator's (resolved) settings."""
    return settings.replace(dof=2).build(virtual_mounts(mounts), seed=rng)


def build_filter(
    ego_motion: EgoMotionSettings,
    settings: EstimatorSettings,
    mounts: NDArray,
    rng: np.random.Generator,
) -> AsyncEgoMotionFilter:
    """The filter for these settings; the fit shares the estimator's RANSAC generator."""
    return AsyncEgoMotionFilter(
        mounts,
        dof=settings.dof,
        process_model=ego_motion.filter_process,
        process_noise=(
            PROCESS_NOISE["highway-env"][ego_motion.filter_process]
            if ego_motion.filter_noise is None
            else ego_motion.filter_noise
        ),
        gate=ego_motion.filter_gate,
        initial_std=ego_motion.initial_std,
        fit=fit_estimator(settings, mounts, rng),
    )


def run_filter(
    filt: AsyncEgoMotionFilter, radar: Any, moving: bool, hold_cycles: int, last_time: float
) -> FilterStep:
    """Push the step's cycles (``info["radar"]``) through the filter.

    ``moving`` is False at reset (no time has passed); ``hold_cycles`` and ``last_time``
    (s) carry over from the previous step."""
    cycles = radar["cycles"]
    times = np.asarray(radar["cycle_times"], dtype=float)
    result = filt.push_batch(
        times,
        [c.sensor for c in cycles],
        [c.azimuth for c in cycles],
        [c.radial_velocity for c in cycles],
        scanned=radar["cycle_sensors"],
    )
    valid = result.valid
    holds = np.empty(len(times), dtype=np.int64)
    for b, ok in enumerate(valid):
        hold_cycles = 0 if ok else hold_cycles + 1
        holds[b] = hold_cycles
    dt = np.diff(times, prepend=last_time) if moving else np.zeros(len(times))
    return FilterStep(
        estimate=np.where(valid[:, None], result.state, np.nan),
        covariance=np.where(valid[:, None, None], result.covariance, np.nan),
        valid=valid,
        held_states=result.state,
        held_covariances=result.covariance,
        hold_cycles=holds,
        stationary=result.stationary,
        reason=result.reason,
        n_inliers=result.n_inliers,
        dt=np.maximum(dt, 0.0),
    )
