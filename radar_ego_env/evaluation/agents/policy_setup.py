"""What a built-in continuous-action policy needs from the env, applied before an evaluation.

``radar-ego evaluate --policy pilot`` (and :func:`~radar_ego_env.evaluation.evaluate`)
configure the env for the policy with :func:`configure_for_policy`: the pilot gets
``ContinuousAction`` and its ``Kinematics`` features
(:func:`~radar_ego_env.evaluation.agents.controllers.pilot_env_config`) and the body-frame
ego-motion features ``yaw_rate, vx_body, vy_body, slip_angle`` (the radar run the
estimate, the truth run the truth); ``lane-keeping`` drives ``lane-keeping-v0`` as it is.
:func:`check_policy_supports` drives one step before any work and turns what highway-env
cannot do into one line (e.g. two-way-v0 with ``ContinuousAction``; merge and roundabout,
whose reward does ``action in [0, 2]`` on the action array, are built through
:func:`radar_ego_env.highway.make_base_env`, which fixes that on the instance).
:func:`policy_env_summary` is what ``run.json`` records.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.rollout import RunSettings, base_env_id, make_env
from radar_ego_env.kinematics import BODY_FEATURES

__all__ = [
    "PILOT_SCENARIOS",
    "check_policy_supports",
    "configure_for_policy",
    "policy_env_summary",
    "prepare_policy",
]

PILOT_SCENARIOS = (
    "highway-v0",
    "highway-fast-v0",
    "exit-v1",
    "merge-v1",
    "racetrack-v1",
)
"""Scenarios the pilot is known to drive (docs/controllers.md; on roundabout-v1 it runs but,
with no yielding at the entry, collides); others are probed."""


def configure_for_policy(settings: RunSettings) -> RunSettings:
    """``settings`` with the env configured for its policy (unchanged for other policies).

    * ``pilot``: ``config`` = :func:`~radar_ego_env.evaluation.agents.controllers.pilot_env_config`
      over the given config; ``ego_motion["extra_features"]`` gets ``yaw_rate, vx_body,
      vy_body, slip_angle`` appended (kept if already there). Idempotent.
    * ``lane-keeping``: unchanged (``lane-keeping-v0``'s own ``ContinuousAction`` and
      ``state`` observation); :func:`check_policy_supports` checks the scenario.
    """
    if settings.policy != "pilot":
        return settings
    from radar_ego_env.evaluation.agents.controllers import pilot_env_config

    ego_motion = dict(settings.ego_motion or {})
    features = ego_motion.get("extra_features") or []
    features = [features] if isinstance(features, str) else list(features)
    features += [name for name in BODY_FEATURES if name not in features]
    ego_motion["extra_features"] = features
    return replace(settings, config=pilot_env_config(settings.config), ego_motion=ego_motion)


def check_policy_supports(settings: RunSettings, policy: Any = None) -> None:
    """Build the truth env, reset and drive one neutral step: fail early with one line.

    For ``pilot`` and ``lane-keeping`` checks the action and observation the policy needs;
    for a ``model.zip`` that the env's observation has the layout the model was trained on
    (a model trained with other ``--config`` / ``--ego-motion`` fails here, not in the first
    episode). Other policies act through the scenario's own action type.

    ``policy``: the policy already built from ``settings.policy`` (a ``model.zip`` is then
    not loaded again).

    Raises:
        ValueError: the scenario cannot run the policy, saying which scenarios it drives.
    """
    if str(settings.policy).endswith(".zip"):
        _check_model_fits(settings, policy)
        return
    if settings.policy not in ("pilot", "lane-keeping"):
        return
    scenario = base_env_id(settings.env_id)
    env = None
    try:
        env = make_env(settings, "truth")  # highway-env's constructor resets already
        obs, _ = env.reset(seed=0)
        lane_keeping_obs = isinstance(obs, dict) and {"state", "reference_state"} <= set(obs)
        if settings.policy == "pilot" or lane_keeping_obs:
            env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))
    except Exception as err:  # highway-env's own failure (numpy's is a ValueError too)
        raise ValueError(
            f"--policy {settings.policy} cannot drive {scenario}: highway-env fails with "
            f"ContinuousAction there ({type(err).__name__}: {err}); the pilot drives "
            f"{', '.join(PILOT_SCENARIOS)} (docs/controllers.md)"
        ) from None
    finally:
        if env is not None:
            env.close()
    if settings.policy == "lane-keeping" and not lane_keeping_obs:
        raise ValueError(
            f"--policy lane-keeping drives lane-keeping-v0 (its 'state' and "
            f"'reference_state' observation); {scenario} has none"
        )


def prepare_policy(settings: RunSettings) -> RunSettings:
    """Build the policy once, configure the env for it and drive one step: the checked
    settings (what :func:`~radar_ego_env.evaluation.runtime.setup.prepare_run` does for
    the policy, and ``evaluate`` given plain settings).

    Raises:
        ValueError: an unknown policy, a missing or unloadable ``model.zip``, a scenario
            that cannot run the policy (one line).
    """
    from radar_ego_env.evaluation.agents.policies import make_policy

    # an unknown name, a missing model.zip (loaded once), a target speed it cannot hold
    policy = make_policy(settings.policy, target_speed=settings.target_speed)
    settings = configure_for_policy(settings)  # pilot: ContinuousAction and its features
    check_policy_supports(settings, policy)
    return settings


def _check_model_fits(settings: RunSettings, policy: Any = None) -> None:
    from radar_ego_env.evaluation.agents.policies import make_policy

    policy = make_policy(settings.policy) if policy is None else policy
    env = make_env(settings, "truth")
    try:
        env.reset(seed=0)
        policy.reset(env, 0)  # SB3Policy: the model's observation layout against the env's
    finally:
        env.close()


def _extra_features(ego_motion: Any) -> list[Any]:
    """The extra features of ``ego_motion=``: one list, or one per controlled vehicle."""
    if isinstance(ego_motion, list | tuple):
        return [_extra_features(entry) for entry in ego_motion]
    return list((ego_motion or {}).get("extra_features") or [])


def policy_env_summary(settings: RunSettings) -> dict[str, Any]:
    """What the policy drives with, for ``run.json``: action and observation settings."""
    config = settings.config or {}
    return {
        "policy": settings.policy,
        "action": config.get("action", "scenario default"),
        "observation": config.get("observation", "scenario default"),
        "policy_frequency": config.get("policy_frequency", "scenario default"),
        "extra_features": _extra_features(settings.ego_motion),
        "truth_run": "base env + TrueEgoMotionObservation (same writer and extra features, "
        "true motion)",
    }
