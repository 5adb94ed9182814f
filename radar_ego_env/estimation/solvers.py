"""Velocity-profile solvers on the inliers of a cycle: LSQ, weighted LSQ and ODR.

All functions work on a batch of ``B`` cycles padded to ``N`` detections (see
:class:`CycleGeometry`); a detection takes part in a fit when its weight in ``inliers``
is non-zero. The notation follows ``shared/notes/estimation.md``: the system equation is
``-v_D = R(theta) s`` with rows ``a_i = [x_j sin - y_j cos, cos, sin]`` and the effective
variance ``sigma_i^2 = sigma_v^2 + g_i^2 sigma_theta^2`` with ``g_i = dR_i s / dtheta``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["CycleGeometry", "SolverOutput", "fit_lsq", "fit_odr", "fit_wlsq", "make_geometry"]

FloatArray = NDArray[np.float64]

#: A normal matrix whose variance inflation max_i H_ii (H^-1)_ii exceeds this is degenerate.
MAX_VARIANCE_INFLATION = 1e10


class CycleGeometry(NamedTuple):
    """Per-detection quantities of a batch of cycles, shape ``(B, N)`` unless noted.

    Attributes:
        theta: vehicle-frame azimuth ``beta_j + theta_s`` (rad); 0 where not ``valid``.
        cos, sin: of ``theta``.
        x, y: position (m) of the sensor that saw the detection.
        radial_velocity: ``v_D`` (m/s); 0 where not ``valid``.
        valid: finite and unmasked detections.
        design: ``(B, N, dof)`` rows ``a_i`` of ``R`` at the measured azimuths.
        gradient_basis: ``(B, N, dof)`` rows ``b_i`` with ``g_i = b_i . s``:
            ``[x cos + y sin, -sin, cos]``.
    """

    theta: FloatArray
    cos: FloatArray
    sin: FloatArray
    x: FloatArray
    y: FloatArray
    radial_velocity: FloatArray
    valid: NDArray[np.bool_]
    design: FloatArray
    gradient_basis: FloatArray


class SolverOutput(NamedTuple):
    """State ``(B, dof)``, covariance ``(B, dof, dof)``, success and iterations ``(B,)``."""

    state: FloatArray
    covariance: FloatArray
    ok: NDArray[np.bool_]
    iterations: NDArray[np.int64]


def make_geometry(
    theta: FloatArray,
    x: FloatArray,
    y: FloatArray,
    radial_velocity: FloatArray,
    valid: NDArray[np.bool_],
    dof: int,
) -> CycleGeometry:
    """Build the :class:`CycleGeometry` of ``(B, N)`` arrays.

    Invalid entries get ``theta = 0``, ``v_D = 0`` and all-zero design and gradient rows,
    so they contribute nothing to any sum.
    """
    theta = np.where(valid, theta, 0.0)
    vd = np.where(valid, radial_velocity, 0.0)
    c, s = np.cos(theta), np.sin(theta)
    cols = (x * s - y * c, c, s) if dof == 3 else (x * s - y * c, c)
    design = np.stack(cols, axis=-1)
    grad = np.stack((x * c + y * s, -s, c)[:dof], axis=-1)
    if not valid.all():
        design *= valid[..., None]
        grad *= valid[..., None]
    return CycleGeometry(theta, c, s, x, y, vd, valid, design, grad)


def _matvec(m: FloatArray, v: FloatArray) -> FloatArray:
    """``(..., N, d) @ (..., d) -> (..., N)``."""
    return np.matmul(m, v[..., None])[..., 0]


def _inverse(h: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Inverse of a batch of symmetric positive semi-definite matrices, with a flag for the
    well-conditioned ones. The test is the variance inflation ``max_i H_ii (H^-1)_ii``
    (1 for orthogonal columns, infinite for singular ones) below
    :data:`MAX_VARIANCE_INFLATION`; the others get NaN."""
    try:
        inv = np.linalg.inv(h)
    except np.linalg.LinAlgError:  # an exactly singular matrix in the batch
        det = np.linalg.det(h)
        fine = det > 0
        inv = np.linalg.inv(np.where(fine[..., None, None], h, np.eye(h.shape[-1])))
        inv[~fine] = np.nan
    inflation = np.max(
        np.diagonal(h, axis1=-2, axis2=-1) * np.diagonal(inv, axis1=-2, axis2=-1), axis=-1
    )
    ok = inflation < MAX_VARIANCE_INFLATION  # False for NaN too
    if not ok.all():
        inv[~ok] = np.nan
    return inv, ok


def _weighted_normal(
    design: FloatArray, target: FloatArray, weight: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``H = sum w a a^T`` ``(B, d, d)`` and ``r = sum w a t`` ``(B, d)``."""
    aw = design * weight[..., None]
    awt = np.swapaxes(aw, -1, -2)
    return awt @ design, _matvec(awt, target)


def fit_lsq(geom: CycleGeometry, inliers: NDArray[np.bool_]) -> SolverOutput:
    """Ordinary least squares on the inliers, with the paper's covariance.

    ``Cov(s) = (eps^T eps) (R^T R)^-1 / (sum N_j - n_DOF)`` with ``eps = R s + v_D``.
    """
    w = np.asarray(inliers, dtype=float)
    h, r = _weighted_normal(geom.design, -geom.radial_velocity, w)
    h_inv, ok = _inverse(h)
    state = _matvec(h_inv, r)
    eps = geom.radial_velocity + _matvec(geom.design, np.where(ok[:, None], state, 0.0))
    n = w.sum(axis=-1)  # effective number of detections (weights may be fractional)
    dof = geom.design.shape[-1]
    ok &= (w > 0).sum(axis=-1) > dof
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.sum(w * eps**2, axis=-1) / (n - dof)
    cov = h_inv * scale[:, None, None]
    return SolverOutput(state, cov, ok, np.ones(len(state), dtype=np.int64))


def fit_wlsq(
    geom: CycleGeometry,
    inliers: NDArray[np.bool_],
    sigma_azimuth: float,
    sigma_velocity: float,
    start: FloatArray | None = None,
) -> SolverOutput:
    """Weighted least squares with weights ``1 / (sigma_v^2 + g_i^2 sigma_theta^2)``.

    ``g_i`` is evaluated at ``start`` (default: an unweighted LSQ fit). The covariance is
    ``(R^T W R)^-1`` with the model's noise levels.
    """
    if start is None:
        start = fit_lsq(geom, inliers).state
    g = _matvec(geom.gradient_basis, np.nan_to_num(start))
    w = inliers / (sigma_velocity**2 + g**2 * sigma_azimuth**2)
    h, r = _weighted_normal(geom.design, -geom.radial_velocity, w)
    h_inv, ok = _inverse(h)
    state = _matvec(h_inv, r)
    ok &= (inliers > 0).sum(axis=-1) > geom.design.shape[-1]
    return SolverOutput(state, h_inv, ok, np.full(len(state), 2, dtype=np.int64))


def fit_odr(
    geom: CycleGeometry,
    inliers: NDArray[np.bool_],
    sigma_azimuth: float,
    sigma_velocity: float,
    start: FloatArray | None = None,
    max_iterations: int = 20,
    tolerance: float = 1e-2,
) -> SolverOutput:
    """Orthogonal distance regression: the maximum-likelihood fit with noise in azimuth
    and radial velocity.

    Minimises ``sum (v_D,i + R(theta~_i) s)^2 / sigma_v^2 + (theta~_i - theta_i)^2 /
    sigma_theta^2`` over ``s`` and the true azimuths ``theta~_i`` by Gauss-Newton. Each
    ``theta~_i`` enters one residual pair only, so it is eliminated in closed form (Schur
    complement): with ``e = v_D + a.s``, ``delta = theta~ - theta`` and ``sigma_e^2 =
    sigma_v^2 + g^2 sigma_theta^2`` at the current ``theta~``, one iteration is::

        H = sum a a^T / sigma_e^2                      (the reduced normal matrix)
        ds = -H^-1 sum a (e - g delta) / sigma_e^2
        dtheta = -(g sigma_theta^2 (e + a.ds) + sigma_v^2 delta) / sigma_e^2

    O(N) work plus a ``dof x dof`` solve. It stops when the step is below ``tolerance``
    standard deviations (Mahalanobis length of ``ds`` under ``H^-1``). The covariance is
    ``H^-1`` at the optimum, the inverse reduced normal matrix. Starts from LSQ.
    """
    dof = geom.design.shape[-1]
    if start is None:
        start = fit_lsq(geom, inliers).state
    s = np.nan_to_num(np.array(start, dtype=float))
    w = np.asarray(inliers, dtype=float)
    var_t, var_v = sigma_azimuth**2, sigma_velocity**2
    x, y, theta, vd = geom.x, geom.y, geom.theta, geom.radial_velocity
    batch = len(s)
    delta = np.zeros_like(theta)
    c, sn = geom.cos, geom.sin
    design = geom.design.copy()  # rows a_i at the current theta~, updated in place
    iterations = np.zeros(batch, dtype=np.int64)
    active = np.ones(batch, dtype=bool)
    h_inv = np.full((batch, dof, dof), np.nan)
    ok = np.ones(batch, dtype=bool)
    tol2 = tolerance**2
    for it in range(max_iterations):
        if it > 0:
            tt = theta + delta
            c, sn = np.cos(tt), np.sin(tt)
            design[..., 0] = x * sn - y * c
            design[..., 1] = c
            if dof == 3:
                design[..., 2] = sn
        omega, vx = s[:, 0:1], s[:, 1:2]
        e = vd + _matvec(design, s)
        g = omega * (x * c + y * sn) - vx * sn
        if dof == 3:
            g += s[:, 2:3] * c
        inv_var = w / (var_v + var_t * g * g)
        h, r = _weighted_normal(design, e - g * delta, inv_var)
        h_inv_it, ok_it = _inverse(h)
        step = -_matvec(h_inv_it, r)
        step[~ok_it] = 0.0
        upd = active & ok_it
        if upd.all():
            s = s + step
            delta = delta - (var_t * g * (e + _matvec(design, step)) + var_v * delta) * inv_var
            h_inv = h_inv_it
            ok = ok_it
        else:  # converged cycles keep their state: results do not depend on the batch
            dtheta = -(var_t * g * (e + _matvec(design, step)) + var_v * delta) * inv_var
            s = np.where(upd[:, None], s + step, s)
            delta = np.where(upd[:, None], delta + dtheta, delta)
            h_inv = np.where(active[:, None, None], h_inv_it, h_inv)
            ok = np.where(active, ok_it, ok)
        iterations += active
        mahalanobis_sq = np.einsum("bi,bij,bj->b", step, h, step)
        active &= ok_it & (mahalanobis_sq >= tol2)
        if not active.any():
            break
    ok &= np.isfinite(s).all(axis=-1) & ((w > 0).sum(axis=-1) > dof)
    return SolverOutput(s, h_inv, ok, iterations)
