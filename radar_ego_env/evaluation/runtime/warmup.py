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
import site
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

_MOUNTS = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])  # any: the kernels' types are the same


def _prepare(family: str) -> None:
    """Load (or compile) one family's kernels in this process."""
    if family == "radar":
        from radar_ego_env.radar.kernels import compiled_module

        compiled_module("numba")
    elif family == "filter":
        from radar_ego_env.estimation.async_filter import prepare_filter_kernels

        prepare_filter_kernels()
    elif family == "estimator":
        from radar_ego_env.estimation.estimator import EgoMotionEstimator

        EgoMotionEstimator(_MOUNTS)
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
    command = [sys.executable, "-m", "radar_ego_env.evaluation.runtime.warmup", *FAMILIES]
    meanwhile = [partial(EgoMotionEstimator, _MOUNTS)]  # the estimator's kernels, here
    compilation.compile_in_second_process(list(FAMILIES.values()), command, _env(), meanwhile)
    return True


def _env() -> dict[str, str]:
    """The second process's environment: this one's, with this copy of the package first
    on its path unless it is installed (a site directory is not put before the standard
    library), so that it compiles this code into the cache this process reads."""
    root = str(Path(__file__).resolve().parents[3])
    sites = {str(Path(p).resolve()) for p in [*site.getsitepackages(), site.getusersitepackages()]}
    path = os.environ.get("PYTHONPATH", "")
    if root in sites or root in path.split(os.pathsep):
        return dict(os.environ)
    return {**os.environ, "PYTHONPATH": root + (os.pathsep + path if path else "")}


def main(families: list[str]) -> int:
    """The second process: load or compile ``families`` in order, one line each when done
    (its name and the seconds it spent compiling, 0 when loaded from the cache).

    Without ``families``, every kernel a run needs, on two cores as in a first run, with
    the announcements on stderr and a last line saying what was compiled: fills the cache
    ahead of the first run (a container image, a CI cache, a new environment)::

        python -m radar_ego_env.evaluation.runtime.warmup
    """
    if not families:
        compilation.announce_compilations(sys.stderr, terminal_only=False)
        warm_up_kernels()
        for family in ("radar", "estimator", "filter"):  # waiting for the second process
            _prepare(family)
        spent = [f"{what} ({s:.1f} s)" for what, s in compilation.compile_seconds().items()]
        print(f"compiled {', '.join(spent)}" if spent else "the kernels were cached already")
        return 0
    unknown = [family for family in families if family not in FAMILIES]
    if unknown:
        print(f"unknown kernel family {unknown[0]!r}; choose from {', '.join(FAMILIES)}",
              file=sys.stderr)  # fmt: skip
        return 2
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
