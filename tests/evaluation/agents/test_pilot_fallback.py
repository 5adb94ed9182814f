"""The pilot does not steer on an invalid estimate: it holds, dead-reckons and falls back.

With every radar dropping out in most cycles (the estimator then holds its last valid
estimate; with synchronous radars some cycles with one or two radars give a wild 3-DOF
solution, with the default asynchronous filter the prediction is held), the pilot
with the ``valid`` feature must drive like the truth run of the same seed (an independent
reference: the simulator's own state), with finite, bounded actions.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from radar_ego_env.envs.vehicle_classes import guard_for_config
from radar_ego_env.evaluation.agents.controllers import PILOT_STEERING_RANGE, PilotController
from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy
from radar_ego_env.evaluation.loop.rollout import RunSettings, episode_seeds, make_env

OUTAGES = {"dropout_sensors": [0, 1, 2, 3], "dropout_probability": 0.7}
SETTINGS = configure_for_policy(
    RunSettings(
        "RadarEgo/highway-fast-v0",
        policy="pilot",
        config={"duration": 12},
        faults=OUTAGES,
        ego_motion={"extra_features": ["valid"]},
    )
)


def drive(mode: str, seed: int) -> dict:
    """One episode; the actions, lateral offsets, validity and the pilot's unusable steps."""
    env = make_env(SETTINGS, mode)
    pilot = PilotController()
    obs, info = env.reset(seed=seed)
    pilot.reset(env, seed)
    actions, offsets, valid, speeds = [], [], [], []
    done = False
    while not done:
        # the validity of the observation the pilot acts on (the reset's, then each step's)
        valid.append(bool(info.get("ego_motion", {}).get("valid", True)))
        action = pilot.act(obs)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        actions.append(action)
        offsets.append(info["control"]["lateral_offset"])
        speeds.append(info["control"]["speed"])
    env.close()
    return {
        "actions": np.array(actions),
        "offsets": np.array(offsets),
        "speeds": np.array(speeds),
        "valid": np.array(valid),
        "unusable": pilot.unusable_steps,
    }


pytestmark = pytest.mark.slow  # the module's episodes take about a minute


@pytest.fixture(scope="module")
def runs() -> list[tuple[dict, dict]]:
    # highway-env's pristine IDM values, as `evaluate` runs its episodes: an intersection
    # env made earlier in this worker would otherwise change the traffic (and the result)
    with guard_for_config(SETTINGS.config):
        return [(drive("truth", s), drive("radar", s)) for s in episode_seeds(0, 4)]


def test_outages_happen_and_the_pilot_notices(runs) -> None:
    for truth, radar in runs:
        assert truth["unusable"] == 0  # the truth is always usable
        # The default radars' filter takes each radar's cycle alone: a step's estimate holds
        # only when no radar got through for a whole period of the slowest radar (77 ms;
        # 0.7**5 ~ 17 % of the time), with synchronous radars when all four are down at
        # once (measured: 7-18 % of the steps against 54-66 %)
        assert 0.03 < 1 - radar["valid"].mean() < 0.95  # some steps hold, most do not
        assert radar["unusable"] >= (~radar["valid"]).sum()  # plus implausible ones


def test_actions_stay_finite_and_bounded(runs) -> None:
    for truth, radar in runs:
        for run in (truth, radar):
            assert np.all(np.isfinite(run["actions"]))
            assert np.all(np.abs(run["actions"]) <= 1.0)
        low, high = PILOT_STEERING_RANGE  # what pilot_env_config configures
        steering = low + (radar["actions"][:, 1] + 1.0) * 0.5 * (high - low)  # rad
        # lane keeping and one lane change at 20 m/s: a few hundredths of a rad; a wild
        # 3-DOF estimate steered on (yaw rate 5 rad/s) would turn the wheel to its stop
        assert np.max(np.abs(steering)) < 0.1


def test_it_drives_like_the_truth_despite_the_outages(runs) -> None:
    # measured (seeds 0..3): lateral RMS within 0.020 m of the truth's (synchronous radars:
    # 0.012 m), speed 0.06-0.24 m/s RMS apart; steering on the held estimates instead (no
    # fallback): +0.035 to +0.1 m lateral RMS and 0.1-1.3 m/s (the zero estimate held
    # before the first valid cycle reads as standstill: full throttle)
    speed_gaps = []
    for truth, radar in runs:
        assert np.max(np.abs(radar["offsets"])) < 2.5  # in its lane or the adjacent one
        rms = [math.sqrt(np.mean(run["offsets"] ** 2)) for run in (truth, radar)]
        assert rms[1] == pytest.approx(rms[0], abs=0.03)  # m
        n = min(len(truth["speeds"]), len(radar["speeds"]))
        speed_gaps.append(math.sqrt(np.mean((truth["speeds"][:n] - radar["speeds"][:n]) ** 2)))
    assert np.mean(speed_gaps) < 0.2  # m/s


def test_usable_rules() -> None:
    pilot = PilotController(max_std=(0.3, 1.0, 1.0))
    good = {"yaw_rate": 0.01, "vx_body": 20.0, "vy_body": 0.1, "valid": 1.0, "std_vy": 0.2}
    assert pilot.estimate_usable(good)
    assert pilot.estimate_usable({k: v for k, v in good.items() if k != "valid"})
    assert not pilot.estimate_usable({**good, "valid": 0.0})
    assert not pilot.estimate_usable({**good, "std_vy": 1.5})
    assert not pilot.estimate_usable({**good, "std_vy": float("nan")})
    assert not pilot.estimate_usable({**good, "vx_body": float("nan")})
    with pytest.raises(ValueError, match="max_std"):
        PilotController(max_std=(0.3, -1.0, 1.0))


def test_a_wild_estimate_is_not_steered_on() -> None:
    """A yaw rate of 5 rad/s in one step: the pilot keeps the steering it would have had."""
    env = make_env(SETTINGS, "truth")
    obs, _ = env.reset(seed=5)
    columns = list(env.unwrapped.observation_type.features) + list(
        env.get_wrapper_attr("extra_features")
    )
    pilots = [PilotController(), PilotController()]
    for pilot in pilots:
        pilot.reset(env, 5)
        pilot.act(obs)
    obs, *_ = env.step(pilots[0].act(obs) * 0 + pilots[1].act(obs))
    wild = obs.copy()
    wild[0, columns.index("yaw_rate")] = 5.0
    clean_action, wild_action = pilots[0].act(obs), pilots[1].act(wild)
    assert pilots[1].unusable_steps == 1 and pilots[0].unusable_steps == 0
    assert abs(wild_action[1] - clean_action[1]) < 0.02  # steering, in [-1, 1] units
