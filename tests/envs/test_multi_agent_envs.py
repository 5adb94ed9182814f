"""Radars on every controlled vehicle: highway-env's multi-agent scenarios (issue 23)."""

from __future__ import annotations

import collections
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env, data_equivalence
from highway_env.envs.common.abstract import MultiAgentWrapper
from highway_env.envs.common.observation import MultiAgentObservation

import radar_ego_env
from radar_ego_env.envs import base_env_ids, multi_agent_env_ids, radar_ego_id
from radar_ego_env.highway import SubstepHook
from radar_ego_env.radar import LABEL_MOVING
from radar_ego_env.wrappers import MultiAgentEgoMotionObservation, MultiAgentRadarSensor

MULTI_IDS = list(multi_agent_env_ids())

#: highway-fast with three controlled vehicles, as highway-env's own multi-agent docs
#: configure a single-agent scenario.
THREE = {
    "controlled_vehicles": 3,
    "vehicles_count": 3,
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
}
SMALL_INTERSECTION = {"initial_vehicle_count": 3, "spawn_probability": 0.2}


def make(base_id: str = "intersection-multi-agent-v2", **kwargs) -> gym.Env:
    config = THREE if base_id == "highway-fast-v0" else SMALL_INTERSECTION
    return gym.make(radar_ego_id(base_id), **{"config": config, **kwargs})


def make_base(base_id: str = "intersection-multi-agent-v2") -> gym.Env:
    config = THREE if base_id == "highway-fast-v0" else SMALL_INTERSECTION
    return gym.make(base_id, config=config)


def find(env: gym.Env, kind: type) -> gym.Env:
    while not isinstance(env, kind):
        env = env.env
    return env


def rollout(env: gym.Env, seed: int, steps: int) -> list[tuple]:
    obs, info = env.reset(seed=seed)
    info.pop("action", None)  # a sample of highway-env's fresh, unseeded action space
    info.pop("rewards", None)
    info.pop("agents_rewards", None)
    env.action_space.seed(seed)
    out = [(obs, info)]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        out.append((obs, reward, terminated, truncated, info))
        done = any(terminated) if isinstance(terminated, tuple) else terminated
        if done or truncated:
            break
    return out


def traffic(env: gym.Env) -> np.ndarray:
    return np.array([[*v.position, v.heading, v.speed] for v in env.unwrapped.road.vehicles])


# ---------------------------------------------------------------------------- registration


def test_multi_agent_ids_are_the_newest_multi_agent_highway_env_ids() -> None:
    """Independent check: build every newest highway-env env and look at what it is."""
    specs = [
        s
        for s in gym.registry.values()
        if str(s.entry_point).startswith("highway_env.") and s.namespace is None
    ]
    newest: dict[str, int] = {}
    for spec in specs:
        newest[spec.name] = max(newest.get(spec.name, -1), spec.version or 0)
    expected = set()
    for spec in specs:
        if (spec.version or 0) != newest[spec.name] or spec.id in base_env_ids():
            continue
        env = gym.make(spec.id)
        unwrapped = env.unwrapped
        wrappers = []
        current = env
        while isinstance(current, gym.Wrapper):
            wrappers.append(current)
            current = current.env
        if (
            len(unwrapped.controlled_vehicles) > 1
            or isinstance(unwrapped.observation_type, MultiAgentObservation)
            or any(isinstance(w, MultiAgentWrapper) for w in wrappers)
        ):
            expected.add(spec.id)
        env.close()
    assert set(MULTI_IDS) == expected and "intersection-multi-agent-v2" in expected
    assert not set(MULTI_IDS) & set(base_env_ids())
    for base_id in MULTI_IDS:
        assert radar_ego_id(base_id) in gym.registry


def test_the_spec_keeps_highway_envs_multi_agent_wrapper() -> None:
    env = make()
    assert isinstance(find(env, MultiAgentWrapper).env, MultiAgentEgoMotionObservation)
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(env.action_space.sample())
    # highway-env's multi-agent conventions: per-agent rewards and terminations
    assert isinstance(reward, tuple) and len(reward) == 2 and reward == info["agents_rewards"]
    assert isinstance(terminated, tuple) and all(isinstance(t, bool) for t in terminated)
    env.close()


def test_single_agent_id_with_multi_agent_config() -> None:
    env = make("highway-fast-v0")
    obs, info = env.reset(seed=0)
    base = env.unwrapped
    assert len(base.controlled_vehicles) == 3 and len(obs) == 3
    assert env.observation_space == make_base("highway-fast-v0").observation_space
    obs, *_, info = env.step(env.action_space.sample())
    assert obs in env.observation_space
    assert len(info["radar"]) == len(info["ego_motion"]) == 3
    for em in info["ego_motion"]:
        assert em["valid"] and em["estimate"].shape == (3,)
    env.close()


def test_bad_per_vehicle_settings_raise_one_line() -> None:
    with pytest.raises(ValueError, match="faults lists 2 settings for 3 controlled vehicles"):
        make("highway-fast-v0", faults=[{}, {}])
    with pytest.raises(ValueError, match="must be a dict or None"):
        make("highway-fast-v0", radar=[{}, 3, {}])
    with pytest.raises(ValueError, match=r"reflector_spacing.*same for every vehicle"):
        make("highway-fast-v0", radar=[{}, {"reflector_spacing": 4.0}, {}])
    with pytest.raises(ValueError, match="unknown radar config"):
        make(radar={"not_a_key": 1})
    base = gym.make("highway-fast-v0").unwrapped
    with pytest.raises(ValueError, match="MultiAgentObservation"):
        MultiAgentRadarSensor(base)


# ---------------------------------------------------------------------------- compliance


def checker_warnings(env: gym.Env) -> collections.Counter:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env, skip_render_check=True)
    return collections.Counter((w.category, w.filename, str(w.message)) for w in caught)


@pytest.mark.parametrize("base_id", [*MULTI_IDS, "highway-fast-v0"])
def test_gymnasium_checker(base_id: str) -> None:
    """gymnasium's check_env passes, warning about nothing it does not warn about on the
    base env (highway-env's tuple rewards: its own MultiAgentWrapper's)."""
    env, base = make(base_id), make_base(base_id)
    ours, theirs = checker_warnings(env), checker_warnings(base)
    unexpected = {k for k in ours if k not in theirs and "is different from" not in k[2]}
    assert unexpected == set()
    env.close()
    base.close()


@pytest.mark.parametrize("base_id", [*MULTI_IDS, "highway-fast-v0"])
def test_same_seed_rollouts_and_the_traffic_is_the_base_envs(base_id: str) -> None:
    env = make(base_id)
    first, second = rollout(env, 3, 3), rollout(env, 3, 3)
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        assert data_equivalence(a, b, exact=True)
    assert all(step[0] in env.observation_space for step in first)
    base = make_base(base_id)
    assert env.observation_space == base.observation_space  # a drop-in by default
    assert env.action_space == base.action_space
    rollout(env, 5, 2)
    rollout(base, 5, 2)
    np.testing.assert_array_equal(traffic(env), traffic(base))
    env.close()
    base.close()


@pytest.mark.parametrize("base_id", [*MULTI_IDS, "highway-fast-v0"])
def test_pickle_round_trip(base_id: str) -> None:
    env = make(base_id)
    env.reset(seed=2)
    env.step(env.action_space.sample())
    clone = pickle.loads(pickle.dumps(env))
    action = env.action_space.sample()
    a, b = env.step(action), clone.step(action)
    np.testing.assert_array_equal(traffic(env), traffic(clone))
    assert data_equivalence(a, b, exact=True)
    assert SubstepHook.callback_of(clone).__self__.env.unwrapped is clone.unwrapped


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode: str) -> None:
    envs = gym.make_vec(
        "RadarEgo/highway-fast-v0", num_envs=2, vectorization_mode=mode, config=THREE
    )
    obs, infos = envs.reset(seed=[0, 1])
    assert obs in envs.observation_space
    obs, _, _, _, infos = envs.step(envs.action_space.sample())
    assert obs in envs.observation_space
    for per_env in infos["ego_motion"]:  # kept whole: a tuple per env, one entry per vehicle
        assert isinstance(per_env, tuple) and len(per_env) == 3
    envs.close()


def test_make_vec_of_tuple_rewards_fails_as_highway_envs_own() -> None:
    """highway-env's MultiAgentWrapper returns a tuple of rewards, which gymnasium's
    SyncVectorEnv cannot write into its float array of rewards: the RadarEgo id fails
    exactly where its base id does."""
    for env_id in (MULTI_IDS[0], radar_ego_id(MULTI_IDS[0])):
        envs = gym.make_vec(env_id, num_envs=2, config=SMALL_INTERSECTION)
        envs.reset(seed=[0, 1])
        with pytest.raises(ValueError, match="setting an array element with a sequence"):
            envs.step(envs.action_space.sample())
        envs.close()


def test_async_vector_envs_of_tuple_terminations_reset_after_every_step_as_upstream() -> None:
    """AsyncVectorEnv raises nothing, but its worker's ``autoreset = terminated or
    truncated`` takes highway-env's tuple of per-agent terminations (never empty) as true:
    every second step is an autoreset (scalar reward 0), for the base id as for ours."""
    for env_id in (MULTI_IDS[0], radar_ego_id(MULTI_IDS[0])):
        envs = gym.vector.AsyncVectorEnv(
            [lambda i=env_id: gym.make(i, config=SMALL_INTERSECTION)] * 2
        )
        envs.reset(seed=[0, 1])
        first = envs.step(envs.action_space.sample())
        second = envs.step(envs.action_space.sample())
        envs.close()
        assert first[1].shape == (2, 2) and not first[2].any()  # per agent, nobody ended
        assert second[1].shape == (2,) and not second[1].any()  # ... yet both were reset


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_of_the_cooperative_form(mode: str) -> None:
    """``per_agent_rewards=False``: highway-env's own float reward (the mean of its
    per-agent rewards) and bool terminated, which vector envs stack."""
    envs = gym.make_vec(
        radar_ego_id(MULTI_IDS[0]), num_envs=2, vectorization_mode=mode,
        config=SMALL_INTERSECTION, per_agent_rewards=False,
    )  # fmt: skip
    obs, _ = envs.reset(seed=[0, 1])
    for _ in range(3):
        obs, reward, terminated, _, infos = envs.step(envs.action_space.sample())
        assert obs in envs.observation_space and terminated.dtype == bool
        agents = np.array([list(r) for r in infos["agents_rewards"]], dtype=float)
        np.testing.assert_allclose(reward, agents.mean(axis=1))
        assert all(isinstance(e, tuple) and len(e) == 2 for e in infos["ego_motion"])
    envs.close()


def test_the_cooperative_form_passes_the_checker_without_highway_envs_tuple_warnings() -> None:
    env = make(per_agent_rewards=False)
    assert not any(isinstance(w, MultiAgentWrapper) for w in wrappers_of(env))
    warned = {k[2] for k in checker_warnings(env)}
    assert not [w for w in warned if "tuple" in w], warned
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(env.action_space.sample())
    assert isinstance(reward, float) and isinstance(terminated, bool)
    assert reward == pytest.approx(np.mean(info["agents_rewards"]))
    clone = pickle.loads(pickle.dumps(env))  # and it pickles
    assert clone.spec.kwargs["per_agent_rewards"] is False
    env.close()


def wrappers_of(env: gym.Env) -> list[gym.Env]:
    out = []
    while isinstance(env, gym.Wrapper):
        out.append(env)
        env = env.env
    return out


def test_render_draws_every_vehicles_detections(monkeypatch) -> None:
    """Each controlled vehicle's detections are drawn, around that vehicle."""
    drawn = []
    draw = radar_ego_env.highway.overlays.draw_detections

    def recording(env, cycle, *args, **kwargs):
        drawn.append((env.unwrapped.vehicle, cycle))
        return draw(env, cycle, *args, **kwargs)

    monkeypatch.setattr(radar_ego_env.highway.overlays, "draw_detections", recording)
    env = make(render_mode="rgb_array")
    base = gym.make(MULTI_IDS[0], config=SMALL_INTERSECTION, render_mode="rgb_array")
    env.reset(seed=0)
    base.reset(seed=0)
    for _ in range(2):
        action = env.action_space.sample()
        *_, info = env.step(action)
        base.step(action)
    drawn.clear()
    frame, base_frame = env.render(), base.render()
    assert frame.shape == base_frame.shape and np.any(frame != base_frame)
    vehicles = env.unwrapped.controlled_vehicles
    for k, vehicle in enumerate(vehicles):  # each vehicle's own cycles, at its own pose
        own = [cycle for v, cycle in drawn if v is vehicle]
        assert own and all(any(c is cycle for c in radar_cycles(info, k)) for cycle in own)
    env.close()
    base.close()


def test_spec_round_trips_through_json() -> None:
    env = make(faults=[{}, {"dropout_sensors": [1]}])
    spec = gym.envs.registration.EnvSpec.from_json(env.spec.to_json())
    assert [w.name for w in spec.additional_wrappers] == [
        "MultiAgentRadarSensor",
        "MultiAgentEgoMotionObservation",
        "MultiAgentWrapper",
    ]
    again = gym.make(spec)
    _, info = again.reset(seed=0)
    assert find(again, MultiAgentRadarSensor).vehicle_radars[1].faults["dropout_sensors"] == (1,)
    assert len(info["ego_motion"]) == 2


# ---------------------------------------------------------------------------- per vehicle


def radar_cycles(info: dict, k: int) -> tuple:
    return info["radar"][k]["cycles"]


def test_each_vehicles_radars_see_the_other_controlled_vehicles_and_the_same_road() -> None:
    """No traffic but the controlled vehicles: every moving detection is another
    controlled vehicle's; one controlled vehicle alone sees nothing moving. (They start
    in one lane, one behind the other: radars wide enough to see straight ahead.)"""
    config = {**THREE, "vehicles_count": 0, "controlled_vehicles": 2}
    wide = {"fov": np.deg2rad(70)}
    env = gym.make("RadarEgo/highway-fast-v0", config=config, radar=wide)
    env.reset(seed=4)
    moving = [0, 0]
    for _ in range(3):
        *_, info = env.step(env.action_space.sample())
        for k in range(2):
            moving[k] += sum(
                int(np.sum(t.label == LABEL_MOVING)) for t in info["radar"][k]["truth"]
            )
    assert all(count > 0 for count in moving)
    sensor = find(env, MultiAgentRadarSensor)
    first, second = (r.scene.reflectors for r in sensor.vehicle_radars)
    np.testing.assert_array_equal(first, second)  # the same roadside reflectors
    alone = gym.make(
        "RadarEgo/highway-fast-v0", config={**config, "controlled_vehicles": 1}, radar=wide
    )
    alone.reset(seed=4)
    *_, info = alone.step(alone.action_space.sample())
    assert not any(np.any(t.label == LABEL_MOVING) for t in info["radar"][0]["truth"])


def test_each_vehicle_has_its_own_estimate_of_its_own_motion() -> None:
    env = make("highway-fast-v0", radar={"timing": "substep"})
    env.reset(seed=1)
    # DiscreteMetaAction: FASTER, SLOWER, IDLE (not a sample of the unseeded action space:
    # the vehicles must end up at different speeds)
    for _ in range(2):
        *_, info = env.step((3, 4, 1))
    vehicles = env.unwrapped.controlled_vehicles
    for k, em in enumerate(info["ego_motion"]):
        # the truth each vehicle's estimate is of is that vehicle's own motion
        np.testing.assert_allclose(em["truth"], radar_ego_env.highway.ego_motion_state(vehicles[k]))
        assert abs(em["estimate"][1] - em["truth"][1]) < 0.5  # m/s, a few sigma of one cycle
    speeds = {round(float(v.speed), 3) for v in vehicles}
    assert len(speeds) > 1  # different vehicles, different motions, different estimates


def test_noise_streams_are_independent_per_vehicle_and_seeded() -> None:
    """Changing vehicle 2's radar leaves vehicles 0 and 1's cycles bit-identical; the same
    seed again gives the same cycles; vehicles with the same settings draw different noise."""

    def cycles(radar) -> list:
        env = make("highway-fast-v0", radar=radar)
        env.reset(seed=7)
        env.action_space.seed(7)
        *_, info = env.step(env.action_space.sample())
        return [[c.to_dict() for c in radar_cycles(info, k)] for k in range(3)]

    same = {"sigma_velocity": 0.1}
    reference = cycles(same)
    again = cycles(same)
    other = cycles([same, same, {"sigma_velocity": 0.3, "clutter_per_scan": 8}])
    for k in range(3):
        assert data_equivalence(reference[k], again[k], exact=True)
    for k in range(2):
        assert data_equivalence(reference[k], other[k], exact=True)
    assert not data_equivalence(reference[2], other[2], exact=True)
    # different streams: the rng states of the vehicles differ after the same draws
    env = make("highway-fast-v0")
    env.reset(seed=7)
    states = [
        r.rng.bit_generator.state["state"] for r in find(env, MultiAgentRadarSensor).vehicle_radars
    ]
    assert len({s["state"] for s in states}) == 3


def test_faults_for_all_and_per_vehicle() -> None:
    env = make(
        "highway-fast-v0", faults=[{}, {"dropout_sensors": [0, 2], "dropout_probability": 1.0}, {}]
    )
    env.reset(seed=0)
    seen = [set(), set(), set()]
    for _ in range(2):
        *_, info = env.step(env.action_space.sample())
        for k in range(3):
            for cycle in radar_cycles(info, k):
                seen[k] |= set(np.unique(cycle.sensor).tolist())
    assert seen[1] <= {1, 3} and {0, 2} <= seen[0] | seen[2]
    everyone = make("highway-fast-v0", faults={"dropout_sensors": [3], "dropout_probability": 1.0})
    everyone.reset(seed=0)
    *_, info = everyone.step(everyone.action_space.sample())
    for k in range(3):
        assert all(3 not in cycle.sensor for cycle in radar_cycles(info, k))
    sensor = find(everyone, MultiAgentRadarSensor)
    sensor.set_faults([{}, {}, {"dropout_sensors": [1], "dropout_probability": 1.0}])
    *_, info = everyone.step(everyone.action_space.sample())
    assert any(3 in cycle.sensor for cycle in radar_cycles(info, 0))
    assert all(1 not in cycle.sensor for cycle in radar_cycles(info, 2))


def test_mounts_per_vehicle() -> None:
    front = [[5.0, 0.0, 0.0]]
    env = make("highway-fast-v0", radar=[{"mounts": front}, {}, {}])
    _, info = env.reset(seed=0)
    assert info["radar"][0]["mounts"].shape == (1, 3) and info["radar"][1]["mounts"].shape == (4, 3)
    *_, info = env.step(env.action_space.sample())
    assert info["ego_motion"][0]["estimate"].shape == (3,)
