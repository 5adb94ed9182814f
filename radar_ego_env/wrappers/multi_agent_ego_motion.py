"""A wrapper that puts each controlled vehicle's own radar estimate into its observation entry."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from radar_ego_env import highway
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.highway.multi_agent import controlled_vehicle_views
from radar_ego_env.wrappers.features import extra_observation_space
from radar_ego_env.wrappers.multi_agent_radar_sensor import MultiAgentRadarSensor, per_vehicle
from radar_ego_env.wrappers.settings import EgoMotionSettings
from radar_ego_env.wrappers.vehicle_ego_motion import VehicleEgoMotion

__all__ = ["MultiAgentEgoMotionObservation"]


class MultiAgentEgoMotionObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Run each controlled vehicle's own estimator on its own radars; write each estimate
    into that vehicle's entry of the observation tuple.

    The multi-agent counterpart of :class:`~radar_ego_env.wrappers.EgoMotionObservation`,
    over a :class:`~radar_ego_env.wrappers.MultiAgentRadarSensor`. Every controlled
    vehicle has its own :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker` (its
    own filter state, calibration and RANSAC stream: child ``k`` of the env seed's
    estimator stream), fed only its own radars' cycles; its estimate replaces the true
    kinematics of *its* row in *its* observation entry (each entry an observation type of
    highway-env's ``MultiAgentObservation``, written exactly as the single-agent writer
    writes that type), and ``extra_features`` are appended to each entry. ``estimator``
    and ``ego_motion`` are one dict for all vehicles or a list of one per vehicle.

    ``info["ego_motion"]`` is a tuple in controlled-vehicle order of each vehicle's
    single-agent ``info["ego_motion"]`` dict; ``info["radar"]`` the tuple of their
    ``RadarInfo`` (each with its ``stationary`` mask).

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import MultiAgentEgoMotionObservation
        >>> from radar_ego_env.wrappers import MultiAgentRadarSensor
        >>> base = gym.make("intersection-multi-agent-v2").unwrapped
        >>> env = MultiAgentEgoMotionObservation(MultiAgentRadarSensor(base))
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> [bool(em["valid"]) for em in info["ego_motion"]]
        [True, True]

    Change logs:
        v0.2.0: initial version.
    """

    def __init__(
        self,
        env: gym.Env,
        estimator: dict[str, Any] | list[dict[str, Any] | None] | None = None,
        ego_motion: dict[str, Any] | list[dict[str, Any] | None] | None = None,
    ) -> None:
        """Wrap ``env``, which must contain a :class:`MultiAgentRadarSensor`.

        Raises:
            ValueError: no :class:`MultiAgentRadarSensor` in ``env``, lists of the wrong
                length, or invalid settings.
        """
        gym.utils.RecordConstructorArgs.__init__(self, estimator=estimator, ego_motion=ego_motion)
        if not _contains(env, MultiAgentRadarSensor):
            raise ValueError(
                "MultiAgentEgoMotionObservation reads every vehicle's cycles from "
                "info['radar']: wrap the env in MultiAgentRadarSensor first"
            )
        gym.Wrapper.__init__(self, env)
        self._estimator, self._ego_motion = estimator, ego_motion
        self.vehicles = self._build(len(controlled_vehicle_views(env)))
        """One :class:`~radar_ego_env.wrappers.vehicle_ego_motion.VehicleEgoMotion` per
        controlled vehicle, in the env's order."""
        self.observation_space = self._make_observation_space(env.observation_space)

    def _build(self, count: int) -> tuple[VehicleEgoMotion, ...]:
        estimators = per_vehicle(self._estimator, count, "estimator")
        settings = per_vehicle(self._ego_motion, count, "ego_motion")
        return tuple(
            VehicleEgoMotion(
                EstimatorSettings.from_dict(e), EgoMotionSettings.from_dict(s), stream=(k,)
            )
            for k, (e, s) in enumerate(zip(estimators, settings, strict=True))
        )

    def _make_observation_space(self, base_space: spaces.Space) -> spaces.Space:
        if not isinstance(base_space, spaces.Tuple):
            return base_space
        views = controlled_vehicle_views(self.env)
        entries = zip(views, base_space.spaces, self.vehicles, strict=True)
        return spaces.Tuple(
            [
                extra_observation_space(view, space, len(vehicle.settings.extra_features))
                for view, space, vehicle in entries
            ]
        )

    @property
    def trackers(self) -> tuple[Any, ...]:
        """Each vehicle's tracker (``None`` before the first reset)."""
        return tuple(vehicle.tracker for vehicle in self.vehicles)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; each vehicle's tracker starts at its pose and estimates its reset cycle."""
        obs, info = self.env.reset(seed=seed, options=options)
        views = controlled_vehicle_views(self.env)
        if len(views) != len(self.vehicles):  # the env was reconfigured
            self.vehicles = self._build(len(views))
        self.observation_space = self._make_observation_space(self.env.observation_space)
        radars = _radar_infos(info, len(views))
        for vehicle, view, radar in zip(self.vehicles, views, radars, strict=True):
            vehicle.reset(view, radar, seed)
        observation = tuple(
            vehicle.observation(view, entry, just_reset=True)
            for vehicle, view, entry in zip(self.vehicles, views, obs, strict=True)
        )
        info = self._add_info(info)
        self._human_overlay()
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step; every vehicle's estimator runs on its own radar cycles of the step."""
        views = controlled_vehicle_views(self.env)
        for vehicle, view in zip(self.vehicles, views, strict=True):
            vehicle.before_step(view)
        obs, reward, terminated, truncated, info = self.env.step(action)
        radars = _radar_infos(info, len(views))
        for vehicle, radar in zip(self.vehicles, radars, strict=True):
            vehicle.update(radar, moving=True)
        observation = tuple(
            vehicle.observation(view, entry)
            for vehicle, view, entry in zip(self.vehicles, views, obs, strict=True)
        )
        info = self._add_info(info)
        self._human_overlay()
        return observation, reward, _plain(terminated), _plain(truncated), info

    def render(self) -> Any:
        """Render with every vehicle's detections (green inlier, red outlier by its own
        estimator), true and estimated velocity; the legend and read-out of the first."""
        frame = self.env.render()
        if not highway.overlays.can_draw(self.env):
            return frame
        views = controlled_vehicle_views(self.env)
        for vehicle, view in zip(self.vehicles, views, strict=True):
            vehicle.draw(view)
        if self.vehicles:
            self.vehicles[0].annotate(views[0])
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _human_overlay(self) -> None:
        if self.env.unwrapped.render_mode == "human":
            self.render()

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["ego_motion"] = tuple(vehicle.info() for vehicle in self.vehicles)
        info["radar"] = tuple(vehicle.radar_info() for vehicle in self.vehicles)
        return info


def _plain(flag: Any) -> Any:
    """A Python bool (a tuple of them, per agent, after highway-env's MultiAgentWrapper)."""
    if isinstance(flag, tuple):
        return tuple(bool(f) for f in flag)
    return bool(flag)


def _contains(env: gym.Env, kind: type) -> bool:
    current: Any = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, kind):
            return True
        current = current.env
    return False


def _radar_infos(info: dict[str, Any], count: int) -> tuple[Any, ...]:
    radar = info.get("radar")
    if not isinstance(radar, tuple) or len(radar) != count:
        raise ValueError(
            "MultiAgentEgoMotionObservation needs info['radar'], a tuple of one RadarInfo per "
            "controlled vehicle (from MultiAgentRadarSensor)"
        )
    return radar
