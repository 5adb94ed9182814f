"""``radar-ego evaluate``: a policy on the truth and on the radar estimate, same seeds."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import (
    PROG,
    CLIError,
    add_env_options,
    add_overwrite,
    add_run_options,
    add_verdict_options,
    episode_indices,
    run_request,
)
from radar_ego_env.compilation import compile_summary

__all__ = ["add_parser", "format_comparison", "run"]


def add_parser(commands: Any) -> None:
    evaluate = commands.add_parser(
        "evaluate",
        help="compare a policy driving on the truth and on the radar estimate",
        description="Run each episode twice under the same seed (policy observing the "
        "truth, and observing the radar estimate) and write metrics.json, cycles.csv and "
        "figures into --out. A multi-agent scenario drives every controlled vehicle with "
        "its own built-in policy and reports each vehicle and the pooled vehicles. Ctrl-C "
        "keeps the finished episodes; the same command resumes.",
    )
    add_env_options(evaluate)
    evaluate.add_argument(
        "--policy",
        default="controller",
        help="idle, random, controller (default; meta actions), pilot (ContinuousAction on "
        "Kinematics scenarios: evaluate configures the env), lane-keeping (lane-keeping-v0) "
        "or a model.zip",
    )
    add_run_options(
        evaluate,
        episodes_help="episodes (default 10)",
        workers_help="parallel processes (default 1); with --backend ray, the CPUs of a "
        "local Ray instance",
        out=Path("runs/evaluate"),
        out_help="output directory (default runs/evaluate)",
        figures_help="skip the PNG figures",
    )
    evaluate.add_argument(
        "--plot-episodes",
        type=episode_indices,
        default=None,
        metavar="I,J",
        help="errors.png: these episodes (0-based indices) instead of the median and "
        "10-90%% band over all episodes",
    )
    add_verdict_options(evaluate)
    add_overwrite(evaluate)


def format_comparison(metrics: dict[str, dict[str, Any]]) -> str:
    """A plain-text table of truth vs radar metrics with the paired differences."""
    from radar_ego_env.evaluation.report.tables import comparison_table

    return comparison_table(metrics)


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.loop.closed_loop import evaluate, write_outputs
    from radar_ego_env.evaluation.loop.rollout import is_multi_agent_run
    from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
    from radar_ego_env.evaluation.runtime.setup import prepare_run

    if args.plot_episodes is not None and max(args.plot_episodes) >= args.episodes:
        raise CLIError(
            f"{PROG} evaluate: error: --plot-episodes {max(args.plot_episodes)} is out of "
            f"range for --episodes {args.episodes} (indices start at 0)"
        )
    # everything a user can get wrong, once, before --out is touched
    setup = prepare_run(run_request("evaluate", args, arms=args.arms, conditions=args.conditions))
    multi = is_multi_agent_run(setup.settings)
    if setup.resume:
        _say_resuming(setup, args, multi)
    if multi:  # a built-in policy per controlled vehicle: per vehicle and pooled
        from radar_ego_env.evaluation.loop.multi_agent_evaluation import (
            evaluate_multi_agent as evaluate,
        )
        from radar_ego_env.evaluation.loop.multi_agent_evaluation import (
            write_multi_agent_outputs as write_outputs,
        )
    try:
        result = evaluate(
            setup,
            episodes=args.episodes,
            seed=args.seed,
            workers=args.workers,
            progress=not args.no_progress,
        )
    except RunInterrupted as interrupt:
        return _write_partial(interrupt.result, args, setup.store, multi)
    paths = write_outputs(
        result, args.out, figures=not args.no_figures, plot_episodes=args.plot_episodes
    )
    setup.store.clear()  # complete: the finished runs are all in the outputs now
    if multi:
        from radar_ego_env.evaluation.report.tables import multi_agent_comparison_table

        print(multi_agent_comparison_table(result.metrics))
    else:
        print(format_comparison(result.metrics))
    compiled = compile_summary()  # a first run on this machine: not in the times above
    if compiled is not None:
        print(compiled)
    print(f"wrote {', '.join(str(p) for p in paths.values())}")
    return 0


def _say_resuming(setup: Any, args: argparse.Namespace, multi: bool) -> None:
    from radar_ego_env.evaluation.loop.rollout import ARMS, episode_seeds

    if multi:
        from radar_ego_env.evaluation.loop.multi_agent_evaluation import VehicleRecordStore

        stored = VehicleRecordStore(setup.store).load()
    else:
        stored = setup.store.load()
    seeds = episode_seeds(args.seed, args.episodes)
    arms = [a for a in ARMS if a in setup.request.arms]
    found = sum((s, mode) in stored for s in seeds for mode in arms)
    print(
        f"resuming the interrupted run in {setup.out}: {found} of {len(arms) * len(seeds)} "
        f"runs ({', '.join(arms)} of each episode) already finished, skipping them "
        "(--overwrite starts afresh)",
        flush=True,
    )


def _write_partial(result: Any, args: argparse.Namespace, store: Any, multi: bool) -> int:
    """Ctrl-C: write the finished episodes, marked partial (no figures), and exit 130."""
    from radar_ego_env.evaluation.loop.closed_loop import write_outputs

    if multi:
        from radar_ego_env.evaluation.loop.multi_agent_evaluation import (
            write_multi_agent_outputs as write_outputs,
        )

    if not result.seeds:
        print(
            f"{PROG}: interrupted before the first episode finished; the finished runs are "
            f"kept in {store.root}: run the same command again to resume",
            file=sys.stderr,
        )
        return 130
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
