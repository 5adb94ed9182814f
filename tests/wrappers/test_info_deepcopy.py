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


def test_deepcopy_of_an_info_shares_the_step_and_the_schedules_tuples() -> None:
    env = gym.make("RadarEgo/lane-keeping-v0")
    env.reset(seed=0)
    info = env.step(env.action_space.sample())[4]
    twin = copy.deepcopy(info)
    radar, radar_twin = info["radar"], twin["radar"]
    # the step's estimates: read-only arrays owning their memory, so the step itself
    step = info["ego_motion"]["cycles"]
    assert twin["ego_motion"]["cycles"] is step
    for value in (*vars(step).values(), *step.stationary):
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable and value.base is None
    for key in ("cycles", "truth", "cycle_sensors", "cycle_sensors_down", "cycle_times"):
        assert radar_twin[key] is radar[key]
    assert radar_twin["sensors_down"] is not radar["sensors_down"]  # a list: the user's
    # the latest cycle's mask, added by the observation, is copied like the other arrays
    assert radar_twin["stationary"] is not radar["stationary"]
    np.testing.assert_array_equal(radar_twin["stationary"], radar["stationary"])
    env.close()


def test_a_radar_info_of_plain_values_is_deep_copied_whole() -> None:
    from radar_ego_env.wrappers.info import RadarInfo

    cycles = ([1, 2],)  # a tuple holding a list: nothing says it cannot change
    info = RadarInfo({"cycles": cycles, "n": 1})
    twin = copy.deepcopy(info)
    assert twin == info and twin["cycles"] is not cycles
    twin["cycles"][0].append(3)
    assert cycles == ([1, 2],)
    shared = RadarInfo({"cycles": cycles, "n": 1}, {"cycles"})
    assert copy.deepcopy(shared)["cycles"] is cycles
    # a replaced value is no longer the shared one
    replaced = shared.with_items(cycles=([4],))
    assert copy.deepcopy(replaced)["cycles"] is not replaced["cycles"]
    assert copy.deepcopy(shared.with_items(n=2))["cycles"] is cycles
