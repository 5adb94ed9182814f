"""The continuous-action controllers: models against highway-env, driving, and sensitivity.

The sensitivity tests feed the controllers the true observation with a deliberately biased
ego-motion entry (a tiny wrapper below) and check that the driving gets materially worse:
the evaluation can only tell a broken radar from a good one if this holds.
"""

from __future__ import annotations

import math

import gymnasium as gym
import highway_env  # noqa: F401  (registers the base ids)
import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.dynamics import BicycleVehicle
from highway_env.vehicle.kinematics import Vehicle

from radar_ego_env.evaluation.agents.controllers import (
    LaneKeepingController,
    PilotController,
    kinematic_lateral_model,
    lane_keeping_model,
    lqr_gain,
    pilot_env_config,
)
from radar_ego_env.evaluation.agents.policies import BUILTIN_POLICIES, make_policy
from radar_ego_env.evaluation.metrics.control import control_metrics
from radar_ego_env.highway.probe import BODY_FEATURES, probe_step, true_body_motion
from radar_ego_env.kinematics import body_motion_features

# Short highway episodes keep the driving tests fast (two 15 s episodes a case).
PILOT_CONFIG = pilot_env_config({"duration": 15, "vehicles_count": 12})


class EgoRowFeatures(gym.ObservationWrapper):
    """Append the true body-frame ego motion to a Kinematics ego row, optionally biased.

    ``bias`` adds to a feature (``{"slip_angle": 0.05}``), ``scale`` multiplies one.
    """

    def __init__(self, env, names=BODY_FEATURES, bias=None, scale=None):
        super().__init__(env)
        self.extra_features = list(names)
        self.bias, self.scale = dict(bias or {}), dict(scale or {})
        rows, columns = env.observation_space.shape
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, (rows, columns + len(names)), np.float32
        )

    def observation(self, obs):
        truth = true_body_motion(self.env)
        values = [
            truth[n] * self.scale.get(n, 1.0) + self.bias.get(n, 0.0) for n in self.extra_features
        ]
        extra = np.zeros((obs.shape[0], len(values)), dtype=obs.dtype)
        extra[0] = values
        return np.concatenate([obs, extra], axis=1)


class BiasedLaneKeepingState(gym.ObservationWrapper):
    """Add a bias to lane-keeping's lateral speed (index 2) and yaw rate (index 3)."""

    def __init__(self, env, lateral_speed=0.0, yaw_rate=0.0):
        super().__init__(env)
        self.offsets = (float(lateral_speed), float(yaw_rate))

    def observation(self, obs):
        obs = {key: np.array(value, copy=True) for key, value in obs.items()}
        obs["state"][2, 0] += self.offsets[0]
        obs["state"][3, 0] += self.offsets[1]
        return obs


def drive(env, policy, seeds, skip_steps=0, max_steps=None):
    """Mean control metrics, return and collisions of ``policy`` over ``seeds``."""
    rows = []
    for seed in seeds:
        obs, _ = env.reset(seed=seed)
        policy.reset(env, seed)
        steps = {key: [] for key in probe_step(env)}
        total, done, n = 0.0, False, 0
        while not done:
            obs, reward, terminated, truncated, _ = env.step(policy.act(obs))
            total += reward
            n += 1
            done = terminated or truncated or (max_steps is not None and n >= max_steps)
            for key, value in probe_step(env).items():
                steps[key].append(value)
        target = getattr(policy, "target_speed", None)
        m = control_metrics(steps, target_speed=target, skip_steps=skip_steps)
        m["episode_return"] = total
        m["collisions"] = float(env.unwrapped.vehicle.crashed)
        m["max_abs_offset"] = float(np.max(np.abs(steps["lateral_offset"][skip_steps:])))
        rows.append(m)
    return {key: float(np.mean([r[key] for r in rows])) for key in rows[0]}


# ---------------------------------------------------------------------- models


def test_lane_keeping_model_matches_highway_env_jacobian() -> None:
    """Finite differences of BicycleVehicle.derivative_func (the simulated dynamics)."""
    road = Road(network=RoadNetwork.straight_road_network(1))
    vehicle = BicycleVehicle(road, [0.0, 0.0], heading=0.0, speed=8.3)
    vehicle.action = {"steering": 0.0, "acceleration": 0.0}
    a, b = lane_keeping_model(8.3)
    rows, columns = [1, 2, 4, 5], [1, 2, 4, 5]  # y, heading, lateral speed, yaw rate
    h = 1e-6
    base = vehicle.state.astype(float)
    jac = np.zeros((4, 4))
    for j, col in enumerate(columns):
        up, down = base.copy(), base.copy()
        up[col, 0] += h
        down[col, 0] -= h
        diff = vehicle.derivative_func(None, up) - vehicle.derivative_func(None, down)
        jac[:, j] = diff[rows, 0] / (2 * h)
    vehicle.action["steering"] = h
    plus = vehicle.derivative_func(None, base)[rows, 0]
    vehicle.action["steering"] = -h
    minus = vehicle.derivative_func(None, base)[rows, 0]
    np.testing.assert_allclose(a, jac, atol=1e-5)
    np.testing.assert_allclose(b[:, 0], (plus - minus) / (2 * h), atol=1e-5)


def test_kinematic_lateral_model_matches_highway_env_vehicle() -> None:
    """One 0.2 s step of highway-env's Vehicle in fine sub-steps, small angles."""
    network = RoadNetwork()
    network.add_lane("a", "b", StraightLane([0.0, 0.0], [1000.0, 0.0]))
    road = Road(network=network)
    speed, dt, beta, psi0, e0 = 20.0, 0.2, 0.002, 0.003, 0.1
    vehicle = Vehicle(road, [0.0, e0], heading=psi0, speed=speed)
    vehicle.act({"steering": math.atan(2 * math.tan(beta)), "acceleration": 0.0})
    for _ in range(2000):
        vehicle.step(dt / 2000)
    a, b = kinematic_lateral_model(speed, dt)
    predicted = a @ np.array([e0, psi0, 0.0]) + b[:, 0] * beta
    assert predicted[0] == pytest.approx(vehicle.position[1], rel=1e-3)
    assert predicted[1] == pytest.approx(vehicle.heading, rel=1e-3)
    assert predicted[2] == beta


def test_lqr_gain_scalar_closed_form() -> None:
    # x+ = a x + b u, cost q x^2 + r u^2: p solves b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0
    a, b, q, r = 1.2, 0.5, 2.0, 0.3
    c1 = r - a * a * r - q * b * b
    p = (-c1 + math.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)
    k = lqr_gain(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    assert k[0, 0] == pytest.approx(a * b * p / (r + b * b * p))


def test_pilot_env_config_overrides_and_keeps_base() -> None:
    base = {"duration": 12, "observation": {"vehicles_count": 6}, "simulation_frequency": 15}
    config = pilot_env_config(base)
    assert base == {
        "duration": 12,
        "observation": {"vehicles_count": 6},
        "simulation_frequency": 15,
    }
    assert config["duration"] == 12 and config["policy_frequency"] == 5
    assert config["action"]["type"] == "ContinuousAction"
    obs = config["observation"]
    assert obs["type"] == "Kinematics" and not obs["absolute"] and not obs["normalize"]
    assert {"lat_off", "ang_off", "vx", "vy", "heading"} <= set(obs["features"])
    assert obs["vehicles_count"] == 6


def test_builtin_policy_names() -> None:
    assert {"pilot", "lane-keeping"} <= set(BUILTIN_POLICIES)
    assert isinstance(make_policy("pilot"), PilotController)
    assert isinstance(make_policy("lane-keeping"), LaneKeepingController)


def test_pilot_rejects_meta_actions() -> None:
    env = gym.make("highway-fast-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="pilot_env_config"):
        PilotController().reset(env, 0)


def test_true_body_motion_closed_form() -> None:
    """Kinematic bicycle: slip atan(tan(delta) / 2) at the centre, yaw rate v sin(beta) / 2.5."""
    env = gym.make("highway-fast-v0", config=PILOT_CONFIG)
    env.reset(seed=1)
    env.step(np.array([0.0, 0.3], dtype=np.float32))
    vehicle = env.unwrapped.vehicle
    beta = math.atan(0.5 * math.tan(vehicle.action["steering"]))
    features = true_body_motion(env)
    assert features["slip_angle"] == pytest.approx(-beta)  # ISO: y left, highway-env: y down
    assert features["yaw_rate"] == pytest.approx(-vehicle.speed * math.sin(beta) / 2.5)
    assert math.hypot(features["vx_body"], features["vy_body"]) == pytest.approx(vehicle.speed)
    assert body_motion_features([0.1, 10.0, -0.25], 2.5)["vy_body"] == pytest.approx(0.0)
    probe = probe_step(env)
    lat = vehicle.lane.local_coordinates(vehicle.position)[1]
    assert probe["lateral_offset"] == pytest.approx(lat)
    assert probe["speed"] == vehicle.speed and probe["on_road"] == 1.0


# ---------------------------------------------------------------------- driving


@pytest.fixture(scope="module")
def pilot_truth() -> dict[str, float]:
    env = EgoRowFeatures(gym.make("highway-fast-v0", config=PILOT_CONFIG))
    return drive(env, PilotController(), seeds=(3, 4))


def test_pilot_drives_well_on_the_truth(pilot_truth) -> None:
    assert pilot_truth["collisions"] == 0.0
    assert pilot_truth["offroad_fraction"] == 0.0
    # the lane changes move the car 4 m: it crosses the marking, and stays centred otherwise
    assert pilot_truth["lane_departures"] >= 1.0
    assert pilot_truth["lateral_error_rms"] < 0.8
    assert pilot_truth["speed_error_rms"] < 6.0


def test_pilot_without_motion_features_still_drives() -> None:
    env = gym.make("highway-fast-v0", config=PILOT_CONFIG)
    result = drive(env, PilotController(), seeds=(3,))
    assert result["collisions"] == 0.0 and result["max_abs_offset"] < 2.5


@pytest.mark.parametrize(
    ("bias", "scale", "metric"),
    [
        ({"slip_angle": 0.04}, None, "lateral_error_rms"),
        ({"yaw_rate": 0.1}, None, "lateral_error_rms"),
        (None, {"vx_body": 0.9, "vy_body": 0.9}, "speed_error_rms"),
        (None, {"vx_body": 1.1, "vy_body": 1.1}, "speed_error_rms"),
    ],
)
def test_pilot_is_sensitive_to_ego_motion_errors(pilot_truth, bias, scale, metric) -> None:
    env = EgoRowFeatures(gym.make("highway-fast-v0", config=PILOT_CONFIG), bias=bias, scale=scale)
    biased = drive(env, PilotController(), seeds=(3, 4))
    # material: at least +25 % (issue 13's threshold for lateral error)
    assert biased[metric] > 1.25 * pilot_truth[metric], (biased[metric], pilot_truth[metric])


@pytest.fixture(scope="module")
def lane_keeping_truth() -> dict[str, float]:
    env = gym.make("lane-keeping-v0")
    skip = int(LaneKeepingController.SETTLE_TIME * 10)
    return drive(env, LaneKeepingController(), seeds=(0, 1), skip_steps=skip, max_steps=200)


def test_lane_keeping_follows_the_sine_lane(lane_keeping_truth) -> None:
    assert lane_keeping_truth["lateral_error_rms"] < 0.2  # m, 10 m wide lane
    assert lane_keeping_truth["max_abs_offset"] < 0.6


@pytest.mark.parametrize(("lateral_speed", "yaw_rate"), [(0.7, 0.0), (0.0, 0.3)])
def test_lane_keeping_is_sensitive_to_ego_motion_errors(
    lane_keeping_truth, lateral_speed, yaw_rate
) -> None:
    # 0.7 m/s: the lateral-speed error of a 0.08 rad mounting-yaw error at 8.3 m/s
    env = BiasedLaneKeepingState(gym.make("lane-keeping-v0"), lateral_speed, yaw_rate)
    skip = int(LaneKeepingController.SETTLE_TIME * 10)
    biased = drive(env, LaneKeepingController(), seeds=(0, 1), skip_steps=skip, max_steps=200)
    truth = lane_keeping_truth["lateral_error_rms"]
    assert biased["lateral_error_rms"] > 1.25 * truth, (biased["lateral_error_rms"], truth)


def test_pilot_decodes_normalised_observations_exactly() -> None:
    readings = []
    for normalize in (False, True):
        config = pilot_env_config({"vehicles_count": 8})
        config["observation"]["normalize"] = normalize
        env = gym.make("highway-fast-v0", config=config)
        obs, _ = env.reset(seed=5)
        pilot = PilotController()
        pilot.reset(env, 5)
        readings.append(pilot._ego_and_others(obs))
    (ego_raw, others_raw), (ego_norm, others_norm) = readings
    for key in ("vx", "vy", "lat_off", "ang_off", "heading"):
        assert ego_norm[key] == pytest.approx(ego_raw[key], abs=1e-3)
    for key in ("x", "y", "vx"):
        np.testing.assert_allclose(others_norm[key], others_raw[key], atol=1e-2)


def test_probe_lead_gap_by_hand() -> None:
    env = gym.make("highway-fast-v0", config=PILOT_CONFIG)
    env.reset(seed=0)
    base = env.unwrapped
    ego = base.vehicle
    lane = base.road.network.get_lane(ego.lane_index)
    s, _ = lane.local_coordinates(ego.position)
    lead = Vehicle(base.road, lane.position(s + 30.0, 0.0), lane.heading_at(s + 30.0), 17.0)
    base.road.vehicles = [ego, lead]
    probe = probe_step(env)
    assert probe["lead_gap"] == pytest.approx(30.0 - 5.0)  # bumper to bumper, 5 m cars
    assert probe["lead_speed"] == 17.0
    base.road.vehicles = [ego]
    assert math.isnan(probe_step(env)["lead_gap"])
