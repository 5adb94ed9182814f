"""The joint Gauss-Newton fit of :func:`~radar_ego_env.estimation.calibrate_mounts`.

Per-cycle motions (linear in each detection's time), per-radar yaw offsets and, ODR-style,
per-detection true azimuths; the block-arrow normal equations and their Schur complement.
See :mod:`radar_ego_env.estimation.calibration` for the formulation.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.estimator import EgoMotionEstimator
from radar_ego_env.estimation.model import azimuth_gradient, system_matrix

__all__ = [
    "CalibrationStatus",
    "FitOutcome",
    "JointProblem",
    "coarse_offsets",
    "fit_offsets",
    "huber_cost",
    "huber_weight",
    "schur_complement",
]

COARSE_MAX_DETECTIONS = 50_000  # per radar, for the coarse initialisation

FloatArray = NDArray[np.float64]


class CalibrationStatus(IntEnum):
    """Outcome of :func:`calibrate_mounts` (``0`` = success)."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    TOO_FEW_CYCLES = 2
    BOUNDED = 3
    REFUSED = 4
    """The held-out validation did not show an improvement: mounts unchanged."""


def huber_weight(z: FloatArray, k: float) -> FloatArray:
    a = np.abs(z)
    return np.where(a <= k, 1.0, k / np.maximum(a, 1e-300))


def huber_cost(z: FloatArray, k: float) -> FloatArray:
    a = np.abs(z)
    return np.where(a <= k, 0.5 * z * z, k * a - 0.5 * k * k)


class JointProblem:
    """Selected cycles as padded arrays and the Gauss-Newton pieces of the joint fit."""

    def __init__(
        self,
        mounts: FloatArray,
        sensor: NDArray[np.int64],
        azimuth: FloatArray,
        radial_velocity: FloatArray,
        usable: NDArray[np.bool_],
        dof: int,
        sigma_azimuth: float,
        sigma_velocity: float,
        huber: float,
        gate: float,
        dt: FloatArray,
    ) -> None:
        self.mounts, self.dof = mounts, dof
        # each detection's time relative to its cycle (s): the motion of a cycle is
        # s_c + dt * sdot_c, so radars firing at different times within a group do not
        # need one constant motion (a weak prior keeps sdot defined for dt = 0)
        self.dt = np.where(usable, dt, 0.0)
        self.rate_prior = 1.0 / np.array([1.0, 10.0, 10.0])[:dof] ** 2  # (rad/s^2, m/s^2)^-2
        self.sensor, self.azimuth, self.vr, self.usable = sensor, azimuth, radial_velocity, usable
        self.x = mounts[sensor, 0]
        self.y = mounts[sensor, 1]
        self.base = mounts[sensor, 2] + azimuth
        self.radar = (sensor[..., None] == np.arange(len(mounts))) & usable[..., None]
        self.var_v, self.var_t = sigma_velocity**2, sigma_azimuth**2
        self.huber, self.gate = huber, gate
        self.inlier = usable.copy()
        self.dtheta = np.zeros(azimuth.shape)  # ODR: true minus measured azimuth, rad
        self.max_dtheta = 5.0 * sigma_azimuth

    def update_gate(self, states: FloatArray, offsets: FloatArray) -> None:
        """Stationary detections = those within ``gate`` effective sigmas of the joint model
        (recomputed from the current offsets, so a mis-mounted radar is not shut out)."""
        _, e, _, var = self.residuals(states, offsets)
        self.inlier = self.usable & (e * e <= self.gate**2 * var)

    def _at_detections(self, states: FloatArray) -> FloatArray:
        """``(B, N, 3)`` motion at each detection's time from ``(B, 2p)`` cycle parameters."""
        p = self.dof
        full = np.zeros((*self.dt.shape, 3))
        full[..., :p] = states[:, None, :p] + self.dt[..., None] * states[:, None, p:]
        return full

    def residuals(
        self, states: FloatArray, offsets: FloatArray, reduced: bool = True
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Jacobian rows ``(B, N, 2p)``, residuals, azimuth gradients ``g`` and effective
        variances, for cycle parameters ``(B, 2p)`` = (motion, its rate of change).

        With ``reduced`` the residual is ODR's ``e(theta~) - g (theta~ - theta)``: the
        per-detection true azimuths ``theta~`` eliminated to first order (the same
        elimination as the single-cycle ODR), which removes the errors-in-variables bias
        of a plain weighted least-squares fit in ``sigma_azimuth^2``.
        """
        theta = self.base + offsets[self.sensor] + self.dtheta
        a = system_matrix(theta, self.x, self.y, self.dof)
        motion = self._at_detections(states)
        e = self.vr + np.einsum("bni,bni->bn", a, motion[..., : self.dof])
        g = azimuth_gradient(motion, theta, self.x, self.y)
        var = self.var_v + g * g * self.var_t
        if reduced:
            e = e - g * self.dtheta
        return np.concatenate([a, a * self.dt[..., None]], axis=-1), e, g, var

    def update_azimuths(self, states: FloatArray, offsets: FloatArray) -> None:
        """One Gauss-Newton step of every detection's true azimuth (ODR nuisance)."""
        if self.var_t == 0.0:
            return
        _, e, g, var = self.residuals(states, offsets, reduced=False)
        step = -(g * self.var_t * e + self.var_v * self.dtheta) / var
        new = np.clip(self.dtheta + step, -self.max_dtheta, self.max_dtheta)
        self.dtheta = np.where(self.inlier, new, 0.0)

    def cost(self, states: FloatArray, offsets: FloatArray) -> float:
        _, e, _, var = self.residuals(states, offsets)
        z = e / np.sqrt(var)
        prior = 0.5 * np.sum(states[:, self.dof :] ** 2 * self.rate_prior)
        return float(np.sum(np.where(self.inlier, huber_cost(z, self.huber), 0.0)) + prior)

    def normal_equations(self, states: FloatArray, offsets: FloatArray) -> tuple[Any, ...]:
        """``A_c (B,p,p)``, ``B_c (B,p,M)``, ``D (M,)``, ``r_c (B,p)``, ``r_delta (M,)``."""
        a, e, g, var = self.residuals(states, offsets)
        z = e / np.sqrt(var)
        w = np.where(self.inlier, huber_weight(z, self.huber) / var, 0.0)
        p = self.dof
        a_c = np.einsum("bn,bni,bnj->bij", w, a, a)
        a_c[:, np.arange(p, 2 * p), np.arange(p, 2 * p)] += self.rate_prior
        r_c = -np.einsum("bn,bni->bi", w * e, a)
        r_c[:, p:] -= states[:, p:] * self.rate_prior
        wg = w * g
        m = self.radar.shape[-1]
        b_c = np.zeros((a.shape[0], 2 * p, m))
        d = np.zeros(m)
        r_d = np.zeros(m)
        for j in range(m):  # one radar at a time keeps the work arrays (B, N)
            wg_j = np.where(self.radar[..., j], wg, 0.0)
            b_c[:, :, j] = np.einsum("bn,bni->bi", wg_j, a)
            d[j] = np.sum(wg_j * g)
            r_d[j] = -np.sum(wg_j * e)
        return a_c, b_c, d, r_c, r_d


def schur_complement(
    a_c: FloatArray, b_c: FloatArray, d: FloatArray, r_c: FloatArray, r_d: FloatArray
):
    """Eliminate the per-cycle motions: offsets' information ``S``, right side, and the
    per-cycle solves needed for the back-substitution."""
    p = a_c.shape[-1]
    scale = np.trace(a_c, axis1=1, axis2=2)[:, None, None] / p
    a_reg = a_c + 1e-12 * scale * np.eye(p)
    a_inv_b = np.linalg.solve(a_reg, b_c)
    a_inv_r = np.linalg.solve(a_reg, r_c[..., None])[..., 0]
    info = np.diag(d) - np.einsum("bim,bin->mn", b_c, a_inv_b)
    info = 0.5 * (info + info.T)
    rhs = r_d - np.einsum("bim,bi->m", b_c, a_inv_r)
    return info, rhs, a_inv_b, a_inv_r


def coarse_offsets(
    base: FloatArray,
    offsets: FloatArray,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
    min_speed: float,
    min_cycles: int,
    gate: float,
    step: float,
    max_offset: float,
    rng: np.random.Generator,
) -> FloatArray:
    """Each radar's offset by consensus: the motion of every cycle from the *other* radars
    (RANSAC + ODR), then the offset on a grid that makes most of this radar's detections
    stationary (MSAC score), refined by a parabola. Robust to one badly mounted radar that
    RANSAC would otherwise label as all moving."""
    m = base.shape[0]
    out = offsets.copy()
    grid = np.arange(-max_offset, max_offset + 0.5 * step, step)
    for j in range(m):
        own = mask & (sensor == j)
        if not own.any():
            continue
        current = base.copy()
        current[:, 2] += out
        est = EgoMotionEstimator(
            current, dof=dof, sigma_azimuth=sigma_azimuth, sigma_velocity=sigma_velocity, seed=rng
        )
        batch = est.estimate_batch(sensor, azimuth, vr, mask & ~own)
        rows = batch.valid & (np.abs(batch.state[:, 1]) >= max(min_speed, 1e-9))
        if rows.sum() < min_cycles:
            continue
        sel = own[rows]
        state = np.broadcast_to(batch.state[rows][:, None, :], (*sel.shape, 3))[sel]
        az = azimuth[rows][sel]
        v = vr[rows][sel]
        if az.size > COARSE_MAX_DETECTIONS:  # consensus needs no more; bounds the memory
            pick = rng.choice(az.size, COARSE_MAX_DETECTIONS, replace=False)
            state, az, v = state[pick], az[pick], v[pick]
        x, y, yaw = base[j]
        score = np.empty(grid.size)
        for lo in range(0, grid.size, 16):  # (16, K) work arrays
            theta = yaw + az[None, :] + grid[lo : lo + 16, None]
            e = v[None, :] + np.einsum("gki,ki->gk", system_matrix(theta, x, y, 3), state)
            g = azimuth_gradient(state[None], theta, x, y)
            var = sigma_velocity**2 + g * g * sigma_azimuth**2
            score[lo : lo + 16] = np.maximum(0.0, 1.0 - e * e / (gate**2 * var)).sum(axis=1)
        k = int(np.argmax(score))
        best = grid[k]
        if 0 < k < grid.size - 1:
            lo, mid, hi = score[k - 1], score[k], score[k + 1]
            denom = lo - 2 * mid + hi
            if denom < 0:
                best += 0.5 * step * (lo - hi) / denom
        out[j] = float(np.clip(best, -max_offset, max_offset))
    return out


class FitOutcome(NamedTuple):
    offsets: FloatArray
    info: FloatArray
    status: CalibrationStatus
    message: str
    iterations: int
    n_selected: int
    used: NDArray[np.bool_]
    states: FloatArray


def fit_offsets(
    base: FloatArray,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    dt: FloatArray,
    *,
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
    max_yaw_rate: float,
    min_speed: float,
    min_inliers: int,
    max_std: float,
    max_offset: float,
    max_step: float,
    huber: float,
    gate: float,
    coarse_step: float,
    rounds: int,
    max_iterations: int,
    tolerance: float,
    rng: np.random.Generator,
    min_cycles: int = 20,
    update_std: float | None = None,
) -> FitOutcome:
    """The joint Gauss-Newton fit of all ``M`` offsets (common rotation included).

    Directions of offset space with a standard deviation above ``update_std`` (rad,
    default ``max_std``) are not updated and stay at zero; the caller decides afterwards
    what of the estimate it reports (a larger ``update_std`` keeps weak directions as
    free nuisances, so that dropping one of them later does not bias the others).
    """
    threshold = 1.0 / (max_std if update_std is None else update_std) ** 2
    n_cycles, m = sensor.shape[0], base.shape[0]
    offsets = np.zeros(m)
    if coarse_step > 0 and m > 1:
        for _ in range(2):
            offsets = coarse_offsets(
                base, offsets, sensor, azimuth, vr, mask, dof, sigma_azimuth,
                sigma_velocity, min_speed, min_cycles, gate, coarse_step, max_offset, rng,
            )  # fmt: skip
    iterations = 0
    status = CalibrationStatus.MAX_ITERATIONS
    used = np.zeros(n_cycles, dtype=bool)
    states_out = np.full((n_cycles, 3), np.nan)
    bounded = False
    problem = None
    for round_index in range(rounds):
        current = base.copy()
        current[:, 2] += offsets
        est = EgoMotionEstimator(
            current,
            dof=dof,
            solver="odr",
            sigma_azimuth=sigma_azimuth,
            sigma_velocity=sigma_velocity,
            seed=rng,
        )
        batch = est.estimate_batch(sensor, azimuth, vr, mask)
        omega, vx = batch.state[:, 0], batch.state[:, 1]
        moving = batch.valid & (np.abs(vx) >= max(min_speed, 1e-9))
        moving &= batch.n_inliers >= min_inliers
        # mount errors (also along directions left alone) bias the yaw rate in proportion
        # to speed: "straight" means near the median curvature of the moving cycles
        curvature = np.where(moving, omega / np.where(moving, vx, 1.0), np.nan)
        reference = float(np.nanmedian(curvature)) if moving.any() else 0.0
        select = moving & (np.abs(omega - reference * vx) <= max_yaw_rate)
        if select.sum() < min_cycles:
            if round_index == 0:
                return FitOutcome(
                    np.zeros(m), np.zeros((m, m)), CalibrationStatus.TOO_FEW_CYCLES, "",
                    iterations, int(select.sum()), select, states_out,
                )  # fmt: skip
            break
        used = select
        rows = np.flatnonzero(select)
        problem = JointProblem(
            base,
            sensor[rows],
            azimuth[rows],
            vr[rows],
            mask[rows],
            dof,
            sigma_azimuth,
            sigma_velocity,
            huber,
            gate,
            dt[rows],
        )
        states = np.concatenate([batch.state[rows, :dof], np.zeros((rows.size, dof))], axis=1)
        start_offsets = offsets.copy()
        status = CalibrationStatus.MAX_ITERATIONS
        for iteration in range(max_iterations):
            iterations += 1
            if iteration < 5:  # then frozen: detections toggling at the gate would cycle
                problem.update_gate(states, offsets)
            a_c, b_c, d, r_c, r_d = problem.normal_equations(states, offsets)
            info, rhs, a_inv_b, a_inv_r = schur_complement(a_c, b_c, d, r_c, r_d)
            lam, vec = np.linalg.eigh(info)
            keep = lam >= threshold
            step = vec[:, keep] @ ((vec[:, keep].T @ rhs) / lam[keep])
            largest = float(np.max(np.abs(step))) if step.size else 0.0
            alpha = min(1.0, max_step / largest) if largest > 0 else 1.0
            d_states = a_inv_r - np.einsum("bim,m->bi", a_inv_b, step)
            old = problem.cost(states, offsets)
            for _ in range(8):  # backtracking: the robust cost must not increase
                trial = np.clip(offsets + alpha * step, -max_offset, max_offset)
                trial_states = states + alpha * d_states
                if problem.cost(trial_states, trial) <= old * (1 + 1e-12):
                    break
                alpha *= 0.5
            else:  # no descent left along the step: a minimum to numerical precision
                status = CalibrationStatus.CONVERGED
                break
            bounded |= bool(np.any(np.abs(offsets + alpha * step) > max_offset))
            moved = float(np.max(np.abs(trial - offsets)))
            offsets, states = trial, trial_states
            problem.update_azimuths(states, offsets)
            if moved < tolerance:
                status = CalibrationStatus.CONVERGED
                break
        states_out = np.full((n_cycles, 3), np.nan)
        states_out[rows, :dof] = states[:, :dof]
        if dof == 2:
            states_out[rows, 2] = 0.0
        if round_index > 0 and np.max(np.abs(offsets - start_offsets)) < max(
            tolerance, 1e-2 * max_std
        ):
            break
    assert problem is not None
    # final information at the solution
    a_c, b_c, d, r_c, r_d = problem.normal_equations(states, offsets)
    info = schur_complement(a_c, b_c, d, r_c, r_d)[0]
    # poorly determined directions stay where they started (zero: the gauge), also
    # against what the coarse initialisation put there
    lam, vec = np.linalg.eigh(info)
    weak = vec[:, lam < threshold]
    offsets = offsets - weak @ (weak.T @ offsets)
    detail = ""
    if bounded or np.any(np.abs(offsets) >= max_offset):
        status = CalibrationStatus.BOUNDED
        detail = f"an offset reached the bound max_offset={max_offset} rad; "
    message = {
        CalibrationStatus.CONVERGED: "converged",
        CalibrationStatus.MAX_ITERATIONS: f"stopped after {max_iterations} iterations a round",
        CalibrationStatus.BOUNDED: "stopped at the offset bound (check the nominal mounts)",
    }[status]
    message = f"{message}: {detail}{int(used.sum())} of {n_cycles} fitting cycles used"
    return FitOutcome(offsets, info, status, message, iterations, int(used.sum()), used, states_out)
