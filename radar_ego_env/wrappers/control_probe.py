"""Publish the ego's per-step control quantities in ``info["control"]`` (for the evaluation)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from radar_ego_env import highway
from radar_ego_env.highway.multi_agent import controlled_vehicle_views, is_multi_agent

__all__ = ["ControlProbe"]


class ControlProbe(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add ``info["control"]``: the ego's true control quantities after reset and each step.

    The keys are ``highway.PROBE_KEYS`` (``lateral_offset`` m from the lane centre,
    ``heading_offset`` rad, ``on_road`` 0/1, ``speed`` m/s, ``steering`` rad,
    ``acceleration`` m/s^2, ``lead_gap`` m and ``lead_speed`` m/s, NaN without a lead;
    see :func:`radar_ego_env.highway.probe.probe_step`): the ground truth the control
    metrics of :mod:`radar_ego_env.evaluation.metrics.control` are computed from. It
    reads the simulation and changes nothing else; works on the base env and on a
    ``RadarEgo`` env alike. On a multi-agent env (a ``MultiAgentObservation``)
    ``info["control"]`` is a tuple of these dicts, one per controlled vehicle in the env's
    order (like highway-env's ``info["agents_rewards"]``).

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import ControlProbe
        >>> env = ControlProbe(gym.make("highway-fast-v0", config={"vehicles_count": 5}))
        >>> obs, info = env.reset(seed=0)
        >>> round(info["control"]["speed"], 1)
        25.0

    Change logs:
        v0.1.0: initial version.
        v0.2.0: one dict per controlled vehicle on a multi-agent env.
    """

    def __init__(self, env: gym.Env) -> None:
        """Wrap a highway-env env (any wrapper stack around one)."""
        gym.utils.RecordConstructorArgs.__init__(self)
        gym.Wrapper.__init__(self, env)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset and probe."""
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "control": self._probe()}

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step and probe."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, {**info, "control": self._probe()}

    def _probe(self) -> dict[str, float] | tuple[dict[str, float], ...]:
        if is_multi_agent(self.env):
            return tuple(highway.probe_step(view) for view in controlled_vehicle_views(self.env))
        return highway.probe_step(self.env)
