"""``radar-ego train``: a stable-baselines3 agent on the radar estimate or on the truth."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import (
    PROG,
    add_conditions_option,
    add_env_options,
    add_overwrite,
    json_dict,
    positive_int,
    run_request,
)
from radar_ego_env.compilation import compile_summary

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    train = commands.add_parser(
        "train",
        help="train a stable-baselines3 agent (PPO, SAC or DQN) on the radar estimate or the truth",
        description="Train PPO, SAC or DQN on a RadarEgo env (the radar estimate) or on the "
        "base env with the same features from the true motion (--observation truth), and "
        "write model.zip into --out; then `radar-ego evaluate --policy DIR/model.zip` "
        "drives it on both. Ctrl-C saves the model so far; --resume continues it.",
    )
    add_env_options(train)
    train.add_argument(
        "--algo",
        choices=("ppo", "sac", "dqn"),
        default="ppo",
        help="default ppo; sac needs continuous actions (lane-keeping-v0, ContinuousAction), "
        "dqn discrete ones",
    )
    train.add_argument(
        "--observation",
        choices=("radar", "truth", "blind"),
        default="radar",
        help="what the agent learns on: radar (default: RadarEgo/<id>, the radar estimate), "
        "truth (the base env, the same features from the true motion) or blind (the motion "
        "of its own steering commands, docs/agents.md)",
    )
    add_conditions_option(train)
    train.add_argument(
        "--reward",
        choices=("scenario", "lane-centring", "lane-centring-comfort"),
        default=None,
        help="training reward: the scenario's own (default), highway-env's racetrack "
        "lane-centring reward, or that with ISO 11270's lateral-jerk cost (docs/agents.md)",
    )
    train.add_argument(
        "--normalize",
        action="store_true",
        help="observations and rewards through SB3's VecNormalize (rl-zoo3's normalize: "
        "true); the statistics go to DIR/vecnormalize.pkl and evaluate applies them",
    )
    train.add_argument(
        "--timesteps",
        type=positive_int,
        default=None,
        metavar="N",
        help="environment steps (default: --zoo's n_timesteps, else 20000, highway-env's "
        "scripts); with --resume the total, counting the steps already trained",
    )
    train.add_argument(
        "--zoo",
        default=None,
        metavar="FILE",
        help="an rl-zoo3 hyperparameter file (ppo.yml: the shipped one, docs/agents.md): "
        "its hyperparameters, n_timesteps, normalize, env_kwargs and DrivingConditions "
        "wrapper, under the options given here",
    )
    train.add_argument(
        "--n-envs",
        type=positive_int,
        default=None,
        metavar="K",
        help="vectorised training envs (default: --zoo's n_envs, else 2)",
    )
    train.add_argument(
        "--eval-freq",
        type=positive_int,
        default=None,
        metavar="N",
        help="steps per env between evaluations (default timesteps/5/n-envs)",
    )
    train.add_argument(
        "--eval-episodes",
        type=positive_int,
        default=3,
        metavar="N",
        help="episodes per evaluation (default 3)",
    )
    train.add_argument(
        "--out", type=Path, default=Path("runs/train"), help="output directory (default runs/train)"
    )
    train.add_argument("--verbose", type=int, default=0, help="SB3 verbosity")
    train.add_argument(
        "--hyperparams",
        type=json_dict,
        default=None,
        metavar="JSON",
        help="overrides of the SB3 hyperparameters, inline JSON or a .json file "
        '(e.g. \'{"learning_rate": 3e-4, "n_steps": 128}\')',
    )
    train.add_argument(
        "--tensorboard",
        type=Path,
        default=None,
        metavar="DIR",
        help="write TensorBoard logs to DIR (tensorboard --logdir DIR)",
    )
    train.add_argument(
        "--checkpoint-every",
        type=positive_int,
        default=None,
        metavar="K",
        help="save DIR/checkpoints/model_<N>_steps.zip every K steps",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    train.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in --out from its model.zip (and SAC/DQN replay buffer) "
        "up to --timesteps in total; the other options must be those of that run",
    )
    add_overwrite(train)


def _apply_zoo(args: argparse.Namespace) -> None:
    """Fill what ``--zoo FILE`` says into the options not given on the command line."""
    if args.zoo is None:
        args.timesteps = 20_000 if args.timesteps is None else args.timesteps
        args.n_envs = 2 if args.n_envs is None else args.n_envs
        args.reward = args.reward or "scenario"
        return
    from radar_ego_env.evaluation.training.zoo import read_zoo_file

    entry = read_zoo_file(args.zoo, args.env)
    if entry["config"] is not None:
        args.config = {**entry["config"], **(args.config or {})}
    for name, value in entry["env_kwargs"].items():
        if getattr(args, name, None) is None:
            setattr(args, name, value)
    args.hyperparams = {**entry["hyperparameters"], **(args.hyperparams or {})}
    args.conditions = args.conditions or entry["conditions"]
    args.normalize = args.normalize or entry["normalize"]
    args.reward = args.reward or entry["reward"]
    if args.n_envs is None and entry["n_envs"] is not None:
        args.n_envs = int(entry["n_envs"])
    if args.timesteps is None:
        args.timesteps = entry["timesteps"] or 20_000
    args.n_envs = 2 if args.n_envs is None else args.n_envs


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.runtime.setup import prepare_run
    from radar_ego_env.evaluation.training.envs import observation_source
    from radar_ego_env.evaluation.training.train import train, training_plan

    _apply_zoo(args)
    identity = {"seed": args.seed, "n_envs": args.n_envs, "normalize": args.normalize,
                "reward": args.reward}  # fmt: skip
    request = run_request(
        "train",
        args,
        algo=args.algo,
        observation=args.observation,
        hyperparameters=args.hyperparams,
        tensorboard=args.tensorboard is not None,
        resume=args.resume,
        identity=identity,
        conditions=args.conditions,
    )
    setup = prepare_run(request)  # the algorithm, the env, --out: once, before any work
    plan = training_plan(args.algo, args.n_envs, args.timesteps, args.hyperparams)
    planned = plan["timesteps_planned"]
    why = "" if planned == args.timesteps else f" ({plan['reason']})"
    resumed = f"resuming the run in {setup.out}; " if setup.resume else ""
    print(
        f"{resumed}training {args.algo.upper()} on "
        f"{observation_source(setup.settings, args.observation)}: "
        f"{args.timesteps} steps requested, "
        f"{'whole episodes' if planned is None else planned} to be trained{why}",
        flush=True,
    )
    result = train(
        algo=args.algo,
        env_id=args.env,
        timesteps=args.timesteps,
        seed=args.seed,
        out=setup.out,
        n_envs=args.n_envs,
        config=setup.request.config,
        env_kwargs=setup.request.env_kwargs(),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        verbose=args.verbose,
        hyperparameters=args.hyperparams,
        progress=not args.no_progress,
        tensorboard=args.tensorboard,
        checkpoint_every=args.checkpoint_every,
        observation=args.observation,
        resume=setup.resume,
        setup=setup,
        conditions=args.conditions,
        normalize=args.normalize,
        reward=args.reward,
    )
    if result.interrupted:
        # the model is saved: a Ctrl-C pressed again while the process tears torch down
        # would otherwise kill it by the signal (status -2) instead of the promised 130
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(
            f"{PROG}: interrupted after {result.timesteps_trained} steps; saved the model so "
            f"far to {result.model_path} and {result.model_path.with_name('training.json')} "
            '("interrupted": true); the same command with --resume continues it',
            file=sys.stderr,
        )
        return 130
    reward = "n/a" if result.eval_mean_reward is None else f"{result.eval_mean_reward:.3f}"
    print(
        f"trained {result.algo.upper()} on {result.env_id} ({result.observation}): "
        f"{result.timesteps_trained} steps in {result.seconds:.1f} s "
        f"({result.steps_per_second:.1f} steps/s, {result.cpu_seconds:.0f} s CPU), last eval "
        f"mean reward {reward}; wrote {result.model_path}"
    )
    compiled = compile_summary()  # a first run on this machine: not in the steps/s
    if compiled is not None:
        print(compiled)
    print(
        f"next: {PROG} evaluate --env {result.env_id} --policy {result.model_path} "
        "(the same --config, --ego-motion and --conditions; it drives the truth and the "
        "radar, and with --arms truth,radar,blind blind)"
    )
    return 0
