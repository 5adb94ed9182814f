"""Several estimators on the same cycles in one compiled pass (numba), without RANSAC.

The kernel of :func:`radar_ego_env.estimation.multi.estimate_states`: for each cycle it
gathers the usable detections and their model coefficients once, counts the detections
at rest once per gate, and computes the least-squares normal equations once (the 2-DOF
ones are the upper-left block of the 3-DOF ones, accumulated in the same order). From
them come every LSQ estimate and the LSQ start of every wLSQ and ODR fit, which then run
the functions of the per-estimator kernel (:func:`._compiled.run_cycles`) unchanged. So
each estimator's state, covariance, status and counts are those of
``EgoMotionEstimator.estimate_prepared`` (outlier rejection off); what is skipped is only
work nobody asked for: the per-detection residuals and labels, and the repeated
gathering, trigonometry and LSQ starts.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from radar_ego_env.estimation._compiled import _positions, _standstill
from radar_ego_env.estimation._compiled_fits import (
    _copy,
    _fill,
    fit_odr,
    fit_wlsq,
    grad_coef,
    inverse,
    lsq_covariance,
    matvec,
    normal,
    yaw_coef,
)

__all__ = ["run_many"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def run_many(
    lo,
    hi,
    mounts,
    position_id,
    sensor,
    azimuth,
    radial_velocity,
    usable,
    trig_cos,
    trig_sin,
    fparams,
    iparams,
    out_state,
    out_int,
):
    """Estimate cycles ``lo:hi`` of a batch with ``E`` estimators (no outlier rejection).

    Inputs as :func:`._compiled.run_cycles` (``trig_cos``/``trig_sin`` precomputed or
    ``(0, 0)``); ``fparams`` ``(E, 8)`` and ``iparams`` ``(E, 10)`` are each estimator's
    rows of its parameters, in the layout of ``run_cycles``. Outputs per estimator ``e``
    and cycle ``b``: ``out_state[e, b]`` state (3) and covariance (9, row-major),
    ``out_int[e, b]``: n_inliers, n_detections, solver_iterations, status, standstill.
    """
    n_est = fparams.shape[0]
    three = np.int64(3)  # the 3-DOF normal equations; not Literal[int](3): one `normal`
    big_n = azimuth.shape[1]
    have_trig = trig_cos.shape[0] > 0
    m = max(big_n, 1)
    c, sn, xx, yy = np.empty(m), np.empty(m), np.empty(m), np.empty(m)
    vd, d0, gy = np.empty(m), np.empty(m), np.empty(m)
    pid = np.empty(m, dtype=np.int64)
    ones = np.ones(m)
    wk = np.empty((13, m))
    h = np.zeros((3, 3))
    r = np.zeros(3)
    starts = np.zeros((4, 3))  # LSQ on all usable detections, rows 2 and 3 by dof
    inverses = np.zeros((4, 3, 3))
    start_ok = np.zeros(4, dtype=np.bool_)
    st = np.zeros(3)
    cv = np.zeros((3, 3))
    for b in range(lo, hi):
        n = np.int64(0)  # not Literal[int](0): no extra specialisation of the callees
        for i in range(big_n):
            a, v = azimuth[b, i], radial_velocity[b, i]
            if usable[b, i] and np.isfinite(a) and np.isfinite(v):
                j = sensor[b, i]
                if have_trig:
                    c[n], sn[n] = trig_cos[b, i], trig_sin[b, i]
                else:
                    theta = mounts[j, 2] + a
                    c[n], sn[n] = np.cos(theta), np.sin(theta)
                xx[n], yy[n] = mounts[j, 0], mounts[j, 1]
                vd[n], pid[n] = v, position_id[j]
                n += 1
        for i in range(n):
            d0[i] = yaw_coef(c[i], sn[i], xx[i], yy[i])
            gy[i] = grad_coef(c[i], sn[i], xx[i], yy[i])
        positions_all = _positions(pid, ones, n)
        have_normal = False
        have_start = np.zeros(4, dtype=np.bool_)
        rest_gate = math.nan
        n_rest = 0
        for e in range(n_est):
            var_t, var_v, t2, tol2 = fparams[e, 0], fparams[e, 1], fparams[e, 2], fparams[e, 4]
            chi2, fraction = fparams[e, 5], fparams[e, 6]
            odr_max_it, d, solver = iparams[e, 0], iparams[e, 4], iparams[e, 5]
            min_inliers, standstill_detection = iparams[e, 8], iparams[e, 9] != 0
            mixture = iparams[e, 6] != 0 and iparams[e, 7] > 0  # False: no RANSAC here
            inl = wk[2]
            still = False
            if standstill_detection and n >= d + 1:
                gate = t2 * var_v
                if gate != rest_gate:  # detections within the gate of zero radial velocity
                    rest_gate = gate
                    n_rest = 0
                    for i in range(n):
                        n_rest += vd[i] * vd[i] <= gate
                # the early exits of _standstill, which needs the count only
                if n_rest >= min_inliers and n_rest >= fraction * n:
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
                fit_ok, iterations = True, 0
                _fill(st, 3, 0.0)
                n_in = 0
                for i in range(n):
                    n_in += inl[i] != 0.0
                positions_in = _positions(pid, inl, n)
            else:
                n_in, positions_in = n, positions_all
                if not have_start[d]:
                    if not have_normal:
                        normal(c, sn, d0, vd, ones, n, three, h, r)
                        have_normal = True
                    start_ok[d] = inverse(h, d, inverses[d])
                    matvec(inverses[d], r, d, starts[d])
                    if d == 2:
                        starts[d, 2] = 0.0
                    have_start[d] = True
                if solver == 0:
                    _copy(starts[d], st, d)
                    for k in range(3):
                        _copy(inverses[d, k], cv[k], 3)
                    fit_ok = lsq_covariance(c, sn, d0, vd, ones, n, d, start_ok[d], st, cv)
                    iterations = 1
                elif solver == 1:
                    fit_ok = fit_wlsq(
                        c, sn, d0, gy, vd, ones, n, d, starts[d], var_t, var_v, st, cv, wk[3]
                    )
                    iterations = 2
                else:
                    fit_ok, iterations = fit_odr(
                        c,
                        sn,
                        xx,
                        yy,
                        vd,
                        ones,
                        n,
                        d,
                        starts[d],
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
            # validity: the first reason wins (lowest code), as in run_cycles
            code = 0 if fit_ok else 6
            if d == 3 and positions_in < 2:
                code = 5
            if n_in < min_inliers:
                code = 4
            if d == 3 and positions_all < 2:
                code = 2
            if n < d + 1:
                code = 1
            ok = code == 0
            _fill(out_state[e, b], out_state.shape[2], math.nan)
            if ok:
                for k in range(3):
                    out_state[e, b, k] = st[k] if k < d else 0.0
                    for q in range(3):
                        out_state[e, b, 3 + 3 * k + q] = cv[k, q] if (k < d and q < d) else 0.0
            out_int[e, b, 0] = n_in if ok else 0
            out_int[e, b, 1] = n
            out_int[e, b, 2] = iterations
            out_int[e, b, 3] = code
            out_int[e, b, 4] = still and ok
