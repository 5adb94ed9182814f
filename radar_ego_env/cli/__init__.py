"""The ``radar-ego`` command line: one module per command, one run setup for all.

``radar-ego demo`` runs one short episode with the estimator in the loop and writes an
animation and a figure; ``radar-ego evaluate`` compares a policy on the truth and on the
radar estimate; ``radar-ego sweep`` evaluates it over a grid of settings; ``radar-ego
train`` trains a stable-baselines3 agent on the radar estimate or on the truth
(``--observation``); ``radar-ego replay`` runs the estimator over a recording;
``radar-ego paper`` reproduces the paper's simulation study. ``python -m radar_ego_env``
is the same program.

Each command is a module of this package (:mod:`~radar_ego_env.cli.evaluate`,
:mod:`~radar_ego_env.cli.sweep`, :mod:`~radar_ego_env.cli.train`,
:mod:`~radar_ego_env.cli.demo`, :mod:`~radar_ego_env.cli.paper`,
:mod:`~radar_ego_env.cli.replay`) with ``add_parser(commands)`` and ``run(args)``; the
options they share are in :mod:`~radar_ego_env.cli.options`. Every command that runs
episodes prepares its run with
:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run`.

Bad input (an unknown env id, a missing model file, a non-positive count, malformed
JSON, a bad ``--config`` value or env setting, a policy the scenario cannot run, an
``--out`` that is a file, a non-empty directory without ``--overwrite`` or one that holds
a different run) prints one line ``radar-ego: error: ...`` to stderr and exits with
status 2, before any work is done and before ``--out`` is touched. Ctrl-C exits with
status 130 and keeps what finished: ``evaluate``, ``sweep`` and ``paper`` resume when
the same command is run again, ``train --resume`` continues from the saved model. A re-run of
``demo`` (or ``paper``) replaces that command's own earlier files and says so.
Set ``RADAR_EGO_DEBUG=1`` to see the traceback of an unexpected failure instead.
``radar-ego paper`` exits with status 1 when one of the paper's findings is violated
(undecided at the chosen number of trials is not a failure).
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from radar_ego_env.cli import demo, evaluate, paper, replay, sample_recording, sweep, train
from radar_ego_env.cli.evaluate import format_comparison
from radar_ego_env.cli.options import PROG, CLIError, Parser, add_backend_arguments
from radar_ego_env.compilation import announce_compilations

__all__ = ["COMMANDS", "CLIError", "add_backend_arguments", "build_parser", "format_comparison",
           "main"]  # fmt: skip

COMMANDS: dict[str, Any] = {
    "demo": demo,
    "evaluate": evaluate,
    "train": train,
    "replay": replay,
    "sample-recording": sample_recording,
    "paper": paper,
    "sweep": sweep,
}
"""Command name -> its module (``add_parser(commands)``, ``run(args) -> int``)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``radar-ego`` argument parser (every command and its options)."""
    parser = Parser(
        prog=PROG,
        description="Doppler-radar ego-motion estimation in the loop of highway-env.",
    )
    from radar_ego_env import __version__

    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    commands.required = True
    for module in COMMANDS.values():
        module.add_parser(commands)
    return parser


def _dispatch(argv: list[str]) -> int:
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], int] = COMMANDS[args.command].run
    return run(args)


def _one_line_warning(default: Any) -> Any:
    """``warnings.showwarning`` that prints the package's own warnings as one line."""
    package = str(Path(__file__).resolve().parent.parent)

    def show(message: Any, category: Any, filename: str, lineno: int, *rest: Any) -> None:
        if str(Path(filename).resolve()).startswith(package):
            print(f"{PROG}: warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, *rest)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``radar-ego`` command line and return the exit status.

    Args:
        argv: arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        0 on success, 2 on bad input (one line on stderr), 1 on an unexpected failure
        or when ``paper`` finds one of the paper's findings violated, 130 on Ctrl-C.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    announce_compilations(sys.stderr)  # "compiling the ... kernels" on a terminal's stderr
    debug = os.environ.get("RADAR_EGO_DEBUG", "") not in ("", "0")
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _one_line_warning(warnings.showwarning)
            return _dispatch(arguments)
    except SystemExit as exit_:  # --help / --version
        code = exit_.code
        return code if isinstance(code, int) else (0 if code is None else 1)
    except CLIError as err:
        print(err, file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as err:
        if debug:
            raise
        print(f"{PROG}: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:
        if debug:
            raise
        print(
            f"{PROG}: error: {type(err).__name__}: {err} (RADAR_EGO_DEBUG=1 shows the traceback)",
            file=sys.stderr,
        )
        return 1
