"""The pilot's steering-effectiveness (understeer) estimate, against closed forms and the car.

* the inverse model against highway-env's own ``Vehicle`` (an independent integration);
* the recursive estimate against its closed form for a constant sample, and its gate;
* in the loop on racetrack's curves with 20 % understeer: the pilot on the true ego motion
  estimates ``k = 0.8`` in the curves and drives better than blind, while the blind pilot
  has no estimate and reads no measured motion at all.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from highway_env.road.lane import StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from radar_ego_env.evaluation import RunSettings
from radar_ego_env.evaluation.agents.blind import blind_policy
from radar_ego_env.evaluation.agents.controllers import PilotController
from radar_ego_env.evaluation.agents.pilot_model import (
    VEHICLE_LENGTH,
    SteeringEffectivenessEstimator,
    delivered_steering,
    kinematic_heading_rate,
)
from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy
from radar_ego_env.evaluation.loop.rollout import make_env

CURVES = configure_for_policy(
    RunSettings(
        "RadarEgo/racetrack-v1",
        policy="pilot",
        config={"duration": 12, "terminate_off_road": False},
        conditions=("curves",),
        target_speed=10.0,
    )
)


@pytest.mark.parametrize("steering", [-0.4, -0.05, 0.01, 0.3])
def test_heading_rate_and_its_inverse_match_highway_env(steering: float) -> None:
    network = RoadNetwork()
    network.add_lane("a", "b", StraightLane([0.0, 0.0], [1000.0, 0.0]))
    vehicle = Vehicle(Road(network=network), [0.0, 0.0], heading=0.0, speed=10.0)
    vehicle.act({"steering": steering, "acceleration": 0.0})
    vehicle.step(0.01)
    rate = vehicle.heading / 0.01  # highway-env's own integration of its bicycle
    assert kinematic_heading_rate(steering, 10.0) == pytest.approx(rate, rel=1e-9)
    assert delivered_steering(rate, 10.0) == pytest.approx(steering, rel=1e-9)


def test_the_estimate_follows_its_closed_form_and_converges_to_the_factor() -> None:
    k_true, applied, speed, dt = 0.8, 0.2, 10.0, 0.2
    estimator = SteeringEffectivenessEstimator()
    rate = kinematic_heading_rate(k_true * applied, speed)  # the car delivers k delta
    weight = (speed / (estimator.yaw_rate_sigma * VEHICLE_LENGTH)) ** 2
    prior = 1.0 / 0.5**2
    lam = 1.0 / (1.0 + dt)  # tau = 1 s
    for n in range(1, 41):
        k = estimator.update(rate, speed, applied, dt)
        s_aa = weight * applied**2 * (1.0 - lam**n) / (1.0 - lam)
        assert k == pytest.approx((k_true * s_aa + prior) / (s_aa + prior), rel=1e-12)
    assert k == pytest.approx(k_true, abs=0.01)  # the prior's pull is one per cent here
    for m in range(1, 41):  # no usable measurement: it forgets toward the prior k = 1
        k = estimator.hold(dt)
        held = s_aa * lam**m
        assert k == pytest.approx((k_true * held + prior) / (held + prior), rel=1e-12)
    assert k > 0.98


def test_small_steering_does_not_move_the_estimate() -> None:
    # below 2 sigma of predicted heading rate (0.1 rad/s) a sample is no evidence on k:
    # a gust or a yaw-rate bias at nearly straight steering must not read as understeer
    estimator = SteeringEffectivenessEstimator()
    for _ in range(20):
        assert estimator.update(kinematic_heading_rate(0.03, 20.0), 20.0, 0.01, 0.2) == 1.0
    with pytest.raises(ValueError, match="time_constant"):
        SteeringEffectivenessEstimator(time_constant=0.0)
    with pytest.raises(ValueError, match="bounds"):
        SteeringEffectivenessEstimator(bounds=(0.5, 0.9))


def _drive(policy, steps: int, tamper: bool = False) -> tuple[list, list]:
    env = make_env(CURVES, "truth")
    try:
        obs, _ = env.reset(seed=3)
        policy.reset(env, 3)
        names = list(env.unwrapped.config["observation"]["features"])
        names += list(env.get_wrapper_attr("extra_features"))
        actions, rows = [], []
        for _ in range(steps):
            if tamper:  # wrong yaw rate and slip; the speed (wheel odometry) kept
                obs = np.array(obs, copy=True)
                obs[0, names.index("yaw_rate")] += 0.3
                obs[0, names.index("slip_angle")] += 0.1
                vx, vy = obs[0, names.index("vx_body")], obs[0, names.index("vy_body")]
                speed = math.hypot(vx, vy)
                obs[0, names.index("vx_body")] = speed * math.cos(0.1)
                obs[0, names.index("vy_body")] = speed * math.sin(0.1)
            action = policy.act(obs)
            actions.append(np.asarray(action, float))
            obs, _, terminated, truncated, info = env.step(action)
            rows.append(info["control"])
            if terminated or truncated:
                break
        return actions, rows
    finally:
        env.close()


def test_on_curves_the_pilot_estimates_the_understeer_and_the_blind_one_cannot() -> None:
    # lane keeping only (no lane changes): the lane offset is the centring error
    pilot = PilotController(target_speed=10.0, first_lane_change=None)
    estimates, applied = [], []
    env_steps = 60  # 12 s: racetrack's first curves
    original_update = pilot.understeer.update

    def recording_update(rate, speed, steering, dt):
        k = original_update(rate, speed, steering, dt)
        estimates.append(k)
        applied.append(steering)
        return k

    pilot.understeer.update = recording_update
    _, truth_rows = _drive(pilot, env_steps)
    estimates, applied = np.array(estimates), np.array(applied)
    # steady cornering: the last five commands all beyond 0.1 rad, same sign
    steady = [
        i
        for i in range(5, len(applied))
        if np.all(np.abs(applied[i - 4 : i + 1]) > 0.1)
        and len(set(np.sign(applied[i - 4 : i + 1]))) == 1
    ]
    assert len(steady) >= 10
    np.testing.assert_allclose(estimates[steady], 0.8, atol=0.01)  # curves: 20 % understeer

    assert blind_policy("pilot", target_speed=10.0).understeer is None  # steers with k = 1
    blind = PilotController(target_speed=10.0, first_lane_change=None, ego_motion="model")
    _, blind_rows = _drive(blind, env_steps)
    tampered, _ = _drive(blind_policy("pilot", target_speed=10.0), env_steps, tamper=True)
    untampered, _ = _drive(blind_policy("pilot", target_speed=10.0), env_steps)
    # it reads no measured motion (the speed, rewritten in float32, to its rounding)
    np.testing.assert_allclose(np.array(untampered), np.array(tampered), atol=1e-5)

    def centring(rows):
        return math.sqrt(np.mean([r["lateral_offset"] ** 2 for r in rows]))

    # the understeer costs the blind pilot lane offset the truth pilot compensates
    assert centring(blind_rows) > centring(truth_rows) + 0.2
