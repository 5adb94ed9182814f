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
# Fast math: only "reassoc", so that sums may be reordered (SIMD reductions in the MSAC
# scoring and the ODR's normal equations); NaN/inf, signed zeros, divisions and FMA stay
# IEEE. Results must not depend on whether the kernels were compiled in this process or
# loaded from the cache, nor on which kernel the process compiled first; with "nsz",
# "arcp" or "contract" they did (~1e-15 apart: freshly compiled and cached ODR rounded
# differently, so two processes' runs differed; tests/estimation/test_compiled_cache.py).
# The small helpers that the fast-math kernels (``_msac``, ``fit_odr``) share with the IEEE
# ones are inlined into each caller's IR (``_INLINE``), so each caller compiles them under
# its own flags; as separate functions they would take the flags of whichever caller the
# process compiled first (numba/numba#7168).
FAST_MATH = {"reassoc"}
_INLINE = {**_JIT, "inline": "always"}

yaw_coef = numba.njit(**_INLINE)(model.yaw_rate_coefficient)
grad_coef = numba.njit(**_INLINE)(model.gradient_yaw_coefficient)
variance = numba.njit(**_INLINE)(model.variance_from_gradient)
posterior = numba.njit(**_INLINE)(model.stationary_posterior)
azimuth_gradient = numba.njit(**_INLINE)(model.azimuth_gradient_cs)

MIN_HADAMARD = 1e-12  # solvers.MIN_HADAMARD_RATIO
SMALL_ANGLE = 0.05  # rad: below, cos/sin of an ODR update by series (error < 2e-14)


@numba.njit(**_INLINE)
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


@numba.njit(**_INLINE)
def _copy(src, dst, n):
    """``dst[:n] = src[:n]`` as a loop (a slice assignment compiles a shape check that
    formats its error message: seconds of compile time for nothing)."""
    for i in range(n):
        dst[i] = src[i]


@numba.njit(**_INLINE)
def _fill(dst, n, value):
    """``dst[:n] = value`` as a loop."""
    for i in range(n):
        dst[i] = value


@numba.njit(**_INLINE)
def matvec(m, v, d, out):
    for i in range(d):
        acc = 0.0
        for j in range(d):
            acc += m[i, j] * v[j]
        out[i] = acc


@numba.njit(**_JIT)
def normal(c, sn, d0, vd, w, n, d, h, r):
    """``H = sum w a a^T``, ``r = sum w a (-v_D)`` at the measured azimuths."""
    for k in range(3):
        _fill(h[k], 3, 0.0)
    _fill(r, 3, 0.0)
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


@numba.njit(**_INLINE)
def residual(vd, d0, c, sn, s0, s1, s2):
    return vd + s0 * d0 + s1 * c + s2 * sn


@numba.njit(**_INLINE)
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
    (ok, iterations). ``wk``: at least 10 work rows of length ``n``.

    The loops over the detections are branch-free (the rare azimuth update of
    ``SMALL_ANGLE`` or more is applied by libm in a pass of its own, the EM weights in
    another), so the compiler vectorises them; the last iteration skips the azimuth
    updates nobody reads."""
    if wk.shape[0] < 10 or wk.shape[1] < n:  # no bounds checks below: refuse small ones
        raise ValueError("fit_odr needs a work array of at least 10 rows of n")
    c, sn, delta, e, g, iv, u, w = wk[0], wk[1], wk[2], wk[3], wk[4], wk[5], wk[6], wk[7]
    a, ve = wk[8], wk[9]
    for k in range(3):
        st[k] = start[k] if np.isfinite(start[k]) else 0.0
    if d == 2:
        st[2] = 0.0
    for i in range(n):
        c[i], sn[i], delta[i], w[i], iv[i] = c0[i], sn0[i], 0.0, w0[i], 0.0
    h = np.zeros((3, 3))
    r = np.zeros(3)
    step = np.zeros(3)
    h_inv = np.zeros((3, 3))
    iterations = 0
    ok_it = True
    s0, s1, s2 = st[0], st[1], st[2]
    for it in range(max_it):
        if it > 0:  # iv holds the last azimuth updates: the large ones by libm first
            for i in range(n):
                dt = iv[i]
                if abs(dt) >= SMALL_ANGLE:
                    cd, sd = math.cos(dt), math.sin(dt)
                    ci = c[i] * cd - sn[i] * sd
                    sn[i] = sn[i] * cd + c[i] * sd
                    c[i] = ci
                    iv[i] = 0.0
        s0, s1, s2 = st[0], st[1], st[2]
        for i in range(n):  # rotate (cos, sin) by the small updates (0: unchanged)
            dt = iv[i]
            d2 = dt * dt
            cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
            sd = dt * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
            ci = c[i] * cd - sn[i] * sd
            si = sn[i] * cd + c[i] * sd
            c[i], sn[i] = ci, si
            a0 = yaw_coef(ci, si, x[i], y[i])
            ei = residual(vd[i], a0, ci, si, s0, s1, s2)
            gi = azimuth_gradient(s0, s1, s2, ci, si, x[i], y[i])
            a[i], e[i], g[i] = a0, ei, gi
            ve[i] = variance(gi, var_t, var_v)
            u[i] = ei - gi * delta[i]
        if mix:
            n_next = 0.0
            for i in range(n):
                wi = w0[i] * posterior(u[i], ve[i], n_stat, dens)
                w[i] = wi
                n_next += wi
            n_stat = n_next
        h00 = h01 = h02 = h11 = h12 = h22 = r0 = r1 = r2 = 0.0
        for i in range(n):
            ivi = w[i] / ve[i]
            iv[i] = ivi
            ai, ci, si, ui = a[i] * ivi, c[i] * ivi, sn[i] * ivi, u[i]
            h00 += ai * a[i]
            h01 += ai * c[i]
            h02 += ai * sn[i]
            h11 += ci * c[i]
            h12 += ci * sn[i]
            h22 += si * sn[i]
            r0 += ai * ui
            r1 += ci * ui
            r2 += si * ui
        h[0, 0], h[0, 1], h[1, 1], r[0], r[1] = h00, h01, h11, r0, r1
        if d == 3:
            h[0, 2], h[1, 2], h[2, 2], r[2] = h02, h12, h22, r2
        ok_it = inverse(h, d, h_inv)
        matvec(h_inv, r, d, step)
        for k in range(d):
            step[k] = -step[k] if ok_it else 0.0
        iterations += 1
        mahalanobis_sq = 0.0
        for k in range(d):
            mahalanobis_sq -= step[k] * r[k]
        if ok_it:
            for k in range(d):
                st[k] += step[k]
        if not (ok_it and mahalanobis_sq >= tol2) or it == max_it - 1:
            break  # the azimuth updates below would not be read
        t0, t1, t2 = step[0], step[1], step[2] if d == 3 else 0.0
        for i in range(n):
            ivi = iv[i]
            a_step = a[i] * t0 + c[i] * t1 + sn[i] * t2
            dt = -(var_t * g[i] * (e[i] + a_step) + var_v * delta[i]) * ivi
            dt = dt if ivi != 0.0 else 0.0
            delta[i] += dt
            iv[i] = dt
    ok = inverse(h, d, cv)
    nonzero = 0
    for i in range(n):
        nonzero += w[i] != 0.0
    return ok and np.isfinite(st[0] + st[1] + st[2]) and nonzero > d, iterations
