"""``radar-ego replay PATH``: the estimator over a recording (docs/datasets.md)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import add_overwrite, positive_float

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    replay = commands.add_parser(
        "replay",
        help="run the estimator over a recorded sequence and score it against its reference",
        description="Replay a recording (RadarScenes sequence directory, or a detections "
        "table with --mounts and optionally --reference): estimate the ego-motion, the "
        "reference clock offset and the noise, and write metrics.json, cycles.csv and "
        "figures into --out. Needs the data extra: pip install 'radar-ego-env[data]'.",
    )
    replay.add_argument("path", type=Path, help="sequence directory or detections .csv/.parquet")
    replay.add_argument(
        "--format",
        choices=("radarscenes", "table"),
        default=None,
        help="input format (default: from the path)",
    )
    replay.add_argument("--dof", type=int, choices=(2, 3), default=2, help="motion model (2)")
    replay.add_argument(
        "--calibrate",
        action="store_true",
        help="estimate the mounting yaws first (no reference used)",
    )
    replay.add_argument(
        "--mounts",
        type=Path,
        default=None,
        metavar="F",
        help="mounts CSV/JSON (sensor, x, y, yaw); required for tables",
    )
    replay.add_argument(
        "--reference",
        type=Path,
        default=None,
        metavar="F",
        help="reference odometry table (time, x, y, yaw, vx, yaw_rate[, vy])",
    )
    replay.add_argument(
        "--clock-offset",
        type=float,
        default=None,
        metavar="S",
        help="fix reference minus radar time (s) instead of estimating it",
    )
    replay.add_argument(
        "--window",
        type=positive_float,
        default=0.1,
        metavar="S",
        help="grouping window of the radars' latest cycles, s (0.1)",
    )
    replay.add_argument(
        "--async-estimator",
        choices=("filter", "groups"),
        default="filter",
        help="one radar's cycle at a time in the asynchronous filter (default), or sliding "
        "groups of the latest cycle of each radar",
    )
    replay.add_argument(
        "--out",
        type=Path,
        default=Path("runs/replay"),
        help="output directory (default runs/replay)",
    )
    replay.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    replay.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_overwrite(replay)


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.evaluation.replay.run import (
        check_inputs,
        format_summary,
        load_recording,
        replay,
        write_replay_outputs,
    )
    from radar_ego_env.evaluation.runtime.outdir import REPLAY_OUTPUTS, prepare_out_dir

    fmt = check_inputs(args.path, args.format, args.mounts, args.reference)
    prepare_out_dir(args.out, overwrite=args.overwrite, outputs=REPLAY_OUTPUTS)
    recording = load_recording(args.path, fmt, args.mounts, args.reference)
    result = replay(
        recording,
        dof=args.dof,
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
