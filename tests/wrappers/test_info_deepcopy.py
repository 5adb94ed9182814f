"""A deep copy of a step's info (stable-baselines3's ``DummyVecEnv`` makes one every step)
shares the step's immutable cycles and copies everything a user can change."""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)


def test_deepcopy_of_an_info_shares_the_cycles_and_copies_the_latest_arrays() -> None:
    env = gym.make("RadarEgo/lane-keeping-v0")
    env.reset(seed=0)
    info = env.step(env.action_space.sample())[4]
    twin = copy.deepcopy(info)
    radar, radar_twin = info["radar"], twin["radar"]
    assert radar_twin == radar
    assert all(a is b for a, b in zip(radar_twin["cycles"], radar["cycles"], strict=True))
    assert all(a is b for a, b in zip(radar_twin["truth"], radar["truth"], strict=True))
    assert twin["ego_motion"]["cycles"] == info["ego_motion"]["cycles"]
    assert radar_twin["schedule"] is radar["schedule"]
    # the latest cycle's arrays and the estimate are the user's to change: copied
    assert radar_twin["azimuth"] is not radar["azimuth"]
    twin["ego_motion"]["estimate"][0] += 1.0
    assert twin["ego_motion"]["estimate"][0] != info["ego_motion"]["estimate"][0]
    for cycle in radar["cycles"]:
        assert not cycle.azimuth.flags.writeable and not cycle.azimuth.base.flags.writeable
    np.testing.assert_array_equal(radar_twin["cycle_times"], radar["cycle_times"])
    env.close()
