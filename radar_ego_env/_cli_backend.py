"""``--backend`` / ``--ray-address``: where a command's episodes or trials run.

Shared by the subcommands that run tasks on the evaluation's runner
(:mod:`radar_ego_env.evaluation.runtime.runner`): :func:`add_backend_arguments` adds the options,
:func:`backend_options` checks them (before any work) and returns the keyword arguments
for ``run_tasks`` / ``iter_tasks`` / ``TaskRunner`` (``backend=..., address=...``).
Kept out of ``cli.py`` so that file stays small; ``radar_ego_env.cli`` re-exports both.
"""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_backend_arguments", "backend_options"]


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


def backend_options(args: argparse.Namespace) -> dict[str, Any]:
    """``{"backend": ..., "address": ...}`` from the parsed options.

    Raises:
        ValueError: ``--ray-address`` without ``--backend ray``, or Ray is not installed
            (one line that says ``pip install -e ".[ray]"``).
    """
    from radar_ego_env.evaluation.runtime.runner import check_backend

    if args.ray_address is not None and args.backend != "ray":
        raise ValueError("--ray-address needs --backend ray")
    check_backend(args.backend, args.ray_address)
    return {"backend": args.backend, "address": args.ray_address}
