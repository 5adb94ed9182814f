"""``radar-ego train`` (issue 14): progress, the exact step count, TensorBoard, checkpoints,
validated ``--hyperparams`` and Ctrl-C saving the model so far.

The step counts are checked against SB3's own ``num_timesteps`` after training (and the
rounding rule worked out by hand), the interrupt by sending SIGINT to a running command.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from radar_ego_env.evaluation.training.train import (
    train,
    training_plan,
    validate_hyperparameters,
)

SMALL = ["--duration", "3", "--config", '{"vehicles_count": 5}']
TINY_PPO = '{"n_steps": 16, "batch_size": 16, "n_epochs": 1}'


def command(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("radar-ego")
    prefix = [str(script)] if script.exists() else [sys.executable, "-m", "radar_ego_env"]
    return [*prefix, *args]


@pytest.mark.slow
def test_train_reports_and_records_the_steps_it_really_trains(tmp_path: Path) -> None:
    out, board = tmp_path / "ppo", tmp_path / "tb"
    args = ["train", "--timesteps", "100", "--n-envs", "2", "--hyperparams", TINY_PPO,
            "--out", str(out), "--tensorboard", str(board), "--checkpoint-every", "32"]  # fmt: skip
    run = subprocess.run(
        command(*args, *SMALL),
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    assert run.returncode == 0, run.stderr
    # 100 requested; PPO collects n_steps x n_envs = 32 steps a rollout: 4 rollouts, 128 steps
    first = run.stdout.splitlines()[0]
    assert "100 steps requested, 128 to be trained" in first
    assert "16 x 2 = 32 steps" in first
    assert "128 steps" in run.stdout and "steps/s" in run.stdout
    assert "128/128" in run.stderr and "step/s" in run.stderr  # the tqdm bar
    meta = json.loads((out / "training.json").read_text())
    assert meta["timesteps"] == 100 and meta["timesteps_trained"] == 128
    assert meta["timesteps_planned"] == 128 and meta["rollout_steps"] == 32
    assert meta["interrupted"] is False and meta["hyperparameters"]["n_steps"] == 16
    checkpoints = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert checkpoints == [f"model_{n}_steps.zip" for n in (128, 32, 64, 96)]
    assert list(board.rglob("events.out.tfevents.*")), "no TensorBoard event file"


@pytest.mark.slow
def test_dqn_step_count_matches_sb3(tmp_path: Path) -> None:
    # DQN collects train_freq (1) x n_envs (2) steps a round: 101 requested -> 102 trained
    plan = training_plan("dqn", 2, 101)
    assert (plan["timesteps_planned"], plan["rollout_steps"]) == (102, 2)
    result = train("dqn", "RadarEgo/highway-fast-v0", 101, seed=0, out=tmp_path, n_envs=2,
                   config={"duration": 3, "vehicles_count": 5}, eval_episodes=1)  # fmt: skip
    assert result.timesteps_trained == 102 == result.timesteps_planned
    assert not result.interrupted


def test_hyperparameters_are_validated_before_any_training(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"unknown PPO hyperparameter 'n_step'; valid: .*n_steps"):
        validate_hyperparameters("ppo", {"n_step": 5})
    with pytest.raises(ValueError, match="use --seed"):
        validate_hyperparameters("dqn", {"seed": 1})
    with pytest.raises(ValueError, match="'n_epochs' must be an integer"):
        validate_hyperparameters("ppo", {"n_epochs": 2.5})
    with pytest.raises(ValueError, match="must be a bool"):
        validate_hyperparameters("dqn", {"optimize_memory_usage": "yes"})
    assert validate_hyperparameters("ppo", {"learning_rate": 1, "gamma": 0.9}) == {
        "learning_rate": 1, "gamma": 0.9,
    }  # fmt: skip
    out = tmp_path / "never"
    args = ["train", "--timesteps", "10000000", "--hyperparams", '{"n_step": 5}', "--out", str(out)]
    run = subprocess.run(
        command(*args),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    err = run.stderr.strip()
    assert len(err.splitlines()) == 1 and "n_steps" in err and "Traceback" not in err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("presses", [1, 2])  # 2: "Ctrl-C again to stop at once"
def test_ctrl_c_during_train_saves_the_model_so_far(tmp_path: Path, presses: int) -> None:
    out = tmp_path / "run"
    args = ["train", "--timesteps", "1000000", "--hyperparams", TINY_PPO, "--no-progress",
            "--checkpoint-every", "32", "--out", str(out)]  # fmt: skip
    process = subprocess.Popen(
        command(*args, *SMALL),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=dict(os.environ),
        # a shell's background job ignores SIGINT; a user's terminal does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 240
        while not (out / "checkpoints" / "model_64_steps.zip").exists():  # training is running
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "training never started"
            time.sleep(0.2)
        for _ in range(presses):
            process.send_signal(signal.SIGINT)
            time.sleep(0.05)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130, err
    assert "interrupted after" in err and "Traceback" not in err
    assert "Ctrl-C: stopping training" in err
    meta = json.loads((out / "training.json").read_text())
    assert meta["interrupted"] is True
    assert 64 <= meta["timesteps_trained"] < meta["timesteps_planned"] == 1_000_000
    from radar_ego_env.evaluation.agents.policies import load_sb3_model

    model = load_sb3_model(out / "model.zip")
    assert model.num_timesteps == meta["timesteps_trained"]


def test_tensorboard_missing_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from radar_ego_env.cli import main

    monkeypatch.setitem(sys.modules, "tensorboard", None)  # import -> ModuleNotFoundError
    argv = ["train", "--timesteps", "10000000", "--tensorboard", str(tmp_path / "tb"),
            "--out", str(tmp_path / "out"), *SMALL]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "pip install tensorboard" in err
    assert not (tmp_path / "tb").exists()
