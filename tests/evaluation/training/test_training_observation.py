"""``radar-ego train --observation truth|radar``: the env learned on and what it feeds."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import build_parser, main
from radar_ego_env.cli.options import CLIError
from radar_ego_env.evaluation.agents.policies import load_sb3_model
from radar_ego_env.evaluation.training.envs import (
    check_training_env,
    env_factory,
    training_settings,
    validate_observation,
)
from radar_ego_env.evaluation.training.train import (
    default_hyperparameters,
    train,
    validate_hyperparameters,
)

# a radar this broken moves the estimate by metres per second: any observation fed by it
# differs from the truth at once
BROKEN = {"faults": {"mount_yaw_error": 0.3}, "radar": {"sigma_velocity": 2.0}}
TINY_PPO = {"n_steps": 32, "batch_size": 32, "n_epochs": 1}
TINY_SAC = {"learning_starts": 20, "batch_size": 16, "policy_kwargs": {"net_arch": [16]}}


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    assert err.startswith("radar-ego")
    return err


def test_observation_option_parsing() -> None:
    assert build_parser().parse_args(["train"]).observation == "radar"  # today's behaviour
    args = build_parser().parse_args(["train", "--observation", "truth", "--algo", "sac"])
    assert (args.observation, args.algo) == ("truth", "sac")
    with pytest.raises(CLIError, match="invalid choice: 'estimate'"):
        build_parser().parse_args(["train", "--observation", "estimate"])
    with pytest.raises(ValueError, match="unknown observation 'estimate'; use one of radar"):
        validate_observation("estimate")


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--observation", "odometry"], "invalid choice: 'odometry'"),
        (["--algo", "dqn", "--env", "lane-keeping-v0"], "DQN cannot act in lane-keeping-v0"),
        (["--algo", "sac", "--env", "highway-fast-v0"], "SAC cannot act in highway-fast-v0"),
    ],
)
def test_bad_training_input_is_one_line_before_any_work(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "out"
    assert main(["train", *argv, "--out", str(out), "--timesteps", "8", "--no-progress"]) == 2
    assert fragment in _one_line_error(capsys)
    assert not out.exists()


def test_sac_defaults_are_sac_constructor_arguments() -> None:
    sac = default_hyperparameters("sac", 2)
    assert validate_hyperparameters("sac", sac) == sac  # every key a SAC argument, right kind
    assert sac["policy_kwargs"]["net_arch"] == [256, 256] and sac["buffer_size"] == 100_000
    with pytest.raises(ValueError, match="unknown SAC hyperparameter 'n_epochs'"):
        validate_hyperparameters("sac", {"n_epochs": 3})


def test_env_kwargs_other_than_the_radar_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="unsupported env_kwargs 'render_mode'"):
        training_settings("lane-keeping-v0", None, {"render_mode": "rgb_array"})


@pytest.mark.parametrize(
    ("env_id", "ego_motion"),
    [
        ("lane-keeping-v0", None),
        ("highway-fast-v0", {"extra_features": ["vx_body", "vy_body", "slip_angle"]}),
    ],
)
def test_truth_env_has_the_radar_envs_spaces(env_id: str, ego_motion: dict | None) -> None:
    config = {"duration": 2, "vehicles_count": 3} if env_id.startswith("highway") else None
    kwargs = None if ego_motion is None else {"ego_motion": ego_motion}
    settings = training_settings(env_id, config, kwargs)
    truth = check_training_env("ppo", settings, "truth")
    radar = check_training_env("ppo", settings, "radar")
    assert truth == radar
    envs = {mode: env_factory(settings, mode)() for mode in ("truth", "radar")}
    try:
        spaces = {mode: env.observation_space for mode, env in envs.items()}
        assert spaces["truth"] == spaces["radar"]
        for env in envs.values():
            obs, _ = env.reset(seed=3)
            assert env.observation_space.contains(obs) or isinstance(obs, dict)
    finally:
        for env in envs.values():
            env.close()


def _observations(mode: str, env_kwargs: dict | None, steps: int = 15) -> list[np.ndarray]:
    settings = training_settings("lane-keeping-v0", None, env_kwargs)
    env = env_factory(settings, mode)()
    try:
        obs, _ = env.reset(seed=11)
        rows = [np.concatenate([np.ravel(obs[k]) for k in sorted(obs)])]
        for k in range(steps):
            obs, *_ = env.step(np.array([0.2 * np.sin(0.5 * k)], dtype=np.float32))
            rows.append(np.concatenate([np.ravel(obs[k]) for k in sorted(obs)]))
        return rows
    finally:
        env.close()


def test_truth_env_ignores_the_radar_and_radar_env_does_not() -> None:
    truth_good = _observations("truth", None)
    truth_broken = _observations("truth", BROKEN)
    radar_good = _observations("radar", None)
    radar_broken = _observations("radar", BROKEN)
    np.testing.assert_array_equal(np.array(truth_good), np.array(truth_broken))
    # lateral speed and yaw rate (state[2], state[3]; keys sorted: derivative,
    # reference_state, state) come from the radar in the radar env: a broken radar moves
    # them by far more than the default radar's error
    lateral = slice(10, 12)
    broken_error = np.abs(np.array(radar_broken)[1:, lateral] - np.array(truth_good)[1:, lateral])
    good_error = np.abs(np.array(radar_good)[1:, lateral] - np.array(truth_good)[1:, lateral])
    assert broken_error.mean() > 5 * good_error.mean() > 0


def _train(tmp: Path, name: str, observation: str, env_kwargs: dict | None, algo: str = "ppo"):
    return train(
        algo,
        "lane-keeping-v0",
        timesteps=32 if algo == "ppo" else 40,
        seed=5,
        out=tmp / name,
        n_envs=1,
        env_kwargs=env_kwargs,
        eval_episodes=1,
        eval_freq=10_000,  # no evaluation in a smoke run
        hyperparameters=TINY_PPO if algo == "ppo" else TINY_SAC,
        observation=observation,
    )


def _parameters(path: Path) -> np.ndarray:
    policy = load_sb3_model(path).policy
    return np.concatenate([p.detach().numpy().ravel() for p in policy.parameters()])


def test_the_truth_agent_learns_on_the_truth(tmp_path: Path) -> None:
    # the same seed: a truth run learns the same weights whatever the radar, a radar run not
    runs = {
        (observation, name): _train(tmp_path, f"{observation}-{name}", observation, kwargs)
        for observation in ("truth", "radar")
        for name, kwargs in (("good", None), ("broken", BROKEN))
    }
    weights = {key: _parameters(result.model_path) for key, result in runs.items()}
    np.testing.assert_array_equal(weights["truth", "good"], weights["truth", "broken"])
    assert not np.array_equal(weights["radar", "good"], weights["radar", "broken"])
    meta = json.loads((tmp_path / "truth-broken" / "training.json").read_text())
    assert meta["observation"] == "truth" and runs["truth", "good"].observation == "truth"
    assert meta["observation_source"].startswith("lane-keeping-v0 + TrueEgoMotionObservation")
    assert meta["env_id"] == "RadarEgo/lane-keeping-v0"
    assert meta["policy_class"] == "MultiInputPolicy"
    radar_meta = json.loads((tmp_path / "radar-good" / "training.json").read_text())
    assert radar_meta["observation"] == "radar"
    assert radar_meta["observation_space"] == meta["observation_space"]
    assert radar_meta["timesteps_trained"] == 32 and radar_meta["cpu_seconds"] > 0


def test_cli_trains_sac_on_the_truth_then_evaluates_on_both(tmp_path: Path) -> None:
    out = tmp_path / "sac"
    argv = ["train", "--algo", "sac", "--env", "lane-keeping-v0", "--observation", "truth",
            "--timesteps", "40", "--n-envs", "1", "--eval-freq", "10000", "--no-progress",
            "--hyperparams", json.dumps(TINY_SAC), "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    meta = json.loads((out / "training.json").read_text())
    assert (meta["algo"], meta["observation"], meta["timesteps_trained"]) == ("sac", "truth", 40)
    assert type(load_sb3_model(out / "model.zip")).__name__ == "SAC"
    eval_out = tmp_path / "eval"
    argv = ["evaluate", "--env", "lane-keeping-v0", "--policy", str(out / "model.zip"),
            "--episodes", "2", "--max-steps", "70", "--out", str(eval_out), "--no-progress",
            "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    metrics = json.loads((eval_out / "metrics.json").read_text())
    assert metrics["truth"]["episodes"] == metrics["radar"]["episodes"] == 2
    assert "lateral_error_rms" in metrics["delta"]


def test_evaluating_a_model_on_another_layout_is_one_line_before_any_work(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    model = _train(tmp_path, "lk", "truth", None).model_path
    out = tmp_path / "eval"
    argv = ["evaluate", "--env", "highway-fast-v0", "--policy", str(model), "--episodes", "1",
            "--duration", "2", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 2
    assert "expects observations {'derivative': (4, 1)" in _one_line_error(capsys)
    assert not out.exists()
