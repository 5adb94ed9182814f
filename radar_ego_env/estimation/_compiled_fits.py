"""Compiled solvers of one cycle (numba): normal equations, 2x2/3x3 inverses, LSQ,
weighted LSQ and ODR with the EM re-weighting, mirrors of ``solvers.py`` for the kernel
in :mod:`radar_ego_env.estimation._compiled` (see its docstring for the conventions).

ODR rotates each azimuth's cos/sin by its small update instead of calling libm's trig
functions (series to the 7th order below 0.05 rad: exact to ~1e-16; libm above).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from radar_ego_env.estimation import model

__all__ = [
    "fit_lsq",
    "fit_odr",
    "fit_wlsq",
    "gradient",
    "inverse",
    "lsq",
    "lsq_covariance",
    "normal",
    "residual",
]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}
# sums may be reordered (SIMD); NaN/inf semantics stay IEEE
FAST_MATH = {"reassoc", "contract", "nsz", "arcp"}

yaw_coef = numba.njit(**_JIT)(model.yaw_rate_coefficient)
grad_coef = numba.njit(**_JIT)(model.gradient_yaw_coefficient)
variance = numba.njit(**_JIT)(model.variance_from_gradient)
posterior = numba.njit(**_JIT)(model.stationary_posterior)
azimuth_gradient = numba.njit(**_JIT)(model.azimuth_gradient_cs)

MIN_HADAMARD = 1e-12  # solvers.MIN_HADAMARD_RATIO
SMALL_ANGLE = 0.05  # rad: below, cos/sin of an ODR update by series (error < 2e-14)


@numba.njit(**_JIT)
def inverse(h, d, out):
    """Inverse of the symmetric ``d x d`` (2 or 3) ``h`` into ``out`` by cofactors, NaN
    when the Hadamard ratio is too small (``solvers._inverse_one``). Returns ok."""
    if d == 2:
        a, b, c = h[0, 0], h[0, 1], h[1, 1]
        diag = a * c
        det = diag - b * b
        ok = det > MIN_HADAMARD * diag
        dd = det if ok else math.nan
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = c / dd, -b / dd, -b / dd, a / dd
        return ok
    a, p, q = h[0, 0], h[0, 1], h[0, 2]
    b, r, c = h[1, 1], h[1, 2], h[2, 2]
    c00, c01, c02 = b * c - r * r, q * r - p * c, p * r - b * q
    c12 = p * q - a * r
    det = a * c00 + p * c01 + q * c02
    diag = a * b * c
    ok = det > MIN_HADAMARD * diag
    dd = det if ok else math.nan
    out[0, 0], out[0, 1], out[0, 2] = c00 / dd, c01 / dd, c02 / dd
    out[1, 0], out[1, 1], out[1, 2] = c01 / dd, (a * c - q * q) / dd, c12 / dd
    out[2, 0], out[2, 1], out[2, 2] = c02 / dd, c12 / dd, (a * b - p * p) / dd
    return ok


@numba.njit(**_JIT)
def matvec(m, v, d, out):
    for i in range(d):
        acc = 0.0
        for j in range(d):
            acc += m[i, j] * v[j]
        out[i] = acc


@numba.njit(**_JIT)
def normal(c, sn, d0, vd, w, n, d, h, r):
    """``H = sum w a a^T``, ``r = sum w a (-v_D)`` at the measured azimuths."""
    h[:, :] = 0.0
    r[:] = 0.0
    for i in range(n):
        wi = w[i]
        if wi == 0.0:
            continue
        a0, a1, a2 = d0[i], c[i], sn[i]
        t = -vd[i]
        w0, w1 = a0 * wi, a1 * wi
        h[0, 0] += w0 * a0
        h[0, 1] += w0 * a1
        h[1, 1] += w1 * a1
        r[0] += w0 * t
        r[1] += w1 * t
        if d == 3:
            w2 = a2 * wi
            h[0, 2] += w0 * a2
            h[1, 2] += w1 * a2
            h[2, 2] += w2 * a2
            r[2] += w2 * t


@numba.njit(**_JIT)
def lsq(c, sn, d0, vd, w, n, d, h, h_inv, r, state):
    """LSQ state (``solvers.fit_lsq`` without covariance) into ``state``; returns ok."""
    normal(c, sn, d0, vd, w, n, d, h, r)
    ok = inverse(h, d, h_inv)
    matvec(h_inv, r, d, state)
    return ok


@numba.njit(**_JIT)
def residual(vd, d0, c, sn, s0, s1, s2):
    return vd + s0 * d0 + s1 * c + s2 * sn


@numba.njit(**_JIT)
def gradient(gy, c, sn, s0, s1, s2):
    return s0 * gy + s1 * (-sn) + s2 * c


@numba.njit(**_JIT)
def fit_lsq(c, sn, d0, vd, w, n, d, state, cov):
    """``solvers.fit_lsq`` with the paper's covariance; returns ok."""
    h = np.zeros((3, 3))
    r = np.zeros(3)
    ok = lsq(c, sn, d0, vd, w, n, d, h, cov, r, state)
    return lsq_covariance(c, sn, d0, vd, w, n, d, ok, state, cov)


@numba.njit(**_JIT)
def lsq_covariance(c, sn, d0, vd, w, n, d, ok, state, cov):
    """The rest of :func:`fit_lsq` after :func:`lsq` (``ok``, ``state``, ``cov = H^-1``):
    scale ``cov`` by the residuals' variance; returns ok."""
    s2 = state[2] if d == 3 else 0.0
    s0, s1 = (state[0], state[1]) if ok else (0.0, 0.0)
    if not ok:
        s2 = 0.0
    total = 0.0
    sq = 0.0
    positive = 0
    for i in range(n):
        wi = w[i]
        eps = residual(vd[i], d0[i], c[i], sn[i], s0, s1, s2)
        total += wi
        sq += wi * eps * eps
        positive += wi > 0.0
    ok = ok and positive > d
    scale = sq / (total - d)
    for i in range(d):
        for j in range(d):
            cov[i, j] *= scale
    return ok


@numba.njit(**_JIT)
def fit_wlsq(c, sn, d0, gy, vd, w, n, d, start, var_t, var_v, state, cov, wk):
    """``solvers.fit_wlsq`` from ``start`` (non-finite entries as 0); returns ok."""
    s0, s1, s2 = start[0], start[1], start[2] if d == 3 else 0.0
    s0 = s0 if np.isfinite(s0) else 0.0
    s1 = s1 if np.isfinite(s1) else 0.0
    s2 = s2 if np.isfinite(s2) else 0.0
    ww = wk
    positive = 0
    for i in range(n):
        g = gradient(gy[i], c[i], sn[i], s0, s1, s2)
        ww[i] = w[i] / variance(g, var_t, var_v)
        positive += w[i] > 0.0
    h = np.zeros((3, 3))
    r = np.zeros(3)
    ok = lsq(c, sn, d0, vd, ww, n, d, h, cov, r, state)
    return ok and positive > d


@numba.njit(**_JIT, fastmath=FAST_MATH)
def fit_odr(
    c0, sn0, x, y, vd, w0, n, d, start, var_t, var_v, max_it, tol2, mix, n_stat, dens, st, cv, wk
):
    """``solvers.fit_odr`` for one cycle (``mix``: with the EM re-weighting). Returns
    (ok, iterations)."""
    c, sn, delta, e, g, iv, u, w = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    for k in range(3):
        st[k] = start[k] if np.isfinite(start[k]) else 0.0
    if d == 2:
        st[2] = 0.0
    for i in range(n):
        c[i], sn[i], delta[i], w[i] = c0[i], sn0[i], 0.0, w0[i]
    h = np.zeros((3, 3))
    r = np.zeros(3)
    step = np.zeros(3)
    h_inv = np.zeros((3, 3))
    iterations = 0
    ok_it = True
    for it in range(max_it):
        h[:, :] = 0.0
        r[:] = 0.0
        n_next = 0.0
        for i in range(n):
            if it > 0:  # rotate (cos, sin) by this detection's last azimuth update
                dt = iv[i]  # holds the update of the last iteration
                if dt != 0.0:
                    if abs(dt) < SMALL_ANGLE:
                        d2 = dt * dt
                        cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
                        sd = dt * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
                    else:
                        cd, sd = math.cos(dt), math.sin(dt)
                    ci = c[i] * cd - sn[i] * sd
                    sn[i] = sn[i] * cd + c[i] * sd
                    c[i] = ci
            a0 = yaw_coef(c[i], sn[i], x[i], y[i])
            ei = residual(vd[i], a0, c[i], sn[i], st[0], st[1], st[2])
            gi = azimuth_gradient(st[0], st[1], st[2], c[i], sn[i], x[i], y[i])
            var_e = variance(gi, var_t, var_v)
            ui = ei - gi * delta[i]
            if mix:
                wi = w0[i] * posterior(ui, var_e, n_stat, dens)
                w[i] = wi
                n_next += wi
            else:
                wi = w0[i]
            ivi = wi / var_e
            e[i], g[i], iv[i], u[i] = ei, gi, ivi, ui
            if ivi != 0.0:
                aw0, aw1 = a0 * ivi, c[i] * ivi
                h[0, 0] += aw0 * a0
                h[0, 1] += aw0 * c[i]
                h[1, 1] += aw1 * c[i]
                r[0] += aw0 * ui
                r[1] += aw1 * ui
                if d == 3:
                    aw2 = sn[i] * ivi
                    h[0, 2] += aw0 * sn[i]
                    h[1, 2] += aw1 * sn[i]
                    h[2, 2] += aw2 * sn[i]
                    r[2] += aw2 * ui
        n_stat = n_next
        ok_it = inverse(h, d, h_inv)
        matvec(h_inv, r, d, step)
        for k in range(d):
            step[k] = -step[k] if ok_it else 0.0
        iterations += 1
        mahalanobis_sq = 0.0
        for k in range(d):
            mahalanobis_sq -= step[k] * r[k]
        for i in range(n):
            ivi = iv[i]
            if ok_it and ivi != 0.0:
                a0 = yaw_coef(c[i], sn[i], x[i], y[i])
                a_step = a0 * step[0] + c[i] * step[1] + (sn[i] * step[2] if d == 3 else 0.0)
                dt = -(var_t * g[i] * (e[i] + a_step) + var_v * delta[i]) * ivi
                delta[i] += dt
                iv[i] = dt
            else:
                iv[i] = 0.0
        if ok_it:
            for k in range(d):
                st[k] += step[k]
        if not (ok_it and mahalanobis_sq >= tol2):
            break
    ok = inverse(h, d, cv)
    nonzero = 0
    for i in range(n):
        nonzero += w[i] != 0.0
    return ok and np.isfinite(st[0] + st[1] + st[2]) and nonzero > d, iterations
