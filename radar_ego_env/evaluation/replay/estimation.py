"""The two estimation paths of ``radar-ego replay`` over a recording's cycles.

Both return ``(state (G, 3), covariance (G, 3, 3), valid (G,), n_detections (G,),
n_inliers (G,), stationary masks)``, NaN state and covariance where not valid.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from radar_ego_env.datasets import CycleGroup
from radar_ego_env.estimation import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter

__all__ = ["CHUNK", "estimate_filter", "estimate_groups"]

CHUNK = 256  # cycles estimated at once (progress granularity)


def estimate_groups(
    estimator: EgoMotionEstimator, groups: list[CycleGroup], progress: Any | None
) -> tuple[Any, ...]:
    """The multi-radar estimator over sliding groups, ``CHUNK`` at a time."""
    states, covs, valid, n_det, n_in, stationary = [], [], [], [], [], []
    for start in range(0, len(groups), CHUNK):
        chunk = groups[start : start + CHUNK]
        b = estimator.estimate_batch(*stack_cycles(chunk))
        states.append(b.state)
        covs.append(b.covariance)
        valid.append(b.valid)
        n_det.append(b.n_detections)
        n_in.append(b.n_inliers)
        stationary.extend(b.stationary[i, : len(g)] for i, g in enumerate(chunk))
        if progress is not None:
            progress.update(len(chunk))
    return (
        np.concatenate(states),
        np.concatenate(covs),
        np.concatenate(valid),
        np.concatenate(n_det),
        np.concatenate(n_in),
        stationary,
    )


def estimate_filter(
    filt: AsyncEgoMotionFilter, cycles: list[Any], progress: Any | None
) -> tuple[Any, ...]:
    """The asynchronous filter over the recording's cycles, in time order."""
    states, covs, valid, n_in, stationary = [], [], [], [], []
    for start in range(0, len(cycles), CHUNK):
        chunk = cycles[start : start + CHUNK]
        r = filt.push_batch(
            [c.time for c in chunk],
            [np.asarray(c.sensor, dtype=np.int64) for c in chunk],
            [c.azimuth for c in chunk],
            [c.radial_velocity for c in chunk],
        )
        states.append(np.where(r.valid[:, None], r.state, np.nan))
        covs.append(np.where(r.valid[:, None, None], r.covariance, np.nan))
        valid.append(r.valid)
        n_in.append(r.n_inliers)
        stationary.extend(r.stationary)
        if progress is not None:
            progress.update(len(chunk))
    n_det = np.array([len(c.sensor) for c in cycles], dtype=np.int64)
    return (
        np.concatenate(states),
        np.concatenate(covs),
        np.concatenate(valid),
        n_det,
        np.concatenate(n_in),
        stationary,
    )
