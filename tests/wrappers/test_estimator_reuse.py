"""A seeded reset keeps the estimator (reseeded in place) and draws what a new one draws."""

from __future__ import annotations

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor


def _env(timing: str) -> EgoMotionObservation:
    base = gym.make("highway-fast-v0", config={"vehicles_count": 3}).unwrapped
    return EgoMotionObservation(RadarSensor(base, radar={"timing": timing}))


def _rollout(env: EgoMotionObservation, seed: int) -> list[np.ndarray]:
    obs, info = env.reset(seed=seed)
    out = [obs, info["ego_motion"]["cycles"].estimate]
    for action in (1, 3, 0, 1):
        obs, *_, info = env.step(action)
        out += [obs, info["ego_motion"]["cycles"].estimate, info["ego_motion"]["pose"]]
    return out


@pytest.mark.parametrize("timing", ["substep", "async"])
def test_seeded_reset_reuses_the_estimator_with_a_fresh_stream(timing: str) -> None:
    used = _env(timing)
    _rollout(used, seed=3)  # RANSAC draws consumed before the second seeded reset
    estimator = used.estimator
    again = _rollout(used, seed=11)
    assert used.estimator is estimator
    fresh = _rollout(_env(timing), seed=11)
    for a, b in zip(again, fresh, strict=True):
        np.testing.assert_array_equal(a, b)


def test_changed_settings_rebuild_the_estimator() -> None:
    env = _env("substep")
    env.reset(seed=0)
    estimator = env.estimator
    env.estimator_settings = env.estimator_settings.replace(dof=2)
    env.reset(seed=0)
    assert env.estimator is not estimator and env.estimator.dof == 2
