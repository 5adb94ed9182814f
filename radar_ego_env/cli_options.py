"""The ``radar-ego`` argument parser: every command, its options and their value types.

Errors of the parser are one line (no usage block) and raise :class:`CLIError`, which
:func:`radar_ego_env.cli.main` prints to stderr with exit status 2.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any, NoReturn

from radar_ego_env._cli_backend import add_backend_arguments

__all__ = ["DEFAULT_ENV", "PROG", "CLIError", "build_parser"]

PROG = "radar-ego"
DEFAULT_ENV = "RadarEgo/highway-fast-v0"


class CLIError(Exception):
    """Bad command-line input; reported as one line and exit status 2."""


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage block) and raise CLIError."""

    def error(self, message: str) -> NoReturn:
        raise CLIError(f"{self.prog}: error: {message}")


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {value}")
    return value


def _json_dict(text: str) -> dict[str, Any]:
    """A JSON object given inline or as the path of a ``.json`` file."""
    source = text
    path = Path(text)
    if not text.lstrip().startswith("{") and path.suffix == ".json":
        if not path.is_file():
            raise argparse.ArgumentTypeError(f"JSON file not found: {text}")
        source = path.read_text()
    try:
        value = json.loads(source)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(f"invalid JSON {text!r}: {err.msg}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _episode_indices(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated episode indices, got {text!r}"
        ) from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"expected indices >= 0, got {text!r}")
    return values


def _add_overwrite(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a previous run's outputs in a non-empty --out (default: refuse)",
    )


def _add_env_options(parser: argparse.ArgumentParser, with_radar: bool = True) -> None:
    parser.add_argument(
        "--env",
        default=DEFAULT_ENV,
        metavar="ID",
        help=f"RadarEgo env id or highway-env base id (default {DEFAULT_ENV})",
    )
    parser.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    parser.add_argument(
        "--config",
        type=_json_dict,
        default=None,
        metavar="JSON",
        help="highway-env config, inline JSON or a .json file (e.g. '{\"duration\": 10}')",
    )
    parser.add_argument(
        "--duration",
        type=_positive_float,
        default=None,
        metavar="S",
        help="episode duration in s (shortcut for config duration)",
    )
    if with_radar:
        for name, what in (
            (
                "radar",
                "radar sensor settings (default: each radar on its own 13-20 Hz clock; "
                '\'{"timing": "substep"}\' scans all radars at every sub-step)',
            ),
            ("estimator", "estimator settings (dof, solver, ...)"),
            ("ego-motion", "ego-motion observation settings (mode, ...)"),
            ("faults", "radar fault injection (dropout_sensors, mount_yaw_error, ...)"),
        ):
            parser.add_argument(
                f"--{name}",
                type=_json_dict,
                default=None,
                metavar="JSON",
                help=f"{what}, inline JSON or a .json file",
            )


def build_parser() -> argparse.ArgumentParser:
    """The ``radar-ego`` argument parser (every command and its options)."""
    parser = _Parser(
        prog=PROG,
        description="Doppler-radar ego-motion estimation in the loop of highway-env.",
    )
    from radar_ego_env import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    commands.required = True

    demo = commands.add_parser(
        "demo",
        help="one short episode with the estimator in the loop: table, animation, figure",
        description="Run one short episode with the radar estimator in the loop; print a "
        "summary table and write an animation and an estimate-vs-truth figure.",
    )
    _add_env_options(demo)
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
    _add_overwrite(demo)

    evaluate = commands.add_parser(
        "evaluate",
        help="compare a policy driving on the truth and on the radar estimate",
        description="Run each episode twice under the same seed (policy observing the "
        "truth, and observing the radar estimate) and write metrics.json, cycles.csv and "
        "figures.",
    )
    _add_env_options(evaluate)
    evaluate.add_argument(
        "--policy",
        default="controller",
        help="idle, random, controller (default; meta actions), pilot (ContinuousAction on "
        "Kinematics scenarios: evaluate configures the env), lane-keeping (lane-keeping-v0) "
        "or a model.zip",
    )
    _add_run_options(
        evaluate,
        episodes_help="episodes (default 10)",
        workers_help="parallel processes (default 1); with --backend ray, the CPUs of a "
        "local Ray instance",
        out=Path("runs/evaluate"),
        out_help="output directory (default runs/evaluate)",
        figures_help="skip the PNG figures",
        backend=True,
    )
    evaluate.add_argument(
        "--plot-episodes",
        type=_episode_indices,
        default=None,
        metavar="I,J",
        help="errors.png: these episodes (0-based indices) instead of the median and "
        "10-90%% band over all episodes",
    )
    _add_overwrite(evaluate)

    train = commands.add_parser(
        "train",
        help="train a stable-baselines3 agent (PPO, SAC or DQN) on the radar estimate or the truth",
        description="Train PPO, SAC or DQN on a RadarEgo env (the radar estimate) or on the "
        "base env with the same features from the true motion (--observation truth), and "
        "write model.zip; then `radar-ego evaluate --policy DIR/model.zip` drives it on both.",
    )
    _add_env_options(train)
    train.add_argument(
        "--algo",
        choices=("ppo", "sac", "dqn"),
        default="ppo",
        help="default ppo; sac needs continuous actions (lane-keeping-v0, ContinuousAction), "
        "dqn discrete ones",
    )
    train.add_argument(
        "--observation",
        choices=("radar", "truth"),
        default="radar",
        help="what the agent learns on: radar (default: RadarEgo/<id>, the radar estimate) "
        "or truth (the base env, the same features from the true motion)",
    )
    train.add_argument(
        "--timesteps",
        type=_positive_int,
        default=20_000,
        metavar="N",
        help="environment steps (default 20000, highway-env's scripts)",
    )
    train.add_argument(
        "--n-envs",
        type=_positive_int,
        default=2,
        metavar="K",
        help="vectorised training envs (default 2)",
    )
    train.add_argument(
        "--eval-freq",
        type=_positive_int,
        default=None,
        metavar="N",
        help="steps per env between evaluations (default timesteps/5/n-envs)",
    )
    train.add_argument(
        "--eval-episodes",
        type=_positive_int,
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
        type=_json_dict,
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
        type=_positive_int,
        default=None,
        metavar="K",
        help="save DIR/checkpoints/model_<N>_steps.zip every K steps",
    )
    train.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_overwrite(train)

    _add_replay_parser(commands)
    _add_paper_parser(commands)
    _add_sweep_parser(commands)
    return parser


def _vary(text: str) -> Any:
    from radar_ego_env.evaluation.sweep.run import parse_vary

    try:
        return parse_vary(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def _add_sweep_parser(commands: Any) -> None:
    sweep = commands.add_parser(
        "sweep",
        help="a degradation sweep: evaluate at every value of radar/fault/estimator settings",
        description="Evaluate the policy (truth and radar, same seeds) at every point of a "
        "grid of settings (the cartesian product of every --vary) and write sweep.json, "
        "sweep.csv and sweep.png. Each finished point is written at once; a re-run with "
        "the same --out resumes.",
    )
    _add_env_options(sweep)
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
    _add_run_options(
        sweep,
        episodes_help="episodes per point, the same seeds at every point (default 10)",
        workers_help="parallel processes for the whole sweep (default 1)",
        out=Path("runs/sweep"),
        out_help="output directory (default runs/sweep); a previous sweep there is resumed",
        figures_help="skip sweep.png",
        backend=True,
    )
    sweep.add_argument(
        "--overwrite",
        action="store_true",
        help="discard a previous sweep in --out (sweep.*, points/) instead of resuming it",
    )


def _add_replay_parser(commands: Any) -> None:
    """``radar-ego replay PATH ...``: the estimator over a recording (docs/datasets.md)."""
    replay = commands.add_parser(
        "replay",
        help="run the estimator over a recorded sequence and score it against its reference",
        description="Replay a recording (RadarScenes sequence directory, a detections "
        "table with --mounts and optionally --reference, a ROS 1/2 bag, a nuScenes data "
        "root with --scene): estimate the ego-motion, the "
        "reference clock offset and the noise, and write metrics.json, cycles.csv and "
        "figures. Needs the data extra: pip install 'radar-ego-env[data]'.",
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
        type=_json_dict,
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
        type=_positive_float,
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
    _add_overwrite(replay)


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


def _add_paper_parser(commands: Any) -> None:
    paper = commands.add_parser(
        "paper",
        help="reproduce the paper's simulation study: Table I, Fig. 6/7, the five findings",
        description="Reproduce the simulation study of Kellner et al. (Section IV): our "
        "Table I beside the paper's, the Fig. 6/7 sweeps, and a verdict on each of the "
        "paper's five findings against its Monte-Carlo error (holds, violated, or "
        "undecided at this sample size). Exit status 1 if a finding is violated.",
    )
    paper.add_argument(
        "--trials", type=_positive_int, default=10_000, metavar="N", help="trials (default 10000)"
    )
    paper.add_argument("--seed", type=int, default=0, help="root random seed (default 0)")
    paper.add_argument(
        "--out", type=Path, default=Path("radar-ego-paper"), help="default ./radar-ego-paper"
    )
    paper.add_argument(
        "--workers", type=_positive_int, default=1, metavar="W", help="processes (default 1)"
    )
    add_backend_arguments(paper)
    paper.add_argument("--no-sweeps", action="store_true", help="skip the Fig. 6/7 sweeps")
    paper.add_argument(
        "--sweep-cycles",
        type=_positive_int,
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


def _add_run_options(
    parser: argparse.ArgumentParser,
    *,
    episodes_help: str,
    workers_help: str,
    out: Path,
    out_help: str,
    figures_help: str,
    backend: bool = False,
) -> None:
    """The options of a command that runs episodes (``evaluate``, ``sweep``)."""
    parser.add_argument(
        "--episodes", type=_positive_int, default=10, metavar="N", help=episodes_help
    )
    parser.add_argument("--workers", type=_positive_int, default=1, metavar="W", help=workers_help)
    if backend:
        add_backend_arguments(parser)
    parser.add_argument("--out", type=Path, default=out, help=out_help)
    parser.add_argument(
        "--max-steps",
        type=_positive_int,
        default=None,
        metavar="N",
        help="cap on policy steps per episode",
    )
    parser.add_argument("--no-figures", action="store_true", help=figures_help)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
