"""Body-frame ego-motion features (vx_body, vy_body, slip_angle) and the truth wrapper."""

from __future__ import annotations

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

import radar_ego_env  # noqa: F401
from radar_ego_env.evaluation.agents.controllers import pilot_env_config
from radar_ego_env.highway.probe import true_body_motion
from radar_ego_env.wrappers import ControlProbe, TrueEgoMotionObservation

NAMES = ["yaw_rate", "vx_body", "vy_body", "slip_angle"]
STEER = np.array([0.0, 0.1], dtype=np.float32)  # constant left-ish steering: a slip


def test_body_features_follow_the_truth_and_see_a_mounting_error() -> None:
    config = pilot_env_config({"vehicles_count": 5, "duration": 5})
    errors, vy_row = {}, {}
    for fault in (0.0, 0.08):
        env = gym.make(
            "RadarEgo/highway-fast-v0",
            config=config,
            ego_motion={"extra_features": ["body"]},
            faults={"mount_yaw_error": fault},
        )
        env.reset(seed=2)
        rows, direction = [], []
        for _ in range(6):
            obs, *_ = env.step(STEER)
            truth = true_body_motion(env)
            rows.append(obs[0, -4:] - np.array([truth[n] for n in NAMES]))
            # the ego row's velocity direction minus the heading = the estimated slip (hw axes)
            heading = obs[0, 5]
            direction.append(np.arctan2(obs[0, 4], obs[0, 3]) - heading + obs[0, -1])
        errors[fault] = np.mean(rows, axis=0)
        vy_row[fault] = np.max(np.abs(direction))
    # default radar: slip within 0.01 rad, vy within 0.25 m/s of the truth on average
    assert abs(errors[0.0][3]) < 0.01 and abs(errors[0.0][2]) < 0.25
    # a mounting-yaw error rotates the estimated velocity: the slip is off by about it
    assert abs(errors[0.08][3]) > 0.04
    # velocity mode: the ego row's vx, vy point along heading - slip_angle (y down)
    assert vy_row[0.0] < 1e-4 and vy_row[0.08] < 1e-4


def test_truth_wrapper_writes_the_true_slip_and_leaves_the_rest() -> None:
    config = pilot_env_config({"vehicles_count": 5, "duration": 5})
    plain = gym.make("highway-fast-v0", config=config)
    env = ControlProbe(
        TrueEgoMotionObservation(
            gym.make("highway-fast-v0", config=config), ego_motion={"extra_features": NAMES}
        )
    )
    assert env.observation_space.shape == (8, 10 + 4)
    obs, info = env.reset(seed=3)
    base, _ = plain.reset(seed=3)
    assert set(info["control"]) >= {"lateral_offset", "speed", "steering", "lead_gap"}
    for _ in range(5):
        obs, *_, info = env.step(STEER)
        base, *_ = plain.step(STEER)
        vehicle = env.unwrapped.vehicle
        np.testing.assert_array_equal(obs[1:, :10], base[1:])
        np.testing.assert_array_equal(
            obs[0, [0, 1, 2, 5, 6, 7, 8, 9]], base[0, [0, 1, 2, 5, 6, 7, 8, 9]]
        )
        # highway-env's kinematic bicycle: slip beta = arctan(tan(steering) / 2), hw axes
        beta = np.arctan(0.5 * np.tan(vehicle.action["steering"]))
        assert beta > 0.01
        expected = vehicle.speed * np.array(
            [np.cos(vehicle.heading + beta), np.sin(vehicle.heading + beta)]
        )
        np.testing.assert_allclose(obs[0, 3:5], expected, rtol=1e-5)
        np.testing.assert_allclose(obs[0, -1], -beta, rtol=1e-5)  # ISO: positive to the left
        np.testing.assert_array_equal(obs[1:, 10:], 0.0)
        assert info["control"]["steering"] == pytest.approx(vehicle.action["steering"])
        assert info["control"]["speed"] == pytest.approx(vehicle.speed)


def test_body_group_expands_and_unknown_names_are_listed() -> None:
    env = gym.make("RadarEgo/highway-fast-v0", ego_motion={"extra_features": ["body", "valid"]})
    assert env.get_wrapper_attr("extra_features") == [*NAMES, "valid"]
    with pytest.raises(ValueError, match="slip_angle"):
        gym.make("RadarEgo/highway-fast-v0", ego_motion={"extra_features": ["slip"]})
