"""Many radar cycles of stationary reflectors at once: the batched form of the sensor model.

:meth:`RadarSensorModel.sample_cycle` simulates one cycle of arbitrary reflectors (range,
occlusion, detection probability, clutter, caps); a Monte-Carlo study of the estimator
needs millions of cycles of the simplest scene: ``N`` stationary reflectors in free space,
each seen by one radar uniformly at random at an azimuth uniform in its field of view,
every one detected. :func:`draw_stationary_batch` draws that random part once for ``B``
cycles (:class:`StationaryBatch`); its :meth:`~StationaryBatch.detections` then gives the
noisy measurements at any ego motion, so several motions (or estimators) can share the
same geometry and noise (common random numbers). :func:`add_uniform_clutter` appends
clutter with a radial velocity uniform within each cycle's stationary span (Kellner et
al., Fig. 7).

The Doppler comes from :func:`radar_ego_env.estimation.model.system_matrix`
(``v_D = -R(theta) . s``), the model the estimator inverts; ranges are not drawn (they do
not enter the Doppler model).

Example:
    >>> import numpy as np
    >>> from radar_ego_env.radar import RadarSensorModel
    >>> from radar_ego_env.radar.batch import draw_stationary_batch
    >>> model = RadarSensorModel({"clutter_per_scan": 0.0, "detection_probability": 1.0})
    >>> batch = draw_stationary_batch(model, 4, 100, np.random.default_rng(0))
    >>> detections = batch.detections(np.array([0.26, 10.0, 0.0]))
    >>> detections.radial_velocity.shape
    (4, 100)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.measurements import StationaryMeasurements, stationary_measurements
from radar_ego_env.estimation.model import system_matrix
from radar_ego_env.radar.config import RadarConfig

__all__ = [
    "BatchDetections",
    "SensorSetup",
    "StationaryBatch",
    "add_uniform_clutter",
    "draw_stationary_batch",
]

FloatArray = NDArray[np.float64]


class SensorSetup(Protocol):
    """What :func:`draw_stationary_batch` reads of a sensor model (a
    :class:`~radar_ego_env.radar.RadarSensorModel`, say): its settings and mounts."""

    config: RadarConfig
    mounts: FloatArray


@dataclass(frozen=True)
class BatchDetections:
    """Measured detections of ``B`` cycles, ``N`` a cycle (the estimator's batch input).

    Attributes:
        sensor: ``(B, N)`` radar index (row of the mounts).
        azimuth: ``(B, N)`` measured azimuth in the radar's frame, rad.
        radial_velocity: ``(B, N)`` measured range rate, m/s (positive receding).
    """

    sensor: NDArray[np.intp]
    azimuth: FloatArray
    radial_velocity: FloatArray


@dataclass(frozen=True)
class StationaryBatch:
    """The random part of ``B`` cycles of ``N`` stationary reflectors, and the sensor setup.

    Attributes:
        sensor: ``(B, N)`` index of the radar that sees each reflector.
        azimuth: ``(B, N)`` true azimuth in that radar's frame, rad, uniform in its field
            of view.
        azimuth_noise: ``(B, N)`` standard-normal draws, scaled by ``sigma_azimuth``.
        velocity_noise: ``(B, N)`` standard-normal draws, scaled by ``sigma_velocity``.
        mounts: ``(M, 3)`` mount poses ``(x m, y m, yaw rad)``, vehicle frame.
        sigma_azimuth: azimuth noise std, rad.
        sigma_velocity: radial-velocity noise std, m/s.
        half_fov: half field of view of every radar, rad.
    """

    sensor: NDArray[np.intp]
    azimuth: FloatArray
    azimuth_noise: FloatArray
    velocity_noise: FloatArray
    mounts: FloatArray
    sigma_azimuth: float
    sigma_velocity: float
    half_fov: float

    @property
    def n_cycles(self) -> int:
        """Number of cycles ``B``."""
        return int(self.sensor.shape[0])

    @property
    def vehicle_azimuth(self) -> FloatArray:
        """``(B, N)`` true vehicle-frame azimuth ``theta = yaw_j + theta_s``, rad."""
        return self.mounts[:, 2][self.sensor] + self.azimuth

    def design_matrix(self) -> FloatArray:
        """``(B, N, 3)`` true rows ``R(theta)`` of the estimator's system matrix."""
        x, y, yaw = (np.ascontiguousarray(self.mounts[:, k])[self.sensor] for k in range(3))
        return system_matrix(yaw + self.azimuth, x, y, 3)

    def true_radial_velocity(
        self, states: ArrayLike, design: FloatArray | None = None
    ) -> FloatArray:
        """Noise-free radial velocity ``v_D = -R(theta) . s`` (m/s), ``(B, N)``.

        Args:
            states: ``(3,)`` or ``(B, 3)`` ego motion (yaw_rate rad/s, vx m/s, vy m/s).
            design: :meth:`design_matrix`, to reuse it for several states.
        """
        rows = self.design_matrix() if design is None else design
        s = np.asarray(states, dtype=float)
        if s.ndim == 1:
            return -(rows @ s)
        return -np.einsum("bnk,bk->bn", rows, s)

    def detections(self, states: ArrayLike, design: FloatArray | None = None) -> BatchDetections:
        """Measured detections at ``states``: Gaussian noise on azimuth and radial velocity."""
        v_true = self.true_radial_velocity(states, design)
        return BatchDetections(
            self.sensor,
            self.azimuth + self.sigma_azimuth * self.azimuth_noise,
            v_true + self.sigma_velocity * self.velocity_noise,
        )

    def measure(self, states: ArrayLike, kernel: str = "auto") -> StationaryMeasurements:
        """:meth:`detections` at one or several motions per cycle, plus the cosines and
        sines of the measured vehicle-frame azimuths (what the estimator's ``prepare``
        computes), in one pass: :func:`~radar_ego_env.estimation.measurements.
        stationary_measurements` (compiled, or its NumPy reference).

        Args:
            states: ``(3,)``, ``(B, 3)`` or ``(K, B, 3)`` ego motions (yaw_rate rad/s,
                vx m/s, vy m/s); ``K`` motions give ``(K, B, N)`` radial velocities.
            kernel: ``"auto"``, ``"numba"`` or ``"numpy"``.
        """
        return stationary_measurements(
            self.mounts,
            self.sensor,
            self.azimuth,
            self.azimuth_noise,
            self.sigma_azimuth,
            self.velocity_noise,
            self.sigma_velocity,
            states,
            kernel,
        )

    def subset(self, rows: Any) -> StationaryBatch:
        """The cycles ``rows`` (an index, slice or boolean mask over ``B``)."""
        return StationaryBatch(
            self.sensor[rows],
            self.azimuth[rows],
            self.azimuth_noise[rows],
            self.velocity_noise[rows],
            self.mounts,
            self.sigma_azimuth,
            self.sigma_velocity,
            self.half_fov,
        )


def draw_stationary_batch(
    model: SensorSetup, n_cycles: int, n_targets: int, rng: np.random.Generator
) -> StationaryBatch:
    """Draw ``n_targets`` stationary reflectors a cycle, uniform over all fields of view.

    The batched form of :meth:`RadarSensorModel.random_points_in_view` followed by
    :meth:`RadarSensorModel.sample_cycle` in free space: each reflector picks a radar
    uniformly, then an azimuth uniformly in its field of view (``model.config.fov``); the
    noise draws are standard normal. Draw order (fixed, so results are reproducible):
    radar indices, azimuths, azimuth noise, velocity noise.

    Args:
        model: the sensor model; its mounts, field of view and noise are used. It must
            detect every reflector (``detection_probability = 1``) and have no clutter
            of its own (add clutter with :func:`add_uniform_clutter`).
        n_cycles: number of cycles ``B`` (>= 1).
        n_targets: reflectors a cycle ``N`` (>= 1).
        rng: the random generator.

    Raises:
        ValueError: bad sizes, or a model config the batch cannot represent.
    """
    if n_cycles < 1 or n_targets < 1:
        raise ValueError(f"need n_cycles >= 1 and n_targets >= 1; got {n_cycles}, {n_targets}")
    config = model.config
    if config.detection_probability != 1.0 or config.clutter_per_scan != 0.0:
        raise ValueError(
            "draw_stationary_batch detects every reflector and adds no clutter: the model "
            "needs detection_probability=1 and clutter_per_scan=0 (got "
            f"{config.detection_probability}, {config.clutter_per_scan})"
        )
    shape = (int(n_cycles), int(n_targets))
    mounts = np.asarray(model.mounts, dtype=float)
    sensor = rng.integers(0, mounts.shape[0], size=shape)
    azimuth = rng.uniform(-config.fov, config.fov, size=shape)
    return StationaryBatch(
        sensor,
        azimuth,
        rng.standard_normal(shape),
        rng.standard_normal(shape),
        mounts,
        float(config.sigma_azimuth),
        float(config.sigma_velocity),
        float(config.fov),
    )


def add_uniform_clutter(
    batch: StationaryBatch,
    detections: BatchDetections,
    v_true: FloatArray,
    n_clutter: int,
    rng: np.random.Generator,
) -> BatchDetections:
    """Append ``n_clutter`` clutter detections to every cycle (Kellner et al., Fig. 7).

    Clutter has a random radar of ``batch``, an azimuth uniform in its field of view and a
    radial velocity uniform within the span of that cycle's noise-free stationary radial
    velocities ``v_true`` (``(B, N)``, :meth:`StationaryBatch.true_radial_velocity`). Draw
    order: radars, azimuths, velocities.
    """
    if n_clutter <= 0:
        return detections
    shape = (detections.sensor.shape[0], int(n_clutter))
    low, high = v_true.min(axis=1, keepdims=True), v_true.max(axis=1, keepdims=True)
    c_sensor = rng.integers(0, batch.mounts.shape[0], size=shape)
    c_azimuth = rng.uniform(-batch.half_fov, batch.half_fov, size=shape)
    c_velocity = low + (high - low) * rng.random(shape)
    return BatchDetections(
        np.concatenate([detections.sensor, c_sensor], axis=1),
        np.concatenate([detections.azimuth, c_azimuth], axis=1),
        np.concatenate([detections.radial_velocity, c_velocity], axis=1),
    )
