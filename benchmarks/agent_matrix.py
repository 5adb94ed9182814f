"""The 2 x 2 matrix of trained agents: trained on truth / radar x evaluated on truth / radar.

Each model (``radar-ego train --observation truth`` and ``--observation radar``) is
driven by ``radar-ego evaluate``'s machinery on the truth and on the radar with the same
episode seeds (common random numbers across the four cells), on the env, ``config`` and
``ego_motion`` it was trained with (read from its ``training.json``), under the radar given
here (``--radar``, ``--estimator``, ``--faults``: the radar of the *evaluation*). It writes
each model's evaluate outputs to ``OUT/trained-on-<obs>/`` (``metrics.json`` with the
``delta`` block, ``run.json``, ``cycles.csv``) and ``OUT/matrix.json`` / ``OUT/matrix.md``,
and prints the table:

* each cell: the mean over episodes and its 95 % bootstrap CI;
* per row, evaluated radar - truth (paired by seed; the ``delta`` block of metrics.json,
  with its verdict);
* per column, trained on radar - trained on truth (paired by seed, same criteria).

Usage::

    python benchmarks/agent_matrix.py --model truth=runs/lk-truth/model.zip \\
        --model radar=runs/lk-radar/model.zip --episodes 20 --seed 1 \\
        --radar '{"timing": "substep"}' --out runs/lk-matrix
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation import RunSettings, evaluate, write_outputs
from radar_ego_env.evaluation.agents.policy_setup import check_policy_supports, configure_for_policy
from radar_ego_env.evaluation.loop.closed_loop import to_jsonable
from radar_ego_env.evaluation.metrics.stats import judge, paired_delta

METRICS = ("lateral_error_rms", "steering_rms", "episode_return", "offroad_fraction")
MODES = ("truth", "radar")


def _json(text: str) -> dict[str, Any]:
    value = json.loads(text)
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _model(text: str) -> tuple[str, Path]:
    observation, sep, path = text.partition("=")
    if not sep or observation not in MODES:
        raise argparse.ArgumentTypeError(f"expected truth=PATH or radar=PATH, got {text!r}")
    if not Path(path).is_file():
        raise argparse.ArgumentTypeError(f"model file not found: {path}")
    return observation, Path(path)


def _trained_settings(path: Path, args: argparse.Namespace) -> tuple[RunSettings, dict]:
    meta_path = path.with_name("training.json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    ego_motion = (meta.get("env_kwargs") or {}).get("ego_motion")
    settings = RunSettings(
        env_id=args.env or meta.get("env_id", "RadarEgo/lane-keeping-v0"),
        policy=str(path),
        config=meta.get("config"),
        radar=args.radar,
        estimator=args.estimator,
        ego_motion=ego_motion,
        faults=args.faults,
        max_steps=args.max_steps,
    )
    return configure_for_policy(settings), meta


def _episode_values(records: list[Any], metric: str) -> list[float]:
    """One value of ``metric`` per episode record (as metrics.json averages them)."""
    if metric == "episode_return":
        return [float(r.episode_return) for r in records]
    if metric == "collision_rate":
        return [float(r.collided) for r in records]
    return [float(r.control.get(metric, float("nan"))) for r in records]


def _cell(values: list[float]) -> dict[str, Any]:
    """Mean and 95 % bootstrap CI of one cell (the CI of a paired difference against 0)."""
    delta = paired_delta(values, np.zeros(len(values)), rng=0)
    return {"mean": delta.mean, "ci95": list(delta.ci95), "n": delta.n}


def _difference(after: list[float], before: list[float], metric: str) -> dict[str, Any]:
    delta = paired_delta(after, before, rng=0)
    return {**delta.to_dict(), "verdict": judge(metric, delta) if delta.n else "n/a"}


def _cell_text(cell: dict[str, Any], metric: str) -> str:
    digits = 2 if metric == "episode_return" else 3
    lo, hi = cell["ci95"]
    return f"{cell['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _delta_text(delta: dict[str, Any], metric: str) -> str:
    digits = 2 if metric == "episode_return" else 3
    lo, hi = delta["ci95"]
    return f"{delta['mean']:+.{digits}f} [{lo:+.{digits}f}, {hi:+.{digits}f}] {delta['verdict']}"


def matrix_markdown(matrix: dict[str, Any]) -> str:
    """The matrix as Markdown: one block of rows per metric."""
    lines = [
        "| metric | trained on | evaluated on truth | evaluated on radar | radar - truth |",
        "|---|---|---|---|---|",
    ]
    for metric in matrix["metrics"]:
        for trained in matrix["trained_on"]:
            row = matrix["cells"][trained]
            lines.append(
                f"| {metric} | {trained} | {_cell_text(row['truth'][metric], metric)} | "
                f"{_cell_text(row['radar'][metric], metric)} | "
                f"{_delta_text(row['delta'][metric], metric)} |"
            )
        if len(matrix["trained_on"]) == 2:
            col = matrix["trained_radar_minus_truth"]
            lines.append(
                f"| {metric} | radar - truth | {_delta_text(col['truth'][metric], metric)} | "
                f"{_delta_text(col['radar'][metric], metric)} | |"
            )
    return "\n".join(lines)


def build_matrix(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every model on truth and radar (same seeds); the matrix as a dict."""
    out = Path(args.out)
    values: dict[str, dict[str, dict[str, list[float]]]] = {}
    matrix: dict[str, Any] = {
        "metrics": list(args.metrics),
        "trained_on": [],
        "episodes": args.episodes,
        "seed": args.seed,
        "evaluation_radar": {
            "radar": args.radar,
            "estimator": args.estimator,
            "faults": args.faults,
        },
        "models": {},
        "cells": {},
    }
    models = sorted(dict(args.model).items(), key=lambda kv: kv[0] != "truth")
    prepared = {}
    for observation, path in models:  # every model checked before any episode
        settings, meta = _trained_settings(path, args)
        if meta.get("observation", observation) != observation:
            raise SystemExit(
                f"agent_matrix.py: error: {path} was trained on {meta['observation']} "
                f"(its training.json), given as {observation}="
            )
        check_policy_supports(settings)
        prepared[observation] = settings, meta
    for observation, path in models:
        settings, meta = prepared[observation]
        result = evaluate(
            settings,
            episodes=args.episodes,
            seed=args.seed,
            workers=args.workers,
            progress=not args.no_progress,
        )
        write_outputs(result, out / f"trained-on-{observation}", figures=False)
        trained_on = observation
        matrix["trained_on"].append(trained_on)
        matrix["models"][trained_on] = {
            "path": str(path),
            "algo": meta.get("algo"),
            "timesteps_trained": meta.get("timesteps_trained"),
            "seconds": meta.get("seconds"),
            "cpu_seconds": meta.get("cpu_seconds"),
            "trained_radar": (meta.get("env_kwargs") or {}),
        }
        records = {"truth": result.truth, "radar": result.radar}
        values[trained_on] = {
            mode: {m: _episode_values(records[mode], m) for m in args.metrics} for mode in MODES
        }
        row = values[trained_on]
        matrix["cells"][trained_on] = {
            **{mode: {m: _cell(row[mode][m]) for m in args.metrics} for mode in MODES},
            "delta": {m: result.metrics["delta"][m] for m in args.metrics},
        }
    if set(values) == set(MODES):
        matrix["trained_radar_minus_truth"] = {
            mode: {
                m: _difference(values["radar"][mode][m], values["truth"][mode][m], m)
                for m in args.metrics
            }
            for mode in MODES
        }
    return matrix


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--model",
        type=_model,
        action="append",
        required=True,
        metavar="OBS=PATH",
        help="truth=model.zip and/or radar=model.zip",
    )
    parser.add_argument("--env", default=None, help="default: the env in training.json")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--workers", type=int, default=1)
    for name in ("radar", "estimator", "faults"):
        parser.add_argument(f"--{name}", type=_json, default=None, metavar="JSON")
    parser.add_argument("--metrics", type=lambda t: t.split(","), default=list(METRICS))
    parser.add_argument("--out", type=Path, default=Path("runs/agent-matrix"))
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    matrix = build_matrix(args)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "matrix.json").write_text(json.dumps(to_jsonable(matrix), indent=2) + "\n")
    table = matrix_markdown(matrix)
    (args.out / "matrix.md").write_text(table + "\n")
    print(table)
    print(f"wrote {args.out / 'matrix.json'}, {args.out / 'matrix.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
