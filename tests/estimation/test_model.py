"""The measurement model against first principles: rigid-body kinematics, finite
differences and the full errors-in-variables Fisher information."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import RadarMount, as_mount_array, cramer_rao_bound
from radar_ego_env.estimation.model import (
    azimuth_gradient,
    effective_variance,
    radial_velocity,
    sensor_velocity,
    stationary_radial_velocity,
    system_matrix,
)

from .conftest import CORNERS, crlb_reference, doppler_reference


def test_stationary_doppler_matches_rigid_body_cross_product(rng):
    state = np.array([0.3, 12.0, -0.4])
    sensor = rng.integers(0, 4, 50)
    az = rng.uniform(-0.7, 0.7, 50)
    m = CORNERS
    ours = stationary_radial_velocity(state, m[sensor, 2] + az, m[sensor, 0], m[sensor, 1])
    np.testing.assert_allclose(ours, doppler_reference(state, m, sensor, az), atol=1e-12)


def test_system_matrix_rows_give_minus_doppler(rng):
    state = np.array([-0.2, 8.0, 0.3])
    theta = rng.uniform(-np.pi, np.pi, 20)
    x, y = rng.normal(size=20), rng.normal(size=20)
    r = system_matrix(theta, x, y, dof=3)
    np.testing.assert_allclose(-(r @ state), stationary_radial_velocity(state, theta, x, y))
    # the 2-DOF matrix is the first two columns
    np.testing.assert_array_equal(system_matrix(theta, x, y, dof=2), r[:, :2])


def test_sensor_velocity_sign_convention():
    # pure yaw (counter-clockwise): a sensor ahead of the axle moves to the left (+y)
    vx, vy = sensor_velocity([1.0, 0.0, 0.0], 2.0, 0.0)
    assert vx == pytest.approx(0.0) and vy == pytest.approx(2.0)
    # a sensor on the left side moves backwards
    vx, vy = sensor_velocity([1.0, 0.0, 0.0], 0.0, 1.0)
    assert vx == pytest.approx(-1.0) and vy == pytest.approx(0.0)
    # a target straight ahead of a forward-moving radar approaches: negative range rate
    assert radial_velocity(0.0, 10.0, 0.0) == pytest.approx(-10.0)


def test_azimuth_gradient_is_the_derivative(rng):
    state = np.array([0.25, 11.0, 0.7])
    theta = rng.uniform(-np.pi, np.pi, 30)
    x, y = rng.normal(size=30) * 3, rng.normal(size=30)
    h = 1e-6
    fd = (
        -stationary_radial_velocity(state, theta + h, x, y)
        + stationary_radial_velocity(state, theta - h, x, y)
    ) / (2 * h)
    np.testing.assert_allclose(azimuth_gradient(state, theta, x, y), fd, rtol=1e-6, atol=1e-8)
    var = effective_variance(state, theta, x, y, 0.02, 0.1)
    np.testing.assert_allclose(var, 0.01 + (fd * 0.02) ** 2, rtol=1e-6)


@pytest.mark.parametrize("dof", [2, 3])
def test_cramer_rao_bound_equals_full_fisher_information(rng, dof):
    state = np.array([np.deg2rad(15), 10.0, 0.0 if dof == 2 else 0.3])
    sensor = rng.integers(0, 4, (1, 40))
    az = rng.uniform(-0.7, 0.7, (1, 40))
    m = CORNERS
    sa, sv = np.deg2rad(1.0), 0.1
    ours = cramer_rao_bound(
        state, m[sensor[0], 2] + az[0], m[sensor[0], 0], m[sensor[0], 1], sa, sv, dof=dof
    )
    ref = crlb_reference(state, m, sensor, az, np.ones_like(az, bool), sa, sv, dof=dof)
    np.testing.assert_allclose(ours[:dof, :dof], ref, rtol=1e-5)
    if dof == 2:
        assert np.all(ours[2] == 0) and np.all(ours[:, 2] == 0)


def test_mounts_validation():
    arr = as_mount_array([RadarMount(1, 2, 0.5), RadarMount(3, 4, -0.5)])
    np.testing.assert_array_equal(arr, [[1, 2, 0.5], [3, 4, -0.5]])
    with pytest.raises(ValueError, match="at least one"):
        as_mount_array([])
    with pytest.raises(ValueError, match="shape"):
        as_mount_array(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="finite"):
        RadarMount(np.nan, 0, 0)
