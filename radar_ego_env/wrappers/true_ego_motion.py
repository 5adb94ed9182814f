"""The truth run's counterpart of :class:`EgoMotionObservation`: same writer, true motion."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from radar_ego_env import highway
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
        self.observation_space = extra_observation_space(
            env, env.observation_space, len(self.extra_features)
        )
        self._state = np.zeros(3)

    def _true_state(self) -> np.ndarray:
        return highway.ego_motion_state(self.env.unwrapped.vehicle)

    def _observation(self, obs: Any, observed_state: np.ndarray) -> Any:
        estimate = highway.EgoEstimate(state=self._state, observed_state=observed_state)
        obs = highway.write_ego_estimate(self.env, obs, estimate)
        extra = extra_feature_values(
            self.extra_features,
            self._state,
            np.zeros((3, 3)),
            True,
            highway.rear_axle_distance(self.env.unwrapped.vehicle),
        )
        return append_extra_features(self.env, obs, extra)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; the observation carries the true motion at reset."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.observation_space = extra_observation_space(
            self.env, self.env.observation_space, len(self.extra_features)
        )
        self._state = self._true_state()
        return self._observation(obs, self._state), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; lane-keeping observes the state of the step before (as it does itself)."""
        before = self._state
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._state = self._true_state()
        return self._observation(obs, before), reward, bool(terminated), bool(truncated), info
