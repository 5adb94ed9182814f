"""Degradation sweeps: one closed-loop evaluation per setting value, common random numbers.

``radar-ego sweep --vary radar.sigma_velocity=0.1,0.5,2`` evaluates the policy at every
point of the grid (the cartesian product of every ``--vary``) and writes ``sweep.json``,
``sweep.csv`` and ``sweep.png`` into ``--out``.

* **Keys** are dotted settings: ``radar.<key>``, ``faults.<key>``, ``estimator.<key>``,
  ``ego_motion.<key>`` (the keys of :class:`~radar_ego_env.radar.RadarConfig`,
  :class:`~radar_ego_env.radar.faults.FaultSettings`, ...; nested settings such as
  ``radar.side_slip.<key>`` too) and ``config.<key>`` (the base env's
  ``default_config()``). Values are JSON scalars (``0.1``, ``true``, ``null``), else
  strings (``lsq``); lists are written in brackets (``faults.dropout_sensors=[],[0]``).
* **Arms**: ``truth`` and ``radar`` (default), optionally ``blind`` (``--arms
  truth,radar,blind``: the policy on its own model, as ``evaluate`` drives it,
  :mod:`~radar_ego_env.evaluation.agents.blind`).
* **Common random numbers**: every point runs the same episode seeds. The truth and blind
  runs do not depend on the radar, faults, estimator or ego-motion settings, so they run
  once per distinct truth setting (once per sweep unless a ``config.*`` key is varied) and
  are shared by the points.
* **Metrics** are generic: every numeric per-episode value of
  :func:`~radar_ego_env.evaluation.loop.closed_loop.run_metrics` (both runs) and
  :func:`~radar_ego_env.evaluation.loop.closed_loop.radar_metrics` (radar run) applied to one
  episode, so metrics added there appear in the sweep. Metrics both runs have get a paired
  ``delta`` radar - truth (judged as ``evaluate`` judges it,
  :func:`~radar_ego_env.evaluation.loop.arms.paired_entry`: paired t or exact binomial
  95 % interval, margin, materiality, verdict); with the blind arm also ``value`` (blind
  - radar, what the radar buys) and ``truth_value`` (blind - truth) as ``evaluate``'s;
  every metric gets the t interval of its per-episode mean; every point gets the overall
  ``verdict`` of :func:`~radar_ego_env.evaluation.metrics.verdict.overall_verdict`
  (``equivalent``, ``degraded``, ``worse_than_blind``, ``inconclusive``).
* **Work is never lost**: each finished point is written to ``points/<hash>.json`` and
  ``sweep.json`` is rewritten atomically; a re-run with the same ``--out`` skips the
  points whose settings and seeds match; Ctrl-C leaves ``sweep.json`` with
  ``"status": "partial"`` (:class:`~radar_ego_env.evaluation.runtime.interruption.
  RunInterrupted`). A sweep into an ``--out`` that holds another sweep is refused
  (:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run`).

Example:
    >>> from radar_ego_env.evaluation.loop.rollout import RunSettings
    >>> base = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config={"duration": 2})
    >>> points = sweep_points(base, [parse_vary("radar.sigma_velocity=0.1,1")])
    >>> [p.settings.radar for p in points]
    [{'sigma_velocity': 0.1}, {'sigma_velocity': 1}]
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.closed_loop import radar_metrics, run_metrics, to_jsonable
from radar_ego_env.evaluation.loop.rollout import (
    EpisodeRecord,
    RunSettings,
    episode_seeds,
    run_episode,
)
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.outdir import SWEEP_OUTPUTS
from radar_ego_env.evaluation.runtime.runner import TaskRunner
from radar_ego_env.evaluation.sweep.grid import (
    SECTIONS,
    SweepPoint,
    Vary,
    parse_vary,
    sweep_points,
    validate_key,
    validate_points,
)
from radar_ego_env.evaluation.sweep.outputs import format_summary, plot_sweep, write_csv

__all__ = [
    "FORMAT",
    "SECTIONS",
    "SWEEP_OUTPUTS",
    "SweepPlan",
    "SweepPoint",
    "Vary",
    "episode_metrics",
    "format_summary",
    "parse_vary",
    "plan_sweep",
    "run_sweep",
    "sweep_points",
    "validate_key",
    "validate_points",
    "write_sweep",
]

FORMAT = "radar-ego-sweep/1"
"""``"format"`` of ``sweep.json`` and of the point files."""

EXCLUDED_METRICS = frozenset({"episodes", "cycles", "nees_dof", "seconds_per_cycle"})
"""Per-episode values that are not compared: counts of the summary itself and wall-clock
time (which differs between runs, so a resumed sweep equals an uninterrupted one)."""

_TRUTH_FIELDS = ("env_id", "policy", "config", "max_steps", "conditions", "target_speed")
"""The RunSettings fields the truth and blind runs depend on."""

SHARED_ARMS = ("truth", "blind")
"""The arms whose runs one truth group shares (they do not see the radar)."""


# --------------------------------------------------------------------------------------
# Metrics of one point


def episode_metrics(record: EpisodeRecord) -> dict[str, float]:
    """Every numeric metric of one episode (the evaluation's summaries of one record)."""
    summary = dict(run_metrics([record]))
    if record.mode == "radar":
        summary.update(radar_metrics([record]))
    return {
        key: float(value)
        for key, value in summary.items()
        if key not in EXCLUDED_METRICS
        and isinstance(value, numbers.Real)
        and not isinstance(value, bool | np.bool_)
    }


def _mean_ci(values: Sequence[float]) -> dict[str, Any]:
    from radar_ego_env.evaluation.metrics.verdict import paired_t_interval

    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    lo, hi = paired_t_interval(arr)  # the t interval of the mean of ``values``
    mean = float(np.mean(arr)) if arr.size else math.nan
    return {"mean": mean, "ci95": [lo, hi], "n": int(arr.size)}


def _column(episodes: Sequence[Mapping[str, float]], name: str) -> list[float]:
    values = [e.get(name) for e in episodes]  # None: NaN stored as JSON null
    return [math.nan if v is None else float(v) for v in values]


def _names(episodes: Sequence[Mapping[str, float]]) -> list[str]:
    seen: dict[str, None] = {}
    for e in episodes:
        seen.update(dict.fromkeys(e))
    return list(seen)


def point_statistics(
    truth: Sequence[Mapping[str, float]],
    radar: Sequence[Mapping[str, float]],
    blind: Sequence[Mapping[str, float]] | None = None,
) -> dict[str, Any]:
    """``{"delta": {metric: paired entry}, "ci95": {arm: {metric: mean CI}}, "verdict"}``,
    with ``blind`` also ``"value"`` and ``"truth_value"``.

    The entries are judged as ``evaluate``'s (:func:`~radar_ego_env.evaluation.loop.
    arms.paired_entry`, :func:`~radar_ego_env.evaluation.loop.arms.value_entry`: the
    interval shown is the one the verdict uses); metrics without criteria get the paired t
    interval only, as every mean CI does. ``"verdict"`` is the point's overall verdict
    (:func:`~radar_ego_env.evaluation.metrics.verdict.overall_verdict`)."""
    from radar_ego_env.evaluation.loop.arms import (
        DELTA_METRICS,
        add_recovered,
        paired_entry,
        truth_value_entry,
        value_entry,
    )
    from radar_ego_env.evaluation.metrics.verdict import overall_verdict

    truth_names, radar_names = _names(truth), _names(radar)
    labels = ("degraded", "improved")
    paired = [name for name in truth_names if name in radar_names]
    paired = [m for m in DELTA_METRICS if m in paired] + [
        m for m in paired if m not in DELTA_METRICS
    ]
    delta = {  # evaluate's metrics first, in its order: the same verdict, worded alike
        name: paired_entry(name, _column(radar, name), _column(truth, name), labels)
        for name in paired
    }
    out: dict[str, Any] = {
        "delta": delta,
        "ci95": {
            "truth": {n: _mean_ci(_column(truth, n)) for n in truth_names},
            "radar": {n: _mean_ci(_column(radar, n)) for n in radar_names},
        },
    }
    value = None
    if blind is not None:
        blind_names = _names(blind)
        shared = [n for n in delta if n in blind_names]
        value = {n: value_entry(n, _column(radar, n), _column(blind, n)) for n in shared}
        truth_value = {
            n: truth_value_entry(n, _column(truth, n), _column(blind, n)) for n in shared
        }
        add_recovered(value, truth_value)
        out.update(value=value, truth_value=truth_value)
        out["ci95"]["blind"] = {n: _mean_ci(_column(blind, n)) for n in blind_names}
    out["verdict"] = overall_verdict(delta, value)
    return out


# --------------------------------------------------------------------------------------
# Plan: what is finished, what runs


def _key(value: Any) -> str:
    return json.dumps(to_jsonable(value), sort_keys=True)


def _truth_key(settings: RunSettings) -> str:
    return _key({name: getattr(settings, name) for name in _TRUTH_FIELDS})


def point_file(out: Path, point: SweepPoint, seeds: Sequence[int]) -> Path:
    """``out/points/p<hash>.json``: the hash of the point's settings and seeds."""
    digest = hashlib.sha256(_key([point.settings_dict(), list(seeds)]).encode()).hexdigest()
    return out / "points" / f"p{digest[:12]}.json"


def _load_point(
    path: Path, point: SweepPoint, seeds: Sequence[int], arms: Sequence[str]
) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    same = (
        isinstance(data, dict)
        and data.get("format") == FORMAT
        and data.get("settings") == point.settings_dict()
        and data.get("seeds") == list(seeds)
        and data.get("arms", ["truth", "radar"]) == list(arms)
    )
    return data if same else None


@dataclass
class SweepPlan:
    """The grid, the seeds, the points already on disk and the episodes still to run.

    Attributes:
        points: every point of the grid.
        varies: the ``--vary`` keys and values.
        seeds: the episode seeds (the same at every point).
        out: the output directory.
        finished: point index -> its stored point record (a resumed sweep).
        tasks: ``(settings, seed, mode, group, episode)`` runs to do; ``group`` is the
            truth group (truth and blind runs) or the point index (radar runs),
            ``episode`` the position of ``seed`` in ``seeds``.
        truth_groups: point index -> truth group (points sharing a group share the truth
            and blind runs).
        arms: the arms driven, ordered truth, radar(, blind).
    """

    points: list[SweepPoint]
    varies: list[Vary]
    seeds: list[int]
    out: Path
    finished: dict[int, dict[str, Any]] = field(default_factory=dict)
    tasks: list[tuple[RunSettings, int, str, int, int]] = field(default_factory=list)
    truth_groups: dict[int, int] = field(default_factory=dict)
    arms: tuple[str, ...] = ("truth", "radar")

    @property
    def shared_arms(self) -> tuple[str, ...]:
        """The arms whose runs a truth group shares: truth, and blind if driven."""
        return tuple(a for a in SHARED_ARMS if a in self.arms)

    @property
    def truth_shared(self) -> bool:
        """Whether one truth run serves every point (no ``config.*`` key varied)."""
        return len(set(self.truth_groups.values())) <= 1

    def summary(self) -> str:
        """One line: points, episodes, what is resumed."""
        what = " and ".join(self.shared_arms)
        runs = (
            f"one {what} run shared by every point"
            if self.truth_shared
            else (f"{len(set(self.truth_groups.values()))} {what} runs (config varies)")
        )
        line = (
            f"sweep: {len(self.points)} points x {len(self.seeds)} episodes "
            f"({', '.join(self.arms)}), same seeds at every point, {runs}; "
            f"{len(self.tasks)} episode runs to do"
        )
        if self.finished:
            line += (
                f"; resuming: {len(self.finished)} of {len(self.points)} points already in "
                f"{self.out} (settings and seeds match), skipped"
            )
        return line


def plan_sweep(
    points: Sequence[SweepPoint],
    varies: Sequence[Vary],
    episodes: int,
    seed: int,
    out: Path,
    arms: Sequence[str] = ("truth", "radar"),
) -> SweepPlan:
    """Plan a sweep: the seeds, the finished points found in ``out``, the tasks to run.

    ``arms``: ``("truth", "radar")`` or with ``"blind"``, checked
    (:func:`~radar_ego_env.evaluation.loop.arms.check_arms`) against the points' policy.

    Raises:
        ValueError: bad arms (one line).
    """
    from radar_ego_env.evaluation.loop.arms import check_arms

    arms = check_arms(arms, points[0].settings.policy) if points else tuple(arms)
    seeds = episode_seeds(seed, episodes)
    plan = SweepPlan(list(points), list(varies), seeds, Path(out), arms=tuple(arms))
    groups: dict[str, int] = {}
    for point in points:
        plan.truth_groups[point.index] = groups.setdefault(_truth_key(point.settings), len(groups))
        stored = _load_point(point_file(plan.out, point, seeds), point, seeds, plan.arms)
        if stored is not None:
            plan.finished[point.index] = stored
    for group in sorted(set(plan.truth_groups.values())):
        members = [p for p in points if plan.truth_groups[p.index] == group]
        todo = [p for p in members if p.index not in plan.finished]
        if not todo:
            continue
        if not any(p.index in plan.finished for p in members):  # else reuse the stored runs
            for mode in plan.shared_arms:
                plan.tasks += [
                    (members[0].settings, s, mode, group, i) for i, s in enumerate(seeds)
                ]
        for p in todo:
            plan.tasks += [(p.settings, s, "radar", p.index, i) for i, s in enumerate(seeds)]
    return plan


# --------------------------------------------------------------------------------------
# Run


def _episode_task(task: tuple[RunSettings, int, str, int, int]) -> tuple[dict[str, float], Any]:
    settings, seed, mode, _, _ = task
    record = run_episode(settings, seed, mode)
    return episode_metrics(record), record


def _write_json(path: Path, data: Any) -> None:
    """Write atomically: a temporary file in the same directory, then ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")
    os.replace(tmp, path)


def _header(plan: SweepPlan, backend: str) -> dict[str, Any]:
    base = plan.points[0].settings
    return {
        "format": FORMAT,
        "env_id": base.env_id,
        "policy": base.policy,
        "episodes": len(plan.seeds),
        "seeds": plan.seeds,
        "vary": {v.key: list(v.values) for v in plan.varies},
        "arms": list(plan.arms),
        "truth_shared": plan.truth_shared,
        "backend": backend,
        "points_total": len(plan.points),
    }


def write_sweep(
    plan: SweepPlan, done: Mapping[int, dict[str, Any]], status: str, backend: str = "process"
) -> dict[str, Path]:
    """Rewrite ``sweep.json`` (atomically) and ``sweep.csv`` from the finished points."""
    points = [_public(done[i]) for i in sorted(done)]
    data = {
        **_header(plan, backend),
        "status": status,
        "partial": status != "complete",
        "points_done": len(points),
        "points": points,
    }
    paths = {"json": plan.out / "sweep.json", "csv": plan.out / "sweep.csv"}
    _write_json(paths["json"], data)
    write_csv(points, [v.key for v in plan.varies], paths["csv"])
    return paths


def _public(stored: Mapping[str, Any]) -> dict[str, Any]:
    """A point of ``sweep.json``: the stored record without the per-episode values."""
    return {k: v for k, v in stored.items() if k not in ("format", "episode_metrics", "seeds")}


def run_sweep(
    plan: SweepPlan,
    workers: int = 1,
    progress: bool = True,
    backend: str = "process",
    figure: bool = True,
    address: str | None = None,
) -> dict[str, Any]:
    """Run the plan's episodes on one :class:`TaskRunner`, writing each point as it finishes.

    Args:
        plan: from :func:`plan_sweep` (validate the points first: :func:`validate_points`).
        workers: processes for the whole sweep (one pool).
        progress: a tqdm bar over the episode runs of every point.
        backend: the runner backend (``"process"`` or ``"ray"``; see ``runner.BACKENDS``).
        figure: write ``sweep.png`` at the end.
        address: the Ray cluster (``backend="ray"``; None: ``$RAY_ADDRESS`` or local).

    Returns:
        The content of ``sweep.json`` (``"status": "complete"``).

    Raises:
        RunInterrupted: on Ctrl-C, after writing ``sweep.json`` with ``"partial": true``
            (its ``paths``; ``done`` / ``total`` points).
    """
    done: dict[int, dict[str, Any]] = dict(plan.finished)
    shared = plan.shared_arms
    # per shared arm (truth, blind) and truth group: episode index -> metrics / record
    shared_eps: dict[str, dict[int, dict[int, dict[str, float]]]] = {a: {} for a in shared}
    shared_records: dict[str, dict[int, dict[int, EpisodeRecord]]] = {a: {} for a in shared}
    radar_eps: dict[int, dict[int, dict[str, float]]] = {}
    radar_records: dict[int, dict[int, EpisodeRecord]] = {}
    # truth group -> {arm: (summary, per-episode metrics)} once every episode is in
    stored_shared: dict[int, dict[str, tuple[dict[str, Any], list[dict[str, float]]]]] = {}
    for index, stored in plan.finished.items():
        stored_shared[plan.truth_groups[index]] = {
            arm: (stored[arm], stored["episode_metrics"][arm]) for arm in shared
        }
    n = len(plan.seeds)

    def shared_of(group: int) -> dict[str, tuple[dict[str, Any], list[dict[str, float]]]] | None:
        if group in stored_shared:
            return stored_shared[group]
        if any(len(shared_eps[arm].get(group, {})) < n for arm in shared):
            return None
        runs = {}
        for arm in shared:
            records = [shared_records[arm][group][i] for i in range(n)]
            runs[arm] = (run_metrics(records), [shared_eps[arm][group][i] for i in range(n)])
            shared_records[arm].pop(group)
        stored_shared[group] = runs
        return runs

    def finish(index: int) -> None:
        point = plan.points[index]
        runs = shared_of(plan.truth_groups[index])
        if index in done or runs is None or len(radar_eps.get(index, {})) < n:
            return
        by_seed = radar_records.pop(index)
        records = [by_seed[i] for i in range(n)]
        radar = [radar_eps[index][i] for i in range(n)]
        blind = runs["blind"][1] if "blind" in runs else None
        stored = {
            "format": FORMAT,
            "index": index,
            "values": point.values,
            "settings": point.settings_dict(),
            "seeds": plan.seeds,
            "arms": list(plan.arms),
            "truth": runs["truth"][0],
            "radar": {**run_metrics(records), **radar_metrics(records)},
            **({"blind": runs["blind"][0]} if "blind" in runs else {}),
            **point_statistics(runs["truth"][1], radar, blind),
            "episode_metrics": {
                "truth": runs["truth"][1],
                "radar": radar,
                **({"blind": blind} if blind is not None else {}),
            },
        }
        stored = to_jsonable(stored)
        _write_json(point_file(plan.out, point, plan.seeds), stored)
        done[index] = stored
        write_sweep(plan, done, "running", backend)

    tasks = plan.tasks
    try:
        if tasks:
            with TaskRunner(max(1, min(workers, len(tasks))), backend, address=address) as runner:
                for task_index, (metrics, record) in runner.iter(
                    _episode_task,
                    tasks,
                    desc=f"sweep ({len(plan.points)} points)",
                    progress=progress,
                    unit="episode",
                ):
                    _, _, mode, group, i = tasks[task_index]
                    if mode in shared:
                        shared_eps[mode].setdefault(group, {})[i] = metrics
                        shared_records[mode].setdefault(group, {})[i] = record
                        for p in plan.points:
                            if plan.truth_groups[p.index] == group:
                                finish(p.index)
                    else:
                        radar_eps.setdefault(group, {})[i] = metrics
                        radar_records.setdefault(group, {})[i] = record
                        finish(group)
    except KeyboardInterrupt:
        paths = write_sweep(plan, done, "partial", backend)
        if figure and done:
            _figure(plan, done)
        raise RunInterrupted(len(done), len(plan.points), "points", paths=paths) from None
    except BaseException:
        write_sweep(plan, done, "partial", backend)
        raise
    write_sweep(plan, done, "complete", backend)
    if figure:
        _figure(plan, done)
    return json.loads((plan.out / "sweep.json").read_text())


def _figure(plan: SweepPlan, done: Mapping[int, dict[str, Any]]) -> Path:
    return plot_sweep(
        [_public(done[i]) for i in sorted(done)],
        [v.key for v in plan.varies],
        plan.out / "sweep.png",
        truth_shared=plan.truth_shared,
    )
