"""Estimator-in-the-loop evaluation: a policy on the truth, on the radar, and blind.

Each episode runs in every arm with the same seed: the policy observing the simulator's
truth (the base highway-env id), observing the radar estimate (``RadarEgo/<id>``) and,
with ``arms=("truth", "radar", "blind")``, blind (the truth env, the policy on its own
model: :mod:`~radar_ego_env.evaluation.agents.blind`). ``settings.conditions`` applies
driving conditions to every arm (:mod:`~radar_ego_env.evaluation.conditions`).
:func:`evaluate` returns the summary that ``radar-ego evaluate`` writes to
``metrics.json``::

    {"truth": {"episode_return", "collision_rate", "mean_speed", "lateral_error_rms",
               "centring_error_rms", ..., "catastrophic_episodes",
               "catastrophic_rate_ci95", ...},
     "radar": {... the same, plus "yaw_rate_rmse" (rad/s), "vx_rmse", "vy_rmse" (m/s),
               "nees", "stationary_precision", "stationary_recall", "drift_percent",
               "drift_pose" (which pose the drift is of), ...},
     "blind": {... as truth (with the blind arm)},
     "delta": {metric: {"mean", "ci95", "margin", "materiality", "unit", "verdict",
                        "method", "n", "p_worse", "episodes_needed", ...}},
     "value": {metric: {... blind - radar, verdict radar_better / radar_worse / ...}},
     "truth_value": {metric: {... blind - truth}},
     "verdict": {"verdict", "because", "episodes_needed", "rule", "holm_p_worse"},
     "episodes": [{"episode", "seed", "truth": {...}, "radar": {...}, "catastrophic"}]}

The control metrics (:mod:`~radar_ego_env.evaluation.metrics.control`) are means over
episodes of per-episode values computed from ``info["control"]``. The paired blocks
(:mod:`~radar_ego_env.evaluation.loop.arms`) are judged by
:mod:`~radar_ego_env.evaluation.metrics.verdict`: one 95 % interval per entry (paired t,
exact binomial for rare events), read against the metric's margin and materiality
(:data:`~radar_ego_env.evaluation.metrics.verdict.CRITERIA`), and one overall verdict
(``equivalent``, ``degraded``, ``worse_than_blind``, ``inconclusive``; Holm-corrected).
:func:`write_outputs` adds the per-cycle CSV and the figures.

Example:
    >>> from radar_ego_env.evaluation import RunSettings, evaluate
    >>> settings = RunSettings("RadarEgo/highway-fast-v0", policy="idle",
    ...                        config={"duration": 2, "vehicles_count": 5})
    >>> result = evaluate(settings, episodes=1, seed=0, progress=False)
    >>> sorted(result.metrics)
    ['delta', 'episodes', 'radar', 'truth', 'verdict']
"""

from __future__ import annotations

import csv
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.arms import (
    DELTA_METRICS,
    add_recovered,
    check_arms,
    delta_metrics,
    episode_outcomes,
    episode_values,
    truth_value_metrics,
    value_metrics,
)
from radar_ego_env.evaluation.loop.rollout import (
    EpisodeRecord,
    RunSettings,
    episode_seeds,
    is_multi_agent_run,
    run_episode,
)
from radar_ego_env.evaluation.metrics.control import CONTROL_METRICS
from radar_ego_env.evaluation.metrics.estimation import (
    STATE_NAMES,
    LabelConfusion,
    drift_percent,
    estimated_dims,
    nees,
    pose_drift_percent,
    precision_recall,
    rmse,
)
from radar_ego_env.evaluation.metrics.verdict import (
    exact_rate_interval,
    overall_verdict,
)
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore, run_resumable
from radar_ego_env.kinematics import hold_last_valid

__all__ = [
    "DELTA_METRICS",
    "EvaluationResult",
    "check_arms",
    "delta_metrics",
    "episode_outcomes",
    "evaluate",
    "radar_metrics",
    "run_metrics",
    "summarise_runs",
    "to_jsonable",
    "truth_value_metrics",
    "value_metrics",
    "write_cycles_csv",
    "write_outputs",
]


@dataclass
class EvaluationResult:
    """Records and summary of an evaluation.

    Attributes:
        settings: what was run.
        seeds: per-episode seeds (derived from the master seed).
        truth: one :class:`EpisodeRecord` per episode, policy on the truth.
        radar: one per episode, policy on the radar estimate (with per-cycle data).
        blind: one per episode, the policy on its own model (empty without that arm).
        arms: the arms driven.
        metrics: ``{"truth": {...}, "radar": {...}, "delta": {...}}`` (module docstring).
        requested: episodes asked for; more than ``len(seeds)`` when the run was
            interrupted (then only the episodes whose truth and radar runs both finished
            are summarised).
        resumed: runs loaded from a previous, interrupted run's progress store.
    """

    settings: RunSettings
    seeds: list[int]
    truth: list[EpisodeRecord]
    radar: list[EpisodeRecord]
    metrics: dict[str, dict[str, Any]]
    requested: int = 0
    resumed: int = 0
    blind: list[EpisodeRecord] = field(default_factory=list)
    arms: tuple[str, ...] = ("truth", "radar")

    @property
    def partial(self) -> bool:
        """Whether the run was interrupted before every episode finished."""
        return len(self.seeds) < self.requested


def _task(args: tuple[RunSettings, int, str]) -> EpisodeRecord:
    settings, seed, mode = args
    return run_episode(settings, seed, mode)


def _finite_mean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(np.mean(arr)) if arr.size else float("nan")


def run_metrics(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """Driving metrics over episodes: mean return, collision rate, mean speed (m/s), the
    means of the control metrics (:data:`~radar_ego_env.evaluation.metrics.control.
    CONTROL_METRICS`; NaN episodes left out), and the catastrophic episodes (a collision or
    off the road for more than :data:`CATASTROPHIC_OFFROAD` s) counted, with the exact
    (Clopper-Pearson) 95 % interval of their rate (``collision_*``, ``offroad_*`` and
    ``catastrophic_*``: ``_episodes``, ``_rate``, ``_rate_ci95``)."""
    out: dict[str, Any] = {
        "episodes": len(records),
        "episode_return": _finite_mean([r.episode_return for r in records]),
        "collision_rate": _finite_mean([float(r.collided) for r in records]),
        "mean_speed": _finite_mean([r.mean_speed for r in records]),
        "mean_steps": _finite_mean([float(r.steps) for r in records]),
    }
    for metric in CONTROL_METRICS:
        out[metric] = _finite_mean(episode_values(records, metric))
    n = len(records)
    for name in ("collision", "offroad", "catastrophic"):
        events = int(sum(episode_values(records, f"{name}_rate")))
        out[f"{name}_episodes"] = events
        out[f"{name}_rate"] = events / n if n else float("nan")
        out[f"{name}_rate_ci95"] = list(exact_rate_interval(events, n, 0.95))
    return out


def radar_metrics(records: Sequence[EpisodeRecord]) -> dict[str, Any]:
    """Odometry and labelling metrics over all radar cycles of ``records``.

    RMSEs pool every valid cycle of every episode; NEES is the mean over valid cycles of
    ``e^T P^-1 e`` on the DOF the covariance covers (``nees_dof`` says how many; a
    consistent estimator gives ``nees ~ nees_dof``); precision / recall pool the
    stationary-mask counts. ``drift_percent`` is the mean over episodes of the drift of the
    pose the policy sees, and ``drift_pose`` says which pose that is: in odometry mode
    (``"odometry"``) the wrapper's dead-reckoned body-centre pose from ``info``
    (:func:`~radar_ego_env.evaluation.metrics.estimation.pose_drift_percent` against the true pose);
    in velocity mode, where the policy sees no pose (``"integrated_estimate"``), the held
    estimates integrated against the truth integrated alike
    (:func:`~radar_ego_env.evaluation.metrics.estimation.drift_percent`).
    """
    with_cycles = [r for r in records if r.cycles]
    out: dict[str, Any] = {"cycles": int(sum(r.cycles for r in records))}
    if not with_cycles:
        for name in STATE_NAMES:
            out[f"{name}_rmse"] = float("nan")
        out.update(
            nees=float("nan"),
            nees_dof=0,
            stationary_precision=float("nan"),
            stationary_recall=float("nan"),
            drift_percent=float("nan"),
            drift_pose="",
            valid_fraction=float("nan"),
        )
        return out
    estimate = np.concatenate([r.estimate for r in with_cycles])
    truth = np.concatenate([r.truth for r in with_cycles])
    covariance = np.concatenate([r.covariance for r in with_cycles])
    valid = np.concatenate([r.valid for r in with_cycles])
    for i, name in enumerate(STATE_NAMES):
        out[f"{name}_rmse"] = rmse(estimate[valid, i], truth[valid, i])
    values = nees(estimate[valid] - truth[valid], covariance[valid])
    out["nees"] = _finite_mean(values)
    dims = estimated_dims(covariance[valid])
    out["nees_dof"] = int(np.median(dims.sum(axis=1))) if dims.size else 0
    counts = np.concatenate([r.confusion for r in with_cycles]).sum(axis=0)
    confusion = LabelConfusion(*(int(c) for c in counts))
    precision, recall = precision_recall(confusion)
    out["stationary_precision"] = precision
    out["stationary_recall"] = recall
    out["label_confusion"] = asdict(confusion)
    odometry = all(r.ego_mode == "odometry" for r in with_cycles)
    out["drift_percent"] = _finite_mean([_drift(r, odometry) for r in with_cycles])
    out["drift_pose"] = "odometry" if odometry else "integrated_estimate"
    out["valid_fraction"] = float(np.mean(valid))
    seconds = np.concatenate([r.cycle_seconds for r in with_cycles])
    out["seconds_per_cycle"] = _finite_mean(seconds)
    out["detections_per_cycle"] = _finite_mean(
        np.concatenate([r.detections for r in with_cycles]).astype(float)
    )
    return out


def _drift(record: EpisodeRecord, odometry: bool) -> float:
    if odometry:
        return pose_drift_percent(record.pose, record.true_pose)
    held = hold_last_valid(record.estimate, record.valid).states
    return drift_percent(held, record.truth, record.dt)


def summarise_runs(
    settings: RunSettings,
    seeds: list[int],
    results: Sequence[EpisodeRecord],
    arms: Sequence[str] = ("truth", "radar"),
) -> EvaluationResult:
    """The :class:`EvaluationResult` of finished runs: ``results`` holds one record per
    seed and arm (any order within an episode), the summary of the module docstring."""
    by_arm = {arm: [r for r in results if r.mode == arm] for arm in arms}
    truth, radar, blind = by_arm["truth"], by_arm["radar"], by_arm.get("blind", [])
    metrics: dict[str, Any] = {
        "truth": run_metrics(truth),
        "radar": {**run_metrics(radar), **radar_metrics(radar)},
    }
    if "blind" in by_arm:
        metrics["blind"] = run_metrics(blind)
    metrics["delta"] = delta_metrics(truth, radar)
    if "blind" in by_arm:
        metrics["value"] = value_metrics(radar, blind)
        metrics["truth_value"] = truth_value_metrics(truth, blind)
        add_recovered(metrics["value"], metrics["truth_value"])
    metrics["verdict"] = overall_verdict(metrics["delta"], metrics.get("value"))
    metrics["episodes"] = episode_outcomes(seeds, by_arm)
    result = EvaluationResult(settings, seeds, truth, radar, metrics, requested=len(seeds))
    result.blind, result.arms = blind, tuple(arms)
    return result


def _partial(
    settings: RunSettings,
    seeds: list[int],
    finished: dict[int, EpisodeRecord],
    resumed: int,
    arms: Sequence[str],
) -> EvaluationResult:
    """The episodes of an interrupted run whose runs in every arm finished."""
    done, records = completed_episodes(seeds, finished, len(arms))
    if not done:  # interrupted before one episode had all its runs: nothing to summarise
        empty: dict[str, dict[str, Any]] = {arm: {} for arm in arms} | {"delta": {}}
        result = EvaluationResult(settings, [], [], [], empty, len(seeds), resumed)
        result.arms = tuple(arms)
        return result
    result = summarise_runs(settings, done, records, arms)
    result.requested, result.resumed = len(seeds), resumed
    return result


def completed_episodes(
    seeds: list[int], finished: dict[int, Any], n_arms: int
) -> tuple[list[int], list[Any]]:
    """Of an interrupted run, the seeds of the episodes whose runs in every arm finished,
    and those runs in seed-major, arm-minor order (run ``n_arms * k + j`` is episode
    ``k``'s run in arm ``j``)."""
    m = n_arms
    done = [k for k in range(len(seeds)) if all(m * k + j in finished for j in range(m))]
    return [seeds[k] for k in done], [finished[m * k + j] for k in done for j in range(m)]


def evaluate(
    settings: RunSettings | Any,
    episodes: int,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    store: ProgressStore | None = None,
    backend: str = "process",
    address: str | None = None,
    arms: Sequence[str] = ("truth", "radar"),
) -> EvaluationResult:
    """Run ``episodes`` episodes in every arm (truth, radar, optionally blind) and summarise.

    Args:
        settings: env, policy and configuration; or the :class:`~radar_ego_env.
            evaluation.runtime.setup.RunSetup` of :func:`~radar_ego_env.evaluation.
            runtime.setup.prepare_run` (checked already: its settings, backend and store
            are used, ``workers`` still applies). Plain settings are checked here, once,
            as ``prepare_run`` does (the backend; the policy, the env configured for it:
            :func:`~radar_ego_env.evaluation.agents.policy_setup.prepare_policy`), before
            any episode.
        episodes: number of episodes (positive).
        seed: master seed; per-episode seeds come from :func:`episode_seeds`.
        workers: processes to run episodes in parallel (spawned, so safe with any
            start method); 1 runs in this process. With ``backend="ray"``: the CPUs of a
            local Ray instance (a cluster at ``address`` brings its own).
        progress: show a tqdm progress bar.
        store: a :class:`~radar_ego_env.evaluation.runtime.progress_store.ProgressStore`: every
            finished run is saved to it, and runs it already holds are not run again.
        backend: ``"process"`` (local worker processes) or ``"ray"`` (Ray tasks, the
            ``ray`` extra; :mod:`~radar_ego_env.evaluation.runtime.runner`); same results.
        address: Ray cluster address (``"ray"`` only; default ``$RAY_ADDRESS``, else a
            local instance).
        arms: ``("truth", "radar")`` (default) or with ``"blind"`` (:func:`check_arms`).

    Returns:
        The :class:`EvaluationResult`.

    Raises:
        ValueError: non-positive ``episodes`` or ``workers``, a bad policy, or a backend
            that cannot run here (Ray not installed, an address without ``"ray"``).
        RunInterrupted: on Ctrl-C, with the finished episodes summarised in ``result``
            (those whose truth and radar runs both finished; ``result.partial`` is true).
    """
    if int(episodes) <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if is_multi_agent_run(settings if isinstance(settings, RunSettings) else settings.settings):
        raise ValueError(
            "a multi-agent scenario runs one record per controlled vehicle: evaluate it with "
            "radar_ego_env.evaluation.loop.multi_agent_evaluation.evaluate_multi_agent"
        )
    if isinstance(settings, RunSettings):  # the checks of prepare_run, without a folder
        from radar_ego_env.evaluation.agents.policy_setup import prepare_policy
        from radar_ego_env.evaluation.loop.rollout import check_conditions
        from radar_ego_env.evaluation.runtime.runner import check_backend

        if int(workers) <= 0:
            raise ValueError(f"workers must be positive, got {workers}")
        check_backend(backend, address)  # before any work: Ray missing is one line
        settings = prepare_policy(settings)  # pilot: ContinuousAction and its features
        arms = check_arms(arms, settings.policy)
        check_conditions(settings)
    else:  # a RunSetup: checked once by prepare_run (its arms too)
        setup = settings
        backend, address = setup.request.backend, setup.request.address
        if store is None and isinstance(setup.store, ProgressStore):
            store = setup.store
        settings = setup.settings
        arms = check_arms(setup.request.arms, settings.policy)  # ordered truth, radar, blind
    seeds = episode_seeds(seed, episodes)
    options = {"workers": int(workers), "progress": progress}
    options.update(backend=backend, address=address)
    runs = (_task, summarise_runs, _partial)
    return run_episodes_in_arms(runs, settings, seeds, arms, store, **options)


def run_episodes_in_arms(
    runs: tuple[Callable[..., Any], Callable[..., Any], Callable[..., Any]],
    settings: RunSettings,
    seeds: list[int],
    arms: Sequence[str],
    store: Any,
    **options: Any,
) -> Any:
    """Every episode of ``seeds`` in every arm, resumably (``run_resumable``: ``options``
    its ``workers``, ``progress``, ``backend``, ``address``), then summarised.

    ``runs`` is ``(task, summarise, partial)``: ``task((settings, seed, arm))`` drives one
    run, ``summarise(settings, seeds, results, arms)`` makes the result, ``partial(settings,
    seeds, finished, resumed, arms)`` that of the episodes whose runs in every arm finished
    when Ctrl-C interrupts (raised again as ``RunInterrupted`` carrying it). Spawned
    workers import the package afresh (registration is idempotent); each task carries its
    own seed, so results do not depend on the worker count.
    """
    task, summarise, partial_of = runs
    tasks = [(settings, s, mode) for s in seeds for mode in arms]
    try:
        results, resumed = run_resumable(
            task, tasks, store, desc=f"episodes ({'+'.join(arms)})", unit="run", **options
        )
    except RunInterrupted as interrupt:
        partial = partial_of(settings, seeds, interrupt.results, interrupt.resumed, arms)
        raise RunInterrupted(
            len(partial.seeds), len(seeds), "episodes", result=partial, resumed=interrupt.resumed
        ) from None
    result = summarise(settings, seeds, results, arms)
    result.resumed = resumed
    return result


CSV_COLUMNS: tuple[str, ...] = (
    "episode",
    "seed",
    "cycle",
    "time",
    "dt",
    "valid",
    *(f"estimate_{n}" for n in STATE_NAMES),
    *(f"truth_{n}" for n in STATE_NAMES),
    *(f"std_{n}" for n in STATE_NAMES),
    "nees",
    "detections",
    "true_positive",
    "false_positive",
    "false_negative",
    "true_negative",
    "seconds",
)
"""Columns of ``cycles.csv``: units rad/s for yaw_rate, m/s for vx / vy, s for times."""


def write_cycles_csv(records: Sequence[EpisodeRecord], path: str | Path) -> Path:
    """Write one row per radar cycle of ``records`` (columns :data:`CSV_COLUMNS`)."""
    path = Path(path)
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(CSV_COLUMNS)
        for episode, record in enumerate(records):
            if not record.cycles:
                continue
            std = np.sqrt(np.clip(np.diagonal(record.covariance, axis1=1, axis2=2), 0, None))
            values = nees(record.estimate - record.truth, record.covariance)
            for k in range(record.cycles):
                writer.writerow(
                    [
                        episode,
                        record.seed,
                        k,
                        f"{record.time[k]:.6g}",
                        f"{record.dt[k]:.6g}",
                        int(record.valid[k]),
                        *(f"{v:.9g}" for v in record.estimate[k]),
                        *(f"{v:.9g}" for v in record.truth[k]),
                        *(f"{v:.6g}" for v in std[k]),
                        f"{values[k]:.6g}",
                        int(record.detections[k]),
                        *(int(c) for c in record.confusion[k]),
                        f"{record.cycle_seconds[k]:.6g}",
                    ]
                )
    return path


def to_jsonable(value: Any) -> Any:
    """Convert NumPy scalars and tuples for JSON; non-finite floats become None."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value


def write_outputs(
    result: EvaluationResult,
    out: str | Path,
    figures: bool = True,
    plot_episodes: Sequence[int] | None = None,
) -> dict[str, Path]:
    """Write ``metrics.json``, ``run.json``, ``cycles.csv`` and the PNG figures to ``out``.

    ``metrics.json`` holds the summary of the module docstring (non-finite numbers as
    ``null``); ``run.json`` the settings (as configured for the
    policy), what the policy drives with (``policy_env``: action, observation, extra
    features) and the episode seeds.
    A partial result (interrupted) adds ``"partial": {"episodes_finished",
    "episodes_requested"}`` to ``metrics.json`` and ``"partial": true`` with the same counts
    to ``run.json``.

    ``plot_episodes``: 0-based episode indices for ``errors.png`` (default: the median and
    10-90 % band over all episodes). ``paired.png`` shows the per-episode paired
    differences against the margins (:mod:`~radar_ego_env.evaluation.report.paired`).

    Returns:
        The written paths by name.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "run": out / "run.json", "cycles": out / "cycles.csv"}
    from radar_ego_env.evaluation.agents.policy_setup import policy_env_summary

    metrics: dict[str, Any] = dict(result.metrics)
    run: dict[str, Any] = {
        "settings": asdict(result.settings),
        "policy_env": policy_env_summary(result.settings),
        "seeds": result.seeds,
    }
    if result.partial:  # interrupted: the finished episodes only, marked as such
        mark = {"episodes_finished": len(result.seeds), "episodes_requested": result.requested}
        metrics["partial"] = mark
        run.update(partial=True, **mark)
    paths["metrics"].write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    if result.resumed:
        run["resumed_runs"] = result.resumed
    paths["run"].write_text(json.dumps(to_jsonable(run), indent=2) + "\n")
    write_cycles_csv(result.radar, paths["cycles"])
    if figures:
        from radar_ego_env.evaluation.report.figures import (
            plot_errors,
            plot_label_confusion,
            plot_trajectories,
        )

        paths["trajectory"] = plot_trajectories(result.radar, out / "trajectory.png")
        paths["errors"] = plot_errors(result.radar, out / "errors.png", episodes=plot_episodes)
        paths["labels"] = plot_label_confusion(result.radar, out / "label_confusion.png")
        from radar_ego_env.evaluation.report.paired import plot_paired_differences

        paths["paired"] = plot_paired_differences(metrics, out / "paired.png")
    return paths
