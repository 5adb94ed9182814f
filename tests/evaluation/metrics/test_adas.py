"""ADAS metrics (centring / tracking error, overshoot, comfort, time gap) by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radar_ego_env.evaluation.metrics import adas


def test_lateral_position_undoes_lane_crossings() -> None:
    # moving right across the marking of a 4 m lane: +1.5, +1.9, then -1.8 in the next lane
    offset = [1.5, 1.9, -1.8, -1.0, 1.9]  # and back left again: -1.0 -> +1.9 is a crossing
    assert adas.lateral_position(offset) == pytest.approx([1.5, 1.9, 2.2, 3.0, 1.9])


def test_centring_and_tracking_split_by_hand() -> None:
    offset = np.array([0.1, -0.1, 0.5, 1.5, 1.9, -1.6, -0.2])
    reference = np.array([0.0, 0.0, 0.0, 1.0, 2.0, 3.0, 4.0])
    active = np.array([0, 0, 1, 1, 1, 0, 0])
    centring, tracking = adas.centring_tracking_errors(offset, reference, active)
    position = np.array([0.1, -0.1, 0.5, 1.5, 1.9, 2.4, 3.8])
    error = position[:-1] - reference[1:]  # step k against the reference of step k + 1
    changing = active[1:] > 0
    assert centring == pytest.approx(math.sqrt(np.mean(error[~changing] ** 2)))
    assert tracking == pytest.approx(math.sqrt(np.mean(error[changing] ** 2)))
    alone, none = adas.centring_tracking_errors(offset)
    assert alone == pytest.approx(math.sqrt(np.mean(offset**2))) and math.isnan(none)


def test_overshoot_past_the_target_lane() -> None:
    reference = np.r_[np.zeros(3), [1.0, 2.0, 3.0], np.full(6, 4.0)]
    active = np.r_[np.zeros(3), np.ones(3), np.zeros(6)]
    offset = np.r_[np.zeros(3), [1.0, 2.0, 3.0, 4.3], [-1.5, 0.2, 0.0, 0.1, 0.0]]
    # positions after the change: 4.3, 2.5 + 4 = ... -> lateral_position: 4.3 - 4 crossings
    position = adas.lateral_position(offset)
    expected = max(0.0, float(np.max(position[5 : 5 + 5] - 4.0)))
    got = adas.lane_change_overshoot(offset, reference, active, dt=0.6)
    assert got == pytest.approx(expected) and got > 0
    assert math.isnan(adas.lane_change_overshoot(offset, reference, np.zeros(12), dt=0.2))


def test_comfort_is_the_kinematic_bicycle_lateral_acceleration() -> None:
    speed, steering = np.array([20.0, 20.0, 20.0]), np.array([0.0, 0.02, 0.02])
    beta = math.atan(0.5 * math.tan(0.02))
    a = 400.0 * math.sin(beta) / 2.5
    assert adas.lateral_acceleration(speed, steering) == pytest.approx([0.0, a, a])
    rms, jerk = adas.comfort(speed, steering, dt=0.2)
    assert rms == pytest.approx(math.sqrt(2 * a * a / 3))
    assert jerk == pytest.approx(math.sqrt((a / 0.2) ** 2 / 2))


def test_time_gap_error_while_following_after_the_transient() -> None:
    gap = np.array([5.0, 40.0, 40.0, np.nan, 200.0])
    speed = np.full(5, 20.0)
    # desired 5 + 1.5 * 20 = 35 m; 200 m is free driving, NaN no lead, step 0 skipped
    assert adas.time_gap_error_rms(gap, speed, 1.5, 5.0, skip_steps=1) == pytest.approx(0.25)
    assert math.isnan(adas.time_gap_error_rms(gap[3:], speed[3:], 1.5, 5.0))


def test_longest_offroad() -> None:
    assert adas.longest_offroad([1, 0, 0, 1, 0, 0, 0, 1], dt=0.2) == pytest.approx(0.6)
    assert adas.longest_offroad([1, 1], dt=0.2) == 0.0
