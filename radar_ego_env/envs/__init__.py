"""Gymnasium environments: ``RadarEgo/<base id>`` for every highway-env scenario
(single-agent, and multi-agent with radars on every controlled vehicle).

Importing :mod:`radar_ego_env` registers them (see :func:`register_envs`); the list is
discovered from gymnasium's registry (:func:`base_env_ids`).
"""

from __future__ import annotations

from radar_ego_env.envs.registration import (
    ENV_NAMESPACE,
    base_env_ids,
    discover_base_env_ids,
    discover_multi_agent_ids,
    make_radar_ego_env,
    multi_agent_env_ids,
    radar_ego_id,
    register_envs,
)

__all__ = [
    "ENV_NAMESPACE",
    "base_env_ids",
    "discover_base_env_ids",
    "discover_multi_agent_ids",
    "make_radar_ego_env",
    "multi_agent_env_ids",
    "radar_ego_id",
    "register_envs",
]
