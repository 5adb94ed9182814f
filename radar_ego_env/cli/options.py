"""What the ``radar-ego`` commands share: the parser, value types, common options, the run.

Errors of the parser are one line (no usage block) and raise :class:`CLIError`, which
:func:`radar_ego_env.cli.main` prints to stderr with exit status 2. Options are matched
exactly (``allow_abbrev=False``: ``--episode 1`` is an error, not ``--episodes``), and a
mistyped command gets a "did you mean" (:mod:`difflib`).

:func:`run_request` turns a command's parsed options into the
:class:`~radar_ego_env.evaluation.runtime.setup.RunRequest` that
:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run` checks.
"""

from __future__ import annotations

import argparse
import difflib
import json
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "DEFAULT_ENV",
    "PROG",
    "CLIError",
    "add_backend_arguments",
    "add_env_options",
    "add_overwrite",
    "add_run_options",
    "config_of",
    "env_kwargs_of",
    "episode_indices",
    "json_dict",
    "positive_float",
    "positive_int",
    "run_request",
]

PROG = "radar-ego"
DEFAULT_ENV = "RadarEgo/highway-fast-v0"


class CLIError(Exception):
    """Bad command-line input; reported as one line and exit status 2."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage block) and raise CLIError;
    no prefix matching of options; "did you mean" for a mistyped command."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        raise CLIError(f"{self.prog}: error: {message}")

    def _check_value(self, action: argparse.Action, value: Any) -> None:
        choices = action.choices
        if action.dest == "command" and choices and value not in choices:  # the subcommand
            close = difflib.get_close_matches(str(value), list(choices), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            valid = ", ".join(map(repr, choices))
            raise argparse.ArgumentError(
                action, f"invalid choice: {value!r} (choose from {valid}){hint}"
            )
        super()._check_value(action, value)


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {value}")
    return value


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive number, got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number, got {value}")
    return value


def json_dict(text: str) -> dict[str, Any]:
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


def episode_indices(text: str) -> list[int]:
    try:
        values = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated episode indices, got {text!r}"
        ) from None
    if not values or min(values) < 0:
        raise argparse.ArgumentTypeError(f"expected indices >= 0, got {text!r}")
    return values


def _arms(text: str) -> tuple[str, ...]:
    from radar_ego_env.evaluation.loop.rollout import ARMS

    names = tuple(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    unknown = [n for n in names if n not in ARMS]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown arm {unknown[0]!r}; arms: {', '.join(ARMS)}")
    if "truth" not in names or "radar" not in names:
        raise argparse.ArgumentTypeError(f"the arms must include truth and radar, got {text!r}")
    return names


def _conditions(text: str) -> tuple[str, ...]:
    from radar_ego_env.evaluation.conditions import parse_conditions

    try:
        return parse_conditions(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def add_conditions_option(parser: argparse.ArgumentParser) -> None:
    """``--conditions`` (evaluate, sweep, train)."""
    parser.add_argument(
        "--conditions",
        type=_conditions,
        default=(),
        metavar="C,D",
        help="driving conditions in every arm: lane-dropout, low-friction, curves "
        "(combinable; docs/controllers.md)",
    )


def add_verdict_options(parser: argparse.ArgumentParser) -> None:
    """``--arms``, ``--conditions`` and ``--target-speed`` (evaluate, sweep)."""
    parser.add_argument(
        "--arms",
        type=_arms,
        default=("truth", "radar"),
        metavar="A,B",
        help="arms driven under the same seeds (default truth,radar); add blind: the "
        "same controller on its own model, no ego-motion feedback (pilot, lane-keeping)",
    )
    add_conditions_option(parser)
    parser.add_argument(
        "--target-speed",
        type=positive_float,
        default=None,
        metavar="M/S",
        help="speed the pilot or the meta-action controller holds (default 20 m/s for the "
        "pilot, 25 for the controller; about 10 on racetrack-v1, whose curves the pilot "
        "cannot take at 20)",
    )


def add_overwrite(parser: argparse.ArgumentParser, help: str | None = None) -> None:
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help=help or "replace a previous run's outputs in a non-empty --out (default: refuse)",
    )


def add_backend_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--backend {process,ray}`` (default process) and ``--ray-address ADDRESS``."""
    parser.add_argument(
        "--backend",
        choices=("process", "ray"),
        default="process",
        help="where the work runs: local processes (default) or Ray (the ray extra); "
        "results are the same",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        metavar="ADDRESS",
        help="Ray cluster to use with --backend ray (e.g. auto, ray://head:10001; default "
        "$RAY_ADDRESS, else a local instance with --workers CPUs)",
    )


def add_env_options(parser: argparse.ArgumentParser, with_radar: bool = True) -> None:
    """``--env``, ``--seed``, ``--config``, ``--duration`` and the RadarEgo settings."""
    parser.add_argument(
        "--env",
        default=DEFAULT_ENV,
        metavar="ID",
        help=f"RadarEgo env id or highway-env base id (default {DEFAULT_ENV})",
    )
    parser.add_argument("--seed", type=int, default=0, help="master seed (default 0)")
    parser.add_argument(
        "--config",
        type=json_dict,
        default=None,
        metavar="JSON",
        help="highway-env config, inline JSON or a .json file (e.g. '{\"duration\": 10}')",
    )
    parser.add_argument(
        "--duration",
        type=positive_float,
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
                type=json_dict,
                default=None,
                metavar="JSON",
                help=f"{what}, inline JSON or a .json file",
            )


def add_run_options(
    parser: argparse.ArgumentParser,
    *,
    episodes_help: str,
    workers_help: str,
    out: Path,
    out_help: str,
    figures_help: str,
) -> None:
    """The options of a command that runs episodes (``evaluate``, ``sweep``)."""
    parser.add_argument(
        "--episodes", type=positive_int, default=10, metavar="N", help=episodes_help
    )
    parser.add_argument("--workers", type=positive_int, default=1, metavar="W", help=workers_help)
    add_backend_arguments(parser)
    parser.add_argument("--out", type=Path, default=out, help=out_help)
    parser.add_argument(
        "--max-steps",
        type=positive_int,
        default=None,
        metavar="N",
        help="cap on policy steps per episode",
    )
    parser.add_argument("--no-figures", action="store_true", help=figures_help)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def config_of(args: argparse.Namespace) -> dict[str, Any] | None:
    """``--config`` with ``--duration`` applied."""
    config = dict(args.config) if args.config is not None else None
    if args.duration is not None:
        config = {**(config or {}), "duration": args.duration}
    return config


def env_kwargs_of(args: argparse.Namespace) -> dict[str, Any]:
    """The RadarEgo settings given (``--radar``, ``--estimator``, ``--ego-motion``, ...)."""
    names = ("radar", "estimator", "ego_motion", "faults")
    return {name: getattr(args, name) for name in names if getattr(args, name) is not None}


def run_request(command: str, args: argparse.Namespace, **options: Any) -> Any:
    """The :class:`~radar_ego_env.evaluation.runtime.setup.RunRequest` of a command."""
    from radar_ego_env.evaluation.runtime.setup import RunRequest

    common: dict[str, Any] = {"config": config_of(args), **env_kwargs_of(args)}
    for name in ("policy", "max_steps", "workers", "backend", "overwrite", "target_speed"):
        if hasattr(args, name):
            common[name] = getattr(args, name)
    if getattr(args, "ray_address", None) is not None:
        common["address"] = args.ray_address
    return RunRequest(command, args.env, out=args.out, **{**common, **options})
