"""Tests of the RadarSensor wrapper against independent references (closed forms, the base env)."""

from __future__ import annotations

import copy

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest
from highway_env.envs.highway_env import HighwayEnvFast

from radar_ego_env.highway import SubstepHook
from radar_ego_env.wrappers import RadarSensor

NOISE_FREE = {
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0,
}
SMALL = {"vehicles_count": 3}
#: One cycle of all radars at every sub-step's end (the default is each radar on its own
#: clock, tests/wrappers/test_async_radars.py): what the counts and the truth at the
#: step's end below are about.
SYNC = {"timing": "substep"}


class UserMadeEnv(HighwayEnvFast):
    """A user's own scenario: not registered anywhere."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({"lanes_count": 2, "vehicles_count": 2, "simulation_frequency": 6})
        return config


def base_env(**config) -> gym.Env:
    return gym.make("highway-fast-v0", config={**SMALL, **config}).unwrapped


def true_rear_axle_state(vehicle) -> np.ndarray:
    """(yaw_rate, vx, vy) of highway-env's kinematic car at its rear axle, ISO frame.

    Kinematic bicycle (highway_env.vehicle.kinematics.Vehicle.step): beta = arctan(tan(delta)/2),
    heading rate speed sin(beta) / (L/2); the rear axle moves along the heading at
    speed cos(beta); ISO yaw is minus highway-env's heading.
    """
    beta = np.arctan(0.5 * np.tan(vehicle.action["steering"]))
    heading_rate = vehicle.speed * np.sin(beta) / (vehicle.LENGTH / 2)
    return np.array([-heading_rate, vehicle.speed * np.cos(beta), 0.0])


def doppler_residual(radar: dict, state: np.ndarray, mounts: np.ndarray) -> np.ndarray:
    """-v_D - [omega (x sin th - y cos th) + vx cos th + vy sin th] (rigid body, written out)."""
    mount = mounts[radar["sensor"]]
    theta = mount[:, 2] + radar["azimuth"]
    omega, vx, vy = state
    predicted = (
        omega * (mount[:, 0] * np.sin(theta) - mount[:, 1] * np.cos(theta))
        + vx * np.cos(theta)
        + vy * np.sin(theta)
    )
    return -radar["radial_velocity"] - predicted


def test_one_cycle_per_simulation_substep() -> None:
    env = RadarSensor(base_env(simulation_frequency=6, policy_frequency=2), radar=SYNC)
    _, info = env.reset(seed=0)
    assert len(env.step_cycles) == 1 and info["radar"]["n_cycles"] == 1
    for _ in range(3):
        _, _, _, _, info = env.step(env.action_space.sample())
        assert len(env.step_cycles) == 3 == info["radar"]["n_cycles"]


def test_noise_free_stationary_detections_obey_doppler_at_the_final_substep() -> None:
    env = RadarSensor(base_env(), radar={**NOISE_FREE, **SYNC})
    env.reset(seed=1)
    for action in (0, 2, 3, 1):  # lane changes: non-zero steering and yaw rate
        _, _, _, _, info = env.step(action)
        radar = info["radar"]
        state = true_rear_axle_state(env.unwrapped.vehicle)
        np.testing.assert_allclose(radar["truth"][-1].ego_state, state, atol=1e-9)
        stationary = radar["truth"][-1].label == 0
        assert stationary.sum() >= 10
        sub = {
            k: np.asarray(radar[k])[stationary] for k in ("sensor", "azimuth", "radial_velocity")
        }
        np.testing.assert_allclose(doppler_residual(sub, state, radar["mounts"]), 0.0, atol=1e-9)


def test_info_layout_and_ranges() -> None:
    env = RadarSensor(base_env(), radar={"max_range": 60.0})
    _, info = env.reset(seed=2)
    _, _, _, _, info = env.step(1)
    radar = info["radar"]
    n = len(radar["sensor"])
    for key in ("azimuth", "range", "radial_velocity"):
        assert np.shape(radar[key]) == (n,)
    assert np.shape(radar["truth"][-1].label) == (n,)
    assert radar["mounts"].shape == (4, 3)
    assert set(np.unique(radar["truth"][-1].label)) <= {0, 1, 2}
    assert len(radar["truth"]) == len(radar["cycles"]) == radar["n_cycles"]
    assert not {"label", "ego_state", "true_poses"} & set(radar)  # truth only under "truth"
    assert np.all(np.abs(radar["azimuth"]) <= env.radar_config.fov + 5 * np.deg2rad(1.0))
    assert np.all(radar["range"] <= 60.0 + 1.0)
    assert dict(radar).keys() == radar.keys()  # behaves like a mapping


@pytest.mark.parametrize("make_base", [lambda: base_env(), lambda: UserMadeEnv()])
def test_traffic_is_exactly_the_base_envs(make_base) -> None:
    wrapped, plain = RadarSensor(make_base()), make_base()
    wrapped.reset(seed=4)
    plain.reset(seed=4)
    for action in (1, 3, 0, 1):
        wrapped.step(action)
        plain.step(action)
        a = np.array([[*v.position, v.heading, v.speed] for v in wrapped.unwrapped.road.vehicles])
        b = np.array([[*v.position, v.heading, v.speed] for v in plain.road.vehicles])
        np.testing.assert_array_equal(a, b)


def test_same_seed_same_radar_cycles_and_new_seed_new_noise() -> None:
    env = RadarSensor(base_env())

    def cycles(seed: int) -> list:
        _, info = env.reset(seed=seed)
        out = [info["radar"]]
        for action in (1, 1):
            out.append(env.step(action)[-1]["radar"])
        return out

    first, second, other = cycles(5), cycles(5), cycles(6)
    assert all(a == b for a, b in zip(first, second, strict=True))
    assert first[0] != other[0]


def test_dropout_removes_a_radar() -> None:
    env = RadarSensor(base_env(), faults={"dropout_sensors": [1]})
    env.reset(seed=0)
    for _ in range(2):
        _, _, _, _, info = env.step(1)
        assert not np.any(info["radar"]["sensor"] == 1)
        assert info["radar"]["sensors_down"] == [1]
        assert all(not np.any(c.sensor == 1) for c in env.step_cycles)


def test_intermittent_dropout_rate() -> None:
    env = RadarSensor(
        base_env(), radar=SYNC, faults={"dropout_sensors": [0], "dropout_probability": 0.5}
    )
    env.reset(seed=0)
    down = 0
    n = 0
    for _ in range(8):
        env.step(1)
        for cycle in env.step_cycles:
            down += not np.any(cycle.sensor == 0)
            n += 1
    # Binomial(40, 0.5) (radar 0 always sees posts on a highway): 5 sigma is +-16.
    assert n == 40 and abs(down - 20) <= 16


def test_clutter_burst() -> None:
    env = RadarSensor(
        base_env(),
        radar={**NOISE_FREE, "max_range": 50.0},
        faults={"clutter_burst_probability": 1.0, "clutter_burst_size": 30},
    )
    env.reset(seed=0)
    _, _, _, _, info = env.step(1)
    radar = info["radar"]
    clutter = radar["truth"][-1].label == 2
    assert clutter.sum() == 30  # the scene itself makes none (clutter_per_scan 0)
    assert np.all(np.abs(radar["azimuth"][clutter]) <= env.radar_config.fov)
    assert np.all((radar["range"][clutter] > 0) & (radar["range"][clutter] <= 50.0))


def test_mount_yaw_error_reports_nominal_mounts() -> None:
    error = np.array([0.05, 0.0, 0.0, 0.0])
    env = RadarSensor(base_env(), radar=NOISE_FREE, faults={"mount_yaw_error": error})
    env.reset(seed=1)
    _, _, _, _, info = env.step(1)
    radar = info["radar"]
    np.testing.assert_array_equal(radar["mounts"], env.mounts)  # what the estimator believes
    state = radar["truth"][-1].ego_state
    keys = ("sensor", "azimuth", "radial_velocity")
    sub = {k: np.asarray(radar[k])[radar["truth"][-1].label == 0] for k in keys}
    true_mounts = env.mounts.copy()
    true_mounts[:, 2] += error
    np.testing.assert_allclose(doppler_residual(sub, state, true_mounts), 0.0, atol=1e-9)
    residual = doppler_residual(sub, state, env.mounts)
    assert np.all(np.abs(residual[sub["sensor"] == 0]) > 1e-4)  # the rotated radar is off
    np.testing.assert_allclose(residual[sub["sensor"] != 0], 0.0, atol=1e-9)


def test_deepcopy_steps_alike() -> None:
    env = RadarSensor(base_env())
    env.reset(seed=3)
    env.step(1)
    clone = copy.deepcopy(env)
    a, b = env.step(2), clone.step(2)
    assert a[-1]["radar"] == b[-1]["radar"]
    assert SubstepHook.callback_of(clone).__self__ is clone


@pytest.mark.parametrize(
    ("faults", "match"),
    [
        ({"bogus": 1}, "unknown fault keys"),
        ({"dropout_sensors": [7]}, "radar indices"),
        ({"dropout_probability": 1.5}, "probability"),
        ({"clutter_burst_size": -1}, "clutter_burst_size"),
        ({"mount_yaw_error": [0.1, 0.2]}, "one angle per radar"),
    ],
)
def test_bad_faults_raise(faults: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RadarSensor(base_env(), faults=faults)


def test_bad_radar_and_env_raise() -> None:
    with pytest.raises(ValueError, match="unknown radar config"):
        RadarSensor(base_env(), radar={"bogus": 1})
    with pytest.raises(ValueError, match="highway-env"):
        RadarSensor(gym.make("CartPole-v1"))


def test_reattaches_after_a_reset_behind_its_back() -> None:
    env = RadarSensor(base_env(simulation_frequency=6, policy_frequency=2), radar=SYNC)
    env.reset(seed=0)
    env.unwrapped.reset(seed=1)  # rebuilds the road without the wrapper knowing
    _, _, _, _, info = env.step(1)
    assert len(env.step_cycles) == 3
    np.testing.assert_allclose(
        info["radar"]["truth"][-1].ego_state, true_rear_axle_state(env.unwrapped.vehicle), atol=1e-9
    )
