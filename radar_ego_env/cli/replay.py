"""``radar-ego replay PATH``: the estimator over a recording (docs/datasets.md)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from radar_ego_env.cli.options import add_overwrite, json_dict, positive_float

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    replay = commands.add_parser(
        "replay",
        help="run the estimator over a recorded sequence and score it against its reference",
        description="Replay a recording (RadarScenes sequence directory, a detections "
        "table with --mounts and optionally --reference, a ROS 1/2 bag, a nuScenes data "
        "root with --scene): estimate the ego-motion, the reference clock offset and the "
        "noise, and write metrics.json, cycles.csv and figures into --out. Needs the data "
        'extra: pip install -e ".[data]" in a checkout. No recording at hand? radar-ego '
        "sample-recording writes one.",
    )
    replay.add_argument(
        "path",
        type=Path,
        help="sequence directory, detections .csv/.parquet, ROS bag, or nuScenes data root",
    )
    replay.add_argument(
        "--format",
        choices=("radarscenes", "table", "rosbag", "nuscenes"),
        default=None,
        help="input format (default: from the path)",
    )
    replay.add_argument(
        "--dof",
        type=int,
        choices=(2, 3),
        default=None,
        help="motion model (default: the --tracker-defaults': 2 for 'recording', 3 for 'env')",
    )
    replay.add_argument(
        "--tracker",
        type=json_dict,
        default=None,
        metavar="JSON",
        help="TrackerSettings over the --tracker-defaults, inline JSON or a .json file "
        '(e.g. \'{"filter_gate": 20, "estimator": {"solver": "lsq"}}\')',
    )
    replay.add_argument(
        "--tracker-defaults",
        choices=("recording", "env"),
        default="recording",
        help="the tracker settings to start from: 'recording' (default: RECORDING_OVERRIDES, "
        "2 DOF and the 'car' process noise, for a real car) or 'env' (exactly the env's "
        "tracker: 3 DOF, highway-env's process noise)",
    )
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
    _add_recording_options(replay)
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
        default=None,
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


def _add_recording_options(parser: Any) -> None:
    """Options of the ROS-bag and nuScenes loaders (docs/datasets.md)."""
    group = parser.add_argument_group("ROS bags and nuScenes")
    group.add_argument(
        "--radar-topic",
        action="append",
        default=None,
        metavar="T",
        help="rosbag: a radar PointCloud2 topic (repeat; default every one with a Doppler field)",
    )
    group.add_argument(
        "--reference-topic",
        default=None,
        metavar="T",
        help="rosbag: nav_msgs/Odometry or body-frame TwistStamped topic (default the only "
        "Odometry topic)",
    )
    group.add_argument(
        "--base-frame",
        default=None,
        metavar="F",
        help="rosbag: vehicle frame of /tf_static, origin at the rear axle (base_link)",
    )
    group.add_argument(
        "--reference-point",
        type=float,
        nargs=2,
        default=None,
        metavar=("X", "Y"),
        help="rosbag: the middle of the rear axle in --base-frame, m (default 0 0)",
    )
    group.add_argument(
        "--doppler-field",
        default=None,
        metavar="NAME",
        help="rosbag: the PointCloud2 field of the radial velocity (default: doppler, "
        "radial_velocity, v_r, vr, velocity, range_rate, v_doppler, the first present)",
    )
    group.add_argument(
        "--doppler-sign",
        type=int,
        choices=(1, -1),
        default=None,
        help="rosbag: -1 if the driver reports approaching targets positive (default 1)",
    )
    group.add_argument("--scene", default=None, metavar="S", help="nuscenes: scene name or token")
    group.add_argument(
        "--nuscenes-reference",
        choices=("ego_pose", "can_bus"),
        default=None,
        help="nuscenes: differentiated ego poses (default) or the CAN-bus expansion's poses",
    )
    group.add_argument(
        "--nuscenes-version",
        default=None,
        metavar="V",
        help="nuscenes: table version, e.g. v1.0-mini (default the only one present)",
    )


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


def run(args: argparse.Namespace) -> int:
    from radar_ego_env.estimation.tracker_settings import TrackerSettings
    from radar_ego_env.evaluation.replay.run import (
        check_inputs,
        format_summary,
        load_recording,
        replay,
        write_replay_outputs,
    )
    from radar_ego_env.evaluation.runtime.outdir import REPLAY_OUTPUTS, prepare_out_dir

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
