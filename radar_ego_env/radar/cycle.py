"""What one radar cycle delivers, and what really happened: two separate objects.

:class:`RadarCycle` is the measurement, all an estimator may see: the cycle's time, the
detections (radar index, azimuth, range, radial velocity) and the mounts the estimator
believes. :class:`CycleTruth` is what the simulator knows beside it and never hands to the
estimator: the ego's true motion state and pose at the cycle's time, and the label of each
detection. The label encoding is the one of the whole package (int8):
:data:`LABEL_STATIONARY` 0, :data:`LABEL_MOVING` 1, :data:`LABEL_CLUTTER` 2.
"""

from __future__ import annotations

import copy
import itertools
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LABEL_CLUTTER",
    "LABEL_MOVING",
    "LABEL_STATIONARY",
    "CycleTruth",
    "RadarCycle",
    "SampledCycles",
    "SimulatedCycle",
]

LABEL_STATIONARY = 0
"""Label of a detection of a stationary reflector."""
LABEL_MOVING = 1
"""Label of a detection of a moving object (another vehicle)."""
LABEL_CLUTTER = 2
"""Label of a false detection (clutter)."""

FloatArray = NDArray[np.float64]


def readonly(array: np.ndarray) -> np.ndarray:
    """``array``, made read-only in place."""
    array.flags.writeable = False
    return array


def _unchangeable(value: Any) -> bool:
    """Whether nothing can change ``value`` in place: not an array, or an array read-only
    down to the memory's owner (no writeable base it is a view of)."""
    while isinstance(value, np.ndarray):
        if value.flags.writeable:
            return False
        value = value.base
    return True


def frozen_deepcopy(value: Any, memo: dict[int, Any]) -> Any:
    """``copy.deepcopy`` of a frozen dataclass instance: the instance itself when every
    field is unchangeable (read-only arrays, tuples of them, numbers), as Python does for
    a tuple of immutable values; else a copy with each field deep-copied.

    Infos are deep-copied every step by some callers (stable-baselines3's
    ``DummyVecEnv``): a step's cycles are shared, not copied, then.
    """
    fields = vars(value)
    if all(
        _unchangeable(field)
        if not isinstance(field, tuple)
        else all(_unchangeable(item) for item in field)
        for field in fields.values()
    ):
        return value
    twin = object.__new__(type(value))
    twin.__dict__.update({name: copy.deepcopy(field, memo) for name, field in fields.items()})
    return twin


@dataclass(frozen=True, repr=False)
class RadarCycle:
    """One radar cycle as the radars deliver it: ``N`` detections, no truth.

    Attributes:
        time: s, when the cycle was taken (simulated time since reset).
        sensor: ``(N,)`` int, index of the radar (row of ``mounts``) of each detection.
        azimuth: ``(N,)`` rad, azimuth in the radar's own frame (counter-clockwise from
            its boresight).
        range: ``(N,)`` m, distance from the radar.
        radial_velocity: ``(N,)`` m/s, range rate (positive when the target recedes).
        mounts: ``(M, 3)`` mount poses ``(x [m], y [m], yaw [rad])`` in the vehicle frame,
            as the estimator believes them (calibrated).
    """

    time: float
    sensor: NDArray[np.int64]
    azimuth: FloatArray
    range: FloatArray
    radial_velocity: FloatArray
    mounts: FloatArray

    def __len__(self) -> int:
        return int(self.sensor.shape[0])

    __deepcopy__ = frozen_deepcopy

    def __repr__(self) -> str:
        per_radar = np.bincount(self.sensor, minlength=self.mounts.shape[0]).tolist()
        return (
            f"RadarCycle(time={self.time:.4g} s, n={len(self)}, "
            f"sensors={self.mounts.shape[0]}, per_radar={per_radar})"
        )

    @classmethod
    def empty(cls, mounts: ArrayLike, time: float = 0.0) -> RadarCycle:
        """A cycle without detections."""
        return cls(
            time=float(time),
            sensor=readonly(np.zeros(0, np.int64)),
            azimuth=readonly(np.zeros(0)),
            range=readonly(np.zeros(0)),
            radial_velocity=readonly(np.zeros(0)),
            mounts=readonly(np.array(mounts, float).reshape(-1, 3)),
        )

    @classmethod
    def _trusted(
        cls,
        time: float,
        sensor: NDArray[np.int64],
        azimuth: FloatArray,
        range_: FloatArray,
        radial_velocity: FloatArray,
        mounts: FloatArray,
    ) -> RadarCycle:
        """A cycle from read-only arrays the sampler built, without the frozen dataclass's
        per-field ``__setattr__`` (hundreds of cycles a step with asynchronous radars)."""
        cycle = object.__new__(cls)
        cycle.__dict__.update(
            time=time,
            sensor=sensor,
            azimuth=azimuth,
            range=range_,
            radial_velocity=radial_velocity,
            mounts=mounts,
        )
        return cycle

    @classmethod
    def from_flat(
        cls,
        times: list[float],
        bounds: list[int],
        sensor: NDArray[np.int64],
        azimuth: FloatArray,
        range_: FloatArray,
        radial_velocity: FloatArray,
        mounts: FloatArray,
    ) -> list[RadarCycle]:
        """``C`` cycles as views of read-only flat arrays, cycle ``c`` the entries
        ``bounds[c]:bounds[c + 1]`` (the sampler's output)."""
        return [
            cls._trusted(t, sensor[a:b], azimuth[a:b], range_[a:b], radial_velocity[a:b], mounts)
            for t, (a, b) in zip(times, itertools.pairwise(bounds), strict=True)
        ]

    @property
    def vehicle_azimuth(self) -> FloatArray:
        """``(N,)`` rad, azimuth in the vehicle frame: mount yaw + sensor azimuth."""
        return self.mounts[self.sensor, 2] + self.azimuth

    def positions(self) -> FloatArray:
        """``(N, 2)`` m, detection positions in the vehicle frame (from the measurements)."""
        theta = self.vehicle_azimuth
        base = self.mounts[self.sensor, :2]
        return base + self.range[:, None] * np.stack([np.cos(theta), np.sin(theta)], axis=1)

    def to_dict(self) -> dict[str, np.ndarray]:
        """The detection arrays and mounts as a dict, the latest-cycle layout of
        ``info["radar"]`` (read-only arrays)."""
        return {
            "sensor": self.sensor,
            "azimuth": self.azimuth,
            "range": self.range,
            "radial_velocity": self.radial_velocity,
            "mounts": self.mounts,
        }


@dataclass(frozen=True, repr=False)
class CycleTruth:
    """What really happened during one radar cycle (the simulator's side, never the
    estimator's).

    Attributes:
        ego_state: ``(3,)`` true ego motion ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` at
            the rear axle in the vehicle frame (ISO 8855).
        pose: ``(3,)`` the ego's body-centre pose ``(x [m], y [m], yaw [rad])`` in the ISO
            world (NaN where the sampler was given none).
        label: ``(N,)`` int8, per detection of the cycle: 0 stationary reflector, 1 moving
            object, 2 clutter.
    """

    ego_state: FloatArray
    pose: FloatArray
    label: NDArray[np.int8]

    def __len__(self) -> int:
        return int(self.label.shape[0])

    __deepcopy__ = frozen_deepcopy

    def __repr__(self) -> str:
        counts = np.bincount(self.label, minlength=3) if len(self) else np.zeros(3, int)
        w, vx, vy = (float(v) for v in self.ego_state)
        return (
            f"CycleTruth(stationary={counts[0]}, moving={counts[1]}, clutter={counts[2]}, "
            f"ego_state=(yaw_rate={w:.4g} rad/s, vx={vx:.4g} m/s, vy={vy:.4g} m/s))"
        )

    def to_dict(self) -> dict[str, np.ndarray]:
        """The arrays as a dict (read-only arrays)."""
        return {"ego_state": self.ego_state, "pose": self.pose, "label": self.label}

    @classmethod
    def _trusted(
        cls, ego_state: FloatArray, pose: FloatArray, label: NDArray[np.int8]
    ) -> CycleTruth:
        """A truth from read-only arrays the sampler built (see ``RadarCycle._trusted``)."""
        truth = object.__new__(cls)
        truth.__dict__.update(ego_state=ego_state, pose=pose, label=label)
        return truth

    @classmethod
    def from_flat(
        cls, states: FloatArray, poses: FloatArray, bounds: list[int], label: NDArray[np.int8]
    ) -> list[CycleTruth]:
        """``C`` truths: ``states`` and ``poses`` ``(C, 3)`` read-only, the labels of cycle
        ``c`` the entries ``bounds[c]:bounds[c + 1]`` of ``label``."""
        return [
            cls._trusted(states[c], poses[c], label[a:b])
            for c, (a, b) in enumerate(itertools.pairwise(bounds))
        ]


class SimulatedCycle(NamedTuple):
    """A simulated cycle: the measurement, and the truth beside it (unpacks as a pair)."""

    cycle: RadarCycle
    truth: CycleTruth


@dataclass(frozen=True)
class SampledCycles:
    """``C`` simulated cycles, oldest first: measurements and truths side by side.

    Attributes:
        cycles: the measurements (what the estimator may see).
        truths: the truth of each cycle.
        sensors_down: the radars down in each cycle (faults; empty tuples without).
    """

    cycles: tuple[RadarCycle, ...]
    truths: tuple[CycleTruth, ...]
    sensors_down: tuple[tuple[int, ...], ...]

    def __len__(self) -> int:
        return len(self.cycles)

    def __getitem__(self, c: int) -> SimulatedCycle:
        return SimulatedCycle(self.cycles[c], self.truths[c])
