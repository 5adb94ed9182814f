"""The envs ``radar-ego train`` learns on: the radar estimate or the truth, one layout.

``observation="radar"`` trains on ``RadarEgo/<id>`` (the radar ego-motion estimate in the
observation); ``observation="truth"`` on the base highway-env env wrapped in
:class:`~radar_ego_env.wrappers.TrueEgoMotionObservation` (the same writer and extra
features, fed the true motion). Both are built exactly as ``radar-ego evaluate`` builds
its radar and truth runs (:func:`~radar_ego_env.evaluation.loop.rollout.make_env`), so one
policy has the same observation and action spaces on either and can be evaluated on both.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import gymnasium as gym

from radar_ego_env.evaluation.agents.sb3 import DROPOUT_FILL
from radar_ego_env.evaluation.loop.rollout import RunSettings, base_env_id, make_env

__all__ = [
    "ENV_SETTINGS",
    "OBSERVATIONS",
    "check_training_env",
    "env_factory",
    "observation_source",
    "training_settings",
]

OBSERVATIONS: tuple[str, ...] = ("radar", "truth", "blind")
"""What a trained agent observes: the radar estimate (default), the true motion, or its own
model's (blind: :class:`~radar_ego_env.evaluation.agents.blind.OwnModelOdometry`)."""

ENV_SETTINGS: tuple[str, ...] = ("radar", "estimator", "ego_motion", "faults")
"""The ``env_kwargs`` keys :func:`training_settings` accepts (the RadarEgo settings)."""

# the action spaces each algorithm can drive (stable-baselines3's own restrictions)
_ACTIONS: dict[str, tuple[type[gym.Space], ...]] = {
    "ppo": (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete),
    "sac": (gym.spaces.Box,),
    "dqn": (gym.spaces.Discrete,),
}


def validate_observation(observation: str) -> str:
    """Return ``observation`` if it is ``"radar"``, ``"truth"`` or ``"blind"``.

    Raises:
        ValueError: anything else, in one line.
    """
    if observation not in OBSERVATIONS:
        raise ValueError(
            f"unknown observation {observation!r}; use one of {', '.join(OBSERVATIONS)}"
        )
    return observation


def training_settings(
    env_id: str,
    config: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    conditions: Sequence[str] = (),
) -> RunSettings:
    """The :class:`RunSettings` of the training envs (``env_kwargs`` as for ``train``;
    ``conditions``: driving-condition presets, :mod:`~radar_ego_env.evaluation.conditions`).

    Raises:
        ValueError: an ``env_kwargs`` key other than :data:`ENV_SETTINGS`, an unknown preset.
    """
    from radar_ego_env.evaluation.conditions import parse_conditions

    kwargs = dict(env_kwargs or {})
    unknown = sorted(set(kwargs) - set(ENV_SETTINGS))
    if unknown:
        raise ValueError(
            f"unsupported env_kwargs {', '.join(map(repr, unknown))}; "
            f"train takes {', '.join(ENV_SETTINGS)}"
        )
    return RunSettings(
        env_id=env_id,
        policy="training",
        config=None if config is None else dict(config),
        conditions=parse_conditions(conditions),
        **{name: None if kwargs.get(name) is None else dict(kwargs[name]) for name in kwargs},
    )


REWARDS: tuple[str, ...] = ("scenario", "lane-centring", "lane-centring-comfort")
"""Training rewards: the scenario's own, highway-env's racetrack lane-centring reward
(:class:`~radar_ego_env.evaluation.training.rewards.LaneCentringReward`), or that with
ISO 11270's lateral-jerk cost (``ComfortLaneCentringReward``)."""


def env_factory(
    settings: RunSettings, observation: str, reward: str = "scenario"
) -> Callable[[], gym.Env]:
    """A picklable-free callable building one training env (for ``make_vec_env``); with
    driving conditions a lane-camera dropout reads ``DROPOUT_FILL`` (0); ``reward`` one of
    :data:`REWARDS`."""
    mode = validate_observation(observation)
    if reward not in REWARDS:
        raise ValueError(f"unknown reward {reward!r}; use one of {', '.join(REWARDS)}")

    def make() -> gym.Env:
        env = make_env(settings, mode)
        if settings.conditions:
            env.dropout_fill = DROPOUT_FILL
        if reward == "lane-centring":
            from radar_ego_env.evaluation.training.rewards import LaneCentringReward

            env = LaneCentringReward(env)
        elif reward == "lane-centring-comfort":
            from radar_ego_env.evaluation.training.rewards import ComfortLaneCentringReward

            env = ComfortLaneCentringReward(env)
        if mode == "blind":  # outermost: the model sees the agent's own command
            from radar_ego_env.evaluation.agents.blind import BlindEgoMotionObservation

            env = BlindEgoMotionObservation(env)
        return env

    return make


def observation_source(settings: RunSettings, observation: str) -> str:
    """One line saying what the agent observes, for ``training.json`` and the CLI."""
    if validate_observation(observation) == "radar":
        return f"RadarEgo/{base_env_id(settings.env_id)}: the radar ego-motion estimate"
    if observation == "blind":
        return (
            f"{base_env_id(settings.env_id)} + BlindEgoMotionObservation: the ego motion and "
            "pose of its own steering commands (kinematic bicycle, wheel-odometry speed)"
        )
    return (
        f"{base_env_id(settings.env_id)} + TrueEgoMotionObservation: the true ego motion, "
        "same features and layout as the radar env (radar, estimator and faults unused)"
    )


def check_training_env(algo: str, settings: RunSettings, observation: str) -> dict[str, Any]:
    """Build one training env (and reset it) and check ``algo`` can act in it.

    Returns:
        ``{"policy_class", "observation_space", "action_space"}``: ``MultiInputPolicy``
        for a dict observation (``lane-keeping-v0``), else ``MlpPolicy``; the spaces as
        text.

    Raises:
        ValueError: one line, e.g. DQN on continuous actions or SAC on discrete ones.
    """
    env = env_factory(settings, observation)()
    try:
        env.reset(seed=0)
        obs_space, action_space = env.observation_space, env.action_space
    finally:
        env.close()
    allowed = _ACTIONS.get(algo)
    if allowed is not None and not isinstance(action_space, allowed):
        kind = "continuous" if isinstance(action_space, gym.spaces.Box) else "discrete"
        fits = [name for name, spaces in _ACTIONS.items() if isinstance(action_space, spaces)]
        raise ValueError(
            f"{algo.upper()} cannot act in {base_env_id(settings.env_id)}: its actions are "
            f"{kind} ({action_space}); use --algo {' or '.join(fits)}"
            + (" or configure ContinuousAction" if algo == "sac" else "")
        )
    return {
        "policy_class": "MultiInputPolicy"
        if isinstance(obs_space, gym.spaces.Dict)
        else "MlpPolicy",
        "observation_space": str(obs_space),
        "action_space": str(action_space),
    }
