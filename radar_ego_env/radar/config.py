"""All settings of the radar sensor model and of the highway-env radar scene, in one place.

The configuration follows highway-env's pattern: :meth:`RadarConfig.default_config` lists
every key with its default, :meth:`RadarConfig.from_dict` merges a user dict over the
defaults and validates it (unknown keys and out-of-range values raise ``ValueError``).

Frames: mount poses are in the ISO 8855 vehicle frame (origin at the middle of the rear
axle, x forward, y left, yaw counter-clockwise), angles in rad, lengths in m.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.model import RadarMount, as_mount_array

__all__ = [
    "VEHICLE_LENGTH",
    "VEHICLE_WIDTH",
    "RadarConfig",
    "default_mounts",
]

VEHICLE_LENGTH: float = 5.0
"""Length (m) of highway-env's car; its kinematic rear axle sits at the rear bumper."""
VEHICLE_WIDTH: float = 2.0
"""Width (m) of highway-env's car."""


def default_mounts(
    length: float = VEHICLE_LENGTH, width: float = VEHICLE_WIDTH
) -> tuple[RadarMount, ...]:
    """Four corner radars on the footprint of a car whose origin is the rear axle (rear bumper).

    Order: front-left, front-right, rear-left, rear-right; boresights point diagonally
    outward (+45°, -45°, +135°, -135°). For the default 5 m x 2 m car:
    FL (5, 1, +45°), FR (5, -1, -45°), RL (0, 1, +135°), RR (0, -1, -135°).

    Args:
        length: distance (m) from the rear axle (rear bumper) to the front bumper.
        width: vehicle width (m); the radars sit at y = ±width/2.
    """
    if not (length > 0 and width > 0):
        raise ValueError(f"length and width must be positive, got {length!r}, {width!r}")
    half = width / 2.0
    quarter = math.pi / 4.0
    return (
        RadarMount(length, half, quarter),
        RadarMount(length, -half, -quarter),
        RadarMount(0.0, half, 3.0 * quarter),
        RadarMount(0.0, -half, -3.0 * quarter),
    )


def _as_float(name: str, value: Any) -> float:
    try:
        out = float(value)
    except (TypeError, ValueError) as err:
        raise ValueError(f"radar config {name!r} must be a number, got {value!r}") from err
    if not math.isfinite(out):
        raise ValueError(f"radar config {name!r} must be finite, got {value!r}")
    return out


def _as_int(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, float) and value.is_integer():
            return int(value)
        raise ValueError(f"radar config {name!r} must be an integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class RadarConfig:
    """Immutable settings of the radar sensor model and the highway-env radar scene.

    Build it with :meth:`from_dict` (validated, merged with the defaults); the keys and
    their defaults are listed by :meth:`default_config`.

    Attributes:
        mounts: radar mount poses ``(x, y, yaw)`` in the vehicle frame (m, m, rad).
            Default :func:`default_mounts` (four corner radars, as in the paper).
        fov: half-angle (rad) of each radar's azimuth field of view around its boresight;
            a detection is possible for ``|azimuth| <= fov``. Default 40°.
        max_range: maximum detection range (m). Default 80.
        min_range: minimum detection range (m). Default 0.2.
        detection_probability: probability that a visible reflector is detected in a
            cycle, in ``(0, 1]``. Default 0.9.
        sigma_azimuth: standard deviation (rad) of the azimuth noise. Default 1°.
        sigma_velocity: standard deviation (m/s) of the radial-velocity noise. Default 0.1.
        sigma_range: standard deviation (m) of the range noise. Default 0.1.
        clutter_per_scan: mean number of false detections in one cycle over all radars
            (Poisson). Each has a uniformly random radar, azimuth in the field of view,
            range in ``[min_range, max_range]`` and radial velocity. Default 4.
        clutter_velocity_range: ``(low, high)`` (m/s) of the clutter's uniform radial
            velocity, or ``None`` for the paper's choice: the span of the radial
            velocities of the cycle's stationary detections (widened to at least 1 m/s;
            with fewer than two of them, the span stationary targets can have over the
            fields of view at the true ego motion). Default ``None``.
        max_detections: cap on the detections one radar reports in one cycle; a radar
            with more keeps a uniformly random subset. Default 64.
        occlusion: whether vehicles and obstacles hide what lies behind them. Default True.
        reflector_spacing: spacing (m) of the stationary reflectors (guard-rail posts,
            signs, poles) along each road edge. Default 3.
        reflector_offset: distance (m) of the reflectors beyond the lane edge. Default 1.
        reflector_jitter: maximum random displacement (m) of each reflector along and
            across the edge (uniform, seeded). Default 0.5.
        points_per_vehicle: reflection points spread evenly around each vehicle's
            outline; only the ones facing a radar are visible. Default 8.
        side_slip: ``None`` (off) or a dict for
            :class:`radar_ego_env.radar.highway.SideSlip` (keys in
            ``SideSlip.default_config()``). Default ``None``.
    """

    mounts: tuple[RadarMount, ...] = field(default_factory=default_mounts)
    fov: float = math.radians(40.0)
    max_range: float = 80.0
    min_range: float = 0.2
    detection_probability: float = 0.9
    sigma_azimuth: float = math.radians(1.0)
    sigma_velocity: float = 0.1
    sigma_range: float = 0.1
    clutter_per_scan: float = 4.0
    clutter_velocity_range: tuple[float, float] | None = None
    max_detections: int = 64
    occlusion: bool = True
    reflector_spacing: float = 3.0
    reflector_offset: float = 1.0
    reflector_jitter: float = 0.5
    points_per_vehicle: int = 8
    side_slip: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        # mounts: a sequence of RadarMount, of (x, y, yaw) triples, or an (M, 3) array.
        try:
            arr = as_mount_array(self.mounts)
        except ValueError as err:
            raise ValueError(f"radar config 'mounts': {err}") from err
        set_(self, "mounts", tuple(RadarMount(*row) for row in arr.tolist()))
        for name in (
            "fov",
            "max_range",
            "min_range",
            "detection_probability",
            "sigma_azimuth",
            "sigma_velocity",
            "sigma_range",
            "clutter_per_scan",
            "reflector_spacing",
            "reflector_offset",
            "reflector_jitter",
        ):
            set_(self, name, _as_float(name, getattr(self, name)))
        if not 0.0 < self.fov <= math.pi:
            raise ValueError(f"radar config 'fov' is a half-angle in (0, pi] rad, got {self.fov}")
        if self.max_range <= 0.0:
            raise ValueError(f"radar config 'max_range' must be > 0 m, got {self.max_range}")
        if not 0.0 <= self.min_range < self.max_range:
            raise ValueError(
                f"radar config 'min_range' must be in [0, max_range={self.max_range}) m, "
                f"got {self.min_range}"
            )
        if not 0.0 < self.detection_probability <= 1.0:
            raise ValueError(
                "radar config 'detection_probability' must be in (0, 1], "
                f"got {self.detection_probability}"
            )
        for name in ("sigma_azimuth", "sigma_velocity", "sigma_range", "clutter_per_scan"):
            if getattr(self, name) < 0.0:
                raise ValueError(f"radar config {name!r} must be >= 0, got {getattr(self, name)}")
        if self.clutter_velocity_range is not None:
            try:
                low, high = (float(v) for v in self.clutter_velocity_range)
            except (TypeError, ValueError) as err:
                raise ValueError(
                    "radar config 'clutter_velocity_range' must be None or (low, high) in m/s, "
                    f"got {self.clutter_velocity_range!r}"
                ) from err
            if not (math.isfinite(low) and math.isfinite(high) and low <= high):
                raise ValueError(
                    "radar config 'clutter_velocity_range' needs finite low <= high, "
                    f"got {self.clutter_velocity_range!r}"
                )
            set_(self, "clutter_velocity_range", (low, high))
        set_(self, "max_detections", _as_int("max_detections", self.max_detections))
        if self.max_detections < 1:
            raise ValueError(
                f"radar config 'max_detections' must be >= 1, got {self.max_detections}"
            )
        set_(self, "points_per_vehicle", _as_int("points_per_vehicle", self.points_per_vehicle))
        if self.points_per_vehicle < 0:
            raise ValueError(
                f"radar config 'points_per_vehicle' must be >= 0, got {self.points_per_vehicle}"
            )
        if not isinstance(self.occlusion, (bool, np.bool_)):
            raise ValueError(f"radar config 'occlusion' must be a bool, got {self.occlusion!r}")
        set_(self, "occlusion", bool(self.occlusion))
        if self.reflector_spacing <= 0.0:
            raise ValueError(
                f"radar config 'reflector_spacing' must be > 0 m, got {self.reflector_spacing}"
            )
        if self.reflector_offset < 0.0 or self.reflector_jitter < 0.0:
            raise ValueError("radar config 'reflector_offset' and 'reflector_jitter' must be >= 0")
        if self.side_slip is not None:
            if not isinstance(self.side_slip, Mapping):
                raise ValueError(
                    f"radar config 'side_slip' must be None or a dict, got {self.side_slip!r}"
                )
            # Validated by SideSlip itself (radar.highway), which owns its keys.
            from radar_ego_env.radar.slip import SideSlipConfig

            SideSlipConfig.from_dict(self.side_slip)
            set_(self, "side_slip", dict(self.side_slip))

    @property
    def mount_array(self) -> NDArray[np.float64]:
        """The mounts as an ``(M, 3)`` array of ``(x [m], y [m], yaw [rad])``."""
        return np.array([m.as_array() for m in self.mounts])

    @property
    def n_sensors(self) -> int:
        """Number of radars ``M``."""
        return len(self.mounts)

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """Every key with its default value (see the class docstring for units and meaning)."""
        return {f.name: getattr(cls(), f.name) for f in fields(cls)}

    @classmethod
    def from_dict(cls, config: Mapping[str, Any] | RadarConfig | None = None) -> RadarConfig:
        """Merge ``config`` over the defaults and validate it.

        Args:
            config: a dict of keys from :meth:`default_config`, an existing
                :class:`RadarConfig` (returned as is) or ``None`` (all defaults).

        Raises:
            ValueError: unknown key, wrong type or value out of range.
        """
        if config is None:
            return cls()
        if isinstance(config, RadarConfig):
            return config
        if not isinstance(config, Mapping):
            raise ValueError(f"radar config must be a dict or None, got {type(config).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(config) - known)
        if unknown:
            raise ValueError(f"unknown radar config key(s) {unknown}; valid keys: {sorted(known)}")
        return cls(**dict(config))

    def to_dict(self) -> dict[str, Any]:
        """The settings as a plain dict (mounts as ``(x, y, yaw)`` lists), for logging/JSON."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["mounts"] = [[m.x, m.y, m.yaw] for m in self.mounts]
        if self.clutter_velocity_range is not None:
            out["clutter_velocity_range"] = list(self.clutter_velocity_range)
        return out
