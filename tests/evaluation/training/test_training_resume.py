"""``radar-ego train --resume``: a run continues from its model.zip, replay buffer and
training.json; a folder holding a model is refused without --resume, naming both."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from radar_ego_env.cli import main

SMALL = ["--duration", "2", "--config", '{"vehicles_count": 3}']
TINY_DQN = '{"learning_starts": 8, "batch_size": 8, "buffer_size": 200}'


@pytest.mark.slow
def test_dqn_resumes_from_its_model_and_replay_buffer(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from stable_baselines3 import DQN

    out = tmp_path / "dqn"
    args = ["train", "--algo", "dqn", "--n-envs", "1", "--eval-freq", "1000",
            "--hyperparams", TINY_DQN, "--no-progress", "--out", str(out), *SMALL]  # fmt: skip
    assert main([*args, "--timesteps", "12"]) == 0
    first = json.loads((out / "training.json").read_text())
    assert first["timesteps_trained"] == 12 and (out / "replay_buffer.pkl").is_file()
    capsys.readouterr()

    assert main([*args, "--timesteps", "24"]) == 2  # without --resume: refused, untouched
    err = capsys.readouterr().err
    assert "model.zip, 12 steps" in err and "--resume" in err and "--overwrite" in err
    assert json.loads((out / "training.json").read_text()) == first

    assert main([*args, "--timesteps", "24", "--resume"]) == 0
    assert "resuming the run in" in capsys.readouterr().out
    meta = json.loads((out / "training.json").read_text())
    assert meta["timesteps_trained"] == 24 and meta["resumed_from_timesteps"] == 12
    model = DQN.load(out / "model.zip", device="cpu")
    model.load_replay_buffer(out / "replay_buffer.pkl")
    assert model.num_timesteps == 24
    assert model.replay_buffer.size() == 24  # the first run's transitions were kept

    other = [a if a != TINY_DQN else '{"learning_starts": 9}' for a in args]
    assert main([*other, "--timesteps", "36", "--resume"]) == 2  # another run's settings
    assert "training run with other settings (hyperparameters" in capsys.readouterr().err
