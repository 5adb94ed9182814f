"""The paired comparisons of an evaluation's arms: ``delta``, ``value``, ``truth_value``.

Every episode is driven under the same seed in each arm (truth, radar, blind), so each
metric gives one paired difference per episode; the entries are judged by
:func:`~radar_ego_env.evaluation.metrics.verdict.compare` (one interval per decision).

* ``delta`` = radar - truth: what the estimate costs;
* ``value`` = blind - radar: what the radar buys over driving blind;
* ``truth_value`` = blind - truth: what exact ego motion buys (the most the radar can).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.rollout import ARMS, EpisodeRecord
from radar_ego_env.evaluation.metrics.verdict import CRITERIA, compare, paired_t_interval

__all__ = [
    "CATASTROPHIC_OFFROAD",
    "DELTA_METRICS",
    "add_recovered",
    "check_arms",
    "delta_metrics",
    "episode_outcomes",
    "episode_values",
    "paired_entry",
    "truth_value_entry",
    "truth_value_metrics",
    "value_entry",
    "value_metrics",
]


def _finite_mean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(np.mean(arr)) if arr.size else float("nan")


DELTA_METRICS: tuple[str, ...] = ("episode_return", *CRITERIA)
"""Metrics of the ``"delta"`` and ``"value"`` blocks: the reward (descriptive: it has no
physical unit to judge it in) and every metric of
:data:`~radar_ego_env.evaluation.metrics.verdict.CRITERIA`."""

CATASTROPHIC_OFFROAD = 1.0
"""s: an episode off the road for longer than this (or with a collision) is catastrophic;
so is one the env ended off the road (:attr:`~radar_ego_env.evaluation.loop.rollout.
EpisodeRecord.ended_offroad`: racetrack's ``terminate_off_road`` stops it within a step)."""


def _offroad_long(record: EpisodeRecord) -> bool:
    longest = float(record.control.get("offroad_longest", 0.0) or 0.0)
    return record.ended_offroad or longest > CATASTROPHIC_OFFROAD


def episode_values(records: Sequence[EpisodeRecord], metric: str) -> list[float]:
    """One value per record of ``metric`` (the rare-event rates: 0 or 1 per episode)."""
    if metric == "episode_return":
        return [r.episode_return for r in records]
    if metric == "collision_rate":
        return [float(r.collided) for r in records]
    if metric == "offroad_rate":
        return [float(_offroad_long(r)) for r in records]
    if metric == "catastrophic_rate":
        return [float(r.collided or _offroad_long(r)) for r in records]
    return [float(r.control.get(metric, float("nan"))) for r in records]


def _check_paired(first: Sequence[EpisodeRecord], second: Sequence[EpisodeRecord]) -> None:
    if [r.seed for r in first] != [r.seed for r in second]:
        raise ValueError("the arms' records must be paired by seed, in the same order")


def _descriptive(first: list[float], second: list[float]) -> dict[str, Any]:
    d = np.asarray(first, dtype=float) - np.asarray(second, dtype=float)
    d = d[np.isfinite(d)]
    lo, hi = paired_t_interval(d)
    mean = float(np.mean(d)) if d.size else float("nan")
    verdict = "descriptive" if d.size else "n/a"
    return {
        "mean": mean,
        "ci95": [lo, hi],
        "n": int(d.size),
        "method": "paired t",
        "verdict": verdict,
    }


def paired_entry(
    metric: str, first: list[float], second: list[float], labels: tuple[str, str]
) -> dict[str, Any]:
    """One judged entry of ``first - second`` (``compare`` plus ``significant`` and
    ``relative``), or a descriptive one (mean and t interval) for a metric without
    criteria."""
    if metric not in CRITERIA:
        entry = _descriptive(first, second)
    else:
        entry = compare(metric, first, second, labels=labels)
    lo, hi = entry["ci95"]
    entry["significant"] = bool(lo > 0 or hi < 0)
    reference = _finite_mean(second)
    entry["relative"] = entry["mean"] / reference if reference else float("nan")
    return entry


def delta_metrics(
    truth: Sequence[EpisodeRecord], radar: Sequence[EpisodeRecord]
) -> dict[str, dict[str, Any]]:
    """The ``"delta"`` block: paired radar - truth of :data:`DELTA_METRICS` with verdicts.

    Episode ``i`` of ``truth`` and ``radar`` must share a seed. Per metric
    (:func:`~radar_ego_env.evaluation.metrics.verdict.compare`): ``mean``, ``ci95`` (the
    interval the verdict is read from: paired t, or exact binomial for the rare events),
    ``margin``, ``materiality`` and ``unit``, ``verdict`` (``equivalent``, ``degraded``,
    ``improved``, ``inconclusive``; ``"n/a"`` when no episode has the metric),
    ``p_worse``, ``episodes_needed`` (inconclusive only), ``significant`` (the interval
    excludes zero), ``relative`` (mean / truth mean), ``n``. ``episode_return`` is
    descriptive (mean and interval, no verdict).
    """
    _check_paired(truth, radar)
    labels = ("degraded", "improved")
    return {
        m: paired_entry(m, episode_values(radar, m), episode_values(truth, m), labels)
        for m in DELTA_METRICS
    }


def _flipped(entry: dict[str, Any]) -> dict[str, Any]:
    """An entry of ``a - b`` as one of ``b - a`` (mean, interval, events)."""
    out = dict(entry)
    out["mean"] = 0.0 - entry["mean"]  # 0.0 - x: no "-0.000" for a zero difference
    lo, hi = entry["ci95"]
    out["ci95"] = [0.0 - hi, 0.0 - lo]
    if "events" in entry:
        out["events"] = entry["events"][::-1]
    out.pop("relative", None)
    return out


def value_entry(metric: str, radar: list[float], blind: list[float]) -> dict[str, Any]:
    """One entry of the ``"value"`` block from per-episode values of the radar and blind
    arms (paired by episode): the mean and interval of blind - radar, judged from the
    radar's side (``radar_better``, ``radar_worse``, ``equivalent``, ``inconclusive``)."""
    labels = ("radar_worse", "radar_better")
    return _flipped(paired_entry(metric, radar, blind, labels))


def truth_value_entry(metric: str, truth: list[float], blind: list[float]) -> dict[str, Any]:
    """One entry of the ``"truth_value"`` block: blind - truth, judged ``truth_better`` /
    ``truth_worse`` / ``equivalent`` / ``inconclusive``."""
    labels = ("truth_worse", "truth_better")
    return _flipped(paired_entry(metric, truth, blind, labels))


def add_recovered(
    value: dict[str, dict[str, Any]], truth_value: Mapping[str, Mapping[str, Any]]
) -> None:
    """Add ``"recovered"`` to every ``value`` entry: the fraction of what exact ego motion
    buys (``truth_value`` mean) that the radar buys (``value`` mean); NaN when the truth
    buys less than the metric's equivalence margin (nothing to recover)."""
    for name, entry in value.items():
        possible = truth_value.get(name, {}).get("mean", float("nan"))
        margin = entry.get("margin", 0.0)
        entry["recovered"] = (
            entry["mean"] / possible if margin and abs(possible) > margin else float("nan")
        )


def value_metrics(
    radar: Sequence[EpisodeRecord], blind: Sequence[EpisodeRecord]
) -> dict[str, dict[str, Any]]:
    """The ``"value"`` block: paired blind - radar (what the radar buys over driving blind).

    The same entries as :func:`delta_metrics`, with the mean and interval of blind - radar
    and the verdict from the radar's side (:func:`value_entry`); ``p_worse`` is that of
    "the radar is not worse than blind".
    """
    _check_paired(radar, blind)
    return {
        m: value_entry(m, episode_values(radar, m), episode_values(blind, m)) for m in DELTA_METRICS
    }


def truth_value_metrics(
    truth: Sequence[EpisodeRecord], blind: Sequence[EpisodeRecord]
) -> dict[str, dict[str, Any]]:
    """The ``"truth_value"`` block: paired blind - truth (what exact ego motion buys),
    :func:`truth_value_entry` per metric."""
    _check_paired(truth, blind)
    return {
        m: truth_value_entry(m, episode_values(truth, m), episode_values(blind, m))
        for m in DELTA_METRICS
    }


def episode_outcomes(
    seeds: Sequence[int], arms: dict[str, Sequence[EpisodeRecord]]
) -> list[dict[str, Any]]:
    """Per-episode outcomes: ``[{"episode", "seed", arm: {metric: value}, "catastrophic":
    {arm: bool}}]`` for :data:`DELTA_METRICS` of every arm."""
    out = []
    for i, seed in enumerate(seeds):
        row: dict[str, Any] = {"episode": i, "seed": int(seed), "catastrophic": {}}
        for arm, records in arms.items():
            record = records[i]
            row[arm] = {m: episode_values([record], m)[0] for m in DELTA_METRICS}
            row["catastrophic"][arm] = bool(row[arm]["catastrophic_rate"])
        out.append(row)
    return out


def check_arms(arms: Sequence[str], policy: str) -> tuple[str, ...]:
    """Validated arms in the order truth, radar, blind (``truth`` and ``radar`` always;
    ``blind`` for a policy with a model of its own motion).

    Raises:
        ValueError: an unknown arm, a missing truth or radar arm, or blind for a policy
            without a model of its own motion.
    """
    from radar_ego_env.evaluation.agents.blind import check_blind_supported

    names = [str(a).strip() for a in arms if str(a).strip()]
    unknown = [a for a in names if a not in ARMS]
    if unknown:
        raise ValueError(f"unknown arm {unknown[0]!r}; arms: {', '.join(ARMS)}")
    if "truth" not in names or "radar" not in names:
        raise ValueError(f"the arms must include truth and radar, got {','.join(names)}")
    if "blind" in names:
        check_blind_supported(policy)
    return tuple(a for a in ARMS if a in names)
