"""No observation path leaks the true ego motion (issue 13, part 2), for every registered id;
and the estimator never reads the truth the radar publishes beside its measurements.

With a test-only estimator that adds a known bias to every estimate, each observation
entry that depends on the ego's motion must differ from the base env's under the same seed
and actions, and every entry ``docs/environments.md`` lists as simulator-given must equal
it. The per-type list of entries below is the table of that page.
"""

from __future__ import annotations

import dataclasses
import inspect

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.envs.registration import load_env_creator
from gymnasium.error import DependencyNotInstalled
from gymnasium.utils.env_checker import data_equivalence
from highway_env.envs.common.observation import (
    KinematicObservation,
    KinematicsGoalObservation,
    OccupancyGridObservation,
    TimeToCollisionObservation,
)
from highway_env.envs.lane_keeping_env import LaneKeepingEnv

import radar_ego_env  # noqa: F401  (registers the ids)
from radar_ego_env.envs import base_env_ids, multi_agent_env_ids, radar_ego_id
from radar_ego_env.estimation import tracker
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter, virtual_mounts
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.highway import EgoEstimate, ego_motion_state, write_ego_estimate
from radar_ego_env.highway.multi_agent import ControlledVehicleView
from radar_ego_env.radar import CycleTruth, RadarCycle
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor, TrueEgoMotionObservation

ALL_IDS = list(base_env_ids())

#: Added to every estimate: (yaw_rate rad/s, vx m/s, vy m/s). vx down by 6 m/s moves the
#: TTC closing speeds by most of a grid cell in u-turn and two-way.
BIAS = np.array([0.3, -6.0, 1.0])
STEPS = 6


class BiasedEstimator:
    """An estimator whose every estimate is the real one plus :data:`BIAS`."""

    def __init__(self, inner) -> None:
        self.inner = inner

    def estimate_batch(self, *args, **kwargs):
        batch = self.inner.estimate_batch(*args, **kwargs)
        return dataclasses.replace(batch, state=np.asarray(batch.state) + BIAS)

    def __getattr__(self, name):
        return getattr(self.inner, name)


@pytest.fixture
def biased(monkeypatch):
    """Bias both estimator paths: the multi-radar estimator (synchronous cycles, sliding
    groups) and the asynchronous filter's output (the default radar timing); the filter's
    per-radar fit stays unbiased, so its state is the real one and only what it reports
    carries the bias."""
    build = EstimatorSettings.build

    def biased_build(self, *args, **kwargs):
        return BiasedEstimator(build(self, *args, **kwargs))

    def unbiased_fit(settings, mounts, rng):
        return build(settings.replace(dof=2), virtual_mounts(mounts), seed=rng)

    push_batch = AsyncEgoMotionFilter.push_batch

    def biased_push_batch(self, *args, **kwargs):
        result = push_batch(self, *args, **kwargs)
        return dataclasses.replace(result, state=np.asarray(result.state) + BIAS)

    monkeypatch.setattr(EstimatorSettings, "build", biased_build)
    monkeypatch.setattr(tracker, "fit_estimator", unbiased_fit)
    monkeypatch.setattr(AsyncEgoMotionFilter, "push_batch", biased_push_batch)


def small_config(base_id: str, **overrides) -> dict:
    creator = load_env_creator(gym.spec(base_id).entry_point)
    parameters = inspect.signature(creator).parameters
    takes_config = "config" in parameters or any(
        p.kind is p.VAR_KEYWORD for p in parameters.values()
    )
    if not takes_config:
        return {}
    defaults = creator.default_config()
    small = {"vehicles_count": 6, "initial_vehicle_count": 6, **overrides}
    config = {key: value for key, value in small.items() if key in defaults}
    return {"config": config} if config else {}


def make_pair(base_id: str, radar=None, truth: bool = False, **overrides):
    """(RadarEgo env, base env); ``truth``: the base observes its true motion through the
    same writers (``TrueEgoMotionObservation``: the ego row's velocity with its true slip,
    which highway-env's own row drops), the reference for a noise-free radar."""
    kwargs = small_config(base_id, **overrides)
    try:
        env = gym.make(radar_ego_id(base_id), radar=radar, **kwargs)
        base = gym.make(base_id, **kwargs)
    except DependencyNotInstalled as err:
        pytest.skip(str(err))
    return env, (TrueEgoMotionObservation(base) if truth else base)


def paired_rollout(env, base, steps: int = STEPS, seed: int = 3):
    """Yield (obs, base_obs, base env) after reset and after each of the same actions."""
    obs, _ = env.reset(seed=seed)
    base_obs, _ = base.reset(seed=seed)
    base.action_space.seed(seed)
    yield obs, base_obs
    for _ in range(steps):
        action = base.action_space.sample()
        obs, *_, done, truncated, _ = env.step(action)
        base_obs, *_, base_done, base_truncated, _ = base.step(action)
        yield obs, base_obs
        if done or truncated or base_done or base_truncated:
            return


CHECKED = {"entries": 0}


def assert_differs(a, b, where=None) -> None:
    a, b = np.asarray(a), np.asarray(b)
    where = np.ones(a.shape, bool) if where is None else np.broadcast_to(where, a.shape)
    CHECKED["entries"] += int(where.sum())
    same = (a == b) & where
    assert not same.any(), f"ego-motion entries equal to the base env's at {np.argwhere(same)}"


def depends(component: float, value, clip: bool):
    """Where an entry ``value`` (base env's) can move with the ego's speed: a world
    component of the ego's heading direction not zero (highway-env's ego velocity is
    speed times the heading direction) and not clipped at the range's end."""
    value = np.asarray(value)
    mask = np.full(value.shape, abs(component) > 1e-3)
    return mask & ~(np.abs(value) >= 1.0) if clip else mask


def check_kinematics(obs_type, base, obs, base_obs) -> None:
    features = list(obs_type.features)
    heading = float(base.unwrapped.vehicle.heading)
    components = {"vx": np.cos(heading), "vy": np.sin(heading)}
    clip = bool(obs_type.normalize and obs_type.clip)
    motion = [features.index(f) for f in ("vx", "vy") if f in features]
    given = [i for i in range(len(features)) if i not in motion]
    np.testing.assert_array_equal(obs[:, given], base_obs[:, given])
    for column in motion:
        component = components[features[column]]
        assert_differs(
            obs[0, column], base_obs[0, column], depends(component, base_obs[0, column], clip)
        )
        if obs_type.absolute:  # others over ground = measured relative + ego estimate
            present = base_obs[1:, features.index("presence")] > 0
            where = present & depends(component, base_obs[1:, column], clip)
            assert_differs(obs[1:, column], base_obs[1:, column], where)
        else:  # relative velocities: what the sensor measures, simulator-given
            np.testing.assert_array_equal(obs[1:, column], base_obs[1:, column])


def check_goal(obs_type, base, obs, base_obs) -> None:
    features = list(obs_type.features)
    heading = float(base.unwrapped.vehicle.heading)
    components = {"vx": np.cos(heading), "vy": np.sin(heading)}
    np.testing.assert_array_equal(obs["desired_goal"], base_obs["desired_goal"])
    for key in ("observation", "achieved_goal"):
        for index, name in enumerate(features):
            if name in components:
                where = depends(components[name], base_obs[key][index], clip=False)
                assert_differs(obs[key][index], base_obs[key][index], where)
            else:
                assert obs[key][index] == base_obs[key][index]


def check_lane_keeping(obs, base_obs) -> None:
    np.testing.assert_array_equal(obs["state"][:2], base_obs["state"][:2])  # y, heading
    assert_differs(obs["state"][2:], base_obs["state"][2:])  # lateral speed, yaw rate
    assert_differs(obs["derivative"], base_obs["derivative"])  # all four rates
    np.testing.assert_array_equal(obs["reference_state"], base_obs["reference_state"])


@pytest.mark.parametrize("base_id", ALL_IDS)
def test_every_ego_motion_entry_comes_from_the_estimate(base_id: str, biased) -> None:
    env, base = make_pair(base_id)
    obs_type = None
    ttc_differs = []
    CHECKED["entries"] = 0
    for obs, base_obs in paired_rollout(env, base):
        obs_type = base.unwrapped.observation_type
        if isinstance(base.unwrapped, LaneKeepingEnv):
            check_lane_keeping(obs, base_obs)
        elif isinstance(obs_type, KinematicsGoalObservation):
            check_goal(obs_type, base, obs, base_obs)
        elif isinstance(obs_type, KinematicObservation):  # Kinematics, ExitObservation
            check_kinematics(obs_type, base, obs, base_obs)
        elif isinstance(obs_type, TimeToCollisionObservation):
            ttc_differs.append(not np.array_equal(obs, base_obs))
        else:  # OccupancyGrid (presence, on_road), random-road's Dict, any other type
            assert data_equivalence(obs, base_obs, exact=True)
    if isinstance(obs_type, TimeToCollisionObservation):
        # the whole grid is recomputed; it moves when a closing speed crosses a cell
        assert any(ttc_differs), "the TTC grid never followed the estimated speed"
    elif isinstance(obs_type, KinematicObservation) or isinstance(base.unwrapped, LaneKeepingEnv):
        assert CHECKED["entries"] > 0  # the rollout reached ego-motion entries at all
    env.close()
    base.close()


def test_occupancy_grid_velocity_layers_are_relative_and_simulator_given(biased) -> None:
    """racetrack with velocity layers: relative velocities (the ego's own cell is zero)."""
    observation = {
        "type": "OccupancyGrid",
        "features": ["presence", "vx", "vy", "on_road"],
        "grid_size": [[-18, 18], [-18, 18]],
        "grid_step": [3, 3],
        "align_to_vehicle_axes": True,
    }
    env, base = make_pair("racetrack-v1", observation=observation, other_vehicles=2)
    for obs, base_obs in paired_rollout(env, base, steps=3):
        assert isinstance(base.unwrapped.observation_type, OccupancyGridObservation)
        np.testing.assert_array_equal(obs, base_obs)
    env.close()
    base.close()


#: Exact equality needs a cycle of all radars at the end of every step, i.e. synchronous
#: radars: under the default ``"async"`` timing the latest cycle is up to one radar period
#: (77 ms) older than the observation, so a noise-free estimate lags the truth by that much.
NOISE_FREE = {
    "timing": "substep",
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0.0,
}


@pytest.mark.parametrize("base_id", ["lane-keeping-v0", "roundabout-v1", "u-turn-v1"])
def test_a_noise_free_radar_reproduces_the_base_envs_entries(base_id: str) -> None:
    """An exact estimate gives back highway-env's own values: the recomputed entries are
    highway-env's functions at the estimate (derivative, others over ground, TTC grid)."""
    # lane-keeping's own uniform state and derivative noise off: the estimate replaces it
    env, base = make_pair(
        base_id, radar=NOISE_FREE, truth=True, state_noise=0.0, derivative_noise=0.0
    )
    for obs, base_obs in paired_rollout(env, base, steps=4):
        if isinstance(obs, dict):
            for key, value in base_obs.items():
                np.testing.assert_allclose(obs[key], value, atol=1e-5)
        else:
            np.testing.assert_allclose(obs, base_obs, atol=1e-5)
    env.close()
    base.close()


SHUFFLED = {
    "type": "Kinematics",
    "absolute": True,
    "order": "shuffled",
    "features_range": {"x": [-100, 100], "y": [-100, 100], "vx": [-15, 15], "vy": [-15, 15]},
}


def test_shuffled_absolute_rows_follow_the_estimate(biased) -> None:
    """Rows permuted by the env's generator: the error is added to the present rows."""
    env, base = make_pair("roundabout-v1", observation=SHUFFLED)
    CHECKED["entries"] = 0
    for obs, base_obs in paired_rollout(env, base):
        check_kinematics(base.unwrapped.observation_type, base, obs, base_obs)
    assert CHECKED["entries"] > 0
    env.close()
    base.close()


def test_shuffled_absolute_rows_with_a_noise_free_radar_are_the_base_envs() -> None:
    env, base = make_pair("roundabout-v1", radar=NOISE_FREE, truth=True, observation=SHUFFLED)
    for obs, base_obs in paired_rollout(env, base, steps=4):
        np.testing.assert_allclose(obs, base_obs, atol=1e-5)
    env.close()
    base.close()


class PoisonedTruth(gym.Wrapper):
    """Replaces the truth beside the radar's measurements (``info["radar"]["truth"]``) by
    NaNs and impossible labels: what the estimator must never read."""

    def _poison(self, info):
        radar = info["radar"]
        poisoned = tuple(
            CycleTruth(np.full(3, np.nan), np.full(3, np.nan), np.full(len(t), 9, np.int8))
            for t in radar["truth"]
        )
        return {**info, "radar": radar.with_items(truth=poisoned)}

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return obs, self._poison(info)

    def step(self, action):
        *out, info = self.env.step(action)
        return (*out, self._poison(info))


@pytest.mark.parametrize("timing", ["async", "substep"])
@pytest.mark.parametrize("async_estimator", ["filter", "groups"])
def test_the_estimator_never_reads_the_truth(timing: str, async_estimator: str) -> None:
    """The estimates, their covariances, validity and inlier masks are the same when the
    truth beside the measurements is garbage: the estimator sees the measurements only
    (``RadarCycle`` has no truth field at all)."""
    assert not {f.name for f in dataclasses.fields(RadarCycle)} & {"label", "ego_state", "pose"}

    def run(poison: bool):
        base = gym.make("highway-fast-v0", config={"vehicles_count": 6}).unwrapped
        radar = RadarSensor(base, radar={"timing": timing, "detection_probability": 0.7})
        env = EgoMotionObservation(
            PoisonedTruth(radar) if poison else radar,
            ego_motion={"async_estimator": async_estimator},
        )
        _, info = env.reset(seed=5)
        steps = [info["ego_motion"]["cycles"]]
        for action in (0, 1, 2):
            steps.append(env.step(action)[-1]["ego_motion"]["cycles"])
        return steps

    for clean, poisoned in zip(run(False), run(True), strict=True):
        assert np.all(np.isnan(poisoned.truth))
        for name in ("estimate", "covariance", "valid", "held_estimate", "held_covariance"):
            np.testing.assert_array_equal(getattr(poisoned, name), getattr(clean, name))
        for a, b in zip(poisoned.stationary, clean.stationary, strict=True):
            np.testing.assert_array_equal(a, b)


# ------------------------------------------------------------------ multi-agent (issue 23)

MULTI_AGENT_IDS = list(multi_agent_env_ids())

#: A single-agent id configured with three controlled vehicles, as highway-env accepts it.
THREE_CONTROLLED = {
    "controlled_vehicles": 3,
    "vehicles_count": 3,
    "observation": {
        "type": "MultiAgentObservation",
        "observation_config": {"type": "Kinematics", "absolute": True},
    },
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
}


def multi_agent_pairs(base_id: str, radar=None, truth: bool = False):
    """(RadarEgo env, base env) of a multi-agent scenario; ``truth`` as for make_pair."""
    config = THREE_CONTROLLED if base_id == "highway-fast-v0" else {"initial_vehicle_count": 4}
    env = gym.make(radar_ego_id(base_id), radar=radar, config=config)
    base = gym.make(base_id, config=config)
    if truth:
        base = TrueMultiAgent(base)
    return env, base


class TrueMultiAgent(gym.Wrapper):
    """Each controlled vehicle's entry written with its true motion through the same
    writer (the multi-agent truth reference of a noise-free radar)."""

    def _write(self, obs):
        out = []
        for k, entry in enumerate(obs):
            view = ControlledVehicleView(self.env.unwrapped, k)
            state = ego_motion_state(view.vehicle)
            estimate = EgoEstimate(state=state, observed_state=state, true_state=state)
            out.append(write_ego_estimate(view, entry, estimate))
        return tuple(out)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        return self._write(obs), info

    def step(self, action):
        obs, *rest = self.env.step(action)
        return (self._write(obs), *rest)


def multi_agent_rollout(env, base, steps: int = STEPS, seed: int = 3):
    obs, _ = env.reset(seed=seed)
    base_obs, _ = base.reset(seed=seed)
    base.action_space.seed(seed)
    yield obs, base_obs
    for _ in range(steps):
        action = base.action_space.sample()
        obs, _, done, truncated, _ = env.step(action)
        base_obs, *_ = base.step(action)
        yield obs, base_obs
        if np.any(done) or truncated:
            return


@pytest.mark.parametrize("base_id", [*MULTI_AGENT_IDS, "highway-fast-v0"])
def test_every_vehicles_entry_comes_from_its_own_estimate(base_id: str, biased) -> None:
    """Each controlled vehicle's observation entry: its ego row (and, absolute, the others'
    velocities over ground) from its own estimate, everything else the base env's."""
    env, base = multi_agent_pairs(base_id)
    CHECKED["entries"] = 0
    for obs, base_obs in multi_agent_rollout(env, base):
        assert len(obs) == len(base_obs) == len(base.unwrapped.controlled_vehicles) > 1
        for k, (entry, base_entry) in enumerate(zip(obs, base_obs, strict=True)):
            view = ControlledVehicleView(base.unwrapped, k)
            check_kinematics(view.observation_type, view, entry, base_entry)
    assert CHECKED["entries"] > 0
    env.close()
    base.close()


@pytest.mark.parametrize("base_id", [*MULTI_AGENT_IDS, "highway-fast-v0"])
def test_a_noise_free_radar_reproduces_every_vehicles_entry(base_id: str) -> None:
    """An exact estimate of each vehicle's own motion gives back its entry of the truth
    run: no vehicle's entry is written from another vehicle's estimate."""
    env, base = multi_agent_pairs(base_id, radar=NOISE_FREE, truth=True)
    for obs, base_obs in multi_agent_rollout(env, base, steps=4):
        for entry, base_entry in zip(obs, base_obs, strict=True):
            np.testing.assert_allclose(entry, base_entry, atol=1e-5)
    env.close()
    base.close()
