"""Settings of the ego-motion observation (the ``ego_motion=`` dict)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

from radar_ego_env.estimation.tracker_settings import ASYNC_ESTIMATORS, TrackingOptions
from radar_ego_env.settings import choice, setting

__all__ = ["ASYNC_ESTIMATORS", "EXTRA_FEATURES", "MODES", "OVERLAY_PARTS", "EgoMotionSettings"]

MODES = ("velocity", "odometry")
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
class EgoMotionSettings(TrackingOptions):
    """How :class:`~radar_ego_env.wrappers.EgoMotionObservation` tracks and exposes the estimate.

    The tracking keys are :class:`~radar_ego_env.estimation.tracker_settings.TrackingOptions`'
    (``hold_noise``, ``initial_std``, ``async_estimator``, ``filter_process``,
    ``filter_noise``, ``filter_noise_profile``, ``filter_gate``, ``group_window_s``,
    ``innovation_gate``, ``gate_noise``: defaults and meaning there); with the
    ``estimator=`` dict they make the
    :class:`~radar_ego_env.estimation.tracker_settings.TrackerSettings` of the wrapper's
    :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`. The observation's own:

    Attributes:
        mode: ``"velocity"`` (the ego's velocity features from the radar) or
            ``"odometry"`` (also the pose, dead-reckoned from the radar since reset).
        extra_features: names from ``yaw_rate`` (rad/s), ``std_yaw_rate`` (rad/s),
            ``std_vx``, ``std_vy`` (m/s), ``valid`` (0/1), ``vx_body``, ``vy_body`` (m/s,
            body-centre velocity in the vehicle frame, ISO: y left) and ``slip_angle``
            (rad, ``atan2(vy_body, vx_body)``, positive to the left); ``"std"`` = the three
            stds, ``"body"`` = ``yaw_rate, vx_body, vy_body, slip_angle``. Empty keeps the
            base observation space.
        render_overlay: what ``render()`` draws over highway-env's frame: any of
            ``"detections"`` (coloured by the estimator's label), ``"velocities"`` (true and
            estimated arrows), ``"legend"``, ``"readout"`` (time, true and estimated
            motion) and ``"scale_bar"``; ``True`` all (default), ``False`` none. The
            legend, read-out and scale bar scale with the frame and sit beside the road.
    """

    SECTION: ClassVar[str] = "ego_motion"

    mode: str = setting("velocity", choice(MODES))
    extra_features: tuple[str, ...] = setting((), _check_extra_features)
    render_overlay: tuple[str, ...] = setting(OVERLAY_PARTS, _check_overlay_parts)
