"""Truth-free calibration of the radars' mounting yaw from ordinary driving.

Formulation (no reference odometry): every selected cycle ``c`` has its own motion
``s_c`` (2 or 3 DOF), every radar ``j`` a yaw offset ``delta_j`` (true boresight minus the
given one). A stationary detection ``i`` of radar ``j`` in cycle ``c`` gives the residual

    r_i = v_D,i + R(beta_j + delta_j + theta_s,i) . s_c,
    dr_i/ds_c = R(theta_i) = a_i,     dr_i/d delta_j = g_i = d(R s)/d theta,

weighted by its effective variance ``sigma_v^2 + g_i^2 sigma_theta^2`` and a Huber
weight. Gauss-Newton on all unknowns at once: the normal equations are block-arrow
shaped, so the per-cycle motions are eliminated *jointly* (Schur complement, one small
``dof x dof`` solve per cycle) leaving an ``M x M`` system for the offsets,

    S = D - sum_c B_c^T A_c^-1 B_c,      S . d_delta = r_delta - sum_c B_c^T A_c^-1 r_c,

then the motions follow by back-substitution. ``S`` is the information matrix of the
offsets with the motions unknown: its eigen-decomposition says how well each direction
of offset space is determined. A direction whose standard deviation would exceed
``max_std`` is left alone (not updated, reported). Typical weak direction: a common
rotation of radars that share one longitudinal position looks like a yaw rate (2 DOF)
and, in 3 DOF, any common rotation looks like side slip when driving straight.

Robustness: only straight, moving cycles are used (``|yaw_rate| <= max_yaw_rate``,
``|vx| >= min_speed``; "straight" is measured relative to the median
curvature, because mount errors bias every cycle's yaw rate in proportion to speed); the
stationary detections come from the estimator's RANSAC (redone each round with the
corrected mounts) and carry Huber weights. Never diverges: steps are limited to
``max_step`` and backtracked until the robust cost decreases, offsets are bounded by
``max_offset`` (status ``BOUNDED`` says so), undetermined directions do not move.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.calibration_fit import JointProblem, schur_complement
from radar_ego_env.estimation.estimator import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.model import as_mount_array, azimuth_gradient, system_matrix

__all__ = ["CalibrationResult", "CalibrationStatus", "calibrate_mounts"]

FloatArray = NDArray[np.float64]
_COARSE_MAX_DETECTIONS = 50_000  # per radar, for the coarse initialisation


class CalibrationStatus(IntEnum):
    """Outcome of :func:`calibrate_mounts` (``0`` = success)."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    TOO_FEW_CYCLES = 2
    BOUNDED = 3


@dataclass(frozen=True, repr=False)
class CalibrationResult:
    """Result of :func:`calibrate_mounts` (SciPy-style: ``status`` beside ``message``).

    Attributes:
        mounts: ``(M, 3)`` corrected mounts (yaw + ``yaw_offset``).
        yaw_offset: ``(M,)`` rad, estimated true boresight minus the given one.
        yaw_offset_std: ``(M,)`` rad, standard deviations within the determined directions
            (the component along a left-alone direction is not estimated: see
            ``determined``).
        covariance: ``(M, M)`` rad^2, pseudo-inverse of the information on the determined
            directions.
        information: ``(M,)`` 1/rad^2, eigenvalues of the offsets' information matrix
            (motions eliminated), ascending.
        directions: ``(M, M)`` the matching unit eigenvectors (columns).
        determined: ``(M,)`` bool, which directions were estimated (std <= max_std).
        status: :class:`CalibrationStatus`.
        message: what happened, in words.
        iterations: Gauss-Newton iterations over all rounds.
        n_cycles: cycles given.
        n_used: cycles used in the final round.
        used: ``(B,)`` bool, the cycles used in the final round.
        states: ``(B, 3)`` jointly fitted motion of the used cycles (NaN elsewhere).
    """

    mounts: FloatArray
    yaw_offset: FloatArray
    yaw_offset_std: FloatArray
    covariance: FloatArray
    information: FloatArray
    directions: FloatArray
    determined: NDArray[np.bool_]
    status: CalibrationStatus
    message: str
    iterations: int
    n_cycles: int
    n_used: int
    used: NDArray[np.bool_]
    states: FloatArray

    @property
    def success(self) -> bool:
        """True when the fit converged (``status == CONVERGED``)."""
        return self.status == CalibrationStatus.CONVERGED

    @property
    def direction_std(self) -> FloatArray:
        """``(M,)`` rad, standard deviation along each eigen-direction (inf if none)."""
        with np.errstate(divide="ignore"):
            return np.where(self.information > 0, 1.0 / np.sqrt(self.information), np.inf)

    def __repr__(self) -> str:
        deg = np.rad2deg
        offsets = ", ".join(
            f"{deg(o):+.3f}±{deg(s):.3f}°"
            for o, s in zip(self.yaw_offset, self.yaw_offset_std, strict=True)
        )
        return (
            f"CalibrationResult(status={self.status.name}, yaw_offset=[{offsets}], "
            f"determined={int(self.determined.sum())}/{self.determined.size}, "
            f"used={self.n_used}/{self.n_cycles} cycles, iterations={self.iterations})"
        )


def _as_positive(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")
    return value


def calibrate_mounts(
    cycles: Iterable[Any],
    mounts: ArrayLike,
    dof: int = 2,
    sigma_azimuth: float = float(np.deg2rad(1.0)),
    sigma_velocity: float = 0.1,
    *,
    max_yaw_rate: float = 0.02,
    min_speed: float = 3.0,
    min_inliers: int = 8,
    min_cycles: int = 20,
    max_std: float = float(np.deg2rad(0.1)),
    max_offset: float = 0.2,
    max_step: float = 0.05,
    huber: float = 2.0,
    gate: float = 4.0,
    coarse_step: float = 0.0025,
    rounds: int = 3,
    max_iterations: int = 20,
    tolerance: float = 1e-5,
    times: Iterable[ArrayLike] | None = None,
    seed: int | np.random.Generator | None = 0,
) -> CalibrationResult:
    """Estimate per-radar mounting-yaw offsets from radar cycles alone (see module doc).

    Args:
        cycles: radar cycles as accepted by :func:`stack_cycles` (tuples or objects with
            ``sensor, azimuth, radial_velocity``), each with detections of one or more
            radars at (nearly) one time; each cycle gets its own motion.
        mounts: ``(M, 3)`` the given (nominal) mounts ``(x [m], y [m], yaw [rad])``.
        dof: 2 (no side slip, recommended on cars) or 3.
        sigma_azimuth: rad, azimuth noise.
        sigma_velocity: m/s, radial-velocity noise.
        max_yaw_rate: rad/s, largest yaw rate of a cycle used (straight driving).
        min_speed: m/s, smallest ``|vx|`` of a cycle used.
        min_inliers: fewest stationary detections of a cycle used.
        min_cycles: fewest usable cycles to attempt a fit.
        max_std: rad, a direction of offset space is estimated only if its standard
            deviation is at most this; others are left alone.
        max_offset: rad, bound on every offset.
        max_step: rad, largest change of any offset in one iteration.
        huber: Huber threshold in effective standard deviations.
        gate: detections farther than this many effective standard deviations from the
            joint model are not counted as stationary (recomputed every iteration).
        coarse_step: rad, grid step of the coarse per-radar initialisation (each radar's
            offset by consensus against the motion seen by the other radars, over
            ``[-max_offset, max_offset]``); 0 skips it.
        rounds: selection / labelling rounds (RANSAC redone with the corrected mounts).
        max_iterations: Gauss-Newton iterations per round.
        tolerance: rad, stop when no offset changes by more.
        times: optional per-cycle arrays of each detection's time (s, any origin), e.g.
            when a cycle groups radars that fired at different times; default: a cycle's
            ``detection_time`` attribute if it has one (``CycleGroup``), else one time per
            cycle. With times, each cycle's motion is linear in time (motion + rate), so
            acceleration within a group does not leak into the offsets.
        seed: for the estimator's RANSAC.

    Returns:
        A :class:`CalibrationResult`.

    Raises:
        ValueError: bad mounts, dof, non-positive sigmas or settings.

    Example:
        >>> import numpy as np
        >>> from radar_ego_env.radar import RadarSensorModel, default_mounts
        >>> from radar_ego_env.estimation import as_mount_array, calibrate_mounts
        >>> nominal = as_mount_array(default_mounts())
        >>> error = np.deg2rad([0.5, -0.3, 2.0, 0.0])  # true minus nominal boresight
        >>> true = nominal + np.c_[np.zeros((4, 2)), error]
        >>> model = RadarSensorModel({"mounts": true.tolist(), "occlusion": False})
        >>> rng = np.random.default_rng(0)
        >>> cycles = [model.sample_cycle(model.random_points_in_view(50, rng),
        ...                              np.zeros((50, 2)), np.zeros(50, int),
        ...                              [0.0, rng.uniform(5, 25), 0.0], rng).cycle
        ...           for _ in range(100)]
        >>> r = calibrate_mounts(cycles, nominal, dof=2)
        >>> r.status.name, int(r.determined.sum())  # front pair's common turn ~ a yaw rate
        ('CONVERGED', 3)
        >>> z = (r.directions.T @ (r.yaw_offset - error)) * np.sqrt(r.information)
        >>> bool(np.all(np.abs(z[r.determined]) < 4))  # z-test of the determined directions
        True
    """
    base = as_mount_array(mounts)
    if dof not in (2, 3) or isinstance(dof, bool):
        raise ValueError(f"dof must be 2 or 3, got {dof!r}")
    for name, value in (
        ("sigma_velocity", sigma_velocity),
        ("max_yaw_rate", max_yaw_rate),
        ("max_std", max_std),
        ("max_offset", max_offset),
        ("max_step", max_step),
        ("huber", huber),
        ("tolerance", tolerance),
    ):
        _as_positive(name, value)
    if not (np.isfinite(sigma_azimuth) and sigma_azimuth >= 0):
        raise ValueError(f"sigma_azimuth must be finite and >= 0, got {sigma_azimuth!r}")
    if min_speed < 0 or rounds < 1 or max_iterations < 1:
        raise ValueError("min_speed must be >= 0, rounds and max_iterations >= 1")
    cycles = list(cycles)
    sensor, azimuth, vr, mask = stack_cycles(cycles)
    n_cycles, m = sensor.shape[0], base.shape[0]
    dt = _relative_times(cycles, times, mask)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)

    offsets = np.zeros(m)
    if coarse_step > 0 and m > 1:
        for _ in range(2):
            offsets = _coarse_offsets(
                base,
                offsets,
                sensor,
                azimuth,
                vr,
                mask,
                dof,
                sigma_azimuth,
                sigma_velocity,
                min_speed,
                min_cycles,
                gate,
                coarse_step,
                max_offset,
                rng,
            )
    iterations = 0
    status = CalibrationStatus.MAX_ITERATIONS
    used = np.zeros(n_cycles, dtype=bool)
    states_out = np.full((n_cycles, 3), np.nan)
    info = np.zeros((m, m))
    bounded = False
    detail = ""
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
                return _result(
                    base,
                    np.zeros(m),
                    np.zeros((m, m)),
                    max_std,
                    CalibrationStatus.TOO_FEW_CYCLES,
                    f"only {int(select.sum())} straight, moving cycles (need {min_cycles}; "
                    f"|yaw_rate| <= {max_yaw_rate} rad/s, |vx| >= {min_speed} m/s, "
                    f">= {min_inliers} stationary detections); mounts unchanged",
                    iterations,
                    n_cycles,
                    select,
                    states_out,
                )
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
            keep = lam >= 1.0 / max_std**2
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
    # final information at the solution
    a_c, b_c, d, r_c, r_d = problem.normal_equations(states, offsets)
    info = schur_complement(a_c, b_c, d, r_c, r_d)[0]
    # poorly determined directions stay where they started (zero: the gauge), also
    # against what the coarse initialisation put there
    lam, vec = np.linalg.eigh(info)
    weak = vec[:, lam < 1.0 / max_std**2]
    offsets = offsets - weak @ (weak.T @ offsets)
    if bounded or np.any(np.abs(offsets) >= max_offset):
        status = CalibrationStatus.BOUNDED
        detail += f"an offset reached the bound max_offset={max_offset} rad; "
    message = {
        CalibrationStatus.CONVERGED: "converged",
        CalibrationStatus.MAX_ITERATIONS: f"stopped after {max_iterations} iterations a round",
        CalibrationStatus.BOUNDED: "stopped at the offset bound (check the nominal mounts)",
    }[status]
    return _result(
        base,
        offsets,
        info,
        max_std,
        status,
        f"{message}: {detail}{int(used.sum())} of {n_cycles} cycles used",
        iterations,
        n_cycles,
        used,
        states_out,
    )


def _relative_times(
    cycles: list[Any], times: Iterable[ArrayLike] | None, mask: NDArray[np.bool_]
) -> FloatArray:
    """``(B, N)`` detection times relative to their cycle's mean (s), zero if unknown."""
    if times is None:
        found = [getattr(c, "detection_time", None) for c in cycles]
        if not found or any(t is None for t in found):
            return np.zeros(mask.shape)
        times = found
    rows = [np.asarray(t, dtype=float).reshape(-1) for t in times]
    if len(rows) != mask.shape[0]:
        raise ValueError(f"times must have one array per cycle ({mask.shape[0]}), got {len(rows)}")
    out = np.zeros(mask.shape)
    for i, t in enumerate(rows):
        n = int(mask[i].sum())
        if t.shape[0] != n or not np.all(np.isfinite(t)):
            raise ValueError(f"times[{i}] must hold {n} finite detection times")
        out[i, :n] = t - t.mean() if n else t
    return out


def _coarse_offsets(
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
        if az.size > _COARSE_MAX_DETECTIONS:  # consensus needs no more; bounds the memory
            pick = rng.choice(az.size, _COARSE_MAX_DETECTIONS, replace=False)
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


def _result(
    base: FloatArray,
    offsets: FloatArray,
    info: FloatArray,
    max_std: float,
    status: CalibrationStatus,
    message: str,
    iterations: int,
    n_cycles: int,
    used: NDArray[np.bool_],
    states: FloatArray,
) -> CalibrationResult:
    lam, vec = np.linalg.eigh(info)
    lam = np.maximum(lam, 0.0)
    keep = lam >= 1.0 / max_std**2
    cov = (vec[:, keep] / lam[keep]) @ vec[:, keep].T
    n_keep, m = int(keep.sum()), lam.size
    if status != CalibrationStatus.TOO_FEW_CYCLES:
        if n_keep < m:
            weak = ", ".join(
                "[" + " ".join(f"{v:+.2f}" for v in vec[:, k]) + "]" for k in np.flatnonzero(~keep)
            )
            message += f"; {m - n_keep} of {m} directions left alone (std > max_std): {weak}"
        else:
            message += f"; all {m} directions determined"
    mounts = base.copy()
    mounts[:, 2] += offsets
    return CalibrationResult(
        mounts=mounts,
        yaw_offset=offsets.copy(),
        yaw_offset_std=np.sqrt(np.maximum(np.diag(cov), 0.0)),
        covariance=cov,
        information=lam,
        directions=vec,
        determined=keep,
        status=status,
        message=message,
        iterations=iterations,
        n_cycles=n_cycles,
        n_used=int(used.sum()),
        used=used.copy(),
        states=states,
    )
