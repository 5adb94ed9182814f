"""Built-in policies: the controller decides from the observation it is given."""

from __future__ import annotations

import gymnasium as gym
import highway_env  # noqa: F401  (registers the base ids)
import numpy as np
import pytest

from radar_ego_env.evaluation.agents.policies import (
    IdlePolicy,
    RandomPolicy,
    SpeedLaneKeepingController,
    make_policy,
)


@pytest.fixture(scope="module")
def env() -> gym.Env:
    environment = gym.make("highway-fast-v0", config={"vehicles_count": 5})
    environment.reset(seed=1)
    yield environment
    environment.close()


def _observation(env: gym.Env, ego_speed: float, lead: tuple[float, float] | None) -> np.ndarray:
    """A Kinematics observation (presence, x, y, vx, vy), normalised as highway-env does.

    ``lead`` = (gap along x [m], relative vx [m/s]) of one vehicle in the ego lane.
    """
    obs_type = env.unwrapped.observation_type
    assert list(obs_type.features) == ["presence", "x", "y", "vx", "vy"]
    ranges = obs_type.features_range

    def norm(name: str, value: float) -> float:
        low, high = ranges[name]
        return -1 + 2 * (value - low) / (high - low)

    obs = np.zeros((5, 5), dtype=np.float32)
    obs[0] = [1, norm("x", 100.0), norm("y", 4.0), norm("vx", ego_speed), norm("vy", 0.0)]
    if lead is not None:
        gap, dvx = lead
        obs[1] = [1, norm("x", gap), norm("y", 0.0), norm("vx", dvx), norm("vy", 0.0)]
    return obs


def test_controller_speed_and_gap_logic(env: gym.Env) -> None:
    actions = env.unwrapped.action_type.actions_indexes
    controller = SpeedLaneKeepingController(target_speed=25.0)
    controller.reset(env, seed=0)
    assert controller.act(_observation(env, 18.0, None)) == actions["FASTER"]
    assert controller.act(_observation(env, 29.0, None)) == actions["SLOWER"]
    assert controller.act(_observation(env, 25.2, None)) == actions["IDLE"]
    # A car 15 m ahead at the same speed is inside the 1.5 s time gap at 18 m/s.
    assert controller.act(_observation(env, 18.0, (20.0, 0.0))) == actions["SLOWER"]
    # A car far ahead does not matter.
    assert controller.act(_observation(env, 18.0, (150.0, 0.0))) == actions["FASTER"]
    # Closing at 10 m/s from 35 m (30 m gap): time to collision 3 s < 4 s.
    assert controller.act(_observation(env, 18.0, (35.0, -10.0))) == actions["SLOWER"]


def test_controller_reads_the_speed_it_is_shown(env: gym.Env) -> None:
    """The same scene with a different observed ego speed changes the decision."""
    actions = env.unwrapped.action_type.actions_indexes
    controller = SpeedLaneKeepingController(target_speed=25.0, speed_tolerance=0.5)
    controller.reset(env, seed=0)
    assert controller.act(_observation(env, 24.0, None)) == actions["FASTER"]
    assert controller.act(_observation(env, 26.0, None)) == actions["SLOWER"]


def test_controller_rejects_bad_parameters() -> None:
    with pytest.raises(ValueError, match="target_speed"):
        SpeedLaneKeepingController(target_speed=-1.0)
    with pytest.raises(ValueError, match="time_gap"):
        SpeedLaneKeepingController(time_gap=0.0)


def test_idle_and_random(env: gym.Env) -> None:
    idle = IdlePolicy()
    idle.reset(env, 0)
    assert idle.act(None) == env.unwrapped.action_type.actions_indexes["IDLE"]
    first, second = RandomPolicy(), RandomPolicy()
    first.reset(env, 5)
    second.reset(env, 5)
    a = [first.act(None) for _ in range(20)]
    assert a == [second.act(None) for _ in range(20)]
    assert len(set(a)) > 1


def test_make_policy_errors(tmp_path) -> None:
    assert isinstance(make_policy("controller"), SpeedLaneKeepingController)
    with pytest.raises(ValueError, match="unknown policy"):
        make_policy("wander")
    with pytest.raises(ValueError, match="not found"):
        make_policy(str(tmp_path / "model.zip"))
    broken = tmp_path / "broken.zip"
    broken.write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot load"):
        make_policy(str(broken))
