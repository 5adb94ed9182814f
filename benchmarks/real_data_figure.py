"""Make the README's "Real data" figure: ``radar-ego replay`` on a simulated recording.

The recording is the package's sample (``radar-ego sample-recording``,
``radar_ego_env.datasets.sample``) in RadarScenes' layout: four unsynchronised radars at
13-14 Hz, 30 s of driving (straight, then weaving), the reference clock 110 ms late and its
speed 1.15 % low, two radars mounted 0.34 deg and -0.23 deg off. Needs the ``data`` extra.

Usage::

    python benchmarks/real_data_figure.py [--out runs/real-data-figure]
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("runs/real-data-figure"))
    args = parser.parse_args()
    from radar_ego_env.cli import main as radar_ego
    from radar_ego_env.datasets.sample import write_sample_recording

    sequence = write_sample_recording(args.out / "recording")["radarscenes"]
    replay = args.out / "replay"
    status = radar_ego(
        [
            "replay",
            str(sequence),
            "--calibrate",
            "--out",
            str(replay),
            "--overwrite",
            "--no-progress",
        ]
    )
    if status == 0:
        target = ROOT / "docs" / "images" / "real_data_replay.png"
        shutil.copyfile(replay / "replay_estimate.png", target)
        print(f"wrote {target}")
    return status


if __name__ == "__main__":
    raise SystemExit(main())
