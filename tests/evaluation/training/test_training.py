"""Training with stable-baselines3, then evaluating the saved model on truth vs radar."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.agents.policies import load_sb3_model
from radar_ego_env.evaluation.training.train import default_hyperparameters, train


def test_hyperparameters_are_highway_envs() -> None:
    # HighwayEnv scripts/sb3_highway_ppo.py (n_cpu 6, batch 64) and sb3_highway_dqn.py.
    ppo = default_hyperparameters("ppo", 6)
    assert ppo["n_steps"] == 64 * 12 // 6
    assert (ppo["batch_size"], ppo["n_epochs"], ppo["learning_rate"], ppo["gamma"]) == (
        64, 10, 5e-4, 0.8,
    )  # fmt: skip
    assert ppo["policy_kwargs"]["net_arch"] == {"pi": [256, 256], "vf": [256, 256]}
    dqn = default_hyperparameters("dqn", 1)
    assert dqn["buffer_size"] == 15000 and dqn["learning_starts"] == 200
    assert dqn["target_update_interval"] == 50 and dqn["gamma"] == 0.8
    with pytest.raises(ValueError, match="unknown algorithm"):
        default_hyperparameters("a3c", 1)


@pytest.mark.slow
def test_train_ppo_then_evaluate_model(tmp_path: Path) -> None:
    out = tmp_path / "ppo"
    argv = ["train", "--algo", "ppo", "--timesteps", "64", "--seed", "0", "--out", str(out),
            "--duration", "3", "--config", '{"vehicles_count": 5}']  # fmt: skip
    assert main(argv) == 0
    assert (out / "model.zip").is_file()
    meta = json.loads((out / "training.json").read_text())
    assert meta["algo"] == "ppo" and meta["env_id"] == "RadarEgo/highway-fast-v0"
    eval_out = tmp_path / "eval"
    argv = ["evaluate", "--policy", str(out / "model.zip"), "--episodes", "1", "--duration", "3",
            "--out", str(eval_out), "--no-progress", "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((eval_out / "metrics.json").read_text())
    assert metrics["truth"]["episodes"] == metrics["radar"]["episodes"] == 1


def test_train_dqn_api(tmp_path: Path) -> None:
    result = train("dqn", "highway-fast-v0", timesteps=32, seed=1, out=tmp_path, n_envs=1,
                   config={"duration": 3, "vehicles_count": 5}, eval_episodes=1)  # fmt: skip
    assert result.model_path.is_file()
    model = load_sb3_model(result.model_path)
    assert type(model).__name__ == "DQN"
    with pytest.raises(ValueError, match="timesteps"):
        train("dqn", "highway-fast-v0", timesteps=0, seed=1, out=tmp_path)
