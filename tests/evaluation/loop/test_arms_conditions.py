"""The blind arm and the driving conditions (issue 19).

* On highway-env's kinematic car without conditions the pilot's own model predicts its
  motion exactly, so the blind arm must drive as the truth arm does (to rounding);
* each preset contains something no model predicts, so under it the arms differ, and its
  effect on the env is what the docs say (camera dropouts, gusts, understeer patches).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from radar_ego_env.evaluation import RunSettings, evaluate
from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy
from radar_ego_env.evaluation.conditions import CONDITION_PRESETS, parse_conditions
from radar_ego_env.evaluation.loop.closed_loop import check_arms
from radar_ego_env.evaluation.loop.rollout import check_conditions, make_env, run_episode

PILOT = configure_for_policy(
    RunSettings(
        "RadarEgo/highway-fast-v0",
        policy="pilot",
        config={"duration": 9, "vehicles_count": 6},
    )
)


def test_blind_drives_as_the_truth_without_conditions() -> None:
    truth = run_episode(PILOT, seed=4, mode="truth")
    blind = run_episode(PILOT, seed=4, mode="blind")
    assert truth.steps == blind.steps > 40
    assert truth.control["steering_rms"] > 1e-3  # the lane change steers
    for key in ("lateral_error_rms", "steering_rms", "speed_error_rms", "acceleration_rms"):
        assert blind.control[key] == pytest.approx(truth.control[key], rel=1e-6, abs=1e-9), key
    assert blind.episode_return == pytest.approx(truth.episode_return, rel=1e-9)


def test_under_lane_dropout_the_blind_arm_drives_otherwise() -> None:
    settings = replace(PILOT, conditions=("lane-dropout",))
    truth = run_episode(settings, seed=4, mode="truth")
    blind = run_episode(settings, seed=4, mode="blind")
    # through the dropout (5-8 s) the blind pilot dead-reckons on its model, not the gusts
    assert abs(blind.control["lateral_error_rms"] - truth.control["lateral_error_rms"]) > 1e-3


def _drive(settings: RunSettings, steps: int, action: np.ndarray) -> list[tuple]:
    env = make_env(settings, "truth")
    try:
        obs, info = env.reset(seed=2)
        rows = []
        for _ in range(steps):
            obs, _, terminated, truncated, info = env.step(action)
            rows.append((obs, info))
            if terminated or truncated:
                break
        return rows
    finally:
        env.close()


def test_lane_dropout_hides_the_camera_and_blows_gusts() -> None:
    settings = replace(PILOT, conditions=("lane-dropout",))
    features = settings.config["observation"]["features"]
    lat, ang = features.index("lat_off"), features.index("ang_off")
    steer = 0.01  # rad commanded
    action = np.array([0.0, steer / (math.pi / 6)], dtype=np.float32)
    rows = _drive(settings, 45, action)  # 9 s at 5 Hz: the first dropout starts at 5 s
    camera = np.array([info["control"]["lane_camera"] for _, info in rows])
    hidden = np.array([np.isnan(obs[0, lat]) and np.isnan(obs[0, ang]) for obs, _ in rows])
    assert np.array_equal(hidden, camera == 0)
    t = (np.arange(len(rows)) + 1) * 0.2
    assert camera[t < 4.99].all() and not camera[(t > 5.01) & (t < 7.99)].any()
    for obs, info in rows:  # the other columns stay
        assert np.isfinite(obs[0, features.index("x")])
        applied = info["control"]["steering"]
        gust = info["conditions"]["steering_offset"]
        assert abs(gust) <= CONDITION_PRESETS["lane-dropout"]["gust_amplitude"] + 1e-12
        assert applied == pytest.approx(steer + gust, abs=1e-6)
    gusts = [info["conditions"]["steering_offset"] for _, info in rows]
    assert np.ptp(gusts) > 1e-3  # it varies


def test_low_friction_patches_halve_the_steering() -> None:
    settings = replace(PILOT, conditions=("low-friction",))
    steer = 0.02
    action = np.array([0.0, steer / (math.pi / 6)], dtype=np.float32)
    rows = _drive(settings, 45, action)
    factors = np.array([info["conditions"]["steering_factor"] for _, info in rows])
    assert set(np.round(factors, 9)) <= {0.5, 1.0} and (factors == 0.5).any()
    for (_, info), factor in zip(rows, factors, strict=True):
        assert info["control"]["steering"] == pytest.approx(factor * steer, abs=1e-6)


def test_curves_need_a_curved_road_and_presets_are_checked() -> None:
    with pytest.raises(ValueError, match="curved lanes"):
        check_conditions(replace(PILOT, conditions=("curves",)))
    racetrack = configure_for_policy(
        RunSettings("RadarEgo/racetrack-v1", policy="pilot", conditions=("curves",))
    )
    check_conditions(racetrack)  # curved lanes: accepted
    with pytest.raises(ValueError, match="unknown condition 'ice'; presets: lane-dropout"):
        parse_conditions("lane-dropout,ice")
    assert parse_conditions("low-friction, lane-dropout") == ("lane-dropout", "low-friction")
    lane_keeping = RunSettings(
        "RadarEgo/lane-keeping-v0", policy="lane-keeping", conditions=("lane-dropout",)
    )
    with pytest.raises(ValueError, match="Kinematics observation"):
        check_conditions(lane_keeping)


def test_arms_are_checked_before_any_work() -> None:
    assert check_arms(["blind", "truth", "radar"], "pilot") == ("truth", "radar", "blind")
    with pytest.raises(ValueError, match="model of its own motion"):
        check_arms(["truth", "radar", "blind"], "controller")
    with pytest.raises(ValueError, match="truth and radar"):
        check_arms(["radar", "blind"], "pilot")
    with pytest.raises(ValueError, match="unknown arm"):
        evaluate(PILOT, episodes=1, progress=False, arms=("truth", "radar", "wind"))


def test_three_arms_write_value_and_verdict() -> None:
    settings = replace(PILOT, config={**PILOT.config, "duration": 3})
    result = evaluate(
        settings, episodes=2, seed=1, progress=False, arms=("truth", "radar", "blind")
    )
    metrics = result.metrics
    assert {"blind", "value", "truth_value", "verdict", "episodes"} <= set(metrics)
    entry = metrics["value"]["lateral_error_rms"]
    assert {"mean", "ci95", "margin", "materiality", "verdict"} <= set(entry)
    # value = blind - radar, episode by episode
    rows = metrics["episodes"]
    by_hand = np.mean(
        [r["blind"]["lateral_error_rms"] - r["radar"]["lateral_error_rms"] for r in rows]
    )
    assert entry["mean"] == pytest.approx(by_hand)
    assert metrics["verdict"]["verdict"] in (
        "equivalent",
        "degraded",
        "worse_than_blind",
        "inconclusive",
    )
    assert metrics["blind"]["catastrophic_episodes"] == 0


def test_the_rl_zoo_hyperparameters_build_their_env() -> None:
    """The shipped rl-zoo3 file: its env_kwargs and env_wrapper make a working env."""
    from importlib import resources

    import gymnasium as gym
    import yaml

    import radar_ego_env  # noqa: F401  (registers the RadarEgo ids, as --gym-packages does)
    from radar_ego_env.evaluation.conditions import DrivingConditions

    text = resources.files("radar_ego_env.evaluation.training").joinpath("hyperparams/ppo.yml")
    hyperparams = yaml.safe_load(text.read_text())
    ((env_id, entry),) = hyperparams.items()
    ((wrapper, kwargs),) = entry["env_wrapper"][0].items()
    assert wrapper == "radar_ego_env.evaluation.conditions.DrivingConditions"
    kwargs_env = dict(entry["env_kwargs"])
    kwargs_env["config"] = {**kwargs_env["config"], "duration": 6}
    env = DrivingConditions(gym.make(env_id, **kwargs_env), **kwargs)
    try:
        obs, _ = env.reset(seed=0)
        for _ in range(30):  # into the first dropout (5 s at 5 Hz)
            obs, *_ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs))  # dropout_fill: no NaN for a network
    finally:
        env.close()
