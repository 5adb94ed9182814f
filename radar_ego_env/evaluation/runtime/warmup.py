"""A first run's kernels compiled on two cores: the radar's and the filter's in a second
process while this one compiles the estimator's.

numba compiles in one thread and one process at a time, so on a machine whose numba cache
is empty a first ``radar-ego demo`` waited for the three kernel families one after the
other. :func:`warm_up_kernels` (called by
:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run` before it builds the env)
checks numba's on-disk cache without compiling (:func:`~radar_ego_env.compilation.is_cached`)
and, when the kernels are missing, starts ``python -m radar_ego_env.evaluation.runtime.warmup
radar filter``: that process compiles the radar and filter kernels into the shared cache
(:func:`~radar_ego_env.compilation.compile_in_second_process`) while this one compiles the
estimator's; the radar model and the filter, when constructed, wait for it and load their
kernels from the cache. The kernels are the same whichever process compiled them (numba's
cache holds one compilation of each; tests/estimation/test_compiled_cache.py). With a warm
cache, the NumPy reference (``RADAR_EGO_KERNEL=numpy``) or no numba cache directory it
does nothing, and the kernels load where they are needed, as without it.
"""

from __future__ import annotations

import os
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

from radar_ego_env import compilation

__all__ = ["FAMILIES", "warm_up_kernels"]

FAMILIES = {"radar": "the radar kernels", "filter": "the filter kernels"}
"""What the second process compiles, in order (the order a run needs them): the command
line's name -> the family's announced name."""


def _prepare(family: str) -> None:
    """Load (or compile) one family's kernels in this process."""
    if family == "radar":
        from radar_ego_env.radar.kernels import compiled_module

        compiled_module("numba")
    elif family == "filter":
        from radar_ego_env.estimation.async_filter import prepare_filter_kernels

        prepare_filter_kernels()
    else:
        raise ValueError(f"unknown kernel family {family!r}; choose from {', '.join(FAMILIES)}")


def warm_up_kernels() -> bool:
    """On a machine whose numba cache lacks the estimator's or the filter's kernels, start
    compiling the radar and filter kernels in a second process; this one compiles the
    estimator's when it would first wait for them (each announced; see the module
    docstring). Returns at once, whether it started the second process."""
    from radar_ego_env.estimation import _async_kernels, _compiled, kernels
    from radar_ego_env.estimation.estimator import EgoMotionEstimator

    if kernels.resolve_kernel("auto") != "numba":
        return False
    probes = (_compiled.run_cycles, _async_kernels.run_filter_compiled)
    state = [compilation.is_cached(kernel) for kernel in probes]
    if None in state or all(state):  # no cache to share, or warm: nothing to gain
        return False
    package_root = str(Path(__file__).resolve().parents[3])  # this code, not another copy
    path = os.environ.get("PYTHONPATH", "")
    env = {**os.environ, "PYTHONPATH": package_root + (os.pathsep + path if path else "")}
    command = [sys.executable, "-m", __name__, *FAMILIES]
    mounts = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    meanwhile = [partial(EgoMotionEstimator, mounts)]  # the estimator's kernels, here
    compilation.compile_in_second_process(list(FAMILIES.values()), command, env, meanwhile)
    return True


def main(families: list[str]) -> int:
    """The second process: load or compile ``families`` in order, one line each when done
    (its name and the seconds it spent compiling, 0 when loaded from the cache)."""
    for family in families:
        what = FAMILIES[family]
        before = compilation.compile_seconds().get(what, 0.0)
        start = time.perf_counter()
        _prepare(family)
        compiled = compilation.compile_seconds().get(what, 0.0) > before
        spent = time.perf_counter() - start if compiled else 0.0
        print(f"{what}\t{spent:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
