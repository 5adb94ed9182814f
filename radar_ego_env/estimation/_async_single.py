"""The asynchronous filter's batch of one-radar cycles, in whole arrays.

:meth:`AsyncEgoMotionFilter.push_batch <radar_ego_env.estimation.async_filter.
AsyncEgoMotionFilter.push_batch>` splits each cycle by radar and collects the per-radar
results cycle by cycle. Unsynchronised radars deliver cycles of exactly one radar each
(the radar named in ``scanned``); for those the split is the identity and the inputs and
results are whole arrays: :func:`stack_single_radar` is the split and
``stack_cycles`` at once, :func:`collect_single_radar` the per-cycle collection, with the
same values (tested against the general path).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["collect_single_radar", "stack_single_radar"]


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
) -> tuple[dict[str, Any], bool]:
    """The per-cycle results of one-radar cycles (part ``k`` is cycle ``k``).

    Returns the fields of :class:`AsyncFilterResult` and the latched ``observed`` flag.
    ``codes`` is ``(innovation gate, unobservable)`` status; ``fit_reason(k)`` the
    sentence of fit ``k`` that failed.
    """
    gated, unobservable = codes
    count = len(times)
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
    reasons = []
    for b, (ok, took) in enumerate(zip(valid.tolist(), accepted.tolist(), strict=True)):
        if ok:
            reasons.append("ok")
        elif took:
            reasons.append("a direction of the motion is not yet determined by the radars")
        elif code[b] == gated:
            reasons.append("the radar's fit is inconsistent with the prediction (innovation gate)")
        else:
            reasons.append(str(fit_reason(b)))
    fields = {
        "time": times.copy(),
        "state": state,
        "covariance": cov,
        "stationary": masks,
        "valid": valid,
        "status": status,
        "reason": tuple(reasons),
        "innovation": out[:, 1].copy(),
        "n_inliers": n_inliers,
    }
    return fields, observed
