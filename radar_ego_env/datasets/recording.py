"""A recorded radar sequence: mounts, time-ordered radar cycles and reference odometry.

Every loader returns one immutable :class:`Recording`, in the project's conventions:

* vehicle frame ISO 8855, origin at the middle of the rear axle, x forward, y left, yaw
  counter-clockwise; mounts ``(M, 3)`` as ``(x [m], y [m], yaw [rad])``;
* a :class:`RecordedCycle` is one measurement of one radar at one time ``time`` (s, on
  the radar clock): sensor-frame azimuths (rad, counter-clockwise from boresight), ranges
  (m), radial velocities (m/s, range rate, positive receding) and optionally labels
  (int8 classes per the dataset's annotation: :data:`~radar_ego_env.radar.LABEL_STATIONARY`
  0, ``LABEL_MOVING`` 1, ``LABEL_CLUTTER`` 2, as the simulated radar labels its detections);
* :class:`ReferenceOdometry` is the reference (odometry, CAN, GNSS/INS) on its own clock,
  interpolated at any time with :meth:`ReferenceOdometry.at`.

One-radar-at-a-time cycles (unsynchronised radars) are grouped by
:func:`radar_ego_env.estimation.grouping.group_cycles` (``group_latest_per_sensor`` here).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DatasetFormatError",
    "RecordedCycle",
    "Recording",
    "ReferenceOdometry",
    "ReferenceSample",
]

FloatArray = NDArray[np.float64]


class DatasetFormatError(ValueError):
    """A recording's file is missing, unreadable or has a wrong field (one-line message
    naming the file and the field)."""


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, repr=False)
class RecordedCycle:
    """One measurement cycle of one radar.

    Attributes:
        time: s, measurement time on the radar clock.
        sensor: ``(N,)`` int, row of ``Recording.mounts`` of each detection (all equal for
            one-radar cycles).
        azimuth: ``(N,)`` rad, sensor frame, counter-clockwise from boresight.
        radial_velocity: ``(N,)`` m/s, range rate (positive receding, not ego-compensated).
        range: ``(N,)`` m.
        label: ``(N,)`` int8 classes per the annotation (0 stationary, 1 moving, 2
            clutter: :data:`~radar_ego_env.radar.LABEL_STATIONARY` ...) or ``None``
            (no annotation).
    """

    time: float
    sensor: NDArray[np.int64]
    azimuth: FloatArray
    radial_velocity: FloatArray
    range: FloatArray
    label: NDArray[np.int8] | None = None

    def __len__(self) -> int:
        return int(self.sensor.shape[0])

    def __repr__(self) -> str:
        sensors = sorted({int(s) for s in self.sensor})
        return f"RecordedCycle(time={self.time:.6f} s, n={len(self)}, sensors={sensors})"


class ReferenceSample(NamedTuple):
    """Reference odometry at the requested times (arrays of the times' shape).

    ``x, y`` m and ``yaw`` rad (unwrapped) in the reference's world frame; ``vx`` m/s,
    ``vy`` m/s (NaN where the reference has none) and ``yaw_rate`` rad/s in the vehicle
    frame (ISO 8855, rear axle).
    """

    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    vx: FloatArray
    yaw_rate: FloatArray
    vy: FloatArray

    def state(self) -> FloatArray:
        """``(..., 3)`` motion ``(yaw_rate, vx, vy)``; vy is NaN without a lateral speed."""
        return np.stack([self.yaw_rate, self.vx, self.vy], axis=-1)


@dataclass(frozen=True, repr=False)
class ReferenceOdometry:
    """Reference motion samples, time-ordered, linearly interpolated by :meth:`at`.

    Attributes:
        time: ``(K,)`` s on the reference clock, strictly increasing.
        x, y: ``(K,)`` m, position in the reference's world frame.
        yaw: ``(K,)`` rad, heading, unwrapped (continuous).
        vx: ``(K,)`` m/s, longitudinal speed.
        yaw_rate: ``(K,)`` rad/s.
        vy: ``(K,)`` m/s lateral speed, or ``None``.
    """

    time: FloatArray
    x: FloatArray
    y: FloatArray
    yaw: FloatArray
    vx: FloatArray
    yaw_rate: FloatArray
    vy: FloatArray | None = None

    @classmethod
    def from_arrays(
        cls,
        time: ArrayLike,
        x: ArrayLike,
        y: ArrayLike,
        yaw: ArrayLike,
        vx: ArrayLike,
        yaw_rate: ArrayLike,
        vy: ArrayLike | None = None,
        source: str = "reference",
    ) -> ReferenceOdometry:
        """Validate, sort by time, drop repeated times and unwrap the yaw.

        Raises:
            DatasetFormatError: mismatched lengths, fewer than two samples, non-finite
                values (naming ``source`` and the field).
        """
        fields = {"time": time, "x": x, "y": y, "yaw": yaw, "vx": vx, "yaw_rate": yaw_rate}
        if vy is not None:
            fields["vy"] = vy
        arrays = {k: np.asarray(v, dtype=float).reshape(-1) for k, v in fields.items()}
        n = arrays["time"].shape[0]
        for name, arr in arrays.items():
            if arr.shape[0] != n:
                raise DatasetFormatError(
                    f"{source}: field {name!r} has {arr.shape[0]} rows, 'time' has {n}"
                )
            if not np.all(np.isfinite(arr)):
                raise DatasetFormatError(f"{source}: field {name!r} has non-finite values")
        if n < 2:
            raise DatasetFormatError(f"{source}: needs at least two odometry samples, got {n}")
        order = np.argsort(arrays["time"], kind="stable")
        arrays = {k: v[order] for k, v in arrays.items()}
        keep = np.concatenate(([True], np.diff(arrays["time"]) > 0))
        arrays = {k: _readonly(v[keep].copy()) for k, v in arrays.items()}
        arrays["yaw"] = _readonly(np.unwrap(arrays["yaw"]))
        return cls(**arrays)

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        return (
            f"ReferenceOdometry(n={len(self)}, time=[{self.time[0]:.3f}, {self.time[-1]:.3f}] s,"
            f" vy={'yes' if self.vy is not None else 'no'})"
        )

    @property
    def has_vy(self) -> bool:
        """Whether the reference reports a lateral speed."""
        return self.vy is not None

    def at(self, t: ArrayLike) -> ReferenceSample:
        """Linear interpolation at times ``t`` (s, reference clock); NaN outside the span.

        Examples:
            >>> ref = ReferenceOdometry.from_arrays(
            ...     time=[0.0, 1.0], x=[0.0, 10.0], y=[0.0, 0.0], yaw=[3.1, -3.1],
            ...     vx=[10.0, 12.0], yaw_rate=[0.0, 0.2])
            >>> sample = ref.at(0.5)
            >>> float(sample.vx), round(float(sample.yaw), 4)  # yaw unwrapped across pi
            (11.0, 3.1416)
        """
        t = np.asarray(t, dtype=float)

        def interp(values: FloatArray | None) -> FloatArray:
            if values is None:
                return np.full(t.shape, np.nan)
            return np.interp(t, self.time, values, left=np.nan, right=np.nan)

        return ReferenceSample(
            interp(self.x),
            interp(self.y),
            interp(self.yaw),
            interp(self.vx),
            interp(self.yaw_rate),
            interp(self.vy),
        )


@dataclass(frozen=True, repr=False)
class Recording:
    """One recorded sequence (immutable).

    Attributes:
        mounts: ``(M, 3)`` ``(x [m], y [m], yaw [rad])``, ISO 8855 vehicle frame.
        cycles: time-ordered :class:`RecordedCycle` tuple.
        reference: the reference odometry, or ``None``.
        sensor_ids: the dataset's own id of each mount row (e.g. RadarScenes' 1..4).
        name: a label for outputs (e.g. ``"sequence_12"``).
        source: the path the recording was read from.
    """

    mounts: FloatArray
    cycles: tuple[RecordedCycle, ...]
    reference: ReferenceOdometry | None
    sensor_ids: tuple[int | str, ...]
    name: str = ""
    source: str = ""
    metadata: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.cycles)

    def __repr__(self) -> str:
        n_det = sum(len(c) for c in self.cycles)
        span = (self.cycles[-1].time - self.cycles[0].time) if self.cycles else 0.0
        return (
            f"Recording({self.name!r}: {len(self.cycles)} cycles, {n_det} detections, "
            f"{span:.1f} s, radars={list(self.sensor_ids)}, reference={self.reference!r})"
        )

    @property
    def times(self) -> FloatArray:
        """``(C,)`` s, the cycles' times (radar clock)."""
        return np.array([c.time for c in self.cycles])

    @property
    def has_labels(self) -> bool:
        """Whether every cycle carries stationary labels."""
        return bool(self.cycles) and all(c.label is not None for c in self.cycles)
