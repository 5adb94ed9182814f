"""Radar faults: radars dropping out, a mounting-yaw error, bursts of clutter, cycle-level
correlated error (pure NumPy).

:class:`FaultSettings` is the ``faults=`` dict of the RadarEgo envs (all faults off by
default). The faults are part of the one sampling pass
(:func:`radar_ego_env.radar.multi_cycle.sample_flat`): each cycle draws, after its
detections, its dropouts and its burst decision (:class:`FaultDraws`), and
:func:`apply_faults` applies them to all cycles at once. A mounting-yaw error moves the
simulated radars (the sensor model is built with the true mounts) while the cycles report
the calibrated ones.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.radar.config import MAX_RADARS, RadarConfig
from radar_ego_env.radar.cycle import LABEL_CLUTTER
from radar_ego_env.settings import Settings, integer, number, numbers, setting

__all__ = ["MAX_CLUTTER_BURST", "FaultDraws", "FaultSettings", "apply_faults"]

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
            :data:`MAX_CLUTTER_BURST`): a random radar among those that scan in the cycle and
            are not down, azimuth in the field of view,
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
        # Cached for the sampler's per-pass check (not a field).
        yaw_error = bool(np.any(np.asarray(self.mount_yaw_error) != 0.0))
        object.__setattr__(self, "_yaw_error", yaw_error)
        biased = self.doppler_bias_std > 0 or self.azimuth_bias_std > 0
        active = bool(
            self.dropout_sensors or self.clutter_burst_probability > 0 or yaw_error or biased
        )
        object.__setattr__(self, "_active", active)

    @property
    def active(self) -> bool:
        """Whether any fault can change a cycle (then every cycle draws its faults)."""
        return self._active

    @property
    def has_yaw_error(self) -> bool:
        """Whether any radar has a mounting-yaw error."""
        return self._yaw_error


@dataclass
class FaultDraws:
    """The fault draws of the cycles of one sampling pass, made cycle by cycle.

    Attributes:
        down: per cycle with a dropout, the radars that were down.
        burst_cycle: the cycles with a clutter burst.
        burst_sensor: per burst, ``(count,)`` its detections' radars.
        burst_uniform: per burst, ``(3, count)`` uniform draws of azimuth, range, radial
            velocity (scaled by :func:`apply_faults`).
        doppler_bias, azimuth_bias: per cycle, ``(M,)`` the radars' offsets (m/s, rad)
            shared by each radar's detections of the cycle (cycle-level correlated error).
    """

    down: dict[int, tuple[int, ...]] = field(default_factory=dict)
    burst_cycle: list[int] = field(default_factory=list)
    burst_sensor: list[NDArray[np.int64]] = field(default_factory=list)
    burst_uniform: list[NDArray[np.float64]] = field(default_factory=list)
    doppler_bias: dict[int, NDArray[np.float64]] = field(default_factory=dict)
    azimuth_bias: dict[int, NDArray[np.float64]] = field(default_factory=dict)

    def draw(
        self,
        cycle: int,
        decisions: NDArray[np.float64],
        faults: FaultSettings,
        scanning: NDArray[np.bool_] | None,
        n_radars: int,
        rng: np.random.Generator,
    ) -> None:
        """Cycle ``cycle``'s faults from its uniform ``decisions`` (one per dropout radar,
        then the burst decision if bursts have a size), drawing a burst from ``rng``.

        A burst goes to the radars that scan in the cycle and are not down: a random one
        per detection (``rng.choice``'s draws), then the azimuths, ranges and radial
        velocities (``rng.uniform``'s draws, three calls). Then, if set, the radars'
        Doppler offsets and their azimuth offsets (``rng.normal``, ``M`` each).
        """
        self._draw_dropouts_and_burst(cycle, decisions, faults, scanning, n_radars, rng)
        if faults.doppler_bias_std > 0:
            self.doppler_bias[cycle] = rng.normal(0.0, faults.doppler_bias_std, n_radars)
        if faults.azimuth_bias_std > 0:
            self.azimuth_bias[cycle] = rng.normal(0.0, faults.azimuth_bias_std, n_radars)

    def _draw_dropouts_and_burst(
        self,
        cycle: int,
        decisions: NDArray[np.float64],
        faults: FaultSettings,
        scanning: NDArray[np.bool_] | None,
        n_radars: int,
        rng: np.random.Generator,
    ) -> None:
        """The dropouts and the burst (see :meth:`draw`)."""
        n_drop = len(faults.dropout_sensors)
        down = tuple(
            s
            for s, u in zip(faults.dropout_sensors, decisions[:n_drop].tolist(), strict=True)
            if u < faults.dropout_probability
        )
        if down:
            self.down[cycle] = down
        if faults.clutter_burst_size <= 0 or not (
            decisions[n_drop] < faults.clutter_burst_probability
        ):
            return
        radars = np.arange(n_radars) if scanning is None else np.flatnonzero(scanning[cycle])
        working = np.setdiff1d(radars, np.asarray(down, int))
        if working.size == 0:
            return
        count = faults.clutter_burst_size
        self.burst_cycle.append(cycle)
        self.burst_sensor.append(working[rng.integers(0, working.size, count)].astype(np.int64))
        self.burst_uniform.append(rng.random((3, count)))


def apply_faults(
    block: NDArray[np.float64],
    block_cycle: NDArray[np.intp],
    n_cycles: int,
    draws: FaultDraws,
    radar: RadarConfig,
) -> tuple[NDArray[np.float64], NDArray[np.intp], list[tuple[int, ...]]]:
    """Apply the drawn faults to the detections of all cycles.

    Args:
        block: ``(5, N)`` rows azimuth, range, radial velocity, radar, label of the
            detections, sorted by cycle.
        block_cycle: ``(N,)`` their cycles.
        n_cycles: number of cycles ``C``.
        draws: the cycles' fault draws.
        radar: the radar settings (field of view, maximum range).

    Returns:
        The rows without the detections of radars that were down, each cycle's burst
        appended after its own detections (label 2, at most ``max_range`` away, radial
        velocity uniform over the span of the cycle's remaining radial velocities widened
        by 1 m/s each side, or (-1, 1) m/s without any); their cycles; the radars down in
        each cycle.
    """
    down = [draws.down.get(c, ()) for c in range(n_cycles)]
    if draws.down:
        is_down = np.zeros((n_cycles, radar.n_sensors), dtype=bool)
        for c, radars in draws.down.items():
            is_down[c, list(radars)] = True
        keep = ~is_down[block_cycle, block[3].astype(np.intp)]
        block, block_cycle = block[:, keep], block_cycle[keep]
    if draws.burst_cycle:
        block, block_cycle = _add_bursts(block, block_cycle, n_cycles, draws, radar)
    for row, biases in ((2, draws.doppler_bias), (0, draws.azimuth_bias)):
        if biases:  # after the bursts: a burst's detections carry their radar's offset
            offset = np.zeros((n_cycles, radar.n_sensors))
            for c, bias in biases.items():
                offset[c] = bias
            block[row] = block[row] + offset[block_cycle, block[3].astype(np.intp)]
    return block, block_cycle, down


def _add_bursts(
    block: NDArray[np.float64],
    block_cycle: NDArray[np.intp],
    n_cycles: int,
    draws: FaultDraws,
    radar: RadarConfig,
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """Each burst cycle's clutter appended after its own detections."""
    bursts = np.asarray(draws.burst_cycle, dtype=np.intp)
    counts = np.bincount(block_cycle, minlength=n_cycles)
    low, high = np.full(bursts.shape[0], -1.0), np.full(bursts.shape[0], 1.0)
    filled = counts[bursts] > 0
    if filled.any():  # the span of each burst cycle's own radial velocities
        nonempty = np.flatnonzero(counts)
        starts = (np.cumsum(counts) - counts)[nonempty]
        at = np.searchsorted(nonempty, bursts[filled])
        low[filled] = np.minimum.reduceat(block[2], starts)[at] - 1.0
        high[filled] = np.maximum.reduceat(block[2], starts)[at] + 1.0
    sizes = [s.shape[0] for s in draws.burst_sensor]
    u = np.concatenate(draws.burst_uniform, axis=1)
    half_fov, max_range = float(radar.fov), float(radar.max_range)
    per = np.repeat(np.arange(bursts.shape[0]), sizes)
    rows = np.empty((5, u.shape[1]))
    rows[0] = -half_fov + (half_fov - -half_fov) * u[0]
    rows[1] = 0.5 + (max_range - 0.5) * u[1]
    rows[2] = low[per] + (high[per] - low[per]) * u[2]
    rows[3] = np.concatenate(draws.burst_sensor)
    rows[4] = LABEL_CLUTTER
    block = np.concatenate([block, rows], axis=1)
    block_cycle = np.concatenate([block_cycle, np.repeat(bursts, sizes)])
    order = np.argsort(block_cycle, kind="stable")  # each burst after its cycle's own
    return block[:, order], block_cycle[order]
