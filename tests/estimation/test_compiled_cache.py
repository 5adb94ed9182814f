"""The compiled kernels give bit-identical results whether numba compiled them in this
process (a cold cache: a fresh machine, CI) or loaded them from its cache (every later
process). Runs in two processes must agree exactly, so a resumed evaluation, a Ray run and
a process-pool run are the same (they were not: fast math in the ODR rounded differently
freshly compiled and cached, 1e-15, see ``_compiled_fits.FAST_MATH``)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from radar_ego_env.estimation.kernels import numba_available

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")

TESTS = Path(__file__).resolve().parents[1]
# every compiled path of the estimator over the kernel tests' random cycles: both DOF,
# every solver, with and without EM, one cycle and the batch, the shared multi pass
SCRIPT = r"""
import hashlib, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from estimation.test_kernels import CORNERS, random_cycles
from radar_ego_env.estimation import EgoMotionEstimator, estimate_states, stack_cycles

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
            results[dof, solver, em] = (r.state, r.covariance, r.stationary,
                                        one.state, one.covariance)
    multi = estimate_states(estimators, estimators[0].prepare(S, A, V, M))
    for est, s in zip(estimators, multi):
        results[dof, est.solver, est.em_iterations, "multi"] = (s.state,)
digest = hashlib.sha1()
for key in sorted(results, key=str):
    for a in results[key]:
        digest.update(np.ascontiguousarray(a).tobytes())
print(digest.hexdigest())
"""


def _digest(cache: Path, order: str) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    run = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(TESTS), order],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr
    return run.stdout.strip()


@pytest.mark.slow
def test_cold_and_warm_numba_cache_give_the_same_bits(tmp_path: Path) -> None:
    cache = tmp_path / "numba-cache"
    cold = _digest(cache, "lsq-first")  # everything compiled in the process
    assert any(cache.rglob("*.nbc")), "nothing was cached"
    warm = _digest(cache, "odr-first")  # everything loaded from the cache
    # compiled in the other order (the ODR's kernels first) in a process of its own
    other_order = _digest(tmp_path / "other-cache", "odr-first")
    assert cold == warm == other_order
