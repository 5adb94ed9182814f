"""Episodes of a multi-agent scenario on radar odometry: a built-in policy per vehicle.

Every controlled vehicle of a ``RadarEgo/`` env observing a ``MultiAgentObservation``
(docs/multi_agent.md) is driven by its own instance of a built-in policy (``idle``,
``random``, ``controller``), which sees only that vehicle's observation entry (its own
radar estimate) and acts through that vehicle's action type; the radar cycles of each
vehicle are recorded from its entry of ``info["radar"]`` / ``info["ego_motion"]`` into
an :class:`~radar_ego_env.evaluation.loop.rollout.EpisodeRecord` of its own, so the
estimation metrics come per vehicle and pooled over all vehicles
(:func:`multi_agent_metrics`).
"""

from __future__ import annotations

import time
from typing import Any

import gymnasium as gym
import numpy as np

from radar_ego_env.evaluation.agents.policies import make_policy
from radar_ego_env.evaluation.loop.closed_loop import radar_metrics, run_metrics
from radar_ego_env.evaluation.loop.rollout import (
    EpisodeRecord,
    RunSettings,
    cycles_from_info,
    fill_cycles,
    radar_env_id,
)

__all__ = [
    "MULTI_AGENT_POLICIES",
    "is_multi_agent_run",
    "multi_agent_metrics",
    "run_multi_agent_episode",
]

MULTI_AGENT_POLICIES: tuple[str, ...] = ("idle", "random", "controller")
"""Built-in policies that drive each controlled vehicle on its own observation entry."""


def is_multi_agent_run(settings: RunSettings) -> bool:
    """Whether ``settings`` make a multi-agent env (a multi-agent id, or a config with a
    ``MultiAgentObservation``)."""
    from radar_ego_env.envs import multi_agent_env_ids
    from radar_ego_env.evaluation.loop.rollout import base_env_id

    observation = (settings.config or {}).get("observation") or {}
    if "type" in observation:
        return observation["type"] == "MultiAgentObservation"
    return base_env_id(settings.env_id) in multi_agent_env_ids()


def _agent_view(env: gym.Env, index: int) -> Any:
    from radar_ego_env.highway.multi_agent import ControlledVehicleView

    return ControlledVehicleView(env.unwrapped, index)


def run_multi_agent_episode(
    settings: RunSettings,
    seed: int,
    frame_callback: Any = None,
    render_mode: str | None = None,
) -> tuple[EpisodeRecord, ...]:
    """Run one radar episode of a multi-agent env; one record per controlled vehicle.

    Vehicle ``k``'s policy is seeded with ``seed + k`` and acts on observation entry
    ``k``. The episode ends when the env truncates or any vehicle's episode ends
    (highway-env's per-agent ``terminated``: a crash or its arrival), or after
    ``settings.max_steps``.

    Raises:
        ValueError: a policy that is not one of :data:`MULTI_AGENT_POLICIES`, or an env
            that is not multi-agent.
    """
    if settings.policy not in MULTI_AGENT_POLICIES:
        raise ValueError(
            f"--policy {settings.policy} cannot drive a multi-agent scenario: each vehicle "
            f"takes one of {', '.join(MULTI_AGENT_POLICIES)}"
        )
    import radar_ego_env  # noqa: F401  (registers the RadarEgo ids)

    kwargs: dict[str, Any] = {}
    if settings.config is not None:
        kwargs["config"] = dict(settings.config)
    if render_mode is not None:
        kwargs["render_mode"] = render_mode
    for name in ("radar", "estimator", "ego_motion", "faults"):
        value = getattr(settings, name)
        if value is not None:
            kwargs[name] = value
    env = gym.make(radar_env_id(settings.env_id), **kwargs)
    start = time.perf_counter()
    try:
        observation, info = env.reset(seed=int(seed))
        if not isinstance(info.get("ego_motion"), tuple):
            raise ValueError(f"{settings.env_id} is not a multi-agent env (no tuple of estimates)")
        count = len(info["ego_motion"])
        policies = [make_policy(settings.policy) for _ in range(count)]
        for k, policy in enumerate(policies):
            policy.reset(_agent_view(env, k), int(seed) + k)
        records = [EpisodeRecord(seed=int(seed), mode="radar") for _ in range(count)]
        rows: list[list[dict[str, Any]]] = [[] for _ in range(count)]
        speeds: list[list[float]] = [[] for _ in range(count)]
        _record_cycles(info, rows, records)
        if frame_callback is not None:
            frame_callback(env, info)
        done = False
        while not done:
            action = tuple(p.act(entry) for p, entry in zip(policies, observation, strict=True))
            observation, reward, terminated, truncated, info = env.step(action)
            rewards = reward if isinstance(reward, tuple) else (reward,) * count
            vehicles = env.unwrapped.controlled_vehicles
            for k, record in enumerate(records):
                record.episode_return += float(rewards[k])
                record.steps += 1
                record.collided = record.collided or bool(vehicles[k].crashed)
                speeds[k].append(float(vehicles[k].speed))
            _record_cycles(info, rows, records)
            if frame_callback is not None:
                frame_callback(env, info)
            ended = any(terminated) if isinstance(terminated, tuple) else bool(terminated)
            done = ended or bool(truncated)
            if settings.max_steps is not None and records[0].steps >= settings.max_steps:
                done = True
    finally:
        env.close()
    seconds = time.perf_counter() - start
    for k, record in enumerate(records):
        record.seconds = seconds
        record.mean_speed = float(np.mean(speeds[k])) if speeds[k] else float("nan")
        fill_cycles(record, rows[k])
    return tuple(records)


def _record_cycles(
    info: dict[str, Any], rows: list[list[dict[str, Any]]], records: list[EpisodeRecord]
) -> None:
    for k, (motion, radar) in enumerate(zip(info["ego_motion"], info["radar"], strict=True)):
        rows[k].extend(cycles_from_info({"ego_motion": motion, "radar": radar}))
        if not records[k].ego_mode:
            records[k].ego_mode = str(motion.get("mode", ""))


def multi_agent_metrics(records: list[EpisodeRecord] | tuple[EpisodeRecord, ...]) -> dict:
    """``{"vehicles": [metrics of each vehicle], "pooled": metrics over all vehicles}``;
    each the driving (:func:`run_metrics`) and estimation (:func:`radar_metrics`) metrics
    the single-agent ``metrics.json`` reports. ``records`` is one record per vehicle of
    one episode, or per vehicle per episode in any order (pooled: all of them; per
    vehicle: by position modulo the vehicle count is the caller's to group)."""
    records = list(records)
    return {
        "vehicles": [{**run_metrics([r]), **radar_metrics([r])} for r in records],
        "pooled": {**run_metrics(records), **radar_metrics(records)},
    }
