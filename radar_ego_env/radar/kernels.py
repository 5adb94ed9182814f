"""Which implementation of the radar sampling pass runs: compiled (numba) or the NumPy
reference.

``RadarSensorModel(..., kernel="auto")`` (the default) runs the compiled kernels of
:mod:`radar_ego_env.radar._compiled` when numba imports and the NumPy reference of
:mod:`radar_ego_env.radar.multi_cycle` otherwise; ``RADAR_EGO_KERNEL=numpy`` (or ``numba``)
overrides ``"auto"`` for a whole process, as for the estimator. Both give bit-identical
cycles and leave the radar's generator in the same state. The compiled module is imported
(its kernels compiled, or loaded from numba's cache) when the first model that runs them
is constructed, so that no timed step includes their compilation; a compilation is
announced as "the radar kernels" (:mod:`radar_ego_env.compilation`).
"""

from __future__ import annotations

import importlib.util
import os
from typing import Any

from radar_ego_env.compilation import announce_compilation
from radar_ego_env.estimation.kernels import ENV_VAR, KERNELS

__all__ = ["compiled_module", "resolve_kernel"]


def compiled_module(kernel: str) -> Any:
    """The compiled radar kernels (:mod:`radar_ego_env.radar._compiled`, imported and so
    compiled or loaded from numba's cache on first use), or ``None`` for the reference."""
    global _COMPILED
    if kernel == "numba" and _COMPILED is not None:  # resolved (RadarSensorModel.kernel)
        return _COMPILED
    if kernel == "numpy" or resolve_kernel(kernel) != "numba":
        return None
    if _COMPILED is None:
        with announce_compilation("the radar kernels") as timer:
            from radar_ego_env.radar import _compiled  # compiles or loads its kernels

            timer.compiled = _compiled_here(_compiled)
        _COMPILED = _compiled
    return _COMPILED


def _compiled_here(module: Any) -> bool | None:
    """Whether importing ``module`` compiled its kernels (numba's cache missed), ``None``
    when numba caches nothing here (then judged by the time the import took)."""
    kernels = [module.visible_pairs, module.detections, module.draw_cycles]
    if kernels[0].stats.cache_path is None:
        return None
    return any(sum(k.stats.cache_misses.values()) > 0 for k in kernels)


_COMPILED: Any = None
"""The imported compiled module (``None`` until the first model that runs it)."""


def resolve_kernel(kernel: str) -> str:
    """``"numba"`` or ``"numpy"`` for the sampling pass: ``kernel`` as for the estimator
    (``"auto"``: numba when it imports, unless ``RADAR_EGO_KERNEL`` says otherwise), but
    without importing (and so compiling) the estimator's kernels.

    Raises:
        ValueError: unknown kernel, or ``"numba"`` requested and numba unavailable.
    """
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; choose one of {', '.join(KERNELS)}")
    if kernel == "auto":
        forced = os.environ.get(ENV_VAR, "").strip().lower()
        if forced not in ("", "auto", "numba", "numpy"):
            raise ValueError(f"{ENV_VAR}={forced!r}: use numba, numpy or auto")
        kernel = forced if forced in ("numba", "numpy") else "auto"
    available = importlib.util.find_spec("numba") is not None
    if kernel == "numba" and not available:
        raise ValueError("kernel='numba' needs numba; pip install numba, or use kernel='numpy'")
    return "numba" if kernel == "numba" or (kernel == "auto" and available) else "numpy"
