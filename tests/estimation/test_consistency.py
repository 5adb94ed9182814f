"""The truth-free covariance model of cycle-level correlated error (estimation/consistency).

Simulated cycles (the radar sensor model, four corner radars) get, per radar and cycle, a
Doppler offset shared by that radar's detections and an azimuth offset (a mount-yaw
jitter), at the detection level. The model is fitted from the difference of the
left and the right radars' estimates only; the truth then judges the full estimate's NEES.
"""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import (
    CovarianceModel,
    EgoMotionEstimator,
    as_mount_array,
    correlated_covariance,
    fit_covariance_model,
    stack_cycles,
)
from radar_ego_env.estimation.consistency import mean_nees_interval, split_radars
from radar_ego_env.radar import RadarSensorModel, default_mounts

NOMINAL = as_mount_array(default_mounts())  # four corner radars, 5 m x 2 m car
SIGMA_AZIMUTH, SIGMA_VELOCITY = np.deg2rad(1.0), 0.1  # the sensor model's defaults


def correlated_drive(
    n_cycles, doppler_bias_std, azimuth_bias_std, seed, dof, n_points=80, clutter=4, noise=True
):
    """Cycles with per-radar, per-cycle correlated error; returns cycles and true states."""
    model = RadarSensorModel(
        {
            "mounts": NOMINAL.tolist(),
            "clutter_per_scan": clutter,
            "occlusion": False,
            **({} if noise else {"sigma_azimuth": 0.0, "sigma_velocity": 0.0}),
        }
    )
    rng = np.random.default_rng(seed)
    cycles, truth = [], []
    for _ in range(n_cycles):
        state = [rng.uniform(-0.3, 0.3), rng.uniform(5, 25), 0.0]
        if dof == 3:
            state[2] = rng.uniform(-0.3, 0.3)
        points = model.random_points_in_view(n_points, rng)
        c = model.sample_cycle(
            points, np.zeros((n_points, 2)), np.zeros(n_points, int), state, rng
        ).cycle
        bias = rng.normal(0.0, doppler_bias_std, len(NOMINAL))
        jitter = rng.normal(0.0, azimuth_bias_std, len(NOMINAL))
        sensor = np.asarray(c.sensor)
        cycles.append(
            (
                sensor,
                np.asarray(c.azimuth) + jitter[sensor],
                np.asarray(c.radial_velocity) + bias[sensor],
            )
        )
        truth.append(state)
    return cycles, np.array(truth)


def truth_nees(cycles, truth, dof, model):
    est = EgoMotionEstimator(NOMINAL, dof=dof, seed=0)
    sensor, azimuth, vr, mask = stack_cycles(cycles)
    b = est.estimate_batch(sensor, azimuth, vr, mask)
    q = correlated_covariance(
        model, sensor, azimuth, b.stationary, b.state, NOMINAL, dof, SIGMA_AZIMUTH, SIGMA_VELOCITY
    )
    e = (b.state - truth)[b.valid, :dof]
    p = (b.covariance + q)[b.valid, :dof, :dof]
    return float(np.mean(np.einsum("bi,bi->b", e, np.linalg.solve(p, e[..., None])[..., 0])))


@pytest.mark.parametrize(
    ("dof", "doppler", "azimuth"),
    [
        (2, 0.05, 0.0),
        (3, 0.0, np.deg2rad(0.3)),
        (2, 0.03, np.deg2rad(0.2)),
        (3, 0.03, np.deg2rad(0.2)),
    ],
)
def test_fitted_model_makes_the_nees_against_the_truth_consistent(dof, doppler, azimuth):
    cycles, truth = correlated_drive(600, doppler, azimuth, seed=1, dof=dof)
    fit = fit_covariance_model(cycles, NOMINAL, dof, SIGMA_AZIMUTH, SIGMA_VELOCITY)
    assert fit.success and fit.split == ((0, 2), (1, 3)), fit.message
    assert fit.consistent, fit.message  # the difference's NEES, truth-free
    # the parameters are recovered within their standard errors (z-test)
    z_b = (fit.model.doppler_bias_std - doppler) / fit.doppler_bias_std_se
    z_beta = (fit.model.azimuth_bias_std - azimuth) / fit.azimuth_bias_std_se
    assert abs(z_b) < 3 and abs(z_beta) < 3, (fit, z_b, z_beta)
    lo, hi = mean_nees_interval(len(cycles), dof, confidence=0.99)
    white = truth_nees(cycles, truth, dof, CovarianceModel())
    assert white > hi  # the white covariance alone is overconfident here
    # with the fitted model the truth NEES is consistent: within the 99 % chi-square
    # interval for some model inside the fit's own 95 % parameter interval
    corners = [
        truth_nees(cycles, truth, dof, CovarianceModel(max(b, 0.0), max(a, 0.0)))
        for b in fit.model.doppler_bias_std + 1.96 * np.array([-1, 1]) * fit.doppler_bias_std_se
        for a in fit.model.azimuth_bias_std + 1.96 * np.array([-1, 1]) * fit.azimuth_bias_std_se
    ]
    fitted = truth_nees(cycles, truth, dof, fit.model)
    assert min(corners) <= fitted <= max(corners)
    assert min(corners) <= hi and max(corners) >= lo, (fitted, corners, (lo, hi))


def test_white_noise_only_fits_no_correlated_error():
    cycles, truth = correlated_drive(600, 0.0, 0.0, seed=2, dof=2)
    fit = fit_covariance_model(cycles, NOMINAL, 2, SIGMA_AZIMUTH, SIGMA_VELOCITY)
    assert fit.consistent, fit.message
    assert fit.model.doppler_bias_std < 2 * fit.doppler_bias_std_se
    assert fit.model.azimuth_bias_std < 2 * fit.azimuth_bias_std_se
    lo, hi = mean_nees_interval(len(cycles), 2, confidence=0.99)
    assert lo <= truth_nees(cycles, truth, 2, fit.model) <= hi


@pytest.mark.parametrize("dof", [2, 3])
def test_correlated_covariance_matches_finite_differences_of_the_estimator(dof):
    """Oracle: re-estimate with one radar's Doppler (azimuth) shifted; the Jacobians
    J_j = ds/db_j give Q = sum_j J_j J_j^T for unit variances."""
    # noise-free detections: the model is the first-order term, exact at zero residuals
    cycles, _ = correlated_drive(3, 0.0, 0.0, seed=3, dof=dof, clutter=0, noise=False)
    est = EgoMotionEstimator(NOMINAL, dof=dof, outlier_rejection=False, em_iterations=0)
    for sensor, azimuth, vr in cycles:
        keep = np.ones(sensor.size, bool)
        base = est.estimate(sensor, azimuth, vr)
        for model, which in ((CovarianceModel(1.0, 0.0), "vr"), (CovarianceModel(0.0, 1.0), "az")):
            h = 1e-4
            q_fd = np.zeros((3, 3))
            for j in range(len(NOMINAL)):
                shift = np.where(sensor == j, h, 0.0)
                r = (
                    est.estimate(sensor, azimuth, vr + shift)
                    if which == "vr"
                    else est.estimate(sensor, azimuth + shift, vr)
                )
                jac = (r.state - base.state) / h
                q_fd += np.outer(jac, jac)
            q = correlated_covariance(
                model, sensor[None], azimuth[None], keep[None], base.state[None], NOMINAL, dof,
                SIGMA_AZIMUTH, SIGMA_VELOCITY,
            )[0]  # fmt: skip
            # 1 % of each element's scale sqrt(q_ii q_jj)
            scale = np.sqrt(np.outer(np.diag(q_fd), np.diag(q_fd))) + 1e-12
            assert np.all(np.abs(q - q_fd) <= 0.01 * scale), (q, q_fd)


def test_split_radars_and_bad_input():
    assert split_radars(NOMINAL, 3) == ((0, 2), (1, 3))  # left / right, front and rear each
    front = np.array(
        [[3.66, -0.87, -1.48], [3.86, -0.7, -0.44], [3.86, 0.7, 0.44], [3.66, 0.87, 1.48]]
    )
    assert split_radars(front, 2) == ((2, 3), (0, 1))
    with pytest.raises(ValueError, match="split"):
        split_radars(NOMINAL[:1], 2)
    cycles, _ = correlated_drive(5, 0.0, 0.0, seed=4, dof=2)
    with pytest.raises(ValueError, match="disjoint"):
        fit_covariance_model(cycles, NOMINAL, 2, split=((0, 1), (1, 2)))
    with pytest.raises(ValueError, match="cannot determine"):
        fit_covariance_model(cycles, NOMINAL, 3, split=((0,), (1, 2, 3)))
    with pytest.raises(ValueError, match="dof"):
        fit_covariance_model(cycles, NOMINAL, 4)
    few = fit_covariance_model(cycles, NOMINAL, 2)
    assert not few.success and "nothing fitted" in few.message
