"""The asynchronous filter's kernels are loaded (or compiled) when the filter is
constructed, with the argument types of every push: one specialisation each, so that no
push compiles (and no timed step of an env includes a compilation)."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import _async_kernels, _async_single, stationary_radial_velocity
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.kernels import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

MOUNTS = np.array([[3.5, 0.8, 0.7], [3.5, -0.8, -0.7], [-1.0, 0.8, 2.4]])


@pytest.mark.parametrize("process_model", ["random_walk", "constant_acceleration"])
@pytest.mark.parametrize("dof", [2, 3])
def test_pushes_use_the_specialisation_the_constructor_prepared(dof, process_model) -> None:
    kernels = (
        _async_kernels.run_filter_compiled, _async_kernels._predict, _async_kernels._update,
        _async_kernels._guided_fit, _async_kernels._candidate,
    )  # fmt: skip
    before = [list(k.signatures) for k in kernels]  # other tests' calls of the callees
    f = AsyncEgoMotionFilter(MOUNTS, dof=dof, process_model=process_model, fit={"seed": 0})
    prepared = [list(k.signatures) for k in kernels]
    results = list(_async_single.result_rows_compiled.signatures)
    assert results  # the one-radar results' pass, prepared too (other tests may add theirs)
    # the loop and the lone predict: one each; their callees one when compiled here,
    # none when the loop was loaded from numba's cache (their code is inside it)
    assert [len(s) for s in prepared[:2]] == [1, 1], prepared
    assert all(len(s) - len(b) <= 1 for s, b in zip(prepared, before, strict=True)), prepared
    rng = np.random.default_rng(dof)
    az = np.linspace(-0.6, 0.6, 20)
    for k in range(12):  # good fits, a jump (rejections, the candidate track) and a hold
        j = k % 3
        state = [0.1, 10.0, 0.0] if k < 6 else [0.6, 25.0, 1.0]
        vr = stationary_radial_velocity(state, MOUNTS[j, 2] + az, *MOUNTS[j, :2])
        f.push(0.02 * k, np.full(20, j), az, vr + 0.02 * rng.standard_normal(20))
        f.push_batch([0.02 * k + 0.01], [np.full(3, j)], [az[:3]], [vr[:3]])  # a poor fit
    f.predicted(1.0)
    assert [list(k.signatures) for k in kernels] == prepared
    assert list(_async_single.result_rows_compiled.signatures) == results
