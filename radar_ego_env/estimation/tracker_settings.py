"""The tracker's settings: one object, one set of defaults, for simulation and recordings.

:class:`TrackerSettings` decides everything :class:`~radar_ego_env.estimation.tracker.
EgoMotionTracker` does: the estimator it fits with (the nested ``estimator``, an
:class:`~radar_ego_env.estimation.settings.EstimatorSettings`) and how it filters, gates,
holds and (with ``estimator.calibrate_mounts``) calibrates. Its tracking keys are
:class:`TrackingOptions`, which the env's ``ego_motion=`` dict extends
(:class:`~radar_ego_env.wrappers.settings.EgoMotionSettings`); the env's ``estimator=``
dict is the nested ``estimator``. ``radar-ego replay`` builds the same object: its
command-line defaults are :data:`RECORDING_OVERRIDES` applied over these defaults (see
that constant for why a recorded car differs from highway-env's ego).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from radar_ego_env.estimation.async_filter import (
    DEFAULT_GATE,
    PROCESS_MODELS,
    PROCESS_NOISE,
)
from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.settings import Settings, choice, number, numbers, optional, setting

__all__ = [
    "ASYNC_ESTIMATORS",
    "DEFAULTS",
    "RECORDING_OVERRIDES",
    "TrackerSettings",
    "TrackingOptions",
]

ASYNC_ESTIMATORS = ("filter", "groups")

RECORDING_OVERRIDES: dict[str, Any] = {
    "estimator": {"dof": 2},
    "filter_noise_profile": "car",
}
"""What ``radar-ego replay`` sets over :class:`TrackerSettings`' defaults (each can be set
again on its command line). A recorded passenger car is not highway-env's ego: it rolls
without side slip at the rear axle (2 DOF; the front-mounted radars of RadarScenes barely
separate ``vy`` from the yaw rate, so 3 DOF doubles the yaw-rate error) and changes its
motion far more slowly than highway-env's lane changes (``"car"`` process noise). On the
simulated recording of ``radar_ego_env.datasets.sample``: yaw-rate RMSE 0.0066 rad/s with
these, 0.020 rad/s with the env's defaults (3 DOF, ``"highway-env"``)."""


#: The two named sets of defaults (:meth:`TrackerSettings.defaults_for`): ``"env"``, the
#: class's own (what the env runs: 3 DOF, highway-env's process noise) and ``"recording"``
#: (:data:`RECORDING_OVERRIDES` over them: 2 DOF, the ``"car"`` process noise; what
#: ``radar-ego replay`` runs unless ``--tracker-defaults env``).
DEFAULTS = ("env", "recording")

_DEFAULT_ESTIMATOR = EstimatorSettings()
PIECEWISE = "piecewise_constant"


def _check_estimator(section: str, key: str, value: Any) -> EstimatorSettings:
    """The nested ``estimator`` settings (a dict of :class:`EstimatorSettings` keys)."""
    if isinstance(value, EstimatorSettings):
        return value
    if not isinstance(value, Mapping):
        raise ValueError(f"{section} {key!r} must be a dict of estimator settings, got {value!r}")
    return EstimatorSettings.from_dict(value)


@dataclass(frozen=True)
class TrackingOptions(Settings):
    """How the tracker filters, gates and holds (the tracking keys of ``ego_motion=``).

    Attributes:
        hold_noise: (rad/s, m/s, m/s) per sqrt(s): while cycles are invalid the held
            covariance grows by ``hold_noise**2 * dt`` on the diagonal (synchronous cycles
            and ``"groups"``; the filter holds its own prediction).
        initial_std: (rad/s, m/s, m/s): prior std held before the first valid cycle (the
            prior state is zero).
        async_estimator: how unsynchronised cycles (``radar={"timing": "async"}``) are
            estimated: ``"filter"`` (one radar's cycle at a time, the motion propagated to
            each cycle's time:
            :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter`) or
            ``"groups"`` (each cycle with the other radars' latest cycles through the
            multi-radar estimator, the motion taken constant over the group, then the
            innovation gate). Synchronised cycles (``"substep"``) use neither.
        filter_process: the filter's process model (:attr:`process_model` resolves
            ``None``): ``"piecewise_constant"`` (the motion constant between the changes
            at ``motion_change_phase_s + k * motion_change_period_s``, a jump at each:
            highway-env's kinematic car, constant within a sub-step), ``"constant_acceleration"``
            (smooth motion) or ``"random_walk"`` (white noise on the motion); ``None``
            (default): ``"piecewise_constant"`` when ``motion_change_period_s`` is given
            (the env gives its sub-step), else ``"constant_acceleration"`` (recordings).
            The ``"highway-env"`` noise of the random walk and the piecewise-constant model
            is derived from highway-env's jumps:
            :data:`~radar_ego_env.estimation.process_models.PROCESS_NOISE`.
        filter_noise: its process noise per sqrt(s) for (yaw_rate, vx, vy): random walk
            and piecewise constant (rad/s, m/s, m/s; piecewise constant: a jump of variance
            ``filter_noise**2 * motion_change_period_s`` at each change), constant
            acceleration (rad/s², m/s², m/s²); ``None`` = the profile's
            (:data:`~radar_ego_env.estimation.async_filter.PROCESS_NOISE`
            ``[filter_noise_profile][process_model]``).
        filter_noise_profile: ``"highway-env"`` (derived from highway-env's kinematic
            car and its controllers, whose lane changes step the yaw rate by 1.35-1.7
            rad/s at a sub-step; see
            :data:`~radar_ego_env.estimation.process_models.PROCESS_NOISE`) or ``"car"``
            (a passenger car weaving +-0.15 rad/s; :data:`RECORDING_OVERRIDES`).
        filter_gate: the filter's innovation gate (chi-square, 2 degrees of freedom, on
            each radar's fitted velocity against the prediction).
        motion_change_period_s: s, when the motion may change (piecewise-constant
            process): every this many seconds; ``None``: continuously. The env sets its
            simulation sub-step (``1 / simulation_frequency``) unless given; a recording
            of a simulated drive replays like the env with the same value.
        motion_change_phase_s: s, the time of one change (the env's: 0, its reset).
        group_window_s: s, ``"groups"`` only: each cycle is estimated together with the
            other radars' latest cycles no older than this
            (:class:`~radar_ego_env.estimation.grouping.LatestCycleGroups`). ``None``: the
            slowest radar's period, so a group holds one cycle of each radar.
        innovation_gate: ``"groups"`` only: chi-square threshold (3 DOF) of the gate on
            unsynchronised cycles
            (:func:`~radar_ego_env.estimation.grouping.gate_innovations`): an estimate too
            far from the last accepted one, given both covariances and ``gate_noise``, is
            treated as invalid (held); ``None`` turns it off. Not applied to synchronised
            cycles.
        gate_noise: (rad/s, m/s, m/s) per sqrt(s), how fast the motion may change for the
            gate (random walk). Large by default: highway-env's lane changes swing the yaw
            rate by over 1 rad/s in 0.1 s; a degenerate fit is off by tens of rad/s.
    """

    SECTION: ClassVar[str] = "ego_motion"

    hold_noise: tuple[float, float, float] = setting((0.5, 3.0, 1.0), numbers(3, 0.0, 1e3))
    initial_std: tuple[float, float, float] = setting((1.0, 40.0, 10.0), numbers(3, 0.0, 1e4))
    async_estimator: str = setting("filter", choice(ASYNC_ESTIMATORS))
    filter_process: str | None = setting(None, optional(choice(PROCESS_MODELS)))
    filter_noise: tuple[float, float, float] | None = setting(None, optional(numbers(3, 0.0, 1e4)))
    filter_noise_profile: str = setting("highway-env", choice(tuple(PROCESS_NOISE)))
    filter_gate: float = setting(DEFAULT_GATE, number(0.0, 1e9, low_open=True))
    motion_change_period_s: float | None = setting(None, optional(number(0.0, 1e3, low_open=True)))
    motion_change_phase_s: float = setting(0.0, number(-1e6, 1e6))
    group_window_s: float | None = setting(None, optional(number(0.0, 10.0)))
    innovation_gate: float | None = setting(25.0, optional(number(0.0, 1e6, low_open=True)))
    gate_noise: tuple[float, float, float] = setting((5.0, 20.0, 5.0), numbers(3, 0.0, 1e4))

    def _validate(self) -> None:
        if self.motion_change_period_s is not None and self.process_model != PIECEWISE:
            raise ValueError(
                f"{self.SECTION} 'motion_change_period_s' belongs to the {PIECEWISE!r} "
                f"filter_process, not {self.filter_process!r}"
            )

    @property
    def process_model(self) -> str:
        """The filter's process model in use: ``filter_process``, or for ``None``
        ``"piecewise_constant"`` with a ``motion_change_period_s``, else
        ``"constant_acceleration"``."""
        if self.filter_process is not None:
            return self.filter_process
        return PIECEWISE if self.motion_change_period_s is not None else "constant_acceleration"

    @property
    def process_noise(self) -> tuple[float, float, float]:
        """The filter's process noise in use (``filter_noise`` or the profile's)."""
        if self.filter_noise is not None:
            return self.filter_noise
        return tuple(PROCESS_NOISE[self.filter_noise_profile][self.process_model])


@dataclass(frozen=True)
class TrackerSettings(TrackingOptions):
    """Every setting of :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`.

    The tracking keys of :class:`TrackingOptions` and ``estimator``, the
    :class:`~radar_ego_env.estimation.settings.EstimatorSettings` it fits with (a dict
    of its keys in :meth:`from_dict`).

    Examples:
        >>> s = TrackerSettings.from_dict({"estimator": {"dof": 2}, "filter_gate": 20.0})
        >>> s.estimator.dof, s.filter_gate, s.async_estimator
        (2, 20.0, 'filter')
        >>> TrackerSettings().estimator.dof  # the one set of defaults
        3
    """

    SECTION: ClassVar[str] = "tracker"

    estimator: EstimatorSettings = setting(_DEFAULT_ESTIMATOR, _check_estimator)  # noqa: RUF009 (frozen)

    @classmethod
    def tracking_keys(cls) -> list[str]:
        """The keys of :class:`TrackingOptions` (all but ``estimator``)."""
        return TrackingOptions.keys()

    @classmethod
    def combine(
        cls,
        estimator: Mapping[str, Any] | EstimatorSettings | None = None,
        tracking: Mapping[str, Any] | TrackingOptions | None = None,
    ) -> TrackerSettings:
        """The settings from an ``estimator=`` dict and the tracking keys of ``tracking``
        (other keys of a :class:`TrackingOptions` subclass, e.g. the observation's
        ``mode``, are left out)."""
        if isinstance(tracking, TrackingOptions):
            tracking = {k: getattr(tracking, k) for k in cls.tracking_keys()}
        tracking = {k: v for k, v in dict(tracking or {}).items() if k in cls.tracking_keys()}
        return cls.from_dict({**tracking, "estimator": EstimatorSettings.from_dict(estimator)})

    @classmethod
    def for_recordings(cls, overrides: Mapping[str, Any] | None = None) -> TrackerSettings:
        """:data:`RECORDING_OVERRIDES` over the defaults, then ``overrides`` (the nested
        ``estimator`` dicts merged key by key)."""
        overrides = dict(overrides or {})
        estimator = {**RECORDING_OVERRIDES["estimator"], **dict(overrides.pop("estimator", {}))}
        merged = {**RECORDING_OVERRIDES, **overrides, "estimator": estimator}
        return cls.from_dict(merged)

    @classmethod
    def defaults_for(cls, kind: str, overrides: Mapping[str, Any] | None = None) -> TrackerSettings:
        """One of the named :data:`DEFAULTS`, then ``overrides``: ``"env"`` gives exactly
        the tracker configuration the env runs (for a recording of a simulated drive, or
        to compare a car with the simulation), ``"recording"`` :meth:`for_recordings`.

        Example:
            >>> TrackerSettings.defaults_for("env") == TrackerSettings()
            True
            >>> TrackerSettings.defaults_for("recording").filter_noise_profile
            'car'
        """
        if kind not in DEFAULTS:
            raise ValueError(f"tracker defaults must be one of {DEFAULTS}, got {kind!r}")
        if kind == "recording":
            return cls.for_recordings(overrides)
        return cls.from_dict(dict(overrides or {}))
