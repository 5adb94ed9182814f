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
``max_std`` is left alone (not updated, reported).

What the data determine without assumptions: the radars' offsets *relative to each
other*. A common rotation ``u = (1, ..., 1)/sqrt(M)`` of all radars is nearly a gauge
freedom: in 3 DOF it is (on straight driving exactly) a rotation of the estimated velocity
plus a small yaw-rate coupling in turns; in 2 DOF it is fixed only by the no-side-slip
assumption at the reference point, i.e. it aligns the radars with the direction of travel
(the rear axle's thrust line), not with the body axes the mounts and the reference are
given in. By default the common rotation is a free nuisance of the fit and is neither
applied nor reported as determined (``common_rotation=False``: the applied offsets sum
to zero over the radars with data, the common direction has information 0);
``common_rotation=True`` estimates it too and names the assumption in the result.

Every result is validated on held-out cycles of the same recording
(:mod:`radar_ego_env.estimation.calibration_check`: the cycles are cut into blocks, every
other block fits, the rest judge the correction by the radars' robust consistency) and
refused (status ``REFUSED``, mounts unchanged, the reason in ``message``) unless the
interval of the improvement lies above zero. With ``common_rotation=True`` the check uses
the fit's own motion model, so in 2 DOF it rests on the same no-slip assumption.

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
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.calibration_check import (
    CalibrationValidation,
    split_blocks,
    validate_offsets,
)
from radar_ego_env.estimation.calibration_fit import CalibrationStatus, fit_offsets
from radar_ego_env.estimation.estimator import stack_cycles
from radar_ego_env.estimation.model import as_mount_array

__all__ = [
    "NO_SLIP_ASSUMPTION",
    "CalibrationResult",
    "CalibrationStatus",
    "CalibrationValidation",
    "calibrate_mounts",
]

FloatArray = NDArray[np.float64]

NO_SLIP_ASSUMPTION = (
    "no side slip at the reference point when driving straight (2-DOF model): the common "
    "rotation aligns the radars with the direction of travel (the rear axle's thrust "
    "line), which differs from the vehicle's body x axis by the wheel alignment's thrust "
    "angle, crosswind and road-crown slip"
)
"""The assumption a 2-DOF common rotation rests on (``CalibrationResult.assumption``)."""


@dataclass(frozen=True, repr=False)
class CalibrationResult:
    """Result of :func:`calibrate_mounts` (SciPy-style: ``status`` beside ``message``).

    Attributes:
        mounts: ``(M, 3)`` the mounts to use: nominal + ``yaw_offset`` when ``applied``,
            else the nominal mounts unchanged.
        yaw_offset: ``(M,)`` rad, estimated true boresight minus the given one (by default
            relative: no component along ``common_direction``), applied only if
            ``applied``.
        yaw_offset_std: ``(M,)`` rad, standard deviations within the determined directions
            (the component along a left-alone direction is not estimated: see
            ``determined``).
        covariance: ``(M, M)`` rad^2, covariance of ``yaw_offset`` (zero along the
            directions not estimated).
        information: ``(M,)`` 1/rad^2, eigenvalues of the offsets' information matrix
            (motions eliminated; by default the common rotation marginalised, its own
            direction with information 0), ascending.
        directions: ``(M, M)`` the matching unit eigenvectors (columns).
        determined: ``(M,)`` bool, which directions were estimated (std <= max_std).
        common_direction: ``(M,)`` unit vector of the common rotation of the radars with
            data.
        common_rotation_std: rad, standard deviation of the common rotation (including
            ``slip_angle_std``); inf when it was not estimated.
        assumption: the assumption the common rotation rests on ("" when not estimated).
        validation: the held-out check (:class:`CalibrationValidation`), None when there
            was nothing to check.
        status: :class:`CalibrationStatus`.
        message: what happened, in words.
        iterations: Gauss-Newton iterations over all rounds.
        n_cycles: cycles given.
        n_used: cycles used in the final round (of the fitting blocks).
        used: ``(B,)`` bool, the cycles used in the final round.
        held_out: ``(B,)`` bool, the cycles of the validation blocks.
        states: ``(B, 3)`` jointly fitted motion of the used cycles (NaN elsewhere).
    """

    mounts: FloatArray
    yaw_offset: FloatArray
    yaw_offset_std: FloatArray
    covariance: FloatArray
    information: FloatArray
    directions: FloatArray
    determined: NDArray[np.bool_]
    common_direction: FloatArray
    common_rotation_std: float
    assumption: str
    validation: CalibrationValidation | None
    status: CalibrationStatus
    message: str
    iterations: int
    n_cycles: int
    n_used: int
    used: NDArray[np.bool_]
    held_out: NDArray[np.bool_]
    states: FloatArray

    @property
    def success(self) -> bool:
        """True when the fit converged and passed the held-out check (``CONVERGED``)."""
        return self.status == CalibrationStatus.CONVERGED

    @property
    def applied(self) -> bool:
        """Whether ``mounts`` carry the offsets (not refused, not too few cycles)."""
        return self.status not in (CalibrationStatus.REFUSED, CalibrationStatus.TOO_FEW_CYCLES)

    @property
    def direction_std(self) -> FloatArray:
        """``(M,)`` rad, standard deviation along each eigen-direction (inf if none)."""
        with np.errstate(divide="ignore"):
            return np.where(self.information > 0, 1.0 / np.sqrt(self.information), np.inf)

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for JSON), angles in rad."""
        return {
            "status": self.status.name,
            "applied": self.applied,
            "message": self.message,
            "yaw_offset_rad": self.yaw_offset.tolist(),
            "yaw_offset_std_rad": self.yaw_offset_std.tolist(),
            "direction_std_rad": self.direction_std.tolist(),
            "determined": self.determined.tolist(),
            "common_rotation_std_rad": self.common_rotation_std,
            "assumption": self.assumption,
            "validation": None if self.validation is None else self.validation.as_dict(),
            "cycles_used": self.n_used,
            "cycles_held_out": int(self.held_out.sum()),
        }

    def __repr__(self) -> str:
        deg = np.rad2deg
        offsets = ", ".join(
            f"{deg(o):+.3f}±{deg(s):.3f}°"
            for o, s in zip(self.yaw_offset, self.yaw_offset_std, strict=True)
        )
        common = (
            "not estimated"
            if not np.isfinite(self.common_rotation_std)
            else f"±{deg(self.common_rotation_std):.3f}°"
        )
        return (
            f"CalibrationResult(status={self.status.name}, yaw_offset=[{offsets}], "
            f"common rotation {common}, "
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
    common_rotation: bool = False,
    slip_angle_std: float = 0.0,
    validation_blocks: int = 10,
    confidence: float = 0.95,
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
            radars at (nearly) one time; each cycle gets its own motion. Time-ordered
            (the validation blocks are contiguous runs of them).
        mounts: ``(M, 3)`` the given (nominal) mounts ``(x [m], y [m], yaw [rad])``.
        dof: 2 (no side slip, recommended on cars) or 3.
        sigma_azimuth: rad, azimuth noise.
        sigma_velocity: m/s, radial-velocity noise.
        common_rotation: also estimate and apply the common rotation of all radars. In
            2 DOF it rests on :data:`NO_SLIP_ASSUMPTION` (named in the result); in 3 DOF
            straight cycles do not determine it at all. Default: relative offsets only.
        slip_angle_std: rad, with ``common_rotation``: the spread you assume for the
            side-slip angle at the reference point on straight driving (thrust angle,
            crosswind), added to the common rotation's variance (0: statistical only).
        validation_blocks: held-out blocks ``K`` (>= 2): the cycles are cut into ``2 K``
            contiguous blocks, the even ones fit, the odd ones validate.
        confidence: of the held-out improvement's interval (two-sided Student-t over
            the blocks).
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
            joint model are not counted as stationary (recomputed every iteration); also
            the truncation of the held-out robust cost.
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
        A :class:`CalibrationResult`; use its ``mounts`` (nominal when refused).

    Raises:
        ValueError: bad mounts, dof, non-positive sigmas or settings.

    Examples:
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
        ...           for _ in range(200)]
        >>> r = calibrate_mounts(cycles, nominal, dof=2)
        >>> r.status.name, r.validation.improved, int(r.determined.sum())
        ('CONVERGED', True, 3)
        >>> relative = error - error.mean()  # what the default estimates
        >>> bool(np.all(np.abs(r.yaw_offset - relative) < 4 * r.yaw_offset_std))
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
    if not (np.isfinite(slip_angle_std) and slip_angle_std >= 0):
        raise ValueError(f"slip_angle_std must be finite and >= 0, got {slip_angle_std!r}")
    if min_speed < 0 or rounds < 1 or max_iterations < 1:
        raise ValueError("min_speed must be >= 0, rounds and max_iterations >= 1")
    if isinstance(validation_blocks, bool) or int(validation_blocks) < 2:
        raise ValueError(f"validation_blocks must be an integer >= 2, got {validation_blocks!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    cycles = list(cycles)
    sensor, azimuth, vr, mask = stack_cycles(cycles)
    n_cycles = sensor.shape[0]
    dt = _relative_times(cycles, times, mask)
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    fit_block, held_block = split_blocks(n_cycles, int(validation_blocks))
    fit_rows, held_rows = np.flatnonzero(fit_block >= 0), np.flatnonzero(held_block >= 0)
    held_out = held_block >= 0
    settings = dict(
        dof=dof,
        sigma_azimuth=sigma_azimuth,
        sigma_velocity=sigma_velocity,
        max_yaw_rate=max_yaw_rate,
        min_speed=min_speed,
        min_inliers=min_inliers,
        max_std=max_std,
        max_offset=max_offset,
        max_step=max_step,
        huber=huber,
        gate=gate,
        coarse_step=coarse_step,
        rounds=rounds,
        max_iterations=max_iterations,
        tolerance=tolerance,
        min_cycles=min_cycles,
        rng=rng,
        # relative offsets: the common rotation (and any weak direction) stays a free
        # nuisance of the fit, dropped afterwards from what is reported
        update_std=max_std if common_rotation else max_offset,
    )
    fit = fit_offsets(
        base, sensor[fit_rows], azimuth[fit_rows], vr[fit_rows], mask[fit_rows], dt[fit_rows],
        **settings,
    )  # fmt: skip
    used = np.zeros(n_cycles, dtype=bool)
    used[fit_rows] = fit.used
    states = np.full((n_cycles, 3), np.nan)
    states[fit_rows] = fit.states
    report = _report(fit.offsets, fit.info, max_std, common_rotation, slip_angle_std, dof)
    common = dict(n_cycles=n_cycles, used=used, held_out=held_out, states=states)
    if fit.n_selected < min_cycles:
        return _result(
            base, report, CalibrationStatus.TOO_FEW_CYCLES, None,
            f"only {fit.n_selected} straight, moving cycles in the fitting blocks (need "
            f"{min_cycles}; |yaw_rate| <= {max_yaw_rate} rad/s, |vx| >= {min_speed} m/s, "
            f">= {min_inliers} stationary detections); mounts unchanged",
            fit.iterations, **common,
        )  # fmt: skip
    status, message = fit.status, fit.message
    validation = None
    if np.any(report.offsets != 0.0):
        corrected = base.copy()
        corrected[:, 2] += report.offsets
        validation = validate_offsets(
            base, corrected, sensor[held_rows], azimuth[held_rows], vr[held_rows],
            mask[held_rows], held_block[held_rows], dof, sigma_azimuth, sigma_velocity,
            min_speed=min_speed, gate=gate, confidence=confidence,
            relative=not common_rotation, seed=int(rng.integers(2**31)),
        )  # fmt: skip
        message += f"; validation: {validation.message}"
        if not validation.improved:
            status = CalibrationStatus.REFUSED
            message = f"refused, mounts unchanged: {validation.message}; fit: {fit.message}"
    else:
        message += "; nothing determined to apply"
    return _result(base, report, status, validation, message, fit.iterations, **common)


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


class _Report(NamedTuple):
    offsets: FloatArray
    covariance: FloatArray
    information: FloatArray
    directions: FloatArray
    determined: NDArray[np.bool_]
    common_direction: FloatArray
    common_std: float
    assumption: str
    note: str


def _report(
    offsets: FloatArray,
    info: FloatArray,
    max_std: float,
    common_rotation: bool,
    slip_angle_std: float,
    dof: int,
) -> _Report:
    """What is reported and applied: the relative offsets (common rotation marginalised)
    or, on request, all of them with the assumption the common rotation rests on."""
    m = offsets.size
    diag = np.diag(info)
    active = diag > 1e-12 * max(float(diag.max(initial=0.0)), 1e-300)
    if not active.any():
        active = np.ones(m, dtype=bool)
    u = active / np.sqrt(active.sum())
    threshold = 1.0 / max_std**2
    if common_rotation:
        lam, vec = np.linalg.eigh(info)
        lam = np.maximum(lam, 0.0)
        keep = lam >= threshold
        cov = (vec[:, keep] / lam[keep]) @ vec[:, keep].T
        out = vec[:, keep] @ (vec[:, keep].T @ offsets)
        residual = float(np.linalg.norm(u - vec[:, keep] @ (vec[:, keep].T @ u)))
        if residual < 1e-3:
            cov = cov + slip_angle_std**2 * np.outer(u, u)
            common_std = float(np.sqrt(max(u @ cov @ u, 0.0)))
            assumption = NO_SLIP_ASSUMPTION if dof == 2 else ""
            note = f"common rotation estimated (std {np.rad2deg(common_std):.3f} deg)"
            if dof == 2:
                note += ", assuming no side slip at the reference point when driving straight"
        else:
            common_std, assumption = float("inf"), ""
            note = "common rotation requested but not determined by these cycles"
            if dof == 3:
                note += " (in 3 DOF straight driving leaves it free: it is side slip)"
        return _Report(out, cov, lam, vec, keep, u, common_std, assumption, note)
    # relative only: offsets = Q alpha + u gamma, gamma a free nuisance (marginalised)
    q = np.linalg.svd(u[None, :])[2][1:].T  # (M, M-1) orthonormal basis of u's complement
    s_qq, s_qu, s_uu = q.T @ info @ q, q.T @ info @ u, float(u @ info @ u)
    marginal = s_qq
    if s_uu > 1e-9 * max(float(np.trace(info)), 1e-300):
        marginal = s_qq - np.outer(s_qu, s_qu) / s_uu
    lam_r, vec_r = np.linalg.eigh(0.5 * (marginal + marginal.T))
    lam_r = np.maximum(lam_r, 0.0)
    directions = np.concatenate([u[:, None], q @ vec_r], axis=1)
    lam = np.concatenate([[0.0], lam_r])
    keep = lam >= threshold
    keep[0] = False
    cov = (directions[:, keep] / lam[keep]) @ directions[:, keep].T
    out = directions[:, keep] @ (directions[:, keep].T @ offsets)
    note = (
        "common rotation not estimated (relative offsets only: it rests on an assumption, "
        "see common_rotation=True)"
    )
    return _Report(out, cov, lam, directions, keep, u, float("inf"), "", note)


def _result(
    base: FloatArray,
    report: _Report,
    status: CalibrationStatus,
    validation: CalibrationValidation | None,
    message: str,
    iterations: int,
    n_cycles: int,
    used: NDArray[np.bool_],
    held_out: NDArray[np.bool_],
    states: FloatArray,
) -> CalibrationResult:
    keep, vec = report.determined, report.directions
    m = keep.size
    if status != CalibrationStatus.TOO_FEW_CYCLES:
        left = [
            k for k in np.flatnonzero(~keep) if not np.allclose(vec[:, k], report.common_direction)
        ]
        if left:
            weak = ", ".join("[" + " ".join(f"{v:+.2f}" for v in vec[:, k]) + "]" for k in left)
            message += f"; {len(left)} of {m} directions left alone (std > max_std): {weak}"
        message += f"; {int(keep.sum())} of {m} directions determined; {report.note}"
    mounts = base.copy()
    result_status = status
    if status not in (CalibrationStatus.REFUSED, CalibrationStatus.TOO_FEW_CYCLES):
        mounts[:, 2] += report.offsets
    return CalibrationResult(
        mounts=mounts,
        yaw_offset=report.offsets.copy(),
        yaw_offset_std=np.sqrt(np.maximum(np.diag(report.covariance), 0.0)),
        covariance=report.covariance,
        information=report.information,
        directions=vec,
        determined=keep,
        common_direction=report.common_direction,
        common_rotation_std=report.common_std,
        assumption=report.assumption,
        validation=validation,
        status=result_status,
        message=message,
        iterations=iterations,
        n_cycles=n_cycles,
        n_used=int(used.sum()),
        used=used.copy(),
        held_out=held_out.copy(),
        states=states,
    )
