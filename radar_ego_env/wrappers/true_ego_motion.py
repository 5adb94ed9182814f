"""The truth run's counterpart of :class:`EgoMotionObservation`: same writer, true motion."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from radar_ego_env import highway
from radar_ego_env.highway.multi_agent import controlled_vehicle_views, is_multi_agent
from radar_ego_env.wrappers.features import (
    append_extra_features,
    extra_feature_values,
    extra_observation_space,
)
from radar_ego_env.wrappers.settings import EgoMotionSettings

__all__ = ["TrueEgoMotionObservation"]


class TrueEgoMotionObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Write the ego's *true* motion into the observation the way the radar wrapper writes
    its estimate, so a truth run and a radar run observe the same features.

    The ego row goes through the same writer (``highway.write_ego_estimate``) with the
    true rear-axle motion state (``highway.ego_motion_state``) instead of an estimate:
    in velocity mode ``vx, vy`` are the true body-centre velocity (heading turned by the
    true slip angle; highway-env's own ``vx, vy`` drop the slip), lane-keeping's lateral
    speed and yaw rate are the true ones of the step before (without the env's
    observation noise, as in the radar run). The pose stays the simulator's (the truth
    of odometry mode). ``extra_features`` get the true values (``std_*`` 0, ``valid`` 1),
    laid out exactly as :class:`EgoMotionObservation` lays them out. ``info`` is not
    changed. Accepts the same ``ego_motion=`` settings (only ``extra_features`` matters).

    On a multi-agent env (a ``MultiAgentObservation``: docs/multi_agent.md) every
    controlled vehicle's entry of the observation tuple gets that vehicle's true motion,
    as :class:`MultiAgentEgoMotionObservation` writes each vehicle's estimate.

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import TrueEgoMotionObservation
        >>> base = gym.make("highway-fast-v0", config={"vehicles_count": 5})
        >>> env = TrueEgoMotionObservation(base, ego_motion={"extra_features": ["body"]})
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape
        (5, 9)

    Change logs:
        v0.1.0: initial version.
        v0.2.0: multi-agent envs (one entry per controlled vehicle).
    """

    def __init__(self, env: gym.Env, ego_motion: dict[str, Any] | None = None) -> None:
        """Wrap a highway-env env; ``ego_motion`` as for :class:`EgoMotionObservation`.

        Raises:
            ValueError: unknown or invalid settings.
        """
        gym.utils.RecordConstructorArgs.__init__(self, ego_motion=ego_motion)
        gym.Wrapper.__init__(self, env)
        self.settings = EgoMotionSettings.from_dict(ego_motion)
        self.extra_features: list[str] = list(self.settings.extra_features)
        self.observation_space = self._make_observation_space()
        self._states: list[np.ndarray] = [np.zeros(3)]

    def _targets(self) -> tuple[Any, ...] | None:
        """One view per controlled vehicle of a multi-agent env, else None (the env)."""
        if not is_multi_agent(self.env):
            return None
        return controlled_vehicle_views(self.env)

    def _make_observation_space(self) -> spaces.Space:
        base_space, count = self.env.observation_space, len(self.extra_features)
        views = self._targets()
        if views is None or not isinstance(base_space, spaces.Tuple):
            return extra_observation_space(self.env, base_space, count)
        entries = zip(views, base_space.spaces, strict=True)
        return spaces.Tuple([extra_observation_space(v, s, count) for v, s in entries])

    def _true_states(self) -> list[np.ndarray]:
        targets = self._targets() or (self.env,)
        return [highway.ego_motion_state(t.unwrapped.vehicle) for t in targets]

    def _write(self, target: Any, obs: Any, state: np.ndarray, observed: np.ndarray) -> Any:
        estimate = highway.EgoEstimate(state=state, observed_state=observed)
        obs = highway.write_ego_estimate(target, obs, estimate)
        extra = extra_feature_values(
            self.extra_features,
            state,
            np.zeros((3, 3)),
            True,
            highway.rear_axle_distance(target.unwrapped.vehicle),
        )
        return append_extra_features(target, obs, extra)

    def _observation(self, obs: Any, observed: list[np.ndarray]) -> Any:
        views = self._targets()
        if views is None:
            return self._write(self.env, obs, self._states[0], observed[0])
        entries = zip(views, obs, self._states, observed, strict=True)
        return tuple(self._write(view, o, state, seen) for view, o, state, seen in entries)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; the observation carries the true motion at reset."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.observation_space = self._make_observation_space()
        self._states = self._true_states()
        return self._observation(obs, self._states), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; lane-keeping observes the state of the step before (as it does itself)."""
        before = self._states
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._states = self._true_states()
        return self._observation(obs, before), reward, _plain(terminated), _plain(truncated), info


def _plain(flag: Any) -> Any:
    """A Python bool (a tuple of them, per agent, after highway-env's MultiAgentWrapper)."""
    if isinstance(flag, tuple):
        return tuple(bool(f) for f in flag)
    return bool(flag)
