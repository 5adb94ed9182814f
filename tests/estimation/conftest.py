"""Shared fixtures of the estimator tests: the paper's four-corner layout and a simulator
of stationary targets and clutter that is independent of the estimator's own code."""

from __future__ import annotations

import numpy as np
import pytest

SIGMA_AZIMUTH = np.deg2rad(1.0)
SIGMA_VELOCITY = 0.1
FOV = np.deg2rad(40.0)

# (x, y, yaw): corners of a 5 m x 2 m car, origin at the rear axle
CORNERS = np.array(
    [
        [5.0, 1.0, np.deg2rad(45)],
        [5.0, -1.0, np.deg2rad(-45)],
        [0.0, 1.0, np.deg2rad(135)],
        [0.0, -1.0, np.deg2rad(-135)],
    ]
)


def doppler_reference(state, mounts, sensor, azimuth):
    """Radial velocity of stationary targets from first principles (3-D cross product),
    written independently of radar_ego_env.estimation.model."""
    omega, vx, vy = state
    x, y, yaw = mounts[sensor, 0], mounts[sensor, 1], mounts[sensor, 2]
    r = np.stack([x, y, np.zeros_like(x)], axis=-1)
    v_sensor = np.array([vx, vy, 0.0]) + np.cross(np.array([0.0, 0.0, omega]), r)
    los = np.stack([np.cos(yaw + azimuth), np.sin(yaw + azimuth)], axis=-1)
    return -(v_sensor[..., 0] * los[..., 0] + v_sensor[..., 1] * los[..., 1])


def simulate(
    rng,
    state,
    cycles,
    n_stationary=100,
    n_clutter=0,
    mounts=CORNERS,
    sigma_azimuth=SIGMA_AZIMUTH,
    sigma_velocity=SIGMA_VELOCITY,
):
    """Cycles of the paper's setup: stationary targets uniform over all fields of view plus
    clutter with random azimuth and a radial velocity uniform within the stationary ones'
    range. Returns sensor, azimuth, radial_velocity, is_stationary, true_azimuth (B, N)."""
    m = len(mounts)
    sensor = rng.integers(0, m, (cycles, n_stationary))
    true_az = rng.uniform(-FOV, FOV, (cycles, n_stationary))
    vr = doppler_reference(state, mounts, sensor, true_az)
    vr_noisy = vr + sigma_velocity * rng.standard_normal(vr.shape)
    az_noisy = true_az + sigma_azimuth * rng.standard_normal(vr.shape)
    label = np.ones((cycles, n_stationary), dtype=bool)
    if n_clutter:
        cs = rng.integers(0, m, (cycles, n_clutter))
        ca = rng.uniform(-FOV, FOV, (cycles, n_clutter))
        lo, hi = vr.min(axis=1, keepdims=True), vr.max(axis=1, keepdims=True)
        cv = rng.uniform(lo, hi, (cycles, n_clutter))
        sensor = np.concatenate([sensor, cs], axis=1)
        az_noisy = np.concatenate([az_noisy, ca], axis=1)
        vr_noisy = np.concatenate([vr_noisy, cv], axis=1)
        true_az = np.concatenate([true_az, ca], axis=1)
        label = np.concatenate([label, np.zeros((cycles, n_clutter), dtype=bool)], axis=1)
    return sensor, az_noisy, vr_noisy, label, true_az


def crlb_reference(
    state, mounts, sensor, true_az, stationary, sigma_azimuth, sigma_velocity, dof=3
):
    """Mean Cramér-Rao bound over cycles from the FULL Fisher information of the
    errors-in-variables model (s and every true azimuth as unknowns), by numerically
    differentiated Jacobians and a dense inverse -- no closed-form shortcut."""
    bounds = []
    for b in range(sensor.shape[0]):
        k = stationary[b]
        sen, th = sensor[b, k], true_az[b, k]
        n = len(th)

        def mean_fn(params, sen=sen, n=n):
            s = np.zeros(3)
            s[:dof] = params[:dof]
            az = params[dof:]
            return np.concatenate([doppler_reference(s, mounts, sen, az), az])

        p0 = np.concatenate([np.asarray(state)[:dof], th])
        h = 1e-6
        jac = np.empty((2 * n, len(p0)))
        for j in range(len(p0)):
            dp = np.zeros_like(p0)
            dp[j] = h
            jac[:, j] = (mean_fn(p0 + dp) - mean_fn(p0 - dp)) / (2 * h)
        w = np.concatenate([np.full(n, 1 / sigma_velocity**2), np.full(n, 1 / sigma_azimuth**2)])
        fisher = jac.T @ (jac * w[:, None])
        bounds.append(np.linalg.inv(fisher)[:dof, :dof])
    return np.mean(bounds, axis=0)


@pytest.fixture
def rng():
    return np.random.default_rng(20261213)
