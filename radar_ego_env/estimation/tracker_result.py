"""What :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker` reports: one row a cycle."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

__all__ = ["TrackerResult"]


@dataclass(frozen=True, repr=False)
class TrackerResult:
    """The tracker's output for ``C`` cycles, oldest first (one per cycle pushed).

    States are ``(yaw_rate rad/s, vx m/s, vy m/s)`` of the rear axle, ISO 8855.

    Attributes:
        time: ``(C,)`` s, each cycle's time stamp (the tracker's clock).
        estimate_time: ``(C,)`` s, the time the cycle's own estimate refers to: the cycle's
            time, or for ``"groups"`` the group's detection-weighted mean member time.
        state: ``(C, 3)`` what is published after the cycle: the cycle's estimate when
            ``valid``, else the held one: zero before the first valid cycle, then the last
            valid estimate (synchronous cycles and ``"groups"``) or the filter's
            prediction from its last accepted cycle (``"filter"``).
        covariance: ``(C, 3, 3)`` its covariance (growing while held).
        valid: ``(C,)`` the cycle updated the estimate and every direction of the motion
            is determined (its own estimate is ``state``).
        fresh: ``(C,)`` ``valid``, or (``"filter"``) the last accepted cycle is at most one
            period of the slowest radar old: the published state is as current as a
            measurement.
        status: ``(C,)`` :class:`~radar_ego_env.estimation.EstimateStatus` codes.
        reason: ``C`` sentences (``"ok"`` when valid).
        held: ``(C,)`` ``~valid``; hold_cycles: ``(C,)`` invalid cycles in a row.
        measurement, measurement_covariance: ``(C, 3)``, ``(C, 3, 3)``: the cycle's own
            estimate as the estimator returned it (``"filter"``: NaN where not valid).
        innovation: ``(C,)`` squared Mahalanobis distance of the cycle against the
            prediction (``"filter"``: 2 degrees of freedom; ``"groups"``: the gate's, 3
            DOF), NaN where not tested.
        n_detections: ``(C,)`` detections the cycle's estimate used (``"groups"``: the
            group's); n_inliers: ``(C,)`` the stationary ones among them.
        stationary: ``C`` masks over each cycle's own detections.
        pose: ``(C, 3)`` dead-reckoned ``(x m, y m, yaw rad)`` in the ISO world after each
            cycle, of the point ``pose_offset`` m ahead of the rear axle.
        dt: ``(C,)`` s since the previous cycle (0 for the first after reset).
        seconds: wall time of the estimation of the whole batch, s.
    """

    time: NDArray[np.float64]
    estimate_time: NDArray[np.float64]
    state: NDArray[np.float64]
    covariance: NDArray[np.float64]
    valid: NDArray[np.bool_]
    fresh: NDArray[np.bool_]
    status: NDArray[np.int64]
    reason: tuple[str, ...]
    held: NDArray[np.bool_]
    hold_cycles: NDArray[np.int64]
    measurement: NDArray[np.float64]
    measurement_covariance: NDArray[np.float64]
    innovation: NDArray[np.float64]
    n_detections: NDArray[np.int64]
    n_inliers: NDArray[np.int64]
    stationary: tuple[NDArray[np.bool_], ...]
    pose: NDArray[np.float64]
    dt: NDArray[np.float64]
    seconds: float = 0.0

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        last = np.round(self.state[-1], 4).tolist() if len(self) else None
        return (
            f"TrackerResult(cycles={len(self)}, valid={int(self.valid.sum())}, "
            f"held={int(self.held.sum())}, last_state={last})"
        )

    @classmethod
    def concatenate(cls, results: Sequence[TrackerResult]) -> TrackerResult:
        """One result of several batches in order (``seconds`` summed)."""
        if not results:
            raise ValueError("no results to concatenate")
        values = {}
        for f in fields(cls):
            parts = [getattr(r, f.name) for r in results]
            if f.name == "seconds":
                values[f.name] = float(sum(parts))
            elif isinstance(parts[0], tuple):
                values[f.name] = tuple(item for part in parts for item in part)
            else:
                values[f.name] = np.concatenate(parts)
        return cls(**values)
