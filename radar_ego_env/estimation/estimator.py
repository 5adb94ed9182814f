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

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation import kernels
from radar_ego_env.estimation._validation import check_cycles, check_positive, stack_cycles
from radar_ego_env.estimation.model import RadarMount, as_mount_array
from radar_ego_env.estimation.ransac import (
    clutter_density,
    gate,
    mixture_weights,
    ransac,
    residuals,
)
from radar_ego_env.estimation.result import (
    BatchEgoMotionResult,
    BlockEstimate,
    EgoMotionResult,
    EstimateStatus,
    status_reason,
)
from radar_ego_env.estimation.solvers import (
    SolverOutput,
    _inverse,
    _weighted_normal,
    fit_lsq,
    fit_odr,
    fit_wlsq,
    make_geometry,
)

__all__ = [
    "SOLVERS",
    "EgoMotionEstimator",
    "PreparedCycles",
    "estimate_ego_motion",
    "stack_cycles",
]

SOLVERS = ("lsq", "wlsq", "odr")
_SUB_BATCH = 256  # cycles processed at once (bounds the work arrays)
MAX_CHECKED_CYCLES = _SUB_BATCH
"""The most cycles :meth:`EgoMotionEstimator.estimate_checked` takes in one call."""
_CHUNK = kernels.CHUNK  # RANSAC hypotheses between two checks of the adaptive stopping rule
STANDSTILL_CHI2 = kernels.STANDSTILL_CHI2
STANDSTILL_FRACTION = kernels.STANDSTILL_FRACTION


class _Consensus(NamedTuple):
    """Which detections are stationary before the final fit (``(B, N)``), the start of
    that fit ``(B, dof)``, RANSAC's hypotheses drawn and whether it found a model ``(B,)``."""

    inliers: NDArray[np.bool_]
    start: NDArray[np.float64] | None
    ransac_iterations: NDArray[np.int64]
    found: NDArray[np.bool_]


class _Standstill(NamedTuple):
    """Zero-velocity detection: which cycles are at rest ``(B,)``, their detections at
    rest ``(B, N)`` and the covariance of the zero state ``(B, dof, dof)``."""

    still: NDArray[np.bool_]
    inliers: NDArray[np.bool_]
    covariance: NDArray[np.float64]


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
        standstill_detection: zero-velocity detection. A cycle in which at least half
            the usable detections are within the gate of zero radial velocity, and the
            refit on the detections their fit explains does not differ significantly
            from rest (chi-square test at 1 %), gives ``state = 0`` exactly with the
            covariance of the fit at rest (the bound there), no RANSAC, and
            ``standstill=True`` in the result.
        kernel: ``"auto"`` (numba when available, see
            :mod:`radar_ego_env.estimation.kernels`), ``"numba"`` or ``"numpy"`` (the
            reference implementation). The results agree to rounding.
        threads: threads for ``estimate_batch`` with the numba kernel; None adapts to
            the batch (one thread for small batches and inside worker processes).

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
        standstill_detection: bool = True,
        kernel: str = "auto",
        threads: int | None = None,
    ) -> None:
        self._mounts = as_mount_array(mounts)
        if dof not in (2, 3) or isinstance(dof, bool):
            raise ValueError(f"dof must be 2 or 3, got {dof!r}")
        if solver not in SOLVERS:
            raise ValueError(f"unknown solver {solver!r}; choose one of {', '.join(SOLVERS)}")
        self.dof = int(dof)
        self.solver = solver
        self.sigma_azimuth = check_positive("sigma_azimuth", sigma_azimuth, allow_zero=True)
        self.sigma_velocity = check_positive("sigma_velocity", sigma_velocity)
        self.outlier_rejection = bool(outlier_rejection)
        if int(em_iterations) < 0:
            raise ValueError(f"em_iterations must be >= 0, got {em_iterations!r}")
        self.em_iterations = int(em_iterations)
        self.inlier_threshold = check_positive("inlier_threshold", inlier_threshold)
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
        self.odr_tolerance = check_positive("odr_tolerance", odr_tolerance)
        self.standstill_detection = bool(standstill_detection)
        if threads is not None and (isinstance(threads, bool) or int(threads) < 1):
            raise ValueError(f"threads must be None or >= 1, got {threads!r}")
        self.threads = None if threads is None else int(threads)
        self.kernel = kernels.resolve_kernel(kernel)
        self._compiled = self.kernel == "numba"  # a flag: estimators stay picklable
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        # radars at the same (x, y) share an id: 3-DOF needs two distinct positions
        _, self._position_id = np.unique(self._mounts[:, :2], axis=0, return_inverse=True)
        self._position_id = self._position_id.reshape(-1).astype(np.int64)
        self._mounts.flags.writeable = False
        self._position_id.flags.writeable = False
        if self._compiled:  # load or compile the kernel now: no estimate's time includes it
            kernels.prepare_compiled(self)

    @property
    def mounts(self) -> NDArray[np.float64]:
        """``(M, 3)`` mounting poses ``(x [m], y [m], yaw [rad])`` (a copy)."""
        return self._mounts.copy()

    @property
    def mount_array(self) -> NDArray[np.float64]:
        """``(M, 3)`` mounting poses ``(x [m], y [m], yaw [rad])``, read-only, not copied."""
        return self._mounts

    @property
    def position_ids(self) -> NDArray[np.int64]:
        """``(M,)`` id of each radar's ``(x, y)`` position (radars at one position share it)."""
        return self._position_id

    def __repr__(self) -> str:
        return (
            f"EgoMotionEstimator(radars={len(self._mounts)}, dof={self.dof}, "
            f"solver={self.solver!r}, sigma_azimuth={self.sigma_azimuth:.4g} rad, "
            f"sigma_velocity={self.sigma_velocity:.4g} m/s, "
            f"outlier_rejection={self.outlier_rejection}, kernel={self.kernel!r})"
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
        s, a, v = np.asarray(sensor), np.asarray(azimuth), np.asarray(radial_velocity)
        if not (s.ndim == a.ndim == v.ndim == 1):
            raise ValueError(
                "sensor, azimuth and radial_velocity must be 1-D arrays for estimate(); "
                "use estimate_batch() for (B, N) arrays"
            )
        if (  # the compiled kernel's fast lane: plain valid arrays need no checks or copies
            self._compiled
            and s.dtype.kind in "iu"
            and a.dtype == v.dtype == np.float64
            and 0 < s.size == a.size == v.size
            # one reduction: negative indices are huge unsigned ones
            and (s if s.dtype.kind == "u" else s.view(f"u{s.dtype.itemsize}")).max()
            < len(self._mounts)
        ):
            keys = self._draw_keys(1) if self.outlier_rejection else np.zeros(1, np.uint64)
            return kernels.estimate_single(self, s, a, v, keys)  # skips non-finite entries
        sensor_i, az, vr, usable = check_cycles(len(self._mounts), s[None], a[None], v[None], None)
        if az.shape[1] == 0:
            return self.estimate_batch(s[None], a[None], v[None])[0]
        out = self._estimate_block(sensor_i, az, vr, usable)
        code = int(out.status[0])
        return EgoMotionResult(
            state=out.state[0],
            covariance=out.covariance[0],
            stationary=out.stationary[0],
            valid=code == 0,
            reason=self._reason(code, int(out.n_detections[0]), int(out.n_inliers[0])),
            residuals=out.residuals[0],
            n_inliers=int(out.n_inliers[0]),
            n_detections=int(out.n_detections[0]),
            ransac_iterations=int(out.ransac_iterations[0]),
            solver_iterations=int(out.solver_iterations[0]),
            dof=self.dof,
            solver=self.solver,
            status=EstimateStatus(code),
            standstill=bool(out.standstill[0]),
            kernel=self.kernel,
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
        sensor_i, az, vr, usable = check_cycles(
            len(self._mounts), sensor, azimuth, radial_velocity, mask
        )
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
        names = BlockEstimate.__annotations__
        if len(parts) == 1:
            fields = dict(zip(names, parts[0], strict=True))
        else:
            fields = dict(zip(names, map(np.concatenate, zip(*parts, strict=True)), strict=True))
        if c.n_detections == 0:
            fields["stationary"] = fields["stationary"][:, :0]
            fields["residuals"] = fields["residuals"][:, :0]
        status, n_det, n_in = fields["status"], fields["n_detections"], fields["n_inliers"]
        reasons = ["ok"] * len(status)
        for b in np.flatnonzero(status):
            reasons[b] = self._reason(int(status[b]), int(n_det[b]), int(n_in[b]))
        return BatchEgoMotionResult(
            reason=tuple(reasons), dof=self.dof, solver=self.solver, kernel=self.kernel, **fields
        )

    def estimate_checked(
        self,
        sensor: NDArray[np.int64],
        azimuth: NDArray[np.float64],
        radial_velocity: NDArray[np.float64],
        usable: NDArray[np.bool_],
        cos: NDArray[np.float64],
        sin: NDArray[np.float64],
    ) -> BlockEstimate:
        """:meth:`estimate_prepared`'s estimates as plain arrays, of cycles checked already:
        the fields of :meth:`prepare` (``(B, N)``, ``0 < B <=`` :data:`MAX_CHECKED_CYCLES`,
        ``N >= 1``) in, the numbers of :meth:`estimate_batch` out, without the checks and
        the result object (the asynchronous filter's one-radar cycles); no ``reason``
        (:meth:`status_reason` gives a failed cycle's)."""
        if not 0 < azimuth.shape[0] <= MAX_CHECKED_CYCLES or azimuth.shape[1] == 0:
            raise ValueError(
                f"estimate_checked takes 1 to {MAX_CHECKED_CYCLES} cycles of at least one column"
            )
        return self._estimate_block(sensor, azimuth, radial_velocity, usable, (cos, sin))

    def status_reason(self, code: int, n_usable: int, n_inliers: int) -> str:
        """The sentence :meth:`estimate_batch` gives for status ``code`` of a cycle with
        ``n_usable`` usable detections and ``n_inliers`` inliers."""
        return self._reason(code, n_usable, n_inliers)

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
        return status_reason(code, self.dof, n_usable, n_inliers, self.min_inliers)

    def _fit(self, geom: Any, weights: NDArray[np.float64], start: Any) -> SolverOutput:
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

    def _draw_keys(self, batch: int) -> NDArray[np.uint64]:
        """One random 64-bit key a cycle, from which both kernels make the same RANSAC
        uniforms (:func:`~radar_ego_env.estimation.ransac.hypothesis_uniforms`): a batch
        consumes the stream of the same cycles estimated one after the other."""
        return np.asarray(self._rng.bit_generator.random_raw(batch), dtype=np.uint64)

    def _estimate_block(
        self,
        sensor: NDArray[np.int64],
        azimuth: NDArray[np.float64],
        radial_velocity: NDArray[np.float64],
        usable: NDArray[np.bool_],
        trig: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> BlockEstimate:
        """One block of cycles: draw the RANSAC keys, then the compiled kernel or the
        reference steps (standstill test, RANSAC, fit, validity, labels)."""
        batch = azimuth.shape[0]
        keys = self._draw_keys(batch) if self.outlier_rejection else np.zeros(batch, np.uint64)
        if self._compiled:
            geo = (self._mounts, self._position_id, sensor, azimuth, radial_velocity, usable)
            return kernels.run_compiled(self, *geo, keys, trig)
        if trig is None:
            theta = np.where(usable, self._mounts[sensor, 2] + azimuth, 0.0)
            trig = (np.cos(theta), np.sin(theta))
        mx, my, myaw = self._mounts[sensor, 0], self._mounts[sensor, 1], self._mounts[sensor, 2]
        geom = make_geometry(myaw + azimuth, mx, my, radial_velocity, usable, self.dof, trig)
        still = self._detect_standstill(geom, sensor)
        consensus = self._find_stationary(geom, keys)
        out = self._fit_motion(geom, consensus)
        return self._assemble(geom, sensor, still, consensus, out)

    # -- the reference steps (NumPy) -------------------------------------------------
    def _detect_standstill(self, geom: Any, sensor: NDArray[np.int64]) -> _Standstill:
        """Zero-velocity detection (see ``standstill_detection``)."""
        dof, var_v = self.dof, self.sigma_velocity**2
        batch = geom.valid.shape[0]
        if not self.standstill_detection:
            return _Standstill(np.zeros(batch, bool), geom.valid, np.zeros((batch, dof, dof)))
        vd = geom.radial_velocity
        at_rest = geom.valid & (vd * vd <= self.inlier_threshold**2 * var_v)
        n0 = at_rest.sum(axis=-1)
        n_usable = geom.valid.sum(axis=-1)
        maybe = (n0 >= self.min_inliers) & (n0 >= STANDSTILL_FRACTION * n_usable)
        maybe &= n_usable >= dof + 1
        if dof == 3:
            maybe &= self._positions(sensor, at_rest) >= 2
        h, r = _weighted_normal(geom.design, -vd, at_rest / var_v)
        h_inv, ok = _inverse(h)
        s = np.matmul(h_inv, r[..., None])[..., 0]
        # one refit on the detections that fit explains: the gate at zero truncates a
        # slow motion's profile towards zero, the refit sees all of it
        moved = gate(geom, s, self.sigma_azimuth, self.sigma_velocity, self.inlier_threshold)
        h1, r1 = _weighted_normal(geom.design, -vd, moved / var_v)
        h1_inv, ok1 = _inverse(h1)
        s1 = np.matmul(h1_inv, r1[..., None])[..., 0]
        chi2 = (s1 * r1).sum(axis=-1)  # s1^T H1 s1: the fit's distance from rest
        still = maybe & ok & ok1 & (chi2 <= STANDSTILL_CHI2[dof])
        return _Standstill(still, at_rest, h_inv)

    def _find_stationary(self, geom: Any, keys: NDArray[np.uint64]) -> _Consensus:
        """RANSAC's consensus set and model (or all usable detections without it)."""
        batch = geom.valid.shape[0]
        if not self.outlier_rejection:
            none = np.zeros(batch, dtype=np.int64)
            return _Consensus(geom.valid.copy(), None, none, np.ones(batch, dtype=bool))
        rs = ransac(
            geom,
            keys,
            self.max_iterations,
            self.sigma_azimuth,
            self.sigma_velocity,
            threshold=self.inlier_threshold,
            success_probability=self.success_probability,
            chunk=_CHUNK,
        )
        return _Consensus(rs.inliers, rs.state, rs.iterations, rs.found)

    def _fit_motion(self, geom: Any, consensus: _Consensus) -> SolverOutput:
        """The final fit: on RANSAC's inliers, or (EM) on every usable detection weighted
        by its posterior probability of being stationary under the mixture of stationary
        targets (Gaussian residuals) and uniform clutter."""
        inliers, start = consensus.inliers, consensus.start
        if not (self.outlier_rejection and self.em_iterations):
            return self._fit(geom, inliers, start)
        n_stationary = inliers.sum(axis=-1).astype(float)
        density = clutter_density(geom, n_stationary, self.sigma_velocity)
        if self.solver == "odr":  # E-steps inside the Gauss-Newton iterations
            return fit_odr(
                geom,
                geom.valid,
                self.sigma_azimuth,
                self.sigma_velocity,
                start,
                max_iterations=max(self.odr_max_iterations, self.em_iterations),
                tolerance=self.odr_tolerance,
                mixture=(n_stationary, density),
            )
        state_em = start
        for _ in range(self.em_iterations):
            weights = mixture_weights(
                geom, state_em, n_stationary, self.sigma_azimuth, self.sigma_velocity, density
            )
            n_stationary = weights.sum(axis=-1)
            out = self._fit(geom, weights, state_em)
            state_em = np.where(out.ok[:, None], out.state, state_em)
        return out

    def _assemble(
        self,
        geom: Any,
        sensor: NDArray[np.int64],
        still: _Standstill,
        consensus: _Consensus,
        out: SolverOutput,
    ) -> BlockEstimate:
        """Validity codes, the full state and covariance, labels and residuals."""
        dof, batch = self.dof, geom.valid.shape[0]
        usable = geom.valid
        at_rest = still.still
        inliers = np.where(at_rest[:, None], still.inliers, consensus.inliers)
        found = consensus.found | at_rest
        fit_ok = np.where(at_rest, True, out.ok)
        fit_state = np.where(at_rest[:, None], 0.0, out.state)
        fit_cov = np.where(at_rest[:, None, None], still.covariance, out.covariance)
        # why a cycle is invalid: the first reason wins (0 = valid)
        n_usable = usable.sum(axis=-1)
        n_in = inliers.sum(axis=-1)
        code = np.where(~fit_ok, 6, 0)
        if dof == 3:
            code = np.where(self._positions(sensor, inliers) < 2, 5, code)
        code = np.where(n_in < self.min_inliers, 4, code)
        code = np.where(found, code, 3)
        if dof == 3:
            code = np.where(self._positions(sensor, usable) < 2, 2, code)
        code = np.where(n_usable < dof + 1, 1, code)
        valid = code == 0
        state = np.full((batch, 3), np.nan)
        cov = np.full((batch, 3, 3), np.nan)
        state[valid, :dof] = fit_state[valid]
        cov[valid, :dof, :dof] = fit_cov[valid]
        if dof == 2:
            state[valid, 2] = 0.0
            cov[valid, 2, :] = 0.0
            cov[valid, :, 2] = 0.0
        # labels and residuals from the final model
        e, var, _ = residuals(geom, state[:, :dof], self.sigma_azimuth, self.sigma_velocity)
        keep = usable & valid[:, None]
        stationary = keep & (e * e <= self.inlier_threshold**2 * var)
        e[~keep] = np.nan
        zero = np.zeros(batch, dtype=np.int64)
        return BlockEstimate(
            state=state,
            covariance=cov,
            stationary=stationary,
            valid=valid,
            status=code.astype(np.int64),
            residuals=e,
            n_inliers=np.where(valid, n_in, 0).astype(np.int64),
            n_detections=n_usable.astype(np.int64),
            ransac_iterations=np.where(at_rest, zero, consensus.ransac_iterations),
            solver_iterations=np.where(at_rest, zero, out.iterations).astype(np.int64),
            standstill=at_rest & valid,
        )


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
