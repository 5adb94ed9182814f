"""The ego-motion tracker: radar cycles of any timing in, one estimate per cycle out.

:class:`EgoMotionTracker` is what the env's
:class:`~radar_ego_env.wrappers.EgoMotionObservation` and ``radar-ego replay`` both run,
with one :class:`~radar_ego_env.estimation.tracker_settings.TrackerSettings`. Fed radar
cycles (objects with ``sensor``, ``azimuth``, ``radial_velocity``; one radar's or
several; each with its time stamp) it

1. fits: unsynchronised radars (``timing="async"``) one radar's cycle at a time through
   :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter` (``"filter"``:
   each fit propagated to, gated at and Kalman-updated at its time), or each cycle with
   the other radars' latest ones (:class:`~radar_ego_env.estimation.grouping.
   LatestCycleGroups`, ``"groups"``) through the multi-radar estimator and the
   innovation gate (:func:`~radar_ego_env.estimation.grouping.gate_innovations`);
   synchronised cycles (``timing="substep"``, every radar in each) through the
   multi-radar estimator alone;
2. holds: a cycle that is invalid (fit failed, gated, or a direction of the motion not yet
   determined) publishes the fallback: zero before the first valid cycle, then the held
   prediction (the last valid estimate with a growing covariance; the filter's
   prediction);
3. dead-reckons the pose with the published motion (explicit Euler, as highway-env);
4. with ``estimator.calibrate_mounts``, calibrates the mounting yaws online
   (:class:`~radar_ego_env.estimation.online_calibration.OnlineMountCalibration`) and
   estimates with the calibrated mounts once converged.

Inspectable the way filterpy's filters are: :meth:`EgoMotionTracker.predict` gives the
prior at a time (a hold: a predict without an update), :meth:`EgoMotionTracker.update`
processes one cycle and leaves the prior (``x_prior``, ``P_prior``), the innovation
``y`` and its covariance ``S``, the squared distance ``gate_distance`` and the gate
decision ``accepted``; :meth:`EgoMotionTracker.update_batch` processes many cycles in
one compiled pass with the same results as :meth:`update` one at a time.
"""

from __future__ import annotations

import time as clock
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.async_filter import (
    AsyncEgoMotionFilter,
    measurement_matrix,
    virtual_mounts,
)
from radar_ego_env.estimation.estimator import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.grouping import LatestCycleGroups, gate_innovations
from radar_ego_env.estimation.model import as_mount_array
from radar_ego_env.estimation.online_calibration import OnlineMountCalibration
from radar_ego_env.estimation.result import EstimateStatus
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.estimation.step_arrays import (
    dead_reckon,
    finite_non_decreasing,
    hold_valid,
    stack_radar_cycles,
)
from radar_ego_env.estimation.tracker_result import TrackerResult
from radar_ego_env.estimation.tracker_settings import TrackerSettings

__all__ = ["TIMINGS", "EgoMotionTracker", "TrackerResult", "fit_estimator"]

TIMINGS = ("async", "substep")
_GATED = int(EstimateStatus.INNOVATION_GATE)
_GATED_REASON = "the estimate is inconsistent with the held one (innovation gate)"
_UNSET: Any = object()


def fit_estimator(
    settings: EstimatorSettings, mounts: NDArray, rng: np.random.Generator
) -> EgoMotionEstimator:
    """The filter's per-radar velocity fit: the estimator's (resolved) settings with 2 DOF
    on :func:`~radar_ego_env.estimation.async_filter.virtual_mounts`, sharing ``rng``."""
    return settings.replace(dof=2).build(virtual_mounts(mounts), seed=rng)


class EgoMotionTracker:
    """Track ``(yaw_rate, vx, vy)`` from radar cycles of any timing (see the module).

    Args:
        mounts: ``(M, 3)`` nominal mounts ``(x m, y m, yaw rad)``, ISO vehicle frame.
        settings: :class:`TrackerSettings` (or a dict of its keys; ``None``: defaults).
        sigma_azimuth, sigma_velocity: rad, m/s: the radar's noise, used where the
            estimator settings leave the sigmas ``None`` (floored for noise-free radars).
        timing: ``"async"`` (unsynchronised radars, one radar's cycle at a time) or
            ``"substep"`` (every radar in every cycle).
        cycle_periods: ``(M,)`` s, each radar's period: the default group window and the
            filter's freshness (``TrackerResult.fresh``); ``None``: unknown (the window
            must be set, ``fresh`` is ``valid``).
        seed: RANSAC's seed or generator (default: ``settings.estimator.seed``).
        pose_offset: m, the dead-reckoned point's distance ahead of the rear axle.

    Examples:
        >>> import numpy as np
        >>> from radar_ego_env.estimation import stationary_radial_velocity
        >>> from radar_ego_env.estimation.tracker import EgoMotionTracker
        >>> from radar_ego_env.datasets import RecordedCycle
        >>> mounts = np.array([[3.5, 0.8, 0.7], [3.5, -0.8, -0.7], [-1.0, 0.8, 2.4]])
        >>> tracker = EgoMotionTracker(mounts, {"estimator": {"dof": 2}},
        ...     sigma_azimuth=0.01, sigma_velocity=0.05, seed=0)
        >>> az = np.linspace(-0.6, 0.6, 20)
        >>> def cycle(k):
        ...     j = k % 3
        ...     vr = stationary_radial_velocity([0.1, 10, 0], mounts[j, 2] + az, *mounts[j, :2])
        ...     return RecordedCycle(0.02 * k, np.full(20, j), az, vr, np.full(20, 5.0))
        >>> out = tracker.update_batch([cycle(k) for k in range(6)])
        >>> bool(out.valid[-1]), np.round(out.state[-1], 3).tolist()
        (True, [0.1, 10.0, 0.0])
        >>> prior, _ = tracker.predict(0.2)  # a hold: the prediction, nothing changed
        >>> out = tracker.update(cycle(10))
        >>> bool(tracker.accepted), tracker.y.shape, tracker.S.shape
        (True, (2,), (2, 2))
    """

    def __init__(
        self,
        mounts: ArrayLike,
        settings: TrackerSettings | dict[str, Any] | None = None,
        *,
        sigma_azimuth: float | None = None,
        sigma_velocity: float | None = None,
        timing: str = "async",
        cycle_periods: ArrayLike | None = None,
        seed: int | np.random.Generator | None = _UNSET,
        pose_offset: float = 0.0,
    ) -> None:
        self.settings = TrackerSettings.from_dict(settings)
        if timing not in TIMINGS:
            raise ValueError(f"timing must be one of {TIMINGS}, got {timing!r}")
        self.timing = timing
        #: resolved once: every radar in every cycle (``"substep"``), else one radar's at a time
        self.synchronised: bool = timing == "substep"
        self.nominal_mounts = as_mount_array(mounts)
        periods = None if cycle_periods is None else np.asarray(cycle_periods, float)
        if periods is not None and (periods.shape != (len(self.nominal_mounts),)):
            raise ValueError(f"cycle_periods must have one entry per mount, got {periods!r}")
        self.cycle_periods = periods
        estimator = self.settings.estimator
        missing = [
            name
            for name, own, given in (
                ("sigma_azimuth", estimator.sigma_azimuth, sigma_azimuth),
                ("sigma_velocity", estimator.sigma_velocity, sigma_velocity),
            )
            if own is None and given is None
        ]
        if missing:
            raise ValueError(f"give the radar's {' and '.join(missing)} (the settings leave None)")
        self.estimator_settings: EstimatorSettings = estimator.for_radar(
            sigma_azimuth if sigma_azimuth is not None else 0.0,
            sigma_velocity if sigma_velocity is not None else 0.0,
        )
        if isinstance(seed, np.random.Generator):
            self.rng = seed
        else:
            self.rng = np.random.default_rng(
                self.estimator_settings.seed if seed is _UNSET else seed
            )
        self.pose_offset = float(pose_offset)
        resolved = self.estimator_settings
        self.calibration: OnlineMountCalibration | None = None
        if resolved.calibrate_mounts:
            self.calibration = OnlineMountCalibration(
                self.nominal_mounts,
                dof=2,
                sigma_azimuth=resolved.sigma_azimuth,
                sigma_velocity=resolved.sigma_velocity,
                every=resolved.calibration_every,
                max_std=resolved.calibration_max_std,
                common_rotation=resolved.calibration_common_rotation,
            )
        self._rate = np.asarray(self.settings.hold_noise, float) ** 2
        self._gate_rate = np.asarray(self.settings.gate_noise, float) ** 2
        self._initial_covariance = np.diag(np.asarray(self.settings.initial_std, float) ** 2)
        self.estimator: EgoMotionEstimator = resolved.build(self.mounts, seed=self.rng)
        self.filter: AsyncEgoMotionFilter | None = None
        self._start_rng = np.random.default_rng(0)
        self._start_estimator: EgoMotionEstimator | None = None
        if not self.synchronised and self.settings.async_estimator == "filter":
            self._start_estimator = resolved.build(self.mounts, seed=self._start_rng)
            s = self.settings
            self.filter = AsyncEgoMotionFilter(
                self.mounts,
                dof=resolved.dof,
                process_model=s.process_model,
                process_noise=s.process_noise,
                gate=s.filter_gate,
                initial_std=s.initial_std,
                fit=self._fit_estimator(self.mounts),
                motion_change_period_s=s.motion_change_period_s,
                motion_change_phase_s=s.motion_change_phase_s,
            )
        self._groups: LatestCycleGroups | None = None
        self.reset()

    def __repr__(self) -> str:
        path = "substep" if self.synchronised else self.settings.async_estimator
        return (
            f"EgoMotionTracker(radars={len(self.nominal_mounts)}, timing={self.timing!r}, "
            f"path={path!r}, dof={self.estimator_settings.dof}, time={self._time})"
        )

    # ------------------------------------------------------------------ state
    @property
    def mounts(self) -> NDArray[np.float64]:
        """``(M, 3)`` the mounts estimated with (calibrated ones once converged)."""
        return self.nominal_mounts if self.calibration is None else self.calibration.mounts

    @property
    def time(self) -> float | None:
        """s, the time of the latest cycle (None since :meth:`reset`)."""
        return self._time

    @property
    def state(self) -> NDArray[np.float64]:
        """``(3,)`` the published state after the latest cycle (a copy)."""
        return self._state.copy()

    @property
    def covariance(self) -> NDArray[np.float64]:
        """``(3, 3)`` its covariance (a copy)."""
        return self._covariance.copy()

    @property
    def pose(self) -> NDArray[np.float64]:
        """``(3,)`` the dead-reckoned pose ``(x, y, yaw)``, ISO world (a copy)."""
        return self._pose.copy()

    @property
    def hold_cycles(self) -> int:
        """Invalid cycles in a row after the latest cycle."""
        return self._hold_cycles

    def reseed(self, seed: int | np.random.Generator | None) -> None:
        """Restart RANSAC's generator in place (what a new tracker with ``seed`` draws)."""
        fresh = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        self.rng.bit_generator.state = fresh.bit_generator.state

    def reset(self, pose: ArrayLike | None = None) -> None:
        """Back to the prior (zero motion); ``pose`` (ISO world, default zero) starts the
        dead reckoning. The mounts' calibration is kept (the same car)."""
        self._state = np.zeros(3)
        self._covariance = self._initial_covariance.copy()
        self._pose = np.zeros(3) if pose is None else np.asarray(pose, float).reshape(3).copy()
        self._hold_cycles = 0
        self._time: float | None = None
        self._last_update_time = -np.inf
        self._ever_valid = False
        if self._groups is not None:
            self._groups.reset()
        if self.filter is not None:
            self.filter.reset()
        self.x_prior: NDArray[np.float64] | None = None
        self.P_prior: NDArray[np.float64] | None = None
        self.y: NDArray[np.float64] | None = None
        self.S: NDArray[np.float64] | None = None
        self.gate_distance = float("nan")
        self.accepted: bool | None = None

    # ------------------------------------------------------------------ steps
    def predict(self, time: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The prior at ``time`` (s): ``(3,)`` state and ``(3, 3)`` covariance; nothing
        changes (a hold is a predict without an update, so ``predict(t)`` then
        ``update(cycle at t)`` equals ``update`` alone).

        ``"filter"``: the filter's process model propagated from its latest cycle (before
        the first valid cycle the published prior: zero); otherwise the held state with
        its covariance grown by ``hold_noise**2 * dt``.

        Raises:
            ValueError: ``time`` is before the tracker's time.
        """
        time = float(time)
        if self._time is not None and time < self._time:
            raise ValueError(f"time {time} s is before the tracker's {self._time} s")
        dt = 0.0 if self._time is None else time - self._time
        if self.filter is not None and self._ever_valid:
            return self.filter.predicted(time)
        return self._state.copy(), self._covariance + np.diag(self._rate * dt)

    def update(
        self, cycle: Any, time: float | None = None, scanned: Sequence[int] | None = None
    ) -> TrackerResult:
        """Process one cycle (``time`` s: default ``cycle.time``; ``scanned``: the radars
        of the cycle, default those of its detections) and record the prior, the
        innovation ``y``, its covariance ``S``, ``gate_distance`` and ``accepted``."""
        time = float(cycle.time if time is None else time)
        dt = 0.0 if self._time is None else time - self._time
        x_prior, p_prior = self.predict(time)
        filter_prior = None if self.filter is None else self.filter.predicted(time)
        held_state, held_covariance = self._state.copy(), self._covariance.copy()
        out = self.update_batch([cycle], [time], None if scanned is None else [scanned])
        self.x_prior, self.P_prior = x_prior, p_prior
        self.gate_distance = float(out.innovation[0])
        self.y = self.S = None
        if self.filter is not None:
            self.accepted = bool(out.valid[0] or out.status[0] == EstimateStatus.UNOBSERVABLE)
            fits = self.filter.last_fits
            if fits is not None and len(fits[0]) == 1:  # one radar: its velocity fit
                radar, z, r, _ok = fits
                h = measurement_matrix(self.mounts, 3)[radar[0]]
                x, p = filter_prior
                self.y = z[0] - h @ x
                self.S = h @ p @ h.T + r[0]
            return out
        self.accepted = bool(out.valid[0])
        if np.all(np.isfinite(out.measurement[0])):
            self.y = out.measurement[0] - held_state
            growth = self._rate if self.synchronised else self._gate_rate
            self.S = out.measurement_covariance[0] + held_covariance + np.diag(growth * dt)
        return out

    def update_batch(
        self,
        cycles: Sequence[Any],
        times: ArrayLike | None = None,
        scanned: Sequence[Sequence[int]] | None = None,
    ) -> TrackerResult:
        """Process ``C`` cycles in time order in one pass (an env step's, a recording's
        chunk): the same results as :meth:`update` on each in turn.

        Args:
            cycles: objects with ``(N,)`` ``sensor`` (mount row), ``azimuth`` (rad, sensor
                frame), ``radial_velocity`` (m/s, positive receding).
            times: ``(C,)`` s; default each cycle's ``time``.
            scanned: the radars of each cycle (default: those of its detections).

        Raises:
            ValueError: lengths differ, times decrease or precede the tracker's time.
        """
        cycles = list(cycles)
        times = np.asarray([c.time for c in cycles] if times is None else times, float)
        times = times.reshape(-1)
        if len(times) != len(cycles) or not len(cycles):
            raise ValueError("update_batch needs one time per cycle and at least one cycle")
        if not finite_non_decreasing(times.tolist()):
            raise ValueError("cycle times must be finite and non-decreasing")
        if self._time is not None and times[0] < self._time:
            raise ValueError(f"cycle time {times[0]} s is before the tracker's {self._time} s")
        if scanned is None:
            scanned = [tuple(np.unique(c.sensor).tolist()) for c in cycles]
        dt = np.empty(len(times))  # s since the previous cycle (0 for the first after reset)
        dt[0] = 0.0 if self._time is None else times[0] - self._time
        np.subtract(times[1:], times[:-1], out=dt[1:])
        tic = clock.perf_counter()
        if self.filter is not None:
            parts = self._filtered(times, cycles, scanned, dt)
        else:
            parts = self._estimated(times, cycles, scanned, dt)
        seconds = clock.perf_counter() - tic
        return self._finish(times, dt, seconds, *parts)

    # ------------------------------------------------------------------ internals
    def _fit_estimator(self, mounts: NDArray) -> EgoMotionEstimator:
        return fit_estimator(self.estimator_settings, mounts, self.rng)

    def _grouped(self, times, cycles, scanned) -> list[Any]:
        if self._groups is None:
            window = self.settings.group_window_s
            if window is None:
                if self.cycle_periods is None:
                    raise ValueError("groups need settings.group_window_s or cycle_periods")
                window = float(np.max(self.cycle_periods)) * (1.0 + 1e-6)
            self._groups = LatestCycleGroups(window)
        return [
            self._groups.push(t, sc, c.sensor, c.azimuth, c.radial_velocity)
            for t, sc, c in zip(times, scanned, cycles, strict=True)
        ]

    def _filtered(self, times, cycles, scanned, dt):
        """The asynchronous filter on the cycles; the published (held) states."""
        first = None
        if self.filter.time is None and len(scanned[0]) > 1:
            first = self._start_filter(times[0], cycles[0])
        skip = 0 if first is None else 1
        parts = [] if first is None else [first]
        if len(cycles) > skip:
            res = self.filter.push_batch(
                times[skip:],
                [c.sensor for c in cycles[skip:]],
                [c.azimuth for c in cycles[skip:]],
                [c.radial_velocity for c in cycles[skip:]],
                scanned=scanned[skip:],
            )
            parts.append(
                (res.state, res.covariance, res.valid, res.status, res.reason,
                 res.innovation, res.n_inliers, res.stationary)
            )  # fmt: skip
        if len(parts) == 1:  # the filter's arrays are this batch's own
            state, covariance, valid, status, reason, innovation, n_inliers, stationary = parts[0]
        else:
            state, covariance, valid, status, reason, innovation, n_inliers = (
                np.concatenate([p[k] for p in parts]) for k in range(7)
            )
            stationary = tuple(m for p in parts for m in p[7])
        # before the first valid cycle the filter's state is not an estimate: the prior
        ever = np.logical_or.accumulate(valid) | self._ever_valid
        held = hold_valid(
            state,
            ever,
            covariance,
            initial_state=self._state,
            initial_covariance=self._covariance,
            variance_rate=self._rate,
            dt=dt,
        )
        if self.calibration is not None:
            self._calibrate(self._grouped(times, cycles, scanned), state, valid)
        measurement = np.where(valid[:, None], state, np.nan)
        measurement_cov = np.where(valid[:, None, None], covariance, np.nan)
        return (
            held.states, held.covariances, valid, measurement, measurement_cov,
            status.astype(np.int64), list(reason), innovation,
            np.array([len(c.sensor) for c in cycles], dtype=np.int64), n_inliers,
            stationary, times.copy(),
        )  # fmt: skip

    def _start_filter(self, time: float, cycle: Any) -> tuple[Any, ...] | None:
        """The first cycle after reset, when several radars are in it (the env's reset
        scan): the multi-radar estimate, and the filter started from it (``None``, and
        the filter untouched, when that estimate is not valid).

        Fitted one radar after the other against the wide prior, the first radar's fit is
        accepted whatever it is: a few detections, some of them moving or clutter, can
        give a velocity off by tens of m/s, and the next radars' fits only pull the state
        part of the way back (measured: 4 of 381 reset estimates of highway-fast with
        ``detection_probability=0.5`` off by 2-3.5 rad/s, reported valid). The consensus
        of all radars' detections (RANSAC) rejects those detections instead; the cycle is
        used once (the filter does not update with it again).
        """
        # on a copy of RANSAC's stream: the filter's fits draw what they drew without it
        self._start_rng.bit_generator.state = self.rng.bit_generator.state
        with np.errstate(invalid="ignore", divide="ignore"):
            first = self._start_estimator.estimate_batch(*stack_cycles([cycle]))
        state, covariance = np.asarray(first.state, float), np.asarray(first.covariance, float)
        if not (
            bool(first.valid[0]) and np.isfinite(state).all() and np.isfinite(covariance).all()
        ):
            return None
        self.filter.reset(time, state[0], covariance[0])
        mask = np.asarray(first.stationary[0], bool)[: len(cycle.sensor)]
        return (
            state, covariance, np.ones(1, bool), np.zeros(1, np.int64), ("ok",),
            np.full(1, np.nan), np.array([np.count_nonzero(mask)], np.int64), (mask,),
        )  # fmt: skip

    def _estimated(self, times, cycles, scanned, dt):
        """The multi-radar estimator on every cycle (or group), one batch; gate, hold."""
        if not self.synchronised:  # groups: the other radars' latest cycles
            inputs = self._grouped(times, cycles, scanned)
            sensor, azimuth, radial, mask = stack_cycles(inputs)
            estimate_time = np.array([g.time for g in inputs], dtype=float)
        else:
            inputs = cycles
            sensor, azimuth, radial, mask = stack_radar_cycles(cycles)
            estimate_time = times.copy()
        with np.errstate(invalid="ignore", divide="ignore"):  # empty cycles: flagged invalid
            batch = self.estimator.estimate_batch(sensor, azimuth, radial, mask)
        states = np.asarray(batch.state, float)
        covariances = np.asarray(batch.covariance, float)
        valid = np.asarray(batch.valid, bool) & np.all(np.isfinite(states), axis=1)
        status = np.asarray(batch.status, np.int64).copy()
        reasons = list(batch.reason)
        distance = np.full(len(cycles), np.nan)
        if not self.synchronised and self.settings.innovation_gate is not None:
            kept = gate_innovations(
                states,
                covariances,
                valid,
                initial_state=self._state,
                initial_covariance=self._covariance,
                variance_rate=self._gate_rate,
                dt=dt,
                threshold=self.settings.innovation_gate,
                max_rejections=2 * len(self.nominal_mounts),
                distances=distance,
            )
            for b in np.flatnonzero(valid & ~kept):
                status[b], reasons[b] = _GATED, _GATED_REASON
            valid = kept
        self._calibrate(inputs, states, valid)
        held = hold_valid(
            states,
            valid,
            covariances,
            initial_state=self._state,
            initial_covariance=self._covariance,
            initial_hold_cycles=self._hold_cycles,
            variance_rate=self._rate,
            dt=dt,
        )
        masks = np.asarray(batch.stationary, bool)
        stationary = tuple(masks[b, : len(c.sensor)] for b, c in enumerate(cycles))
        return (
            held.states, held.covariances, valid, states, covariances, status, reasons,
            distance, np.asarray(mask.sum(axis=1), np.int64), np.asarray(batch.n_inliers),
            stationary, estimate_time,
        )  # fmt: skip

    def _calibrate(self, inputs: list[Any], states: NDArray, valid: NDArray) -> None:
        """Feed the online calibration; re-build the estimators when its mounts change."""
        if self.calibration is None or not self.calibration.push(inputs, states, valid):
            return
        mounts = self.calibration.mounts
        self.estimator = self.estimator_settings.build(mounts, seed=self.rng)
        if self._start_estimator is not None:
            self._start_estimator = self.estimator_settings.build(mounts, seed=self._start_rng)
        if self.filter is not None:
            self.filter.set_mounts(mounts, self._fit_estimator(mounts))

    def _finish(
        self, times, dt, seconds, states, covariances, valid, measurement, measurement_cov,
        status, reasons, innovation, n_detections, n_inliers, stationary, estimate_time,
    ) -> TrackerResult:  # fmt: skip
        """Hold counts, freshness, dead reckoning; carry the state to the next batch."""
        # per cycle, on plain values (a step has a few cycles): the cycles held in a row,
        # the time of the last update so far, and whether the state is fresh (valid, or
        # a filter's prediction from an update less than a radar period before)
        ok_list, time_list = valid.tolist(), times.tolist()
        count, last = self._hold_cycles, self._last_update_time
        window = None
        if self.filter is not None and self.cycle_periods is not None:
            # the slowest radar's period (finite periods: the max of the floats is np.max's)
            periods = np.asarray(self.cycle_periods, float).reshape(-1).tolist()
            window = max(periods) * (1.0 + 1e-6)
        holds, fresh = [], []
        for b, (ok, time) in enumerate(zip(ok_list, time_list, strict=True)):
            count = 0 if ok else count + 1
            holds.append(count)
            if ok and time > last:
                last = time
            age = time - last
            predicted = not ok and window is not None and age <= window
            if predicted:
                since = f"{1e3 * age:.0f} ms before"
                reasons[b] = f"ok (prediction from the update {since}; {reasons[b]})"
            fresh.append(ok or predicted)
        poses = dead_reckon(
            self._pose, self._state, states, dt, self.pose_offset, self.synchronised
        )
        self._pose = poses[-1].copy()
        self._state = states[-1].copy()
        self._covariance = covariances[-1].copy()
        self._hold_cycles = count
        self._time = time_list[-1]
        self._last_update_time = last
        self._ever_valid = self._ever_valid or any(ok_list)
        held = np.array(holds, dtype=np.int64)
        return TrackerResult(
            time=times.copy(),
            estimate_time=np.asarray(estimate_time, float),
            state=np.asarray(states, float),
            covariance=np.asarray(covariances, float),
            valid=valid.copy(),
            fresh=np.array(fresh, dtype=bool),
            status=np.asarray(status, np.int64),
            reason=tuple(str(r) for r in reasons),
            held=~valid,
            hold_cycles=held,
            measurement=np.asarray(measurement, float),
            measurement_covariance=np.asarray(measurement_cov, float),
            innovation=np.asarray(innovation, float),
            n_detections=np.asarray(n_detections, np.int64),
            n_inliers=np.asarray(n_inliers, np.int64),
            stationary=tuple(np.asarray(m, bool).copy() for m in stationary),
            pose=poses,
            dt=dt,
            seconds=seconds,
        )
