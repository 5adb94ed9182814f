"""An asynchronous ego-motion filter: one radar's cycle at a time (NumPy; numba loop).

Unsynchronised radars deliver one radar's cycle at a time. One radar alone sees only its
own velocity over ground ``u_j`` (2-D, vehicle frame): a stationary target gives
``-v_D = u_j . (cos theta, sin theta)`` with ``theta = beta_j + theta_s``, and the rigid
body relates it linearly to the motion state (``shared/notes/estimation.md``)::

    u_j = H_j s,   H_j = [[-y_j, 1, 0],      (u_x = vx - yaw_rate * y_j)
                          [ x_j, 0, 1]]      (u_y = vy + yaw_rate * x_j)

(2 DOF: the first two columns). :class:`AsyncEgoMotionFilter` therefore

1. fits each radar's cycle alone, robustly: the package's estimator (RANSAC, then
   LSQ/wLSQ/ODR with the same noise model) run on a *virtual* radar at ``(1, 0,
   beta_j)``, whose 2-DOF state ``(yaw_rate, vx)`` is exactly ``(u_y, u_x)``
   (:func:`sensor_velocity_estimator`); all cycles of a batch in one compiled call;
2. propagates the motion state to the cycle's time with a stated process model
   (:mod:`~radar_ego_env.estimation.process_models`): ``"random_walk"`` (white noise of
   ``process_noise**2`` per second), ``"constant_acceleration"`` (state ``(s, ds/dt)``,
   white jerk) or ``"piecewise_constant"`` (constant between changes, a simulation's
   sub-steps, a jump of variance ``process_noise**2 * period`` at each);
3. gates the fit against the prediction: squared Mahalanobis distance of the
   innovation ``z - H x`` under ``H P H^T + R`` (2 degrees of freedom) above ``gate`` is
   rejected (status :attr:`EstimateStatus.INNOVATION_GATE`). Rejected fits start a
   candidate track (re-acquisition: from the prediction with the prior's covariance,
   updated by each further rejected fit consistent with it, restarted by one that is
   not); after ``max_rejections`` rejections in a row (a refit on the detections
   consistent with the prediction, which agrees with it by construction, neither ends
   nor adds to them) it replaces the track, so a change
   of the motion faster than any gate (highway-env's crashed car loses a fifth of its
   speed per 0.2 s sub-step) is followed and the filter cannot lock out. While it is
   undecided, the held prediction's covariance is widened by ``d d^T`` (``d``: the
   candidate's state minus the prediction), so a held value admits the change the
   rejected fits show;
4. updates with the Kalman update (Joseph form): 2-D measurement, a ``dof x dof``
   (or ``2 dof``) state.

A cycle in which several radars scanned (synchronised radars, or every radar at reset)
is processed as one update per radar at the same time. Each cycle reports the posterior
state and covariance at its time, the incoming cycle's stationary mask (the fit's
inliers when accepted), validity, :class:`EstimateStatus` and reason. An invalid cycle
(fit failed, gated, or a direction of the state still determined by the prior) reports
the predicted state and covariance (what holding the estimate means for a filter).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation import process_models
from radar_ego_env.estimation._async_kernels import (
    jump_in_place,
    predict_in_place,
    prepare_compiled,
    run_filter_compiled,
    run_filter_python,
)
from radar_ego_env.estimation._async_single import (
    collect_single_radar,
    fit_one_radar,
    fit_reason,
    loop_parameters,
    stack_single_radar,
    warm_result_rows,
)
from radar_ego_env.estimation.async_filter_result import AsyncFilterResult
from radar_ego_env.estimation.estimator import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.model import as_mount_array
from radar_ego_env.estimation.process_models import PROCESS_MODELS, PROCESS_NOISE
from radar_ego_env.estimation.result import EstimateStatus
from radar_ego_env.estimation.step_arrays import finite_non_decreasing

__all__ = [
    "DEFAULT_FADE",
    "DEFAULT_GATE",
    "PROCESS_MODELS",
    "PROCESS_NOISE",
    "AsyncEgoMotionFilter",
    "AsyncFilterResult",
    "measurement_matrix",
    "prepare_filter_kernels",
    "sensor_velocity_estimator",
    "virtual_mounts",
]

#: chi-square quantile of 2 degrees of freedom at 1 - 1e-4 (``scipy.stats.chi2.ppf``).
DEFAULT_GATE = 18.420680743952367
#: fits up to this many times the gate are accepted with a faded prediction (see ``fade``)
DEFAULT_FADE = 5.0
#: prior std of the accelerations (rad/s^2, m/s^2, m/s^2) for the constant-acceleration model
ACCELERATION_PRIOR_STD = (2.0, 3.0, 1.0)
#: the state counts as determined by the data once every variance fell to this share of the
#: prior's (latched until :meth:`AsyncEgoMotionFilter.reset`): the std at a quarter of the
#: prior's, the data carrying 15 times the prior's information in every direction, while a
#: direction no radar sees stays at the prior's variance or above (the process noise only
#: adds). With the wrapper's prior (1 rad/s, 40 m/s, 10 m/s) that is 0.25 rad/s of yaw rate:
#: noisy radars (sigma_velocity 1 m/s) under highway-env's process noise settle at 0.12-0.21
#: rad/s (5-95 %), which an earlier 0.01 (0.1 rad/s) declared "not determined" for good in
#: two thirds of their cycles; a looser 0.25 let the pilot of
#: tests/evaluation/test_pilot_fallback.py steer on the first, barely determined cycles.
OBSERVABLE_VARIANCE_RATIO = 0.0625

_GATED = int(EstimateStatus.INNOVATION_GATE)
_UNOBSERVABLE = int(EstimateStatus.UNOBSERVABLE)


def measurement_matrix(mounts: ArrayLike, dof: int) -> NDArray[np.float64]:
    """``(M, 2, dof)``: radar ``j``'s vehicle-frame velocity ``u_j = H_j s`` (m/s)."""
    m = as_mount_array(mounts)
    h = np.zeros((len(m), 2, 3))
    h[:, 0, 0], h[:, 0, 1] = -m[:, 1], 1.0
    h[:, 1, 0], h[:, 1, 2] = m[:, 0], 1.0
    return h[:, :, :dof].copy()


def virtual_mounts(mounts: ArrayLike) -> NDArray[np.float64]:
    """``(M, 3)`` the radars moved to ``(1, 0, beta_j)`` (see :func:`sensor_velocity_estimator`)."""
    m = as_mount_array(mounts)
    return np.column_stack([np.ones(len(m)), np.zeros(len(m)), m[:, 2]])


def sensor_velocity_estimator(mounts: ArrayLike, **options: Any) -> EgoMotionEstimator:
    """An estimator of each radar's own velocity from its cycle alone.

    The radars are replaced by virtual ones at ``(1, 0, beta_j)`` and fitted with 2 DOF:
    the rows ``[x sin(theta) - y cos(theta), cos(theta)] = [sin(theta), cos(theta)]`` make
    the state ``(yaw_rate, vx)`` the velocity ``(u_y, u_x)`` (m/s, vehicle frame) of the
    radar that saw the detections, with RANSAC, the solvers and their noise model
    unchanged (the azimuth gradient of ``u . (cos, sin)`` is the 2-DOF one).

    Args:
        mounts: ``(M, 3)`` the real mounts (only the yaws are used).
        options: :class:`EgoMotionEstimator` keyword arguments except ``dof``.
    """
    virtual = virtual_mounts(mounts)
    options = dict(options)
    if options.get("min_inliers") is not None:
        options["min_inliers"] = max(int(options["min_inliers"]), 3)
    return EgoMotionEstimator(virtual, dof=2, **options)


def prepare_filter_kernels(
    n: int = 2, dof: int = 2, model: int = 0, kernel: str = "numba", prior: NDArray | None = None
) -> None:
    """Load (on a machine's first run: compile) the filter's kernels, once a process, with
    the argument types of every push (announced as "the filter kernels"): a state of ``n``
    (``dof``, process model code ``model``) and its ``(n, n)`` prior covariance ``prior``
    (default the identity); the kernels' one specialisation, whatever these values."""
    prior = np.eye(n) if prior is None else prior
    prepare_compiled(n, dof, model, kernel, also=[
        partial(warm_result_rows, n, dof, np.diag(prior)[:dof])
    ])  # fmt: skip


class AsyncEgoMotionFilter:
    """Kalman filter of ``(yaw_rate, vx, vy)`` fed one radar's cycle at a time.

    Args:
        mounts: ``(M, 3)`` mounting poses ``(x [m], y [m], yaw [rad])``, ISO vehicle frame.
        dof: 2 (``vy = 0``: only ``(yaw_rate, vx)`` is filtered) or 3.
        process_model: ``"random_walk"``, ``"constant_acceleration"`` or
            ``"piecewise_constant"`` (needs ``motion_change_period_s``).
        process_noise: ``(3,)`` per sqrt(s) for (yaw_rate, vx, vy): random walk and
            piecewise constant in (rad/s, m/s, m/s), constant acceleration in (rad/s^2,
            m/s^2, m/s^2); ``None`` = :data:`PROCESS_NOISE` ``["car"]``. Zero makes the
            filter the batch least-squares fit of all cycles so far (with the prior).
        gate: innovation gate (chi-square, 2 degrees of freedom); ``inf`` turns it off.
        fade: fits with a squared distance between ``gate`` and ``fade * gate`` are
            accepted after scaling the prediction's covariance by ``distance / gate``
            (fading memory: the motion changed faster than the process model says); beyond
            it they are rejected; ``<= 1`` rejects everything beyond ``gate``. With
            ``"piecewise_constant"``, whose jumps bound every commanded change, a fit beyond
            the gate is first refitted on the detections consistent with the prediction.
        max_rejections: rejected fits in a row after which the candidate track they
            started replaces the track (re-acquisition; see the module; default ``2 M``).
        initial_state, initial_std: the prior (zero state; (rad/s, m/s, m/s) std); with
            constant acceleration the accelerations start at 0 with
            :data:`ACCELERATION_PRIOR_STD`.
        fit: options of the per-radar fit (:func:`sensor_velocity_estimator`, i.e.
            :class:`EgoMotionEstimator` keyword arguments except ``dof``: ``solver``,
            ``sigma_azimuth``, ``sigma_velocity``, ``seed``, ``kernel``, RANSAC...).
        motion_change_period_s, motion_change_phase_s: s, ``"piecewise_constant"`` only: the
            motion changes at ``phase + k * period`` (``k`` integer, the cycles' clock) only
            (:func:`~radar_ego_env.estimation.process_models.propagation`).

    Examples:
        >>> import numpy as np
        >>> from radar_ego_env.estimation import stationary_radial_velocity
        >>> mounts = np.array([[3.5, 0.8, 0.7], [3.5, -0.8, -0.7], [-1.0, 0.8, 2.4]])
        >>> f = AsyncEgoMotionFilter(mounts, dof=2, fit={"seed": 0, "sigma_velocity": 0.05})
        >>> az = np.linspace(-0.6, 0.6, 20)
        >>> for k in range(6):
        ...     j = k % 3
        ...     vr = stationary_radial_velocity([0.1, 10, 0], mounts[j, 2] + az, *mounts[j, :2])
        ...     out = f.push(0.02 * k, np.full(20, j), az, vr)
        >>> bool(out.valid[0]), np.round(out.state[0], 3).tolist()
        (True, [0.1, 10.0, 0.0])
    """

    def __init__(
        self,
        mounts: ArrayLike,
        dof: int = 3,
        *,
        process_model: str = "constant_acceleration",
        process_noise: Sequence[float] | None = None,
        gate: float = DEFAULT_GATE,
        fade: float = DEFAULT_FADE,
        max_rejections: int | None = None,
        initial_state: ArrayLike | None = None,
        initial_std: Sequence[float] = (1.0, 40.0, 10.0),
        fit: dict[str, Any] | EgoMotionEstimator | None = None,
        motion_change_period_s: float | None = None,
        motion_change_phase_s: float = 0.0,
    ) -> None:
        self.mounts = as_mount_array(mounts)
        if dof not in (2, 3) or isinstance(dof, bool):
            raise ValueError(f"dof must be 2 or 3, got {dof!r}")
        noise, self.motion_changes = process_models.check_process(  # (period, phase) s or None
            process_model, process_noise, motion_change_period_s, motion_change_phase_s
        )
        std = np.asarray(initial_std, dtype=float)
        if std.shape != (3,) or not np.all(std > 0) or not np.all(np.isfinite(std)):
            raise ValueError(f"initial_std must be 3 finite values > 0, got {initial_std!r}")
        if not float(gate) > 0:
            raise ValueError(f"gate must be > 0, got {gate!r}")
        self.dof = int(dof)
        self.process_model, self.process_noise, self.gate = process_model, noise, float(gate)
        self.fade = float(fade)
        if not self.fade >= 0:
            raise ValueError(f"fade must be >= 0, got {fade!r}")
        rejections = 2 * len(self.mounts) if max_rejections is None else max_rejections
        self.max_rejections = int(rejections)
        self._model = int(process_model == "constant_acceleration")  # the kernel's model
        self._n = self.dof * (1 + self._model)
        self._q2 = noise[: self.dof] ** 2
        start = np.zeros(3) if initial_state is None else np.asarray(initial_state, float)
        self._x0 = np.zeros(self._n)
        self._x0[: self.dof] = start[: self.dof]
        variances = std[: self.dof] ** 2
        if self._model == 1:
            variances = np.concatenate(
                [variances, np.asarray(ACCELERATION_PRIOR_STD)[: self.dof] ** 2]
            )
        self._p0 = np.diag(variances)
        # the motion's prior variances, as the warmed kernel took them (a read-only view)
        self._prior_variances = np.diag(self._p0)[: self.dof]
        self.set_mounts(self.mounts, fit)
        prepare_filter_kernels(self._n, self.dof, self._model, self.fit_estimator.kernel, self._p0)
        self.last_fits: tuple[NDArray, NDArray, NDArray, NDArray] | None = None
        """The last push's per-radar fits since :meth:`reset`: radar ``(P,)``, velocity
        ``z`` ``(P, 2)`` (m/s, vehicle frame), its covariance ``(P, 2, 2)``, usable ``(P,)``
        (for inspection)."""
        self.reset()

    def __repr__(self) -> str:
        return (
            f"AsyncEgoMotionFilter(radars={len(self.mounts)}, dof={self.dof}, "
            f"process_model={self.process_model!r}, process_noise={self.process_noise.tolist()}, "
            f"gate={self.gate:.4g}, fade={self.fade:g}, fit={self.fit_estimator.solver!r})"
        )

    def set_mounts(
        self, mounts: ArrayLike, fit: dict[str, Any] | EgoMotionEstimator | None = None
    ) -> None:
        """Use other mounts from now on (e.g. calibrated ones); the state is kept.

        ``fit``: options of the per-radar fit, or a ready 2-DOF estimator on
        :func:`virtual_mounts` (default: the current fit's settings on the new mounts).
        """
        mounts = as_mount_array(mounts)
        if len(mounts) != len(self.mounts):
            raise ValueError(f"expected {len(self.mounts)} mounts, got {len(mounts)}")
        if isinstance(fit, EgoMotionEstimator):
            if fit.dof != 2 or not np.allclose(fit.mount_array, virtual_mounts(mounts)):
                raise ValueError("fit must be a 2-DOF estimator on virtual_mounts(mounts)")
            estimator, self._fit_options = fit, None
        else:
            if fit is None and hasattr(self, "fit_estimator"):
                if self._fit_options is None:
                    raise ValueError("the fit was given as an estimator: pass one for the mounts")
                fit = self._fit_options
            self._fit_options = dict(fit or {})
            estimator = sensor_velocity_estimator(mounts, **self._fit_options)
        self.mounts = mounts
        self._h = np.zeros((len(mounts), 2, self._n))  # H_j, zero for the accelerations
        self._h[:, :, : self.dof] = measurement_matrix(mounts, self.dof)
        self.fit_estimator = estimator
        # the fit's vehicle-frame azimuths are the filter's (virtual mounts keep the yaws)
        self._fit_shares_yaws = bool(np.array_equal(estimator.mount_array[:, 2], mounts[:, 2]))

    # ------------------------------------------------------------------ state
    def reset(
        self,
        time: float | None = None,
        state: ArrayLike | None = None,
        covariance: ArrayLike | None = None,
    ) -> None:
        """Back to the prior; the first cycle after it is not propagated (``time``: s).

        ``state`` ``(3,)`` and ``covariance`` ``(3, 3)`` replace the prior's motion part
        (e.g. a multi-radar estimate of the first cycle), the accelerations keep theirs.
        """
        self._x = self._x0.copy()
        self._p = self._p0.copy()
        if state is not None:
            d = self.dof
            self._x[:d] = np.asarray(state, float)[:d]
            block = np.asarray(covariance, float)[:d, :d]
            self._p[:d, :] = self._p[:, :d] = 0.0
            self._p[:d, :d] = block
        self._time = None if time is None else float(time)
        self._rejected = 0
        self._candidate_x = np.zeros(self._n)  # the re-acquisition's track (while rejecting)
        self._candidate_p = np.zeros((self._n, self._n))
        self._observed = False
        self.last_fits = None

    def predicted(self, time: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The prior at ``time`` (s): ``(3,)`` state and ``(3, 3)`` covariance propagated
        from the filter's time by the process model, without changing the filter (a
        hold). Before the first cycle after :meth:`reset`: the prior itself.

        Raises:
            ValueError: ``time`` is before the filter's time.
        """
        x, p = self._x.copy(), self._p.copy()
        if self._time is not None:
            if float(time) < self._time:
                raise ValueError(f"time {time} s is before the filter's {self._time} s")
            steps = process_models.propagation([time], self._time, self.motion_changes, self._q2)
            predict_in_place(x, p, steps[0][0], self._model, self._q2, self.dof)
            jump_in_place(p, steps[1][0])
        state, covariance = self._embed(x[None], p[None])
        return state[0], covariance[0]

    @property
    def time(self) -> float | None:
        """s, time of the filter's state (None before the first cycle)."""
        return self._time

    @property
    def state(self) -> NDArray[np.float64]:
        """``(3,)`` current ``(yaw_rate, vx, vy)`` (a copy)."""
        return self._embed(self._x[None], self._p[None])[0][0]

    @property
    def covariance(self) -> NDArray[np.float64]:
        """``(3, 3)`` current covariance (a copy)."""
        return self._embed(self._x[None], self._p[None])[1][0]

    def _embed(self, x: NDArray, p: NDArray) -> tuple[NDArray, NDArray]:
        d = self.dof
        state = np.zeros((len(x), 3))
        cov = np.zeros((len(x), 3, 3))
        state[:, :d] = x[:, :d]
        cov[:, :d, :d] = p[:, :d, :d]
        return state, cov

    # ------------------------------------------------------------------ cycles
    def push(
        self,
        time: float,
        sensor: ArrayLike,
        azimuth: ArrayLike,
        radial_velocity: ArrayLike,
        range: ArrayLike | None = None,
        scanned: Sequence[int] | None = None,
    ) -> AsyncFilterResult:
        """Process one cycle at ``time`` (s): ``(N,)`` sensor index, azimuth (rad, sensor
        frame), radial velocity (m/s, positive receding); ``range`` (m) is accepted and
        not needed. ``scanned``: the radars of the cycle (default: those in ``sensor``)."""
        del range
        return self.push_batch(
            [time], [sensor], [azimuth], [radial_velocity], None if scanned is None else [scanned]
        )

    def push_batch(
        self,
        times: ArrayLike,
        sensors: Sequence[ArrayLike],
        azimuths: Sequence[ArrayLike],
        radial_velocities: Sequence[ArrayLike],
        scanned: Sequence[Sequence[int]] | None = None,
    ) -> AsyncFilterResult:
        """Process ``B`` cycles in time order (one compiled fit call for all of them).

        Raises:
            ValueError: lengths differ, times decrease, or a sensor index has no mount.
        """
        times = np.asarray(times, dtype=float).reshape(-1)
        count = len(times)
        if not (len(sensors) == len(azimuths) == len(radial_velocities) == count):
            raise ValueError("times, sensors, azimuths and radial_velocities differ in length")
        if scanned is not None and len(scanned) != count:
            raise ValueError("scanned must have one entry per cycle")
        if not finite_non_decreasing(times.tolist()):
            raise ValueError("cycle times must be finite and non-decreasing")
        if count and self._time is not None and times[0] < self._time:
            raise ValueError(f"cycle time {times[0]} s is before the filter's {self._time} s")
        single = stack_single_radar(
            sensors, azimuths, radial_velocities, scanned, len(self.mounts)
        )  # unsynchronised radars: one radar a cycle, whole arrays
        trig = None
        if single is not None:
            parts, sizes, stacked = single
            fits, trig = fit_one_radar(self.fit_estimator, stacked)
        else:
            parts, owners, pieces = self._split(sensors, azimuths, radial_velocities, scanned)
            fits, stacked = self._fit(pieces)
        part_times = times if single is not None else times[[b for b, _j in parts]]
        steps = process_models.propagation(part_times, self._time, self.motion_changes, self._q2)
        out = self._filter(parts, fits, stacked, *steps, trig)
        if parts:  # the state's time: a cycle of no radar (nothing scanned) moves nothing
            self._time = float(times[parts[-1][0]])
        if single is not None:
            fields, self._observed = collect_single_radar(
                times, sizes, fits, *out, n=self._n, dof=self.dof,
                prior_variances=self._prior_variances, observed=self._observed,
                ratio=OBSERVABLE_VARIANCE_RATIO, codes=(_GATED, _UNOBSERVABLE),
                fit_reason=fit_reason(self.fit_estimator, fits),
                compiled=self.fit_estimator.kernel == "numba",
            )  # fmt: skip
            return AsyncFilterResult(**fields)
        return self._collect(times, sensors, parts, owners, fits, *out)

    def _split(self, sensors, azimuths, radial_velocities, scanned):
        """Each cycle's detections by radar: ``(cycle, radar)`` parts in order."""
        n_mounts = len(self.mounts)
        parts: list[tuple[int, int]] = []
        owners: list[NDArray[np.int64]] = []
        pieces: list[tuple[NDArray, NDArray, NDArray]] = []
        for b, (s, a, v) in enumerate(zip(sensors, azimuths, radial_velocities, strict=True)):
            s = np.asarray(s).reshape(-1)
            a = np.asarray(a, dtype=float).reshape(-1)
            v = np.asarray(v, dtype=float).reshape(-1)
            if not (s.shape == a.shape == v.shape):
                raise ValueError(f"cycle {b}: sensor, azimuth and radial_velocity differ in shape")
            lo = hi = -1
            if s.size:
                if s.dtype.kind not in "iu":
                    raise ValueError(f"cycle {b}: sensor indices must be integers")
                lo, hi = int(s.min()), int(s.max())
                if lo < 0 or hi >= n_mounts:
                    raise ValueError(f"cycle {b}: sensor indices must be in [0, {n_mounts})")
            one = scanned is not None and len(scanned[b]) == 1 and (lo == hi == int(scanned[b][0]))
            if one or (scanned is None and s.size and lo == hi):  # one radar: no split needed
                parts.append((b, lo))
                owners.append(np.arange(s.size))
                pieces.append((s.astype(np.int64, copy=False), a, v))
                continue
            radars = set(np.unique(s).tolist())
            if scanned is not None:
                radars |= {int(j) for j in scanned[b]}
            for j in sorted(radars):
                idx = np.flatnonzero(s == j)
                parts.append((b, j))
                owners.append(idx)
                pieces.append((s[idx].astype(np.int64), a[idx], v[idx]))
        return parts, owners, pieces

    def _fit(self, pieces):
        """The per-radar fits of all parts (one compiled batch) and the stacked inputs."""
        if not pieces:
            return None, None
        stacked = stack_cycles(pieces)
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.fit_estimator.estimate_batch(*stacked), stacked

    def _filter(self, parts, fits, stacked, dt, jumps, trig=None):
        n = self._n
        count = len(parts)
        out = np.zeros((count, 3 + n + n * n))
        width = 0 if stacked is None else stacked[1].shape[1]
        masks = np.zeros((count, width), dtype=bool)
        if not count:
            self.last_fits = None
            return out, masks
        radar = np.array([j for _b, j in parts], dtype=np.int64)
        h = self._h[radar]
        # (u_x, u_y) from the fit's (yaw_rate', vx') and its covariance (both reversed)
        z = np.asarray(fits.state, float)[:, 1::-1]
        r = np.asarray(fits.covariance, float)[:, 1::-1, 1::-1]
        fit_ok = np.asarray(fits.valid, bool) & np.isfinite(z).all(axis=1)
        fit_ok &= np.isfinite(r).all(axis=(1, 2))
        r = np.where(fit_ok[:, None, None], r, 0.0)
        z = np.where(fit_ok[:, None], z, 0.0)
        self.last_fits = (radar, z, r, fit_ok)  # each part's radar, velocity fit and its cov
        sensor, azimuth, radial, mask = stacked
        if trig is not None and self._fit_shares_yaws:  # the fit's cosines: the same values
            use, cos, sin = trig
            cs = np.zeros((*cos.shape, 2))  # (cos, sin) of the usable detections, else 0
            np.copyto(cs[..., 0], cos, where=use)
            np.copyto(cs[..., 1], sin, where=use)
        else:
            theta = self.mounts[:, 2][np.where(mask, sensor, 0)] + azimuth
            use = np.asarray(mask, bool) & np.isfinite(theta) & np.isfinite(radial)
            theta = np.where(use, theta, 0.0)
            cs = np.where(use[..., None], np.stack([np.cos(theta), np.sin(theta)], axis=-1), 0.0)
        vd = np.where(use, radial, 0.0)
        est = self.fit_estimator
        params = loop_parameters(
            est.sigma_velocity,
            est.sigma_azimuth,
            est.inlier_threshold,
            est.min_inliers,
            self.fade,
            self.motion_changes is not None,
        )
        run = run_filter_compiled if est.kernel == "numba" else run_filter_python
        self._rejected = int(
            run(
                dt, h, z, r, fit_ok, cs, vd, use, params, self._x, self._p, self._model,
                self._q2, self.dof, self.gate, self.max_rejections, self._rejected, out, masks,
                self._candidate_x, self._candidate_p, self._p0, jumps,
            )
        )  # fmt: skip
        return out, masks

    def _collect(self, times, sensors, parts, owners, fits, out, guided) -> AsyncFilterResult:
        n, d, count = self._n, self.dof, len(times)
        x_all = out[:, 3 : 3 + n]
        p_all = out[:, 3 + n :].reshape(-1, n, n)
        state, cov = self._embed(self._x[None].repeat(count, 0), self._p[None].repeat(count, 0))
        valid = np.zeros(count, bool)
        status = np.zeros(count, np.int64)
        innovation = np.full(count, np.nan)
        n_inliers = np.zeros(count, np.int64)
        masks = [np.zeros(np.asarray(s).reshape(-1).shape[0], bool) for s in sensors]
        reasons = ["no radar in the cycle"] * count
        accepted = np.zeros(count, bool)
        worst = np.full(count, np.iinfo(np.int64).max)
        last_part = {}
        for k, (b, _j) in enumerate(parts):
            last_part[b] = k
            innovation[b] = out[k, 1]
            if out[k, 0] > 0:
                accepted[b] = True
                if out[k, 2] > 0:  # the refit on the detections consistent with the prediction
                    mask = guided[k, : len(owners[k])]
                else:
                    mask = np.asarray(fits.stationary[k], bool)[: len(owners[k])]
                masks[b][owners[k]] = mask
                n_inliers[b] += int(np.count_nonzero(mask))
            else:
                code = int(fits.status[k]) if not fits.valid[k] else _GATED
                worst[b] = min(worst[b], code)
        variance_ratio = np.diagonal(p_all[:, :d, :d], axis1=1, axis2=2) / np.diag(self._p0)[:d]
        for b in range(count):
            k = last_part.get(b)
            if k is None:
                status[b] = int(EstimateStatus.TOO_FEW_DETECTIONS)
                if b > 0:
                    state[b], cov[b] = state[b - 1], cov[b - 1]
                continue
            state[b, :d] = x_all[k, :d]
            cov[b, :d, :d] = p_all[k, :d, :d]
            # latched: once the data determine every direction, the covariance says the rest
            self._observed |= bool(np.all(variance_ratio[k] <= OBSERVABLE_VARIANCE_RATIO))
            observable = self._observed
            if accepted[b] and observable:
                valid[b], reasons[b] = True, "ok"
            elif accepted[b]:
                status[b] = _UNOBSERVABLE
                reasons[b] = "a direction of the motion is not yet determined by the radars"
            else:
                status[b] = worst[b]
                reasons[b] = self._reason(int(worst[b]), parts, fits, b)
        return AsyncFilterResult(
            time=times.copy(),
            state=state,
            covariance=cov,
            stationary=tuple(masks),
            valid=valid,
            status=status,
            reason=tuple(reasons),
            innovation=innovation,
            n_inliers=n_inliers,
        )

    @staticmethod
    def _reason(code: int, parts, fits, b: int) -> str:
        if code == _GATED:
            return "the radar's fit is inconsistent with the prediction (innovation gate)"
        for k, (owner, _j) in enumerate(parts):
            if owner == b and int(fits.status[k]) == code:
                return str(fits.reason[k])
        return EstimateStatus(code).name.lower().replace("_", " ")
