"""Control-quality metrics against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radar_ego_env.evaluation.metrics.control import (
    CONTROL_METRICS,
    acceleration_rms,
    control_metrics,
    lane_departures,
    lateral_error_rms,
    offroad_fraction,
    speed_error_rms,
    steering_rms,
    time_gap_violations,
)


def test_rms_metrics_hand_values() -> None:
    # offsets 0.3, -0.4, 1.2: sqrt((0.09 + 0.16 + 1.44) / 3)
    assert lateral_error_rms([0.3, -0.4, 1.2]) == pytest.approx(math.sqrt(1.69 / 3))
    assert lateral_error_rms([0.3, -0.4, 1.2], ignore=[False, False, True]) == pytest.approx(
        math.sqrt(0.25 / 2)
    )
    assert lateral_error_rms([np.nan, 2.0]) == pytest.approx(2.0)
    assert math.isnan(lateral_error_rms([]))
    # speed 24, 26, 27 against 25: errors -1, 1, 2 -> sqrt(6 / 3)
    assert speed_error_rms([24.0, 26.0, 27.0], 25.0) == pytest.approx(math.sqrt(2.0))
    assert speed_error_rms([24.0, 26.0], [24.0, 25.0]) == pytest.approx(math.sqrt(0.5))
    assert steering_rms([0.01, -0.01, 0.0, 0.02]) == pytest.approx(math.sqrt(6e-4 / 4))
    assert acceleration_rms([3.0, -4.0]) == pytest.approx(math.sqrt(12.5))
    with pytest.raises(ValueError, match="ignore"):
        lateral_error_rms([1.0, 2.0], ignore=[True])


def test_lane_departures_counts_excursions() -> None:
    offsets = [0.0, 1.2, 1.5, 0.2, -1.1, -0.5, 0.0, 2.0]
    assert lane_departures(offsets, threshold=1.0) == 3  # [1.2, 1.5], [-1.1], [2.0]
    assert lane_departures(offsets, threshold=1.6) == 1
    ignore = [False, True, True, False, False, False, False, False]
    assert lane_departures(offsets, threshold=1.0, ignore=ignore) == 2
    assert lane_departures([np.nan, 1.5, np.nan, 1.5]) == 2  # a NaN ends a run
    assert lane_departures([]) == 0
    with pytest.raises(ValueError, match="threshold"):
        lane_departures([0.0], threshold=-1.0)


def test_offroad_fraction() -> None:
    assert offroad_fraction([True, True, False, True]) == pytest.approx(0.25)
    assert offroad_fraction([1.0, 0.0]) == pytest.approx(0.5)
    assert math.isnan(offroad_fraction([]))


def test_time_gap_violations_steps_and_events() -> None:
    gap = [30.0, 20.0, 10.0, np.nan, 5.0, 30.0, 8.0]
    speed = [20.0, 25.0, 20.0, 20.0, 0.0, 10.0, 10.0]
    # time gaps 1.5, 0.8, 0.5, none, standstill, 3.0, 0.8 -> violating steps 1, 2, 6
    assert time_gap_violations(gap, speed, 1.0) == 3
    assert time_gap_violations(gap, speed, 1.0, count="events") == 2
    assert time_gap_violations(gap, speed, 0.6) == 1
    with pytest.raises(ValueError, match="count"):
        time_gap_violations(gap, speed, count="seconds")
    with pytest.raises(ValueError, match="steps"):
        time_gap_violations([1.0], [1.0, 2.0])


def test_control_metrics_all_at_once() -> None:
    steps = {
        "lateral_offset": [0.5, 0.5, 1.5, 0.0],
        "on_road": [1.0, 1.0, 1.0, 0.0],
        "speed": [20.0, 20.0, 22.0, 22.0],
        "steering": [0.0, 0.1, 0.0, -0.1],
        "acceleration": [1.0, -1.0, 1.0, -1.0],
        "lead_gap": [10.0, np.nan, 40.0, 15.0],
    }
    m = control_metrics(steps, target_speed=21.0)
    assert set(m) == set(CONTROL_METRICS)
    assert m["lateral_error_rms"] == pytest.approx(math.sqrt((0.25 + 0.25 + 2.25) / 4))
    assert m["lane_departures"] == 1.0
    assert m["offroad_fraction"] == pytest.approx(0.25)
    assert m["speed_error_rms"] == pytest.approx(1.0)
    assert m["steering_rms"] == pytest.approx(math.sqrt(0.02 / 4))
    assert m["acceleration_rms"] == pytest.approx(1.0)
    assert m["time_gap_violations"] == 2.0  # 0.5 s and 0.68 s
    skipped = control_metrics(steps, target_speed=[21.0] * 4, skip_steps=2)
    assert skipped["lateral_error_rms"] == pytest.approx(math.sqrt(2.25 / 2))
    assert skipped["speed_error_rms"] == pytest.approx(1.0)
    missing = control_metrics({"lateral_offset": [0.1]})
    assert math.isnan(missing["speed_error_rms"]) and math.isnan(missing["time_gap_violations"])
