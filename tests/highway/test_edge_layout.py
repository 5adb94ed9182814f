"""The scene's cached road-edge layout gives exactly the reflectors rebuilt from the road."""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env.highway import HighwayRadarScene, road_edge_reflectors
from radar_ego_env.highway.geometry import RoadEdgeLayout, lane_geometry_key
from radar_ego_env.radar import RadarConfig

ENVS = ["highway-fast-v0", "merge-v0", "roundabout-v0", "intersection-v0", "racetrack-v1"]


@pytest.mark.parametrize("env_id", ENVS)
@pytest.mark.parametrize("jitter", [0.0, 0.5])
def test_cached_layout_reflectors_equal_the_rebuilt_ones(env_id: str, jitter: float) -> None:
    env = gym.make(env_id).unwrapped
    env.reset(seed=0)
    layout = RoadEdgeLayout(env.road, 3.0, 1.0)
    for seed in range(3):
        env.reset(seed=seed)  # a new road object with the same geometry
        assert lane_geometry_key(env.road) is not None
        rng_ref, rng = np.random.default_rng(seed), np.random.default_rng(seed)
        want = road_edge_reflectors(env.road, 3.0, 1.0, jitter, rng_ref)
        got = layout.reflectors(jitter, rng)
        np.testing.assert_array_equal(got, want)
        assert got.dtype == want.dtype
        assert rng.random() == rng_ref.random()  # the same number of draws


def test_scene_reset_reuses_the_layout_only_for_the_same_geometry() -> None:
    env = gym.make("highway-fast-v0").unwrapped
    env.reset(seed=0)
    scene = HighwayRadarScene(RadarConfig.from_dict({}))
    scene.reset(env, np.random.default_rng(0))
    key = lane_geometry_key(env.road)
    layout = scene._edge_layouts[key]
    env.reset(seed=1)
    assert env.road is not layout.lanes[0] and lane_geometry_key(env.road) == key
    scene.reset(env, np.random.default_rng(1))
    assert scene._edge_layouts[key] is layout and len(scene._edge_layouts) == 1
    # the reflectors are the rebuilt ones, sorted by x
    rebuilt = road_edge_reflectors(env.road, 3.0, 1.0, 0.5, np.random.default_rng(1))
    order = np.argsort(rebuilt[:, 0], kind="stable")
    np.testing.assert_array_equal(scene.reflectors, rebuilt[order])
    # another geometry gets its own key and layout
    wide = gym.make("highway-fast-v0", config={"lanes_count": 4}).unwrapped
    wide.reset(seed=0)
    assert lane_geometry_key(wide.road) != key
    scene.reset(wide, np.random.default_rng(2))
    assert len(scene._edge_layouts) == 2
    # the scene (with its cache) survives pickling and deep copies
    for clone in (pickle.loads(pickle.dumps(scene)), copy.deepcopy(scene)):
        np.testing.assert_array_equal(clone.reflectors, scene.reflectors)
