"""Settings of the ego-motion observation (the ``ego_motion=`` dict)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from radar_ego_env.estimation.async_filter import DEFAULT_GATE, PROCESS_MODELS
from radar_ego_env.settings import Settings, choice, number, numbers, optional, setting

__all__ = ["ASYNC_ESTIMATORS", "EXTRA_FEATURES", "MODES", "OVERLAY_PARTS", "EgoMotionSettings"]

MODES = ("velocity", "odometry")
ASYNC_ESTIMATORS = ("filter", "groups")
EXTRA_FEATURES = (
    "yaw_rate",
    "std_yaw_rate",
    "std_vx",
    "std_vy",
    "valid",
    "vx_body",
    "vy_body",
    "slip_angle",
)
"""Names ``extra_features`` accepts (``"std"`` and ``"body"`` expand to groups)."""
_GROUPS = {
    "std": ("std_yaw_rate", "std_vx", "std_vy"),
    "body": ("yaw_rate", "vx_body", "vy_body", "slip_angle"),  # kinematics.BODY_FEATURES
}


OVERLAY_PARTS = ("detections", "velocities", "legend", "readout", "scale_bar")
"""What the render draws over highway-env's frame (``render_overlay``)."""


def _check_overlay_parts(section: str, key: str, value: Any) -> tuple[str, ...]:
    if value is True:
        return OVERLAY_PARTS
    if value is False or value is None:
        return ()
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, Sequence) or any(p not in OVERLAY_PARTS for p in value):
        raise ValueError(
            f"{section} {key!r} must be true, false or a list of names from {OVERLAY_PARTS}, "
            f"got {value!r}"
        )
    return tuple(p for p in OVERLAY_PARTS if p in value)


def _check_extra_features(section: str, key: str, value: Any) -> tuple[str, ...]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, Sequence) or len(value) > 2 * len(EXTRA_FEATURES):
        raise ValueError(
            f"{section} {key!r} must be a list of names from {(*EXTRA_FEATURES, *_GROUPS)}, "
            f"got {value!r}"
        )
    expanded: list[str] = []
    for name in value:
        if not isinstance(name, str):
            raise ValueError(
                f"{section} {key!r} must be a list of names from "
                f"{(*EXTRA_FEATURES, *_GROUPS)}, got {value!r}"
            )
        for item in _GROUPS.get(name, (name,)):
            if item not in EXTRA_FEATURES:
                raise ValueError(
                    f"unknown extra feature {item!r} in {section} {key!r}; "
                    f"choose from {(*EXTRA_FEATURES, *_GROUPS)}"
                )
            if item not in expanded:
                expanded.append(item)
    return tuple(expanded)


@dataclass(frozen=True)
class EgoMotionSettings(Settings):
    """How :class:`~radar_ego_env.wrappers.EgoMotionObservation` exposes the estimate.

    Attributes:
        mode: ``"velocity"`` (the ego's velocity features from the radar) or
            ``"odometry"`` (also the pose, dead-reckoned from the radar since reset).
        extra_features: names from ``yaw_rate`` (rad/s), ``std_yaw_rate`` (rad/s),
            ``std_vx``, ``std_vy`` (m/s), ``valid`` (0/1), ``vx_body``, ``vy_body`` (m/s,
            body-centre velocity in the vehicle frame, ISO: y left) and ``slip_angle``
            (rad, ``atan2(vy_body, vx_body)``, positive to the left); ``"std"`` = the three
            stds, ``"body"`` = ``yaw_rate, vx_body, vy_body, slip_angle``. Empty keeps the
            base observation space.
        hold_noise: (rad/s, m/s, m/s) per sqrt(s): while cycles are invalid the held
            covariance grows by ``hold_noise**2 * dt`` on the diagonal.
        initial_std: (rad/s, m/s, m/s): prior std held before the first valid cycle (the
            prior state is zero).
        async_estimator: how unsynchronised cycles (``radar={"timing": "async"}``) are
            estimated: ``"filter"`` (one radar's cycle at a time, the motion propagated to
            each cycle's time:
            :class:`~radar_ego_env.estimation.async_filter.AsyncEgoMotionFilter`) or
            ``"groups"`` (each cycle with the other radars' latest cycles through the
            multi-radar estimator, the motion taken constant over the group, then the
            innovation gate). Synchronised cycles (``"substep"``) use neither.
        filter_process: the filter's process model, ``"random_walk"`` or
            ``"constant_acceleration"``.
        filter_noise: its process noise per sqrt(s) for (yaw_rate, vx, vy): random walk
            (rad/s, m/s, m/s), constant acceleration (rad/s², m/s², m/s²); ``None`` = the
            model's default
            (:data:`~radar_ego_env.estimation.async_filter.PROCESS_NOISE` ``["highway-env"]``,
            tuned on highway-env's ego).
        filter_gate: the filter's innovation gate (chi-square, 2 degrees of freedom, on
            each radar's fitted velocity against the prediction).
        group_window_s: s, ``"groups"`` only: each (``radar={"timing": "async"}``): each
            cycle is estimated together with the other radars' latest cycles no older
            than this (:class:`~radar_ego_env.estimation.grouping.LatestCycleGroups`).
            ``None``: the slowest radar's period, so a group holds one cycle of each
            radar. Synchronised cycles (``"substep"``) hold every radar and are estimated
            alone.
        innovation_gate: ``"groups"`` only: chi-square threshold (3 DOF) of the gate on
            unsynchronised cycles
            (:func:`~radar_ego_env.estimation.grouping.gate_innovations`): an estimate too
            far from the last accepted one, given both covariances and ``gate_noise``, is
            treated as invalid (held); ``None`` turns it off. Not
            applied to synchronised cycles.
        render_overlay: what ``render()`` draws over highway-env's frame: any of
            ``"detections"`` (coloured by the estimator's label), ``"velocities"`` (true and
            estimated arrows), ``"legend"``, ``"readout"`` (time, true and estimated
            motion) and ``"scale_bar"``; ``True`` all (default), ``False`` none. The
            legend, read-out and scale bar scale with the frame and sit beside the road.
        gate_noise: (rad/s, m/s, m/s) per sqrt(s), how fast the motion may change for the
            gate (random walk). Large by default: highway-env's lane changes swing the yaw
            rate by over 1 rad/s in 0.1 s; a degenerate fit is off by tens of rad/s.
    """

    SECTION: ClassVar[str] = "ego_motion"

    mode: str = setting("velocity", choice(MODES))
    extra_features: tuple[str, ...] = setting((), _check_extra_features)
    hold_noise: tuple[float, float, float] = setting((0.5, 3.0, 1.0), numbers(3, 0.0, 1e3))
    initial_std: tuple[float, float, float] = setting((1.0, 40.0, 10.0), numbers(3, 0.0, 1e4))
    async_estimator: str = setting("filter", choice(ASYNC_ESTIMATORS))
    filter_process: str = setting("constant_acceleration", choice(PROCESS_MODELS))
    filter_noise: tuple[float, float, float] | None = setting(None, optional(numbers(3, 0.0, 1e4)))
    filter_gate: float = setting(DEFAULT_GATE, number(0.0, 1e9, low_open=True))
    group_window_s: float | None = setting(None, optional(number(0.0, 10.0)))
    innovation_gate: float | None = setting(25.0, optional(number(0.0, 1e6, low_open=True)))
    render_overlay: tuple[str, ...] = setting(OVERLAY_PARTS, _check_overlay_parts)
    gate_noise: tuple[float, float, float] = setting((5.0, 20.0, 5.0), numbers(3, 0.0, 1e4))
