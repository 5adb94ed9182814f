"""highway-env's racetrack reward (lane centring) for training a lane-keeping agent anywhere.

highway-env's highway reward (speed, right lane, collisions, times on road) does not reward
holding the lane centre: an agent trained on it stays on the road 1.1 m from the centre
(docs/agents.md). :class:`LaneCentringReward` replaces it by the reward highway-env gives
its own continuous lane-keeping task, ``racetrack-v0`` (``RacetrackEnv._reward`` with its
default config), computed from the ego's lane offset
(:func:`~radar_ego_env.highway.probe_step`)::

    r = lmap(1 / (1 + 4 e^2) - 0.3 |a| - crashed, [-1, 1], [0, 1]) * on_road

with ``e`` m the lateral offset from the lane centre and ``a`` the action in [-1, 1].
The racetrack reward does not punish a change of the command: agents trained on it steer
bang-bang at the policy rate (lateral jerk 50-170 m/s^3 against the pilot's 0.6).
:class:`ComfortLaneCentringReward` adds the lane-keeping comfort limit of ISO 11270
(lateral jerk 5 m/s^3) as a cost::

    r = lmap(1 / (1 + 4 e^2) - 0.3 |a| - (j / 5 m/s^3)^2 - crashed, [-2, 1], [0, 1]) * on_road

with ``j`` m/s^3 the lateral jerk of the applied steering over the policy step (the
kinematic bicycle's ``v^2 sin(beta) / (L / 2)`` differenced, as ``evaluate``'s
``lateral_jerk_rms``): a step at ISO 11270's jerk limit costs as much as perfect centring
earns. ``e`` is the offset from the centre of the lane the car started in (the lane it is
to keep), not of the closest one: with the closest lane a drift into the next lane costs
nothing once it is crossed, and agents trained so wander across the lanes to the road's
edge. Only the training reward changes: ``radar-ego evaluate`` reports the scenario's own
``episode_return`` and the driving metrics.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["ComfortLaneCentringReward", "LaneCentringReward"]

LANE_CENTRING_COST = 4.0
"""1/m^2, racetrack-v0's ``lane_centering_cost``."""
ACTION_REWARD = -0.3
"""racetrack-v0's ``action_reward`` (per unit norm of the action)."""
COLLISION_REWARD = -1.0
"""racetrack-v0's ``collision_reward``."""


ISO_11270_LATERAL_JERK = 5.0
"""m/s^3, ISO 11270's limit of the lateral jerk a lane-keeping system may cause."""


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


class ComfortLaneCentringReward(gym.Wrapper):
    """The racetrack reward with ISO 11270's lateral-jerk cost (module docstring)."""

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset; the jerk of the first step is measured from the steering at reset."""
        from radar_ego_env import highway

        obs, info = self.env.reset(**kwargs)
        self._lateral_acceleration = _lateral_acceleration(highway.probe_step(self.env))
        self._lane = highway.current_lane(self.env)  # the lane to keep
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step; the reward from the lane offset, the action, the jerk and a collision."""
        from radar_ego_env import highway

        obs, _, terminated, truncated, info = self.env.step(action)
        probe = highway.probe_step(self.env)
        lateral_acceleration = _lateral_acceleration(probe)
        dt = 1.0 / float(self.env.unwrapped.config["policy_frequency"])
        jerk = (lateral_acceleration - self._lateral_acceleration) / dt
        self._lateral_acceleration = lateral_acceleration
        offset = highway.lateral_offset_from(self.env, self._lane)
        centring = 1.0 / (1.0 + LANE_CENTRING_COST * offset**2)
        raw = (
            centring
            + ACTION_REWARD * float(np.linalg.norm(np.asarray(action, dtype=float)))
            - (jerk / ISO_11270_LATERAL_JERK) ** 2
            + COLLISION_REWARD * float(bool(info.get("crashed", False)))
        )
        low = COLLISION_REWARD - 1.0  # a collision at the jerk limit
        reward = max(raw - low, 0.0) / (1.0 - low) * float(probe["on_road"])
        return obs, float(reward), terminated, truncated, info


def _lateral_acceleration(probe: dict[str, float]) -> float:
    """m/s^2 of the held steering at the current speed (``evaluate``'s comfort metric)."""
    from radar_ego_env.evaluation.metrics.adas import lateral_acceleration

    return float(lateral_acceleration([probe["speed"]], [probe["steering"]])[0])
