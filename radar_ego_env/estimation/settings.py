"""The estimator's settings (the ``estimator=`` dict) and the one way to build an estimator."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from radar_ego_env.estimation.estimator import SOLVERS, EgoMotionEstimator
from radar_ego_env.estimation.model import RadarMount
from radar_ego_env.settings import Settings, boolean, choice, integer, number, optional, setting

__all__ = ["MIN_SIGMA_AZIMUTH", "MIN_SIGMA_VELOCITY", "EstimatorSettings", "make_estimator"]

#: Floors used when the radar is noise-free (the estimator needs a positive sigma).
MIN_SIGMA_AZIMUTH = 1e-4  # rad
MIN_SIGMA_VELOCITY = 1e-3  # m/s

_UNSET: Any = object()
#: Settings that configure the envs around the estimator, not the estimator itself.
_NOT_ESTIMATOR_KEYS = (
    "seed",
    "calibrate_mounts",
    "calibration_every",
    "calibration_max_std",
    "calibration_common_rotation",
)


@dataclass(frozen=True)
class EstimatorSettings(Settings):
    """Settings of :class:`~radar_ego_env.estimation.EgoMotionEstimator` (``estimator=``).

    Attributes:
        dof: 2 (Ackermann, no lateral velocity) or 3.
        solver: ``"lsq"``, ``"wlsq"`` or ``"odr"``.
        sigma_azimuth: azimuth noise std (rad); ``None`` = the radar's own (floored at
            :data:`MIN_SIGMA_AZIMUTH`, see :meth:`for_radar`).
        sigma_velocity: radial-velocity noise std (m/s); ``None`` = the radar's own
            (floored at :data:`MIN_SIGMA_VELOCITY`).
        outlier_rejection: RANSAC before the fit.
        em_iterations: in-loop EM re-weightings of the fit (0..100).
        inlier_threshold: inlier gate in sigmas.
        success_probability: RANSAC's success probability, in (0, 1).
        max_iterations: RANSAC's iteration cap (1..100000).
        min_inliers: fewest inliers for a valid estimate (``None``: dof + 1).
        odr_max_iterations: ODR iteration cap (1..10000).
        odr_tolerance: ODR convergence tolerance.
        seed: seed of RANSAC's generator when the env is reset without a seed.
        calibrate_mounts: in the envs, calibrate the mounting yaws online from the
            cycles seen so far
            (:class:`~radar_ego_env.estimation.online_calibration.OnlineMountCalibration`,
            2-DOF, truth-free, the radars' offsets relative to each other) and estimate with
            the calibrated mounts once converged.
        calibration_every: re-estimate the offsets after this many new usable cycles.
        calibration_max_std: rad, a calibration is applied once every radar's offset
            standard deviation is at most this.
        calibration_common_rotation: also calibrate the common rotation of all radars
            (rests on the no-side-slip assumption, exact in the simulator; see
            :func:`~radar_ego_env.estimation.calibrate_mounts`).
    """

    SECTION: ClassVar[str] = "estimator"

    dof: int = setting(3, choice((2, 3)))
    solver: str = setting("odr", choice(SOLVERS))
    sigma_azimuth: float | None = setting(None, optional(number(0.0, math.pi)))
    sigma_velocity: float | None = setting(None, optional(number(0.0, 1e3, low_open=True)))
    outlier_rejection: bool = setting(True, boolean())
    em_iterations: int = setting(1, integer(0, 100))
    inlier_threshold: float = setting(3.0, number(0.0, 1e3, low_open=True))
    success_probability: float = setting(0.999, number(0.0, 1.0, low_open=True, high_open=True))
    max_iterations: int = setting(1000, integer(1, 100_000))
    min_inliers: int | None = setting(None, optional(integer(1, 1_000_000)))
    odr_max_iterations: int = setting(20, integer(1, 10_000))
    odr_tolerance: float = setting(0.05, number(0.0, 1e3, low_open=True))
    seed: int | None = setting(None, optional(integer(0, 2**63 - 1)))
    calibrate_mounts: bool = setting(False, boolean())
    calibration_every: int = setting(25, integer(5, 100_000))
    calibration_max_std: float = setting(math.radians(0.2), number(0.0, 0.5, low_open=True))
    calibration_common_rotation: bool = setting(False, boolean())

    def _validate(self) -> None:
        if self.min_inliers is not None and self.min_inliers < self.dof + 1:
            raise ValueError(
                f"estimator 'min_inliers' must be >= dof + 1 = {self.dof + 1}, "
                f"got {self.min_inliers}"
            )

    def for_radar(self, sigma_azimuth: float, sigma_velocity: float) -> EstimatorSettings:
        """These settings with ``None`` sigmas replaced by the radar's (floored) noise."""
        changes = {}
        if self.sigma_azimuth is None:
            changes["sigma_azimuth"] = max(float(sigma_azimuth), MIN_SIGMA_AZIMUTH)
        if self.sigma_velocity is None:
            changes["sigma_velocity"] = max(float(sigma_velocity), MIN_SIGMA_VELOCITY)
        return self.replace(**changes) if changes else self

    def build(
        self,
        mounts: Sequence[RadarMount] | ArrayLike,
        seed: int | np.random.Generator | None = _UNSET,
    ) -> EgoMotionEstimator:
        """An :class:`EgoMotionEstimator` for ``mounts`` with these settings.

        Args:
            mounts: ``(M, 3)`` mount poses the estimator believes.
            seed: RANSAC's seed or generator (default: :attr:`seed`).

        Raises:
            ValueError: a sigma is still ``None`` (call :meth:`for_radar` first).
        """
        if self.sigma_azimuth is None or self.sigma_velocity is None:
            raise ValueError("estimator sigmas are None: call for_radar(...) before build()")
        kwargs = {k: getattr(self, k) for k in self.keys() if k not in _NOT_ESTIMATOR_KEYS}
        return EgoMotionEstimator(mounts, seed=self.seed if seed is _UNSET else seed, **kwargs)


def make_estimator(
    mounts: Sequence[RadarMount] | ArrayLike,
    settings: EstimatorSettings | dict[str, Any] | None = None,
    sigma_azimuth: float = float(np.deg2rad(1.0)),
    sigma_velocity: float = 0.1,
    seed: int | np.random.Generator | None = _UNSET,
) -> EgoMotionEstimator:
    """Build an estimator from an ``estimator=`` dict; ``None`` sigmas take the given noise."""
    resolved = EstimatorSettings.from_dict(settings).for_radar(sigma_azimuth, sigma_velocity)
    return resolved.build(mounts, seed=seed)
