"""What :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter` reports: one
row a pushed cycle."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["AsyncFilterResult"]


@dataclass(frozen=True, repr=False)
class AsyncFilterResult:
    """What the filter reports, one entry per pushed cycle (``B`` cycles).

    Attributes:
        time: ``(B,)`` s, each cycle's time.
        state: ``(B, 3)`` posterior ``(yaw_rate rad/s, vx m/s, vy m/s)`` at that time
            (``vy = 0`` for 2 DOF); the prediction when the cycle is invalid.
        covariance: ``(B, 3, 3)`` its covariance (vy row and column zero for 2 DOF).
        stationary: ``B`` bool masks over each cycle's detections (the accepted fits'
            inliers; all False for a rejected or failed cycle).
        valid: ``(B,)`` the cycle updated the filter and every direction is determined.
        status: ``(B,)`` :class:`EstimateStatus` codes (the lowest non-zero of the cycle's
            radars when none was accepted).
        reason: ``B`` sentences (``"ok"`` when valid).
        innovation: ``(B,)`` squared Mahalanobis distance of the cycle's last fit to the
            prediction (2 degrees of freedom), NaN without a fit.
        n_inliers: ``(B,)`` stationary detections of the accepted fits.
    """

    time: NDArray[np.float64]
    state: NDArray[np.float64]
    covariance: NDArray[np.float64]
    stationary: tuple[NDArray[np.bool_], ...]
    valid: NDArray[np.bool_]
    status: NDArray[np.int64]
    reason: tuple[str, ...]
    innovation: NDArray[np.float64]
    n_inliers: NDArray[np.int64]

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        return (
            f"AsyncFilterResult(cycles={len(self)}, valid={int(self.valid.sum())}, "
            f"last_state={np.round(self.state[-1], 4).tolist() if len(self) else None})"
        )
