"""Which implementation of the estimator runs: compiled (numba) or the NumPy reference.

``EgoMotionEstimator(..., kernel="auto")`` (the default) runs the numba kernel when numba
imports and the NumPy reference otherwise; the environment variable
``RADAR_EGO_KERNEL=numpy`` (or ``numba``) overrides ``"auto"`` for a whole process (e.g.
to compare, or on a platform without numba). Both give the same RANSAC draws, the same
inliers and states that agree to rounding; ``repr`` of estimators and results says
which ran.

Threads: ``estimate_batch`` of the compiled kernel may split a batch over threads
(the kernel releases the GIL). ``threads=None`` (default) is adaptive: one thread for
batches under :data:`PARALLEL_MIN_CYCLES` cycles and inside worker processes (vector
environments, ``multiprocessing`` pools: they already use the cores), else up to
:data:`MAX_THREADS` of the CPUs this process may run on that the load average leaves
idle (this process's own thread included).
"""

from __future__ import annotations

import functools
import multiprocessing
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from itertools import pairwise
from types import ModuleType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.compilation import announce_compilation
from radar_ego_env.estimation.ransac import LO_STEPS
from radar_ego_env.estimation.result import (
    BlockEstimate,
    EgoMotionResult,
    EstimateStatus,
    _trusted_result,
    status_reason,
)

__all__ = [
    "ENV_VAR",
    "KERNELS",
    "estimate_single",
    "kernel_parameters",
    "numba_available",
    "prepare_compiled",
    "resolve_kernel",
    "resolve_threads",
    "run_compiled",
    "run_compiled_arrays",
]

KERNELS = ("auto", "numba", "numpy")
ENV_VAR = "RADAR_EGO_KERNEL"
PARALLEL_MIN_CYCLES = 64
MAX_THREADS = 2
CHUNK = 16  # RANSAC hypotheses between two checks of the adaptive stopping rule
#: chi-square quantiles (0.99; dof 2 and 3) for the zero-velocity test: scipy.stats.chi2.ppf
STANDSTILL_CHI2 = {2: 9.210340371976182, 3: 11.344866730144373}
#: zero-velocity detection needs at least this share of the usable detections at rest
STANDSTILL_FRACTION = 0.5
_SOLVER_CODES = {"lsq": 0, "wlsq": 1, "odr": 2}
_STATUS = tuple(EstimateStatus)  # by code

_compiled: ModuleType | None = None
_import_error: str | None = None
_pool: tuple[int, int, ThreadPoolExecutor] | None = None
_lock = threading.Lock()
_compile_lock = threading.Lock()
_prepared = False  # prepare_compiled ran in this process
_NO_TRIG = np.zeros((0, 0))  # run_cycles: no precomputed trigonometry, the kernel computes it
_ALL_USABLE = np.zeros((0, 0), dtype=bool)  # run_cycles: every finite detection is usable


def compiled_module() -> ModuleType | None:
    """The compiled kernels' module, or None when numba does not import."""
    global _compiled, _import_error
    if _compiled is None and _import_error is None:
        try:
            from radar_ego_env.estimation import _compiled as module
        except ImportError as err:  # numba missing or broken for this NumPy
            _import_error = f"{type(err).__name__}: {err}"
        else:
            _compiled = module
    return _compiled


def numba_available() -> bool:
    """True when the compiled kernel can run here."""
    return compiled_module() is not None


def resolve_kernel(kernel: str) -> str:
    """``"numba"`` or ``"numpy"`` for a requested ``kernel`` (see the module docstring).

    Raises:
        ValueError: unknown kernel, or ``"numba"`` requested and numba unavailable.
    """
    if kernel not in KERNELS:
        raise ValueError(f"unknown kernel {kernel!r}; choose one of {', '.join(KERNELS)}")
    if kernel == "auto":
        forced = os.environ.get(ENV_VAR, "").strip().lower()
        if forced not in ("", "auto", "numba", "numpy"):
            raise ValueError(f"{ENV_VAR}={forced!r}: use numba, numpy or auto")
        if forced == "numpy":
            return "numpy"
        if forced == "numba":
            kernel = "numba"
        else:
            return "numba" if numba_available() else "numpy"
    if kernel == "numba" and not numba_available():
        raise ValueError(
            f"kernel='numba' needs numba ({_import_error}); pip install numba, "
            "or use kernel='numpy'"
        )
    return kernel


def resolve_threads(threads: int | None, cycles: int) -> int:
    """Threads for a batch of ``cycles`` (``threads=None``: adaptive, see module doc)."""
    if threads is not None:
        return max(1, min(int(threads), cycles))
    if cycles < PARALLEL_MIN_CYCLES or multiprocessing.parent_process() is not None:
        return 1
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cpus = os.cpu_count() or 1
    try:  # a machine already busy gains nothing from more threads
        idle = cpus - os.getloadavg()[0]
    except OSError:
        idle = cpus
    return max(1, min(MAX_THREADS, cpus, int(idle + 1.0)))


def prepare_compiled(est: Any) -> None:
    """Load (on a machine's first run: compile) the estimator's kernel now, once a
    process, so that no estimate's time includes it; announced when it takes longer than
    a cache load (:mod:`radar_ego_env.compilation`). ``est``: the estimator
    being constructed (its settings, mounts and position ids; not its random stream)."""
    global _prepared
    if _prepared:
        return
    with _compile_lock:  # threads constructing estimators at once wait for one compile
        if _prepared:
            return
        mounts, position_id = est.mount_array, est.position_ids
        # a cycle of the types every estimate passes (the kernel's one signature)
        sensor = np.zeros((1, 4), dtype=np.int64)
        azimuth = np.linspace(-0.3, 0.3, 4)[None]
        radial_velocity = np.full((1, 4), -10.0)
        keys = np.zeros(1, dtype=np.uint64)
        run = compiled_module().run_cycles
        with announce_compilation("the estimator kernels") as timer:
            run_compiled_arrays(
                est, mounts, position_id, sensor, azimuth, radial_velocity, None, keys
            )
            if run.stats.cache_path is not None:  # else no cache: judged by the time taken
                timer.compiled = sum(run.stats.cache_misses.values()) > 0
        _prepared = True


def thread_pool(threads: int) -> ThreadPoolExecutor:
    """A process-wide pool of ``threads`` workers (re-created after ``fork``)."""
    global _pool
    with _lock:
        pid = os.getpid()
        if _pool is None or _pool[0] != pid or _pool[1] < threads:
            _pool = (pid, threads, ThreadPoolExecutor(threads, thread_name_prefix="radar-ego"))
        return _pool[2]


def kernel_parameters(est: Any) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """The compiled kernels' ``fparams`` (8 floats) and ``iparams`` (10 ints) of estimator
    ``est`` (layout: :func:`radar_ego_env.estimation._compiled.run_cycles`); made once
    per distinct setting (shared, treat as read-only)."""
    return _parameter_arrays(
        est.sigma_azimuth,
        est.sigma_velocity,
        est.inlier_threshold,
        est.success_probability,
        est.odr_tolerance,
        est.dof,
        est.odr_max_iterations,
        est.max_iterations,
        est.solver,
        est.outlier_rejection,
        est.em_iterations,
        est.min_inliers,
        est.standstill_detection,
    )


@functools.lru_cache(maxsize=256)
def _parameter_arrays(
    sigma_azimuth: float,
    sigma_velocity: float,
    inlier_threshold: float,
    success_probability: float,
    odr_tolerance: float,
    dof: int,
    odr_max_iterations: int,
    max_iterations: int,
    solver: str,
    outlier_rejection: bool,
    em_iterations: int,
    min_inliers: int,
    standstill_detection: bool,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    fparams = np.array(
        [
            sigma_azimuth**2,
            sigma_velocity**2,
            inlier_threshold**2,
            np.log1p(-success_probability),
            odr_tolerance**2,
            STANDSTILL_CHI2[dof],
            STANDSTILL_FRACTION,
            sigma_velocity,
        ]
    )
    iparams = np.array(
        [
            odr_max_iterations,
            LO_STEPS,
            CHUNK,
            max_iterations,
            dof,
            _SOLVER_CODES[solver],
            outlier_rejection,
            em_iterations,
            min_inliers,
            standstill_detection,
        ],
        dtype=np.int64,
    )
    return fparams, iparams


def _kernel_array(a: NDArray[Any], dtype: type) -> NDArray[Any]:
    """``a`` as the kernel's one argument type: C-contiguous, writeable (numba compiles
    read-only arrays as a type of their own: a second copy of the whole kernel)."""
    a = np.ascontiguousarray(a, dtype=dtype)
    return a if a.flags.writeable else a.copy()


def run_compiled_arrays(
    est: Any,
    mounts: NDArray[np.float64],
    position_id: NDArray[np.int64],
    sensor: NDArray[np.int64],
    azimuth: NDArray[np.float64],
    radial_velocity: NDArray[np.float64],
    usable: NDArray[np.bool_] | None,
    keys: NDArray[np.uint64],
    trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.float64], NDArray[np.int64]]:
    """The compiled kernel's raw outputs (``out_state``, ``out_stationary``,
    ``out_residuals``, ``out_int`` of :func:`~radar_ego_env.estimation._compiled.run_cycles`)
    for ``(B, N)`` validated cycles of estimator ``est`` (its ``(M, 3)`` mounts and
    ``(M,)`` radar position ids beside it), one RANSAC key a cycle (``usable`` None:
    every finite detection is usable); ``trig``: the cosines and sines of the
    vehicle-frame azimuths if precomputed (:meth:`EgoMotionEstimator.prepare`), else the
    kernel computes them."""
    batch, n = azimuth.shape
    fparams, iparams = kernel_parameters(est)
    if trig is None:
        trig_cos = trig_sin = _NO_TRIG
    else:
        trig_cos, trig_sin = _kernel_array(trig[0], np.float64), _kernel_array(trig[1], np.float64)
    args = (
        mounts,
        position_id,
        _kernel_array(sensor, np.int64),
        _kernel_array(azimuth, np.float64),
        _kernel_array(radial_velocity, np.float64),
        _ALL_USABLE if usable is None else _kernel_array(usable, np.bool_),
        keys,
        trig_cos,
        trig_sin,
        fparams,
        iparams,
    )
    floats = np.empty((batch, 12))
    stationary = np.empty((batch, n), dtype=bool)
    residuals = np.empty((batch, n))
    ints = np.empty((batch, 6), dtype=np.int64)
    outs = (floats, stationary, residuals, ints)
    run = compiled_module().run_cycles
    threads = resolve_threads(est.threads, batch) if batch > 1 else 1
    if threads == 1:
        run(0, batch, *args, *outs)
    else:
        bounds = np.linspace(0, batch, threads + 1).astype(int)
        pool = thread_pool(threads)
        jobs = [pool.submit(run, lo, hi, *args, *outs) for lo, hi in pairwise(bounds)]
        for job in jobs:
            job.result()
    return outs


def estimate_single(
    est: Any,
    sensor: NDArray[np.integer],
    azimuth: NDArray[np.float64],
    radial_velocity: NDArray[np.float64],
    keys: NDArray[np.uint64],
) -> EgoMotionResult:
    """``EgoMotionEstimator.estimate`` of one cycle of checked 1-D arrays (valid sensor
    indices, float64) in the compiled kernel, its RANSAC key drawn: the result is made
    straight from the kernel's output arrays (a single estimate is mostly the Python
    around the kernel, so this is kept lean)."""
    floats, stationary, residuals, ints = run_compiled_arrays(
        est,
        est.mount_array,
        est.position_ids,
        sensor[None],
        azimuth[None],
        radial_velocity[None],
        None,
        keys,
    )
    for out in (floats, stationary, residuals):
        out.flags.writeable = False  # and so are the result's views of them
    counts = ints[0].tolist()
    n_inliers, n_detections, ransac_iterations, solver_iterations, code, still = counts
    return _trusted_result(
        state=floats[0, :3],
        covariance=floats[0, 3:].reshape(3, 3),
        stationary=stationary[0],
        valid=code == 0,
        reason=status_reason(code, est.dof, n_detections, n_inliers, est.min_inliers),
        residuals=residuals[0],
        n_inliers=n_inliers,
        n_detections=n_detections,
        ransac_iterations=ransac_iterations,
        solver_iterations=solver_iterations,
        dof=est.dof,
        solver=est.solver,
        status=_STATUS[code],
        standstill=bool(still),
        kernel=est.kernel,
    )


def run_compiled(
    est: Any,
    mounts: NDArray[np.float64],
    position_id: NDArray[np.int64],
    sensor: NDArray[np.int64],
    azimuth: NDArray[np.float64],
    radial_velocity: NDArray[np.float64],
    usable: NDArray[np.bool_] | None,
    keys: NDArray[np.uint64],
    trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> BlockEstimate:
    """``EgoMotionEstimator._estimate_block`` in the compiled kernel: ``(B, N)`` validated
    cycles of estimator ``est`` (arguments of :func:`run_compiled_arrays`)."""
    batch = azimuth.shape[0]
    floats, stationary, residuals, ints = run_compiled_arrays(
        est, mounts, position_id, sensor, azimuth, radial_velocity, usable, keys, trig
    )
    state, cov = floats[:, :3], floats[:, 3:].reshape(batch, 3, 3)
    status = ints[:, 4]
    return BlockEstimate(
        state=state,
        covariance=cov,
        stationary=stationary,
        valid=status == 0,
        status=status,
        residuals=residuals,
        n_inliers=ints[:, 0],
        n_detections=ints[:, 1],
        ransac_iterations=ints[:, 2],
        solver_iterations=ints[:, 3],
        standstill=ints[:, 5].astype(bool),
    )
