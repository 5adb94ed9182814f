"""The estimator's compiled path: one radar cycle at a time in numba.

A line-by-line mirror of the NumPy reference (``ransac.py``, ``solvers.py`` and
``EgoMotionEstimator._estimate_block``): the same minimal samples from the same uniform
numbers, the same chunked adaptive stopping, LO refits, EM and Gauss-Newton steps, so
both paths give the same draws, the same inliers and states that agree to rounding
(tests/estimation/test_kernels.py). The measurement model (rows, gradients, effective
variances, the EM E-step) comes from :mod:`radar_ego_env.estimation.model`, compiled
here for scalars. Two differences in arithmetic only: minimal samples are solved by
Cramer's rule instead of LAPACK, and ODR rotates each azimuth's cos/sin by its small
update instead of calling libm's trig functions (exact to ~1e-16 for updates below
0.05 rad, libm above).

Kernels use ``error_model="numpy"`` (no division checks, so loops vectorise),
``nogil=True`` (threads can share a batch) and ``cache=True`` (compiled once per
machine; numba falls back to ``NUMBA_CACHE_DIR`` or a user cache directory when the
package directory is read-only).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from radar_ego_env.estimation import ransac
from radar_ego_env.estimation._compiled_fits import (
    FAST_MATH,
    _copy,
    _fill,
    fit_lsq,
    fit_odr,
    fit_wlsq,
    grad_coef,
    gradient,
    lsq,
    posterior,
    residual,
    variance,
    yaw_coef,
)

__all__ = ["run_cycles"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}

_uniform = numba.njit(**_JIT)(ransac.hypothesis_uniforms)

MIN_DET = 1e-8  # ransac.MINIMAL_SAMPLE_MIN_DET


@numba.njit(**_JIT, fastmath=FAST_MATH)
def _msac(c, sn, d0, gy, vd, n, s0, s1, s2, var_t, var_v, t2):
    """MSAC loss of one state (``ransac._msac``)."""
    loss = 0.0
    for i in range(n):
        e = residual(vd[i], d0[i], c[i], sn[i], s0, s1, s2)
        g = gradient(gy[i], c[i], sn[i], s0, s1, s2)
        z = (e * e) / variance(g, var_t, var_v)
        loss += min(z, t2)
    return loss


@numba.njit(**_JIT)
def _consensus(c, sn, d0, gy, vd, n, s, var_t, var_v, t2, out):
    """``z <= t^2`` as 0/1 weights; returns their count."""
    count = 0
    for i in range(n):
        e = residual(vd[i], d0[i], c[i], sn[i], s[0], s[1], s[2])
        g = gradient(gy[i], c[i], sn[i], s[0], s[1], s[2])
        z = (e * e) / variance(g, var_t, var_v)
        inside = z <= t2
        out[i] = 1.0 if inside else 0.0
        count += inside
    return count


@numba.njit(**_JIT)
def _gate(c, sn, d0, gy, vd, n, s, var_t, var_v, t2, out):
    """``e^2 <= t^2 sigma_e^2`` (``ransac.gate``) as 0/1 weights; returns their count."""
    count = 0
    finite = np.isfinite(s[0] + s[1] + s[2])
    for i in range(n):
        if not finite:
            out[i] = 0.0
            continue
        e = residual(vd[i], d0[i], c[i], sn[i], s[0], s[1], s[2])
        g = gradient(gy[i], c[i], sn[i], s[0], s[1], s[2])
        inside = e * e <= t2 * variance(g, var_t, var_v)
        out[i] = 1.0 if inside else 0.0
        count += inside
    return count


@numba.njit(**_JIT)
def _positions(pid, w, n):
    """Distinct radar positions among the detections with ``w != 0`` (0, 1 or 2)."""
    first = -1
    for i in range(n):
        if w[i] != 0.0:
            if first < 0:
                first = pid[i]
            elif pid[i] != first:
                return 2
    return 0 if first < 0 else 1


@numba.njit(**_JIT)
def _ransac(
    c, sn, d0, gy, vd, pid, n, d, key, max_it, var_t, var_v, t2, log_fail, lo_steps, chunk, wk
):
    """``ransac.ransac`` for one cycle; the inliers go to ``wk[2]`` (0/1). Returns
    (found, hypotheses drawn, state (3,))."""
    rows = np.empty((3, 3))
    hyp = np.zeros(3)
    chunk_hyp = np.zeros(3)
    cand = np.zeros(3)
    best = np.full(3, math.nan)
    lo_state = np.zeros(3)
    h = np.zeros((3, 3))
    h_inv = np.zeros((3, 3))
    r = np.zeros(3)
    cons = wk[0]
    tmp = wk[1]
    inl = wk[2]
    _fill(inl, n, 0.0)
    best_loss = math.inf
    best_raw = math.inf
    best_count = 0
    drawn = 0
    if n < d + 1:
        return False, 0, best
    for start in range(0, max_it, chunk):
        stop = min(start + chunk, max_it)
        chunk_loss = math.inf
        for it in range(start, stop):
            # distinct indices: the j-th from n - j places, shifted past the earlier ones
            u0 = np.float64(_uniform(key, np.uint64(it * d + 1)))
            u1 = np.float64(_uniform(key, np.uint64(it * d + 2)))
            i1 = min(int(u0 * n), n - 1)
            i2 = min(int(u1 * (n - 1)), n - 2)
            i2 += i2 >= i1
            if d == 3:
                u2 = np.float64(_uniform(key, np.uint64(it * d + 3)))
                i3 = min(int(u2 * (n - 2)), n - 3)
                lo, hi = min(i1, i2), max(i1, i2)
                i3 += i3 >= lo
                i3 += i3 >= hi
                if pid[i1] == pid[i2] and pid[i2] == pid[i3]:
                    continue  # one radar position: 3-DOF is not determined
                for j, k in enumerate((i1, i2, i3)):
                    rows[j, 0], rows[j, 1], rows[j, 2] = d0[k], c[k], sn[k]
                    r[j] = -vd[k]
                m00, m01, m02 = rows[0, 0], rows[0, 1], rows[0, 2]
                m10, m11, m12 = rows[1, 0], rows[1, 1], rows[1, 2]
                m20, m21, m22 = rows[2, 0], rows[2, 1], rows[2, 2]
                k00 = m11 * m22 - m12 * m21
                k01 = m12 * m20 - m10 * m22
                k02 = m10 * m21 - m11 * m20
                det = m00 * k00 + m01 * k01 + m02 * k02
                if not abs(det) > MIN_DET:
                    continue
                b0, b1, b2 = r[0], r[1], r[2]
                hyp[0] = (
                    b0 * k00 + m01 * (m12 * b2 - b1 * m22) + m02 * (b1 * m21 - m11 * b2)
                ) / det
                hyp[1] = (
                    m00 * (b1 * m22 - m12 * b2) + b0 * k01 + m02 * (m10 * b2 - b1 * m20)
                ) / det
                hyp[2] = (
                    m00 * (m11 * b2 - b1 * m21) + m01 * (b1 * m20 - m10 * b2) + b0 * k02
                ) / det
            else:
                m00, m01, m10, m11 = d0[i1], c[i1], d0[i2], c[i2]
                det = m00 * m11 - m01 * m10
                if not abs(det) > MIN_DET:
                    continue
                b0, b1 = -vd[i1], -vd[i2]
                hyp[0] = (b0 * m11 - m01 * b1) / det
                hyp[1] = (m00 * b1 - b0 * m10) / det
                hyp[2] = 0.0
            loss = _msac(c, sn, d0, gy, vd, n, hyp[0], hyp[1], hyp[2], var_t, var_v, t2)
            if loss < chunk_loss:
                chunk_loss = loss
                _copy(hyp, chunk_hyp, 3)
        if chunk_loss < best_raw:  # a new best minimal sample: refine it (LO-RANSAC)
            best_raw = chunk_loss
            cand_loss = chunk_loss
            _copy(chunk_hyp, cand, 3)
            _consensus(c, sn, d0, gy, vd, n, cand, var_t, var_v, t2, cons)
            for _ in range(lo_steps):
                ok = lsq(c, sn, d0, vd, cons, n, d, h, h_inv, r, lo_state)
                if d == 2:
                    lo_state[2] = 0.0
                if not np.isfinite(lo_state[0] + lo_state[1] + lo_state[2]):
                    break
                lo_loss = _msac(
                    c, sn, d0, gy, vd, n, lo_state[0], lo_state[1], lo_state[2], var_t, var_v, t2
                )
                if not (ok and lo_loss < cand_loss):
                    break
                cand_loss = lo_loss
                _copy(lo_state, cand, 3)
                _consensus(c, sn, d0, gy, vd, n, cand, var_t, var_v, t2, cons)
            if cand_loss < best_loss:
                best_loss = cand_loss
                _copy(cand, best, 3)
                best_count = 0
                for i in range(n):
                    inl[i] = cons[i]
                    best_count += cons[i] != 0.0
        drawn = stop
        p_good = min(max(math.pow(best_count / n, d), 1e-300), 1.0 - 1e-16)
        if stop >= np.ceil(log_fail / math.log1p(-p_good)):  # float: may exceed int64
            break
    found = best_loss < math.inf
    # the final local refit keeps the larger consensus set
    ok = lsq(c, sn, d0, vd, inl, n, d, h, h_inv, r, lo_state)
    if d == 2:
        lo_state[2] = 0.0
    if ok and found:
        n_new = _gate(c, sn, d0, gy, vd, n, lo_state, var_t, var_v, t2, tmp)
        n_old = 0
        for i in range(n):
            n_old += inl[i] != 0.0
        if n_new >= n_old:
            _copy(lo_state, best, 3)
            _copy(tmp, inl, n)
    return found, drawn, best


@numba.njit(**_JIT)
def _clutter_density(vd, n, n_stat, sigma_v):
    """``ransac.clutter_density`` of one cycle."""
    hi, lo = -math.inf, math.inf
    for i in range(n):
        hi = max(hi, vd[i])
        lo = min(lo, vd[i])
    span = max(hi - lo if hi >= lo else 0.0, 6.0 * sigma_v)
    return max(n - n_stat, 0.0) / span


@numba.njit(**_JIT)
def _standstill(
    c, sn, d0, gy, vd, pid, n, d, var_t, var_v, t2, min_inliers, fraction, chi2, inl, tmp, w, cov
):
    """Zero-velocity detection (``EgoMotionEstimator._detect_standstill``): the
    detections within the gate of ``s = 0`` (``inl``) are most of the cycle, and the
    refit on the detections their fit explains is not significantly different from rest
    (``s^T H s <= chi2``). Returns True then, with ``cov = H^-1`` at rest (``tmp``, ``w``:
    work rows)."""
    n0 = 0
    for i in range(n):
        inside = vd[i] * vd[i] <= t2 * var_v
        inl[i] = 1.0 if inside else 0.0
        n0 += inside
    if n0 < min_inliers or n0 < fraction * n:
        return False
    if d == 3 and _positions(pid, inl, n) < 2:
        return False
    h = np.zeros((3, 3))
    h_inv = np.zeros((3, 3))
    r = np.zeros(3)
    s = np.zeros(3)
    for i in range(n):
        w[i] = inl[i] / var_v
    ok = lsq(c, sn, d0, vd, w, n, d, h, cov, r, s)
    _gate(c, sn, d0, gy, vd, n, s, var_t, var_v, t2, tmp)
    for i in range(n):
        w[i] = tmp[i] / var_v
    ok1 = lsq(c, sn, d0, vd, w, n, d, h, h_inv, r, s)
    chi = 0.0
    for k in range(d):
        chi += s[k] * r[k]
    return ok and ok1 and chi <= chi2


@numba.njit(**_JIT)
def run_cycles(
    lo,
    hi,
    mounts,
    position_id,
    sensor,
    azimuth,
    radial_velocity,
    usable,
    keys,
    trig_cos,
    trig_sin,
    fparams,
    iparams,
    out_state,
    out_stationary,
    out_residuals,
    out_int,
):
    """Estimate cycles ``lo:hi`` of a batch, the pipeline of
    ``EgoMotionEstimator._estimate_block`` (``solver``: 0 lsq, 1 wlsq, 2 odr).

    Takes the ``(B, N)`` sensor indices, azimuths (rad), radial velocities (m/s) and
    the usable flags (detections that are not usable or not finite are skipped; a
    ``(0, 0)`` array: every finite detection is usable), the
    ``(M, 3)`` mounts and the ``(M,)`` position ids of the radars. ``trig_cos`` and
    ``trig_sin`` are the ``(B, N)`` cosines and sines of the vehicle-frame azimuths
    ``mounts[sensor, 2] + azimuth`` when precomputed (shared by several estimators, see
    ``EgoMotionEstimator.prepare``), or ``(0, 0)`` arrays: then the kernel computes them.

    ``fparams``: var_azimuth, var_velocity, threshold^2, log(1 - success probability),
    odr tolerance^2, standstill chi^2 limit, standstill fraction, sigma_velocity.
    ``iparams``: odr_max_iterations, LO steps, chunk, max_iterations, dof, solver,
    outlier_rejection, em_iterations, min_inliers, standstill_detection. Outputs:
    ``out_state[b]`` state (3) and covariance (9, row-major), ``out_int[b]``: n_inliers,
    n_detections, ransac_iterations, solver_iterations, status, standstill.
    """
    var_t, var_v, t2, log_fail, tol2 = fparams[0], fparams[1], fparams[2], fparams[3], fparams[4]
    chi2, fraction, sigma_v = fparams[5], fparams[6], fparams[7]
    odr_max_it, lo_steps, chunk = iparams[0], iparams[1], iparams[2]
    max_iterations, dof, solver = iparams[3], iparams[4], iparams[5]
    outlier_rejection, em_iterations = iparams[6] != 0, iparams[7]
    # EM after RANSAC; a run-time flag, not a literal True/False at the two calls of
    # fit_odr below: one compiled fit_odr instead of two
    mixture = outlier_rejection and em_iterations > 0
    min_inliers, standstill_detection = iparams[8], iparams[9] != 0
    d = dof
    big_n = azimuth.shape[1]
    have_trig = trig_cos.shape[0] > 0
    all_usable = usable.shape[0] == 0
    m = max(big_n, 1)
    c, sn, xx, yy = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    vd, d0, gy = np.empty(m), np.empty(m), np.empty(m)
    pid = np.empty(m, dtype=np.int64)
    idx = np.empty(m, dtype=np.int64)
    ones = np.ones(m)
    wts = np.empty(m)
    wk = np.empty((13, m))
    st = np.zeros(3)
    start = np.zeros(3)
    cv = np.zeros((3, 3))
    for b in range(lo, hi):
        n = np.int64(0)  # not Literal[int](0): no extra specialisation of the callees
        for i in range(big_n):
            a, v = azimuth[b, i], radial_velocity[b, i]
            if (all_usable or usable[b, i]) and np.isfinite(a) and np.isfinite(v):
                j = sensor[b, i]
                theta = mounts[j, 2] + a
                idx[n] = i
                if have_trig:
                    c[n], sn[n] = trig_cos[b, i], trig_sin[b, i]
                else:
                    c[n], sn[n] = np.cos(theta), np.sin(theta)
                xx[n], yy[n] = mounts[j, 0], mounts[j, 1]
                vd[n], pid[n] = v, position_id[j]
                n += 1
        for i in range(n):
            d0[i] = yaw_coef(c[i], sn[i], xx[i], yy[i])
            gy[i] = grad_coef(c[i], sn[i], xx[i], yy[i])
        inl = wk[2]
        still = False
        if standstill_detection and n >= d + 1:
            still = _standstill(
                c,
                sn,
                d0,
                gy,
                vd,
                pid,
                n,
                d,
                var_t,
                var_v,
                t2,
                min_inliers,
                fraction,
                chi2,
                inl,
                wk[3],
                wk[4],
                cv,
            )
        if still:
            found, drawn, iterations, fit_ok = True, 0, 0, True
            _fill(st, 3, 0.0)
        else:
            if outlier_rejection:
                found, drawn, rs_state = _ransac(
                    c,
                    sn,
                    d0,
                    gy,
                    vd,
                    pid,
                    n,
                    d,
                    keys[b],
                    max_iterations,
                    var_t,
                    var_v,
                    t2,
                    log_fail,
                    lo_steps,
                    chunk,
                    wk,
                )
                _copy(rs_state, start, 3)
            else:
                found, drawn = True, 0
                _fill(inl, n, 1.0)
                if solver != 0:  # the start of wLSQ / ODR: LSQ on all usable detections
                    # (the LSQ solver itself fits exactly this below: no start needed)
                    lsq(c, sn, d0, vd, inl, n, d, np.zeros((3, 3)), cv, np.zeros(3), start)
                    if d == 2:
                        start[2] = 0.0
            if mixture:
                n_stat = 0.0
                for i in range(n):
                    n_stat += inl[i]
                dens = _clutter_density(vd, n, n_stat, sigma_v)
                if solver == 2:
                    fit_ok, iterations = fit_odr(
                        c,
                        sn,
                        xx,
                        yy,
                        vd,
                        ones,
                        n,
                        d,
                        start,
                        var_t,
                        var_v,
                        max(odr_max_it, em_iterations),
                        tol2,
                        mixture,
                        n_stat,
                        dens,
                        st,
                        cv,
                        wk[3:],
                    )
                else:
                    fit_ok, iterations = False, 1 if solver == 0 else 2
                    st_em = np.empty(3)
                    _copy(start, st_em, 3)
                    for _ in range(em_iterations):
                        finite = np.isfinite(st_em[0] + st_em[1] + st_em[2])
                        s0, s1 = (st_em[0], st_em[1]) if finite else (0.0, 0.0)
                        s2 = st_em[2] if (finite and d == 3) else 0.0
                        for i in range(n):
                            e = residual(vd[i], d0[i], c[i], sn[i], s0, s1, s2)
                            g = gradient(gy[i], c[i], sn[i], s0, s1, s2)
                            p = posterior(e, variance(g, var_t, var_v), n_stat, dens)
                            wts[i] = p if finite else 0.0
                        n_stat = 0.0
                        for i in range(n):
                            n_stat += wts[i]
                        if solver == 0:
                            fit_ok = fit_lsq(c, sn, d0, vd, wts, n, d, st, cv)
                        else:
                            fit_ok = fit_wlsq(
                                c, sn, d0, gy, vd, wts, n, d, st_em, var_t, var_v, st, cv, wk[3]
                            )
                        if fit_ok:
                            _copy(st, st_em, d)
            elif solver == 0:
                fit_ok, iterations = fit_lsq(c, sn, d0, vd, inl, n, d, st, cv), 1
            elif solver == 1:
                fit_ok = fit_wlsq(c, sn, d0, gy, vd, inl, n, d, start, var_t, var_v, st, cv, wk[3])
                iterations = 2
            else:
                fit_ok, iterations = fit_odr(
                    c,
                    sn,
                    xx,
                    yy,
                    vd,
                    inl,
                    n,
                    d,
                    start,
                    var_t,
                    var_v,
                    odr_max_it,
                    tol2,
                    mixture,
                    0.0,
                    0.0,
                    st,
                    cv,
                    wk[3:],
                )
        # validity: the first reason wins (lowest code)
        n_in = 0
        for i in range(n):
            n_in += inl[i] != 0.0
        code = 0 if fit_ok else 6
        if d == 3 and _positions(pid, inl, n) < 2:
            code = 5
        if n_in < min_inliers:
            code = 4
        if not found:
            code = 3
        if d == 3 and _positions(pid, ones, n) < 2:
            code = 2
        if n < d + 1:
            code = 1
        ok = code == 0
        for i in range(big_n):
            out_stationary[b, i] = False
            out_residuals[b, i] = math.nan
        _fill(out_state[b], out_state.shape[1], math.nan)
        if ok:
            for k in range(3):
                out_state[b, k] = st[k] if k < d else 0.0
                for q in range(3):
                    out_state[b, 3 + 3 * k + q] = cv[k, q] if (k < d and q < d) else 0.0
            s0, s1 = st[0], st[1]
            s2 = st[2] if d == 3 else 0.0
            for i in range(n):
                e = residual(vd[i], d0[i], c[i], sn[i], s0, s1, s2)
                g = gradient(gy[i], c[i], sn[i], s0, s1, s2)
                j = idx[i]
                out_residuals[b, j] = e
                out_stationary[b, j] = e * e <= t2 * variance(g, var_t, var_v)
        out_int[b, 0] = n_in if ok else 0
        out_int[b, 1] = n
        out_int[b, 2] = drawn
        out_int[b, 3] = iterations
        out_int[b, 4] = code
        out_int[b, 5] = still and ok
