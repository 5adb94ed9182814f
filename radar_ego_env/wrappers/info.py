"""The ``info`` contract between the wrappers and the evaluation: what each step publishes.

* ``info["radar"]`` (:class:`RadarInfo`, by :class:`~radar_ego_env.wrappers.RadarSensor`):
  every cycle of the step, oldest first, as two separate things: the measurements
  ``cycles`` (tuple of immutable :class:`~radar_ego_env.radar.RadarCycle`: ``time``,
  ``sensor``, ``azimuth``, ``range``, ``radial_velocity``, ``mounts``; all an estimator
  may read) and their truth ``truth`` (tuple of :class:`~radar_ego_env.radar.CycleTruth`:
  the true ``ego_state`` (3,) ``(yaw_rate, vx, vy)``, the ego's body-centre ``pose`` (3,)
  ``(x, y, yaw)`` in the ISO world, each detection's int8 ``label`` 0 stationary,
  1 moving, 2 clutter; never the estimator's input); ``cycle_times`` (C,) s since reset,
  ``cycle_sensors_down`` (tuple of tuples), ``cycle_sensors`` (tuple of tuples: the radars
  that scanned in each cycle, all of them under ``timing="substep"``), the ``schedule``
  (:class:`~radar_ego_env.radar.RadarSchedule`: when each radar fires), ``timing``
  (``"substep"`` or ``"async"``) and ``cycle_periods`` (M,) s; the latest cycle's
  measurements as arrays (``sensor``, ``azimuth`` rad, ``range`` m, ``radial_velocity``
  m/s, ``mounts`` (M, 3)), ``n_cycles``, ``sensors_down`` (list) and the noise the radar
  simulates (``sigma_azimuth`` rad, ``sigma_velocity`` m/s).
* ``info["ego_motion"]`` (a dict, by :class:`~radar_ego_env.wrappers.EgoMotionObservation`):
  the latest cycle's ``estimate``, ``truth``, ``covariance``, ``valid``, ``held``,
  ``hold_cycles``, ``reason``, ``n_inliers``, ``n_valid_cycles``, ``sensors_down``,
  ``pose`` (highway-env world body centre), ``mode``; and ``cycles``
  (:class:`EgoMotionStep`): every cycle of the step.

Both are kept whole by gymnasium's vector envs (a ``Mapping`` that is not a ``dict``, a
dataclass), because the number of detections and cycles varies.
"""

from __future__ import annotations

import copy
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.radar.cycle import frozen_deepcopy

__all__ = ["EgoMotionStep", "RadarInfo"]


class RadarInfo(Mapping):
    """Read-only mapping of one step's radar data: what ``info["radar"]`` holds.

    Used like a dict (``info["radar"]["azimuth"]``, ``dict(info["radar"])``). It is not a
    ``dict`` on purpose: gymnasium's vector envs stack dict entries of infos into arrays,
    which fails for detections of different lengths; a ``RadarInfo`` is kept whole, one per
    sub-env. Equality compares the arrays element-wise.
    """

    def __init__(
        self, data: Mapping[str, Any] | None = None, shared: Iterable[str] = (), /, **extra: Any
    ) -> None:
        self._data: dict[str, Any] = {**dict(data or {}), **extra}
        # keys of values nothing can change in place (read-only arrays, tuples of frozen
        # cycles or of ints, numbers, strings, the frozen schedule): a deep copy shares them
        self._shared = frozenset(shared).intersection(self._data).difference(extra)

    def __getitem__(self, key: str) -> Any:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Mapping) or set(self) != set(other):
            return False
        return all(_values_equal(self[key], other[key]) for key in self)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        n = len(self._data.get("sensor", ()))
        return f"RadarInfo(detections={n}, keys={list(self._data)})"

    def with_items(self, **items: Any) -> RadarInfo:
        """A copy with ``items`` added or replaced."""
        return RadarInfo(self._data, self._shared, **items)

    def __deepcopy__(self, memo: dict[int, Any]) -> RadarInfo:
        """A deep copy sharing the values given as ``shared`` (unchangeable: a step's
        cycles, truths, schedule; stable-baselines3's ``DummyVecEnv`` deep-copies every
        info every step) and deep-copying the rest (the latest cycle's arrays)."""
        shared = self._shared
        data = {
            key: value if key in shared else copy.deepcopy(value, memo)
            for key, value in self._data.items()
        }
        twin = memo[id(self)] = RadarInfo(data, shared)
        return twin


def _values_equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        nan_ok = a.dtype.kind in "fc" and b.dtype.kind in "fc"  # NaN = invalid, on both
        return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b, nan_ok))
    if isinstance(a, tuple | list) and isinstance(b, tuple | list):
        return len(a) == len(b) and all(_values_equal(x, y) for x, y in zip(a, b, strict=True))
    if hasattr(a, "to_dict") and hasattr(b, "to_dict"):
        return RadarInfo(a.to_dict()) == RadarInfo(b.to_dict())
    return bool(a == b)


@dataclass(frozen=True, eq=False)
class EgoMotionStep:
    """Every radar cycle of one step as the estimator saw it (``info["ego_motion"]["cycles"]``).

    ``C`` cycles (one per simulation sub-step, or one per radar cycle with unsynchronised
    radars; one at reset), oldest first. States are
    ``(yaw_rate rad/s, vx m/s, vy m/s)`` of the rear axle, ISO 8855.

    Attributes:
        time: ``(C,)`` simulated time of each cycle since reset, s.
        estimate: ``(C, 3)`` the estimator's result per cycle (as returned, also if invalid).
        covariance: ``(C, 3, 3)`` its reported covariance.
        valid: ``(C,)`` the cycle gave a finite, valid estimate.
        held_estimate: ``(C, 3)`` after the hold-last-valid rule (what the policy sees).
        held_covariance: ``(C, 3, 3)`` the held covariance (grows while held).
        hold_cycles: ``(C,)`` cycles since the last valid one.
        truth: ``(C, 3)`` the true motion state.
        stationary: ``C`` bool arrays, the estimator's stationary (inlier) mask of each
            cycle's detections (the order of ``info["radar"]["cycles"][c]``).
        pose: ``(C, 3)`` the dead-reckoned body-centre pose ``(x, y, yaw)`` in the ISO
            world after each cycle (m, m, rad): what odometry mode observes.
        estimator_seconds: wall time of the estimator on the whole step (one batch), s.
    """

    time: NDArray[np.float64]
    estimate: NDArray[np.float64]
    covariance: NDArray[np.float64]
    valid: NDArray[np.bool_]
    held_estimate: NDArray[np.float64]
    held_covariance: NDArray[np.float64]
    hold_cycles: NDArray[np.int64]
    truth: NDArray[np.float64]
    stationary: tuple[NDArray[np.bool_], ...]
    pose: NDArray[np.float64]
    estimator_seconds: float

    def __post_init__(self) -> None:
        # read-only, and owning their memory (a view's writeable base could change it):
        # unchangeable, so a deep copy of the step is the step itself (frozen_deepcopy)
        fields = vars(self)
        for name, value in fields.items():
            if isinstance(value, np.ndarray):
                if value.base is not None:
                    fields[name] = value = value.copy()  # frozen: set in the instance dict
                value.flags.writeable = False
        masks = self.stationary
        if any(isinstance(mask, np.ndarray) and mask.base is not None for mask in masks):
            fields["stationary"] = masks = tuple(
                mask.copy() if isinstance(mask, np.ndarray) and mask.base is not None else mask
                for mask in masks
            )
        for mask in masks:
            if isinstance(mask, np.ndarray):
                mask.flags.writeable = False

    def __len__(self) -> int:
        return int(self.time.shape[0])

    __deepcopy__ = frozen_deepcopy

    def __eq__(self, other: object) -> bool:
        """Equal estimates, masks and poses (the wall time ``estimator_seconds`` aside, so
        two runs under one seed compare equal)."""
        if not isinstance(other, EgoMotionStep):
            return NotImplemented
        names = [name for name in vars(self) if name != "estimator_seconds"]
        return all(_values_equal(getattr(self, n), getattr(other, n)) for n in names)

    __hash__ = None  # type: ignore[assignment]
