"""The compiled kernels give bit-identical results whether numba compiled them in this
process (a cold cache: a fresh machine, CI) or loaded them from its cache (every later
process). Runs in two processes must agree exactly, so a resumed evaluation, a Ray run and
a process-pool run are the same (they were not: fast math in the ODR rounded differently
freshly compiled and cached, 1e-15, see ``_compiled_fits.FAST_MATH``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from radar_ego_env.estimation.kernels import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

TESTS = Path(__file__).resolve().parents[1]
# every compiled path of the estimator over the kernel tests' random cycles: both DOF,
# every solver, with and without EM, one cycle (the fast lane, and the checked lane of
# int32 and read-only inputs) and the batch, the shared multi pass; then how many
# specialisations numba made of each kernel function
SCRIPT = r"""
import hashlib, json, sys
import numba
import numpy as np
sys.path.insert(0, sys.argv[1])
from estimation.test_kernels import CORNERS, random_cycles
from radar_ego_env.estimation import EgoMotionEstimator, estimate_states, stack_cycles
from radar_ego_env.estimation import _compiled, _compiled_fits, _compiled_multi

# sys.argv[2]: the order the kernels are first called (and so compiled) in
solvers = ("lsq", "wlsq", "odr") if sys.argv[2] == "lsq-first" else ("odr", "wlsq", "lsq")
results = {}
for dof in (2, 3) if sys.argv[2] == "lsq-first" else (3, 2):
    rng = np.random.default_rng(100 * dof + 3)
    S, A, V, M = stack_cycles(random_cycles(rng, 40, CORNERS, dof))
    estimators = []
    for solver in solvers:
        for em in (0, 3):
            est = EgoMotionEstimator(CORNERS, kernel="numba", dof=dof, solver=solver,
                                     em_iterations=em, seed=em)
            estimators.append(est)
            r = est.estimate_batch(S, A, V, M)
            one = est.estimate(S[5][M[5]], A[5][M[5]], V[5][M[5]])
            frozen = [x.copy() for x in (S[7][M[7]].astype(np.int32), A[7][M[7]], V[7][M[7]])]
            for x in frozen:
                x.flags.writeable = False
            other = est.estimate(*frozen)
            results[dof, solver, em] = (r.state, r.covariance, r.stationary, r.residuals,
                                        one.state, one.covariance, one.residuals,
                                        other.state, other.covariance, other.stationary)
    multi = estimate_states(estimators, estimators[0].prepare(S, A, V, M))
    for est, s in zip(estimators, multi):
        results[dof, est.solver, est.em_iterations, "multi"] = (s.state,)
    # without RANSAC the estimators share one compiled pass (run_many)
    shared = [EgoMotionEstimator(CORNERS, kernel="numba", dof=dof, solver=solver,
                                 outlier_rejection=False) for solver in solvers]
    for est, s in zip(shared, estimate_states(shared, shared[0].prepare(S, A, V, M))):
        results[dof, est.solver, "shared"] = (s.state, s.covariance)
digest = hashlib.sha1()
for key in sorted(results, key=str):
    for a in results[key]:
        digest.update(np.ascontiguousarray(a).tobytes())
specialisations = {
    f"{module.__name__}.{name}": len(f.signatures)
    for module in (_compiled, _compiled_fits, _compiled_multi)
    for name, f in vars(module).items()
    if isinstance(f, numba.core.registry.CPUDispatcher) and f.__module__ == module.__name__
}
print(json.dumps({"digest": digest.hexdigest(), "specialisations": specialisations}))
"""


def _run(cache: Path, order: str) -> dict:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(TESTS), order],
        env=env,
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_cold_and_warm_numba_cache_give_the_same_bits(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cold = _run(cache, "lsq-first")  # everything compiled in the process
    assert any(cache.rglob("*.nbc")), "nothing was cached"
    warm = _run(cache, "odr-first")  # everything loaded from the cache
    # compiled in the other order (the ODR's kernels first) in a process of its own
    other_order = _run(tmp_path / "other-cache", "odr-first")
    assert cold["digest"] == warm["digest"] == other_order["digest"]
    # one specialisation of every kernel function, whatever the input arrays' dtype or
    # writeability: a second one would mean compiling (most of) the kernel twice
    compiled = cold["specialisations"]
    assert compiled["radar_ego_env.estimation._compiled.run_cycles"] == 1
    assert compiled["radar_ego_env.estimation._compiled_multi.run_many"] == 1
    assert set(compiled.values()) <= {0, 1}, compiled
    assert set(other_order["specialisations"].values()) <= {0, 1}
    # the warm process loaded the two entry points and compiled none of their callees
    loaded = warm["specialisations"]
    assert loaded["radar_ego_env.estimation._compiled.run_cycles"] == 1
    assert sum(loaded.values()) == 2, loaded
