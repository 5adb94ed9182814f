"""highway-env's racetrack reward (lane centring) for training a lane-keeping agent anywhere.

highway-env's highway reward (speed, right lane, collisions, times on road) does not reward
holding the lane centre: an agent trained on it stays on the road 1.1 m from the centre
(docs/agents.md). :class:`LaneCentringReward` replaces it by the reward highway-env gives
its own continuous lane-keeping task, ``racetrack-v0`` (``RacetrackEnv._reward`` with its
default config), computed from the ego's lane offset
(:func:`~radar_ego_env.highway.probe_step`)::

    r = lmap(1 / (1 + 4 e^2) - 0.3 |a| - crashed, [-1, 1], [0, 1]) * on_road

with ``e`` m the lateral offset from the lane centre and ``a`` the action in [-1, 1].
Only the training reward changes: ``radar-ego evaluate`` reports the scenario's own
``episode_return`` and the driving metrics.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["LaneCentringReward"]

LANE_CENTRING_COST = 4.0
"""1/m^2, racetrack-v0's ``lane_centering_cost``."""
ACTION_REWARD = -0.3
"""racetrack-v0's ``action_reward`` (per unit norm of the action)."""
COLLISION_REWARD = -1.0
"""racetrack-v0's ``collision_reward``."""


class LaneCentringReward(gym.Wrapper):
    """The env's reward replaced by highway-env's racetrack reward (module docstring)."""

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step; the reward from the ego's lane offset, the action and a collision."""
        from radar_ego_env import highway

        obs, _, terminated, truncated, info = self.env.step(action)
        probe = highway.probe_step(self.env)
        centring = 1.0 / (1.0 + LANE_CENTRING_COST * float(probe["lateral_offset"]) ** 2)
        raw = (
            centring
            + ACTION_REWARD * float(np.linalg.norm(np.asarray(action, dtype=float)))
            + COLLISION_REWARD * float(bool(info.get("crashed", False)))
        )
        reward = (raw - COLLISION_REWARD) / (1.0 - COLLISION_REWARD) * float(probe["on_road"])
        return obs, float(reward), terminated, truncated, info
