"""A learned policy's blind arm, conditions, reward, normalisation and --zoo in ``radar-ego train``.

* :class:`OwnModelOdometry` on highway-env's kinematic car without conditions must give
  exactly the truth env's observation (the simulator is the independent reference);
  under the lane-dropout gusts it must not (the model cannot know the crosswind);
* ``train --observation blind --conditions lane-dropout --normalize`` writes the
  normalisation a ``model.zip`` is evaluated with, and ``evaluate --arms truth,radar,blind``
  drives the model in all three arms (tiny runs: CI keeps training tiny).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation import RunSettings
from radar_ego_env.evaluation.agents.blind import (
    BlindEgoMotionObservation,
    BlindSB3Policy,
    check_blind_supported,
)
from radar_ego_env.evaluation.agents.sb3 import NORMALIZATION
from radar_ego_env.evaluation.loop.rollout import make_env

FEATURES = ["presence", "x", "y", "vx", "vy", "heading", "cos_h", "sin_h", "lat_off", "ang_off"]
CONFIG = {
    "duration": 20,
    "vehicles_count": 3,
    "policy_frequency": 5,
    "action": {
        "type": "ContinuousAction",
        "acceleration_range": [-5.0, 5.0],
        "steering_range": [-0.5235987755982988, 0.5235987755982988],
        "longitudinal": True,
        "lateral": True,
    },
    "observation": {
        "type": "Kinematics",
        "features": FEATURES,
        "absolute": False,
        "normalize": False,
        "see_behind": True,
        "vehicles_count": 8,
    },
}
TINY_PPO = {"n_steps": 32, "batch_size": 32, "n_epochs": 1}
EGO_MOTION = {
    "mode": "odometry",
    "extra_features": ["yaw_rate", "vx_body", "vy_body", "slip_angle"],
}


def _settings(simulation_frequency: int, conditions: tuple[str, ...] = ()) -> RunSettings:
    config = {**CONFIG, "simulation_frequency": simulation_frequency}
    return RunSettings(
        "RadarEgo/highway-fast-v0",
        policy="training",
        config=config,
        ego_motion=EGO_MOTION,
        conditions=conditions,
    )


def _drive(settings: RunSettings, steps: int) -> tuple[float, int]:
    """Largest |blind - truth| of the ego row over up to ``steps`` gentle steering commands
    (until a collision), and the steps driven."""
    truth, blind = (
        make_env(settings, "truth"),
        BlindEgoMotionObservation(make_env(settings, "blind")),
    )
    try:
        a, _ = truth.reset(seed=3)
        b, _ = blind.reset(seed=3)
        largest, driven = float(np.abs(a[0] - b[0]).max()), 0
        for i in range(steps):
            action = np.array([0.1 * np.sin(i / 5), 0.03 * np.sin(i / 3)], np.float32)
            a, *_ = truth.step(action)
            b, *_ = blind.step(action)
            if truth.unwrapped.vehicle.crashed:
                break
            driven += 1
            finite = np.isfinite(a[0]) & np.isfinite(b[0])  # lat_off / ang_off in a dropout
            largest = max(largest, float(np.abs(a[0][finite] - b[0][finite]).max()))
    finally:
        truth.close()
        blind.close()
    return largest, driven


@pytest.mark.parametrize("simulation_frequency", [5, 15])
def test_own_model_odometry_is_the_truth_without_disturbances(simulation_frequency: int) -> None:
    # x reaches ~450 m: float32 rounding of the observation is ~3e-5 there
    largest, driven = _drive(_settings(simulation_frequency), 60)
    assert driven == 60 and largest < 1e-4


def test_own_model_odometry_misses_the_crosswind() -> None:
    # gusts of up to 0.012 rad of road-wheel steering: metres of lateral drift in 8 s
    largest, driven = _drive(_settings(5, ("lane-dropout",)), 40)
    assert driven > 10 and largest > 0.3


def test_blind_arm_is_offered_for_a_model_zip() -> None:
    check_blind_supported("runs/x/model.zip")  # no error
    with pytest.raises(ValueError, match="no"):
        check_blind_supported("controller")


@pytest.mark.slow
def test_blind_training_and_three_arm_evaluation(tmp_path: Path) -> None:
    out = tmp_path / "blind"
    argv = ["train", "--env", "highway-fast-v0", "--observation", "blind",
            "--conditions", "lane-dropout", "--normalize", "--config", json.dumps(CONFIG),
            "--ego-motion", json.dumps(EGO_MOTION), "--timesteps", "32", "--n-envs", "1",
            "--eval-freq", "10000", "--no-progress", "--out", str(out),
            "--hyperparams", json.dumps(TINY_PPO)]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "training.json").read_text())
    assert meta["observation"] == "blind" and meta["conditions"] == ["lane-dropout"]
    assert meta["normalize"] is True and (out / NORMALIZATION).is_file()
    policy = BlindSB3Policy(str(out / "model.zip"))
    assert policy.policy.normalization is not None
    eval_out = tmp_path / "eval"
    config = {**CONFIG, "duration": 7}  # into the first dropout (5 s)
    argv = ["evaluate", "--env", "highway-fast-v0", "--policy", str(out / "model.zip"),
            "--config", json.dumps(config), "--ego-motion", json.dumps(EGO_MOTION),
            "--conditions", "lane-dropout", "--arms", "truth,radar,blind", "--episodes", "2",
            "--out", str(eval_out), "--no-progress", "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((eval_out / "metrics.json").read_text())
    assert metrics["blind"]["episodes"] == metrics["truth"]["episodes"] == 2
    assert "value" in metrics and "verdict" in metrics


def test_lane_centring_reward_is_racetracks_own() -> None:
    # highway-env's RacetrackEnv._reward is the independent reference of the wrapper
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers racetrack-v0)

    from radar_ego_env.evaluation.training.rewards import LaneCentringReward

    env = LaneCentringReward(gym.make("racetrack-v0", config={"other_vehicles": 0}))
    try:
        env.reset(seed=2)
        rng = np.random.default_rng(0)
        for _ in range(12):
            action = rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32)
            _, reward, terminated, truncated, _ = env.step(action)
            expected = env.unwrapped._reward(action)  # float32 action: 1e-6
            assert reward == pytest.approx(expected, abs=1e-6)
            if terminated or truncated:
                break
    finally:
        env.close()


def test_comfort_reward_charges_the_jerk_of_the_heading_it_causes() -> None:
    # reference: racetrack-v0's own reward, and the lateral acceleration v * (heading
    # change over the policy step) / dt of the simulated car, differenced: independent of
    # the steering -> acceleration formula the wrapper and evaluate's metric share
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers racetrack-v0)

    from radar_ego_env.evaluation.training.rewards import ComfortLaneCentringReward

    env = ComfortLaneCentringReward(gym.make("racetrack-v0", config={"other_vehicles": 0}))
    try:
        env.reset(seed=2)
        vehicle = env.unwrapped.vehicle
        dt = 1.0 / env.unwrapped.config["policy_frequency"]
        previous_accel = 0.0  # the car starts straight
        heading = vehicle.heading
        for action in ([0.02], [0.02], [-0.03], [0.0], [0.05]):
            action = np.asarray(action, dtype=np.float32)
            _, reward, terminated, _, _ = env.step(action)
            accel = vehicle.speed * (vehicle.heading - heading) / dt
            heading = vehicle.heading
            jerk = (accel - previous_accel) / dt
            previous_accel = accel
            racetrack = env.unwrapped._reward(action)  # lmap(raw, [-1, 1], [0, 1])
            raw = 2.0 * racetrack - 1.0 - (jerk / 5.0) ** 2
            assert reward == pytest.approx(max(raw + 2.0, 0.0) / 3.0, abs=2e-3)
            assert not terminated
    finally:
        env.close()


def test_comfort_reward_centres_on_the_starting_lane() -> None:
    # a car moved to the next lane's centre is 4 m off the lane it is to keep: the reward
    # is racetrack's at e = 4 m (closed form), not the full centring of the closest lane
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-fast-v0)

    from radar_ego_env.evaluation.training.rewards import ComfortLaneCentringReward

    config = {"vehicles_count": 0, "action": {"type": "ContinuousAction", "longitudinal": False}}
    env = ComfortLaneCentringReward(gym.make("highway-fast-v0", config=config))
    try:
        env.reset(seed=3)
        vehicle = env.unwrapped.vehicle
        lane = env.unwrapped.road.network.get_lane(vehicle.lane_index)
        width = lane.width_at(0.0)
        s, _ = lane.local_coordinates(vehicle.position)
        side = 1.0 if vehicle.lane_index[2] == 0 else -1.0  # towards a lane on the road
        vehicle.position = lane.position(s, side * width)
        _, reward, *_ = env.step(np.zeros(1, dtype=np.float32))
        _, offset = lane.local_coordinates(vehicle.position)
        assert abs(offset) == pytest.approx(width, abs=0.05)  # still a lane off
        assert reward == pytest.approx((1.0 / (1.0 + 4.0 * offset**2) + 2.0) / 3.0, abs=1e-6)
        assert reward < 0.68  # the closest lane's centring would read about 1
    finally:
        env.close()


def test_the_shipped_zoo_file_is_what_train_reads() -> None:
    from radar_ego_env.evaluation.training.train import validate_hyperparameters
    from radar_ego_env.evaluation.training.zoo import read_zoo_file

    entry = read_zoo_file("ppo.yml", "RadarEgo/highway-fast-v0")
    assert entry["conditions"] == ("lane-dropout",) and entry["reward"] == "lane-centring-comfort"
    assert entry["normalize"] is True and entry["n_envs"] == 2
    assert entry["hyperparameters"]["policy_kwargs"] == {
        "net_arch": {"pi": [64, 64], "vf": [64, 64]},
        "log_std_init": -2.0,
    }
    validate_hyperparameters("ppo", entry["hyperparameters"])  # every key a PPO argument
    assert entry["env_kwargs"]["ego_motion"]["mode"] == "odometry"
    assert entry["config"]["action"]["longitudinal"] is False
    with pytest.raises(ValueError, match="no entry for RadarEgo/merge-v0"):
        read_zoo_file("ppo.yml", "merge-v0")


@pytest.mark.slow
def test_agent_matrix_script(tmp_path: Path) -> None:
    # benchmarks/agent_matrix.py: tiny models of two arms (one with two seeds) and the
    # pilot in the three arms; its cells are the metrics.json means it writes
    import subprocess
    import sys

    from radar_ego_env.evaluation.training.train import train

    models = {}
    for observation, seed in (("radar", 0), ("radar", 1), ("blind", 0)):
        result = train(
            "ppo", "highway-fast-v0", timesteps=32, seed=seed,
            out=tmp_path / f"{observation}-{seed}", n_envs=1, config=CONFIG,
            env_kwargs={"ego_motion": EGO_MOTION}, eval_freq=10_000, eval_episodes=1,
            hyperparameters=TINY_PPO, observation=observation, conditions=["lane-dropout"],
        )  # fmt: skip
        models[observation, seed] = result.model_path
    out = tmp_path / "matrix"
    repo = Path(__file__).resolve().parents[3]
    argv = [sys.executable, str(repo / "benchmarks" / "agent_matrix.py"),
            *[f"--model={obs}={path}" for (obs, _), path in models.items()],
            "--config", json.dumps({"duration": 3}), "--conditions", "lane-dropout",
            "--episodes", "2", "--no-progress", "--out", str(out)]  # fmt: skip
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    matrix = json.loads((out / "matrix.json").read_text())
    assert list(matrix["rows"]) == ["radar", "blind"]
    radar = matrix["rows"]["radar"]
    assert [m["seed"] for m in radar["models"]] == [0, 1]
    per_seed = [json.loads((out / f"radar-seed{k}" / "metrics.json").read_text()) for k in (0, 1)]
    for arm in ("truth", "radar", "blind"):
        cell = radar["centring_error_rms"][arm]
        values = [m[arm]["centring_error_rms"] for m in per_seed]
        assert cell["per_seed"] == pytest.approx(values)
        assert cell["mean"] == pytest.approx(sum(values) / 2)
    pilot = json.loads((out / "pilot" / "metrics.json").read_text())
    ratio = radar["x_pilot"]["centring_error_rms"]["truth"]
    assert ratio == pytest.approx(
        radar["centring_error_rms"]["truth"]["max"] / pilot["truth"]["centring_error_rms"]
    )
    assert "| centring_error_rms | pilot (built-in) |" in (out / "matrix.md").read_text()
    # a model given under the wrong label is refused
    argv[argv.index(f"--model=blind={models['blind', 0]}")] = f"--model=truth={models['blind', 0]}"
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=tmp_path, timeout=600)
    assert proc.returncode != 0 and "was trained on blind" in proc.stderr
