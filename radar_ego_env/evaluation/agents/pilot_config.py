"""The env configuration the built-in pilot needs, and how it reads the observation's layout.

:func:`pilot_env_config` (the action, observation and policy frequency the
:class:`~radar_ego_env.evaluation.agents.controllers.PilotController` drives with; docs/
controllers.md), :func:`kinematics_layout` (the names of the Kinematics columns, the
wrapper's extra features included) and :func:`ego_motion_mode` (velocity or odometry).
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym

__all__ = [
    "PILOT_ACCELERATION_RANGE",
    "PILOT_FEATURES",
    "PILOT_STEERING_RANGE",
    "ego_motion_mode",
    "kinematics_layout",
    "pilot_env_config",
]

PILOT_FEATURES = [
    *("presence", "x", "y", "vx", "vy", "heading", "cos_h", "sin_h", "lat_off", "ang_off")
]
PILOT_STEERING_RANGE = (-math.pi / 6, math.pi / 6)  # rad: a 20 m roundabout needs ~0.25 rad
PILOT_ACCELERATION_RANGE = (-5.0, 5.0)  # m/s^2 (highway-env's default)


def pilot_env_config(base_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """highway-env config overrides :class:`PilotController` needs, merged over ``base_config``.

    * ``action``: ``ContinuousAction`` with acceleration in [-5, 5] m/s^2 and steering in
      [-pi/6, pi/6] rad (both axes; the pilot decodes the same ranges from the env).
    * ``observation``: ``Kinematics`` with :data:`PILOT_FEATURES` (``lat_off``, ``ang_off``
      are the ego's lane-relative offset and heading), ``absolute=False`` (other rows
      relative to the ego), ``normalize=False`` (the pilot reads metres and m/s exactly),
      ``see_behind=True`` (the rear gap of a lane change), 8 vehicles.
    * ``policy_frequency``: 5 Hz (one decision every 0.2 s; the default 1 Hz lets the
      kinematic car turn 10 x its slip angle per second uncontrolled), lowered to the
      simulation frequency if that is slower.

    Args:
        base_config: the scenario's config dict (not modified); keys the pilot does not
            need pass through.

    Returns:
        A new dict: ``base_config`` with the overrides.
    """
    config = dict(base_config or {})
    observation = dict(config.get("observation") or {})
    observation.update(
        {
            "type": "Kinematics",
            "features": list(PILOT_FEATURES),
            "absolute": False,
            "normalize": False,
            "see_behind": True,
            "vehicles_count": int(observation.get("vehicles_count", 8)),
        }
    )
    config["observation"] = observation
    config["action"] = {
        "type": "ContinuousAction",
        "acceleration_range": list(PILOT_ACCELERATION_RANGE),
        "steering_range": list(PILOT_STEERING_RANGE),
        "longitudinal": True,
        "lateral": True,
    }
    simulation_frequency = int(config.get("simulation_frequency", 15))
    frequency = 5 if simulation_frequency % 5 == 0 else simulation_frequency
    config["policy_frequency"] = min(frequency, simulation_frequency)
    return config


def ego_motion_mode(env: gym.Env) -> str:
    """``"velocity"`` or ``"odometry"``: the ego-motion mode of the observation's writer."""
    try:
        return str(getattr(env.get_wrapper_attr("settings"), "mode", "velocity"))
    except AttributeError:
        return "velocity"


def kinematics_layout(env: gym.Env, width: int) -> tuple[list[str], Any]:
    """Column names of the Kinematics observation (extra columns named by the wrapper)."""
    obs_type = getattr(env.unwrapped, "observation_type", None)
    features = list(getattr(obs_type, "features", None) or [])
    if not features:
        raise ValueError("the pilot needs a Kinematics observation: use pilot_env_config()")
    extra: list[str] = []
    if width > len(features):
        try:
            extra = list(env.get_wrapper_attr("extra_features"))
        except AttributeError:
            extra = []
    names = features + extra
    if len(names) != width:
        raise ValueError(
            f"cannot name the {width} observation columns (features {features}, extra {extra})"
        )
    return names, obs_type
