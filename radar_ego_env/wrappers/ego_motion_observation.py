"""A wrapper that replaces the ego's true kinematics in the observation with the radar estimate."""

from __future__ import annotations

import copy
import time
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from radar_ego_env import highway
from radar_ego_env.estimation import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.grouping import LatestCycleGroups, gate_innovations
from radar_ego_env.estimation.online_calibration import OnlineMountCalibration
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.kinematics import HeldEstimates
from radar_ego_env.wrappers._step_arrays import dead_reckon, hold_valid, stack_radar_cycles
from radar_ego_env.wrappers.async_estimation import build_filter, fit_estimator, run_filter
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

    The default, unsynchronised radars (``radar={"timing": "async"}``), deliver one radar's
    cycle at a time: by default (``ego_motion={"async_estimator": "filter"}``) they go
    through :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter` (each
    radar's cycle fitted alone, the motion propagated to its time, gated, Kalman-updated;
    the published ``valid`` is true while its last accepted cycle is at most one period of
    the slowest radar old); ``"groups"`` estimates each with the other radars' latest
    cycles instead. Synchronous radars (``"substep"``) are estimated cycle by cycle by the
    multi-radar estimator, one batch a step.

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
        self.settings = EgoMotionSettings.from_dict(ego_motion)
        self.mode: str = self.settings.mode
        self.extra_features: list[str] = list(self.settings.extra_features)
        self._hold_variance_rate = np.asarray(self.settings.hold_noise, float) ** 2
        self._initial_covariance = np.diag(np.asarray(self.settings.initial_std, float) ** 2)
        self.estimator: EgoMotionEstimator | None = None
        self._estimator_key: tuple[Any, ...] | None = None
        self._estimator_rng: np.random.Generator | None = None
        self._built_with: tuple[Any, bytes] | None = None  # the estimator's settings, mounts
        self._resolved_settings: EstimatorSettings | None = None
        self.calibration: OnlineMountCalibration | None = None
        self.filter: AsyncEgoMotionFilter | None = None
        self.observation_space = self._make_observation_space(env.observation_space)
        self._state = np.zeros(3)
        self._covariance = self._initial_covariance.copy()
        self._pose_iso = np.zeros(3)
        self._hold_cycles = 0
        self._state_before_step = np.zeros(3)
        self._observed_truth: Any = None
        self._latest: dict[str, Any] = {}
        self._step: EgoMotionStep | None = None
        self._radar: Any = None
        self._groups: LatestCycleGroups | None = None
        self._last_time = 0.0
        self._last_update_time = -np.inf  # s, the asynchronous filter's last accepted cycle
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

    def _ensure_estimator(self, radar: Any, seed: int | None) -> None:
        """Build the estimator from the radar's published mounts and noise (reseeded).

        A seeded reset with the same settings and mounts keeps the estimator and reseeds
        its generator in place (the same draws as a new one, without rebuilding it).

        With ``calibrate_mounts`` the online calibration (kept across resets: the same
        car) starts from the published mounts and the estimator uses its mounts.
        """
        mounts = np.asarray(radar["mounts"], float)
        key = (mounts.tobytes(), float(radar["sigma_azimuth"]), float(radar["sigma_velocity"]))
        if seed is None and self.estimator is not None and key == self._estimator_key:
            return
        settings = self.estimator_settings.for_radar(
            radar["sigma_azimuth"], radar["sigma_velocity"]
        )
        if seed is None:
            fresh = np.random.default_rng(settings.seed)
        else:
            stream = np.random.SeedSequence(seed, spawn_key=(ESTIMATOR_SEED_STREAM,))
            fresh = np.random.default_rng(stream)
        if settings.calibrate_mounts and (self.calibration is None or key != self._estimator_key):
            self.calibration = OnlineMountCalibration(
                mounts,
                dof=2,
                sigma_azimuth=settings.sigma_azimuth,
                sigma_velocity=settings.sigma_velocity,
                every=settings.calibration_every,
                max_std=settings.calibration_max_std,
            )
        self._resolved_settings = settings
        in_use = mounts if self.calibration is None else self.calibration.mounts
        built_with = (settings, np.asarray(in_use, float).tobytes())
        if self.estimator is not None and built_with == self._built_with:
            # The same estimator (it keeps no state but its generator, which it holds by
            # reference): reseeded in place, it draws exactly what a fresh one would.
            self._estimator_rng.bit_generator.state = fresh.bit_generator.state
        else:
            self._estimator_rng = fresh
            self.estimator = settings.build(in_use, seed=fresh)
            self._built_with = built_with
        self._estimator_key = key
        self.filter = None
        if radar.get("timing", "substep") == "async" and self.settings.async_estimator == "filter":
            self.filter = build_filter(self.settings, settings, in_use, self._estimator_rng)

    def _calibrate(self, inputs: list[Any], states: NDArray, valid: NDArray) -> None:
        """Feed the online calibration; re-build the estimator when its mounts change."""
        if self.calibration is not None and self.calibration.push(inputs, states, valid):
            mounts = self.calibration.mounts
            self.estimator = self._resolved_settings.build(mounts, seed=self._estimator_rng)
            self._built_with = (self._resolved_settings, np.asarray(mounts, float).tobytes())
            if self.filter is not None:
                rng = self._estimator_rng
                self.filter.set_mounts(mounts, fit_estimator(self._resolved_settings, mounts, rng))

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
        self._ensure_estimator(radar, seed)
        self._pose_iso = highway.centre_pose_iso(self.env.unwrapped.vehicle)
        self._state = np.zeros(3)
        self._covariance = self._initial_covariance.copy()
        self._hold_cycles = 0
        self._groups = None
        self._last_time = 0.0
        self._last_update_time = -np.inf  # s, the asynchronous filter's last accepted cycle
        if self.filter is not None:
            self.filter.reset()
        self._update(radar, dt=0.0)
        observation = self._observation(obs, just_reset=True)
        info = self._add_info(info)
        self._human_overlay()
        return observation, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; the estimator runs on every radar cycle of the step (one batch)."""
        # lane-keeping observes before it simulates: its derivative is of this state
        self._observed_truth = highway.observed_truth(self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        simulation_frequency, _ = highway.frequencies(self.env)
        self._update(_radar_info(info), dt=1.0 / simulation_frequency)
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
        if radar.get("timing") == "async":  # each radar's latest cycle, where it was taken
            latest = {}
            for c, scanned in enumerate(radar["cycle_sensors"]):
                latest.update(dict.fromkeys(scanned, c))
            for c in sorted(set(latest.values())):
                highway.overlays.draw_detections(
                    self.env,
                    radar["cycles"][c],
                    mounts,
                    stationary=self._step.stationary[c],
                    centre_pose_iso=radar["true_poses"][c],
                )
        else:
            highway.overlays.draw_detections(
                self.env, radar["cycles"][-1], mounts, stationary=self._step.stationary[-1]
            )

    def _human_overlay(self) -> None:
        """In human mode the env shows itself each step: redraw it with the overlays."""
        if self.env.unwrapped.render_mode == "human":
            self.render()

    def _update(self, radar: Any, dt: float) -> None:
        """Estimate all cycles of the step, hold invalid ones, dead-reckon."""
        times = radar["cycle_times"]
        if (
            dt > 0
            and radar.get("timing") == "async"
            and len(times)
            and times[-1] <= self._last_time
        ):
            # No new cycle in this step (slow radars, a fast policy): RadarSensor publishes
            # the last ones again; they were estimated already, so the estimate stays
            # (in new objects: each step's info is the caller's to keep).
            self._radar = radar
            self._latest, self._step = copy.deepcopy((self._latest, self._step))
            return
        cycles = radar["cycles"]
        self._radar = radar
        self._state_before_step = self._state.copy()
        if radar.get("timing", "substep") == "async" and self.filter is not None:
            tic = time.perf_counter()
            out = run_filter(self.filter, radar, dt > 0, self._hold_cycles, self._last_time)
            seconds = time.perf_counter() - tic
            self._last_time = float(radar["cycle_times"][-1])
            if np.any(out.valid):
                self._last_update_time = float(radar["cycle_times"][np.flatnonzero(out.valid)[-1]])
            if self.calibration is not None:
                inputs, _ = self._estimator_inputs(radar, dt)
                self._calibrate(inputs, out.held_states, out.valid)
            states, covariances, dt = out.estimate, out.covariance, out.dt
            held = HeldEstimates(out.held_states, out.held_covariances, out.hold_cycles)
            stationary_masks, reasons, n_inliers = out.stationary, out.reason, out.n_inliers
        else:
            batch, inputs, dt, seconds = self._estimate_batch(radar, dt)
            states = np.asarray(batch.state, float)
            covariances = np.asarray(batch.covariance, float)
            valid_in = np.asarray(batch.valid, bool) & np.all(np.isfinite(states), axis=1)
            if np.ndim(dt) > 0 and self.settings.innovation_gate is not None:
                valid_in = gate_innovations(
                    states,
                    covariances,
                    valid_in,
                    initial_state=self._state,
                    initial_covariance=self._covariance,
                    variance_rate=np.asarray(self.settings.gate_noise, float) ** 2,
                    dt=dt,
                    threshold=self.settings.innovation_gate,
                    max_rejections=2 * len(radar["mounts"]),
                )
            self._calibrate(inputs, states, valid_in)
            held = hold_valid(
                states,
                valid_in,
                covariances,
                initial_state=self._state,
                initial_covariance=self._covariance,
                initial_hold_cycles=self._hold_cycles,
                variance_rate=self._hold_variance_rate,
                dt=dt,
            )
            masks = np.asarray(batch.stationary, bool)
            stationary_masks = [masks[b, : len(c)] for b, c in enumerate(cycles)]
            reasons, n_inliers = batch.reason, np.asarray(batch.n_inliers)
        valid = held.hold_cycles == 0
        rear_to_centre = highway.rear_axle_distance(self.env.unwrapped.vehicle)
        poses = dead_reckon(self._pose_iso, self._state, held.states, dt, rear_to_centre)
        self._pose_iso = poses[-1].copy()
        self._state = held.states[-1].copy()
        self._covariance = held.covariances[-1].copy()
        self._hold_cycles = int(held.hold_cycles[-1])
        stationary = tuple(np.asarray(m, bool).copy() for m in stationary_masks)
        self._step = EgoMotionStep(
            time=np.array(radar["cycle_times"], dtype=float),
            estimate=states.copy(),
            covariance=covariances.copy(),
            valid=valid,
            held_estimate=held.states,
            held_covariance=held.covariances,
            hold_cycles=held.hold_cycles,
            truth=np.array([c.ego_state for c in cycles], dtype=float).reshape(-1, 3),
            stationary=stationary,
            pose=poses,
            estimator_seconds=seconds,
        )
        last = len(cycles) - 1
        fresh, reason = self._published_validity(radar, bool(valid[last]), str(reasons[last]))
        self._latest = {
            "estimate": self._state.copy(),
            "truth": np.asarray(cycles[last].ego_state, float).copy(),
            "covariance": self._covariance.copy(),
            "valid": fresh,
            "held": not fresh,
            "hold_cycles": int(self._hold_cycles),
            "reason": reason,
            "n_inliers": int(n_inliers[last]),
            "n_valid_cycles": int(np.count_nonzero(valid)),
            "sensors_down": list(radar["sensors_down"]),
            "pose": highway.centre_pose_hw(self._pose_iso),
            "mode": self.mode,
        }
        if self.calibration is not None:
            self._latest["calibration"] = self.calibration.summary()
            self._latest["mounts"] = np.array(self.calibration.mounts)

    def _published_validity(self, radar: Any, valid_last: bool, reason: str) -> tuple[bool, str]:
        """Whether the published (latest) estimate counts as a measurement, and why.

        Synchronous cycles and the sliding groups: the latest cycle's own validity. The
        asynchronous filter: its state at the latest cycle is the prediction from its last
        accepted cycle, which is as current as a measurement while no older than one
        period of the slowest radar (in that time every radar scans once): an empty or
        gated cycle of one radar then does not make the whole step's estimate "held".
        """
        if valid_last or self.filter is None or radar.get("timing") != "async":
            return valid_last, reason
        age = float(radar["cycle_times"][-1]) - self._last_update_time
        if age <= float(np.max(radar["cycle_periods"])) * (1.0 + 1e-6):
            return True, f"ok (prediction from the update {1e3 * age:.0f} ms before; {reason})"
        return False, reason

    def _estimate_batch(self, radar: Any, dt: float) -> tuple[Any, list[Any], Any, float]:
        """The multi-radar estimator on every cycle (or group) of the step, one batch."""
        inputs, dt = self._estimator_inputs(radar, dt)
        if radar.get("timing", "substep") == "async":  # groups: (sensor, azimuth, radial) tuples
            sensor, azimuth, radial, mask = stack_cycles(inputs)
        else:
            sensor, azimuth, radial, mask = stack_radar_cycles(inputs)
        tic = time.perf_counter()
        with np.errstate(invalid="ignore", divide="ignore"):  # empty cycles: flagged invalid
            batch = self.estimator.estimate_batch(sensor, azimuth, radial, mask)
        return batch, inputs, dt, time.perf_counter() - tic

    def _estimator_inputs(self, radar: Any, dt: float) -> tuple[list[Any], Any]:
        """The estimator's input per cycle, and the cycles' durations (s).

        Synchronised cycles (every radar in each) go in alone, with the sub-step ``dt``.
        Unsynchronised ones (``timing="async"``) each go in with the other radars' latest
        cycles (:class:`LatestCycleGroups`), with the time since the previous cycle.
        """
        cycles = radar["cycles"]
        if radar.get("timing", "substep") != "async":
            return list(cycles), dt
        if self._groups is None:
            window = self.settings.group_window_s
            if window is None:
                window = float(np.max(radar["cycle_periods"])) * (1.0 + 1e-6)
            self._groups = LatestCycleGroups(window)
        times = np.asarray(radar["cycle_times"], dtype=float)
        inputs = [
            self._groups.push(t, scanned, c.sensor, c.azimuth, c.radial_velocity)
            for t, scanned, c in zip(times, radar["cycle_sensors"], cycles, strict=True)
        ]
        steps = np.diff(times, prepend=self._last_time) if dt > 0 else np.zeros(len(times))
        self._last_time = float(times[-1])
        return inputs, np.maximum(steps, 0.0)

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["ego_motion"] = {**self._latest, "cycles": self._step}
        info["radar"] = info["radar"].with_items(stationary=self._step.stationary[-1].copy())
        return info

    def _extra_values(self) -> NDArray[np.float32]:
        return extra_feature_values(
            self.extra_features,
            self._state,
            self._covariance,
            bool(self._latest.get("valid", False)),
            highway.rear_axle_distance(self.env.unwrapped.vehicle),
        )

    def _observation(self, obs: Any, just_reset: bool = False) -> Any:
        estimate = highway.EgoEstimate(
            state=self._state,
            # lane-keeping observes before it simulates: the estimate of the step before
            observed_state=self._state if just_reset else self._state_before_step,
            pose_iso=self._pose_iso if self.mode == "odometry" else None,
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


def _radar_info(info: dict[str, Any]) -> Any:
    radar = info.get("radar")
    if radar is None or "cycles" not in radar:
        raise ValueError(
            "EgoMotionObservation needs info['radar'] with the step's cycles (from RadarSensor)"
        )
    return radar
