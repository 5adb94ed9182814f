"""The ego-motion estimate of one vehicle: its tracker, its latest result, its observation.

Gym-free state behind :class:`~radar_ego_env.wrappers.EgoMotionObservation` (the ego) and
:class:`~radar_ego_env.wrappers.MultiAgentEgoMotionObservation` (one per controlled
vehicle). The wrapper owns the env; it hands :class:`VehicleEgoMotion` the env as the
vehicle sees it (the env itself, or a
:class:`~radar_ego_env.highway.multi_agent.ControlledVehicleView`) and that vehicle's
``info["radar"]``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env import highway
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.estimation.tracker import EgoMotionTracker
from radar_ego_env.estimation.tracker_settings import TrackerSettings
from radar_ego_env.wrappers.features import append_extra_features, extra_feature_values
from radar_ego_env.wrappers.info import EgoMotionStep
from radar_ego_env.wrappers.settings import EgoMotionSettings

__all__ = ["ESTIMATOR_SEED_STREAM", "VehicleEgoMotion"]

#: Stream id mixed into the env seed for the estimator's RANSAC generator.
ESTIMATOR_SEED_STREAM = 0xE60


class VehicleEgoMotion:
    """One vehicle's :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker` and what
    its observation and ``info["ego_motion"]`` show.

    Args:
        estimator_settings: the estimator's settings.
        settings: the observation's settings (mode, extra features, tracking options).
        stream: extra spawn key of the estimator's generator (``()`` for the ego of a
            single-agent env; ``(k,)`` for controlled vehicle ``k``), so every vehicle's
            RANSAC draws from its own stream of the env seed.
    """

    def __init__(
        self,
        estimator_settings: EstimatorSettings,
        settings: EgoMotionSettings,
        stream: tuple[int, ...] = (),
    ) -> None:
        self.estimator_settings = estimator_settings
        self.requested = settings
        """The observation's settings as given."""
        self.settings = settings
        """The settings in use: as given, with the env's sub-step as
        ``motion_change_period_s`` (unless given) for the filter's piecewise-constant
        process (set at each reset)."""
        self.stream = tuple(stream)
        self.tracker: EgoMotionTracker | None = None
        self._tracker_key: tuple[Any, ...] | None = None
        self.state_before_step = np.zeros(3)
        self.observed_truth: Any = None
        self.latest: dict[str, Any] = {}
        self.step: EgoMotionStep | None = None
        self.radar: Any = None

    def _ensure_tracker(self, radar: Any, seed: int | None) -> None:
        """Build the tracker from the radar's published mounts, noise and timing.

        A reset with the same settings and radar keeps the tracker (and with it the
        estimators and the online calibration: the same car); a seeded reset reseeds its
        generator in place (the same draws as a new one, without rebuilding it).
        """
        self.settings = _with_substeps(self.requested, radar["schedule"].substep_s)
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
            own = settings.estimator.seed
            if self.stream and own is not None:  # each vehicle its own stream of it
                fresh = np.random.default_rng(np.random.SeedSequence(own, spawn_key=self.stream))
            else:
                fresh = np.random.default_rng(own)
        else:
            key_ = (ESTIMATOR_SEED_STREAM, *self.stream)
            fresh = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key_))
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

    def reset(self, env: Any, radar: Any, seed: int | None) -> None:
        """After the env's reset: the tracker (re)started at the vehicle's pose, the reset's
        cycle estimated (``env`` as the vehicle sees it, ``radar`` its ``info["radar"]``)."""
        self.observed_truth = highway.observed_truth(env)
        self._ensure_tracker(radar, seed)
        vehicle = env.unwrapped.vehicle
        self.tracker.pose_offset = highway.rear_axle_distance(vehicle)
        self.tracker.reset(pose=highway.centre_pose_iso(vehicle))
        self.update(radar, moving=False)

    def before_step(self, env: Any) -> None:
        """Before the env's step (lane-keeping observes before it simulates)."""
        self.observed_truth = highway.observed_truth(env)

    def update(self, radar: Any, moving: bool) -> None:
        """Feed the step's cycles to the tracker; keep what the observation and info show."""
        tracker = self.tracker
        times = np.asarray(radar["cycle_times"], dtype=float)
        if moving and len(times) and tracker.time is not None and times[-1] <= tracker.time:
            # No new cycle in this step (slow radars, a fast policy): the radars publish
            # the last ones again; they were estimated already, so the estimate stays
            # (in new objects: each step's info is the caller's to keep).
            self.radar = radar
            self.latest, self.step = copy.deepcopy((self.latest, self.step))
            return
        cycles = radar["cycles"]
        self.radar = radar
        self.state_before_step = tracker.state
        out = tracker.update_batch(cycles, times, radar["cycle_sensors"])
        self.step = EgoMotionStep(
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
        self.latest = {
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
            "mode": self.settings.mode,
        }
        if tracker.calibration is not None:
            self.latest["calibration"] = tracker.calibration.summary()
            self.latest["mounts"] = np.array(tracker.calibration.mounts)

    def info(self) -> dict[str, Any]:
        """This step's ``info["ego_motion"]``."""
        return {**self.latest, "cycles": self.step}

    def radar_info(self) -> Any:
        """This step's ``info["radar"]`` with the latest cycle's ``stationary`` mask."""
        return self.radar.with_items(stationary=self.step.stationary[-1].copy())

    def extra_values(self, env: Any) -> NDArray[np.float32]:
        """The values of the extra features (``env`` as the vehicle sees it)."""
        return extra_feature_values(
            self.settings.extra_features,
            self.tracker.state,
            self.tracker.covariance,
            bool(self.latest.get("valid", False)),
            highway.rear_axle_distance(env.unwrapped.vehicle),
        )

    def observation(self, env: Any, obs: Any, just_reset: bool = False) -> Any:
        """``obs`` (the vehicle's observation) with the estimate written in."""
        state = self.tracker.state
        estimate = highway.EgoEstimate(
            state=state,
            # lane-keeping observes before it simulates: the estimate of the step before
            observed_state=state if just_reset else self.state_before_step,
            pose_iso=self.tracker.pose if self.settings.mode == "odometry" else None,
            observed_truth=self.observed_truth,
            true_state=self.latest.get("truth"),
        )
        obs = highway.write_ego_estimate(env, obs, estimate)
        if not self.settings.extra_features:
            return obs
        return append_extra_features(env, obs, self.extra_values(env))

    def draw(self, env: Any) -> None:
        """Draw this vehicle's overlays (``ego_motion={"render_overlay": [...]}``) on the
        env's viewer: detections by the estimator's mask, true and estimated velocity,
        and, with ``annotations``, the legend and read-out (the first vehicle's only in
        a multi-agent env: the caller decides)."""
        if not self.latest or self.radar is None:
            return
        parts = self.settings.render_overlay
        if "detections" in parts:
            self._draw_detections(env)
        truth, estimate = self.latest["truth"], self.latest["estimate"]
        if "velocities" in parts:
            highway.overlays.draw_estimate(env, truth, estimate)

    def annotate(self, env: Any) -> None:
        """The legend, time, numbers and scale bar of this vehicle's estimate."""
        if not self.latest or self.radar is None:
            return
        truth, estimate = self.latest["truth"], self.latest["estimate"]
        time = float(self.step.time[-1]) if len(self.step.time) else 0.0
        highway.overlays.draw_annotations(env, time, truth, estimate, self.settings.render_overlay)

    def _draw_detections(self, env: Any) -> None:
        """The latest cycle's (or, unsynchronised, each radar's latest) detections."""
        radar = self.radar
        mounts = np.asarray(radar["mounts"], float)
        if _asynchronous(radar):  # each radar's latest cycle, where it was taken
            latest = {}
            for c, scanned in enumerate(radar["cycle_sensors"]):
                latest.update(dict.fromkeys(scanned, c))
            for c in sorted(set(latest.values())):
                highway.overlays.draw_detections(
                    env,
                    radar["cycles"][c],
                    mounts,
                    stationary=self.step.stationary[c],
                    centre_pose_iso=radar["truth"][c].pose,
                )
        else:
            highway.overlays.draw_detections(
                env, radar["cycles"][-1], mounts, stationary=self.step.stationary[-1]
            )


def _asynchronous(radar: Any) -> bool:
    """Whether the step's cycles are unsynchronised (the radar schedule says so)."""
    schedule = radar.get("schedule")
    return schedule is not None and not schedule.synchronous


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
