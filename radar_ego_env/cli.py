"""The ``radar-ego`` command line: ``demo``, ``evaluate``, ``train``, ``replay`` and ``paper``.

``radar-ego demo`` runs one short episode with the estimator in the loop and writes an
animation and a figure; ``radar-ego evaluate`` compares a policy on the truth and on the
radar estimate; ``radar-ego train`` trains a stable-baselines3 agent on the radar
estimate or on the truth (``--observation``); ``radar-ego paper`` reproduces the paper's
simulation study. ``python -m radar_ego_env`` is the same program.

Bad input (an unknown env id, a missing model file, a non-positive count, malformed
JSON, a bad ``--config`` value or env setting, an ``--out`` that is a file or a non-empty
directory without ``--overwrite``) prints one line ``radar-ego: error: ...`` to stderr and
exits with status 2, before any work is done (see ``evaluation/runtime/preflight.py`` and
``evaluation/runtime/outdir.py``). Ctrl-C exits with status 130; ``train`` saves the model so far,
``evaluate`` the finished episodes (marked partial; the same command resumes, see
``evaluation/runtime/progress_store.py``). A re-run of ``demo`` (or ``paper``) replaces that
command's own earlier files and says so.
Set ``RADAR_EGO_DEBUG=1`` to see the traceback of an unexpected failure instead.
``radar-ego paper`` exits with status 1 when one of the paper's findings is violated
(undecided at the chosen number of trials is not a failure); Ctrl-C exits with 130.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from radar_ego_env._cli_backend import add_backend_arguments, backend_options

__all__ = ["add_backend_arguments", "backend_options", "build_parser", "main"]

from radar_ego_env.cli_options import PROG, CLIError, build_parser


def _config(args: argparse.Namespace) -> dict[str, Any] | None:
    config = dict(args.config) if args.config is not None else None
    if args.duration is not None:
        config = {**(config or {}), "duration": args.duration}
    return config


def _env_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    return {
        name: getattr(args, attr)
        for name, attr in (
            ("radar", "radar"),
            ("estimator", "estimator"),
            ("ego_motion", "ego_motion"),
            ("faults", "faults"),
        )
        if getattr(args, attr) is not None
    }


def _run_evaluate(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.agents.policies import make_policy
    from radar_ego_env.evaluation.agents.policy_setup import (
        check_policy_supports,
        configure_for_policy,
    )
    from radar_ego_env.evaluation.loop.closed_loop import EvaluationInterrupted, evaluate
    from radar_ego_env.evaluation.loop.rollout import RunSettings
    from radar_ego_env.evaluation.runtime.outdir import EVALUATE_OUTPUTS, prepare_out_dir
    from radar_ego_env.evaluation.runtime.preflight import check_env
    from radar_ego_env.evaluation.runtime.progress_store import ProgressStore

    # everything a user can get wrong is checked before the first episode
    full_id = check_env(args.env, _config(args), _env_kwargs(args))
    if args.plot_episodes is not None and max(args.plot_episodes) >= args.episodes:
        raise CLIError(
            f"{PROG} evaluate: error: --plot-episodes {max(args.plot_episodes)} is out of "
            f"range for --episodes {args.episodes} (indices start at 0)"
        )
    make_policy(args.policy)  # an unknown policy or a missing model.zip: before --out
    settings = RunSettings(
        env_id=full_id,
        policy=args.policy,
        config=_config(args),
        max_steps=args.max_steps,
        **_env_kwargs(args),
    )
    # pilot / lane-keeping: the env configured for the policy, and a scenario that cannot
    # run it (two-way, lane-keeping-v0 for the pilot: ContinuousAction) is one line, before
    # --out is touched
    settings = configure_for_policy(settings)
    check_policy_supports(settings)
    backend = backend_options(args)  # --backend / --ray-address (Ray installed?), before --out
    store = ProgressStore(args.out, settings)
    resume = _resume_or_overwrite(args, store)
    policy_file = Path(args.policy)
    prepare_out_dir(
        args.out,
        overwrite=args.overwrite,
        resume=resume,
        outputs=EVALUATE_OUTPUTS,
        keep=[policy_file] if policy_file.suffix == ".zip" else [],
    )
    try:
        result = evaluate(
            settings,
            episodes=args.episodes,
            seed=args.seed,
            workers=args.workers,
            progress=not args.no_progress,
            store=store,
            **backend,
        )
    except EvaluationInterrupted as interrupt:
        return _write_partial(interrupt.result, args, store)
    paths = _write_uninterrupted(result, args)
    store.clear()  # complete: the finished runs are all in the outputs now
    print(format_comparison(result.metrics))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def _resume_or_overwrite(args: argparse.Namespace, store: Any) -> bool:
    """Whether ``evaluate`` resumes an interrupted run in ``--out``; say what happens."""
    out = Path(args.out)
    if not out.is_dir() or not any(out.iterdir()):
        return False
    if args.overwrite:
        print(f"--overwrite: replacing the previous run's outputs in {out}", flush=True)
        return False
    if not store.exists():
        return False  # prepare_out_dir refuses the non-empty directory
    if not store.matches():
        raise CLIError(
            f"{PROG} evaluate: error: --out {out} holds an interrupted run with other "
            "settings (env, policy, --config, --radar, ...); run it with those settings to "
            "resume it, pass --overwrite to replace it, or choose another --out"
        )
    from radar_ego_env.evaluation.loop.rollout import episode_seeds

    stored = store.load()
    seeds = episode_seeds(args.seed, args.episodes)
    found = sum((s, mode) in stored for s in seeds for mode in ("truth", "radar"))
    print(
        f"resuming the interrupted run in {out}: {found} of {2 * len(seeds)} runs "
        "(truth and radar of each episode) already finished, skipping them "
        "(--overwrite starts afresh)",
        flush=True,
    )
    return True


def _write_uninterrupted(result: Any, args: argparse.Namespace) -> dict[str, Path]:
    from radar_ego_env.evaluation.loop.closed_loop import write_outputs

    return write_outputs(
        result, args.out, figures=not args.no_figures, plot_episodes=args.plot_episodes
    )


def _write_partial(result: Any, args: argparse.Namespace, store: Any) -> int:
    """Ctrl-C: write the finished episodes, marked partial (no figures), and exit 130."""
    import signal
    import threading

    from radar_ego_env.evaluation.loop.closed_loop import write_outputs

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main_thread else None
    try:  # a second Ctrl-C would leave half-written files: the writing is short
        paths = write_outputs(result, args.out, figures=False)
    finally:
        if main_thread:
            signal.signal(signal.SIGINT, previous)
    print(
        f"{PROG}: interrupted after {len(result.seeds)} of {result.requested} episodes; wrote "
        f"{', '.join(str(p) for p in paths.values())} (marked partial, no figures); the "
        f"finished runs are kept in {store.root}: run the same command again to resume",
        file=sys.stderr,
    )
    return 130


def format_comparison(metrics: dict[str, dict[str, Any]]) -> str:
    """A plain-text table of truth vs radar metrics with the paired differences."""
    from radar_ego_env.evaluation.report.tables import comparison_table

    return comparison_table(metrics)


def _run_train(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.agents.sb3 import import_sb3
    from radar_ego_env.evaluation.runtime.outdir import TRAIN_OUTPUTS, prepare_out_dir
    from radar_ego_env.evaluation.runtime.preflight import check_env
    from radar_ego_env.evaluation.training.envs import (
        check_training_env,
        observation_source,
        training_settings,
    )
    from radar_ego_env.evaluation.training.train import (
        train,
        training_plan,
        validate_hyperparameters,
    )

    import_sb3()  # the train extra missing: the install hint before anything else
    hyperparams = validate_hyperparameters(args.algo, args.hyperparams)
    full_id = check_env(args.env, _config(args), _env_kwargs(args))
    settings = training_settings(full_id, _config(args), _env_kwargs(args))
    check_training_env(args.algo, settings, args.observation)  # e.g. DQN on steering: 1 line
    prepare_out_dir(args.out, overwrite=args.overwrite, outputs=TRAIN_OUTPUTS)
    plan = training_plan(args.algo, args.n_envs, args.timesteps, hyperparams)
    planned = plan["timesteps_planned"]
    why = "" if planned == args.timesteps else f" ({plan['reason']})"
    print(
        f"training {args.algo.upper()} on {observation_source(settings, args.observation)}: "
        f"{args.timesteps} steps requested, "
        f"{'whole episodes' if planned is None else planned} to be trained{why}",
        flush=True,
    )
    result = train(
        algo=args.algo,
        env_id=args.env,
        timesteps=args.timesteps,
        seed=args.seed,
        out=args.out,
        n_envs=args.n_envs,
        config=_config(args),
        env_kwargs=_env_kwargs(args),
        eval_freq=args.eval_freq,
        eval_episodes=args.eval_episodes,
        verbose=args.verbose,
        hyperparameters=hyperparams,
        progress=not args.no_progress,
        tensorboard=args.tensorboard,
        checkpoint_every=args.checkpoint_every,
        observation=args.observation,
    )
    if result.interrupted:
        # the model is saved: a Ctrl-C pressed again while the process tears torch down
        # would otherwise kill it by the signal (status -2) instead of the promised 130
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        print(
            f"{PROG}: interrupted after {result.timesteps_trained} steps; saved the model so "
            f"far to {result.model_path} and {result.model_path.with_name('training.json')} "
            '("interrupted": true)',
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
    print(
        f"next: {PROG} evaluate --env {result.env_id} --policy {result.model_path} "
        "(the same --config and --ego-motion; it drives the truth and the radar)"
    )
    return 0


def _run_demo(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.agents.policies import make_policy
    from radar_ego_env.evaluation.demo import run_demo
    from radar_ego_env.evaluation.runtime.outdir import DEMO_OUTPUTS, only_outputs, prepare_out_dir
    from radar_ego_env.evaluation.runtime.preflight import check_env

    check_env(args.env, _config(args), _env_kwargs(args))
    make_policy(args.policy)
    previous = only_outputs(args.out, DEMO_OUTPUTS)  # a re-run of the demo: no flag needed
    if previous:
        print(f"replacing the previous demo in {args.out} ({', '.join(previous)})", flush=True)
    overwrite = args.overwrite or bool(previous)
    prepare_out_dir(args.out, overwrite=overwrite, outputs=DEMO_OUTPUTS)
    summary = run_demo(
        env_id=args.env,
        policy=args.policy,
        seed=args.seed,
        out=args.out,
        config=_config(args),
        animation=None if args.no_animation else args.format,
        **_env_kwargs(args),
    )
    print(summary.table)
    for path in summary.paths.values():
        print(f"wrote {path}")
    return 0


def _run_paper(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.paper import (
        CONFIDENCE,
        StudyInterrupted,
        check_study_arguments,
        run_paper_study,
    )

    options = {
        "trials": args.trials,
        "workers": args.workers,
        "backend": args.backend,
        "address": args.ray_address,
        "out": args.out,
        "sweep_cycles": args.sweep_cycles,
        "confidence": CONFIDENCE if args.confidence is None else args.confidence,
    }
    try:
        check_study_arguments(**options)  # bad input: exit 2 before any work
    except ValueError as err:
        raise CLIError(f"{PROG} paper: error: {err}") from None
    from radar_ego_env.evaluation.runtime.outdir import (
        PAPER_OUTPUTS,
        existing_outputs,
        prepare_out_dir,
    )

    previous = existing_outputs(args.out, PAPER_OUTPUTS)  # outputs of one run only
    prepare_out_dir(args.out, overwrite=True, outputs=PAPER_OUTPUTS)
    if previous:
        print(f"replacing the previous study in {args.out} ({', '.join(previous)})", flush=True)
    try:
        result = run_paper_study(
            seed=args.seed, progress=not args.no_progress, sweeps=not args.no_sweeps, **options
        )
    except StudyInterrupted as interrupt:
        written = ", ".join(str(p) for p in interrupt.files.values()) or "nothing"
        print(f"{PROG} paper: {interrupt}; wrote {written}", file=sys.stderr)
        return 130
    print(result.summary())
    if result.violated:
        names = "; ".join(f.name for f in result.violated)
        print(f"{PROG} paper: finding violated: {names}", file=sys.stderr)
    return result.exit_code


def _run_sweep(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.agents.policies import make_policy
    from radar_ego_env.evaluation.loop.rollout import RunSettings, validate_env_id
    from radar_ego_env.evaluation.runtime.outdir import prepare_out_dir
    from radar_ego_env.evaluation.runtime.preflight import check_env
    from radar_ego_env.evaluation.sweep.run import (
        SWEEP_OUTPUTS,
        SweepInterrupted,
        format_summary,
        plan_sweep,
        run_sweep,
        sweep_points,
        validate_points,
    )

    check_env(args.env, _config(args), _env_kwargs(args))  # --config, --radar, ... themselves
    base = RunSettings(
        env_id=validate_env_id(args.env),
        policy=args.policy,
        config=_config(args),
        max_steps=args.max_steps,
        **_env_kwargs(args),
    )
    points = sweep_points(base, args.vary)
    validate_points(points, args.vary)  # every key and every point's settings, up front
    backend = backend_options(args)  # --backend / --ray-address, before any work
    make_policy(args.policy)
    out = Path(args.out)
    resume = (out / "sweep.json").is_file() and not args.overwrite
    policy_file = Path(args.policy)
    prepare_out_dir(
        out,
        overwrite=args.overwrite,
        resume=resume,
        outputs=SWEEP_OUTPUTS,
        keep=[policy_file] if policy_file.suffix == ".zip" else [],
    )
    plan = plan_sweep(points, args.vary, args.episodes, args.seed, out)
    print(plan.summary(), flush=True)
    try:
        result = run_sweep(
            plan,
            workers=args.workers,
            progress=not args.no_progress,
            **backend,
            figure=not args.no_figures,
        )
    except SweepInterrupted as interrupt:
        print(f"{PROG} sweep: {interrupt}; re-run the same command to resume", file=sys.stderr)
        return 130
    print(format_summary(result))
    written = ["sweep.json", "sweep.csv"] + ([] if args.no_figures else ["sweep.png"])
    print(f"wrote {', '.join(str(out / name) for name in written)} and {out / 'points'}/")
    return 0


def _recording_options(args: argparse.Namespace) -> dict[str, Any]:
    """The ROS-bag / nuScenes loader options given on the command line."""
    from radar_ego_env.datasets import PointCloudFields

    given = {
        "radar_topics": args.radar_topic,
        "reference_topic": args.reference_topic,
        "base_frame": args.base_frame,
        "reference_point": tuple(args.reference_point) if args.reference_point else None,
        "scene": args.scene,
        "version": args.nuscenes_version,
        "reference_source": args.nuscenes_reference,
    }
    if args.doppler_field is not None or args.doppler_sign is not None:
        given["fields"] = PointCloudFields(
            radial_velocity=args.doppler_field, velocity_sign=args.doppler_sign or 1
        )
    return {k: v for k, v in given.items() if v is not None}


def _run_replay(args: argparse.Namespace) -> int:
    from radar_ego_env.estimation.tracker_settings import TrackerSettings
    from radar_ego_env.evaluation.replay.run import (
        REPLAY_OUTPUTS,
        check_inputs,
        format_summary,
        load_recording,
        replay,
        write_replay_outputs,
    )
    from radar_ego_env.evaluation.runtime.outdir import prepare_out_dir

    options = _recording_options(args)
    fmt = check_inputs(args.path, args.format, args.mounts, args.reference, options)
    settings = TrackerSettings.defaults_for(args.tracker_defaults, args.tracker)  # bad keys: first
    prepare_out_dir(args.out, overwrite=args.overwrite, outputs=REPLAY_OUTPUTS)
    if not args.no_progress:  # reading a large bag or nuScenes' tables takes a while
        print(f"reading {args.path} ({fmt}) ...", file=sys.stderr, flush=True)
    recording = load_recording(args.path, fmt, args.mounts, args.reference, **options)
    result = replay(
        recording,
        dof=args.dof,
        settings=settings,
        calibrate=args.calibrate,
        window_s=args.window,
        async_estimator=args.async_estimator,
        clock_offset_s=args.clock_offset,
        progress=not args.no_progress,
    )
    paths = write_replay_outputs(result, args.out, figures=not args.no_figures)
    print(format_summary(result.metrics))
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def _dispatch(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    runners = {
        "demo": _run_demo,
        "evaluate": _run_evaluate,
        "train": _run_train,
        "paper": _run_paper,
        "sweep": _run_sweep,
        "replay": _run_replay,
    }
    return runners[args.command](args)


def _one_line_warning(default: Any) -> Any:
    """``warnings.showwarning`` that prints the package's own warnings as one line."""
    package = str(Path(__file__).resolve().parent)

    def show(message: Any, category: Any, filename: str, lineno: int, *rest: Any) -> None:
        if str(Path(filename).resolve()).startswith(package):
            print(f"{PROG}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, *rest)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``radar-ego`` command line and return the exit status.

    Args:
        argv: arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        0 on success, 2 on bad input (one line on stderr), 1 on an unexpected failure
        or when ``paper`` finds one of the paper's findings violated, 130 on Ctrl-C.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    debug = os.environ.get("RADAR_EGO_DEBUG", "") not in ("", "0")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(warnings.showwarning)
            return _dispatch(arguments)
    except SystemExit as exit_:  # --help / --version
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except CLIError as err:
        print(err, file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as err:
        if debug:
            raise
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:
        if debug:
            raise
        print(
            f"{PROG}: error: {type(err).__name__}: {err} (RADAR_EGO_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1
