"""Compliance of every registered ``RadarEgo/<base id>`` env (Minigrid style)."""

from __future__ import annotations

import collections
import functools
import inspect
import multiprocessing
import pickle
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import check_env, data_equivalence
from highway_env.envs.common.abstract import MultiAgentWrapper
from highway_env.envs.common.observation import (
    KinematicObservation,
    KinematicsGoalObservation,
    MultiAgentObservation,
    TimeToCollisionObservation,
)
from highway_env.envs.lane_keeping_env import LaneKeepingEnv
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import radar_ego_env
from radar_ego_env.envs import base_env_ids, multi_agent_env_ids, radar_ego_id
from radar_ego_env.highway import SubstepHook
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor

ALL_IDS = list(base_env_ids())


def find_wrapper(env: gym.Env, kind: type) -> gym.Env:
    while not isinstance(env, kind):
        env = env.env
    return env


def constructor_takes(base_id: str, name: str) -> bool:
    """Whether the base env's constructor takes the keyword ``name``."""
    parameters = inspect.signature(load_env_creator(gym.spec(base_id).entry_point)).parameters
    return name in parameters or any(p.kind is p.VAR_KEYWORD for p in parameters.values())


def small_kwargs(base_id: str) -> dict:
    """Small scenes so the suite stays fast (the base env's own config keys, if it has them)."""
    if not constructor_takes(base_id, "config"):
        return {}
    defaults = load_env_creator(gym.spec(base_id).entry_point).default_config()
    small = {"vehicles_count": 3, "initial_vehicle_count": 3, "spawn_probability": 0.2}
    return {"config": {key: value for key, value in small.items() if key in defaults}}


def skip_if_missing_extra(make_env):
    """Call ``make_env()``; skip the test if the base env needs an extra not installed."""
    try:
        return make_env()
    except DependencyNotInstalled as err:
        pytest.skip(str(err))


def make(base_id: str, **kwargs) -> gym.Env:
    return skip_if_missing_extra(
        lambda: gym.make(radar_ego_id(base_id), **small_kwargs(base_id), **kwargs)
    )


def make_base(base_id: str, **kwargs) -> gym.Env:
    return skip_if_missing_extra(lambda: gym.make(base_id, **small_kwargs(base_id), **kwargs))


def highway_env_specs() -> list:
    return [
        spec
        for spec in gym.registry.values()
        if str(spec.entry_point).startswith("highway_env.") and spec.namespace is None
    ]


def test_ids_are_the_newest_single_agent_highway_env_ids() -> None:
    """Independent check: build every newest highway-env env and look at what it is."""
    newest: dict[str, int] = {}
    for spec in highway_env_specs():
        newest[spec.name] = max(newest.get(spec.name, -1), spec.version or 0)
    expected = set()
    for spec in highway_env_specs():
        if (spec.version or 0) != newest[spec.name]:
            assert spec.id not in base_env_ids()  # gymnasium calls it out of date
            continue
        try:
            env = gym.make(spec.id)
        except DependencyNotInstalled:  # its extra is missing: registered with the hint
            expected.add(spec.id)
            continue
        unwrapped = env.unwrapped
        multi_agent = (
            len(unwrapped.controlled_vehicles) > 1
            or isinstance(unwrapped.observation_type, MultiAgentObservation)
            or any(isinstance(w, MultiAgentWrapper) for w in _wrappers(env))
        )
        if not multi_agent:
            expected.add(spec.id)
        env.close()
    assert set(base_env_ids()) == expected
    assert "highway-fast-v0" in expected and "intersection-multi-agent-v1" not in expected
    for base_id, max_steps in base_env_ids().items():
        assert gym.spec(base_id).max_episode_steps == max_steps
        assert gym.spec(radar_ego_id(base_id)).max_episode_steps == max_steps


def _wrappers(env: gym.Env) -> list:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out


@pytest.fixture
def scratch_registry():
    """Undo, at teardown, the ids a test registers with gymnasium (and rediscover)."""
    before = set(gym.registry)
    yield
    for env_id in set(gym.registry) - before:
        del gym.registry[env_id]
    radar_ego_env.envs.register_envs()


def test_a_new_upstream_scenario_gets_an_id_without_code_change(scratch_registry) -> None:
    gym.register("made-up-scenario-v0", entry_point="highway_env.envs.highway_env:HighwayEnv")
    gym.register(
        "made-up-scenario-v3",
        entry_point="highway_env.envs.highway_env:HighwayEnvFast",
        max_episode_steps=7,
    )
    gym.register(  # multi-agent by its config alone
        "made-up-pair-v0",
        entry_point="highway_env.envs.highway_env:HighwayEnvFast",
        kwargs={"config": {"controlled_vehicles": 2}},
    )
    radar_ego_env.envs.register_envs()
    assert base_env_ids()["made-up-scenario-v3"] == 7
    assert "made-up-scenario-v0" not in base_env_ids()
    assert "made-up-pair-v0" not in base_env_ids()
    env = gym.make("RadarEgo/made-up-scenario-v3", config={"vehicles_count": 2})
    assert env.spec.max_episode_steps == 7
    obs, info = env.reset(seed=0)
    assert obs in env.observation_space and info["ego_motion"]["valid"]
    env.close()


def test_a_missing_extra_is_named_in_one_line(monkeypatch) -> None:
    """highway-env's random-road-v0 needs its ``random-road`` extra (the ``noise`` module)."""
    if "random-road-v0" not in base_env_ids():
        pytest.skip("this highway-env has no random-road-v0")
    monkeypatch.setitem(sys.modules, "noise", None)  # as if the extra were not installed
    with pytest.raises(DependencyNotInstalled) as caught:
        gym.make("RadarEgo/random-road-v0")
    message = str(caught.value)
    assert "\n" not in message and "'noise'" in message
    assert message.endswith('pip install "highway-env[random-road]"')


def test_an_unknown_missing_module_keeps_upstreams_words(scratch_registry) -> None:
    gym.register("needs-nothing-known-v0", entry_point="highway_env.envs.highway_env:HighwayEnv")
    radar_ego_env.envs.register_envs()
    from highway_env.envs import highway_env as module

    def broken_init(self, *args, **kwargs):
        raise ModuleNotFoundError("No module named 'not_a_module'", name="not_a_module")

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(module.HighwayEnv, "__init__", broken_init)
        with pytest.raises(DependencyNotInstalled, match="lacks a dependency: No module named"):
            gym.make("RadarEgo/needs-nothing-known-v0")


def test_registration_is_idempotent() -> None:
    radar_ego_env.envs.register_envs()
    radar_ego_env.envs.register_envs()
    registered = sum(k.startswith("RadarEgo/") for k in gym.registry)
    assert registered == len(base_env_ids()) + len(multi_agent_env_ids())


def test_module_prefixed_id() -> None:
    env = gym.make("radar_ego_env:RadarEgo/highway-fast-v0", config={"vehicles_count": 2})
    obs, _ = env.reset(seed=1)
    assert obs in env.observation_space
    env.close()


def test_unknown_base_id_and_bad_settings_raise() -> None:
    with pytest.raises(ValueError, match="unknown base id"):
        radar_ego_env.envs.make_radar_ego_env("not-an-env-v0")
    with pytest.raises(ValueError, match="unknown radar config"):
        make("highway-fast-v0", radar={"not_a_key": 1})
    with pytest.raises(ValueError, match="unknown estimator keys"):
        make("highway-fast-v0", estimator={"not_a_key": 1})
    with pytest.raises(ValueError, match="mode"):
        make("highway-fast-v0", ego_motion={"mode": "teleport"})


class BoolSignals(gym.Wrapper):
    """The base env with Python-bool ``terminated``/``truncated``, as EgoMotionObservation gives.

    Some highway-env scenarios (merge-generic) return numpy bools, which SB3's checker
    rejects before it gets to the warnings this reference is for.
    """

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        if callable(getattr(env, "compute_reward", None)):  # goal envs, for SB3's checker
            self.compute_reward = env.compute_reward

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, bool(terminated), bool(truncated), info


def checker_warnings(env: gym.Env, sb3_env: gym.Env) -> collections.Counter:
    """(category, module) of every warning gymnasium's and SB3's checkers give."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
        try:
            sb3_check_env(sb3_env, skip_render_check=True)
        except AssertionError as err:
            # parking's compute_reward rounds differently for a batch (np.dot on 2-D) than
            # for one goal; SB3 compares exactly. Accept only that, and only to rounding.
            message = str(err)
            assert message.startswith("Vectorized computation of reward differs"), message
            batch, single = (float(v) for v in message.split(": ")[1].split(" != "))
            assert np.isclose(batch, single, rtol=1e-12, atol=0.0), message
    return collections.Counter((w.category, w.filename) for w in caught)


@pytest.mark.slow
@pytest.mark.parametrize("base_id", ALL_IDS)
def test_gymnasium_and_sb3_checkers(base_id: str) -> None:
    """The checkers pass, and warn about nothing they do not warn about on the base env."""
    env, base = make(base_id), make_base(base_id)
    # SB3's checker wants the env without gymnasium's outer checking wrappers.
    ours = checker_warnings(env, find_wrapper(env, EgoMotionObservation))
    theirs = checker_warnings(base, BoolSignals(base.unwrapped))
    assert ours - theirs == collections.Counter()
    env.close()
    base.close()


def rollout(env: gym.Env, seed: int, steps: int) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    # highway-env rebuilds its action space at reset (seed it after), and its reset info's
    # "action" is a sample of that fresh, unseeded space, with "rewards" computed for it:
    # not part of the episode.
    info.pop("action", None)
    info.pop("rewards", None)
    env.action_space.seed(seed)
    out = [(obs, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs, reward, terminated, truncated, info))
        if terminated or truncated:
            break
    return out


def traffic(env: gym.Env) -> np.ndarray:
    road = env.unwrapped.road
    return np.array([[*v.position, v.heading, v.speed] for v in road.vehicles])


@pytest.mark.parametrize("base_id", ALL_IDS)
def test_same_seed_rollouts(base_id: str) -> None:
    """Same seed twice: identical episodes; and the traffic is the base env's."""
    env = make(base_id)
    first, second = rollout(env, 3, 3), rollout(env, 3, 3)
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        assert data_equivalence(a, b, exact=True)
    for step in first:
        assert step[0] in env.observation_space
    base = make_base(base_id)
    assert env.observation_space == base.observation_space  # a drop-in by default
    assert env.action_space == base.action_space
    rollout(env, 5, 2)
    rollout(base, 5, 2)
    np.testing.assert_array_equal(traffic(env), traffic(base))
    env.close()
    base.close()


def other_rows_equal(base_id: str) -> None:
    """Everything the estimate does not feed equals the base env's observation."""
    env, base = make(base_id), make_base(base_id)
    for (obs, *_), (base_obs, *_) in zip(rollout(env, 7, 2), rollout(base, 7, 2), strict=True):
        obs_type = base.unwrapped.observation_type
        features = getattr(obs_type, "features", [])
        keep = [i for i, f in enumerate(features) if f not in ("vx", "vy")]
        if isinstance(base.unwrapped, LaneKeepingEnv):
            # state = (y, heading, lateral_speed, yaw_rate)
            np.testing.assert_array_equal(obs["state"][:2], base_obs["state"][:2])
            # derivative: from the estimate (tests/envs/test_no_truth_leak.py)
            np.testing.assert_array_equal(obs["reference_state"], base_obs["reference_state"])
        elif isinstance(obs_type, KinematicsGoalObservation):
            np.testing.assert_array_equal(obs["desired_goal"], base_obs["desired_goal"])
            np.testing.assert_array_equal(obs["observation"][keep], base_obs["observation"][keep])
        elif isinstance(obs_type, KinematicObservation):  # Kinematics, ExitObservation
            # absolute mode: others' velocities over ground follow the ego estimate
            others = obs[1:, keep] if obs_type.absolute else obs[1:]
            np.testing.assert_array_equal(
                others, base_obs[1:, keep] if obs_type.absolute else base_obs[1:]
            )
            np.testing.assert_array_equal(obs[0, keep], base_obs[0, keep])
        elif isinstance(obs_type, TimeToCollisionObservation):
            assert obs.shape == base_obs.shape  # from the estimated speed: test_no_truth_leak.py
        else:  # OccupancyGrid, any other type: passed through
            assert data_equivalence(obs, base_obs, exact=True)


@pytest.mark.parametrize("base_id", ALL_IDS)
def test_observation_other_rows_are_the_base_envs(base_id: str) -> None:
    other_rows_equal(base_id)


@pytest.mark.parametrize("base_id", ALL_IDS)
def test_render_modes(base_id: str) -> None:
    env = make(base_id, render_mode="rgb_array")
    if constructor_takes(base_id, "render_mode"):
        base = make_base(base_id, render_mode="rgb_array")
    else:  # set it after, as the RadarEgo entry point does
        base = make_base(base_id)
        base.unwrapped.render_mode = "rgb_array"
    env.reset(seed=0)
    base.reset(seed=0)
    frame, base_frame = env.render(), base.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape == base_frame.shape
    assert np.any(frame != base_frame)  # the overlays were drawn
    env.step(env.action_space.sample())
    assert env.render().shape == base_frame.shape
    env.close()
    base.close()
    human = make(base_id, render_mode="human")
    human.reset(seed=0)
    human.step(human.action_space.sample())
    assert human.render() is None
    human.close()


@pytest.mark.parametrize("base_id", ALL_IDS)
def test_pickle_round_trip(base_id: str) -> None:
    base = make_base(base_id)
    base.reset(seed=2)
    try:
        pickle.dumps(base)
    except (AttributeError, TypeError, pickle.PicklingError) as err:
        pytest.xfail(f"highway-env's {base_id} itself does not pickle: {err}")
    env = make(base_id)
    env.reset(seed=2)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    action = env.action_space.sample()
    a, b = env.step(action), clone.step(action)
    np.testing.assert_array_equal(traffic(env), traffic(clone))
    assert data_equivalence(a, b, exact=True)
    assert SubstepHook.callback_of(clone).__self__.env.unwrapped is clone.unwrapped


@pytest.mark.parametrize("base_id", ALL_IDS)
@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(base_id: str, mode: str) -> None:
    make(base_id).close()  # skips if the base env needs an extra not installed
    envs = gym.make_vec(
        radar_ego_id(base_id), num_envs=2, vectorization_mode=mode, **small_kwargs(base_id)
    )
    obs, _ = envs.reset(seed=[0, 1])
    assert obs in envs.observation_space
    obs, *_ = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    envs.close()


@pytest.mark.slow
@pytest.mark.parametrize("base_id", ALL_IDS)
def test_async_vector_env_spawn(base_id: str) -> None:
    assert "spawn" in multiprocessing.get_all_start_methods()
    make(base_id).close()  # skips if the base env needs an extra not installed
    # A partial of gym.make pickles by reference: the spawned worker imports only gymnasium,
    # which imports radar_ego_env (and registers the ids) from the "module:id" form.
    make_one = functools.partial(
        gym.make, f"radar_ego_env:{radar_ego_id(base_id)}", **small_kwargs(base_id)
    )
    envs = gym.vector.AsyncVectorEnv([make_one], context="spawn")
    obs, _ = envs.reset(seed=3)
    assert obs in envs.observation_space
    envs.step(envs.action_space.sample())
    envs.close()


def test_spec_round_trips_through_json() -> None:
    env = make("highway-fast-v0", radar={"sigma_velocity": 0.05}, faults={"mount_yaw_error": 0.01})
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    again = gym.make(spec)
    assert again.spec.kwargs["radar"] == {"sigma_velocity": 0.05}
    assert [w.name for w in again.spec.additional_wrappers] == [
        "RadarSensor",
        "EgoMotionObservation",
    ]
    np.testing.assert_array_equal(find_wrapper(again, RadarSensor).faults["mount_yaw_error"], 0.01)


@pytest.mark.parametrize("timing", ["async", "substep"])
def test_radar_estimator_and_base_kwargs_pass_through(timing: str) -> None:
    mounts = [[5.0, 0.0, 0.0], [0.0, 0.0, np.pi]]  # one forward, one backward radar
    env = gym.make(
        "RadarEgo/highway-fast-v0",
        radar={"mounts": mounts, "fov": np.deg2rad(30), "max_range": 40.0, "timing": timing},
        estimator={"dof": 2, "solver": "lsq"},
        config={"vehicles_count": 2, "lanes_count": 2, "simulation_frequency": 4},
    )
    env.reset(seed=0)
    _, _, _, _, info = env.step(1)
    radar, em = info["radar"], info["ego_motion"]
    assert env.unwrapped.config["lanes_count"] == 2 and radar["timing"] == timing
    if timing == "substep":  # one cycle per sub-step: simulation_frequency passed through
        assert radar["n_cycles"] == 4
    np.testing.assert_array_equal(radar["mounts"], mounts)
    assert set(np.unique(radar["sensor"])) <= {0, 1}
    assert np.all(np.abs(radar["azimuth"]) <= np.deg2rad(30) + 5 * np.deg2rad(1))
    assert np.all(radar["range"] <= 41.0)
    assert em["valid"] and em["estimate"][2] == 0.0  # 2 DOF: no lateral velocity
    assert em["covariance"][2, 2] == 0.0


def test_import_registers_every_discovered_id_in_a_fresh_process() -> None:
    import os
    import subprocess

    code = (
        "import gymnasium, radar_ego_env; "
        "print(sorted(k for k in gymnasium.registry if k.startswith('RadarEgo/')))"
    )
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    ).stdout.strip()
    every = [*base_env_ids(), *multi_agent_env_ids()]
    assert out == str(sorted(radar_ego_id(base_id) for base_id in every))
