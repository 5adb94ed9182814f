"""Metric definitions checked against hand-computed values and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.evaluation.metrics.estimation import (
    LabelConfusion,
    dead_reckon,
    drift_percent,
    label_confusion,
    nees,
    precision_recall,
    rmse,
)


def test_rmse_hand_values() -> None:
    # errors 1, -1, 3 -> sqrt((1 + 1 + 9) / 3)
    assert rmse([1.0, 2.0, 6.0], [0.0, 3.0, 3.0]) == pytest.approx(np.sqrt(11 / 3))
    assert np.isnan(rmse([np.nan], [0.0]))
    with pytest.raises(ValueError, match="shapes differ"):
        rmse([1.0, 2.0], [1.0])


def test_nees_diagonal_hand_value() -> None:
    error = np.array([[0.1, 0.2, -0.3]])
    cov = np.diag([0.01, 0.04, 0.09])[None]
    # (0.1^2/0.01) + (0.2^2/0.04) + (0.3^2/0.09) = 3
    assert nees(error, cov)[0] == pytest.approx(3.0)


def test_nees_correlated_matches_closed_form_2x2() -> None:
    # 2 DOF: the vy variance is zero, so only (yaw_rate, vx) enter.
    a, b, c = 0.04, 0.01, 0.09  # [[a, b], [b, c]]
    cov = np.array([[[a, b, 0.0], [b, c, 0.0], [0.0, 0.0, 0.0]]])
    e1, e2 = 0.3, -0.2
    error = np.array([[e1, e2, 5.0]])  # vy error must be ignored
    det = a * c - b * b
    expected = (c * e1 * e1 - 2 * b * e1 * e2 + a * e2 * e2) / det
    assert nees(error, cov)[0] == pytest.approx(expected)


def test_nees_gaussian_mean_is_dof() -> None:
    rng = np.random.default_rng(4)
    cov = np.array([[2.0, 0.3, 0.1], [0.3, 1.0, -0.2], [0.1, -0.2, 0.5]])
    errors = rng.multivariate_normal(np.zeros(3), cov, size=20000)
    values = nees(errors, np.broadcast_to(cov, (20000, 3, 3)))
    assert np.mean(values) == pytest.approx(3.0, abs=0.1)


def test_dead_reckon_straight_and_circle() -> None:
    straight = dead_reckon(np.tile([0.0, 10.0, 0.0], (10, 1)), 1.0)
    np.testing.assert_allclose(straight[-1], [100.0, 0.0, 0.0])
    # A full circle of radius 10 m at 1 m/s in 100 coarse steps must close exactly
    # (the arc integration is exact for piecewise-constant motion).
    n = 100
    omega = 0.1
    period = 2 * np.pi / omega
    poses = dead_reckon(np.tile([omega, 1.0, 0.0], (n, 1)), period / n)
    np.testing.assert_allclose(poses[-1, :2], [0.0, 0.0], atol=1e-9)
    # Quarter circle: counter-clockwise turn from heading +x ends at (R, R).
    quarter = dead_reckon(np.array([[omega, 1.0, 0.0]]), period / 4)
    np.testing.assert_allclose(quarter[-1], [10.0, 10.0, np.pi / 2], atol=1e-9)
    # Pure lateral motion goes to +y (left).
    np.testing.assert_allclose(dead_reckon(np.array([[0.0, 0.0, 2.0]]), 3.0)[-1], [0, 6, 0])


def test_drift_percent_hand_value() -> None:
    truth = np.tile([0.0, 10.0, 0.0], (100, 1))  # 10 s at 10 m/s over 0.1 s cycles = 100 m
    estimate = truth.copy()
    estimate[:, 1] = 10.1  # 1 % speed bias -> 1 m along track
    assert drift_percent(estimate, truth, 0.1) == pytest.approx(1.0)
    estimate = truth.copy()
    estimate[:, 2] = 0.3  # 3 m lateral over 100 m
    assert drift_percent(estimate, truth, 0.1) == pytest.approx(3.0)
    assert np.isnan(drift_percent(np.zeros((3, 3)), np.zeros((3, 3)), 0.1))


def test_label_confusion_and_precision_recall() -> None:
    stationary = [True, True, True, False, False, True]
    label = [0, 0, 1, 0, 2, 2]
    confusion = label_confusion(stationary, label)
    assert confusion == LabelConfusion(2, 2, 1, 1)
    precision, recall = precision_recall(confusion)
    assert precision == pytest.approx(2 / 4)
    assert recall == pytest.approx(2 / 3)
    assert (confusion + confusion).true_positive == 4
    np.testing.assert_array_equal(confusion.as_matrix(), [[2, 1], [2, 1]])
    assert all(np.isnan(v) for v in precision_recall(LabelConfusion(0, 0, 0, 5)))
