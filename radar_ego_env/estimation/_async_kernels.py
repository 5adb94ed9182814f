"""The asynchronous filter's loop (:mod:`radar_ego_env.estimation.async_filter`).

Written once in plain loops over small arrays and compiled by numba (``cache=True``:
once per machine): :func:`run_filter_compiled`; :func:`run_filter_python` runs the outer
loop in Python (with ``kernel="numpy"``; the same results). State ``x`` (n,),
covariance ``p`` (n, n), per fit ``h`` (2, n), ``z`` (2,), ``r`` (2, 2).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from radar_ego_env.compilation import announce_compilation

__all__ = [
    "jump_in_place",
    "predict_in_place",
    "prepare_compiled",
    "run_filter_compiled",
    "run_filter_python",
]


def _predict(x, p, dt, model, q2, dof):
    """In place: propagate ``x``, ``p`` by ``dt`` s (model 0 random walk, 1 const. accel.)."""
    if dt <= 0.0:
        return
    if model == 0:
        for i in range(dof):
            p[i, i] += q2[i] * dt
        return
    n = 2 * dof
    for i in range(dof):  # x <- F x, P <- F P F^T, F = [[I, dt I], [0, I]]
        x[i] += dt * x[dof + i]
    for i in range(n):
        for k in range(dof):
            p[i, k] += dt * p[i, dof + k]
    for k in range(n):
        for i in range(dof):
            p[i, k] += dt * p[dof + i, k]
    for i in range(dof):
        a, b, c = dt**3 / 3.0, dt**2 / 2.0, dt
        p[i, i] += q2[i] * a
        p[i, dof + i] += q2[i] * b
        p[dof + i, i] += q2[i] * b
        p[dof + i, dof + i] += q2[i] * c


def _jump(p, variances):
    """In place: add ``variances`` (d,) to the motion's diagonal (a piecewise-constant
    motion's jump at a change)."""
    for i in range(variances.shape[0]):
        p[i, i] += variances[i]


def _update(x, p, h, z, r, gate, force, fade):
    """In place: Kalman update (Joseph form) with ``z = h x + e``, ``e ~ N(0, r)``.

    An innovation beyond ``gate`` but within ``fade * gate`` (squared Mahalanobis
    distance ``d2``) says the motion changed faster than the process model allows: the
    prediction's covariance is scaled by ``d2 / gate`` (fading memory) before the update.
    Returns ``d2`` (before any scaling) and whether the update was applied (``<= gate``,
    faded, or ``force``)."""
    n = x.shape[0]
    ph = np.zeros((n, 2))  # P H^T
    for i in range(n):
        for m in range(2):
            acc = 0.0
            for k in range(n):
                acc += p[i, k] * h[m, k]
            ph[i, m] = acc
    s = np.zeros((2, 2))
    nu = np.zeros(2)
    for m in range(2):
        acc = 0.0
        for k in range(n):
            acc += h[m, k] * x[k]
        nu[m] = z[m] - acc
        for l2 in range(2):
            acc = r[m, l2]
            for k in range(n):
                acc += h[m, k] * ph[k, l2]
            s[m, l2] = acc
    det = s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]
    if not det > 0.0:
        return np.inf, False
    si00, si01, si10, si11 = s[1, 1] / det, -s[0, 1] / det, -s[1, 0] / det, s[0, 0] / det
    d2 = nu[0] * (si00 * nu[0] + si01 * nu[1]) + nu[1] * (si10 * nu[0] + si11 * nu[1])
    if d2 > gate and not force:
        if not d2 <= fade * gate:
            return d2, False
        alpha = d2 / gate  # fading memory: the prediction was too confident
        for i in range(n):
            for j in range(n):
                p[i, j] *= alpha
            for m in range(2):
                ph[i, m] *= alpha
        for m in range(2):
            for l2 in range(2):
                s[m, l2] = alpha * (s[m, l2] - r[m, l2]) + r[m, l2]
        det = s[0, 0] * s[1, 1] - s[0, 1] * s[1, 0]
        si00, si01, si10, si11 = s[1, 1] / det, -s[0, 1] / det, -s[1, 0] / det, s[0, 0] / det
    k = np.zeros((n, 2))
    for i in range(n):
        k[i, 0] = ph[i, 0] * si00 + ph[i, 1] * si10
        k[i, 1] = ph[i, 0] * si01 + ph[i, 1] * si11
    for i in range(n):
        x[i] += k[i, 0] * nu[0] + k[i, 1] * nu[1]
    a = np.eye(n)  # I - K H
    for i in range(n):
        for j in range(n):
            a[i, j] -= k[i, 0] * h[0, j] + k[i, 1] * h[1, j]
    ap = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += a[i, m] * p[m, j]
            ap[i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for m in range(n):
                acc += ap[i, m] * a[j, m]
            for m in range(2):
                for l2 in range(2):
                    acc += k[i, m] * r[m, l2] * k[j, l2]
            p[i, j] = acc
    for i in range(n):  # exact symmetry
        for j in range(i + 1, n):
            v = 0.5 * (p[i, j] + p[j, i])
            p[i, j] = v
            p[j, i] = v
    return d2, True


def _guided_fit(x, p, h, cs, vd, use, params, z, r, mask):
    """Refit one radar's detections consistent with the prediction (after a rejected or
    failed fit): inliers within ``params[2]`` (squared gate, in sigmas) of the predicted
    velocity given its covariance, weighted LSQ, inliers re-selected once at that fit.
    Writes ``z`` (2,), ``r`` (2, 2) and ``mask`` (N,); returns success."""
    n = x.shape[0]
    var_v, var_t, gate2, min_inliers = params[0], params[1], params[2], params[3]
    u = np.zeros(2)
    pu = np.zeros((2, 2))
    for m in range(2):
        for k in range(n):
            u[m] += h[m, k] * x[k]
    for m in range(2):
        for l2 in range(2):
            acc = 0.0
            for a in range(n):
                for b in range(n):
                    acc += h[m, a] * p[a, b] * h[l2, b]
            pu[m, l2] = acc
    for rounds in range(2):
        a00 = a01 = a11 = b0 = b1 = 0.0
        count = 0
        for i in range(vd.shape[0]):
            mask[i] = False
            if not use[i]:
                continue
            c, sn = cs[i, 0], cs[i, 1]
            e = vd[i] + u[0] * c + u[1] * sn
            g = u[1] * c - u[0] * sn
            var = var_v + g * g * var_t
            spread = var
            if rounds == 0:
                spread += c * c * pu[0, 0] + 2.0 * c * sn * pu[0, 1] + sn * sn * pu[1, 1]
            if e * e > gate2 * spread:
                continue
            mask[i] = True
            count += 1
            a00 += c * c / var
            a01 += c * sn / var
            a11 += sn * sn / var
            b0 -= c * vd[i] / var
            b1 -= sn * vd[i] / var
        det = a00 * a11 - a01 * a01
        if count < min_inliers or not det > 1e-12 * (a00 + a11) ** 2:
            return False
        r[0, 0], r[0, 1], r[1, 0], r[1, 1] = a11 / det, -a01 / det, -a01 / det, a00 / det
        z[0] = r[0, 0] * b0 + r[0, 1] * b1
        z[1] = r[1, 0] * b0 + r[1, 1] * b1
        u[0], u[1] = z[0], z[1]
    return True


def _run(
    dt,
    h,
    z,
    r,
    fit_ok,
    cs,
    vd,
    use,
    params,
    x,
    p,
    model,
    q2,
    dof,
    gate,
    max_rej,
    rejected,
    out,
    masks,
    xc,
    pc,
    p0,
    jumps,
):
    """The filter over ``P`` fits in order (each propagated by ``dt`` (P,) s, then by the
    jump variances ``jumps`` (P, d) on the motion's diagonal); ``out`` ``(P, 3 + n +
    n*n)``: applied, d2, guided, x, P (after a rejected fit: the prediction, its
    covariance plus ``d d^T``, ``d`` the candidate track's state minus it); ``masks``
    ``(P, N)`` the guided refits' inliers.

    ``xc`` (n,), ``pc`` (n, n): the candidate track started by the rejected fits (see
    :func:`_candidate`; carried from batch to batch, valid while ``rejected > 0``); ``p0``
    (n, n) the prior's covariance it starts from. Returns the count of rejections in a
    row after the last fit."""
    n = x.shape[0]
    zg = np.zeros(2)
    rg = np.zeros((2, 2))
    for b in range(dt.shape[0]):
        _predict(x, p, dt[b], model, q2, dof)
        _jump(p, jumps[b])
        if rejected > 0:
            _predict(xc, pc, dt[b], model, q2, dof)
            _jump(pc, jumps[b])
        applied = False
        guided = False
        d2 = np.nan
        # params[5] > 0: the refit on the detections consistent with the prediction before
        # fading (a fit beyond the gate is first taken for outliers, then for a change)
        fade = 0.0 if params[5] > 0.0 else params[4]
        if fit_ok[b]:
            d2, applied = _update(x, p, h[b], z[b], r[b], gate, False, fade)
        if not applied and _guided_fit(x, p, h[b], cs[b], vd[b], use[b], params, zg, rg, masks[b]):
            d2, applied = _update(x, p, h[b], zg, rg, gate, False, fade)
            guided = applied
        if not applied and fit_ok[b] and params[5] > 0.0:
            d2, applied = _update(x, p, h[b], z[b], r[b], gate, False, params[4])
        if not applied and fit_ok[b]:  # a rejected fit: on the candidate track
            _candidate(x, xc, pc, p0, h[b], z[b], r[b], gate, rejected == 0)
            if rejected >= max_rej:  # re-acquired: the candidate replaces the track
                for i in range(n):
                    x[i] = xc[i]
                    for j in range(n):
                        p[i, j] = pc[i, j]
                applied = True
        # a refit on the detections the prediction selected agrees with it by construction:
        # it neither confirms the track nor refutes it, so the rejections in a row go on
        # across it (else detections that happen to fit a wrong track, a few in one cycle,
        # would keep the consistent fits of the other radars from re-acquiring)
        if fit_ok[b] and not guided:
            rejected = 0 if applied else rejected + 1
        out[b, 0] = 1.0 if applied else 0.0
        out[b, 1] = d2
        out[b, 2] = 1.0 if guided else 0.0
        widen = rejected > 0  # the held prediction's covariance admits the candidate's change
        for i in range(n):
            out[b, 3 + i] = x[i]
            for j in range(n):
                spread = (xc[i] - x[i]) * (xc[j] - x[j]) if widen else 0.0
                out[b, 3 + n + i * n + j] = p[i, j] + spread
    return rejected


def _candidate(x, xc, pc, p0, h, z, r, gate, start):
    """In place: update the candidate track ``xc``, ``pc`` with a fit the track rejected.

    The rejected fits start a second track (track re-initiation): from the track's
    prediction ``x`` with the prior's covariance ``p0`` (as after a reset, so the fits
    alone determine it), updated by each further rejected fit that is consistent with
    it (``gate``, no fading); a fit that is not restarts it. ``start``: the first
    rejected fit in a row."""
    n = x.shape[0]
    for attempt in range(2):
        if start or attempt == 1:
            for i in range(n):
                xc[i] = x[i]
                for j in range(n):
                    pc[i, j] = p0[i, j]
        _d2, ok = _update(xc, pc, h, z, r, gate, False, 0.0)
        if ok or start or attempt == 1:
            return


run_filter_python = _run  # the loop in Python (its helpers compiled when numba imports)

try:
    import numba
except ImportError:  # pragma: no cover - numba is a core dependency
    run_filter_compiled = _run
else:
    # the estimator's and the radar's flags (error_model="numpy": no division checks):
    # numba compiles the NumPy functions a kernel calls once per set of flags, so a
    # second set would compile each of them again
    _jit = numba.njit(cache=True, nogil=True, error_model="numpy")
    _predict, _update, _guided_fit = _jit(_predict), _jit(_update), _jit(_guided_fit)
    _jump = _jit(_jump)
    _candidate = _jit(_candidate)
    run_filter_compiled = _jit(_run)

predict_in_place = _predict  # one propagation, for a predict without an update
jump_in_place = _jump  # and its jump

_prepared = False  # prepare_compiled ran in this process


def prepare_compiled(
    n: int, dof: int, model: int, kernel: str = "numba", also: Sequence[Callable[[], Any]] = ()
) -> None:
    """Load (on a machine's first run: compile) :func:`run_filter_compiled` and its
    helpers now, once a process, so that no timed push includes it; announced as "the
    filter kernels" when it compiles (:mod:`radar_ego_env.compilation`). One call on a
    single fit of a state of ``n`` (``dof``, process model ``model``) with the argument
    types of every push (C-contiguous float64 and bool arrays, Python scalars: the
    kernels' one specialisation, whatever ``n``); nothing for ``kernel="numpy"``. ``also``:
    the filter's other kernels, each a call that warms one and returns its dispatcher."""
    global _prepared
    if _prepared or kernel != "numba" or run_filter_compiled is _run:
        return
    p0 = np.eye(n)
    kernels = [run_filter_compiled, _predict, _update, _guided_fit, _candidate, _jump]
    with announce_compilation("the filter kernels") as timer:
        kernels += [warm() for warm in also]  # the filter's other kernels, warmed here too
        run_filter_compiled(
            np.zeros(1), np.zeros((1, 2, n)), np.zeros((1, 2)), np.zeros((1, 2, 2)),
            np.zeros(1, dtype=bool), np.zeros((1, 1, 2)), np.zeros((1, 1)),
            np.zeros((1, 1), dtype=bool), np.zeros(6), np.zeros(n), p0.copy(), int(model),
            np.zeros(dof), int(dof), 1.0, 1, 0, np.zeros((1, 3 + n + n * n)),
            np.zeros((1, 1), dtype=bool), np.zeros(n), np.zeros((n, n)), p0,
            np.zeros((1, dof)),
        )  # fmt: skip
        predict_in_place(np.zeros(n), p0.copy(), 1.0, int(model), np.zeros(dof), int(dof))
        jump_in_place(p0.copy(), np.zeros(dof))
        if run_filter_compiled.stats.cache_path is not None:  # else: judged by the time
            timer.compiled = any(sum(k.stats.cache_misses.values()) > 0 for k in kernels)
    _prepared = True
