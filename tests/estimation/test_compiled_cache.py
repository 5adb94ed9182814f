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

digest = hashlib.sha1()
for dof in (2, 3):
    rng = np.random.default_rng(100 * dof + 3)
    S, A, V, M = stack_cycles(random_cycles(rng, 40, CORNERS, dof))
    estimators = []
    for solver in ("lsq", "wlsq", "odr"):
        for em in (0, 3):
            est = EgoMotionEstimator(CORNERS, kernel="numba", dof=dof, solver=solver,
                                     em_iterations=em, seed=em)
            estimators.append(est)
            r = est.estimate_batch(S, A, V, M)
            one = est.estimate(S[5][M[5]], A[5][M[5]], V[5][M[5]])
            for a in (r.state, r.covariance, r.stationary, one.state, one.covariance):
                digest.update(np.ascontiguousarray(a).tobytes())
    for s in estimate_states(estimators, estimators[0].prepare(S, A, V, M)):
        digest.update(np.ascontiguousarray(s.state).tobytes())
print(digest.hexdigest())
"""


def test_cold_and_warm_numba_cache_give_the_same_bits(tmp_path: Path) -> None:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "numba-cache")}
    digests = []
    for _ in range(2):  # first: everything compiled in the process; second: from the cache
        run = subprocess.run(
            [sys.executable, "-c", SCRIPT, str(TESTS)],
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert run.returncode == 0, run.stderr
        digests.append(run.stdout.strip())
    assert any((tmp_path / "numba-cache").rglob("*.nbc")), "nothing was cached"
    assert digests[0] == digests[1]
