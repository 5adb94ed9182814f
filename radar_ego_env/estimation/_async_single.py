"""The asynchronous filter's batch of one-radar cycles, in whole arrays.

:meth:`AsyncEgoMotionFilter.push_batch <radar_ego_env.estimation.async_filter.
AsyncEgoMotionFilter.push_batch>` splits each cycle by radar and collects the per-radar
results cycle by cycle. Unsynchronised radars deliver cycles of exactly one radar each
(the radar named in ``scanned``); for those the split is the identity and the inputs and
results are whole arrays: :func:`stack_single_radar` is the split and
``stack_cycles`` at once, :func:`collect_single_radar` the per-cycle collection, with the
same values (tested against the general path). The collection's arithmetic is written
once more in plain loops, compiled by numba (:func:`result_rows`), with the same values
as the NumPy one (tested); ``collect_single_radar(..., compiled=True)`` uses it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.estimator import MAX_CHECKED_CYCLES

__all__ = [
    "collect_single_radar",
    "fit_one_radar",
    "fit_reason",
    "loop_parameters",
    "result_rows",
    "stack_single_radar",
    "warm_result_rows",
]


@functools.lru_cache(maxsize=64)
def loop_parameters(
    sigma_velocity: float,
    sigma_azimuth: float,
    inlier_threshold: float,
    min_inliers: int,
    fade: float,
    refit_before_fading: bool,
) -> NDArray[np.float64]:
    """The filter loop's ``params`` (:func:`~radar_ego_env.estimation._async_kernels.
    run_filter_compiled`), made once per distinct setting (shared: treat as read-only;
    writeable, the kernel's one argument type)."""
    params = np.array(
        [
            sigma_velocity**2,
            sigma_azimuth**2,
            inlier_threshold**2,
            min_inliers,
            fade,
            float(refit_before_fading),  # refit before fading
        ],
        dtype=float,
    )
    return params


def stack_single_radar(
    sensors: Sequence[Any],
    azimuths: Sequence[Any],
    radial_velocities: Sequence[Any],
    scanned: Sequence[Sequence[int]] | None,
    n_mounts: int,
) -> tuple[list[tuple[int, int]], NDArray[np.intp], tuple[NDArray, ...]] | None:
    """``(parts, sizes, stacked)`` when every cycle is one radar's, else ``None``.

    One radar's cycle: ``scanned[b]`` names one radar and every detection is that radar's
    (or there is none); 1-D arrays, integer sensor indices, float64 azimuths and radial
    velocities (so nothing is converted). ``stacked`` is what ``stack_cycles`` gives for
    the cycles (``sensor, azimuth, radial_velocity, mask``, ``(B, N)``). ``None`` sends
    the batch through the general path (which also raises the errors).
    """
    if scanned is None or not scanned:
        return None
    radars = []
    for one in scanned:
        if len(one) != 1:
            return None
        radars.append(int(one[0]))
    sizes = []
    for s, a, v in zip(sensors, azimuths, radial_velocities, strict=True):
        if not (
            type(s) is np.ndarray
            and type(a) is np.ndarray
            and type(v) is np.ndarray
            and s.ndim == 1
            and s.shape == a.shape == v.shape
            and s.dtype.kind in "iu"
            and a.dtype == np.float64
            and v.dtype == np.float64
        ):
            return None
        sizes.append(s.shape[0])
    if min(radars) < 0 or max(radars) >= n_mounts:
        return None
    count = len(sizes)
    width = max(sizes)
    sizes_array = np.array(sizes, dtype=np.intp)
    mask = np.arange(width) < sizes_array[:, None]
    sensor = np.zeros((count, width), dtype=np.int64)
    azimuth = np.zeros((count, width))
    radial = np.zeros((count, width))
    if width:
        sensor[mask] = np.concatenate(sensors)
        if not (sensor == np.array(radars)[:, None])[mask].all():  # each cycle its radar's
            return None
        azimuth[mask] = np.concatenate(azimuths)
        radial[mask] = np.concatenate(radial_velocities)
    parts = list(zip(range(count), radars, strict=True))
    return parts, sizes_array, (sensor, azimuth, radial, mask)


def fit_one_radar(
    estimator: Any, stacked: tuple[NDArray, ...]
) -> tuple[Any, tuple[NDArray, NDArray, NDArray] | None]:
    """The per-radar fits of one-radar cycles (``stacked``: their ``(B, N)`` arrays from
    :func:`stack_single_radar`) and the ``(usable, cos, sin)`` of their detections that
    the fits used.

    ``estimator.prepare`` and ``estimate_prepared`` done with the arrays made here (the
    same values, :meth:`~radar_ego_env.estimation.EgoMotionEstimator.estimate_checked`);
    a batch that method does not take goes through ``estimate_batch`` (``trig`` None).
    """
    sensor, azimuth, radial, mask = stacked
    with np.errstate(invalid="ignore", divide="ignore"):
        if not 0 < azimuth.shape[0] <= MAX_CHECKED_CYCLES or azimuth.shape[1] == 0:
            return estimator.estimate_batch(*stacked), None
        usable = mask & np.isfinite(azimuth) & np.isfinite(radial)
        theta = np.where(usable, estimator.mount_array[sensor, 2] + azimuth, 0.0)
        cos, sin = np.cos(theta), np.sin(theta)
        fits = estimator.estimate_checked(sensor, azimuth, radial, usable, cos, sin)
    return fits, (usable, cos, sin)


def fit_reason(estimator: Any, fits: Any) -> Callable[[int], str]:
    """``k -> str``: the sentence of fit ``k`` (one that failed) of ``fits``."""
    if hasattr(fits, "reason"):
        return fits.reason.__getitem__
    status, n_det, n_in = fits.status, fits.n_detections, fits.n_inliers
    return lambda k: estimator.status_reason(int(status[k]), int(n_det[k]), int(n_in[k]))


def collect_single_radar(
    times: NDArray[np.float64],
    sizes: NDArray[np.intp],
    fits: Any,
    out: NDArray[np.float64],
    guided: NDArray[np.bool_],
    *,
    n: int,
    dof: int,
    prior_variances: NDArray[np.float64],
    observed: bool,
    ratio: float,
    codes: tuple[int, int],
    fit_reason: Callable[[int], str],
    compiled: bool = False,
) -> tuple[dict[str, Any], bool]:
    """The per-cycle results of one-radar cycles (part ``k`` is cycle ``k``).

    Returns the fields of :class:`AsyncFilterResult` and the latched ``observed`` flag.
    ``codes`` is ``(innovation gate, unobservable)`` status; ``fit_reason(k)`` the
    sentence of fit ``k`` that failed; ``compiled``: the arithmetic in
    :func:`result_rows_compiled` (the same values).
    """
    gated, unobservable = codes
    count = len(times)
    if compiled:
        rows = result_rows_compiled(
            out, guided, np.asarray(fits.stationary, bool).reshape(guided.shape),
            np.asarray(fits.valid, bool), np.ascontiguousarray(fits.status, np.int64), sizes,
            n, dof, prior_variances, observed, ratio, gated, unobservable,
        )  # fmt: skip
        state, cov, chosen, n_inliers, valid, status, accepted, observed = rows
        return _fields(times, sizes, out, fits, chosen, state, cov, valid, status,
                       accepted, n_inliers, gated, fit_reason), observed  # fmt: skip

    x_all = out[:, 3 : 3 + n]
    p_all = out[:, 3 + n :].reshape(-1, n, n)
    if dof == 3:  # the motion part as it is
        state, cov = x_all[:, :3].copy(), p_all[:, :3, :3].copy()
    else:  # vy row and column zero
        state = np.zeros((count, 3))
        cov = np.zeros((count, 3, 3))
        state[:, :dof] = x_all[:, :dof]
        cov[:, :dof, :dof] = p_all[:, :dof, :dof]
    accepted = out[:, 0] > 0
    within = np.arange(guided.shape[1]) < sizes[:, None]
    fit_masks = np.asarray(fits.stationary, bool).reshape(guided.shape)
    chosen = np.where((out[:, 2] > 0)[:, None], guided, fit_masks)
    chosen &= within
    chosen &= accepted[:, None]
    n_inliers = np.count_nonzero(chosen, axis=1).astype(np.int64)
    masks = tuple(chosen[b, :size].copy() for b, size in enumerate(sizes.tolist()))
    fit_status = np.asarray(fits.status, dtype=np.int64)
    code = np.where(np.asarray(fits.valid, bool), gated, fit_status)
    variance_ratio = np.diagonal(p_all[:, :dof, :dof], axis1=1, axis2=2) / prior_variances
    determined = np.all(variance_ratio <= ratio, axis=1)
    observable = np.logical_or.accumulate(determined) | observed
    if count:
        observed = bool(observable[-1])
    valid = accepted & observable
    status = np.where(accepted, np.where(observable, 0, unobservable), code).astype(np.int64)
    reasons = _reasons(valid, accepted, code == gated, fit_reason)
    fields = {
        "time": times.copy(),
        "state": state,
        "covariance": cov,
        "stationary": masks,
        "valid": valid,
        "status": status,
        "reason": reasons,
        "innovation": out[:, 1].copy(),
        "n_inliers": n_inliers,
    }
    return fields, observed


def _reasons(valid, accepted, gated, fit_reason) -> tuple[str, ...]:
    """Each cycle's sentence (``gated``: the cycle's fit was rejected by the gate)."""
    reasons = []
    for b, (ok, took, shut) in enumerate(
        zip(valid.tolist(), accepted.tolist(), gated.tolist(), strict=True)
    ):
        if ok:
            reasons.append("ok")
        elif took:
            reasons.append("a direction of the motion is not yet determined by the radars")
        elif shut:
            reasons.append("the radar's fit is inconsistent with the prediction (innovation gate)")
        else:
            reasons.append(str(fit_reason(b)))
    return tuple(reasons)


def _fields(times, sizes, out, fits, chosen, state, cov, valid, status, accepted, n_inliers,
            gated, fit_reason) -> dict[str, Any]:  # fmt: skip
    """The fields of :class:`AsyncFilterResult` from :func:`result_rows`' arrays."""
    shut = ~accepted & (status == gated)
    return {
        "time": times.copy(),
        "state": state,
        "covariance": cov,
        # rows of this push's own array (the masks do not overlap): no copy each
        "stationary": tuple(chosen[b, :size] for b, size in enumerate(sizes.tolist())),
        "valid": valid,
        "status": status,
        "reason": _reasons(valid, accepted, shut, fit_reason),
        "innovation": out[:, 1].copy(),
        "n_inliers": n_inliers,
    }


def result_rows(
    out, guided, fit_stationary, fit_valid, fit_status, sizes, n, dof, prior_variances,
    observed, ratio, gated, unobservable,
):  # fmt: skip
    """:func:`collect_single_radar`'s arithmetic in plain loops (compiled by numba).

    ``out`` ``(B, 3 + n + n * n)`` and ``guided`` ``(B, N)`` from the filter's loop,
    the fits' ``(B, N)`` stationary masks, ``(B,)`` validity and status codes, each
    cycle's detection count. Returns ``state (B, 3)``, ``covariance (B, 3, 3)``, the
    chosen stationary masks ``(B, N)``, ``n_inliers``, ``valid``, ``status``, ``accepted``
    and the latched ``observed`` flag.
    """
    count, width = guided.shape
    state = np.zeros((count, 3))
    cov = np.zeros((count, 3, 3))
    chosen = np.zeros((count, width), dtype=np.bool_)
    n_inliers = np.zeros(count, dtype=np.int64)
    valid = np.zeros(count, dtype=np.bool_)
    status = np.zeros(count, dtype=np.int64)
    accepted = np.zeros(count, dtype=np.bool_)
    for b in range(count):
        for i in range(dof):
            state[b, i] = out[b, 3 + i]
            for j in range(dof):
                cov[b, i, j] = out[b, 3 + n + i * n + j]
        took = out[b, 0] > 0
        accepted[b] = took
        refit = out[b, 2] > 0
        inliers = 0
        if took:
            for i in range(min(sizes[b], width)):
                mask = guided[b, i] if refit else fit_stationary[b, i]
                chosen[b, i] = mask
                inliers += 1 if mask else 0
        n_inliers[b] = inliers
        determined = True
        for i in range(dof):
            if not out[b, 3 + n + i * n + i] / prior_variances[i] <= ratio:
                determined = False
        observed = observed or determined
        valid[b] = took and observed
        if took:
            status[b] = 0 if observed else unobservable
        else:
            status[b] = gated if fit_valid[b] else fit_status[b]
    return state, cov, chosen, n_inliers, valid, status, accepted, observed


try:
    import numba
except ImportError:  # pragma: no cover - numba is a core dependency
    result_rows_compiled = result_rows
else:
    # the flags of the filter's other kernels (their compiled NumPy functions are shared)
    result_rows_compiled = numba.njit(cache=True, nogil=True, error_model="numpy")(result_rows)


def warm_result_rows(n: int, dof: int, prior_variances: NDArray[np.float64]) -> Any:
    """Load (on a machine's first run: compile) :func:`result_rows_compiled` with the
    argument types of :func:`collect_single_radar`'s call (``prior_variances`` as the
    filter passes it); returns the dispatcher (its ``stats`` say whether it compiled)."""
    out = np.zeros((1, 3 + n + n * n))
    result_rows_compiled(
        out, np.zeros((1, 1), bool), np.zeros((1, 1), bool), np.zeros(1, bool),
        np.zeros(1, np.int64), np.zeros(1, np.intp), n, dof, prior_variances, False, 1.0, 1, 2,
    )  # fmt: skip
    return result_rows_compiled
