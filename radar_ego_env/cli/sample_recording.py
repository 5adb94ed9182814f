"""``radar-ego sample-recording``: a small simulated recording to replay, no download."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import PROG, add_overwrite, positive_float

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    sample = commands.add_parser(
        "sample-recording",
        help="write a small simulated recording (RadarScenes layout and tables) to replay",
        description="Write a simulated 30 s drive seen by four unsynchronised radars, in "
        "RadarScenes' layout (OUT/RadarScenes/data/sequence_1) and as CSV tables "
        "(OUT/table), with its reference clock 110 ms late, its speed 1.15 %% low and two "
        "radars mounted off, then print the replay commands. Needs the data extra.",
    )
    sample.add_argument(
        "--out", type=Path, default=Path("runs/sample"), help="output directory (runs/sample)"
    )
    sample.add_argument("--duration", type=positive_float, default=None, metavar="S",
                        help="length of the drive, s (30)")  # fmt: skip
    sample.add_argument("--seed", type=int, default=None, help="simulation seed (1)")
    add_overwrite(sample)


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.datasets.sample import write_sample_recording
    from radar_ego_env.evaluation.runtime.outdir import prepare_out_dir

    out = prepare_out_dir(args.out, overwrite=args.overwrite, outputs=("RadarScenes", "table"))
    paths = write_sample_recording(out, duration=args.duration, seed=args.seed)
    table = paths["detections"]
    print(f"wrote {paths['radarscenes']} (RadarScenes layout) and {table.parent} (tables)")
    print("replay them with")
    print(f"  {PROG} replay {paths['radarscenes']} --calibrate --out {out}/replay-radarscenes")
    print(
        f"  {PROG} replay {table} --mounts {paths['mounts']} --reference {paths['reference']}"
        f" --out {out}/replay-table"
    )
    return 0
