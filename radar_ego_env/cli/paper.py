"""``radar-ego paper``: the paper's simulation study (Table I, Fig. 6/7, the findings)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import PROG, CLIError, add_backend_arguments, positive_int

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    paper = commands.add_parser(
        "paper",
        help="reproduce the paper's simulation study: Table I, Fig. 6/7, the five findings",
        description="Reproduce the simulation study of Kellner et al. (Section IV): our "
        "Table I beside the paper's, the Fig. 6/7 sweeps, and a verdict on each of the "
        "paper's five findings against its Monte-Carlo error (holds, violated, or "
        "undecided at this sample size), written into --out. Exit status 1 if a finding "
        "is violated.",
    )
    paper.add_argument(
        "--trials", type=positive_int, default=10_000, metavar="N", help="trials (default 10000)"
    )
    paper.add_argument("--seed", type=int, default=0, help="root random seed (default 0)")
    paper.add_argument(
        "--out", type=Path, default=Path("radar-ego-paper"), help="default ./radar-ego-paper"
    )
    paper.add_argument(
        "--workers", type=positive_int, default=1, metavar="W", help="processes (default 1)"
    )
    add_backend_arguments(paper)
    paper.add_argument("--no-sweeps", action="store_true", help="skip the Fig. 6/7 sweeps")
    paper.add_argument(
        "--sweep-cycles",
        type=positive_int,
        default=None,
        metavar="N",
        help="cycles per sweep point (default trials // 2, clipped to 500..5000)",
    )
    paper.add_argument(
        "--confidence",
        type=float,
        default=None,
        metavar="P",
        help="simultaneous confidence of each finding's intervals (default 0.999)",
    )
    paper.add_argument("--no-progress", action="store_true", help="no progress bars")


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.paper import (
        CONFIDENCE,
        check_study_arguments,
        run_paper_study,
    )
    from radar_ego_env.evaluation.paper.study import CHUNK_TRIALS
    from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
    from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run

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
        identity = {"trials": args.trials, "seed": args.seed, "chunk_trials": CHUNK_TRIALS}
        request = RunRequest(
            "paper", None, out=args.out, workers=args.workers, backend=args.backend,
            address=args.ray_address, identity=identity,
        )  # fmt: skip
        setup = prepare_run(request)  # a re-run replaces the study's own files
    except ValueError as err:
        raise CLIError(f"{PROG} paper: error: {err}") from None
    if setup.resume:
        print(
            f"resuming the interrupted study in {args.out}: its finished trials are kept "
            "(same --trials and --seed)",
            flush=True,
        )
    elif setup.replaced:
        print(
            f"replacing the previous study in {args.out} ({', '.join(setup.replaced)})",
            flush=True,
        )
    try:
        result = run_paper_study(
            seed=args.seed,
            progress=not args.no_progress,
            sweeps=not args.no_sweeps,
            setup=setup,
            store=setup.store,
            **options,
        )
    except RunInterrupted as interrupt:
        written = ", ".join(str(p) for p in interrupt.paths.values()) or "nothing"
        print(
            f"{PROG} paper: {interrupt}; wrote {written}; the same command resumes",
            file=sys.stderr,
        )
        return 130
    setup.store.clear()  # complete: the trials are all in the outputs now
    print(result.summary())
    if result.violated:
        names = "; ".join(f.name for f in result.violated)
        print(f"{PROG} paper: finding violated: {names}", file=sys.stderr)
    return result.exit_code
