"""The scene's reflectors after a reset are the road's rebuilt ones, sorted by x."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env.highway import HighwayRadarScene, road_edge_reflectors
from radar_ego_env.radar import RadarConfig


@pytest.mark.parametrize("env_id", ["highway-fast-v0", "roundabout-v1"])
def test_reflectors_are_the_rebuilt_road_edges_sorted_by_x(env_id: str) -> None:
    env = gym.make(env_id).unwrapped
    scene = HighwayRadarScene(RadarConfig.from_dict({}))
    for seed in range(2):
        env.reset(seed=seed)
        scene.reset(env, np.random.default_rng(seed))
        rebuilt = road_edge_reflectors(env.road, 3.0, 1.0, 0.5, np.random.default_rng(seed))
        order = np.argsort(rebuilt[:, 0], kind="stable")
        np.testing.assert_array_equal(scene.reflectors, rebuilt[order])
        assert scene.reflectors.dtype == np.float64 and scene.reflectors.shape[1] == 2
    # the scene survives pickling and deep copies, before and after building the array
    fresh = HighwayRadarScene(RadarConfig.from_dict({}))
    fresh.reset(env, np.random.default_rng(1))
    for clone in (pickle.loads(pickle.dumps(fresh)), copy.deepcopy(fresh)):
        np.testing.assert_array_equal(clone.reflectors, scene.reflectors)
