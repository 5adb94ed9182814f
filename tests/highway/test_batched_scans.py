"""Cycles captured at sub-steps and sampled together equal the one-by-one oracles
(``tests/cycle_oracles.py``: ``scan_now``, ``scan_between``), draw for draw."""

from __future__ import annotations

import copy

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest
from cycle_oracles import assert_same_cycles, sampled, scan_between, scan_now

from radar_ego_env import highway
from radar_ego_env.radar import RadarConfig


def _assert_same_cycles(reference, batched) -> None:
    assert_same_cycles(reference, sampled(batched))


def _env(base_id: str, resize: bool = True):
    env = gym.make(base_id).unwrapped
    env.reset(seed=3)
    env.action_space.seed(3)
    if not resize:
        return env
    # A long truck and a short car: outlines of other sizes than highway-env's 5 m x 2 m.
    others = [v for v in env.road.vehicles if v is not env.vehicle]
    others[0].LENGTH, others[0].WIDTH = 9.0, 2.5
    if len(others) > 1:
        others[1].LENGTH = 3.5
    return env


@pytest.mark.parametrize(
    ("base_id", "resize"),
    [
        ("highway-fast-v0", False),
        ("highway-fast-v0", True),
        ("merge-v1", True),
        ("roundabout-v1", False),
    ],
)
@pytest.mark.parametrize("radar", [{}, {"detection_probability": 1.0, "max_detections": 12}])
def test_captured_cycles_sample_as_scans(base_id: str, resize: bool, radar: dict) -> None:
    env = _env(base_id, resize)
    scene = highway.HighwayRadarScene(RadarConfig.from_dict(radar))
    rng = np.random.default_rng(11)
    scene.reset(env, rng)
    reference_rng = copy.deepcopy(rng)
    requests, reference = [], []

    def on_substep(dt: float) -> None:
        requests.append(scene.capture(env, rng))
        reference.append(scan_now(scene, env, reference_rng))

    hook = highway.SubstepHook(on_substep)
    for _ in range(3):
        hook.attach(env)
        env.step(env.action_space.sample())
    assert len(requests) == 3 * env.config["simulation_frequency"]
    assert any(r.traffic is not None for r in requests)
    _assert_same_cycles(reference, scene.sample(requests, rng))
    assert rng.random() == reference_rng.random()  # the same number of draws


@pytest.mark.parametrize("base_id", ["highway-fast-v0", "merge-v1"])
def test_captured_cycles_between_snapshots_sample_as_scan_between(base_id: str) -> None:
    env = _env(base_id)
    scene = highway.HighwayRadarScene(RadarConfig.from_dict({"clutter_per_scan": 6.0}))
    rng = np.random.default_rng(5)
    scene.reset(env, rng)
    reference_rng = copy.deepcopy(rng)
    one_by_one_rng = copy.deepcopy(rng)
    draw = np.random.default_rng(0)
    requests, reference, poses, reference_poses = [], [], [], []
    before = scene.snapshot(env)
    for _ in range(4):
        env.step(env.action_space.sample())  # a policy step: several sub-steps at once
        after = scene.snapshot(env)
        fractions = sorted(draw.random(int(draw.integers(0, 6))).tolist())
        sensors = [np.flatnonzero(draw.random(4) < 0.5) for _ in fractions]
        sensors = [s if s.size else np.array([1]) for s in sensors]
        # times = fractions of a sub-step from 0 of 1 s (highway-fast's policy step)
        due = list(zip(fractions, sensors, strict=True))
        for request in scene.capture_between(before, after, 0.0, 1.0, due):
            requests.append(request)
            poses.append(request.pose)
        for f, s in zip(fractions, sensors, strict=True):
            cycle, pose = scan_between(scene, before, after, f, 1.0, reference_rng, s)
            reference.append(cycle)
            reference_poses.append(pose)
        before = after
    assert len(requests) > 4
    batched = scene.sample(requests, rng)
    _assert_same_cycles(reference, batched)
    np.testing.assert_array_equal(np.array(poses), np.array(reference_poses))
    np.testing.assert_array_equal(np.array([t.pose for t in batched.truths]), np.array(poses))
    # One request a pass gives the same again: any split of the cycles into passes does.
    one_by_one = [scene.sample([r], one_by_one_rng) for r in requests]
    got = [cycle for one in one_by_one for cycle in sampled(one)]
    assert_same_cycles(reference, got)
