"""Metrics of radar ego-motion in the loop: pure functions on per-cycle arrays.

Every function takes NumPy arrays of radar cycles (one row a cycle) and returns plain
floats or arrays, so the definitions can be checked by hand on synthetic inputs:

* :func:`rmse` -- root-mean-square error of one state component (rad/s or m/s);
* :func:`nees` -- normalised estimation error squared ``e^T P^-1 e`` over the DOF the
  estimator estimates (its reported covariance has a positive, finite diagonal there);
* :func:`dead_reckon` -- :func:`radar_ego_env.kinematics.integrate_poses_iso` (the one
  integrator), motion states to a planar pose track;
* :func:`drift_percent` -- end-position error of the dead-reckoned estimate against the
  truth integrated the same way, over the distance driven, in %;
* :func:`pose_drift_percent` -- the same for a pose track against the true track;
* :func:`label_confusion` / :func:`precision_recall` -- the estimator's stationary mask
  against the simulator's labels (``label == 0`` is a stationary reflection).

State vectors are always ordered ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` in the ISO 8855
vehicle frame (x forward, y left, yaw counter-clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.kinematics import STATE_NAMES, integrate_poses_iso
from radar_ego_env.radar import LABEL_STATIONARY  # the one label encoding (1 moving, 2 clutter)

__all__ = [
    "STATE_NAMES",
    "LabelConfusion",
    "dead_reckon",
    "drift_percent",
    "estimated_dims",
    "label_confusion",
    "nees",
    "pose_drift_percent",
    "precision_recall",
    "rmse",
]

FloatArray = NDArray[np.float64]


def _as_states(values: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name} must have shape (N, 3) as (yaw_rate, vx, vy); got {arr.shape}")
    return arr


def rmse(estimate: ArrayLike, truth: ArrayLike) -> float:
    """Root-mean-square error ``sqrt(mean((estimate - truth)^2))`` over finite pairs.

    Args:
        estimate: estimated values, any shape (units of the quantity).
        truth: true values, same shape.

    Returns:
        The RMSE, or ``nan`` when no pair is finite.

    Raises:
        ValueError: shapes differ.
    """
    est = np.asarray(estimate, dtype=float)
    tru = np.asarray(truth, dtype=float)
    if est.shape != tru.shape:
        raise ValueError(f"estimate and truth shapes differ: {est.shape} vs {tru.shape}")
    err = (est - tru).ravel()
    err = err[np.isfinite(err)]
    if err.size == 0:
        return float("nan")
    return float(np.sqrt(np.mean(err**2)))


def estimated_dims(covariance: ArrayLike) -> NDArray[np.bool_]:
    """Which state components a reported ``(3, 3)`` covariance covers.

    A 2-DOF (Ackermann) estimator does not estimate vy and reports a zero (or non-finite)
    vy variance; those components are left out of the NEES.

    Args:
        covariance: ``(3, 3)`` or ``(N, 3, 3)`` covariance in (yaw_rate, vx, vy) order.

    Returns:
        ``(3,)`` or ``(N, 3)`` bool mask, True where the variance is positive and finite.
    """
    cov = np.asarray(covariance, dtype=float)
    diag = np.diagonal(cov, axis1=-2, axis2=-1)
    return np.isfinite(diag) & (diag > 0.0)


def nees(error: ArrayLike, covariance: ArrayLike, dims: ArrayLike | None = None) -> FloatArray:
    """Normalised estimation error squared ``e_d^T P_dd^-1 e_d`` per cycle.

    Args:
        error: ``(N, 3)`` estimate minus truth, (yaw_rate [rad/s], vx [m/s], vy [m/s]).
        covariance: ``(N, 3, 3)`` reported covariance of the estimate.
        dims: optional ``(3,)`` bool mask of the components to use; by default the ones
            each cycle's covariance covers (:func:`estimated_dims`).

    Returns:
        ``(N,)`` NEES values; ``nan`` where the covariance block is singular or no
        component is estimated. A consistent estimator averages to the number of DOF.

    Raises:
        ValueError: wrong shapes.
    """
    err = _as_states(error, "error")
    cov = np.asarray(covariance, dtype=float)
    if cov.shape != (err.shape[0], 3, 3):
        raise ValueError(f"covariance must have shape ({err.shape[0]}, 3, 3); got {cov.shape}")
    if dims is None:
        mask = estimated_dims(cov)
    else:
        mask = np.broadcast_to(np.asarray(dims, dtype=bool), err.shape)
    out = np.full(err.shape[0], np.nan)
    # Group cycles by their DOF pattern so each group is one batched solve.
    patterns, inverse = np.unique(mask, axis=0, return_inverse=True)
    for index, pattern in enumerate(patterns):
        if not pattern.any():
            continue
        rows = np.flatnonzero(inverse.ravel() == index)
        sel = np.flatnonzero(pattern)
        e = err[np.ix_(rows, sel)]
        p = cov[rows][:, sel][:, :, sel]
        finite = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(p), axis=(1, 2))
        well = finite & (np.abs(np.linalg.det(np.where(finite[:, None, None], p, 1.0))) > 0.0)
        if not well.any():
            continue
        solved = np.linalg.solve(p[well], e[well][..., None])[..., 0]
        out[rows[well]] = np.einsum("ij,ij->i", e[well], solved)
    return out


def dead_reckon(
    states: ArrayLike,
    dt: ArrayLike,
    initial_pose: ArrayLike = (0.0, 0.0, 0.0),
) -> FloatArray:
    """Rear-axle poses ``(N + 1, 3)`` from motion states: :func:`~radar_ego_env.kinematics.
    integrate_poses_iso` (ISO world frame, exact arcs), kept under its old name."""
    return integrate_poses_iso(_as_states(states, "states"), dt, initial_pose)


def drift_percent(estimate: ArrayLike, truth: ArrayLike, dt: ArrayLike) -> float:
    """End-position error of dead-reckoned odometry over the distance driven, in %.

    Both ``estimate`` and ``truth`` are integrated with :func:`dead_reckon` from the
    same start pose; the distance driven is the truth's path length
    ``sum(hypot(vx, vy) * dt)`` of the reference point.

    Args:
        estimate: ``(N, 3)`` estimated motion per cycle (rad/s, m/s, m/s).
        truth: ``(N, 3)`` true motion per cycle.
        dt: ``(N,)`` or scalar cycle durations, s.

    Returns:
        ``100 * |p_est(T) - p_true(T)| / distance``; ``nan`` if nothing was driven.
    """
    est = _as_states(estimate, "estimate")
    tru = _as_states(truth, "truth")
    if est.shape != tru.shape:
        raise ValueError(f"estimate and truth shapes differ: {est.shape} vs {tru.shape}")
    step = np.broadcast_to(np.asarray(dt, dtype=float), (tru.shape[0],))
    distance = float(np.sum(np.hypot(tru[:, 1], tru[:, 2]) * step))
    if not distance > 0.0:
        return float("nan")
    end_est = integrate_poses_iso(est, step)[-1, :2]
    end_true = integrate_poses_iso(tru, step)[-1, :2]
    return float(100.0 * np.hypot(*(end_est - end_true)) / distance)


def pose_drift_percent(pose: ArrayLike, true_pose: ArrayLike) -> float:
    """End-position error of a tracked pose over the distance driven, in %.

    For a pose track the policy observes (odometry mode: the wrapper's dead-reckoned pose)
    against the true pose of the same point at the same cycles. The distance driven is the
    true track's length ``sum |p_k+1 - p_k|``.

    Args:
        pose: ``(N, 3)`` or ``(N, 2)`` tracked positions (m; a yaw column is ignored).
        true_pose: the same shape, the truth.

    Returns:
        ``100 * |p(T) - p_true(T)| / distance``; ``nan`` if nothing was driven.
    """
    est = np.asarray(pose, dtype=float)[:, :2]
    tru = np.asarray(true_pose, dtype=float)[:, :2]
    if est.shape != tru.shape:
        raise ValueError(f"pose and true_pose shapes differ: {est.shape} vs {tru.shape}")
    distance = float(np.sum(np.hypot(*np.diff(tru, axis=0).T))) if len(tru) > 1 else 0.0
    if not distance > 0.0:
        return float("nan")
    return float(100.0 * np.hypot(*(est[-1] - tru[-1])) / distance)


@dataclass(frozen=True)
class LabelConfusion:
    """Counts of the estimator's stationary mask against the simulator's labels.

    Attributes:
        true_positive: marked stationary and labelled stationary (label 0).
        false_positive: marked stationary but labelled moving or clutter.
        false_negative: labelled stationary but rejected.
        true_negative: rejected and labelled moving or clutter.
    """

    true_positive: int
    false_positive: int
    false_negative: int
    true_negative: int

    def __add__(self, other: LabelConfusion) -> LabelConfusion:
        return LabelConfusion(
            self.true_positive + other.true_positive,
            self.false_positive + other.false_positive,
            self.false_negative + other.false_negative,
            self.true_negative + other.true_negative,
        )

    def as_matrix(self) -> NDArray[np.int64]:
        """``[[TP, FN], [FP, TN]]``: rows true label (stationary, other), cols prediction."""
        return np.array(
            [[self.true_positive, self.false_negative], [self.false_positive, self.true_negative]],
            dtype=np.int64,
        )


def label_confusion(stationary: ArrayLike, label: ArrayLike) -> LabelConfusion:
    """Confusion counts of a stationary mask against labels (0 stationary, 1 moving, 2 clutter).

    Raises:
        ValueError: shapes differ.
    """
    predicted = np.asarray(stationary, dtype=bool).ravel()
    actual = np.asarray(label).ravel() == LABEL_STATIONARY
    if predicted.shape != actual.shape:
        raise ValueError(
            f"stationary mask and labels must have the same length; got {predicted.size}, "
            f"{actual.size}"
        )
    return LabelConfusion(
        true_positive=int(np.sum(predicted & actual)),
        false_positive=int(np.sum(predicted & ~actual)),
        false_negative=int(np.sum(~predicted & actual)),
        true_negative=int(np.sum(~predicted & ~actual)),
    )


def precision_recall(confusion: LabelConfusion) -> tuple[float, float]:
    """Precision ``TP / (TP + FP)`` and recall ``TP / (TP + FN)`` (``nan`` when undefined)."""
    tp, fp, fn = confusion.true_positive, confusion.false_positive, confusion.false_negative
    precision = tp / (tp + fp) if tp + fp else float("nan")
    recall = tp / (tp + fn) if tp + fn else float("nan")
    return float(precision), float(recall)
