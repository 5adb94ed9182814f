"""Compiled (numba) kernel of :func:`radar_ego_env.estimation.measurements.stationary_measurements`.

One pass over the detections: the true vehicle-frame azimuth's cos/sin (libm), the
Doppler of every requested motion in the reference's order of operations, and the
measured angle's cos/sin by rotating the true one by the azimuth error (a series below
``SMALL_ANGLE``, libm above), so each detection costs one sin/cos pair.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from radar_ego_env.estimation._compiled_fits import SMALL_ANGLE, yaw_coef

__all__ = ["measure"]

_JIT = {"cache": True, "nogil": True, "error_model": "numpy"}


@numba.njit(**_JIT)
def measure(
    mounts, sensor, azimuth, noise_t, sigma_t, noise_v, sigma_v, states, out_az, out_v, out_c, out_s
):
    """Fill ``out_az`` (B, N), ``out_v`` (K, B, N), ``out_c``/``out_s`` (B, N); see
    ``stationary_measurements``."""
    n_states = states.shape[0]
    batch, n = azimuth.shape
    for b in range(batch):
        for i in range(n):
            j = sensor[b, i]
            theta = mounts[j, 2] + azimuth[b, i]
            c, s = np.cos(theta), np.sin(theta)
            lever = yaw_coef(c, s, mounts[j, 0], mounts[j, 1])
            error_v = sigma_v * noise_v[b, i]
            for k in range(n_states):
                v = lever * states[k, b, 0]
                v += c * states[k, b, 1]
                v += s * states[k, b, 2]
                out_v[k, b, i] = -v + error_v
            dt = sigma_t * noise_t[b, i]
            out_az[b, i] = azimuth[b, i] + dt
            if abs(dt) < SMALL_ANGLE:
                d2 = dt * dt
                cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
                sd = dt * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 / 5040.0)))
            else:
                cd, sd = math.cos(dt), math.sin(dt)
            out_c[b, i] = c * cd - s * sd
            out_s[b, i] = s * cd + c * sd
