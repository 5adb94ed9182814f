"""``radar-ego sweep``: the evaluation at every point of a grid of settings."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import (
    PROG,
    add_env_options,
    add_overwrite,
    add_run_options,
    add_verdict_options,
    run_request,
)

__all__ = ["add_parser", "run"]


def _vary(text: str) -> Any:
    from radar_ego_env.evaluation.sweep.grid import parse_vary

    try:
        return parse_vary(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_parser(commands: Any) -> None:
    sweep = commands.add_parser(
        "sweep",
        help="a degradation sweep: evaluate at every value of radar/fault/estimator settings",
        description="Evaluate the policy (truth and radar, optionally blind: same seeds) at "
        "every point of a "
        "grid of settings (the cartesian product of every --vary) and write sweep.json, "
        "sweep.csv and sweep.png into --out. Each finished point is written at once; a "
        "re-run of the same sweep with the same --out resumes, a different sweep there is "
        "refused.",
    )
    add_env_options(sweep)
    sweep.add_argument(
        "--policy",
        default="controller",
        help="idle, random, controller (default), pilot, lane-keeping or a model.zip",
    )
    sweep.add_argument(
        "--vary",
        type=_vary,
        action="append",
        required=True,
        metavar="KEY=V1,V2,...",
        help="a dotted setting and its values (radar.sigma_velocity=0.1,1, "
        "faults.mount_yaw_error=0,0.05, estimator.solver=lsq,odr, config.vehicles_count=10,"
        "30); values are JSON, else strings; repeat for a grid",
    )
    add_run_options(
        sweep,
        episodes_help="episodes per point, the same seeds at every point (default 10)",
        workers_help="parallel processes for the whole sweep (default 1)",
        out=Path("runs/sweep"),
        out_help="output directory (default runs/sweep); the same sweep there is resumed",
        figures_help="skip sweep.png",
    )
    add_verdict_options(sweep)
    add_overwrite(
        sweep, help="discard a previous sweep in --out (sweep.*, points/) instead of resuming it"
    )


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.loop.rollout import ARMS
    from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
    from radar_ego_env.evaluation.runtime.setup import prepare_run
    from radar_ego_env.evaluation.sweep.run import format_summary, plan_sweep, run_sweep

    arms = [a for a in ARMS if a in args.arms]  # in one order: the same sweep resumes
    identity = {"episodes": args.episodes, "seed": args.seed, "arms": arms}
    # every key, every point's settings, the arms and the policy's env, once, before --out
    request = run_request(
        "sweep", args, vary=args.vary, identity=identity, conditions=args.conditions,
        arms=args.arms,
    )  # fmt: skip
    setup = prepare_run(request)
    out = setup.out
    plan = plan_sweep(setup.points, args.vary, args.episodes, args.seed, out, arms=args.arms)
    print(plan.summary(), flush=True)
    try:
        result = run_sweep(
            plan,
            workers=args.workers,
            progress=not args.no_progress,
            figure=not args.no_figures,
            **setup.backend,
        )
    except RunInterrupted as interrupt:
        print(
            f"{PROG} sweep: {interrupt}; wrote {interrupt.paths['json']} (partial); re-run "
            "the same command to resume",
            file=sys.stderr,
        )
        return 130
    print(format_summary(result))
    written = ["sweep.json", "sweep.csv"] + ([] if args.no_figures else ["sweep.png"])
    print(f"wrote {', '.join(str(out / name) for name in written)} and {out / 'points'}/")
    return 0
