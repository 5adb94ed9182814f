"""The measurement model run forwards: noisy detections of stationary targets, many at once.

A simulator of stationary reflectors needs, for ``B`` cycles of ``N`` detections, what
the estimator will see: the measured azimuth ``theta_s + sigma_theta n_theta`` and radial
velocity ``v_D = -R(theta) . s + sigma_v n_v`` (:mod:`.model`, at the true azimuth), often
at several motions ``s`` over the same geometry and noise (common random numbers). It
also needs the cosines and sines of the measured vehicle-frame azimuths, the part of
:meth:`EgoMotionEstimator.prepare` that costs (:class:`~.estimator.PreparedCycles`).

:func:`stationary_measurements` computes all of it. Kernels as the estimator's
(:mod:`.kernels`): the NumPy reference, or numba, which computes each detection's trig
once and rotates it by the small azimuth error for the measured angle (a series below
0.05 rad, libm above); the two agree to rounding (~1e-15, tested).

Example:
    >>> import numpy as np
    >>> from radar_ego_env.estimation.measurements import stationary_measurements
    >>> mounts = np.array([[5.0, 1.0, 0.8], [0.0, -1.0, -2.4]])
    >>> rng = np.random.default_rng(0)
    >>> sensor = rng.integers(0, 2, (4, 10))
    >>> az = rng.uniform(-0.6, 0.6, (4, 10))
    >>> m = stationary_measurements(mounts, sensor, az, np.zeros((4, 10)), 0.0,
    ...                             np.zeros((4, 10)), 0.1, np.array([0.1, 10.0, 0.0]))
    >>> m.radial_velocity.shape, bool(np.allclose(m.cos, np.cos(mounts[sensor, 2] + az)))
    ((4, 10), True)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation import kernels
from radar_ego_env.estimation.model import yaw_rate_coefficient

__all__ = ["StationaryMeasurements", "stationary_measurements"]

FloatArray = NDArray[np.float64]


class StationaryMeasurements(NamedTuple):
    """Measured detections of ``B`` cycles of ``N`` stationary targets.

    Attributes:
        azimuth: ``(B, N)`` measured azimuth in the radar's frame, rad.
        radial_velocity: ``(B, N)`` measured range rate (m/s) at one motion per cycle, or
            ``(K, B, N)`` at ``K`` motions (same geometry and noise).
        cos, sin: ``(B, N)`` of the measured vehicle-frame azimuth ``yaw_j + azimuth``.
        kernel: ``"numba"`` or ``"numpy"``.
    """

    azimuth: FloatArray
    radial_velocity: FloatArray
    cos: FloatArray
    sin: FloatArray
    kernel: str


def stationary_measurements(
    mounts: ArrayLike,
    sensor: ArrayLike,
    azimuth: ArrayLike,
    azimuth_noise: ArrayLike,
    sigma_azimuth: float,
    velocity_noise: ArrayLike,
    sigma_velocity: float,
    states: ArrayLike,
    kernel: str = "auto",
) -> StationaryMeasurements:
    """Noisy measurements of stationary targets at true azimuths ``azimuth``.

    Args:
        mounts: ``(M, 3)`` radar poses ``(x m, y m, yaw rad)``.
        sensor: ``(B, N)`` radar index of each target (trusted: in range).
        azimuth: ``(B, N)`` true azimuth in the radar's frame, rad.
        azimuth_noise, velocity_noise: ``(B, N)`` standard-normal draws.
        sigma_azimuth: rad; sigma_velocity: m/s (the draws' scales).
        states: ``(3,)``, ``(B, 3)`` or ``(K, B, 3)`` motions (yaw_rate rad/s, vx m/s,
            vy m/s): one per cycle, or ``K`` per cycle.
        kernel: ``"auto"``, ``"numba"`` or ``"numpy"`` (:func:`.kernels.resolve_kernel`).

    Returns:
        :class:`StationaryMeasurements`; ``radial_velocity`` is ``(K, B, N)`` for
        ``(K, B, 3)`` states, else ``(B, N)``.
    """
    mounts = np.ascontiguousarray(mounts, dtype=np.float64)
    sensor = np.ascontiguousarray(sensor, dtype=np.int64)
    azimuth = np.ascontiguousarray(azimuth, dtype=np.float64)
    shape = azimuth.shape
    if len(shape) != 2 or sensor.shape != shape:
        raise ValueError(f"sensor and azimuth must be (B, N) arrays of one shape, got {shape}")
    noise_t = np.ascontiguousarray(np.broadcast_to(azimuth_noise, shape), dtype=np.float64)
    noise_v = np.ascontiguousarray(np.broadcast_to(velocity_noise, shape), dtype=np.float64)
    s = np.asarray(states, dtype=np.float64)
    many = s.ndim == 3
    s = np.ascontiguousarray(
        np.broadcast_to(s if many else s[None], (s.shape[0] if many else 1, shape[0], 3))
    )
    used = kernels.resolve_kernel(kernel)
    if used == "numba":
        from radar_ego_env.estimation._compiled_model import measure

        out_az = np.empty(shape)
        out_v = np.empty((s.shape[0], *shape))
        out_c, out_s = np.empty(shape), np.empty(shape)
        measure(
            mounts,
            sensor,
            azimuth,
            noise_t,
            float(sigma_azimuth),
            noise_v,
            float(sigma_velocity),
            s,
            out_az,
            out_v,
            out_c,
            out_s,
        )
    else:
        out_az, out_v, out_c, out_s = _reference(
            mounts, sensor, azimuth, noise_t, sigma_azimuth, noise_v, sigma_velocity, s
        )
    return StationaryMeasurements(out_az, out_v if many else out_v[0], out_c, out_s, used)


def _reference(mounts, sensor, azimuth, noise_t, sigma_t, noise_v, sigma_v, states):
    """The NumPy reference: trig of the true and of the measured angle, Doppler plane by
    plane (``v = -(d0 omega + cos vx + sin vy) + e_v``)."""
    yaw = np.ascontiguousarray(mounts[:, 2])[sensor]
    theta = yaw + azimuth
    cos, sin = np.cos(theta), np.sin(theta)
    x = np.ascontiguousarray(mounts[:, 0])[sensor]
    y = np.ascontiguousarray(mounts[:, 1])[sensor]
    lever = yaw_rate_coefficient(cos, sin, x, y)
    error_v = sigma_v * noise_v
    out_v = np.empty((states.shape[0], *azimuth.shape))
    for k in range(states.shape[0]):
        v = lever * states[k, :, 0:1]
        v += cos * states[k, :, 1:2]
        v += sin * states[k, :, 2:3]
        np.negative(v, out=v)
        v += error_v
        out_v[k] = v
    measured = azimuth + sigma_t * noise_t
    theta_m = yaw + measured
    return measured, out_v, np.cos(theta_m), np.sin(theta_m)
