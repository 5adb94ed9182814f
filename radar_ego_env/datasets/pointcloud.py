"""Radar detections from a ``sensor_msgs/PointCloud2`` message (any field layout).

:func:`cloud_columns` decodes the packed points (``PointField`` offsets and datatypes,
``point_step``, ``row_step``, endianness) into one float array per field;
:func:`cloud_detections` turns them into sensor-frame azimuths, ranges and radial
velocities through :class:`PointCloudFields`, the per-vendor field mapping.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from radar_ego_env.datasets import _frames
from radar_ego_env.datasets.recording import DatasetFormatError

__all__ = [
    "DOPPLER_FIELD_NAMES",
    "PointCloudFields",
    "SensorMount",
    "cloud_columns",
    "cloud_detections",
    "doppler_field_of",
]

DOPPLER_FIELD_NAMES = (
    "doppler",
    "radial_velocity",
    "v_r",
    "vr",
    "velocity",
    "range_rate",
    "v_doppler",
)
"""Field names tried, in order, for the radial velocity when none is configured."""

# sensor_msgs/PointField datatypes
_POINT_DTYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}


@dataclass(frozen=True)
class PointCloudFields:
    """Which ``PointCloud2`` fields hold what (names vary by radar vendor and driver).

    Attributes:
        radial_velocity: Doppler field; ``None`` takes the first of
            :data:`DOPPLER_FIELD_NAMES` the cloud has.
        velocity_sign: ``+1`` if the field is the range rate (positive receding, the
            project's convention), ``-1`` if the driver reports approaching targets positive.
        x, y, z: Cartesian fields in the radar frame (m); the line of sight when present
            (``z`` optional).
        azimuth, elevation, range: spherical fields, used when the cloud has no ``x, y``
            (``elevation`` optional; ``range`` is also used, if present, instead of the
            norm of ``x, y, z``).
        angle_unit: ``"rad"`` or ``"deg"`` for ``azimuth`` / ``elevation``.
        correct_elevation: divide the radial velocity by the cosine of the detection's
            elevation above the vehicle's ground plane (3-D radars; exact for a vehicle
            without vertical motion), so it fits the planar measurement model.
    """

    radial_velocity: str | None = None
    velocity_sign: float = 1.0
    x: str = "x"
    y: str = "y"
    z: str = "z"
    azimuth: str = "azimuth"
    elevation: str = "elevation"
    range: str = "range"
    angle_unit: str = "rad"
    correct_elevation: bool = True

    def __post_init__(self) -> None:
        if self.velocity_sign not in (1, -1, 1.0, -1.0):
            raise ValueError(f"velocity_sign must be +1 or -1, got {self.velocity_sign!r}")
        if self.angle_unit not in ("rad", "deg"):
            raise ValueError(f"angle_unit must be 'rad' or 'deg', got {self.angle_unit!r}")

    def doppler_field(self, names: Sequence[str]) -> str | None:
        """The radial-velocity field among ``names`` (``None`` if there is none)."""
        if self.radial_velocity is not None:
            return self.radial_velocity if self.radial_velocity in names else None
        return next((n for n in DOPPLER_FIELD_NAMES if n in names), None)


def cloud_columns(msg: Any, where: str) -> dict[str, np.ndarray]:
    """All count-1 fields of a ``PointCloud2`` as float arrays (one entry per point)."""
    n_points = int(msg.width) * int(msg.height)
    order = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        if int(f.count) != 1 or int(f.datatype) not in _POINT_DTYPES:
            continue
        names.append(str(f.name))
        formats.append(order + _POINT_DTYPES[int(f.datatype)])
        offsets.append(int(f.offset))
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    try:
        dtype = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step}
        )
    except ValueError as err:
        raise DatasetFormatError(f"{where}: inconsistent PointField layout ({err})") from None
    data = np.asarray(msg.data, dtype=np.uint8)
    if n_points == 0:
        return {n: np.zeros(0) for n in names}
    width_bytes = int(msg.width) * point_step
    if row_step < width_bytes or data.size < int(msg.height) * row_step:
        raise DatasetFormatError(
            f"{where}: data has {data.size} bytes, expected height {msg.height} x row_step "
            f"{row_step} (width {msg.width} x point_step {point_step})"
        )
    rows = data[: int(msg.height) * row_step].reshape(int(msg.height), row_step)
    packed = np.ascontiguousarray(rows[:, :width_bytes]).reshape(-1)
    points = packed.view(dtype)
    return {n: points[n].astype(float) for n in names}


@dataclass(frozen=True)
class SensorMount:
    """A radar's planar mount ``pose`` (x [m], y [m], yaw [rad], ISO 8855 at the rear axle)
    and its ``(3, 3)`` sensor-to-vehicle ``rotation``."""

    pose: tuple[float, float, float]
    rotation: np.ndarray


def doppler_field_of(names: list[str], fields: PointCloudFields, where: str) -> str:
    doppler = fields.doppler_field(names)
    if doppler is None:
        wanted = fields.radial_velocity or " / ".join(DOPPLER_FIELD_NAMES)
        raise DatasetFormatError(
            f"{where}: no radial-velocity field {wanted} (fields: {', '.join(names)})"
        )
    return doppler


def cloud_detections(
    columns: dict[str, np.ndarray], fields: PointCloudFields, mount: SensorMount, where: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Azimuth, range, radial velocity of one cloud (non-finite points dropped)."""
    names = list(columns)
    doppler = doppler_field_of(names, fields, where)
    scale = np.pi / 180.0 if fields.angle_unit == "deg" else 1.0
    if fields.x in columns and fields.y in columns:
        z = columns.get(fields.z, np.zeros_like(columns[fields.x]))
        direction = np.stack([columns[fields.x], columns[fields.y], z], axis=1)
        rng = columns.get(fields.range, np.linalg.norm(direction, axis=1))
    elif fields.azimuth in columns and fields.range in columns:
        az = columns[fields.azimuth] * scale
        el = columns.get(fields.elevation, np.zeros_like(az)) * scale
        direction = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], 1)
        rng = columns[fields.range]
    else:
        raise DatasetFormatError(
            f"{where}: needs fields {fields.x!r}, {fields.y!r} or {fields.azimuth!r}, "
            f"{fields.range!r} (fields: {', '.join(names)})"
        )
    vr = fields.velocity_sign * columns[doppler]
    ok = np.all(np.isfinite(direction), axis=1) & np.isfinite(vr) & np.isfinite(rng)
    ok &= np.linalg.norm(direction, axis=1) > 0
    direction, vr, rng = direction[ok], vr[ok], rng[ok]
    azimuth, elevation = _frames.sensor_azimuth_elevation(direction, mount.rotation, mount.pose[2])
    if fields.correct_elevation:
        vr = vr / np.cos(elevation)
    return azimuth, rng, vr, int(np.count_nonzero(~ok))
