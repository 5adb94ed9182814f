"""merge and roundabout with ``ContinuousAction``: :func:`radar_ego_env.highway.make_base_env`.

highway-env 1.12's ``MergeEnv._rewards`` / ``RoundaboutEnv._rewards`` test ``action in
[0, 2]`` (a meta-action index), which raises for an action array already in the
constructor's reset. The adapter fixes it on the env instance only.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest

from radar_ego_env.highway import make_base_env
from radar_ego_env.highway.actions import MetaFreeRewards, needs_meta_free_rewards

CONTINUOUS = {"action": {"type": "ContinuousAction"}}
SCENARIOS = ("merge-v1", "merge-generic-v1", "roundabout-v1", "roundabout-generic-v1")


def test_highway_env_itself_fails_there() -> None:
    """The bug the adapter works around (if a release fixes it, this test says so)."""
    import highway_env  # noqa: F401

    with pytest.raises(ValueError, match="truth value of an array"):
        gym.make("merge-v1", config=CONTINUOUS)


@pytest.mark.parametrize("env_id", SCENARIOS)
def test_continuous_action_runs_with_highway_envs_rewards(env_id: str) -> None:
    env = make_base_env(env_id, config=CONTINUOUS)
    assert isinstance(env.action_space, gym.spaces.Box) and env.action_space.shape == (2,)
    _obs, info = env.reset(seed=1)
    base = env.unwrapped
    assert type(base.vehicle).__name__ == "Vehicle"  # the kinematic ego, not an MDPVehicle
    assert info["rewards"]["lane_change_reward"] is False
    for _ in range(3):
        _obs, reward, *_, info = env.step(np.array([0.5, 0.1], dtype=np.float32))
    rewards = info["rewards"]
    assert rewards["lane_change_reward"] is False
    if env_id.startswith("merge"):  # highway-env's formula, written out (no collision)
        assert rewards["collision_reward"] is False
        config, vehicle = base.config, base.vehicle
        speed = (vehicle.speed - 20.0) / 10.0  # lmap over reward_speed_range, unclipped
        raw = (
            config["right_lane_reward"] * vehicle.lane_index[2]
            + config["high_speed_reward"] * speed
            + config["merging_speed_reward"] * rewards["merging_speed_reward"]
        )
        low = config["collision_reward"] + config["merging_speed_reward"]
        high = config["high_speed_reward"] + config["right_lane_reward"]
        assert reward == pytest.approx((raw - low) / (high - low))


def test_only_those_instances_change_and_the_fix_travels_with_the_env() -> None:
    from highway_env.envs.merge_env import MergeEnv

    original = MergeEnv._rewards
    env = make_base_env("merge-v1", config=CONTINUOUS)
    assert MergeEnv._rewards is original  # no class of highway-env is patched
    meta = make_base_env("merge-v1")  # the scenario's own meta actions: plain gym.make
    assert "_rewards" not in vars(meta.unwrapped)
    assert not needs_meta_free_rewards("highway-fast-v0", CONTINUOUS)
    assert not needs_meta_free_rewards("merge-v1", {"action": {"type": "DiscreteMetaAction"}})
    for copied in (pickle.loads(pickle.dumps(env.unwrapped)), copy.deepcopy(env.unwrapped)):
        assert isinstance(copied._rewards, MetaFreeRewards) and copied._rewards.env is copied
        copied.step(np.zeros(2, dtype=np.float32))


def test_radar_ego_env_and_same_seed_same_episode() -> None:
    import radar_ego_env  # noqa: F401

    actions = np.random.default_rng(0).uniform(-1, 1, (4, 2)).astype(np.float32)
    runs = []
    for env_id in ("RadarEgo/roundabout-v1", "RadarEgo/roundabout-v1"):
        env = gym.make(env_id, config=CONTINUOUS)
        env.reset(seed=2)
        runs.append([env.step(a)[1] for a in actions])
    assert runs[0] == runs[1]
