"""Unsynchronised radars (``radar={"timing": "async"}``): clocks, interpolation, estimation.

References: each radar's clock written out (phase + n / rate), the synchronous env's own
cycles at the sub-step ends (same seed, same traffic), the road-edge reflectors the scene
built, and the Doppler equation written out.
"""

from __future__ import annotations

import copy
import pickle

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env.radar import RadarConfig
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor

NOISE_FREE = {
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0,
    "detection_probability": 1.0,
    "reflector_jitter": 0.0,
}
SYNC = {"timing": "substep"}  # one cycle of all radars per sub-step
RATES = (10.0, 12.5, 20.0, 5.0)  # Hz; the last one fires at highway-fast's sub-step ends
PHASES = (0.03, 0.0, 0.01, 0.0)  # s
ACTIONS = (0, 2, 1, 3)  # lane changes: the yaw rate changes within the step


def base_env() -> gym.Env:
    return gym.make("highway-fast-v0", config={"vehicles_count": 5}).unwrapped


def async_radar(**extra) -> dict:
    return {"timing": "async", "cycle_rates_hz": RATES, "cycle_phases_s": PHASES, **extra}


def doppler_residual(cycle, state: np.ndarray) -> np.ndarray:
    """-v_D - [omega (x sin th - y cos th) + vx cos th + vy sin th] (rigid body, written out)."""
    mount = cycle.mounts[cycle.sensor]
    theta = mount[:, 2] + cycle.azimuth
    omega, vx, vy = state
    predicted = (
        omega * (mount[:, 0] * np.sin(theta) - mount[:, 1] * np.cos(theta))
        + vx * np.cos(theta)
        + vy * np.sin(theta)
    )
    return -cycle.radial_velocity - predicted


def run(env: gym.Env, seed: int = 0) -> list:
    _, info = env.reset(seed=seed)
    infos = [info]
    for action in ACTIONS:
        infos.append(env.step(action)[-1])
    return infos


def test_substep_timing_is_one_cycle_of_all_radars_per_substep() -> None:
    assert RadarConfig.default_config()["timing"] == "async"  # the default: own clocks
    env = RadarSensor(base_env(), radar=SYNC)
    for info in run(env):
        assert set(info["radar"]["cycle_sensors"]) == {(0, 1, 2, 3)}
        assert info["radar"]["timing"] == "substep"
    infos = run(RadarSensor(base_env()))
    assert infos[-1]["radar"]["timing"] == "async"
    scanned = [s for i in infos[1:] for s in i["radar"]["cycle_sensors"]]
    assert {len(s) for s in scanned} == {1}  # default clocks: one radar a cycle


def test_each_radar_scans_on_its_own_clock() -> None:
    env = RadarSensor(base_env(), radar=async_radar())
    infos = run(env)
    first = infos[0]["radar"]
    assert first["cycle_sensors"] == ((0, 1, 2, 3),)  # every radar looks once at reset
    assert first["cycle_times"].tolist() == [0.0]
    times = np.concatenate([i["radar"]["cycle_times"] for i in infos[1:]])
    scanned = [s for i in infos[1:] for s in i["radar"]["cycle_sensors"]]
    cycles = [c for i in infos[1:] for c in i["radar"]["cycles"]]
    end = len(ACTIONS) * 1.0  # s: policy_frequency 1 Hz
    assert np.all(np.diff(times) >= 0)
    for j, (rate, phase) in enumerate(zip(RATES, PHASES, strict=True)):
        n = np.arange(0, int(rate * end) + 2)
        expected = phase + n / rate
        expected = expected[(expected > 1e-12) & (expected <= end + 1e-9)]
        mine = np.array([t for t, s in zip(times, scanned, strict=True) if j in s])
        np.testing.assert_allclose(mine, expected, atol=1e-12)
    for cycle, sensors in zip(cycles, scanned, strict=True):
        assert set(np.unique(cycle.sensor).tolist()) <= set(sensors)
    np.testing.assert_array_equal([c.time for c in cycles], times)  # stamped by the schedule
    assert np.allclose(infos[-1]["radar"]["cycle_periods"], 1.0 / np.array(RATES))


def test_truth_at_substep_ends_is_the_synchronous_envs_and_the_segments_between() -> None:
    """At a sub-step's end the synchronous env's truth; between two sub-steps the pose on
    the straight segment and the motion of that segment: finite differences of the
    synchronous env's poses at the sub-step's two ends (highway-env's explicit Euler), in
    the vehicle frame at the segment's start, at the rear axle."""
    sync = [i["radar"] for i in run(RadarSensor(base_env(), radar={**NOISE_FREE, **SYNC}))]
    asyn = [i["radar"] for i in run(RadarSensor(base_env(), radar=async_radar(**NOISE_FREE)))]
    sync_times = np.concatenate([r["cycle_times"] for r in sync])
    sync_truth = np.concatenate([[t.ego_state for t in r["truth"]] for r in sync])
    sync_pose = np.concatenate([[t.pose for t in r["truth"]] for r in sync])
    rear = 2.5  # m, highway-env's kinematic car: rear axle 2.5 m behind the centre
    checked_end = checked_mid = 0
    for r in asyn[1:]:
        for t, scanned, truth in zip(r["cycle_times"], r["cycle_sensors"], r["truth"], strict=True):
            pose = truth.pose
            k = int(np.searchsorted(sync_times, t - 1e-9))  # the sub-step ending at or after t
            if 3 in scanned:  # 5 Hz radar: exactly at a sub-step end
                assert sync_times[k] == pytest.approx(t, abs=1e-9)
                np.testing.assert_allclose(truth.ego_state, sync_truth[k], atol=1e-12)
                np.testing.assert_allclose(pose, sync_pose[k], atol=1e-9)
                checked_end += 1
            else:
                dt = sync_times[k] - sync_times[k - 1]
                f = (t - sync_times[k - 1]) / dt
                np.testing.assert_allclose(
                    pose[:2], sync_pose[k - 1, :2] + f * (sync_pose[k, :2] - sync_pose[k - 1, :2])
                )
                omega = (sync_pose[k, 2] - sync_pose[k - 1, 2]) / dt
                wx, wy = (sync_pose[k, :2] - sync_pose[k - 1, :2]) / dt  # centre, ISO world
                c, s = np.cos(sync_pose[k - 1, 2]), np.sin(sync_pose[k - 1, 2])
                expected = [omega, c * wx + s * wy, -s * wx + c * wy - rear * omega]
                np.testing.assert_allclose(truth.ego_state, expected, atol=1e-9)
                checked_mid += 1
    assert checked_end >= len(ACTIONS) * 5 - 1 and checked_mid > 100


def test_noise_free_stationary_detections_sit_on_the_reflectors_and_obey_doppler() -> None:
    env = RadarSensor(base_env(), radar=async_radar(**NOISE_FREE))
    infos = run(env)
    reflectors_iso = env.scene.reflectors * np.array([1.0, -1.0])  # ISO world
    rear = 2.5  # m, highway-env's kinematic car: rear axle 2.5 m behind the centre
    n_checked = 0
    for info in infos[1:]:
        r = info["radar"]
        for cycle, truth in zip(r["cycles"], r["truth"], strict=True):
            pose = truth.pose
            stationary = truth.label == 0
            if not stationary.any():
                continue
            x, y, yaw = pose
            origin = np.array([x - rear * np.cos(yaw), y - rear * np.sin(yaw)])
            local = cycle.positions()[stationary]
            c, s = np.cos(yaw), np.sin(yaw)
            world = origin + local @ np.array([[c, s], [-s, c]])
            gap = np.min(np.linalg.norm(world[:, None] - reflectors_iso[None], axis=2), axis=1)
            assert gap.max() < 1e-6
            mask = {"sensor": cycle.sensor[stationary], "azimuth": cycle.azimuth[stationary]}
            sub = type("C", (), {**mask, "mounts": cycle.mounts})
            sub.radial_velocity = cycle.radial_velocity[stationary]
            np.testing.assert_allclose(doppler_residual(sub, truth.ego_state), 0.0, atol=1e-9)
            n_checked += int(stationary.sum())
    assert n_checked > 1000


@pytest.mark.parametrize("estimator", ["filter", "groups"])
def test_estimator_tracks_the_truth_one_radar_at_a_time(estimator: str) -> None:
    env = EgoMotionObservation(
        RadarSensor(base_env(), radar={"timing": "async"}),
        estimator={"dof": 2},
        ego_motion={"async_estimator": estimator},
    )
    assert env.filter is None  # built at reset, from the radar's timing
    env.reset(seed=3)
    assert (env.filter is not None) == (estimator == "filter")
    errors, nees = [], []
    for _ in range(4):
        *_, info = env.step(1)  # IDLE: lane keeping, straight road
        step, radar = info["ego_motion"]["cycles"], info["radar"]
        assert len(step) == len(radar["cycles"]) > 50  # 4 radars at 13-20 Hz, 1 s a step
        np.testing.assert_array_equal(step.time, radar["cycle_times"])
        for mask, cycle in zip(step.stationary, radar["cycles"], strict=True):
            assert mask.shape == (len(cycle),)
        errors.append(step.held_estimate - step.truth)
        for b in np.flatnonzero(step.valid):
            e = (step.estimate[b] - step.truth[b])[:2]
            nees.append(e @ np.linalg.solve(step.covariance[b][:2, :2], e))
    rmse = np.sqrt(np.mean(np.concatenate(errors) ** 2, axis=0))
    # One rear radar's cycle alone hardly sees the yaw rate; the filter carries the others'
    # information forward, the groups path adds their latest cycles: both recover about the
    # substep accuracy on a straight road (substep: about 0.02 rad/s, 0.02 m/s).
    assert rmse[0] < 0.05 and rmse[1] < 0.06
    mean, se = np.mean(nees), np.std(nees) / np.sqrt(len(nees))
    if estimator == "filter":  # consistent: the motion is propagated between radars
        assert 1.0 < mean < 3.0, (mean, se)


@pytest.mark.parametrize(
    ("radar", "match"),
    [
        ({"timing": "sometimes"}, "timing"),
        ({"cycle_rates_hz": [10.0, 10.0]}, "one value per radar"),
        ({"cycle_rates_hz": [0.0, 10.0, 10.0, 10.0]}, "cycle_rates_hz"),
        ({"cycle_phases_s": [0.0, 0.0, 0.0, 0.5]}, r"\[0, 1 / rate\)"),
    ],
)
def test_bad_timing_settings_raise(radar: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RadarConfig.from_dict(radar)


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_a_copy_steps_alike(clone) -> None:
    env = EgoMotionObservation(RadarSensor(base_env(), radar={"timing": "async"}))
    env.reset(seed=4)
    env.step(1)
    twin = clone(pickle.dumps(env)) if clone is pickle.loads else clone(env)
    a, b = env.step(2)[-1], twin.step(2)[-1]
    for x, y in zip(a["radar"]["cycles"], b["radar"]["cycles"], strict=True):
        np.testing.assert_array_equal(x.radial_velocity, y.radial_velocity)
    assert a["ego_motion"]["cycles"] == b["ego_motion"]["cycles"]


def test_noisy_radars_still_determine_the_motion() -> None:
    """sigma_velocity 1 m/s (ten times the default): the filter's yaw-rate std settles at
    0.12-0.21 rad/s, noisy but determined, so its cycles are valid (with a stricter
    "determined" rule two thirds of them were held as undetermined for whole episodes)."""
    env = EgoMotionObservation(RadarSensor(base_env(), radar={"sigma_velocity": 1.0}))
    valid = []
    for seed in range(3):
        env.reset(seed=seed)
        for action in ACTIONS[:3]:
            valid.extend(env.step(action)[-1]["ego_motion"]["cycles"].valid.tolist())
    assert np.mean(valid) > 0.95


@pytest.mark.parametrize("estimator", ["filter", "groups"])
def test_a_step_without_a_new_cycle_keeps_the_estimate(estimator: str) -> None:
    """Slow radars and a fast policy: steps without a cycle republish the last cycles
    (RadarSensor); they must not be estimated again (the filter would apply the same
    measurement twice and shrink its covariance)."""
    env = gym.make(
        "RadarEgo/highway-fast-v0",
        config={"policy_frequency": 5, "vehicles_count": 5},
        radar={"cycle_rates_hz": [1.0] * 4},  # 4 cycles a second against 5 steps a second
        ego_motion={"async_estimator": estimator},
    )
    env.reset(seed=0)
    repeats, previous = 0, None
    for _ in range(12):
        *_, info = env.step(1)
        motion = info["ego_motion"]
        times = motion["cycles"].time
        if previous is not None and np.array_equal(times, previous[0]):
            repeats += 1
            np.testing.assert_array_equal(motion["estimate"], previous[1])
            np.testing.assert_array_equal(motion["covariance"], previous[2])
        previous = (times.copy(), motion["estimate"].copy(), motion["covariance"].copy())
    assert repeats >= 2  # the case happened
