"""Episodes of a multi-agent scenario: a built-in policy per vehicle, one record per vehicle.

Every controlled vehicle of an env observing a ``MultiAgentObservation``
(docs/multi_agent.md) is driven by its own instance of a built-in policy (``idle``,
``random``, ``controller``), which sees only that vehicle's observation entry and acts
through that vehicle's action type. In the *radar* arm the entry carries the vehicle's own
radar estimate (``RadarEgo/<id>``); in the *truth* arm (the base highway-env id, same
config and seed) its true motion, written by the same writer
(:class:`~radar_ego_env.wrappers.TrueEgoMotionObservation`). Each vehicle's radar cycles
(``info["radar"][k]`` / ``info["ego_motion"][k]``) and control quantities
(``info["control"][k]``, :class:`~radar_ego_env.wrappers.ControlProbe`) go into an
:class:`~radar_ego_env.evaluation.loop.rollout.EpisodeRecord` of its own, so every metric
of the single-agent evaluation comes per vehicle; :func:`pooled_record` folds the vehicles
of one episode into one record (the episode is the independent unit of the paired
statistics) and :func:`multi_agent_metrics` gives per-vehicle and pooled metrics.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from radar_ego_env.evaluation.agents.policies import make_policy
from radar_ego_env.evaluation.loop.closed_loop import radar_metrics, run_metrics
from radar_ego_env.evaluation.loop.rollout import (
    EpisodeRecord,
    RunSettings,
    control_metrics_of,
    cycles_from_info,
    fill_cycles,
    is_multi_agent_run,
    make_env,
)

__all__ = [
    "MULTI_AGENT_ARMS",
    "MULTI_AGENT_POLICIES",
    "is_multi_agent_run",
    "multi_agent_metrics",
    "pooled_record",
    "run_multi_agent_episode",
]

MULTI_AGENT_POLICIES: tuple[str, ...] = ("idle", "random", "controller")
"""Built-in policies that drive each controlled vehicle on its own observation entry."""

MULTI_AGENT_ARMS: tuple[str, ...] = ("truth", "radar")
"""The arms a multi-agent episode is driven in (the blind arm needs a policy with a model
of its own motion, which none of :data:`MULTI_AGENT_POLICIES` has)."""


def _agent_view(env: Any, index: int) -> Any:
    from radar_ego_env.highway.multi_agent import ControlledVehicleView

    return ControlledVehicleView(env.unwrapped, index)


def _check(settings: RunSettings, mode: str) -> None:
    if settings.policy not in MULTI_AGENT_POLICIES:
        raise ValueError(
            f"--policy {settings.policy} cannot drive a multi-agent scenario: each vehicle "
            f"takes one of {', '.join(MULTI_AGENT_POLICIES)}"
        )
    if mode not in MULTI_AGENT_ARMS:
        raise ValueError(
            f"a multi-agent episode runs in the arms {', '.join(MULTI_AGENT_ARMS)}, got {mode!r}"
        )


def run_multi_agent_episode(
    settings: RunSettings,
    seed: int,
    mode: str = "radar",
    frame_callback: Any = None,
    render_mode: str | None = None,
) -> tuple[EpisodeRecord, ...]:
    """Run one episode of a multi-agent env in one arm; one record per controlled vehicle.

    Vehicle ``k``'s policy is seeded with ``seed + k`` and acts on observation entry
    ``k``. The episode ends when the env truncates or any vehicle's episode ends
    (highway-env's per-agent ``terminated`` after its ``MultiAgentWrapper``: a crash or
    its arrival; the env's own ``terminated`` otherwise), or after ``settings.max_steps``.
    A vehicle's return sums its own rewards (``info["agents_rewards"]``, highway-env's
    per-agent rewards, where the env gives them; else the env's reward).

    Args:
        settings: env, policy (one of :data:`MULTI_AGENT_POLICIES`) and configuration.
        seed: the episode seed (the same in both arms: the same traffic).
        mode: ``"radar"`` (the RadarEgo env; every vehicle's cycles recorded) or
            ``"truth"`` (the base env, each entry written from the vehicle's true motion).
        frame_callback: optional ``f(env, info)`` after reset and each step.
        render_mode: passed to the env.

    Raises:
        ValueError: a policy that is not one of :data:`MULTI_AGENT_POLICIES`, an unknown
            arm, or an env that is not multi-agent.
    """
    from radar_ego_env.envs.vehicle_classes import guard_for_config

    _check(settings, mode)
    with guard_for_config(settings.config):  # highway-env's intersection IDM parameters
        return _run(settings, int(seed), mode, frame_callback, render_mode)


def _run(
    settings: RunSettings, seed: int, mode: str, frame_callback: Any, render_mode: str | None
) -> tuple[EpisodeRecord, ...]:
    env = make_env(settings, mode, render_mode=render_mode)
    start = time.perf_counter()
    try:
        observation, info = env.reset(seed=seed)
        if not isinstance(info.get("control"), tuple):
            raise ValueError(f"{settings.env_id} is not a multi-agent env (no tuple of vehicles)")
        count = len(info["control"])
        policies = [make_policy(settings.policy) for _ in range(count)]
        for k, policy in enumerate(policies):
            policy.reset(_agent_view(env, k), seed + k)
        records = [EpisodeRecord(seed=seed, mode=mode) for _ in range(count)]
        rows: list[list[dict[str, Any]]] = [[] for _ in range(count)]
        control: list[dict[str, list[float]]] = [{} for _ in range(count)]
        if mode == "radar":
            _record_cycles(info, rows, records)
        if frame_callback is not None:
            frame_callback(env, info)
        done = False
        while not done:
            action = tuple(p.act(entry) for p, entry in zip(policies, observation, strict=True))
            observation, reward, terminated, truncated, info = env.step(action)
            rewards = _per_vehicle(info.get("agents_rewards", reward), count)
            vehicles = env.unwrapped.controlled_vehicles
            for k, record in enumerate(records):
                record.episode_return += float(rewards[k])
                record.steps += 1
                record.collided = record.collided or bool(vehicles[k].crashed)
                for key, value in info["control"][k].items():
                    control[k].setdefault(key, []).append(float(value))
            if mode == "radar":
                _record_cycles(info, rows, records)
            if frame_callback is not None:
                frame_callback(env, info)
            ended = any(terminated) if isinstance(terminated, tuple) else bool(terminated)
            done = ended or bool(truncated)
            if ended and not truncated:  # which vehicles the env ended off the road
                for k, record in enumerate(records):
                    record.ended_offroad = not bool(info["control"][k].get("on_road", 1.0))
            if settings.max_steps is not None and records[0].steps >= settings.max_steps:
                done = True
        for k, record in enumerate(records):
            record.control = control_metrics_of(_agent_view(env, k), policies[k], control[k])
    finally:
        env.close()
    seconds = time.perf_counter() - start
    for k, record in enumerate(records):
        record.seconds = seconds
        speeds = control[k].get("speed", [])
        record.mean_speed = float(np.mean(speeds)) if speeds else float("nan")
        fill_cycles(record, rows[k])
    return tuple(records)


def _per_vehicle(value: Any, count: int) -> tuple[float, ...]:
    if isinstance(value, tuple | list) and len(value) == count:
        return tuple(float(v) for v in value)
    return (float(value),) * count


def _record_cycles(
    info: dict[str, Any], rows: list[list[dict[str, Any]]], records: list[EpisodeRecord]
) -> None:
    for k, (motion, radar) in enumerate(zip(info["ego_motion"], info["radar"], strict=True)):
        rows[k].extend(cycles_from_info({"ego_motion": motion, "radar": radar}))
        if not records[k].ego_mode:
            records[k].ego_mode = str(motion.get("mode", ""))


def _mean(values: Sequence[float]) -> float:
    arr = np.asarray(values, dtype=float)
    arr = arr[np.isfinite(arr)]
    return float(np.mean(arr)) if arr.size else float("nan")


#: Control metrics that pool as the worst vehicle's (a duration, not an average).
_POOLED_MAX: tuple[str, ...] = ("offroad_longest",)


def pooled_record(records: Sequence[EpisodeRecord]) -> EpisodeRecord:
    """The vehicles of one episode in one arm as one record: the episode is the unit.

    The vehicles of an episode share its traffic and seed, so they are not independent
    samples; the paired statistics take one value per episode. Continuous quantities
    (return, mean speed, every control metric) are the mean over the vehicles (NaN
    vehicles left out; ``offroad_longest`` the longest), events are the episode's if any
    vehicle has them (``collided``, ``ended_offroad``; as highway-env ends a multi-agent
    episode when any controlled vehicle crashes). No radar cycles: the estimation metrics
    pool the vehicles' own records (:func:`multi_agent_metrics`).

    Raises:
        ValueError: no records, or records of different seeds or arms.
    """
    records = list(records)
    if not records or len({(r.seed, r.mode) for r in records}) != 1:
        raise ValueError("pooled_record takes the vehicles of one episode in one arm")
    keys = sorted({key for r in records for key in r.control})
    control = {
        key: (max if key in _POOLED_MAX else _mean)(
            [float(r.control.get(key, float("nan"))) for r in records]
        )
        for key in keys
    }
    return EpisodeRecord(
        seed=records[0].seed,
        mode=records[0].mode,
        episode_return=_mean([r.episode_return for r in records]),
        collided=any(r.collided for r in records),
        mean_speed=_mean([r.mean_speed for r in records]),
        steps=max(r.steps for r in records),
        seconds=max(r.seconds for r in records),
        ego_mode=records[0].ego_mode,
        ended_offroad=any(r.ended_offroad for r in records),
        control=control,
    )


def multi_agent_metrics(records: list[EpisodeRecord] | tuple[EpisodeRecord, ...]) -> dict:
    """``{"vehicles": [metrics of each vehicle], "pooled": metrics over all vehicles}`` of
    one episode's records (one per vehicle, radar arm); each the driving
    (:func:`run_metrics`) and estimation (:func:`radar_metrics`) metrics the single-agent
    ``metrics.json`` reports. Pooled: the estimation metrics over every vehicle's cycles,
    the driving metrics of :func:`pooled_record`."""
    records = list(records)
    return {
        "vehicles": [{**run_metrics([r]), **radar_metrics([r])} for r in records],
        "pooled": {**run_metrics([pooled_record(records)]), **radar_metrics(records)},
    }
