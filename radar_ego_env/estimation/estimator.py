"""Instantaneous ego-motion from one cycle of several Doppler radars (Kellner et al.).

RANSAC on the system motion equation separates stationary detections from moving
targets and clutter; LSQ, weighted LSQ or ODR then fits the velocity profile of the
inliers in 2-DOF (Ackermann, ``vy = 0``) or 3-DOF form, with its covariance. Every
detection is labelled stationary or not from the final model.

Example:
    >>> import numpy as np
    >>> from radar_ego_env.estimation import RadarMount, EgoMotionEstimator
    >>> from radar_ego_env.estimation.model import stationary_radial_velocity
    >>> mounts = [RadarMount(5.0, 1.0, np.deg2rad(45)), RadarMount(5.0, -1.0, np.deg2rad(-45)),
    ...           RadarMount(0.0, 1.0, np.deg2rad(135)), RadarMount(0.0, -1.0, np.deg2rad(-135))]
    >>> rng = np.random.default_rng(0)
    >>> sensor = rng.integers(0, 4, 60)
    >>> azimuth = rng.uniform(-0.7, 0.7, 60)
    >>> m = np.array([[mt.x, mt.y, mt.yaw] for mt in mounts])
    >>> truth = np.array([0.1, 12.0, 0.2])
    >>> vr = stationary_radial_velocity(truth, m[sensor, 2] + azimuth, m[sensor, 0], m[sensor, 1])
    >>> est = EgoMotionEstimator(mounts, dof=3, solver="odr", seed=0)
    >>> r = est.estimate(sensor=sensor, azimuth=azimuth, radial_velocity=vr)
    >>> bool(r.valid), np.allclose(r.state, truth), int(r.stationary.sum())
    (True, True, 60)
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.model import RadarMount, as_mount_array
from radar_ego_env.estimation.ransac import clutter_density, mixture_weights, ransac, residuals
from radar_ego_env.estimation.result import BatchEgoMotionResult, EgoMotionResult
from radar_ego_env.estimation.solvers import fit_lsq, fit_odr, fit_wlsq, make_geometry

__all__ = [
    "SOLVERS",
    "EgoMotionEstimator",
    "PreparedCycles",
    "estimate_ego_motion",
    "stack_cycles",
]

SOLVERS = ("lsq", "wlsq", "odr")
_SUB_BATCH = 256  # cycles processed at once (bounds the work arrays)


class PreparedCycles(NamedTuple):
    """Validated ``(B, N)`` cycles with the cosines and sines of their vehicle-frame
    azimuths, from :meth:`EgoMotionEstimator.prepare` (treat as read-only)."""

    mounts: NDArray[np.float64]
    sensor: NDArray[np.int64]
    azimuth: NDArray[np.float64]
    radial_velocity: NDArray[np.float64]
    usable: NDArray[np.bool_]
    cos: NDArray[np.float64]
    sin: NDArray[np.float64]
    n_detections: int


def _check_positive(name: str, value: float, allow_zero: bool = False) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be a number, got {value!r}") from err
    if not np.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {bound}, got {value!r}")
    return value


class EgoMotionEstimator:
    """Estimates ``(yaw_rate, vx, vy)`` of the rear axle from one radar cycle.

    Args:
        mounts: the radars' mounting poses, a sequence of :class:`RadarMount` or an
            ``(M, 3)`` array of ``(x [m], y [m], yaw [rad])`` in the vehicle frame.
        dof: 2 (Ackermann: no side slip at the rear axle, ``vy = 0``) or 3.
        solver: ``"lsq"``, ``"wlsq"`` (weights from each detection's effective noise) or
            ``"odr"`` (maximum likelihood with azimuth and radial-velocity noise).
        sigma_azimuth: azimuth noise, rad (standard deviation).
        sigma_velocity: radial-velocity noise, m/s (standard deviation).
        outlier_rejection: run RANSAC first (True) or fit all usable detections.
        em_iterations: after RANSAC, EM steps towards the maximum-likelihood fit under a
            mixture of stationary targets (Gaussian residuals) and uniform clutter: each
            detection is weighted by its posterior probability of being stationary, so
            clutter that happens to lie near the velocity profile counts less. A cycle
            without outliers is unchanged. 0 fits the RANSAC inliers only.
        inlier_threshold: the inlier gate, in effective standard deviations.
        success_probability: RANSAC's probability of drawing an all-inlier sample; sets
            the adaptive number of hypotheses.
        max_iterations: cap on RANSAC hypotheses a cycle.
        min_inliers: fewest inliers for a valid estimate (default ``dof + 1``).
        odr_max_iterations, odr_tolerance: Gauss-Newton cap and stopping step (in
            standard deviations of the estimate).
        seed: an int, a ``np.random.Generator`` or None, for RANSAC's sampling.

    Raises:
        ValueError: no mounts, ``dof`` not 2 or 3, unknown solver, negative sigma...
    """

    def __init__(
        self,
        mounts: Sequence[RadarMount] | ArrayLike,
        dof: int = 3,
        solver: str = "odr",
        sigma_azimuth: float = float(np.deg2rad(1.0)),
        sigma_velocity: float = 0.1,
        *,
        outlier_rejection: bool = True,
        em_iterations: int = 1,
        inlier_threshold: float = 3.0,
        success_probability: float = 0.999,
        max_iterations: int = 1000,
        min_inliers: int | None = None,
        odr_max_iterations: int = 20,
        odr_tolerance: float = 0.05,
        seed: int | np.random.Generator | None = None,
    ) -> None:
        self._mounts = as_mount_array(mounts)
        if dof not in (2, 3) or isinstance(dof, bool):
            raise ValueError(f"dof must be 2 or 3, got {dof!r}")
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        self.dof = int(dof)
        self.solver = solver
        self.sigma_azimuth = _check_positive("sigma_azimuth", sigma_azimuth, allow_zero=True)
        self.sigma_velocity = _check_positive("sigma_velocity", sigma_velocity)
        self.outlier_rejection = bool(outlier_rejection)
        if int(em_iterations) < 0:
            raise ValueError(f"em_iterations must be >= 0, got {em_iterations!r}")
        self.em_iterations = int(em_iterations)
        self.inlier_threshold = _check_positive("inlier_threshold", inlier_threshold)
        p = float(success_probability)
        if not 0.0 < p < 1.0:
            raise ValueError(f"success_probability must be in (0, 1), got {success_probability!r}")
        self.success_probability = p
        if int(max_iterations) < 1:
            raise ValueError(f"max_iterations must be >= 1, got {max_iterations!r}")
        self.max_iterations = int(max_iterations)
        self.min_inliers = self.dof + 1 if min_inliers is None else int(min_inliers)
        if self.min_inliers < self.dof + 1:
            raise ValueError(f"min_inliers must be >= dof + 1 = {self.dof + 1}")
        if int(odr_max_iterations) < 1:
            raise ValueError("odr_max_iterations must be >= 1")
        self.odr_max_iterations = int(odr_max_iterations)
        self.odr_tolerance = _check_positive("odr_tolerance", odr_tolerance)
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        # radars at the same (x, y) share an id: 3-DOF needs two distinct positions
        _, self._position_id = np.unique(self._mounts[:, :2], axis=0, return_inverse=True)
        self._position_id = self._position_id.reshape(-1)

    @property
    def mounts(self) -> NDArray[np.float64]:
        """``(M, 3)`` mounting poses ``(x [m], y [m], yaw [rad])`` (a copy)."""
        return self._mounts.copy()

    def __repr__(self) -> str:
        return (
            f"EgoMotionEstimator(radars={len(self._mounts)}, dof={self.dof}, "
            f"solver={self.solver!r}, sigma_azimuth={self.sigma_azimuth:.4g} rad, "
            f"sigma_velocity={self.sigma_velocity:.4g} m/s, "
            f"outlier_rejection={self.outlier_rejection})"
        )

    # ------------------------------------------------------------------ public API
    def estimate(
        self, sensor: ArrayLike, azimuth: ArrayLike, radial_velocity: ArrayLike
    ) -> EgoMotionResult:
        """Estimate the motion from one radar cycle.

        Args:
            sensor: ``(N,)`` index into ``mounts`` of the radar that saw each detection.
            azimuth: ``(N,)`` azimuth in that radar's own frame, rad.
            radial_velocity: ``(N,)`` range rate, m/s, positive receding.

        Returns:
            An :class:`EgoMotionResult`. Detections with NaN/inf azimuth or radial velocity
            are ignored; a cycle that cannot determine the motion gives ``valid=False``.
        """
        s, a, v = (np.asarray(x) for x in (sensor, azimuth, radial_velocity))
        if not (s.ndim == a.ndim == v.ndim == 1):
            raise ValueError(
                "sensor, azimuth and radial_velocity must be 1-D arrays for estimate(); "
                "use estimate_batch() for (B, N) arrays"
            )
        sensor_i, az, vr, usable = self._check_batch(s[None], a[None], v[None], None)
        if az.shape[1] == 0:
            return self.estimate_batch(s[None], a[None], v[None])[0]
        out = self._estimate_block(sensor_i, az, vr, usable)
        return EgoMotionResult(
            dof=self.dof,
            solver=self.solver,
            reason=out.pop("reason")[0],
            **{k: (val[0].item() if val.ndim == 1 else val[0]) for k, val in out.items()},
        )

    def estimate_batch(
        self,
        sensor: ArrayLike,
        azimuth: ArrayLike,
        radial_velocity: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> BatchEgoMotionResult:
        """Estimate the motion of ``B`` cycles at once from ``(B, N)`` arrays.

        ``mask`` (bool, ``(B, N)``) marks the real detections of each padded cycle (see
        :func:`stack_cycles`); masked entries may hold anything. The results equal those of
        calling :meth:`estimate` on each cycle in turn with the same generator state.
        """
        return self.estimate_prepared(self.prepare(sensor, azimuth, radial_velocity, mask))

    def prepare(
        self,
        sensor: ArrayLike,
        azimuth: ArrayLike,
        radial_velocity: ArrayLike,
        mask: ArrayLike | None = None,
    ) -> PreparedCycles:
        """Validate ``(B, N)`` cycles once and precompute their vehicle-frame azimuths'
        cosines and sines, for :meth:`estimate_prepared` of every estimator with the same
        mounts (e.g. comparing solvers or DOF on the same data, as the paper study does)."""
        sensor_i, az, vr, usable = self._check_batch(sensor, azimuth, radial_velocity, mask)
        batch, n = az.shape
        if n == 0:  # one masked-out column keeps every reduction defined
            sensor_i, az, vr = (np.zeros((batch, 1), x.dtype) for x in (sensor_i, az, vr))
            usable = np.zeros((batch, 1), dtype=bool)
        theta = np.where(usable, self._mounts[sensor_i, 2] + az, 0.0)
        return PreparedCycles(
            self._mounts.copy(), sensor_i, az, vr, usable, np.cos(theta), np.sin(theta), n
        )

    def estimate_prepared(self, cycles: PreparedCycles) -> BatchEgoMotionResult:
        """:meth:`estimate_batch` on cycles from :meth:`prepare` (same mounts required)."""
        if not isinstance(cycles, PreparedCycles):
            raise ValueError("estimate_prepared takes the result of EgoMotionEstimator.prepare")
        if not np.array_equal(cycles.mounts, self._mounts):
            raise ValueError("these cycles were prepared for different radar mounts")
        batch = cycles.azimuth.shape[0]
        c = cycles
        parts = [
            self._estimate_block(
                c.sensor[i : i + _SUB_BATCH],
                c.azimuth[i : i + _SUB_BATCH],
                c.radial_velocity[i : i + _SUB_BATCH],
                c.usable[i : i + _SUB_BATCH],
                (c.cos[i : i + _SUB_BATCH], c.sin[i : i + _SUB_BATCH]),
            )
            for i in range(0, batch, _SUB_BATCH)
        ]
        if not parts:  # B = 0
            parts = [self._estimate_block(c.sensor, c.azimuth, c.radial_velocity, c.usable)]
        if len(parts) == 1:
            fields = {k: v for k, v in parts[0].items() if k != "reason"}
        else:
            fields = {k: np.concatenate([p[k] for p in parts]) for k in parts[0] if k != "reason"}
        if c.n_detections == 0:
            fields["stationary"] = fields["stationary"][:, :0]
            fields["residuals"] = fields["residuals"][:, :0]
        reasons = tuple(r for p in parts for r in p["reason"])
        return BatchEgoMotionResult(reason=reasons, dof=self.dof, solver=self.solver, **fields)

    # ------------------------------------------------------------------ internals
    def _positions(self, sensor: NDArray[np.int64], mask: NDArray[np.bool_]) -> NDArray[np.int64]:
        """How many distinct radar positions the masked detections of each cycle come from
        (0, 1 or 2 meaning "two or more")."""
        pid = self._position_id[sensor]
        n = len(self._mounts)
        lo = np.where(mask, pid, n).min(axis=-1)
        hi = np.where(mask, pid, -1).max(axis=-1)
        return (lo <= hi).astype(np.int64) + (hi > lo)

    def _reason(self, code: int, n_usable: int, n_inliers: int) -> str:
        dof = self.dof
        return {
            1: f"too few usable detections: {n_usable} (dof={dof} needs at least {dof + 1})",
            2: "3-DOF needs detections from at least two radars at different positions: "
            "one radar only sees its own velocity",
            3: "degenerate geometry: no minimal sample could be solved",
            4: f"too few stationary detections: {n_inliers} inliers (need {self.min_inliers})",
            5: "the stationary detections come from a single radar position (3-DOF)",
            6: "degenerate geometry: the motion is not observable from these detections",
        }[code]

    def _fit(self, geom: Any, weights: NDArray[np.float64], start: Any) -> Any:
        if self.solver == "lsq":
            return fit_lsq(geom, weights)
        if self.solver == "wlsq":
            return fit_wlsq(geom, weights, self.sigma_azimuth, self.sigma_velocity, start)
        return fit_odr(
            geom,
            weights,
            self.sigma_azimuth,
            self.sigma_velocity,
            start,
            max_iterations=self.odr_max_iterations,
            tolerance=self.odr_tolerance,
        )

    def _check_batch(
        self, sensor: ArrayLike, azimuth: ArrayLike, radial_velocity: ArrayLike, mask: Any
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        s = np.asarray(sensor)
        try:
            az = np.asarray(azimuth, dtype=float)
            vr = np.asarray(radial_velocity, dtype=float)
        except (TypeError, ValueError) as err:
            raise ValueError("azimuth and radial_velocity must be numeric arrays") from err
        if s.ndim != 2 or az.ndim != 2 or vr.ndim != 2:
            raise ValueError(
                f"estimate_batch expects (B, N) arrays; got sensor {s.shape}, azimuth "
                f"{az.shape}, radial_velocity {vr.shape}"
            )
        if not (s.shape == az.shape == vr.shape):
            raise ValueError(
                "sensor, azimuth and radial_velocity must have the same length; got "
                f"{s.shape}, {az.shape}, {vr.shape}"
            )
        if mask is None:
            m = np.ones(az.shape, dtype=bool)
        else:
            m = np.asarray(mask)
            if m.shape != az.shape:
                raise ValueError(f"mask must have shape {az.shape}, got {m.shape}")
            m = m.astype(bool)
        if s.dtype.kind == "b" or (s.dtype.kind not in "iuf" and s.size):
            raise ValueError(f"sensor must hold integer radar indices, got dtype {s.dtype}")
        if s.dtype.kind == "f":
            sm = s[m]
            if not np.all(np.isfinite(sm) & (sm == np.round(sm))):
                raise ValueError("sensor must hold integer radar indices")
        s_int = np.where(m, s, 0).astype(np.int64) if s.size else s.astype(np.int64)
        n_mounts = len(self._mounts)
        bad = m & ((s_int < 0) | (s_int >= n_mounts))
        if bad.any():
            raise ValueError(
                f"unknown sensor index {int(s_int[bad][0])}: there are {n_mounts} mounts "
                f"(valid indices 0..{n_mounts - 1})"
            )
        usable = m & np.isfinite(az) & np.isfinite(vr)
        return s_int, az, vr, usable

    def _estimate_block(
        self,
        sensor: NDArray[np.int64],
        azimuth: NDArray[np.float64],
        radial_velocity: NDArray[np.float64],
        usable: NDArray[np.bool_],
        trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> dict[str, Any]:
        dof, batch = self.dof, azimuth.shape[0]
        mx, my, myaw = self._mounts[sensor, 0], self._mounts[sensor, 1], self._mounts[sensor, 2]
        geom = make_geometry(myaw + azimuth, mx, my, radial_velocity, usable, dof, trig)
        n_usable = usable.sum(axis=-1)
        if self.outlier_rejection:
            uniforms = self._rng.random((batch, self.max_iterations, dof), dtype=np.float32)
            rs = ransac(
                geom,
                sensor,
                uniforms,
                self.sigma_azimuth,
                self.sigma_velocity,
                threshold=self.inlier_threshold,
                success_probability=self.success_probability,
            )
            inliers, ransac_iterations, found = rs.inliers, rs.iterations, rs.found
            start = rs.state  # LSQ on the consensus set (RANSAC's local refit)
            weights = inliers
        else:
            inliers = usable.copy()
            ransac_iterations = np.zeros(batch, dtype=np.int64)
            found = np.ones(batch, dtype=bool)
            start = None
            weights = inliers

        if self.outlier_rejection and self.em_iterations:
            # towards the maximum-likelihood fit under the stationary + uniform-clutter
            # mixture: every usable detection takes part, weighted by its posterior
            # probability of being stationary (EM)
            n_stationary = inliers.sum(axis=-1).astype(float)
            density = clutter_density(geom, n_stationary, self.sigma_velocity)
            if self.solver == "odr":  # E-steps inside the Gauss-Newton iterations
                out = fit_odr(
                    geom,
                    usable,
                    self.sigma_azimuth,
                    self.sigma_velocity,
                    start,
                    max_iterations=max(self.odr_max_iterations, self.em_iterations),
                    tolerance=self.odr_tolerance,
                    mixture=(n_stationary, density),
                )
            else:
                state_em = start
                for _ in range(self.em_iterations):
                    weights = mixture_weights(
                        geom, state_em, n_stationary, self.sigma_azimuth, self.sigma_velocity
                    )
                    n_stationary = weights.sum(axis=-1)
                    out = self._fit(geom, weights, state_em)
                    state_em = np.where(out.ok[:, None], out.state, state_em)
        else:
            out = self._fit(geom, weights, start)

        # why a cycle is invalid, first reason wins (0 = valid); strings only for those
        n_in = inliers.sum(axis=-1)
        code = np.where(~out.ok, 6, 0)
        if dof == 3:
            code = np.where(self._positions(sensor, inliers) < 2, 5, code)
        code = np.where(n_in < self.min_inliers, 4, code)
        code = np.where(found, code, 3)
        if dof == 3:
            code = np.where(self._positions(sensor, usable) < 2, 2, code)
        code = np.where(n_usable < dof + 1, 1, code)
        valid = code == 0
        reasons = ["ok"] * batch
        for b in np.flatnonzero(~valid):
            reasons[b] = self._reason(int(code[b]), int(n_usable[b]), int(n_in[b]))

        state = np.full((batch, 3), np.nan)
        cov = np.full((batch, 3, 3), np.nan)
        state[valid, :dof] = out.state[valid]
        cov[valid, :dof, :dof] = out.covariance[valid]
        if dof == 2:
            state[valid, 2] = 0.0
            cov[valid, 2, :] = 0.0
            cov[valid, :, 2] = 0.0
        # labels and residuals from the final model
        e, var, _ = residuals(geom, state[:, :dof], self.sigma_azimuth, self.sigma_velocity)
        keep = usable & valid[:, None]
        stationary = keep & (e * e <= self.inlier_threshold**2 * var)
        e[~keep] = np.nan
        return {
            "state": state,
            "covariance": cov,
            "stationary": stationary,
            "valid": valid,
            "reason": reasons,
            "residuals": e,
            "n_inliers": np.where(valid, n_in, 0).astype(np.int64),
            "n_detections": n_usable.astype(np.int64),
            "ransac_iterations": np.asarray(ransac_iterations, dtype=np.int64),
            "solver_iterations": np.asarray(out.iterations, dtype=np.int64),
        }


def estimate_ego_motion(
    sensor: ArrayLike,
    azimuth: ArrayLike,
    radial_velocity: ArrayLike,
    mounts: Sequence[RadarMount] | ArrayLike,
    **options: Any,
) -> EgoMotionResult:
    """Pure-function form: ``EgoMotionEstimator(mounts, **options).estimate(...)``.

    Pass ``seed=`` for reproducible RANSAC sampling; see :class:`EgoMotionEstimator` for
    the options.
    """
    return EgoMotionEstimator(mounts, **options).estimate(sensor, azimuth, radial_velocity)


def stack_cycles(
    cycles: Iterable[Any], min_length: int = 0
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Pad variable-length cycles into ``(B, N)`` arrays for :meth:`estimate_batch`.

    Each cycle is a ``(sensor, azimuth, radial_velocity)`` tuple or an object with
    ``sensor``, ``azimuth`` and ``radial_velocity`` attributes (e.g. a ``RadarCycle``).
    Returns ``sensor, azimuth, radial_velocity, mask``; padding has mask False.
    """
    rows = []
    for c in cycles:
        if isinstance(c, tuple | list):
            if len(c) != 3:
                raise ValueError("a cycle tuple must be (sensor, azimuth, radial_velocity)")
            s, a, v = c
        else:
            s, a, v = c.sensor, c.azimuth, c.radial_velocity
        s, a, v = np.asarray(s), np.asarray(a, dtype=float), np.asarray(v, dtype=float)
        if not (s.ndim == a.ndim == v.ndim == 1 and len(s) == len(a) == len(v)):
            raise ValueError("each cycle needs 1-D sensor, azimuth, radial_velocity of one length")
        rows.append((s, a, v))
    n = max([len(r[0]) for r in rows] + [min_length])
    b = len(rows)
    sensor = np.zeros((b, n), dtype=np.int64)
    azimuth = np.zeros((b, n))
    radial = np.zeros((b, n))
    mask = np.zeros((b, n), dtype=bool)
    for i, (s, a, v) in enumerate(rows):
        k = len(s)
        sensor[i, :k], azimuth[i, :k], radial[i, :k], mask[i, :k] = s, a, v, True
    return sensor, azimuth, radial, mask
