"""Online mounting-yaw calibration: :func:`calibrate_mounts` on a rolling buffer of cycles.

The ego-motion observation (``estimator={"calibrate_mounts": True}``) feeds every cycle
with a valid, moving estimate into a rolling buffer; every ``every`` cycles the offsets
are re-estimated from the whole buffer against the *nominal* mounts (no reference, no
truth: :func:`~radar_ego_env.estimation.calibrate_mounts` itself keeps only straight,
moving cycles and their stationary detections). As there, only the radars' offsets
relative to each other are estimated unless ``common_rotation`` (which rests on the
no-side-slip assumption). A result is applied once it converged, passed its held-out
validation, every direction it estimates (all but the common rotation by default) was
determined, and each offset's standard deviation is at most ``max_std``; until then the
nominal mounts stay. Later results replace earlier ones under the same rule, so the
calibration follows the buffer.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.calibration import CalibrationResult, calibrate_mounts
from radar_ego_env.estimation.model import as_mount_array

__all__ = ["OnlineMountCalibration"]


class OnlineMountCalibration:
    """Calibrate mounting yaws while driving, from the cycles seen so far.

    Args:
        mounts: ``(M, 3)`` nominal mounts (what the radar reports), m, m, rad.
        dof: the calibration's motion model (2 recommended on cars).
        sigma_azimuth: rad; sigma_velocity: m/s (the estimator's noise).
        every: re-estimate after this many new buffered cycles.
        buffer: cycles kept (the oldest drop out).
        max_std: rad, largest per-radar standard deviation of a result that is applied.
        min_speed: m/s, smallest ``|vx|`` estimate of a buffered cycle.
        common_rotation: also estimate the common rotation of all radars (see
            :func:`~radar_ego_env.estimation.calibrate_mounts`); default relative only.
        seed: RANSAC seed of the calibration's estimator.

    Examples:
        >>> import numpy as np
        >>> from radar_ego_env.estimation.online_calibration import OnlineMountCalibration
        >>> calibration = OnlineMountCalibration(np.zeros((2, 3)), every=10)
        >>> calibration.converged, calibration.n_buffered
        (False, 0)
    """

    def __init__(
        self,
        mounts: ArrayLike,
        dof: int = 2,
        sigma_azimuth: float = float(np.deg2rad(1.0)),
        sigma_velocity: float = 0.1,
        *,
        every: int = 25,
        buffer: int = 400,
        max_std: float = float(np.deg2rad(0.2)),
        min_speed: float = 3.0,
        common_rotation: bool = False,
        seed: int | None = 0,
    ) -> None:
        self.nominal = as_mount_array(mounts)
        self.mounts: NDArray[np.float64] = self.nominal.copy()
        """The mounts to estimate with: nominal until a result is applied."""
        self.dof = int(dof)
        self.sigma_azimuth = float(sigma_azimuth)
        self.sigma_velocity = float(sigma_velocity)
        self.every = int(every)
        self.max_std = float(max_std)
        self.min_speed = float(min_speed)
        self.common_rotation = bool(common_rotation)
        self.seed = seed
        self._buffer: deque[tuple[NDArray, NDArray, NDArray]] = deque(maxlen=int(buffer))
        self._new = 0
        self.result: CalibrationResult | None = None
        """The latest calibration result (applied or not)."""
        self.applied: CalibrationResult | None = None
        """The result whose mounts are in use, or ``None``."""
        self.n_fits = 0

    @property
    def converged(self) -> bool:
        """Whether a calibration result is applied."""
        return self.applied is not None

    @property
    def n_buffered(self) -> int:
        """Cycles in the buffer."""
        return len(self._buffer)

    def push(self, cycles: Sequence[Any], estimates: ArrayLike, valid: ArrayLike) -> bool:
        """Add cycles (objects with ``sensor, azimuth, radial_velocity``) and their estimates.

        Cycles with an invalid estimate or ``|vx| < min_speed`` are not buffered. Returns
        whether :attr:`mounts` changed (a new result was applied).
        """
        states = np.asarray(estimates, dtype=float).reshape(-1, 3)
        ok = np.asarray(valid, dtype=bool) & (np.abs(states[:, 1]) >= self.min_speed)
        for cycle, keep in zip(cycles, ok, strict=True):
            if keep and len(cycle.sensor):
                self._buffer.append(
                    (
                        np.asarray(cycle.sensor).copy(),
                        np.asarray(cycle.azimuth, dtype=float).copy(),
                        np.asarray(cycle.radial_velocity, dtype=float).copy(),
                    )
                )
                self._new += 1
        if self._new < self.every:
            return False
        self._new = 0
        return self.refit()

    def refit(self) -> bool:
        """Re-estimate the offsets from the buffer; apply the result if it qualifies."""
        if not self._buffer:
            return False
        self.n_fits += 1
        result = calibrate_mounts(
            list(self._buffer),
            self.nominal,
            dof=self.dof,
            sigma_azimuth=self.sigma_azimuth,
            sigma_velocity=self.sigma_velocity,
            max_std=self.max_std,
            common_rotation=self.common_rotation,
            seed=self.seed,
        )
        self.result = result
        wanted = result.determined.size - (0 if self.common_rotation else 1)
        good = (
            result.success
            and int(result.determined.sum()) >= wanted
            and bool(np.all(result.yaw_offset_std <= self.max_std))
        )
        if not good:
            return False
        self.applied = result
        self.mounts = np.array(result.mounts, dtype=float)
        return True

    def summary(self) -> dict[str, Any]:
        """JSON-safe state: converged, fits, buffered cycles, offsets and stds (rad)."""
        applied = self.applied
        return {
            "converged": self.converged,
            "n_fits": self.n_fits,
            "n_buffered": self.n_buffered,
            "yaw_offset": None if applied is None else applied.yaw_offset.tolist(),
            "yaw_offset_std": None if applied is None else applied.yaw_offset_std.tolist(),
            "last_status": None if self.result is None else self.result.status.name,
        }
