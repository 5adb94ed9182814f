"""``radar-ego evaluate`` of a multi-agent scenario: paired arms, per vehicle and pooled."""

from __future__ import annotations

import csv
import json
import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.loop.multi_agent import pooled_record, run_multi_agent_episode
from radar_ego_env.evaluation.loop.multi_agent_evaluation import VehicleRecordStore
from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore
from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run
from radar_ego_env.wrappers import ControlProbe, TrueEgoMotionObservation

THREE = {
    "controlled_vehicles": 3,
    "vehicles_count": 3,
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
}
SHORT_INTERSECTION = {"duration": 2, "initial_vehicle_count": 2, "spawn_probability": 0.2}


def highway_env_body_motion(vehicle) -> tuple[float, float, float]:
    """(yaw_rate, vx_body, vy_body), ISO, from highway-env's kinematic bicycle directly:
    beta = atan(tan(delta) / 2), centre velocity v (cos, sin) beta, yaw rate v sin(beta) /
    (L / 2); highway-env's y and heading point the other way (notes/highway-env.md)."""
    beta = math.atan(0.5 * math.tan(vehicle.action["steering"]))
    v = vehicle.speed
    return (-v * math.sin(beta) / (vehicle.LENGTH / 2), v * math.cos(beta), -v * math.sin(beta))


# ------------------------------------------------------------------ the truth arm's writer


def test_the_truth_arm_writes_each_vehicles_true_motion_into_its_own_entry() -> None:
    features = ["yaw_rate", "vx_body", "vy_body"]
    env = ControlProbe(
        TrueEgoMotionObservation(
            gym.make("highway-fast-v0", config=THREE), ego_motion={"extra_features": features}
        )
    )
    radar = gym.make(
        "RadarEgo/highway-fast-v0", config=THREE, ego_motion={"extra_features": features}
    )
    assert env.observation_space == radar.observation_space  # the arms observe one layout
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(2):
        obs, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        vehicles = env.unwrapped.controlled_vehicles
        assert len(obs) == len(info["control"]) == 3
        for entry, control, vehicle in zip(obs, info["control"], vehicles, strict=True):
            np.testing.assert_allclose(entry[0, -3:], highway_env_body_motion(vehicle), atol=1e-5)
            assert control["speed"] == vehicle.speed
        assert len({round(float(entry[0, -2]), 3) for entry in obs}) > 1  # their own motions
    env.close()
    radar.close()


# ------------------------------------------------------------------ pooling


def record(seed=1, mode="truth", **values) -> EpisodeRecord:
    return EpisodeRecord(seed=seed, mode=mode, **values)


def test_a_pooled_record_takes_the_episode_as_the_unit() -> None:
    vehicles = [
        record(episode_return=1.0, collided=False, mean_speed=10.0, steps=5,
               control={"lateral_error_rms": 0.2, "offroad_longest": 0.5}),
        record(episode_return=3.0, collided=True, mean_speed=6.0, steps=4,
               control={"lateral_error_rms": float("nan"), "offroad_longest": 2.0}),
        record(episode_return=5.0, collided=False, mean_speed=8.0, steps=5, ended_offroad=True,
               control={"lateral_error_rms": 0.4, "offroad_longest": 0.0}),
    ]  # fmt: skip
    pooled = pooled_record(vehicles)
    assert (pooled.episode_return, pooled.mean_speed, pooled.steps) == (3.0, 8.0, 5)
    assert pooled.collided and pooled.ended_offroad
    assert pooled.control["lateral_error_rms"] == pytest.approx(0.3)  # NaN vehicle left out
    assert pooled.control["offroad_longest"] == 2.0  # the longest, not a mean
    with pytest.raises(ValueError, match="one episode in one arm"):
        pooled_record([record(seed=1), record(seed=2)])


def test_the_store_keeps_a_run_only_when_every_vehicle_is_saved(tmp_path) -> None:
    settings = RunSettings("RadarEgo/intersection-multi-agent-v2", policy="idle")
    store = VehicleRecordStore(ProgressStore(tmp_path, settings))
    store.save((record(7, "radar", steps=3), record(7, "radar", steps=4)))
    store.save((record(7, "truth", steps=5), record(7, "truth", steps=6)))
    loaded = store.load()
    assert sorted(loaded) == [(7, "radar"), (7, "truth")]
    assert [r.steps for r in loaded[(7, "radar")]] == [3, 4]
    assert {r.mode for r in loaded[(7, "radar")]} == {"radar"}
    (tmp_path / "progress" / "7-truth.vehicle1of2.npz").unlink()  # interrupted mid-save
    assert sorted(store.load()) == [(7, "radar")]


# ------------------------------------------------------------------ the command


def rmse(rows: list[dict], name: str) -> float:
    errors = [
        float(r[f"estimate_{name}"]) - float(r[f"truth_{name}"]) for r in rows if r["valid"] == "1"
    ]
    return float(np.sqrt(np.mean(np.square(errors))))


def test_evaluate_reports_every_vehicle_and_the_pooled_vehicles(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    code = main(
        ["evaluate", "--env", "intersection-multi-agent-v2", "--policy", "controller",
         "--config", json.dumps(SHORT_INTERSECTION), "--episodes", "2", "--no-progress",
         "--no-figures", "--out", str(out)]
    )  # fmt: skip
    assert code == 0
    printed = capsys.readouterr().out
    assert (
        "vehicle 0\n" in printed
        and "vehicle 1\n" in printed
        and "pooled over 2 vehicles" in printed
    )
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["vehicles"]) == 2
    rows = []
    for k, vehicle in enumerate(metrics["vehicles"]):
        with (out / f"cycles_vehicle{k}.csv").open() as handle:
            own = list(csv.DictReader(handle))
        rows += own
        # the single-agent summary of this vehicle alone, against its own cycles
        assert vehicle["radar"]["cycles"] == len(own) > 0
        assert vehicle["radar"]["vx_rmse"] == pytest.approx(rmse(own, "vx"), rel=1e-6)
        assert set(vehicle) >= {"truth", "radar", "delta", "verdict", "episodes"}
        assert vehicle["delta"]["lateral_error_rms"]["n"] == 2
    pooled = metrics["pooled"]
    assert pooled["radar"]["cycles"] == len(rows)
    assert pooled["radar"]["yaw_rate_rmse"] == pytest.approx(rmse(rows, "yaw_rate"), rel=1e-6)
    # the episode is the unit of the pooled paired statistics, not the vehicle-episode
    assert pooled["delta"]["lateral_error_rms"]["n"] == 2
    assert pooled["truth"]["episodes"] == 2 and len(pooled["episodes"]) == 2
    assert pooled["verdict"]["verdict"] in ("equivalent", "degraded", "inconclusive")
    # events: an episode counts when any vehicle has one
    for arm in ("truth", "radar"):
        any_collided = [
            max(v["episodes"][e][arm]["collision_rate"] for v in metrics["vehicles"])
            for e in (0, 1)
        ]
        assert pooled[arm]["collision_episodes"] == sum(any_collided)
    run = json.loads((out / "run.json").read_text())
    assert run["vehicles"] == 2 and len(run["seeds"]) == 2
    assert not (out / "progress").exists()  # complete: the store is cleared


def test_both_arms_drive_the_same_traffic_and_only_the_radar_arm_has_cycles() -> None:
    settings = RunSettings(
        "RadarEgo/highway-fast-v0", policy="random", config={**THREE, "duration": 2}, max_steps=2
    )
    truth = run_multi_agent_episode(settings, seed=4, mode="truth")
    radar = run_multi_agent_episode(settings, seed=4, mode="radar")
    assert len(truth) == len(radar) == 3
    assert all(r.cycles == 0 for r in truth) and all(r.cycles > 0 for r in radar)
    for t, r in zip(truth, radar, strict=True):  # random actions seeded alike: same motion
        assert t.steps == r.steps and t.mean_speed == pytest.approx(r.mean_speed)
        assert t.control.keys() == r.control.keys() and t.control
    with pytest.raises(ValueError, match="arms truth, radar"):
        run_multi_agent_episode(settings, seed=4, mode="blind")


@pytest.mark.parametrize(
    ("request_", "message"),
    [
        (RunRequest("sweep", "intersection-multi-agent-v2", vary=("radar.sigma_velocity=0.1,0.2",)),
         r"^sweep drives single-agent envs; .* radar-ego evaluate or demo$"),
        (RunRequest("evaluate", "intersection-multi-agent-v2", policy="pilot"),
         "^--policy pilot cannot drive a multi-agent scenario"),
        (RunRequest("evaluate", "intersection-multi-agent-v2", arms=("truth", "radar", "blind")),
         "^--arms truth,radar,blind: a multi-agent evaluation drives the arms truth,radar"),
        (RunRequest("evaluate", "highway-fast-v0", config=THREE, conditions=("curves",)),
         "^--conditions curves: driving conditions act on one ego vehicle"),
    ],
)  # fmt: skip
def test_what_a_multi_agent_run_cannot_do_is_refused_in_one_line(
    request_, message, tmp_path
) -> None:
    out = tmp_path / "never"
    with pytest.raises(ValueError, match=message):
        prepare_run(replace(request_, out=out))
    assert not out.exists()  # refused before any work


def test_the_single_agent_evaluate_points_a_multi_agent_env_to_its_own() -> None:
    from radar_ego_env.evaluation import evaluate

    settings = RunSettings("RadarEgo/intersection-multi-agent-v2", policy="idle")
    with pytest.raises(
        ValueError, match=r"one record per controlled vehicle: .*evaluate_multi_agent"
    ):
        evaluate(settings, episodes=1, progress=False)
