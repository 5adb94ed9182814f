"""Several estimators on the same cycles: only their states, at the cost of about one.

Comparing solvers or degrees of freedom on the same detections (as the paper study does
with LSQ, wLSQ and ODR in 2 and 3 DOF) needs each estimator's state, covariance and
validity, not its per-detection labels and residuals. :func:`estimate_states` gives
exactly the fields :meth:`EgoMotionEstimator.estimate_prepared` would give for those, per
estimator; with the compiled kernel, the estimators without outlier rejection share one
pass over each cycle (:mod:`._compiled_multi`): the detections are gathered once, the
least-squares normal equations computed once (LSQ's estimates and the LSQ start of wLSQ
and ODR in both DOF), and no labels are made. Estimators with outlier rejection, or with
the NumPy kernel (the reference), run :meth:`~EgoMotionEstimator.estimate_prepared` one
by one, consuming their own random streams as they would alone.

Example:
    >>> import numpy as np
    >>> from radar_ego_env.estimation import EgoMotionEstimator, estimate_states
    >>> mounts = [[5.0, 1.0, 0.8], [5.0, -1.0, -0.8], [0.0, 1.0, 2.4], [0.0, -1.0, -2.4]]
    >>> rng = np.random.default_rng(0)
    >>> sensor = rng.integers(0, 4, (3, 50))
    >>> azimuth = rng.uniform(-0.6, 0.6, (3, 50))
    >>> truth = np.array([0.1, 10.0, 0.0])
    >>> m = np.asarray(mounts)
    >>> theta = m[sensor, 2] + azimuth
    >>> vr = -(truth[0] * (m[sensor, 0] * np.sin(theta) - m[sensor, 1] * np.cos(theta))
    ...        + truth[1] * np.cos(theta))
    >>> ests = [EgoMotionEstimator(mounts, dof=d, solver=s, outlier_rejection=False)
    ...         for d in (2, 3) for s in ("lsq", "odr")]
    >>> cycles = ests[0].prepare(sensor, azimuth, vr)
    >>> results = estimate_states(ests, cycles)
    >>> [bool(np.allclose(r.state, truth)) for r in results]
    [True, True, True, True]
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import pairwise
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation import kernels
from radar_ego_env.estimation.estimator import EgoMotionEstimator, PreparedCycles

__all__ = ["StateEstimate", "estimate_states"]


class StateEstimate(NamedTuple):
    """One estimator's estimates of ``B`` cycles (the fields of
    :class:`~radar_ego_env.estimation.BatchEgoMotionResult` but the per-detection labels and
    residuals, RANSAC's hypotheses and the reasons; ``status`` is the reason's code).

    Attributes:
        state: ``(B, 3)`` (yaw_rate rad/s, vx m/s, vy m/s); NaN where not valid.
        covariance: ``(B, 3, 3)``; NaN where not valid.
        valid: ``(B,)``.
        status: ``(B,)`` :class:`~radar_ego_env.estimation.EstimateStatus` codes.
        n_inliers, n_detections, solver_iterations: ``(B,)`` counts.
        standstill: ``(B,)`` zero-velocity detection fired.
        kernel: ``"numba"`` (shared compiled pass or the compiled estimator) or
            ``"numpy"`` (the reference).
    """

    state: NDArray[np.float64]
    covariance: NDArray[np.float64]
    valid: NDArray[np.bool_]
    status: NDArray[np.int64]
    n_inliers: NDArray[np.int64]
    n_detections: NDArray[np.int64]
    solver_iterations: NDArray[np.int64]
    standstill: NDArray[np.bool_]
    kernel: str


def _shared(estimator: EgoMotionEstimator) -> bool:
    """Whether ``estimator`` runs in the shared pass: an :class:`EgoMotionEstimator`
    whose class does not override ``estimate_prepared``, compiled, without RANSAC. Any
    other object with ``estimate_prepared`` (a subclass, a wrapper) runs its own."""
    if not isinstance(estimator, EgoMotionEstimator):
        return False
    own = type(estimator).estimate_prepared is EgoMotionEstimator.estimate_prepared
    return own and estimator.kernel == "numba" and not estimator.outlier_rejection


def estimate_states(
    estimators: Sequence[EgoMotionEstimator],
    cycles: PreparedCycles,
    threads: int | None = None,
) -> tuple[StateEstimate, ...]:
    """Every estimator's states of the same prepared cycles, in the order given.

    Args:
        estimators: estimators with the mounts ``cycles`` were prepared for (or other
            objects with ``estimate_prepared``, e.g. wrappers: they run their own).
        cycles: from :meth:`EgoMotionEstimator.prepare`.
        threads: threads of the shared compiled pass (None: adaptive, as
            :func:`~radar_ego_env.estimation.kernels.resolve_threads`).

    Returns:
        One :class:`StateEstimate` an estimator, equal to the corresponding fields of its
        ``estimate_prepared(cycles)`` (to rounding; tested).

    Raises:
        ValueError: ``cycles`` not from ``prepare`` or prepared for other mounts.
    """
    if not isinstance(cycles, PreparedCycles):
        raise ValueError("estimate_states takes the result of EgoMotionEstimator.prepare")
    for estimator in estimators:
        mounts = getattr(estimator, "mount_array", cycles.mounts)
        if not np.array_equal(cycles.mounts, mounts):
            raise ValueError("these cycles were prepared for different radar mounts")
    out: list[StateEstimate | None] = [None] * len(estimators)
    shared = [i for i, e in enumerate(estimators) if _shared(e)]
    if shared and cycles.azimuth.shape[0] > 0:
        group = [estimators[i] for i in shared]
        for i, result in zip(shared, _run_shared(group, cycles, threads), strict=True):
            out[i] = result
        shared_set = set(shared)
    else:
        shared_set = set()
    for i, estimator in enumerate(estimators):
        if i in shared_set:
            continue
        out[i] = _own(estimator, cycles)
    return tuple(o for o in out if o is not None)


def _own(estimator: EgoMotionEstimator, cycles: PreparedCycles) -> StateEstimate:
    """``estimator.estimate_prepared(cycles)`` as a :class:`StateEstimate`; a result that
    lacks a field (a wrapper's own result type) gets NaN, zero or ``"unknown"`` there."""
    r = estimator.estimate_prepared(cycles)
    state = np.asarray(r.state, dtype=float)
    valid = np.asarray(r.valid, dtype=bool)
    batch = state.shape[0]
    zeros = np.zeros(batch, dtype=np.int64)

    def field(name: str, default: object) -> NDArray:
        return np.asarray(getattr(r, name, default))

    return StateEstimate(
        state,
        field("covariance", np.full((batch, 3, 3), np.nan)),
        valid,
        field("status", np.where(valid, 0, 6)),
        field("n_inliers", zeros),
        field("n_detections", zeros),
        field("solver_iterations", zeros),
        field("standstill", np.zeros(batch, dtype=bool)),
        str(getattr(r, "kernel", "unknown")),
    )


def _run_shared(
    estimators: Sequence[EgoMotionEstimator], cycles: PreparedCycles, threads: int | None
) -> list[StateEstimate]:
    """The shared compiled pass (:func:`._compiled_multi.run_many`)."""
    from radar_ego_env.estimation._compiled_multi import run_many

    first = estimators[0]
    params = [kernels.kernel_parameters(e) for e in estimators]
    fparams = np.ascontiguousarray([p[0] for p in params])
    iparams = np.ascontiguousarray([p[1] for p in params])
    c = np.ascontiguousarray
    args = (
        first.mount_array,
        first.position_ids,
        c(cycles.sensor, dtype=np.int64),
        c(cycles.azimuth, dtype=np.float64),
        c(cycles.radial_velocity, dtype=np.float64),
        c(cycles.usable, dtype=np.bool_),
        c(cycles.cos, dtype=np.float64),
        c(cycles.sin, dtype=np.float64),
        fparams,
        iparams,
    )
    batch, n_est = cycles.azimuth.shape[0], len(estimators)
    floats = np.empty((n_est, batch, 12))
    ints = np.empty((n_est, batch, 5), dtype=np.int64)
    n_threads = kernels.resolve_threads(threads, batch)
    if n_threads == 1:
        run_many(0, batch, *args, floats, ints)
    else:
        bounds = np.linspace(0, batch, n_threads + 1).astype(int)
        pool = kernels.thread_pool(n_threads)
        jobs = [pool.submit(run_many, lo, hi, *args, floats, ints) for lo, hi in pairwise(bounds)]
        for job in jobs:
            job.result()
    return [
        StateEstimate(
            state=floats[e, :, :3],
            covariance=floats[e, :, 3:].reshape(batch, 3, 3),
            valid=ints[e, :, 3] == 0,
            status=ints[e, :, 3],
            n_inliers=ints[e, :, 0],
            n_detections=ints[e, :, 1],
            solver_iterations=ints[e, :, 2],
            standstill=ints[e, :, 4].astype(bool),
            kernel="numba",
        )
        for e in range(n_est)
    ]
