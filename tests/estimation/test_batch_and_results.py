"""The batch API gives the results of a loop, padding is harmless, results are tidy."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import (
    BatchEgoMotionResult,
    EgoMotionEstimator,
    EgoMotionResult,
    stack_cycles,
)

from .conftest import CORNERS, simulate


@pytest.mark.parametrize("solver", ["lsq", "wlsq", "odr"])
@pytest.mark.parametrize("dof", [2, 3])
def test_batch_equals_loop_with_padding(rng, solver, dof):
    state = np.array([0.2, 12.0, 0.0 if dof == 2 else 0.3])
    s, a, v, _, _ = simulate(rng, state, 12, n_stationary=60, n_clutter=20)
    lengths = rng.integers(5, 80, 12)
    cycles = [(s[b, :k], a[b, :k], v[b, :k]) for b, k in enumerate(lengths)]
    cycles[3] = (s[3, :2], a[3, :2], v[3, :2])  # an invalid one in the middle
    loop_est = EgoMotionEstimator(CORNERS, dof=dof, solver=solver, seed=5)
    loop = [loop_est.estimate(*c) for c in cycles]
    S, A, V, M = stack_cycles(cycles)
    batch = EgoMotionEstimator(CORNERS, dof=dof, solver=solver, seed=5).estimate_batch(
        S, A, V, mask=M
    )
    assert isinstance(batch, BatchEgoMotionResult) and len(batch) == 12
    for b, one in enumerate(loop):
        k = len(cycles[b][0])
        assert batch.valid[b] == one.valid
        assert batch.reason[b] == one.reason
        np.testing.assert_allclose(batch.state[b], one.state, rtol=1e-9, atol=1e-10)
        np.testing.assert_allclose(batch.covariance[b], one.covariance, rtol=1e-8, atol=1e-14)
        np.testing.assert_array_equal(batch.stationary[b, :k], one.stationary)
        assert not batch.stationary[b, k:].any()
        assert batch.ransac_iterations[b] == one.ransac_iterations


def test_result_objects(rng):
    s, a, v, _, _ = simulate(rng, np.array([0.1, 10.0, 0.0]), 3, n_stationary=50)
    est = EgoMotionEstimator(CORNERS, seed=0)
    rb = est.estimate_batch(s, a, v)
    r = rb[1]
    assert isinstance(r, EgoMotionResult)
    assert r.yaw_rate == r.state[0] and r.vx == r.state[1] and r.vy == r.state[2]
    np.testing.assert_allclose(r.std, np.sqrt(np.diag(r.covariance)))
    assert "yaw_rate=" in repr(r) and "inliers=" in repr(r)
    assert "cycles=3" in repr(rb)
    assert rb.std.shape == (3, 3) and rb[-1].valid
    with pytest.raises(ValueError):
        r.state[0] = 1.0  # immutable
    with pytest.raises(IndexError):
        rb[3]
    assert [x.valid for x in rb] == [True, True, True]
    assert "EgoMotionEstimator(radars=4" in repr(est)
    np.testing.assert_allclose(r.covariance, r.covariance.T)
    assert np.all(np.linalg.eigvalsh(r.covariance) > 0)


def test_same_seed_same_result(rng):
    s, a, v, _, _ = simulate(rng, np.array([0.1, 10.0, 0.0]), 4, n_stationary=50, n_clutter=40)
    r1 = EgoMotionEstimator(CORNERS, seed=9).estimate_batch(s, a, v)
    r2 = EgoMotionEstimator(CORNERS, seed=np.random.default_rng(9)).estimate_batch(s, a, v)
    np.testing.assert_array_equal(r1.state, r2.state)


def test_stack_cycles_accepts_objects_and_rejects_bad_cycles():
    class Cycle:
        sensor = np.array([0, 1])
        azimuth = np.array([0.1, 0.2])
        radial_velocity = np.array([1.0, 2.0])

    S, _A, _V, M = stack_cycles([Cycle(), (np.array([1]), np.array([0.3]), np.array([3.0]))])
    assert S.shape == (2, 2) and M.tolist() == [[True, True], [True, False]]
    with pytest.raises(ValueError):
        stack_cycles([(np.array([1, 2]), np.array([0.3]), np.array([3.0]))])


def test_prepared_cycles_serve_several_estimators(rng):
    s, a, v, _, _ = simulate(rng, np.array([0.1, 10.0, 0.2]), 6, n_stationary=40, n_clutter=10)
    a[0, 3] = np.nan
    first = EgoMotionEstimator(CORNERS, dof=3, solver="lsq", seed=2)
    prepared = first.prepare(s, a, v)
    for dof, solver in [(3, "lsq"), (2, "wlsq"), (3, "odr")]:
        direct = EgoMotionEstimator(CORNERS, dof=dof, solver=solver, seed=2).estimate_batch(s, a, v)
        shared = EgoMotionEstimator(CORNERS, dof=dof, solver=solver, seed=2).estimate_prepared(
            prepared
        )
        np.testing.assert_array_equal(direct.state, shared.state)
        np.testing.assert_array_equal(direct.stationary, shared.stationary)
    other = EgoMotionEstimator(CORNERS[:2], seed=0)
    with pytest.raises(ValueError, match="different radar mounts"):
        other.estimate_prepared(prepared)
    with pytest.raises(ValueError, match="prepare"):
        other.estimate_prepared((s, a, v))


@pytest.mark.parametrize("kernel", ["numba", "numpy"])
def test_estimate_checked_gives_estimate_batchs_numbers(rng, kernel):
    """The arrays-in, arrays-out path of already checked cycles: the same numbers and
    reasons as ``estimate_batch`` under the same generator state."""
    s, a, v, _, _ = simulate(rng, np.array([0.1, 10.0, 0.2]), 8, n_stationary=30, n_clutter=8)
    a[1, 4] = np.nan
    mask = np.ones(a.shape, bool)
    mask[2, 3:] = False  # too few detections: a failed cycle
    make = lambda: EgoMotionEstimator(CORNERS, dof=3, solver="odr", seed=4, kernel=kernel)  # noqa: E731
    direct = make().estimate_batch(s, a, v, mask)
    est = make()
    prepared = est.prepare(s, a, v, mask)
    c = prepared
    checked = est.estimate_checked(c.sensor, c.azimuth, c.radial_velocity, c.usable, c.cos, c.sin)
    for name in ("state", "covariance", "stationary", "valid", "status", "n_inliers"):
        np.testing.assert_array_equal(getattr(checked, name), getattr(direct, name), name)
    for b in np.flatnonzero(direct.status):
        reason = est.status_reason(
            int(checked.status[b]), int(checked.n_detections[b]), int(checked.n_inliers[b])
        )
        assert reason == direct.reason[b]
    assert not direct.valid[2]
    with pytest.raises(ValueError, match="1 to 256 cycles"):
        est.estimate_checked(c.sensor[:0], c.azimuth[:0], c.radial_velocity[:0],
                             c.usable[:0], c.cos[:0], c.sin[:0])  # fmt: skip
