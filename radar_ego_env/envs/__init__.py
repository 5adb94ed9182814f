"""Gymnasium environments: ``RadarEgo/<base id>`` for every single-agent highway-env scenario.

Importing :mod:`radar_ego_env` registers them (see :func:`register_envs`).
"""

from __future__ import annotations

from radar_ego_env.envs.registration import (
    BASE_ENV_IDS,
    ENV_NAMESPACE,
    make_radar_ego_env,
    radar_ego_id,
    register_envs,
)

__all__ = ["BASE_ENV_IDS", "ENV_NAMESPACE", "make_radar_ego_env", "radar_ego_id", "register_envs"]
