"""``estimate_states``: several estimators on the same cycles in one compiled pass give
each estimator's own ``estimate_prepared`` fields (bit for bit against the compiled
estimator, within 1e-9 relative against the NumPy reference), over random cycles of every
kind (both DOF, all solvers, standstill, too few detections, one radar, NaN entries)."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import EgoMotionEstimator, estimate_states, stack_cycles
from radar_ego_env.estimation.kernels import numba_available

from .conftest import CORNERS
from .test_kernels import random_cycles

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

FIELDS = ("valid", "status", "n_inliers", "n_detections", "solver_iterations", "standstill")


def _estimators(kernel, **extra):
    """The six estimators of the paper (no RANSAC), a wLSQ with other noise settings and
    fewer iterations, and an ODR3 with RANSAC (which runs on its own)."""
    ests = [
        EgoMotionEstimator(CORNERS, dof=d, solver=s, outlier_rejection=False, kernel=kernel)
        for d in (2, 3)
        for s in ("lsq", "wlsq", "odr")
    ]
    ests.append(
        EgoMotionEstimator(
            CORNERS,
            dof=3,
            solver="odr",
            sigma_azimuth=0.03,
            sigma_velocity=0.2,
            outlier_rejection=False,
            odr_max_iterations=2,
            min_inliers=30,
            kernel=kernel,
        )
    )
    ests.append(EgoMotionEstimator(CORNERS, dof=3, solver="odr", seed=3, kernel=kernel, **extra))
    return ests


def _cycles(seed, count=60):
    rng = np.random.default_rng(seed)
    cycles = random_cycles(rng, count // 2, CORNERS, 2) + random_cycles(rng, count // 2, CORNERS, 3)
    return stack_cycles(cycles)


@pytest.mark.parametrize("threads", [1, 2])
def test_shared_pass_equals_each_compiled_estimator_bit_for_bit(threads):
    S, A, V, M = _cycles(11)
    ests = _estimators("numba")
    cycles = ests[0].prepare(S, A, V, M)
    results = estimate_states(ests, cycles, threads=threads)
    alone = [e.estimate_prepared(cycles) for e in _estimators("numba")]
    assert len(results) == len(ests)
    for got, ref in zip(results, alone, strict=True):
        assert got.kernel == "numba"
        np.testing.assert_array_equal(got.state, ref.state)
        np.testing.assert_array_equal(got.covariance, ref.covariance)
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
    # the random cycles cover the cases the shared pass must route like the estimator
    codes = np.concatenate([r.status for r in results])
    assert {0, 1, 2}.issubset(set(codes.tolist()))
    assert 4 in results[6].status  # min_inliers=30 rejects the small cycles
    assert all(r.standstill.any() for r in results)


def test_shared_pass_agrees_with_the_numpy_reference():
    S, A, V, M = _cycles(12)
    fast = estimate_states(_estimators("numba"), _estimators("numba")[0].prepare(S, A, V, M))
    ref_ests = _estimators("numpy")
    ref = estimate_states(ref_ests, ref_ests[0].prepare(S, A, V, M))
    for got, want in zip(fast, ref, strict=True):
        assert want.kernel == "numpy"
        for name in FIELDS:
            np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
        scale = np.abs(want.state).max(axis=-1, keepdims=True) + 1e-12
        np.testing.assert_allclose(got.state / scale, want.state / scale, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.covariance, want.covariance, rtol=1e-7, atol=1e-18)


def test_a_ransac_estimator_keeps_its_own_random_stream():
    S, A, V, M = _cycles(13, 20)
    ests = _estimators("numba")
    first = estimate_states(ests, ests[0].prepare(S, A, V, M))[-1]
    again = EgoMotionEstimator(CORNERS, dof=3, solver="odr", seed=3).estimate_batch(S, A, V, M)
    np.testing.assert_array_equal(first.state, again.state)


def test_bad_input_and_empty_batches():
    ests = _estimators("numba")
    S, A, V, M = _cycles(14, 4)
    with pytest.raises(ValueError, match="prepare"):
        estimate_states(ests, (S, A, V, M))
    other = EgoMotionEstimator(CORNERS[:2], outlier_rejection=False)
    with pytest.raises(ValueError, match="different radar mounts"):
        estimate_states([other], ests[0].prepare(S, A, V, M))
    empty = ests[0].prepare(S[:0], A[:0], V[:0], M[:0])
    out = estimate_states(ests[:2], empty)
    assert [r.state.shape for r in out] == [(0, 3), (0, 3)]
    no_detections = ests[0].prepare(S[:, :0], A[:, :0], V[:, :0])
    out = estimate_states(ests[:2], no_detections)
    assert all((r.status == 1).all() for r in out)
