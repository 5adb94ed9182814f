"""``radar-ego demo``: one short episode with the estimator in the loop."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import add_env_options, add_overwrite, run_request
from radar_ego_env.compilation import compile_summary

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    demo = commands.add_parser(
        "demo",
        help="one short episode with the estimator in the loop: table, animation, figure",
        description="Run one short episode with the radar estimator in the loop; print a "
        "summary table and write an animation and an estimate-vs-truth figure into --out.",
    )
    add_env_options(demo)
    demo.add_argument(
        "--policy", default="controller", help="idle, random, controller (default) or a model.zip"
    )
    demo.add_argument(
        "--out",
        type=Path,
        default=Path("radar-ego-demo"),
        help="output directory (default ./radar-ego-demo)",
    )
    demo.add_argument(
        "--format",
        choices=("gif", "mp4"),
        default="gif",
        help="animation format (default gif; mp4 needs imageio-ffmpeg)",
    )
    demo.add_argument("--no-animation", action="store_true", help="skip the animation")
    add_overwrite(demo)


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.demo import demo_config, run_demo
    from radar_ego_env.evaluation.runtime.setup import prepare_run

    animation = None if args.no_animation else args.format
    request = run_request("demo", args, animation=animation)
    request = replace(request, config=demo_config(request.config))
    setup = prepare_run(request)  # a re-run of the demo replaces its own files: no flag
    if setup.replaced:
        print(f"replacing the previous demo in {args.out} ({', '.join(setup.replaced)})")
    print(
        f"running one {setup.settings.env_id} episode with the radar estimator in the loop ...",
        flush=True,
    )
    summary = run_demo(
        env_id=args.env, policy=args.policy, seed=args.seed, out=setup.out,
        animation=animation, setup=setup,
    )  # fmt: skip
    print(summary.table)
    compiled = compile_summary()  # a first run on this machine: the kernels' compilation
    if compiled is not None:
        print(compiled)
    for path in summary.paths.values():
        print(f"wrote {path}")
    return 0
