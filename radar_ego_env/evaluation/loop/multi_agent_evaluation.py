"""``radar-ego evaluate`` of a multi-agent scenario: per vehicle and pooled, paired arms.

Each episode is driven in the truth and the radar arm under the same seed (the same
traffic), every controlled vehicle by its own built-in policy
(:func:`~radar_ego_env.evaluation.loop.multi_agent.run_multi_agent_episode`). The
summary is the single-agent evaluation's, made by the same functions
(:func:`~radar_ego_env.evaluation.loop.closed_loop.summarise_runs`: the same metrics,
paired intervals and verdicts), once per vehicle and once pooled::

    {"vehicles": [{"truth", "radar", "delta", "verdict", "episodes"} of vehicle 0, ...],
     "pooled": {"truth", "radar", "delta", "verdict", "episodes"}}

Pooled, the episode stays the unit of the paired statistics (the vehicles of one episode
share its traffic: they are not independent samples): its driving metrics are those of
:func:`~radar_ego_env.evaluation.loop.multi_agent.pooled_record` (means over the vehicles;
a collision or off-road event if any vehicle has one), its estimation metrics pool every
vehicle's radar cycles (RMSE, NEES, labels; drift the mean over vehicles and episodes).

Example:
    >>> from radar_ego_env.evaluation.loop.multi_agent_evaluation import evaluate_multi_agent
    >>> from radar_ego_env.evaluation.loop.rollout import RunSettings
    >>> settings = RunSettings("RadarEgo/intersection-multi-agent-v2", policy="idle",
    ...                        config={"duration": 2, "initial_vehicle_count": 2})
    >>> result = evaluate_multi_agent(settings, episodes=1, seed=0, progress=False)
    >>> len(result.metrics["vehicles"]), sorted(result.metrics["pooled"])
    (2, ['delta', 'episodes', 'radar', 'truth', 'verdict'])
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from radar_ego_env.evaluation.loop.closed_loop import (
    EvaluationResult,
    completed_episodes,
    radar_metrics,
    run_episodes_in_arms,
    summarise_runs,
    to_jsonable,
    write_cycles_csv,
)
from radar_ego_env.evaluation.loop.multi_agent import (
    MULTI_AGENT_ARMS,
    pooled_record,
    run_multi_agent_episode,
)
from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings, episode_seeds
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore

__all__ = [
    "MultiAgentEvaluation",
    "VehicleRecordStore",
    "evaluate_multi_agent",
    "write_multi_agent_outputs",
]


@dataclass
class MultiAgentEvaluation:
    """Records and summary of a multi-agent evaluation.

    Attributes:
        settings: what was run.
        seeds: per-episode seeds (derived from the master seed).
        vehicles: one single-agent :class:`~radar_ego_env.evaluation.loop.closed_loop.
            EvaluationResult` per controlled vehicle (its records, its summary).
        pooled: the pooled summary (:func:`~radar_ego_env.evaluation.loop.multi_agent.
            pooled_record` per episode; the estimation metrics over every vehicle's cycles).
        metrics: ``{"vehicles": [...], "pooled": {...}}`` (module docstring).
        requested: episodes asked for (more than ``len(seeds)`` when interrupted).
        resumed: runs loaded from an interrupted run's progress store.
    """

    settings: RunSettings
    seeds: list[int]
    vehicles: tuple[EvaluationResult, ...]
    pooled: EvaluationResult | None
    metrics: dict[str, Any]
    requested: int = 0
    resumed: int = 0
    arms: tuple[str, ...] = MULTI_AGENT_ARMS
    radar: list[EpisodeRecord] = field(default_factory=list)

    @property
    def partial(self) -> bool:
        """Whether the run was interrupted before every episode finished."""
        return len(self.seeds) < self.requested


class VehicleRecordStore:
    """A :class:`~radar_ego_env.evaluation.runtime.progress_store.ProgressStore` that keeps
    one run as the records of all its vehicles (``<seed>-<mode>.vehicle<k>of<n>.npz``);
    a run counts as finished only when all ``n`` are stored."""

    def __init__(self, store: ProgressStore) -> None:
        self.store = store
        self.root = store.root

    def start(self) -> None:
        """Start the store (as the wrapped store)."""
        self.store.start()

    def clear(self) -> None:
        """Remove the store (the run is complete)."""
        self.store.clear()

    def save(self, records: Sequence[EpisodeRecord]) -> None:
        """Save the records of one run, one file per vehicle (each atomically)."""
        n = len(records)
        for k, record in enumerate(records):
            self.store.save(replace(record, mode=f"{record.mode}.vehicle{k}of{n}"))

    def load(self) -> dict[tuple[int, str], tuple[EpisodeRecord, ...]]:
        """The finished runs by ``(seed, mode)``, each all its vehicles' records."""
        groups: dict[tuple[int, str, int], dict[int, EpisodeRecord]] = {}
        for (seed, tag), record in self.store.load().items():
            mode, _, vehicle = tag.partition(".vehicle")
            k, _, n = vehicle.partition("of")
            if not (k.isdigit() and n.isdigit()):
                continue
            groups.setdefault((seed, mode, int(n)), {})[int(k)] = replace(record, mode=mode)
        return {
            (seed, mode): tuple(found[k] for k in range(n))
            for (seed, mode, n), found in groups.items()
            if len(found) == n
        }


def _task(args: tuple[RunSettings, int, str]) -> tuple[EpisodeRecord, ...]:
    settings, seed, mode = args
    return run_multi_agent_episode(settings, seed, mode)


def _summarise(
    settings: RunSettings,
    seeds: list[int],
    runs: Sequence[tuple[EpisodeRecord, ...]],
    arms: Sequence[str],
) -> MultiAgentEvaluation:
    counts = {len(run) for run in runs}
    if len(counts) != 1:
        raise ValueError(f"the runs control different numbers of vehicles: {sorted(counts)}")
    count = counts.pop()
    vehicles = tuple(
        summarise_runs(settings, seeds, [run[k] for run in runs], arms) for k in range(count)
    )
    pooled = summarise_runs(settings, seeds, [pooled_record(run) for run in runs], arms)
    radar = [record for run in runs if run[0].mode == "radar" for record in run]
    pooled.metrics["radar"].update(radar_metrics(radar))  # every vehicle's cycles
    metrics = {"vehicles": [v.metrics for v in vehicles], "pooled": pooled.metrics}
    result = MultiAgentEvaluation(settings, seeds, vehicles, pooled, metrics, len(seeds))
    result.arms, result.radar = tuple(arms), radar
    return result


def _partial(
    settings: RunSettings,
    seeds: list[int],
    finished: dict[int, tuple[EpisodeRecord, ...]],
    resumed: int,
    arms: Sequence[str],
) -> MultiAgentEvaluation:
    done, runs = completed_episodes(seeds, finished, len(arms))
    if not done:
        empty = {"vehicles": [], "pooled": {}}
        return MultiAgentEvaluation(settings, [], (), None, empty, len(seeds), resumed)
    result = _summarise(settings, done, runs, arms)
    result.requested, result.resumed = len(seeds), resumed
    return result


def evaluate_multi_agent(
    settings: RunSettings | Any,
    episodes: int,
    seed: int = 0,
    workers: int = 1,
    progress: bool = True,
    store: ProgressStore | None = None,
    backend: str = "process",
    address: str | None = None,
) -> MultiAgentEvaluation:
    """Run ``episodes`` episodes of a multi-agent scenario in the truth and radar arms.

    Args:
        settings: env (multi-agent), policy (``idle``, ``random``, ``controller``) and
            configuration; or the :class:`~radar_ego_env.evaluation.runtime.setup.RunSetup`
            of ``prepare_run`` (checked already; its backend and store are used). Plain
            settings are checked here as ``prepare_run`` checks them, before any episode.
        episodes, seed, workers, progress, store, backend, address: as for
            :func:`~radar_ego_env.evaluation.loop.closed_loop.evaluate`.

    Returns:
        The :class:`MultiAgentEvaluation`.

    Raises:
        ValueError: what ``prepare_run`` refuses (a policy that cannot drive each vehicle,
            the blind arm, driving conditions, a single-agent env, ...), as one line.
        RunInterrupted: on Ctrl-C, with the finished episodes summarised in ``result``.
    """
    from radar_ego_env.evaluation.loop.multi_agent import is_multi_agent_run
    from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run

    if int(episodes) <= 0:
        raise ValueError(f"episodes must be positive, got {episodes}")
    if isinstance(settings, RunSettings):
        request = RunRequest.for_settings(
            "evaluate", settings, workers=int(workers), backend=backend, address=address
        )
        settings = prepare_run(request).settings
    else:  # a RunSetup of prepare_run
        setup = settings
        backend, address = setup.request.backend, setup.request.address
        if store is None and isinstance(setup.store, ProgressStore):
            store = setup.store
        settings = setup.settings
    if not is_multi_agent_run(settings):
        raise ValueError(f"{settings.env_id} is a single-agent env: evaluate it with evaluate()")
    arms = MULTI_AGENT_ARMS
    seeds = episode_seeds(seed, episodes)
    vehicle_store = VehicleRecordStore(store) if store is not None else None
    options = {"workers": int(workers), "progress": progress}
    options.update(backend=backend, address=address)
    runs = (_task, _summarise, _partial)
    return run_episodes_in_arms(runs, settings, seeds, arms, vehicle_store, **options)


def write_multi_agent_outputs(
    result: MultiAgentEvaluation,
    out: str | Path,
    figures: bool = True,
    plot_episodes: Sequence[int] | None = None,
) -> dict[str, Path]:
    """Write ``metrics.json`` (per vehicle and pooled), ``run.json``, one
    ``cycles_vehicle<k>.csv`` per vehicle (the columns of ``cycles.csv``) and the figures:
    ``errors_vehicle<k>.png`` per vehicle (``plot_episodes`` as for the single-agent
    ``errors.png``), ``trajectory.png`` and ``label_confusion.png`` over every vehicle,
    ``paired.png`` of the pooled paired differences. A partial result is marked as the
    single-agent outputs mark it.

    Returns:
        The written paths by name.
    """
    from radar_ego_env.evaluation.agents.policy_setup import policy_env_summary

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "run": out / "run.json"}
    metrics: dict[str, Any] = dict(result.metrics)
    run: dict[str, Any] = {
        "settings": asdict(result.settings),
        "policy_env": policy_env_summary(result.settings),
        "vehicles": len(result.vehicles),
        "seeds": result.seeds,
    }
    if result.partial:
        mark = {"episodes_finished": len(result.seeds), "episodes_requested": result.requested}
        metrics["partial"] = mark
        run.update(partial=True, **mark)
    if result.resumed:
        run["resumed_runs"] = result.resumed
    paths["metrics"].write_text(json.dumps(to_jsonable(metrics), indent=2) + "\n")
    paths["run"].write_text(json.dumps(to_jsonable(run), indent=2) + "\n")
    for k, vehicle in enumerate(result.vehicles):
        csv_path = out / f"cycles_vehicle{k}.csv"
        paths[f"cycles_vehicle{k}"] = write_cycles_csv(vehicle.radar, csv_path)
    if figures and result.vehicles:
        from radar_ego_env.evaluation.report.figures import (
            plot_errors,
            plot_label_confusion,
            plot_trajectories,
        )
        from radar_ego_env.evaluation.report.paired import plot_paired_differences

        paths["trajectory"] = plot_trajectories(result.radar, out / "trajectory.png")
        for k, vehicle in enumerate(result.vehicles):
            figure = out / f"errors_vehicle{k}.png"
            paths[f"errors_vehicle{k}"] = plot_errors(vehicle.radar, figure, episodes=plot_episodes)
        paths["labels"] = plot_label_confusion(result.radar, out / "label_confusion.png")
        paths["paired"] = plot_paired_differences(metrics["pooled"], out / "paired.png")
    return paths
