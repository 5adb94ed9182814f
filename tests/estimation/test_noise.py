"""fit_noise recovers the simulator's noise parameters; auto_noise_estimator's covariance is
consistent (NEES near its DOF) when the initial sigmas were wrong."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import (
    EgoMotionEstimator,
    as_mount_array,
    auto_noise_estimator,
    fit_noise,
    stack_cycles,
)
from radar_ego_env.radar import RadarSensorModel, default_mounts

MOUNTS = as_mount_array(default_mounts())


def simulate(sigma_velocity, sigma_azimuth, n_cycles=250, seed=0):
    model = RadarSensorModel(
        {
            "clutter_per_scan": 6,
            "occlusion": False,
            "sigma_velocity": sigma_velocity,
            "sigma_azimuth": sigma_azimuth,
        }
    )
    rng = np.random.default_rng(seed)
    cycles, truth = [], []
    for _ in range(n_cycles):
        state = [rng.uniform(-0.2, 0.2), rng.uniform(3.0, 25.0), 0.0]
        points = model.random_points_in_view(60, rng)
        labels = np.zeros(60, int)
        labels[:6] = 1
        velocity = np.zeros((60, 2))
        velocity[:6] = rng.normal(0.0, 8.0, (6, 2))
        cycles.append(model.sample_cycle(points, velocity, labels, state, rng).cycle)
        truth.append(state)
    return cycles, np.array(truth)


@pytest.mark.parametrize(
    ("sigma_velocity", "sigma_azimuth"), [(0.15, np.deg2rad(0.5)), (0.05, np.deg2rad(2.0))]
)
def test_fit_noise_recovers_both_sigmas(sigma_velocity, sigma_azimuth):
    cycles, _ = simulate(sigma_velocity, sigma_azimuth)
    fit = fit_noise(cycles, MOUNTS, dof=2)  # starts from the defaults (1 deg, 0.1 m/s)
    assert fit.success, fit.message
    for got, std, want in (
        (fit.sigma_velocity, fit.sigma_velocity_std, sigma_velocity),
        (fit.sigma_azimuth, fit.sigma_azimuth_std, sigma_azimuth),
    ):
        # the residuals come from estimated motions: allow a small model error on top
        assert abs(got - want) < 4 * std + 0.05 * want, (got, std, want)
    assert 0.85 < fit.inlier_fraction < 1.0  # clutter and moving targets are the outliers
    assert fit.beyond_3_sigma < 0.01
    assert fit.as_dict()["n_detections"] == fit.n_detections > 1000


def test_auto_noise_estimator_makes_nees_consistent():
    cycles, truth = simulate(0.25, np.deg2rad(0.3), seed=1)
    sensor, azimuth, vr, mask = stack_cycles(cycles)

    def mean_nees(estimator):
        b = estimator.estimate_batch(sensor, azimuth, vr, mask)
        e = (b.state - truth)[b.valid][:, :2]
        p = b.covariance[b.valid][:, :2, :2]
        return float(np.mean(np.einsum("bi,bi->b", e, np.linalg.solve(p, e[..., None])[..., 0])))

    naive = mean_nees(EgoMotionEstimator(MOUNTS, dof=2, seed=0))  # 1 deg, 0.1 m/s
    est, fit = auto_noise_estimator(cycles, MOUNTS, dof=2)
    tuned = mean_nees(est)
    assert naive > 3.0  # overconfident with the default sigmas
    # consistent: mean NEES of 250 cycles near 2 (its standard error is ~0.15)
    assert 1.5 < tuned < 2.6, (naive, tuned)
    assert est.sigma_velocity == pytest.approx(fit.sigma_velocity)


def test_standstill_leaves_azimuth_noise_undetermined():
    model = RadarSensorModel({"clutter_per_scan": 0, "occlusion": False})
    rng = np.random.default_rng(2)
    cycles = [
        model.sample_cycle(
            model.random_points_in_view(40, rng),
            np.zeros((40, 2)),
            np.zeros(40, int),
            [0.0, 0.0, 0.0],
            rng,
        ).cycle
        for _ in range(50)
    ]
    states = np.zeros((50, 3))
    fit = fit_noise(cycles, MOUNTS, dof=2, states=states, min_speed=0.0)
    assert fit.sigma_velocity == pytest.approx(0.1, rel=0.1)
    assert not np.isfinite(fit.sigma_azimuth_std) or fit.sigma_azimuth_std > fit.sigma_azimuth
    assert fit_noise(cycles, MOUNTS, dof=2, states=states).n_detections == 0
    with pytest.raises(ValueError, match="states"):
        fit_noise(cycles, MOUNTS, states=np.zeros((3, 3)))
