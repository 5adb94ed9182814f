"""Checks a command runs before any work: the highway-env ``config`` and the env settings.

highway-env accepts any ``config`` value and fails only when it uses it (``"duration":
"ten"`` raises a ``TypeError`` at the first step, after an episode's work), and a bad
``radar=`` / ``faults=`` value can surface as a ``TypeError`` from deep inside the env
creator. :func:`validate_config` compares every key with the base env's
``default_config()`` (unknown keys and wrong types are a ``ValueError`` naming the key);
:func:`check_env` builds the env once (cheap: no reset) and turns what goes wrong into a
one-line ``ValueError``.

Example:
    >>> validate_config("RadarEgo/highway-fast-v0", {"duration": 10, "vehicles_count": 5})
    >>> validate_config("RadarEgo/highway-fast-v0", {"duration": "ten"})
    Traceback (most recent call last):
    ...
    ValueError: config 'duration' must be a number (highway-fast-v0's default is 30), got 'ten'
"""

from __future__ import annotations

import difflib
import numbers
from collections.abc import Mapping
from typing import Any

__all__ = ["base_default_config", "check_env", "validate_config"]

_POSITIVE = ("duration", "simulation_frequency", "policy_frequency", "screen_width",
             "screen_height", "scaling", "lanes_count")  # fmt: skip
_NON_NEGATIVE = ("vehicles_count", "controlled_vehicles")


def _base_id(env_id: str) -> str:
    import gymnasium as gym

    from radar_ego_env.evaluation.loop.rollout import validate_env_id

    full = validate_env_id(env_id)
    return str(gym.spec(full).kwargs.get("base_id", full.split("/", 1)[-1]))


def base_default_config(env_id: str) -> dict[str, Any]:
    """``default_config()`` of the highway-env class behind ``env_id`` (RadarEgo or base id)."""
    import gymnasium as gym
    from gymnasium.envs.registration import load_env_creator

    from radar_ego_env import highway

    highway.register_base_ids()

    entry = gym.spec(_base_id(env_id)).entry_point
    creator = load_env_creator(entry) if isinstance(entry, str) else entry
    default = getattr(creator, "default_config", None)
    return dict(default()) if callable(default) else {}


def _kind(value: Any) -> str | None:
    if isinstance(value, bool):
        return "a bool"
    if isinstance(value, numbers.Real):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, Mapping):
        return "a JSON object"
    if isinstance(value, list | tuple):
        return "a list"
    return None


def validate_config(env_id: str, config: Mapping[str, Any] | None) -> None:
    """Check a highway-env ``config`` against the base env's ``default_config()``.

    Every key must be one the env knows; a value must have the kind of its default (a
    number, a bool, a string, a list, a JSON object; a default of ``None`` takes
    anything); durations, frequencies and screen sizes must be positive, vehicle counts
    non-negative.

    Raises:
        ValueError: naming the first bad key, its value and what is allowed.
    """
    if not config:
        return
    defaults = base_default_config(env_id)
    name = _base_id(env_id)
    if not defaults:
        return
    for key, value in config.items():
        if key not in defaults:
            close = difflib.get_close_matches(str(key), list(defaults), n=3)
            hint = (
                f"did you mean {' or '.join(map(repr, close))}?"
                if close
                else f"valid: {', '.join(sorted(defaults))}"
            )
            raise ValueError(f"unknown config key {key!r} for {name}; {hint}")
        default = defaults[key]
        expected, got = _kind(default), _kind(value)
        if expected is not None and value is not None and got != expected:
            raise ValueError(
                f"config {key!r} must be {expected} ({name}'s default is {default!r}), "
                f"got {value!r}"
            )
        if got == "a number" and key in _POSITIVE and not value > 0:
            raise ValueError(f"config {key!r} must be positive, got {value!r}")
        if got == "a number" and key in _NON_NEGATIVE and not value >= 0:
            raise ValueError(f"config {key!r} must be non-negative, got {value!r}")


def check_env(
    env_id: str,
    config: Mapping[str, Any] | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
) -> str:
    """Validate ``config`` and build the env once, so bad settings fail before any episode.

    Args:
        env_id: RadarEgo or base id.
        config: highway-env ``config``.
        env_kwargs: ``radar=``, ``estimator=``, ``ego_motion=``, ``faults=`` settings.

    Returns:
        The RadarEgo id.

    Raises:
        ValueError: an unknown id, a bad ``config`` value, or the env constructor's
            ``ValueError`` / ``TypeError`` (as one line).
    """
    import gymnasium as gym

    from radar_ego_env.evaluation.loop.rollout import validate_env_id

    full = validate_env_id(env_id)
    validate_config(full, config)
    kwargs = dict(env_kwargs or {})
    if config is not None:
        kwargs["config"] = dict(config)
    try:
        env = gym.make(full, **kwargs)
    except (ValueError, TypeError) as err:
        cause = err.__cause__ if isinstance(err.__cause__, ValueError | TypeError) else err
        message = str(cause).split(" was raised from the environment creator")[0]
        given = ", ".join(f"{k}={v!r}" for k, v in (env_kwargs or {}).items())
        where = f" (settings: {given})" if given and isinstance(cause, TypeError) else ""
        raise ValueError(f"bad env settings for {full}: {message}{where}") from None
    env.close()
    return full
