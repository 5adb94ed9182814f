"""The asynchronous filter's whole-array path for one-radar cycles equals the general path."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from radar_ego_env.estimation import async_filter, stationary_radial_velocity
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.result import EstimateStatus

MOUNTS = np.array([[3.6, 0.8, 0.75], [3.6, -0.8, -0.75], [-0.9, 0.85, 2.4], [-0.9, -0.85, -2.4]])


def _batches(rng: np.random.Generator, n_batches: int):
    """Batches of one-radar cycles: empty ones, moving targets, a radar change of motion."""
    t = 0.0
    state = np.array([0.1, 12.0, 0.3])
    for _ in range(n_batches):
        times, sensors, azimuths, velocities, scanned = [], [], [], [], []
        for _ in range(int(rng.integers(1, 12))):
            t += float(rng.uniform(0.0, 0.03))
            j = int(rng.integers(4))
            n = int(rng.choice([0, 2, 5, 20, 40]))
            az = rng.uniform(-0.7, 0.7, n)
            vr = stationary_radial_velocity(state, MOUNTS[j, 2] + az, MOUNTS[j, 0], MOUNTS[j, 1])
            vr = vr + 0.1 * rng.standard_normal(n)
            vr[: n // 4] += rng.uniform(-9, 9)  # a moving car
            if rng.random() < 0.1:
                vr += 5.0  # inconsistent with the prediction: gated or faded
            times.append(t)
            sensors.append(np.full(n, j, dtype=np.int64))
            azimuths.append(az)
            velocities.append(vr)
            scanned.append((j,))
        state = state + rng.normal(0, [0.05, 0.5, 0.05])
        yield np.array(times), sensors, azimuths, velocities, scanned


@pytest.mark.parametrize("dof", [2, 3])
@pytest.mark.parametrize("process_model", ["random_walk", "constant_acceleration"])
def test_one_radar_cycles_in_whole_arrays_equal_the_general_path(
    dof: int, process_model: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    def make() -> AsyncEgoMotionFilter:
        return AsyncEgoMotionFilter(
            MOUNTS, dof=dof, process_model=process_model, fit={"seed": 3, "sigma_velocity": 0.1}
        )

    fast, general = make(), make()
    real = async_filter.stack_single_radar
    calls = {"fast": 0}

    def counted(*args):
        result = real(*args)
        calls["fast"] += result is not None
        return result

    for batch in _batches(np.random.default_rng(dof + 7 * len(process_model)), 25):
        monkeypatch.setattr(async_filter, "stack_single_radar", counted)
        got = fast.push_batch(*batch[:4], scanned=batch[4])
        monkeypatch.setattr(async_filter, "stack_single_radar", lambda *args: None)
        want = general.push_batch(*batch[:4], scanned=batch[4])
        for name in ("time", "state", "covariance", "valid", "status", "innovation", "n_inliers"):
            a, b = getattr(got, name), getattr(want, name)
            np.testing.assert_array_equal(a, b, err_msg=name)
            assert a.dtype == b.dtype, name
        assert got.reason == want.reason
        assert len(got.stationary) == len(want.stationary)
        for a, b in zip(got.stationary, want.stationary, strict=True):
            np.testing.assert_array_equal(a, b)
            assert a.dtype == b.dtype
    assert calls["fast"] == 25  # every batch went through the whole-array path
    assert fast.time == general.time
    np.testing.assert_array_equal(fast.state, general.state)


def test_mixed_cycles_take_the_general_path() -> None:
    f = AsyncEgoMotionFilter(MOUNTS, dof=2, fit={"seed": 0})
    two = (np.array([0, 1]), np.array([0.1, 0.2]), np.array([-3.0, -3.0]))
    assert async_filter.stack_single_radar([two[0]], [two[1]], [two[2]], [(0, 1)], 4) is None
    assert async_filter.stack_single_radar([two[0]], [two[1]], [two[2]], [(0,)], 4) is None
    assert async_filter.stack_single_radar([[0]], [[0.1]], [[-3.0]], [(0,)], 4) is None
    out = f.push(0.0, *two, scanned=(0, 1))
    assert len(out) == 1 and out.stationary[0].shape == (2,)


@pytest.mark.parametrize(("dof", "n"), [(2, 2), (3, 3), (2, 4), (3, 6)])
def test_compiled_collection_equals_the_numpy_one(dof: int, n: int) -> None:
    """``collect_single_radar``'s compiled arithmetic gives the NumPy one's fields exactly."""
    rng = np.random.default_rng(dof * 10 + n)
    count, width = 40, 12
    out = rng.normal(size=(count, 3 + n + n * n))
    out[:, 0] = rng.random(count) < 0.6  # applied
    out[:, 2] = rng.random(count) < 0.3  # the guided refit
    prior = np.array([1.0, 1600.0, 100.0])[:dof]
    for i in range(dof):  # determined, not, or NaN
        share = rng.choice([0.01, 0.0625, 0.5, np.nan], count)
        out[:, 3 + n + i * n + i] = share * prior[i]
    fit_status = rng.integers(0, 6, count)
    fits = SimpleNamespace(
        stationary=rng.random((count, width)) < 0.5,
        valid=fit_status == 0,
        status=fit_status,
    )
    guided = rng.random((count, width)) < 0.5
    sizes = rng.integers(0, width + 1, count).astype(np.intp)
    times = np.cumsum(rng.uniform(0, 0.05, count))
    codes = (int(EstimateStatus.INNOVATION_GATE), int(EstimateStatus.UNOBSERVABLE))
    for observed in (False, True):
        options = {
            "n": n,
            "dof": dof,
            "prior_variances": prior,
            "observed": observed,
            "ratio": async_filter.OBSERVABLE_VARIANCE_RATIO,
            "codes": codes,
            "fit_reason": lambda b: f"fit {b} failed",
        }
        got, want = (
            async_filter.collect_single_radar(
                times, sizes, fits, out, guided, **options, compiled=compiled
            )
            for compiled in (True, False)
        )
        assert got[1] == want[1]
        for name, value in want[0].items():
            if name == "stationary" or name == "reason":
                assert len(got[0][name]) == len(value)
                for a, b in zip(got[0][name], value, strict=True):
                    np.testing.assert_array_equal(a, b, err_msg=name)
            else:
                np.testing.assert_array_equal(got[0][name], value, err_msg=name)
                assert got[0][name].dtype == value.dtype, name
