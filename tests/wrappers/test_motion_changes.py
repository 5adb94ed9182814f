"""The env tells the tracker when highway-env's motion changes: at its sub-steps."""

from __future__ import annotations

import gymnasium as gym
import pytest

import radar_ego_env  # noqa: F401  (registers the ids)
from radar_ego_env.estimation.tracker_settings import TrackerSettings


@pytest.mark.parametrize(
    ("config", "ego_motion", "changes"),
    [
        ({}, {}, (0.2, 0.0)),  # highway-fast: simulation_frequency 5 Hz
        ({"simulation_frequency": 15}, {}, (1 / 15, 0.0)),
        ({}, {"filter_process": "piecewise_constant"}, (0.2, 0.0)),
        ({}, {"motion_change_period_s": 0.1}, (0.1, 0.0)),  # given: kept
        ({}, {"filter_process": "constant_acceleration"}, None),  # continuous: none
    ],
)
def test_the_filter_changes_the_motion_at_the_envs_substeps(config, ego_motion, changes):
    env = gym.make("RadarEgo/highway-fast-v0", config=config, ego_motion=ego_motion)
    env.reset(seed=0)
    tracker = env.get_wrapper_attr("tracker")
    assert tracker.filter.motion_changes == (
        None if changes is None else pytest.approx(changes, abs=1e-15)
    )
    # the wrapper's settings are the tracker's (a recording replays with them alike)
    settings = TrackerSettings.combine(
        env.get_wrapper_attr("estimator_settings"), env.get_wrapper_attr("settings")
    )
    assert settings == tracker.settings
    env.close()
