"""Radar faults: radars dropping out, a mounting-yaw error, bursts of clutter, cycle-level
correlated error (pure NumPy).

:class:`FaultSettings` is the ``faults=`` dict of the RadarEgo envs (all faults off by
default); :func:`inject_faults` applies them to one :class:`~radar_ego_env.radar.RadarCycle`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.radar.config import MAX_RADARS, RadarConfig
from radar_ego_env.radar.sensor import LABEL_CLUTTER, RadarCycle
from radar_ego_env.settings import Settings, integer, number, numbers, setting

__all__ = ["MAX_CLUTTER_BURST", "FaultSettings", "inject_faults"]

MAX_CLUTTER_BURST = 100_000
"""Upper bound of ``clutter_burst_size``."""


def _check_yaw_error(section: str, key: str, value: Any) -> float | tuple[float, ...]:
    allowed = f"an angle in [-pi, pi] rad or a list of at most {MAX_RADARS} of them"
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value.item()
    try:
        if isinstance(value, Sequence | np.ndarray) and not isinstance(value, str | bytes):
            return numbers(None, -math.pi, math.pi, max_length=MAX_RADARS)(section, key, value)
        return number(-math.pi, math.pi)(section, key, value)
    except ValueError:
        raise ValueError(f"{section} {key!r} must be {allowed}, got {value!r}") from None


def _check_sensors(section: str, key: str, value: Any) -> tuple[int, ...]:
    allowed = f"a list of radar indices in [0, {MAX_RADARS})"
    if isinstance(value, str | bytes) or not isinstance(value, Sequence | np.ndarray):
        raise ValueError(f"{section} {key!r} must be {allowed}, got {value!r}")
    if len(value) > MAX_RADARS:
        raise ValueError(f"{section} {key!r} must be {allowed}, got {value!r}")
    index = integer(0, MAX_RADARS - 1)
    try:
        return tuple(index(section, key, v) for v in value)
    except ValueError:
        raise ValueError(f"{section} {key!r} must be {allowed}, got {value!r}") from None


@dataclass(frozen=True)
class FaultSettings(Settings):
    """Fault injection of the radars (the ``faults=`` dict); all off by default.

    Attributes:
        dropout_sensors: indices of radars that can drop out (deliver nothing).
        dropout_probability: chance per cycle that each of them is down (1 = always).
        mount_yaw_error: rad, scalar or one per radar: true boresight minus the calibrated
            one reported in ``mounts`` (what the estimator uses).
        clutter_burst_probability: chance per cycle of a burst of clutter.
        clutter_burst_size: clutter detections added by a burst (label 2; at most
            :data:`MAX_CLUTTER_BURST`): random working radar, azimuth in the field of view,
            range up to ``max_range``, radial velocity uniform over the span of the cycle's
            radial velocities (1 m/s margin).
        doppler_bias_std: m/s, per radar and cycle a Doppler offset ``N(0, std^2)`` shared
            by all that radar's detections of the cycle (cycle-level correlated error).
        azimuth_bias_std: rad, the same for the azimuth (a mount-yaw jitter).
    """

    SECTION: ClassVar[str] = "fault"

    dropout_sensors: tuple[int, ...] = setting((), _check_sensors)
    dropout_probability: float = setting(1.0, number(0.0, 1.0))
    mount_yaw_error: float | tuple[float, ...] = setting(0.0, _check_yaw_error)
    clutter_burst_probability: float = setting(0.0, number(0.0, 1.0))
    clutter_burst_size: int = setting(50, integer(0, MAX_CLUTTER_BURST))
    doppler_bias_std: float = setting(0.0, number(0.0, 100.0))
    azimuth_bias_std: float = setting(0.0, number(0.0, math.pi))

    def check_radars(self, n_radars: int) -> FaultSettings:
        """Check the settings against ``n_radars`` radars; returns ``self``.

        Raises:
            ValueError: a dropout index outside the radars, or not one yaw error per radar.
        """
        if any(s >= n_radars for s in self.dropout_sensors):
            raise ValueError(
                f"fault 'dropout_sensors' {list(self.dropout_sensors)} must be radar indices "
                f"in [0, {n_radars})"
            )
        self.yaw_errors(n_radars)
        return self

    def yaw_errors(self, n_radars: int) -> NDArray[np.float64]:
        """``(n_radars,)`` mounting-yaw errors, rad."""
        error = np.asarray(self.mount_yaw_error, dtype=float)
        if error.shape not in ((), (n_radars,)):
            raise ValueError(
                f"fault 'mount_yaw_error' must be a scalar or one angle per radar ({n_radars}), "
                f"got {self.mount_yaw_error!r}"
            )
        return np.broadcast_to(error, (n_radars,)).copy()

    def _validate(self) -> None:
        # Cached for the per-cycle fast path of inject_faults (not a field).
        yaw_error = bool(np.any(np.asarray(self.mount_yaw_error) != 0.0))
        object.__setattr__(self, "_yaw_error", yaw_error)
        biased = self.doppler_bias_std > 0 or self.azimuth_bias_std > 0
        active = bool(
            self.dropout_sensors or self.clutter_burst_probability > 0 or yaw_error or biased
        )
        object.__setattr__(self, "_active", active)

    @property
    def active(self) -> bool:
        """Whether any fault can change a cycle (then :func:`inject_faults` draws)."""
        return self._active

    @property
    def has_yaw_error(self) -> bool:
        """Whether any radar has a mounting-yaw error."""
        return self._yaw_error


_ARRAYS = ("sensor", "azimuth", "range", "radial_velocity", "label")


def inject_faults(
    cycle: RadarCycle,
    faults: FaultSettings,
    radar: RadarConfig,
    rng: np.random.Generator,
) -> tuple[RadarCycle, tuple[int, ...]]:
    """Apply ``faults`` to one cycle simulated with the radars' *true* mounts.

    Draws from ``rng`` only when a fault is active, in this order: the dropouts, then the
    clutter burst, then the per-radar Doppler and azimuth offsets. A mounting-yaw error
    reports the calibrated mounts of ``radar``.

    Args:
        cycle: the simulated cycle.
        faults: the fault settings (checked against the radars).
        radar: the settings the estimator believes (calibrated mounts, field of view,
            maximum range).
        rng: the radar's generator.

    Returns:
        The cycle as delivered (the same object if nothing changed) and the radars that
        were down.
    """
    if not faults.active:
        return cycle, ()  # the common case: no faults, no copies
    yaw_error = faults.has_yaw_error
    down: list[int] = []
    if faults.dropout_sensors:
        draws = rng.random(len(faults.dropout_sensors))
        down = [
            s
            for s, u in zip(faults.dropout_sensors, draws, strict=True)
            if u < faults.dropout_probability
        ]
    arrays = {name: np.asarray(getattr(cycle, name)) for name in _ARRAYS}
    if down:
        keep = ~np.isin(arrays["sensor"], down)
        arrays = {name: value[keep] for name, value in arrays.items()}
    if faults.clutter_burst_size > 0 and rng.random() < faults.clutter_burst_probability:
        arrays = _add_clutter(arrays, faults.clutter_burst_size, down, radar, rng)
    changes: dict[str, Any] = {}
    for name, std in (
        ("radial_velocity", faults.doppler_bias_std),
        ("azimuth", faults.azimuth_bias_std),
    ):
        if std > 0:
            offset = rng.normal(0.0, std, radar.n_sensors)
            arrays[name] = arrays[name] + offset[arrays["sensor"]]
            changes[name] = arrays[name]
    if down or len(arrays["sensor"]) != len(np.asarray(cycle.sensor)):
        changes.update(arrays)
    if yaw_error:
        changes["mounts"] = radar.mount_array
    if not changes:
        return cycle, tuple(down)
    return dataclasses.replace(cycle, **changes), tuple(down)


def _add_clutter(
    arrays: dict[str, NDArray[Any]],
    count: int,
    down: Sequence[int],
    radar: RadarConfig,
    rng: np.random.Generator,
) -> dict[str, NDArray[Any]]:
    working = np.setdiff1d(np.arange(radar.n_sensors), np.asarray(down, int))
    if working.size == 0:
        return arrays
    half_fov = float(radar.fov)  # a half-angle, rad
    vr = arrays["radial_velocity"]
    low, high = (float(vr.min()) - 1.0, float(vr.max()) + 1.0) if vr.size else (-1.0, 1.0)
    clutter = {
        "sensor": rng.choice(working, size=count).astype(arrays["sensor"].dtype),
        "azimuth": rng.uniform(-half_fov, half_fov, count),
        "range": rng.uniform(0.5, float(radar.max_range), count),
        "radial_velocity": rng.uniform(low, high, count),
        "label": np.full(count, LABEL_CLUTTER, dtype=arrays["label"].dtype),
    }
    return {
        name: np.concatenate([arrays[name], clutter[name].astype(arrays[name].dtype)])
        for name in arrays
    }
