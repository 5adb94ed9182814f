"""Train a stable-baselines3 agent (PPO, SAC or DQN) on the radar estimate or the truth, CPU only.

Hyperparameters are highway-env's own (``scripts/sb3_highway_ppo.py`` and
``scripts/sb3_highway_dqn.py`` in the HighwayEnv repository): an MLP of two 256-unit
layers, learning rate 5e-4, discount 0.8; PPO with batch 64, 10 epochs and
``n_steps = 12 * batch / n_envs``; DQN with a 15 000 buffer, 200 learning starts, batch 32,
target update every 50 steps. SAC (continuous actions, e.g. ``lane-keeping-v0``; highway-env
ships no SAC script) takes stable-baselines3's defaults with the same two 256-unit layers
and a 100 000-step buffer. Observations are not normalised (highway-env's Kinematics
features are already in [-1, 1]), so no normalisation statistics are written.

``observation="radar"`` (the default) learns on ``RadarEgo/<id>``; ``"truth"`` on the
base env with :class:`~radar_ego_env.wrappers.TrueEgoMotionObservation` (the same
features from the true motion): the envs ``radar-ego evaluate`` drives its two runs on
(:mod:`~radar_ego_env.evaluation.training.envs`), so a policy trained on either is evaluated
on both. A dict observation (``lane-keeping-v0``) gets SB3's ``MultiInputPolicy``.

:func:`train` writes ``DIR/model.zip``, ``DIR/training.json`` (algorithm, env, seed,
hyperparameters, the steps trained and whether the run was interrupted; ``evaluate`` reads
it to load the model), the evaluation callback's ``DIR/eval/evaluations.npz`` and
``DIR/best_model.zip``, and with ``checkpoint_every`` ``DIR/checkpoints/model_<N>_steps.zip``.

SB3 trains in whole rollouts: PPO collects ``n_steps * n_envs`` steps between updates and
SAC / DQN ``train_freq * n_envs``, so the steps trained are the requested ``timesteps`` rounded
up to a multiple of that (:func:`training_plan` says how many, before training). Ctrl-C
during training saves the model so far as ``model.zip`` and ``training.json`` with
``"interrupted": true``; SAC and DQN also save their replay buffer
(``DIR/replay_buffer.pkl``, SB3's ``save_replay_buffer``). ``resume=True``
(``radar-ego train --resume``) loads all three and trains on to ``timesteps`` steps in
total, SB3's step counter continuing (``reset_num_timesteps=False``); the training envs
are then seeded with ``seed + steps already trained``, so the resumed episodes are new
ones.
"""

from __future__ import annotations

import inspect
import json
import math
import signal
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation.agents.sb3 import NORMALIZATION, import_sb3

__all__ = [
    "ALGORITHMS",
    "TrainingResult",
    "default_hyperparameters",
    "prepare_training",
    "train",
    "training_plan",
    "validate_hyperparameters",
]

ALGORITHMS: tuple[str, ...] = ("ppo", "sac", "dqn")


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
    if algo == "sac":
        return {
            "policy_kwargs": {"net_arch": [256, 256]},
            "learning_rate": 3e-4,
            "buffer_size": 100_000,
            "learning_starts": 100,
            "batch_size": 256,
            "tau": 0.005,
            "gamma": 0.99,
            "train_freq": 1,
            "gradient_steps": 1,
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


# Constructor arguments `radar-ego train` sets itself (not hyperparameters).
_RESERVED: dict[str, str] = {
    "policy": "MlpPolicy, or MultiInputPolicy for a dict observation",
    "env": "built from --env",
    "seed": "use --seed",
    "device": "always the CPU",
    "verbose": "use --verbose",
    "tensorboard_log": "use --tensorboard",
    "_init_setup_model": "internal",
}


def _model_class(algo: str) -> Any:
    sb3 = import_sb3()
    return {"ppo": sb3.PPO, "sac": sb3.SAC, "dqn": sb3.DQN}[algo]


def _kind(value: Any) -> str | None:
    if isinstance(value, bool):
        return "a bool"
    if isinstance(value, int):
        return "an integer"
    if isinstance(value, float):
        return "a number"
    return None


def validate_hyperparameters(algo: str, overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """Check ``overrides`` of :func:`default_hyperparameters` against the SB3 constructor.

    Keys must be constructor arguments of ``PPO`` / ``SAC`` / ``DQN`` that ``radar-ego train`` does
    not set itself; a value whose SB3 default is a bool, an integer or a float must be one
    too (an integer is accepted for a float; ``learning_rate`` may also be a schedule).

    Returns:
        The overrides as a new dict.

    Raises:
        ValueError: one line naming the bad key and listing the valid ones.
    """
    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")
    overrides = dict(overrides or {})
    if not overrides:
        return overrides
    parameters = inspect.signature(_model_class(algo).__init__).parameters
    valid = sorted(k for k in parameters if k != "self" and k not in _RESERVED)
    name = algo.upper()
    for key, value in overrides.items():
        if key in _RESERVED:
            raise ValueError(f"hyperparameter {key!r} is not settable ({_RESERVED[key]})")
        if key not in parameters:
            raise ValueError(f"unknown {name} hyperparameter {key!r}; valid: {', '.join(valid)}")
        default = parameters[key].default
        expected, got = _kind(default), _kind(value)
        if expected is None or callable(value) or (expected, got) == ("a number", "an integer"):
            continue
        if got != expected:
            raise ValueError(
                f"{name} hyperparameter {key!r} must be {expected} (SB3 default "
                f"{default!r}), got {value!r}"
            )
    return overrides


def training_plan(
    algo: str,
    n_envs: int,
    timesteps: int,
    hyperparameters: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """How many steps SB3 will train for ``timesteps`` requested, and why.

    Returns:
        ``{"timesteps_requested", "timesteps_planned", "rollout_steps", "reason",
        "hyperparameters"}``; ``rollout_steps`` is the steps collected between updates
        (PPO ``n_steps * n_envs``, SAC / DQN ``train_freq * n_envs``), ``timesteps_planned``
        the request rounded up to a multiple of it (None for SAC / DQN with ``train_freq`` in
        episodes: then it depends on the episode lengths).
    """
    params = default_hyperparameters(algo, int(n_envs), int(timesteps))
    params.update(hyperparameters or {})
    if algo == "ppo":
        per_env, what = int(params["n_steps"]), "n_steps"
    else:
        freq = params.get("train_freq", 4)
        if isinstance(freq, list | tuple):
            per_env = int(freq[0]) if len(freq) > 1 and freq[1] == "step" else None
        else:
            per_env = int(freq)
        what = "train_freq"
    if per_env is None:
        return {
            "timesteps_requested": int(timesteps),
            "timesteps_planned": None,
            "rollout_steps": None,
            "reason": f"{algo.upper()} with train_freq in episodes trains whole episodes",
            "hyperparameters": params,
        }
    rollout = per_env * int(n_envs)
    planned = math.ceil(int(timesteps) / rollout) * rollout
    reason = (
        f"whole rollouts of {what} x n_envs = {per_env} x {n_envs} = {rollout} steps"
        if planned != int(timesteps)
        else "a whole number of rollouts"
    )
    return {
        "timesteps_requested": int(timesteps),
        "timesteps_planned": planned,
        "rollout_steps": rollout,
        "reason": reason,
        "hyperparameters": params,
    }


@dataclass
class TrainingResult:
    """What :func:`train` produced.

    Attributes:
        model_path: ``DIR/model.zip``.
        algo: ``"ppo"``, ``"sac"`` or ``"dqn"``.
        env_id: the RadarEgo id of the scenario (also for ``observation="truth"``).
        timesteps: environment steps requested.
        seconds: wall time of training, s.
        hyperparameters: the SB3 constructor arguments used.
        eval_mean_reward: last mean reward of the evaluation callback (None if it never ran).
        timesteps_trained: environment steps actually trained (SB3's ``num_timesteps``).
        timesteps_planned: what an uninterrupted run trains (see :func:`training_plan`).
        rollout_steps: steps collected between updates.
        interrupted: training was stopped by Ctrl-C (the model so far was saved).
        steps_per_second: ``timesteps_trained / seconds``.
        observation: ``"radar"`` (learned on the estimate) or ``"truth"``.
        cpu_seconds: CPU time of the training process during training, s.
    """

    model_path: Path
    algo: str
    env_id: str
    timesteps: int
    seconds: float
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    eval_mean_reward: float | None = None
    timesteps_trained: int = 0
    timesteps_planned: int | None = None
    rollout_steps: int | None = None
    interrupted: bool = False
    steps_per_second: float = 0.0
    observation: str = "radar"
    cpu_seconds: float = 0.0


def prepare_training(
    algo: str,
    env_id: str,
    config: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    observation: str = "radar",
    hyperparameters: Mapping[str, Any] | None = None,
    tensorboard: bool = False,
    conditions: Sequence[str] = (),
) -> tuple[Any, dict[str, Any]]:
    """Check a training run before any work: the training envs' settings and spaces.

    The algorithm and its ``hyperparameters`` (:func:`validate_hyperparameters`), the
    observation source, the ``env_kwargs`` keys, TensorBoard when asked for, and one
    training env built and reset with ``algo`` able to act in it.

    Returns:
        The :class:`~radar_ego_env.evaluation.loop.rollout.RunSettings` of the training
        envs and ``{"policy_class", "observation_space", "action_space"}``.

    Raises:
        ValueError: the first thing wrong, as one line.
    """
    from radar_ego_env.evaluation.loop.rollout import validate_env_id
    from radar_ego_env.evaluation.training.envs import (
        check_training_env,
        training_settings,
        validate_observation,
    )

    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")
    validate_hyperparameters(algo, hyperparameters)
    validate_observation(observation)
    settings = training_settings(validate_env_id(env_id), config, env_kwargs, conditions)
    if tensorboard:
        try:
            import tensorboard as _tensorboard  # noqa: F401
        except ModuleNotFoundError:
            raise ValueError(
                "--tensorboard needs the tensorboard package: pip install tensorboard "
                "(part of the train extra)"
            ) from None
    return settings, check_training_env(algo, settings, observation)


REPLAY_BUFFER = "replay_buffer.pkl"
"""SAC's and DQN's replay buffer in the output folder (SB3's ``save_replay_buffer``)."""


def _trained_steps(out: Path) -> int:
    """Steps the model in ``out`` was trained for (``training.json``; 0 if unknown)."""
    try:
        return int(json.loads((out / "training.json").read_text())["timesteps_trained"])
    except (OSError, ValueError, KeyError, TypeError):
        return 0


def _save_uninterruptible(save: Any) -> None:
    """Run ``save()`` with Ctrl-C held off (a second Ctrl-C must not corrupt model.zip)."""
    if threading.current_thread() is not threading.main_thread():
        save()
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        save()
    finally:
        signal.signal(signal.SIGINT, previous)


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
    progress: bool = False,
    tensorboard: str | Path | None = None,
    checkpoint_every: int | None = None,
    observation: str = "radar",
    resume: bool = False,
    setup: Any = None,
    conditions: Sequence[str] = (),
    normalize: bool = False,
    reward: str = "scenario",
) -> TrainingResult:
    """Train ``algo`` on ``env_id`` (the radar estimate or the truth) and save ``model.zip``.

    Args:
        algo: ``"ppo"``, ``"sac"`` (continuous actions) or ``"dqn"`` (discrete).
        env_id: ``RadarEgo/<base id>`` (a base id is mapped to its RadarEgo id).
        timesteps: environment steps requested (positive); SB3 rounds up to whole
            rollouts (:func:`training_plan`).
        seed: seed of the model, the vectorised envs and the evaluation env.
        out: output directory.
        n_envs: parallel training envs (``DummyVecEnv``: the 2-core budget makes
            subprocesses a loss for highway-fast).
        config: highway-env ``config`` for every env.
        env_kwargs: the RadarEgo settings ``radar``, ``estimator``, ``ego_motion``,
            ``faults`` (the truth env uses only ``ego_motion``'s extra features).
        eval_freq: steps (per env) between evaluations; default ``max(timesteps // 5, 1)``
            divided by ``n_envs``.
        eval_episodes: episodes per evaluation.
        hyperparameters: overrides of :func:`default_hyperparameters`
            (:func:`validate_hyperparameters` checks them first).
        verbose: SB3 verbosity.
        progress: show a tqdm progress bar (steps, steps/s, mean episode reward).
        tensorboard: write TensorBoard logs to this directory (needs ``tensorboard``).
        checkpoint_every: save ``DIR/checkpoints/model_<N>_steps.zip`` every this many
            environment steps (rounded to a multiple of ``n_envs``).
        observation: ``"radar"``: learn on ``RadarEgo/<id>``; ``"truth"``: on the base env
            with :class:`~radar_ego_env.wrappers.TrueEgoMotionObservation` (same spaces).
        resume: continue the run in ``out`` from its ``model.zip`` (and replay buffer)
            up to ``timesteps`` steps in total.
        setup: the :class:`~radar_ego_env.evaluation.runtime.setup.RunSetup` of
            ``radar-ego train`` (checked already: not again). Without it the settings are
            checked here (:func:`prepare_training`).
        conditions: driving-condition presets of every training env
            (:mod:`~radar_ego_env.evaluation.conditions`; a lane-camera dropout reads 0).
        normalize: observations and rewards through SB3's ``VecNormalize`` (running mean
            and variance, as rl-zoo3's ``normalize: true``); the statistics are saved as
            ``DIR/vecnormalize.pkl``, which ``evaluate`` applies to the observations.
        reward: ``"scenario"`` (the env's own), ``"lane-centring"`` (highway-env's
            racetrack reward) or ``"lane-centring-comfort"`` (that with ISO 11270's
            lateral-jerk cost, :mod:`~radar_ego_env.evaluation.training.rewards`).

    Returns:
        The :class:`TrainingResult`. On Ctrl-C during training the model so far is saved
        and the result has ``interrupted=True`` (the CLI then exits with status 130).

    Raises:
        ValueError: bad algorithm, observation, id, counts or hyperparameters; an
            algorithm that cannot act in the env (DQN on continuous actions); tensorboard
            missing.
    """
    from radar_ego_env.evaluation.training.envs import env_factory, observation_source

    if algo not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algo!r}; use one of {', '.join(ALGORITHMS)}")
    for name, value in (
        ("timesteps", timesteps),
        ("n_envs", n_envs),
        ("eval_episodes", eval_episodes),
        ("checkpoint_every", 1 if checkpoint_every is None else checkpoint_every),
    ):
        if int(value) <= 0:
            raise ValueError(f"{name} must be positive, got {value}")
    if setup is None:  # the checks prepare_run makes, without an output folder
        settings, spaces = prepare_training(
            algo, env_id, config, env_kwargs, observation, hyperparameters,
            tensorboard=tensorboard is not None, conditions=conditions,
        )  # fmt: skip
    else:
        settings, spaces = setup.settings, dict(setup.spaces)
    if conditions and not settings.conditions:
        from dataclasses import replace

        from radar_ego_env.evaluation.conditions import parse_conditions

        settings = replace(settings, conditions=parse_conditions(conditions))
    full_id = settings.env_id
    overrides = dict(hyperparameters or {})

    sb3 = import_sb3()  # before torch: a clear message when the train extra is missing
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from radar_ego_env.evaluation.training.callbacks import ProgressCallback, StopOnInterrupt

    torch.set_num_threads(1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    plan = training_plan(algo, int(n_envs), int(timesteps), overrides)
    params = plan["hyperparameters"]
    make = env_factory(settings, observation, reward)
    model_cls = {"ppo": sb3.PPO, "sac": sb3.SAC, "dqn": sb3.DQN}[algo]
    model_path, buffer_path = out / "model.zip", out / REPLAY_BUFFER
    trained_before = _trained_steps(out) if resume else 0
    vec_env = make_vec_env(make, n_envs=int(n_envs), seed=int(seed) + trained_before)
    eval_env = DummyVecEnv([lambda: Monitor(make())])
    eval_env.seed(int(seed) + 10_000)
    norm_path = out / NORMALIZATION
    if normalize:
        if resume and norm_path.is_file():
            vec_env = VecNormalize.load(str(norm_path), vec_env)
        else:
            vec_env = VecNormalize(vec_env, gamma=float(params.get("gamma", 0.99)))
        eval_env = VecNormalize(eval_env, training=False, norm_reward=False)
        eval_env.obs_rms = vec_env.obs_rms  # the same statistics, read only
    if eval_freq is None:
        eval_freq = max(int(timesteps) // 5 // int(n_envs), 1)
        if algo == "ppo":  # evaluations happen between rollouts anyway
            eval_freq = max(eval_freq, int(params["n_steps"]))
    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=int(eval_episodes),
        eval_freq=int(eval_freq),
        log_path=str(out / "eval"),
        best_model_save_path=str(out),
        deterministic=True,
        verbose=0,
    )
    desc = f"{algo.upper()} ({observation})"
    progress_bar = ProgressCallback(plan["timesteps_planned"], enabled=progress, desc=desc)
    stop = StopOnInterrupt()
    callbacks = [evaluation, progress_bar, stop]
    if checkpoint_every is not None:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(int(checkpoint_every) // int(n_envs), 1),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
            )
        )
    try:
        if resume:
            model = model_cls.load(
                str(model_path),
                env=vec_env,
                device="cpu",
                tensorboard_log=None if tensorboard is None else str(tensorboard),
            )
            if hasattr(model, "load_replay_buffer") and buffer_path.is_file():
                model.load_replay_buffer(str(buffer_path))
        else:
            model = model_cls(
                spaces["policy_class"],
                vec_env,
                seed=int(seed),
                device="cpu",
                verbose=verbose,
                tensorboard_log=None if tensorboard is None else str(tensorboard),
                **params,
            )
    except (TypeError, ValueError, AssertionError) as err:
        vec_env.close()
        eval_env.close()
        raise ValueError(f"bad {algo.upper()} hyperparameters {overrides}: {err}") from None
    interrupted = False
    start, cpu_start = time.perf_counter(), time.process_time()
    with stop:
        try:
            steps = max(int(timesteps) - int(model.num_timesteps), 0)
            if steps:
                model.learn(
                    total_timesteps=steps, callback=callbacks, reset_num_timesteps=not resume
                )
        except KeyboardInterrupt:
            interrupted = True
        except Exception:
            if not stop.requested:
                raise
            interrupted = True  # a second Ctrl-C inside torch code can surface as another error
        finally:
            stop.saving = True  # from here on Ctrl-C waits until model.zip is written
            progress_bar.close()
        interrupted = interrupted or stop.requested
        seconds = time.perf_counter() - start
        cpu_seconds = time.process_time() - cpu_start
        trained = int(model.num_timesteps)
        mean_reward = (
            None
            if evaluation.last_mean_reward == float("-inf")
            else float(evaluation.last_mean_reward)
        )
        result = TrainingResult(
            model_path=model_path,
            algo=algo,
            env_id=full_id,
            timesteps=int(timesteps),
            seconds=seconds,
            hyperparameters=params,
            eval_mean_reward=mean_reward,
            timesteps_trained=trained,
            timesteps_planned=plan["timesteps_planned"],
            rollout_steps=plan["rollout_steps"],
            interrupted=interrupted,
            steps_per_second=trained / seconds if seconds > 0 else 0.0,
            observation=observation,
            cpu_seconds=cpu_seconds,
        )
        meta = {
            **asdict(result),
            "model_path": str(model_path),
            "seed": int(seed),
            "n_envs": int(n_envs),
            "observation_source": observation_source(settings, observation),
            **spaces,
            "config": config,
            "env_kwargs": env_kwargs,
            "rounding": plan["reason"],
            "tensorboard": None if tensorboard is None else str(tensorboard),
            "checkpoint_every": checkpoint_every,
            "resumed_from_timesteps": trained_before if resume else None,
            "conditions": list(settings.conditions),
            "normalize": bool(normalize),
            "reward": reward,
        }

        def save() -> None:
            model.save(str(model_path))
            if hasattr(model, "save_replay_buffer"):  # SAC, DQN: what --resume needs
                model.save_replay_buffer(str(buffer_path))
            if normalize:
                vec_env.save(str(norm_path))
            (out / "training.json").write_text(json.dumps(meta, indent=2, default=str) + "\n")

        _save_uninterruptible(save)
    for env in (vec_env, eval_env):
        try:
            env.close()
        except Exception:  # an env interrupted mid-step may not close cleanly
            pass
    return result
