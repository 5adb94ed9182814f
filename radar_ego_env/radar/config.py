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
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.model import RadarMount, as_mount_array
from radar_ego_env.settings import (
    Settings,
    boolean,
    choice,
    integer,
    number,
    numbers,
    optional,
    setting,
)

__all__ = [
    "DEFAULT_CYCLE_RATES_HZ",
    "TIMINGS",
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


def _check_mounts(section: str, key: str, value: Any) -> tuple[RadarMount, ...]:
    """Mounts: a sequence of :class:`RadarMount`, of ``(x, y, yaw)`` triples, or ``(M, 3)``."""
    if isinstance(value, tuple) and value and all(isinstance(m, RadarMount) for m in value):
        rows = [m.as_array() for m in value]
    else:
        rows = value
    try:
        arr = as_mount_array(rows)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{section} {key!r}: {err}, got {value!r}") from None
    if arr.shape[0] > MAX_RADARS:
        raise ValueError(f"{section} {key!r} must hold at most {MAX_RADARS} radars, got {len(arr)}")
    return tuple(RadarMount(*row) for row in arr.tolist())


def _check_side_slip(section: str, key: str, value: Any) -> dict[str, Any]:
    """The nested ``side_slip`` dict, validated by :class:`SideSlipConfig`."""
    from radar_ego_env.radar.slip import SideSlipConfig

    if not isinstance(value, Mapping):
        raise ValueError(f"{section} {key!r} must be None or a dict, got {value!r}")
    return SideSlipConfig.from_dict(value).to_dict()


#: Upper bounds of the counts (documented; they keep a typo from allocating gigabytes).
MAX_RADARS = 64
MAX_CLUTTER_PER_SCAN = 10_000.0
MAX_DETECTIONS = 1_000_000
MAX_POINTS_PER_VEHICLE = 1_000
MIN_REFLECTOR_SPACING = 0.1  # m

TIMINGS = ("substep", "async")
"""Radar timing models: one cycle of all radars per simulation sub-step, or each radar on
its own clock."""
DEFAULT_CYCLE_RATES_HZ = (13.0, 20.0)
"""Span (Hz) over which ``timing="async"`` spreads the radars' rates by default
(RadarScenes' corner radars run at about 13 Hz, many production corner radars at 20 Hz)."""
MAX_CYCLE_RATE_HZ = 1_000.0


@dataclass(frozen=True)
class RadarConfig(Settings):
    """Immutable settings of the radar sensor model and the highway-env radar scene.

    Build it with :meth:`from_dict` (validated, merged with the defaults); the keys and
    their defaults are listed by :meth:`default_config` (the :class:`~radar_ego_env.settings.
    Settings` pattern). Counts have upper bounds so that a typo cannot allocate gigabytes:
    at most :data:`MAX_RADARS` mounts, ``clutter_per_scan <= 1e4``, ``max_detections <=
    1e6``, ``points_per_vehicle <= 1000``, ``reflector_spacing >= 0.1`` m.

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
            :class:`radar_ego_env.highway.SideSlip` (keys in
            ``SideSlip.default_config()``). Default ``None``.
        timing: ``"async"`` (default): every radar on its own clock (``cycle_rates_hz``,
            ``cycle_phases_s``; by default 13, 15.3, 17.7 and 20 Hz, staggered),
            independent of highway-env's ``simulation_frequency``, the scene interpolated
            to each cycle's time; the envs estimate these cycles one radar at a time with
            the asynchronous filter (``ego_motion={"async_estimator": "filter"}``).
            ``"substep"``: one cycle of all radars after every simulation sub-step (at
            highway-env's ``simulation_frequency``, 5 Hz in highway-fast-v0), estimated by
            the multi-radar estimator alone: synchronised radars, about 20 % cheaper a step.
        cycle_rates_hz: ``None`` or one rate (Hz) per radar, used by ``timing="async"``.
            ``None``: spread evenly over :data:`DEFAULT_CYCLE_RATES_HZ` in mount order
            (13, 15.3, 17.7, 20 Hz for the four corner radars).
        cycle_phases_s: ``None`` or one phase (s) per radar, in ``[0, 1 / rate)``: radar
            ``j`` scans at every ``phase_j + n / rate_j > 0`` (``n >= 0``; every radar also
            scans at reset, ``t = 0``). ``None``: staggered, ``phase_j = j / (M rate_j)``.
    """

    SECTION: ClassVar[str] = "radar config"

    mounts: tuple[RadarMount, ...] = field(
        default_factory=default_mounts,
        metadata={"check": _check_mounts, "to_json": lambda m: [[r.x, r.y, r.yaw] for r in m]},
    )
    fov: float = setting(math.radians(40.0), number(0.0, math.pi, low_open=True))
    max_range: float = setting(80.0, number(0.0, 10_000.0, low_open=True))
    min_range: float = setting(0.2, number(0.0, 10_000.0))
    detection_probability: float = setting(0.9, number(0.0, 1.0, low_open=True))
    sigma_azimuth: float = setting(math.radians(1.0), number(0.0, math.pi))
    sigma_velocity: float = setting(0.1, number(0.0, 1_000.0))
    sigma_range: float = setting(0.1, number(0.0, 1_000.0))
    clutter_per_scan: float = setting(4.0, number(0.0, MAX_CLUTTER_PER_SCAN))
    clutter_velocity_range: tuple[float, float] | None = setting(
        None, optional(numbers(2, -1_000.0, 1_000.0))
    )
    max_detections: int = setting(64, integer(1, MAX_DETECTIONS))
    occlusion: bool = setting(True, boolean())
    reflector_spacing: float = setting(3.0, number(MIN_REFLECTOR_SPACING, 10_000.0))
    reflector_offset: float = setting(1.0, number(0.0, 100.0))
    reflector_jitter: float = setting(0.5, number(0.0, 100.0))
    points_per_vehicle: int = setting(8, integer(0, MAX_POINTS_PER_VEHICLE))
    side_slip: Mapping[str, Any] | None = setting(None, optional(_check_side_slip))
    timing: str = setting("async", choice(TIMINGS))
    cycle_rates_hz: tuple[float, ...] | None = setting(
        None, optional(numbers(None, 0.1, MAX_CYCLE_RATE_HZ, max_length=MAX_RADARS))
    )
    cycle_phases_s: tuple[float, ...] | None = setting(
        None, optional(numbers(None, 0.0, 10.0, max_length=MAX_RADARS))
    )

    def _validate(self) -> None:
        if not self.min_range < self.max_range:
            raise ValueError(
                f"radar config 'min_range' must be in [0, max_range={self.max_range}) m, "
                f"got {self.min_range}"
            )
        if self.clutter_velocity_range is not None:
            low, high = self.clutter_velocity_range
            if not low <= high:
                raise ValueError(
                    "radar config 'clutter_velocity_range' must be None or (low, high) m/s "
                    f"with low <= high, got {self.clutter_velocity_range!r}"
                )
        m = len(self.mounts)
        for key in ("cycle_rates_hz", "cycle_phases_s"):
            value = getattr(self, key)
            if value is not None and len(value) != m:
                raise ValueError(
                    f"radar config {key!r} must hold one value per radar ({m}), got {value!r}"
                )
        periods = 1.0 / self.cycle_rates
        phases = self.cycle_phases
        if np.any(phases >= periods):
            raise ValueError(
                "radar config 'cycle_phases_s' must lie in [0, 1 / rate) s per radar "
                f"(periods {np.round(periods, 6).tolist()}), got {self.cycle_phases_s!r}"
            )

    @property
    def mount_array(self) -> NDArray[np.float64]:
        """The mounts as an ``(M, 3)`` array of ``(x [m], y [m], yaw [rad])``."""
        return np.array([m.as_array() for m in self.mounts])

    @property
    def cycle_rates(self) -> NDArray[np.float64]:
        """``(M,)`` Hz, each radar's cycle rate under ``timing="async"`` (defaults filled)."""
        if self.cycle_rates_hz is not None:
            return np.array(self.cycle_rates_hz, dtype=float)
        m = len(self.mounts)
        low, high = DEFAULT_CYCLE_RATES_HZ
        return np.linspace(low, high, m) if m > 1 else np.array([low])[:m]

    @property
    def cycle_phases(self) -> NDArray[np.float64]:
        """``(M,)`` s, each radar's phase under ``timing="async"`` (defaults filled)."""
        if self.cycle_phases_s is not None:
            return np.array(self.cycle_phases_s, dtype=float)
        m = len(self.mounts)
        return np.arange(m) / (m * self.cycle_rates) if m else np.zeros(0)

    @property
    def n_sensors(self) -> int:
        """Number of radars ``M``."""
        return len(self.mounts)
