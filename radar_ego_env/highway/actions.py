"""Building a highway-env env whose scenario reward assumes meta actions, with continuous ones.

Why merge and roundabout fail with ``ContinuousAction`` (highway-env 1.12):
``MergeEnv._rewards`` and ``RoundaboutEnv._rewards`` compute ``"lane_change_reward":
action in [0, 2]`` (0 and 2 are ``DiscreteMetaAction``'s ``LANE_LEFT`` and
``LANE_RIGHT``). With a continuous action, ``action`` is an array ``[acceleration,
steering]``; ``list.__contains__`` compares it with ``0`` elementwise and asks the truth
of a 2-element boolean array: ``ValueError: The truth value of an array with more than one
element is ambiguous``. ``AbstractEnv.reset`` already calls ``_rewards`` (through ``_info``
with ``action_space.sample()``), and highway-env resets in its constructor, so
``gym.make("merge-v1", config={"action": {"type": "ContinuousAction"}})`` fails before the
first step. Nothing else in those scenarios needs a meta action: the ego is then a plain
kinematic ``Vehicle``, which drives, collides and is observed as on any other road (the
roundabout's ``plan_route_to`` is skipped by highway-env itself for such a vehicle).

The fix, for these classes only and only when the configured action is not a meta action:
:func:`make_base_env` builds the env with the scenario's own action (so the constructor's
reset works), puts :class:`MetaFreeRewards` on that *instance* as ``_rewards`` (no class of
highway-env is changed; the object pickles and deep-copies with the env, like
:class:`~radar_ego_env.highway.hook.SubstepHook`), then configures the requested action
and resets. :class:`MetaFreeRewards` calls the class's own ``_rewards`` with ``action=None``
when the action is an array: ``lane_change_reward`` is then 0 (a continuous action is no
lane-change *decision*), every other term is highway-env's. What stays highway-env's own:
the roundabout's ``high_speed_reward`` is ``MDPVehicle.get_speed_index`` of the ego, which
for a non-MDP vehicle uses ``MDPVehicle``'s default target speeds (20, 25, 30 m/s), so it
is 0 below 22.5 m/s.

Example:
    >>> env = make_base_env("merge-v1", config={"action": {"type": "ContinuousAction"}})
    >>> obs, info = env.reset(seed=0)
    >>> info["rewards"]["lane_change_reward"]
    False
    >>> isinstance(env.unwrapped._rewards, MetaFreeRewards)
    True
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["META_ACTION_REWARDS", "MetaFreeRewards", "make_base_env", "needs_meta_free_rewards"]

#: highway-env classes whose own ``_rewards`` reads the action as a meta-action index.
META_ACTION_REWARDS: tuple[str, ...] = (
    "highway_env.envs.merge_env:MergeEnv",
    "highway_env.envs.roundabout_env:RoundaboutEnv",
)

_META_ACTION_TYPES = ("DiscreteMetaAction",)
_REWARDS = "_rewards"  # highway-env's AbstractEnv method (reset's _info and step call it)


def _classes() -> tuple[type, ...]:
    found = []
    for path in META_ACTION_REWARDS:
        module, name = path.split(":")
        try:
            found.append(getattr(importlib.import_module(module), name))
        except (ImportError, AttributeError):  # a release without it: nothing to fix
            continue
    return tuple(found)


def _defining_class(cls: type, name: str) -> type | None:
    return next((klass for klass in cls.__mro__ if name in vars(klass)), None)


def _env_class(env_id: str) -> type | None:
    try:
        entry_point = gym.spec(env_id).entry_point
    except gym.error.Error:
        return None
    if not isinstance(entry_point, str):
        return entry_point if isinstance(entry_point, type) else None
    module, _, name = entry_point.partition(":")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError):
        return None


def _action_type(config: Any) -> str | None:
    action = config.get("action") if isinstance(config, dict) else None
    kind = action.get("type") if isinstance(action, dict) else None
    return kind.rsplit(".", 1)[-1] if isinstance(kind, str) else None


def needs_meta_free_rewards(env_id: str, config: dict[str, Any] | None) -> bool:
    """Whether ``env_id`` with ``config`` needs :func:`make_base_env`'s fix.

    True when the env's ``_rewards`` is one of :data:`META_ACTION_REWARDS` (not overridden
    by a subclass) and ``config["action"]["type"]`` is given and not a meta action.
    """
    kind = _action_type(config)
    if kind is None or kind in _META_ACTION_TYPES:
        return False
    cls = _env_class(env_id)
    return cls is not None and _defining_class(cls, "_rewards") in _classes()


class MetaFreeRewards:
    """``_rewards`` of one env instance: the class's own, with no meta action for arrays.

    Args:
        env: the highway-env env (unwrapped).
    """

    def __init__(self, env: Any) -> None:
        self.env = env

    def __call__(self, action: Any) -> dict[str, float]:
        if action is not None and np.ndim(action) > 0:  # continuous: no lane-change decision
            action = None
        return type(self.env)._rewards(self.env, action)


def make_base_env(env_id: str, **kwargs: Any) -> gym.Env:
    """``gym.make(env_id, **kwargs)``, also for merge / roundabout with continuous actions.

    When :func:`needs_meta_free_rewards` holds, the env is built with the scenario's own
    action, given :class:`MetaFreeRewards` as its instance's ``_rewards``, configured with
    the requested action and reset (see the module docstring); otherwise this is exactly
    ``gym.make``.
    """
    config = kwargs.get("config")
    if not needs_meta_free_rewards(env_id, config):
        return gym.make(env_id, **kwargs)
    action = config["action"]
    first = {key: value for key, value in config.items() if key != "action"}
    env = gym.make(env_id, **{**kwargs, "config": first})
    base = env.unwrapped
    # the one method of a highway-env object this package replaces, on this instance only
    # (docs/architecture.md, "The adapter")
    setattr(base, _REWARDS, MetaFreeRewards(base))
    base.configure({"action": action})
    env.reset()  # the requested action type, its ego vehicle class and spaces
    return env
