"""Tests of EgoMotionObservation against independent references.

References: the base env's own observation written with the true motion
(``TrueEgoMotionObservation``: noise-free radar, the estimate is exact), the simulator's
true state written out from highway-env's kinematic model, closed forms for the held
covariance and for a mounting-yaw error.
"""

from __future__ import annotations

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.envs.registration import load_env_creator

from radar_ego_env.envs import base_env_ids
from radar_ego_env.kinematics import body_centre_speed, euler_step_iso
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor, TrueEgoMotionObservation

NOISE_FREE = {
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0,
}
#: Equality with highway-env's own values needs a cycle of all radars at every sub-step's
#: end, where highway-env's state is: synchronous radars. Under the default ``"async"``
#: timing each cycle is one radar's at its own time, so the published estimate is up to a
#: radar period (77 ms) old and dead reckoning interpolates between cycles.
NOISE_FREE_SYNC = {**NOISE_FREE, "timing": "substep"}
ACTIONS = (1, 0, 3, 2, 1)  # idle, lane left, faster, lane right, idle


def make_pair(
    env_id: str = "highway-fast-v0", config: dict | None = None, truth: bool = False, **wrapper
):
    """(wrapped env, plain base env) built alike; ``truth``: the plain env observes the
    true motion through the same writer (``TrueEgoMotionObservation``)."""
    config = {"vehicles_count": 3, **(config or {})}
    radar = wrapper.pop("radar", None)
    faults = wrapper.pop("faults", None)
    base = gym.make(env_id, config=config).unwrapped
    plain = gym.make(env_id, config=config).unwrapped
    if truth:
        plain = TrueEgoMotionObservation(plain, ego_motion=wrapper.get("ego_motion"))
    env = EgoMotionObservation(RadarSensor(base, radar=radar, faults=faults), **wrapper)
    return env, plain


def column(env: gym.Env, name: str) -> int:
    return env.unwrapped.observation_type.features.index(name)


def test_noise_free_velocity_mode_reproduces_the_truth_observation() -> None:
    # synchronous radars (NOISE_FREE_SYNC): between sub-steps the truth is highway-env's
    # segment motion, which steps at every sub-step; an unsynchronised cycle's estimate
    # is of the segment it lies in, not of the state at the step's end
    env, plain = make_pair(radar=NOISE_FREE_SYNC, truth=True)
    obs, info = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    np.testing.assert_allclose(obs, base_obs, atol=1e-5)
    for action in ACTIONS:
        obs, *_, info = env.step(action)
        base_obs, *_ = plain.step(action)
        assert info["ego_motion"]["valid"] and not info["ego_motion"]["held"]
        np.testing.assert_array_equal(obs[1:], base_obs[1:])  # other vehicles untouched
        np.testing.assert_allclose(obs[0], base_obs[0], atol=1e-5)
        np.testing.assert_allclose(
            info["ego_motion"]["estimate"], info["ego_motion"]["truth"], atol=1e-6
        )


@pytest.mark.xfail(
    strict=True,
    reason="issue 18.4: between sub-steps the truth is now highway-env's segment motion, "
    "whose yaw rate steps by up to 1.5 rad/s at every 0.2 s sub-step of a highway-fast "
    "lane change; the asynchronous filter loses track there (seed 1: 57 % of the cycles "
    "valid in the lane change to the right, vx 1.2-1.3 m/s off at a step's end, beyond 6 "
    "reported stds). The tracker's process model must follow these steps (owner: the "
    "tracker rewrite).",
)
def test_noisy_estimate_changes_only_the_ego_velocity() -> None:
    env, plain = make_pair()
    env.reset(seed=1)
    plain.reset(seed=1)
    vx, vy = column(env, "vx"), column(env, "vy")
    for action in ACTIONS:
        obs, *_, info = env.step(action)
        base_obs, *_ = plain.step(action)
        np.testing.assert_array_equal(obs[1:], base_obs[1:])
        keep = [i for i in range(obs.shape[1]) if i not in (vx, vy)]
        np.testing.assert_array_equal(obs[0, keep], base_obs[0, keep])
        # the difference is the estimation error: within 6 reported stds (normalised by 80)
        std_v = np.sqrt(info["ego_motion"]["covariance"][1, 1]) + 1e-3
        assert abs(obs[0, vx] - base_obs[0, vx]) * 80 < 6 * std_v + 0.05


def test_unnormalised_absolute_features_match_the_true_kinematics() -> None:
    observation = {
        "type": "Kinematics",
        "normalize": False,
        "absolute": True,
        "features": ["presence", "x", "y", "vx", "vy", "heading"],
    }
    env, _ = make_pair(config={"observation": observation}, radar=NOISE_FREE_SYNC)
    env.reset(seed=2)
    for action in ACTIONS:
        obs, *_ = env.step(action)
        vehicle = env.unwrapped.vehicle
        # highway-env's kinematic bicycle (Vehicle.step): the centre moves with speed in the
        # direction heading + beta, beta = arctan(tan(steering) / 2) (its to_dict drops beta)
        beta = np.arctan(0.5 * np.tan(vehicle.action["steering"]))
        direction = vehicle.heading + beta
        expected = vehicle.speed * np.array([np.cos(direction), np.sin(direction)])
        np.testing.assert_allclose(obs[0, 3:5], expected, atol=1e-4)
        np.testing.assert_allclose(
            obs[0, [1, 2, 5]], [*vehicle.position, vehicle.heading], atol=1e-3
        )


def test_odometry_mode_tracks_the_pose() -> None:
    observation = {"type": "Kinematics", "normalize": False, "features": ["x", "y", "heading"]}
    env, _ = make_pair(
        config={"observation": observation}, radar=NOISE_FREE_SYNC, ego_motion={"mode": "odometry"}
    )
    obs, _ = env.reset(seed=0)
    vehicle = env.unwrapped.vehicle
    start = vehicle.position.copy()
    np.testing.assert_allclose(obs[0], [*vehicle.position, vehicle.heading], atol=1e-4)
    headings = []
    for action in (1, 0, 3, 2, 4, 1):
        obs, *_, info = env.step(action)
        assert not vehicle.crashed  # a collision displaces the car: invisible to a radar
        truth = np.array([*vehicle.position, vehicle.heading])
        headings.append(vehicle.heading)
        # Noise-free radar: dead reckoning reproduces highway-env's Euler integration.
        np.testing.assert_allclose(info["ego_motion"]["pose"], truth, atol=1e-6)
        np.testing.assert_allclose(obs[0], truth, rtol=1e-6, atol=1e-4)  # float32 obs
    assert np.linalg.norm(vehicle.position - start) > 100 and np.ptp(headings) > 0.01


def test_parking_goal_observation() -> None:
    env, plain = make_pair("parking-v0", config={}, radar=NOISE_FREE_SYNC, truth=True)
    obs, _ = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    action = np.array([0.6, 0.3], dtype=np.float32)
    for _ in range(3):
        obs, *_ = env.step(action)
        base_obs, *_ = plain.step(action)
        np.testing.assert_array_equal(obs["desired_goal"], base_obs["desired_goal"])
        np.testing.assert_allclose(obs["observation"], base_obs["observation"], atol=1e-5)
        np.testing.assert_allclose(obs["achieved_goal"], obs["observation"])
    assert callable(env.compute_reward)


def test_extra_features_kinematics_columns() -> None:
    env, _ = make_pair(ego_motion={"extra_features": ["yaw_rate", "std", "valid"]})
    assert env.observation_space.shape == (5, 5 + 5)
    obs, _ = env.reset(seed=4)
    for action in ACTIONS[:3]:
        obs, *_, info = env.step(action)
        assert obs in env.observation_space
        em = info["ego_motion"]
        np.testing.assert_allclose(obs[0, 5], em["estimate"][0], rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(obs[0, 6:9], np.sqrt(np.diag(em["covariance"])), rtol=1e-6)
        assert obs[0, 9] == 1.0
        np.testing.assert_array_equal(obs[1:, 5:], 0.0)


def test_extra_features_dict_for_other_observation_types() -> None:
    env, plain = make_pair("racetrack-v1", ego_motion={"extra_features": ["yaw_rate"]})
    assert isinstance(env.observation_space, spaces.Dict)
    assert env.observation_space["observation"] == plain.observation_space
    obs, _ = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    np.testing.assert_array_equal(obs["observation"], base_obs)
    assert obs in env.observation_space


def test_invalid_cycles_hold_the_last_estimate_with_growing_covariance() -> None:
    # synchronous radars: the wrapper's own hold rule, one held cycle per sub-step (the
    # asynchronous filter holds its prediction: the test below)
    hold_noise = np.array([0.5, 3.0, 1.0])
    env, _ = make_pair(radar={"timing": "substep"}, ego_motion={"hold_noise": hold_noise.tolist()})
    env.reset(seed=5)
    _, *_, info = env.step(1)
    assert info["ego_motion"]["valid"]
    before = info["ego_motion"]
    env.get_wrapper_attr("set_faults")({"dropout_sensors": [0, 1, 2, 3]})  # all radars down
    dt = 1.0 / env.unwrapped.config["simulation_frequency"]
    cycles = env.unwrapped.config["simulation_frequency"]
    for k in (1, 2):
        obs, *_, info = env.step(1)
        em = info["ego_motion"]
        assert not em["valid"] and em["held"] and em["hold_cycles"] == k * cycles
        assert em["sensors_down"] == [0, 1, 2, 3] and em["reason"] != "ok"
        np.testing.assert_array_equal(em["estimate"], before["estimate"])
        expected = before["covariance"] + np.diag(hold_noise**2) * dt * k * cycles
        np.testing.assert_allclose(em["covariance"], expected, rtol=1e-12)
        assert obs in env.observation_space
    env.get_wrapper_attr("set_faults")({"dropout_sensors": []})
    _, *_, info = env.step(1)
    assert info["ego_motion"]["valid"] and info["ego_motion"]["hold_cycles"] == 0


def test_the_default_async_filter_holds_its_prediction_while_all_radars_are_down() -> None:
    env, _ = make_pair()
    env.reset(seed=5)
    _, *_, info = env.step(1)
    assert info["radar"]["timing"] == "async" and info["ego_motion"]["valid"]
    before = info["ego_motion"]
    env.get_wrapper_attr("set_faults")({"dropout_sensors": [0, 1, 2, 3]})  # all radars down
    held_cycles, variances = 0, [np.diag(before["covariance"])]
    for _ in range(2):
        obs, *_, info = env.step(1)
        em = info["ego_motion"]
        held_cycles += len(info["radar"]["cycles"])
        assert not em["valid"] and em["held"] and em["hold_cycles"] == held_cycles
        assert em["sensors_down"] == [0, 1, 2, 3] and em["reason"] != "ok"
        assert not np.any(em["cycles"].valid)
        variances.append(np.diag(em["covariance"]))
        assert np.all(np.isfinite(em["estimate"])) and obs in env.observation_space
    # the prediction's uncertainty only grows (yaw rate and vx; vy too in 3 DOF)
    assert np.all(np.diff(variances, axis=0) > 0)
    env.get_wrapper_attr("set_faults")({"dropout_sensors": []})
    _, *_, info = env.step(1)
    assert info["ego_motion"]["valid"] and info["ego_motion"]["hold_cycles"] == 0


def test_mount_yaw_error_rotates_the_estimated_velocity() -> None:
    # All radars turned by eps: on a straight drive (yaw rate 0) the data fit exactly the
    # velocity rotated by -eps: vx' = v cos(eps), vy' = -v sin(eps), yaw rate 0.
    eps = 0.02
    env, _ = make_pair(radar=NOISE_FREE, faults={"mount_yaw_error": eps})
    env.reset(seed=6)
    _, *_, info = env.step(1)
    em = info["ego_motion"]
    assert abs(em["truth"][0]) < 1e-12
    speed = em["truth"][1]
    np.testing.assert_allclose(
        em["estimate"], [0.0, speed * np.cos(eps), -speed * np.sin(eps)], atol=1e-6
    )


def test_stationary_mask_in_radar_info() -> None:
    env, _ = make_pair(radar=NOISE_FREE)
    env.reset(seed=7)
    _, *_, info = env.step(1)
    radar = info["radar"]
    stationary = radar["stationary"]
    label = radar["truth"][-1].label
    assert stationary.dtype == bool and stationary.shape == label.shape
    assert np.all(stationary[label == 0])  # exact data: every post is an inlier


def test_rigid_body_helpers() -> None:
    # the centre, 2.5 m ahead of the rear axle: (vx, vy + omega * 2.5)
    assert body_centre_speed(np.array([0.4, 3.0, -1.0]), 2.5) == pytest.approx(np.hypot(3, 0))
    assert body_centre_speed(np.array([0.0, -2.0, 0.0]), 2.5) == pytest.approx(-2.0)
    # pure yaw rate 0.1 rad/s, vx 10: the centre moves at (10, 0.25) ISO; world y is down
    pose = euler_step_iso(np.array([0.0, 0.0, 0.0]), np.array([0.1, 10.0, 0.0]), 0.1, 2.5)
    np.testing.assert_allclose(pose * [1, -1, -1], [1.0, -0.025, -0.01])  # in world axes


def test_a_missing_radar_sensor_is_a_clear_error() -> None:
    base = gym.make("highway-fast-v0", config={"vehicles_count": 2}).unwrapped
    with pytest.raises(ValueError, match="wrap the env in RadarSensor"):
        EgoMotionObservation(base)
    env = EgoMotionObservation(RadarSensor(base))
    assert isinstance(env.env, RadarSensor)
    _, info = env.reset(seed=0)
    assert "ego_motion" in info and "radar" in info


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"estimator": {"bogus": 1}}, "unknown estimator keys"),
        ({"estimator": {"dof": 4}}, "dof"),
        ({"ego_motion": {"bogus": 1}}, "unknown ego_motion keys"),
        ({"ego_motion": {"mode": "gps"}}, "mode"),
        ({"ego_motion": {"extra_features": ["speed"]}}, "unknown extra feature"),
        ({"ego_motion": {"hold_noise": [1.0, -1.0, 0.0]}}, "hold_noise"),
    ],
)
def test_bad_settings_raise(kwargs: dict, match: str) -> None:
    base = gym.make("highway-fast-v0", config={"vehicles_count": 2}).unwrapped
    with pytest.raises(ValueError, match=match):
        EgoMotionObservation(RadarSensor(base), **kwargs)


def test_lane_keeping_state_gets_the_estimated_lateral_speed_and_yaw_rate() -> None:
    # BicycleVehicle with tyre slip; the env's own state noise off so the base obs is exact.
    config = {"state_noise": 0.0, "derivative_noise": 0.0}
    env, plain = make_pair("lane-keeping-v0", config=config, radar=NOISE_FREE_SYNC)
    obs, _ = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    np.testing.assert_allclose(obs["state"], base_obs["state"], atol=1e-6)
    for steering in (0.3, -0.2, 0.1, 0.0):
        action = np.array([steering], dtype=np.float32)
        obs, *_ = env.step(action)
        base_obs, *_ = plain.step(action)
        assert abs(base_obs["state"][3, 0]) > 1e-4 or steering == 0.3  # it yaws
        np.testing.assert_allclose(obs["state"], base_obs["state"], atol=1e-6)
        # the derivative comes from the estimate too (highway-env's model at the estimate)
        np.testing.assert_allclose(obs["derivative"], base_obs["derivative"], atol=1e-6)


def kinematics_meta_action_ids() -> list[str]:
    """Discovered scenarios observing ``Kinematics``/``ExitObservation`` with meta actions."""
    ids = []
    for base_id in base_env_ids():
        config = load_env_creator(gym.spec(base_id).entry_point).default_config()
        observation, action = config["observation"]["type"], config["action"]["type"]
        if observation in ("Kinematics", "ExitObservation") and action == "DiscreteMetaAction":
            ids.append(base_id)
    return ids


@pytest.mark.parametrize("env_id", kinematics_meta_action_ids())
def test_noise_free_odometry_reproduces_the_base_observation(env_id: str) -> None:
    """Normalised, clipped, absolute/relative and exit-lane features all come out right."""
    env, plain = make_pair(
        env_id, radar=NOISE_FREE_SYNC, ego_motion={"mode": "odometry"}, truth=True
    )
    obs, _ = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    np.testing.assert_allclose(obs, base_obs, atol=1e-5)
    for _ in range(3):
        obs, *_ = env.step(1)
        base_obs, *_ = plain.step(1)
        assert not env.unwrapped.vehicle.crashed
        np.testing.assert_array_equal(obs[1:], base_obs[1:])
        np.testing.assert_allclose(obs[0], base_obs[0], atol=1e-5)


@pytest.mark.parametrize(
    ("observation", "extra"),
    [
        ({"type": "Kinematics", "features": ["presence", "x", "vx"], "vehicles_count": 4}, []),
        ({"type": "Kinematics", "features": ["x", "y", "vx", "vy", "heading"]}, ["std"]),
        ({"type": "OccupancyGrid"}, []),
        ({"type": "OccupancyGrid"}, ["yaw_rate"]),
    ],
)
def test_observation_space_follows_configure_and_reset(observation: dict, extra: list) -> None:
    """``env.unwrapped.configure({"observation": ...}); env.reset()``: spaces follow."""
    env = gym.make(
        "RadarEgo/highway-fast-v0",
        config={"vehicles_count": 3},
        ego_motion={"extra_features": extra},
    )
    plain = gym.make("highway-fast-v0", config={"vehicles_count": 3})
    for e in (env, plain):
        e.unwrapped.configure({"observation": observation})
    obs, _ = env.reset(seed=0)
    base_obs, _ = plain.reset(seed=0)
    assert obs in env.observation_space
    if not extra:
        assert env.observation_space == plain.observation_space
        assert np.shape(obs) == np.shape(base_obs)
    else:
        assert env.observation_space != plain.observation_space
    obs, *_ = env.step(env.action_space.sample())
    assert obs in env.observation_space
