"""A wrapper that replaces the ego's true kinematics in the observation with the radar estimate."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
from gymnasium import spaces

from radar_ego_env import highway
from radar_ego_env.estimation import EgoMotionEstimator
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.online_calibration import OnlineMountCalibration
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.estimation.tracker import EgoMotionTracker
from radar_ego_env.wrappers.features import extra_observation_space
from radar_ego_env.wrappers.radar_sensor import RadarSensor
from radar_ego_env.wrappers.settings import EXTRA_FEATURES, MODES, EgoMotionSettings
from radar_ego_env.wrappers.vehicle_ego_motion import ESTIMATOR_SEED_STREAM, VehicleEgoMotion

__all__ = ["ESTIMATOR_SEED_STREAM", "EXTRA_FEATURES", "MODES", "EgoMotionObservation"]


class EgoMotionObservation(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Run the radar ego-motion estimator each radar cycle and put the estimate into the obs.

    The ego row of the observation gets the estimated kinematics; other vehicles' rows stay
    as the base env computes them. Modes (``ego_motion={"mode": ...}``):

    * ``"velocity"`` (default): the ego's ``vx, vy`` features from the radar estimate:
      the estimated body-centre velocity (rigid-body relation), i.e. its magnitude in the
      direction of the simulator's heading ``h`` turned by the *estimated* slip angle
      (highway-env's own ``vx, vy`` are ``speed * (cos h, sin h)``, without slip); pose
      from the simulator.
    * ``"odometry"``: also ``x, y, heading, cos_h, sin_h`` dead-reckoned from the radar
      since reset (starting at the simulator's pose at reset).

    Handled observation types: ``Kinematics`` (normalisation and clipping as the base env
    applies them; relative mode keeps the ego row absolute as highway-env does; in
    absolute mode the other rows' velocities over ground are the measured relative ones
    plus the estimate), ``ExitObservation`` (``x`` is the distance along the exit lane),
    ``KinematicsGoal`` (``observation`` and ``achieved_goal``, divided by the scales),
    lane-keeping's ``state`` (its lateral speed and yaw rate) and ``derivative`` (at the
    estimated state), and ``TimeToCollision`` (closing speeds from the estimated speed).
    Relative velocities of others stay the simulator's (a sensor measures them directly).
    Every other observation type passes through unchanged: ``OccupancyGrid`` (occupancy,
    road and relative-velocity layers), ``Dict`` observations such as random-road's, and
    any type a newer highway-env adds, so a new scenario works without a code change;
    ``info["ego_motion"]`` still holds the estimate. The table of entries is in
    ``docs/environments.md`` ("Which entries come from the estimate").

    By default the observation space is exactly the base env's. ``extra_features`` (any of
    ``yaw_rate`` rad/s, ``std_yaw_rate`` rad/s, ``std_vx`` m/s, ``std_vy`` m/s, ``valid``,
    ``vx_body``, ``vy_body`` m/s and ``slip_angle`` rad (body-centre velocity, ISO);
    ``"std"`` expands to the three stds, ``"body"`` to ``yaw_rate, vx_body, vy_body,
    slip_angle``) are appended as columns of the ego row for
    ``Kinematics`` observations (zeros in the other rows), or as an ``"ego_motion"`` entry
    of a ``Dict`` observation otherwise.

    It reads the radar cycles from the inner step's ``info["radar"]`` (so it needs a
    :class:`RadarSensor` below it: a clear ``ValueError`` otherwise) and publishes
    ``info["ego_motion"]`` (see :mod:`radar_ego_env.wrappers.info`): for the latest cycle
    ``estimate`` and ``truth`` ([yaw_rate, vx, vy] ISO, rear axle), ``covariance`` (3 x 3),
    ``valid`` (this cycle gave an estimate), ``held`` and ``hold_cycles`` (an invalid cycle
    holds the last valid estimate with a covariance growing by ``hold_noise**2 * dt``),
    ``reason``, ``n_inliers``, ``sensors_down``, ``pose`` (dead-reckoned body-centre ``x, y,
    heading`` in highway-env's world frame), ``n_valid_cycles`` of this step, ``mode``; and
    ``cycles``, an :class:`~radar_ego_env.wrappers.info.EgoMotionStep` with every cycle of
    the step (estimates, covariances, validity, held values, stationary masks, cycle times,
    poses, estimator seconds). ``info["radar"]["stationary"]`` is the latest cycle's mask.

    The estimation is :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`'s (the
    one ``radar-ego replay`` runs on recordings), fed each step's cycles in one batch; this
    wrapper resets it, feeds it and writes its result into the observation and ``info``.
    The default, unsynchronised radars (``radar={"timing": "async"}``), deliver one radar's
    cycle at a time: by default (``ego_motion={"async_estimator": "filter"}``) they go
    through :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter` (each
    radar's cycle fitted alone, the motion propagated to its time, gated, Kalman-updated;
    the published ``valid`` is true while its last accepted cycle is at most one period of
    the slowest radar old); ``"groups"`` estimates each with the other radars' latest
    cycles instead. Synchronous radars (``"substep"``) are estimated cycle by cycle by the
    multi-radar estimator, one batch a step. Nothing invalid is published: before the
    first valid cycle the observation carries zero motion (``valid`` False), after an
    invalid cycle the held prediction.

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor
        >>> base = gym.make("highway-fast-v0", config={"vehicles_count": 5}).unwrapped
        >>> env = EgoMotionObservation(RadarSensor(base), estimator={"dof": 2, "solver": "lsq"})
        >>> obs, info = env.reset(seed=0)
        >>> env.observation_space == base.observation_space
        True
        >>> obs, reward, terminated, truncated, info = env.step(1)
        >>> info["ego_motion"]["covariance"].shape
        (3, 3)
        >>> bool(abs(info["ego_motion"]["estimate"][1] - info["ego_motion"]["truth"][1]) < 0.5)
        True

    Change logs:
        v0.1.0: initial version.
    """

    def __init__(
        self,
        env: gym.Env,
        estimator: dict[str, Any] | None = None,
        ego_motion: dict[str, Any] | None = None,
    ) -> None:
        """Wrap ``env``, which must contain a :class:`RadarSensor`.

        Args:
            env: a highway-env env wrapped in :class:`RadarSensor`.
            estimator: overrides of :meth:`default_estimator_config`
                (:class:`~radar_ego_env.estimation.settings.EstimatorSettings`).
            ego_motion: overrides of :meth:`default_ego_motion_config`
                (:class:`~radar_ego_env.wrappers.settings.EgoMotionSettings`).

        Raises:
            ValueError: no :class:`RadarSensor` in ``env``, or unknown or invalid settings.
        """
        gym.utils.RecordConstructorArgs.__init__(self, estimator=estimator, ego_motion=ego_motion)
        if not _contains_radar_sensor(env):
            raise ValueError(
                "EgoMotionObservation reads the radar cycles from info['radar']: wrap the env "
                "in RadarSensor first, e.g. EgoMotionObservation(RadarSensor(env))"
            )
        gym.Wrapper.__init__(self, env)
        self.ego = VehicleEgoMotion(
            EstimatorSettings.from_dict(estimator), EgoMotionSettings.from_dict(ego_motion)
        )
        """The ego's estimate (a :class:`~radar_ego_env.wrappers.vehicle_ego_motion.
        VehicleEgoMotion`)."""
        self.mode: str = self.settings.mode
        self.extra_features: list[str] = list(self.settings.extra_features)
        self.observation_space = self._make_observation_space(env.observation_space)
        reward = highway.goal_reward(env)
        if reward is not None:
            # Goal envs (parking): HER and SB3 look for compute_reward on the outer env.
            self.compute_reward = reward

    # ------------------------------------------------------------------ configuration
    @staticmethod
    def default_estimator_config() -> dict[str, Any]:
        """Estimator settings and their defaults (:class:`EstimatorSettings`).

        ``sigma_azimuth`` (rad) and ``sigma_velocity`` (m/s) default to ``None``: the radar's
        own noise (floored at 1e-4 rad and 1e-3 m/s for a noise-free radar). ``seed`` seeds
        RANSAC when the env is reset without a seed; a seeded reset reseeds it.
        """
        return EstimatorSettings.default_config()

    @staticmethod
    def default_ego_motion_config() -> dict[str, Any]:
        """Observation settings and their defaults (:class:`EgoMotionSettings`)."""
        return EgoMotionSettings.default_config()

    @property
    def estimator_settings(self) -> EstimatorSettings:
        """The estimator's settings (a new value takes effect at the next reset)."""
        return self.ego.estimator_settings

    @estimator_settings.setter
    def estimator_settings(self, value: EstimatorSettings) -> None:
        self.ego.estimator_settings = value

    @property
    def settings(self) -> EgoMotionSettings:
        """The observation's settings (:class:`EgoMotionSettings`)."""
        return self.ego.settings

    @property
    def tracker(self) -> EgoMotionTracker | None:
        """The ego's tracker (``None`` before the first reset)."""
        return self.ego.tracker

    @property
    def last_info(self) -> dict[str, Any]:
        """The latest ``info["ego_motion"]`` (a copy)."""
        return dict(self.ego.latest)

    def _make_observation_space(self, base_space: spaces.Space) -> spaces.Space:
        return extra_observation_space(self.env, base_space, len(self.extra_features))

    @property
    def estimator(self) -> EgoMotionEstimator | None:
        """The tracker's multi-radar estimator (``None`` before the first reset)."""
        return None if self.tracker is None else self.tracker.estimator

    @property
    def filter(self) -> AsyncEgoMotionFilter | None:
        """The tracker's asynchronous filter (``None`` unless async radars and ``"filter"``)."""
        return None if self.tracker is None else self.tracker.filter

    @property
    def calibration(self) -> OnlineMountCalibration | None:
        """The tracker's online mount calibration (``estimator={"calibrate_mounts": True}``)."""
        return None if self.tracker is None else self.tracker.calibration

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; the pose for odometry starts at the simulator's pose."""
        obs, info = self.env.reset(seed=seed, options=options)
        # highway-env rebuilds its observation type at reset (env.unwrapped.configure(...)):
        # follow the base env's space exactly as highway-env does.
        self.observation_space = self._make_observation_space(self.env.observation_space)
        self.ego.reset(self.env, _radar_info(info), seed)
        observation = self.ego.observation(self.env, obs, just_reset=True)
        info = self._add_info(info)
        self._human_overlay()
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; the estimator runs on every radar cycle of the step (one batch)."""
        self.ego.before_step(self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.ego.update(_radar_info(info), moving=True)
        observation, info = self.ego.observation(self.env, obs), self._add_info(info)
        self._human_overlay()
        # bool(): some highway-env scenarios return numpy bools (merge-generic).
        return observation, reward, bool(terminated), bool(truncated), info

    def render(self) -> Any:
        """Render with the detections coloured by the estimator's stationary mask (green
        inlier, red outlier), the true (blue) and estimated (magenta) velocity side by side,
        a legend, the time and the numbers, and a scale bar (each part can be turned off:
        ``ego_motion={"render_overlay": [...]}``); they scale with the frame and keep off
        the road."""
        frame = self.env.render()
        if not self.ego.latest or self.ego.radar is None or not highway.overlays.can_draw(self.env):
            return frame
        self.ego.draw(self.env)
        self.ego.annotate(self.env)
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _human_overlay(self) -> None:
        """In human mode the env shows itself each step: redraw it with the overlays."""
        if self.env.unwrapped.render_mode == "human":
            self.render()

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["ego_motion"] = self.ego.info()
        info["radar"] = self.ego.radar_info()
        return info


def _contains_radar_sensor(env: gym.Env) -> bool:
    current: Any = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, RadarSensor):
            return True
        current = current.env
    return False


def _radar_info(info: dict[str, Any]) -> Any:
    radar = info.get("radar")
    if radar is None or "cycles" not in radar:
        raise ValueError(
            "EgoMotionObservation needs info['radar'] with the step's cycles (from RadarSensor)"
        )
    return radar
