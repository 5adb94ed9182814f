"""A wrapper that replaces the ego's true kinematics in the observation with the radar estimate."""

from __future__ import annotations

import copy
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from radar_ego_env import highway
from radar_ego_env.estimation import EgoMotionEstimator
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.online_calibration import OnlineMountCalibration
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.estimation.tracker import EgoMotionTracker
from radar_ego_env.estimation.tracker_settings import TrackerSettings
from radar_ego_env.wrappers.features import (
    append_extra_features,
    extra_feature_values,
    extra_observation_space,
)
from radar_ego_env.wrappers.info import EgoMotionStep
from radar_ego_env.wrappers.radar_sensor import RadarSensor
from radar_ego_env.wrappers.settings import EXTRA_FEATURES, MODES, EgoMotionSettings

__all__ = ["EXTRA_FEATURES", "MODES", "EgoMotionObservation"]

#: Stream id mixed into the env seed for the estimator's RANSAC generator.
ESTIMATOR_SEED_STREAM = 0xE60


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
        self.estimator_settings = EstimatorSettings.from_dict(estimator)
        self._requested = EgoMotionSettings.from_dict(ego_motion)  # as given
        #: the settings in use: as given, with the env's sub-step as ``motion_change_period_s``
        #: (unless given) for the filter's piecewise-constant process (set at each reset)
        self.settings = self._requested
        self.mode: str = self.settings.mode
        self.extra_features: list[str] = list(self.settings.extra_features)
        self.tracker: EgoMotionTracker | None = None
        self._tracker_key: tuple[Any, ...] | None = None
        self.observation_space = self._make_observation_space(env.observation_space)
        self._state_before_step = np.zeros(3)
        self._observed_truth: Any = None
        self._latest: dict[str, Any] = {}
        self._step: EgoMotionStep | None = None
        self._radar: Any = None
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
    def last_info(self) -> dict[str, Any]:
        """The latest ``info["ego_motion"]`` (a copy)."""
        return dict(self._latest)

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

    def _ensure_tracker(self, radar: Any, seed: int | None) -> None:
        """Build the tracker from the radar's published mounts, noise and timing.

        A reset with the same settings and radar keeps the tracker (and with it the
        estimators and the online calibration: the same car); a seeded reset reseeds its
        generator in place (the same draws as a new one, without rebuilding it).
        """
        self.settings = _with_substeps(self._requested, radar["schedule"].substep_s)
        settings = TrackerSettings.combine(self.estimator_settings, self.settings)
        mounts = np.asarray(radar["mounts"], float)
        periods = np.asarray(radar.get("cycle_periods", ()), float)
        timing = radar.get("timing", "substep")
        noise = (float(radar["sigma_azimuth"]), float(radar["sigma_velocity"]))
        key = (settings, mounts.tobytes(), noise, timing, periods.tobytes())
        same = self.tracker is not None and key == self._tracker_key
        if seed is None and same:
            return
        if seed is None:
            fresh = np.random.default_rng(settings.estimator.seed)
        else:
            stream = np.random.SeedSequence(seed, spawn_key=(ESTIMATOR_SEED_STREAM,))
            fresh = np.random.default_rng(stream)
        if same:
            self.tracker.reseed(fresh)
            return
        self.tracker = EgoMotionTracker(
            mounts,
            settings,
            sigma_azimuth=noise[0],
            sigma_velocity=noise[1],
            timing=timing,
            cycle_periods=periods if periods.shape == (len(mounts),) else None,
            seed=fresh,
        )
        self._tracker_key = key

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset; the pose for odometry starts at the simulator's pose."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._observed_truth = highway.observed_truth(self.env)
        # highway-env rebuilds its observation type at reset (env.unwrapped.configure(...)):
        # follow the base env's space exactly as highway-env does.
        self.observation_space = self._make_observation_space(self.env.observation_space)
        radar = _radar_info(info)
        self._ensure_tracker(radar, seed)
        vehicle = self.env.unwrapped.vehicle
        self.tracker.pose_offset = highway.rear_axle_distance(vehicle)
        self.tracker.reset(pose=highway.centre_pose_iso(vehicle))
        self._update(radar, moving=False)
        observation = self._observation(obs, just_reset=True)
        info = self._add_info(info)
        self._human_overlay()
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; the estimator runs on every radar cycle of the step (one batch)."""
        # lane-keeping observes before it simulates: its derivative is of this state
        self._observed_truth = highway.observed_truth(self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._update(_radar_info(info), moving=True)
        observation, info = self._observation(obs), self._add_info(info)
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
        if not self._latest or self._radar is None or not highway.overlays.can_draw(self.env):
            return frame
        parts = self.settings.render_overlay
        if "detections" in parts:
            self._draw_detections()
        truth, estimate = self._latest["truth"], self._latest["estimate"]
        if "velocities" in parts:
            highway.overlays.draw_estimate(self.env, truth, estimate)
        time = float(self._step.time[-1]) if len(self._step.time) else 0.0
        highway.overlays.draw_annotations(self.env, time, truth, estimate, parts)
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _draw_detections(self) -> None:
        """The latest cycle's (or, unsynchronised, each radar's latest) detections."""
        radar = self._radar
        mounts = np.asarray(radar["mounts"], float)
        if _asynchronous(radar):  # each radar's latest cycle, where it was taken
            latest = {}
            for c, scanned in enumerate(radar["cycle_sensors"]):
                latest.update(dict.fromkeys(scanned, c))
            for c in sorted(set(latest.values())):
                highway.overlays.draw_detections(
                    self.env,
                    radar["cycles"][c],
                    mounts,
                    stationary=self._step.stationary[c],
                    centre_pose_iso=radar["truth"][c].pose,
                )
        else:
            highway.overlays.draw_detections(
                self.env, radar["cycles"][-1], mounts, stationary=self._step.stationary[-1]
            )

    def _human_overlay(self) -> None:
        """In human mode the env shows itself each step: redraw it with the overlays."""
        if self.env.unwrapped.render_mode == "human":
            self.render()

    def _update(self, radar: Any, moving: bool) -> None:
        """Feed the step's cycles to the tracker; keep what the observation and info show."""
        tracker = self.tracker
        times = np.asarray(radar["cycle_times"], dtype=float)
        if moving and len(times) and tracker.time is not None and times[-1] <= tracker.time:
            # No new cycle in this step (slow radars, a fast policy): RadarSensor publishes
            # the last ones again; they were estimated already, so the estimate stays
            # (in new objects: each step's info is the caller's to keep).
            self._radar = radar
            self._latest, self._step = copy.deepcopy((self._latest, self._step))
            return
        cycles = radar["cycles"]
        self._radar = radar
        self._state_before_step = tracker.state
        out = tracker.update_batch(cycles, times, radar["cycle_sensors"])
        self._step = EgoMotionStep(
            time=times.copy(),
            estimate=out.measurement,
            covariance=out.measurement_covariance,
            valid=out.valid,
            held_estimate=out.state,
            held_covariance=out.covariance,
            hold_cycles=out.hold_cycles,
            truth=np.array([t.ego_state for t in radar["truth"]], dtype=float).reshape(-1, 3),
            stationary=out.stationary,
            pose=out.pose,
            estimator_seconds=out.seconds,
        )
        fresh = bool(out.fresh[-1])
        self._latest = {
            "estimate": tracker.state,
            "truth": np.asarray(radar["truth"][-1].ego_state, float).copy(),
            "covariance": tracker.covariance,
            "valid": fresh,
            "held": not fresh,
            "hold_cycles": tracker.hold_cycles,
            "reason": out.reason[-1],
            "n_inliers": int(out.n_inliers[-1]),
            "n_valid_cycles": int(np.count_nonzero(out.valid)),
            "sensors_down": list(radar["sensors_down"]),
            "pose": highway.centre_pose_hw(tracker.pose),
            "mode": self.mode,
        }
        if tracker.calibration is not None:
            self._latest["calibration"] = tracker.calibration.summary()
            self._latest["mounts"] = np.array(tracker.calibration.mounts)

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["ego_motion"] = {**self._latest, "cycles": self._step}
        info["radar"] = info["radar"].with_items(stationary=self._step.stationary[-1].copy())
        return info

    def _extra_values(self) -> NDArray[np.float32]:
        return extra_feature_values(
            self.extra_features,
            self.tracker.state,
            self.tracker.covariance,
            bool(self._latest.get("valid", False)),
            highway.rear_axle_distance(self.env.unwrapped.vehicle),
        )

    def _observation(self, obs: Any, just_reset: bool = False) -> Any:
        state = self.tracker.state
        estimate = highway.EgoEstimate(
            state=state,
            # lane-keeping observes before it simulates: the estimate of the step before
            observed_state=state if just_reset else self._state_before_step,
            pose_iso=self.tracker.pose if self.mode == "odometry" else None,
            observed_truth=self._observed_truth,
            true_state=self._latest.get("truth"),
        )
        obs = highway.write_ego_estimate(self.env, obs, estimate)
        if not self.extra_features:
            return obs
        return append_extra_features(self.env, obs, self._extra_values())


def _contains_radar_sensor(env: gym.Env) -> bool:
    current: Any = env
    while isinstance(current, gym.Wrapper):
        if isinstance(current, RadarSensor):
            return True
        current = current.env
    return False


def _asynchronous(radar: Any) -> bool:
    """Whether the step's cycles are unsynchronised (the radar schedule says so)."""
    schedule = radar.get("schedule")
    return schedule is not None and not schedule.synchronous


def _radar_info(info: dict[str, Any]) -> Any:
    radar = info.get("radar")
    if radar is None or "cycles" not in radar:
        raise ValueError(
            "EgoMotionObservation needs info['radar'] with the step's cycles (from RadarSensor)"
        )
    return radar


def _with_substeps(settings: EgoMotionSettings, substep_s: float) -> EgoMotionSettings:
    """``settings`` with highway-env's motion changes: its kinematic car keeps speed,
    steering and yaw rate within each simulation sub-step of ``substep_s`` s (explicit
    Euler) and changes them at the next, the sub-steps counted from the reset (the cycles'
    time 0). Set for the piecewise-constant process (``filter_process`` ``None`` or
    ``"piecewise_constant"``) unless ``motion_change_period_s`` is given."""
    piecewise = settings.filter_process in (None, "piecewise_constant")
    if not piecewise or settings.motion_change_period_s is not None:
        return settings
    return settings.replace(motion_change_period_s=float(substep_s))
