"""Train a stable-baselines3 agent (PPO or DQN) on a ``RadarEgo`` env, CPU only.

Hyperparameters are highway-env's own (``scripts/sb3_highway_ppo.py`` and
``scripts/sb3_highway_dqn.py`` in the HighwayEnv repository): an MLP of two 256-unit
layers, learning rate 5e-4, discount 0.8; PPO with batch 64, 10 epochs and
``n_steps = 12 * batch / n_envs``; DQN with a 15 000 buffer, 200 learning starts, batch 32,
target update every 50 steps. Observations are not normalised (highway-env's Kinematics
features are already in [-1, 1]), so no normalisation statistics are written.

:func:`train` writes ``DIR/model.zip``, ``DIR/training.json`` (algorithm, env, seed,
hyperparameters, which ``evaluate`` reads to load the model) and the evaluation callback's
``DIR/eval/evaluations.npz`` and ``DIR/best_model.zip``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation._sb3 import import_sb3

__all__ = ["ALGORITHMS", "TrainingResult", "default_hyperparameters", "train"]

ALGORITHMS: tuple[str, ...] = ("ppo", "dqn")


def default_hyperparameters(algo: str, n_envs: int, timesteps: int | None = None) -> dict[str, Any]:
    """highway-env's documented SB3 hyperparameters for ``algo`` with ``n_envs`` envs.

    For PPO runs shorter than one rollout (``timesteps < n_steps * n_envs``) the rollout
    and batch shrink to fit, so a smoke-test run of a few hundred steps stays short.

    Raises:
        ValueError: unknown algorithm or non-positive ``n_envs``.
    """
    if n_envs <= 0:
        raise ValueError(f"n_envs must be positive, got {n_envs}")
    if algo == "ppo":
        batch_size = 64
        n_steps = max(batch_size * 12 // n_envs, 8)
        if timesteps is not None and timesteps < n_steps * n_envs:
            n_steps = max(-(-timesteps // n_envs), 8)
            batch_size = min(batch_size, n_steps * n_envs)
        return {
            "policy_kwargs": {"net_arch": {"pi": [256, 256], "vf": [256, 256]}},
            "n_steps": n_steps,
            "batch_size": batch_size,
            "n_epochs": 10,
            "learning_rate": 5e-4,
            "gamma": 0.8,
        }
    if algo == "dqn":
        return {
            "policy_kwargs": {"net_arch": [256, 256]},
            "learning_rate": 5e-4,
            "buffer_size": 15000,
            "learning_starts": 200,
            "batch_size": 32,
            "gamma": 0.8,
            "train_freq": 1,
            "gradient_steps": 1,
            "target_update_interval": 50,
        }
    raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")


@dataclass
class TrainingResult:
    """What :func:`train` produced.

    Attributes:
        model_path: ``DIR/model.zip``.
        algo: ``"ppo"`` or ``"dqn"``.
        env_id: the RadarEgo id trained on.
        timesteps: environment steps requested.
        seconds: wall time, s.
        hyperparameters: the SB3 constructor arguments used.
        eval_mean_reward: last mean reward of the evaluation callback (None if it never ran).
    """

    model_path: Path
    algo: str
    env_id: str
    timesteps: int
    seconds: float
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    eval_mean_reward: float | None = None


def train(
    algo: str,
    env_id: str,
    timesteps: int,
    seed: int,
    out: str | Path,
    n_envs: int = 2,
    config: dict[str, Any] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    eval_freq: int | None = None,
    eval_episodes: int = 3,
    hyperparameters: dict[str, Any] | None = None,
    verbose: int = 0,
) -> TrainingResult:
    """Train ``algo`` on ``env_id`` (the radar estimate in the loop) and save ``model.zip``.

    Args:
        algo: ``"ppo"`` or ``"dqn"``.
        env_id: ``RadarEgo/<base id>`` (a base id is mapped to its RadarEgo id).
        timesteps: total environment steps (positive).
        seed: seed of the model, the vectorised envs and the evaluation env.
        out: output directory.
        n_envs: parallel training envs (``DummyVecEnv``: the 2-core budget makes
            subprocesses a loss for highway-fast).
        config: highway-env ``config`` for every env.
        env_kwargs: extra ``gymnasium.make`` arguments (``radar=``, ``estimator=``...).
        eval_freq: steps (per env) between evaluations; default ``max(timesteps // 5, 1)``
            divided by ``n_envs``.
        eval_episodes: episodes per evaluation.
        hyperparameters: overrides of :func:`default_hyperparameters`.
        verbose: SB3 verbosity.

    Returns:
        The :class:`TrainingResult`.

    Raises:
        ValueError: bad algorithm, id or counts.
    """
    from radar_ego_env.evaluation.rollout import validate_env_id

    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")
    for name, value in (
        ("timesteps", timesteps),
        ("n_envs", n_envs),
        ("eval_episodes", eval_episodes),
    ):
        if int(value) <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    full_id = validate_env_id(env_id)

    import gymnasium as gym

    sb3 = import_sb3()  # before torch: a clear message when the train extra is missing
    import torch
    from stable_baselines3.common.callbacks import EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor

    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    make_kwargs = dict(env_kwargs or {})
    if config is not None:
        make_kwargs["config"] = dict(config)
    vec_env = make_vec_env(full_id, n_envs=int(n_envs), seed=int(seed), env_kwargs=make_kwargs)
    eval_env = Monitor(gym.make(full_id, **make_kwargs))
    eval_env.reset(seed=int(seed) + 10_000)
    params = default_hyperparameters(algo, int(n_envs), int(timesteps))
    params.update(hyperparameters or {})
    if eval_freq is None:
        eval_freq = max(int(timesteps) // 5 // int(n_envs), 1)
        if algo == "ppo":  # evaluations happen between rollouts anyway
            eval_freq = max(eval_freq, int(params["n_steps"]))
    callback = EvalCallback(
        eval_env,
        n_eval_episodes=int(eval_episodes),
        eval_freq=int(eval_freq),
        log_path=str(out / "eval"),
        best_model_save_path=str(out),
        deterministic=True,
        verbose=0,
    )
    model_cls = {"ppo": sb3.PPO, "dqn": sb3.DQN}[algo]
    model = model_cls("MlpPolicy", vec_env, seed=int(seed), device="cpu", verbose=verbose, **params)
    start = time.perf_counter()
    model.learn(total_timesteps=int(timesteps), callback=callback)
    seconds = time.perf_counter() - start
    model_path = out / "model.zip"
    model.save(str(model_path))
    vec_env.close()
    eval_env.close()
    mean_reward = (
        None if callback.last_mean_reward == float("-inf") else float(callback.last_mean_reward)
    )
    result = TrainingResult(
        model_path=model_path,
        algo=algo,
        env_id=full_id,
        timesteps=int(timesteps),
        seconds=seconds,
        hyperparameters=params,
        eval_mean_reward=mean_reward,
    )
    meta = {
        **asdict(result),
        "model_path": str(model_path),
        "seed": int(seed),
        "n_envs": int(n_envs),
        "config": config,
        "env_kwargs": env_kwargs,
    }
    (out / "training.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")
    return result
