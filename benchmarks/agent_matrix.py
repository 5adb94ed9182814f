"""The trained-agent matrix: agents trained on truth / radar / blind, each driven in the three
arms, against the built-in pilot on the same episodes.

Each ``--model ARM=PATH`` (``radar-ego train --observation ARM``; repeat an arm for its
training seeds) is driven by ``radar-ego evaluate``'s machinery with ``--arms
truth,radar,blind`` on the same episode seeds (common random numbers across every cell),
on the env and ``ego_motion`` it was trained with (its ``training.json``), the evaluation
``--config`` given here merged over the training one (e.g. without ``offroad_terminal``, so
an agent that leaves the road stays there and is counted), under ``--conditions`` and the
radar given here (``--reuse``: a run whose ``metrics.json`` is already in ``OUT``, from the
same command with fewer models, is read, not driven again). ``--reference pilot`` drives
the built-in pilot on the same env, config, conditions and seeds. It writes each run's
evaluate outputs to ``OUT/<arm>-seed<k>/`` and ``OUT/pilot/`` (``metrics.json`` with the
``delta``, ``value`` and ``verdict`` blocks), ``OUT/matrix.json`` / ``OUT/matrix.md``, and
prints the table:

* one row per trained arm: for each evaluation arm the mean over its training seeds of
  the per-agent episode means, with the smallest and largest agent in brackets;
* the pilot's row: its episode means;
* ``x pilot``: the worst agent of the row divided by the pilot in the same arm, for the
  lower-is-better error metrics; ``within 2x`` when every agent of the row is.

Usage::

    python benchmarks/agent_matrix.py --model truth=runs/ag-truth-s0/model.zip \\
        --model radar=runs/ag-radar-s0/model.zip --model blind=runs/ag-blind-s0/model.zip \\
        --config '{"offroad_terminal": false}' --conditions lane-dropout --episodes 10 \\
        --seed 1 --reference pilot --out runs/agent-matrix
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation import RunSettings, evaluate, write_outputs
from radar_ego_env.evaluation.agents.policy_setup import check_policy_supports, configure_for_policy
from radar_ego_env.evaluation.conditions import parse_conditions
from radar_ego_env.evaluation.loop.closed_loop import to_jsonable

METRICS = (
    "centring_error_rms",
    "lateral_error_rms",
    "offroad_fraction",
    "catastrophic_rate",
    "collision_rate",
    "mean_speed",
    "lateral_jerk_rms",
    "episode_return",
)
RATIO_METRICS = ("centring_error_rms", "lateral_error_rms", "lateral_jerk_rms")
"""Lower-is-better error metrics compared with the pilot as a ratio (rates and fractions,
zero for a good driver, are shown beside it, not divided)."""
ARMS = ("truth", "radar", "blind")


def _json(text: str) -> dict[str, Any]:
    value = json.loads(text)
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"expected a JSON object, got {text!r}")
    return value


def _model(text: str) -> tuple[str, Path]:
    arm, sep, path = text.partition("=")
    if not sep or arm not in ARMS:
        raise argparse.ArgumentTypeError(
            f"expected truth=PATH, radar=PATH or blind=PATH, got {text!r}"
        )
    if not Path(path).is_file():
        raise argparse.ArgumentTypeError(f"model file not found: {path}")
    return arm, Path(path)


def _trained_settings(path: Path, args: argparse.Namespace) -> tuple[RunSettings, dict]:
    meta_path = path.with_name("training.json")
    meta = json.loads(meta_path.read_text()) if meta_path.is_file() else {}
    config = {**(meta.get("config") or {}), **(args.config or {})}
    settings = RunSettings(
        env_id=args.env or meta.get("env_id", "RadarEgo/highway-fast-v0"),
        policy=str(path),
        config=config,
        radar=args.radar,
        estimator=args.estimator,
        ego_motion=(meta.get("env_kwargs") or {}).get("ego_motion"),
        faults=args.faults,
        max_steps=args.max_steps,
        conditions=args.conditions,
    )
    return settings, meta


def _reference_settings(agent: RunSettings, policy: str) -> RunSettings:
    """The built-in ``policy`` on the agents' env, config and conditions."""
    settings = RunSettings(
        env_id=agent.env_id,
        policy=policy,
        config={
            k: v for k, v in (agent.config or {}).items() if k not in ("action", "observation")
        },
        radar=agent.radar,
        estimator=agent.estimator,
        ego_motion={"mode": (agent.ego_motion or {}).get("mode", "velocity")},
        faults=agent.faults,
        max_steps=agent.max_steps,
        conditions=agent.conditions,
    )
    return configure_for_policy(settings)


def _run(settings: RunSettings, args: argparse.Namespace, out: Path) -> dict[str, Any]:
    if args.reuse and (out / "metrics.json").is_file():  # evaluated by an earlier call
        return json.loads((out / "metrics.json").read_text())
    result = evaluate(
        settings,
        episodes=args.episodes,
        seed=args.seed,
        workers=args.workers,
        progress=not args.no_progress,
        arms=ARMS,
    )
    write_outputs(result, out, figures=False)
    return result.metrics


def _number(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return float("nan")


def _row(metrics: list[dict[str, Any]], metric: str, arm: str) -> dict[str, Any]:
    values = [_number(m[arm].get(metric)) for m in metrics]
    return {
        "mean": sum(values) / len(values),
        "min": min(values),
        "max": max(values),
        "per_seed": values,
    }


def _digits(metric: str) -> int:
    return 1 if metric in ("episode_return", "mean_speed") else 3


def matrix_markdown(matrix: dict[str, Any]) -> str:
    """The matrix as Markdown: one block of rows per metric."""
    lines = [
        "| metric | trained on | seeds | driven on truth | driven on radar | driven blind "
        "| worst agent / pilot (truth, radar, blind) |",
        "|---|---|---|---|---|---|---|",
    ]
    reference = matrix.get("reference")
    for metric in matrix["metrics"]:
        d = _digits(metric)
        for trained, row in matrix["rows"].items():
            cells = []
            for arm in ARMS:
                c = row[metric][arm]
                spread = f" [{c['min']:.{d}f}, {c['max']:.{d}f}]" if len(c["per_seed"]) > 1 else ""
                cells.append(f"{c['mean']:.{d}f}{spread}")
            ratio = ""
            if reference is not None and metric in RATIO_METRICS:
                ratios = row["x_pilot"][metric]
                ratio = ", ".join(f"{ratios[arm]:.2f}" for arm in ARMS)
            lines.append(
                f"| {metric} | {trained} | {len(row['models'])} | {' | '.join(cells)} | {ratio} |"
            )
        if reference is not None:
            cells = [f"{_number(reference['metrics'][arm].get(metric)):.{d}f}" for arm in ARMS]
            lines.append(f"| {metric} | pilot (built-in) | - | {' | '.join(cells)} | |")
    return "\n".join(lines)


def build_matrix(args: argparse.Namespace) -> dict[str, Any]:
    """Evaluate every model (and the reference) in the three arms; the matrix as a dict."""
    out = Path(args.out)
    prepared: dict[str, list[tuple[Path, RunSettings, dict]]] = {}
    for arm, path in args.model:  # every model checked before any episode
        settings, meta = _trained_settings(path, args)
        if meta.get("observation", arm) != arm:
            raise SystemExit(
                f"agent_matrix.py: error: {path} was trained on {meta['observation']} "
                f"(its training.json), given as {arm}="
            )
        check_policy_supports(settings)
        prepared.setdefault(arm, []).append((path, settings, meta))
    matrix: dict[str, Any] = {
        "metrics": list(args.metrics),
        "episodes": args.episodes,
        "seed": args.seed,
        "conditions": list(args.conditions),
        "evaluation_config": args.config,
        "evaluation_radar": {
            "radar": args.radar,
            "estimator": args.estimator,
            "faults": args.faults,
        },
        "rows": {},
    }
    first = next(iter(prepared.values()))[0][1]
    reference = None
    if args.reference:
        settings = _reference_settings(first, args.reference)
        metrics = _run(settings, args, out / args.reference)
        reference = {"policy": args.reference, "metrics": metrics}
        matrix["reference"] = reference
    for arm in ARMS:
        if arm not in prepared:
            continue
        runs = []
        for path, settings, meta in prepared[arm]:
            seed = meta.get("seed", len(runs))
            metrics = _run(settings, args, out / f"{arm}-seed{seed}")
            runs.append((path, meta, metrics))
        row: dict[str, Any] = {
            "models": [
                {
                    "path": str(path),
                    "seed": meta.get("seed"),
                    "algo": meta.get("algo"),
                    "timesteps_trained": meta.get("timesteps_trained"),
                    "seconds": meta.get("seconds"),
                    "cpu_seconds": meta.get("cpu_seconds"),
                    "verdict": metrics["verdict"]["verdict"],
                }
                for path, meta, metrics in runs
            ]
        }
        all_metrics = [metrics for _, _, metrics in runs]
        for metric in args.metrics:
            row[metric] = {a: _row(all_metrics, metric, a) for a in ARMS}
        if reference is not None:
            row["x_pilot"] = {
                metric: {
                    a: row[metric][a]["max"] / _number(reference["metrics"][a].get(metric))
                    for a in ARMS
                }
                for metric in RATIO_METRICS
                if metric in args.metrics
            }
            row["within_2x_of_pilot"] = {
                metric: all(r <= 2.0 for r in ratios.values())
                for metric, ratios in row["x_pilot"].items()
            }
        matrix["rows"][arm] = row
    return matrix


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--model",
        type=_model,
        action="append",
        required=True,
        metavar="ARM=PATH",
        help="truth=, radar= or blind= model.zip; repeat an arm for its training seeds",
    )
    parser.add_argument("--env", default=None, help="default: the env in training.json")
    parser.add_argument("--config", type=_json, default=None, metavar="JSON",
                        help="evaluation config merged over the training one")  # fmt: skip
    parser.add_argument("--conditions", type=parse_conditions, default=())
    parser.add_argument("--reference", default="pilot", help="built-in policy to compare with "
                        "(default pilot; '' for none)")  # fmt: skip
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--max-steps", type=int, default=None)
    parser.add_argument("--workers", type=int, default=1)
    for name in ("radar", "estimator", "faults"):
        parser.add_argument(f"--{name}", type=_json, default=None, metavar="JSON")
    parser.add_argument("--metrics", type=lambda t: t.split(","), default=list(METRICS))
    parser.add_argument("--out", type=Path, default=Path("runs/agent-matrix"))
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument(
        "--reuse",
        action="store_true",
        help="read a run's metrics.json already in OUT instead of driving it again",
    )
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
