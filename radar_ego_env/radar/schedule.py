"""When each radar fires: the one object that knows the radars' timing.

:class:`RadarSchedule` is built from the radar settings (``timing``, ``cycle_rates_hz``,
``cycle_phases_s``) and the simulation's sub-step. Under ``timing="substep"`` every radar
scans together at the end of every sub-step; under ``timing="async"`` (the default) radar
``j``'s ``n``-th cycle is at ``phase_j + n / rate_j`` s, independent of the sub-steps, and
radars due at the same instant scan together. Every radar scans once at reset (t = 0).
The schedule is immutable: the wrappers ask it which cycles fall in a sub-step
(:meth:`RadarSchedule.between`) and publish it in ``info["radar"]["schedule"]``, where the
estimator's side reads whether cycles are synchronous and each radar's period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.radar.config import RadarConfig
from radar_ego_env.radar.cycle import frozen_deepcopy

__all__ = ["TIME_TOLERANCE_S", "RadarSchedule"]

TIME_TOLERANCE_S = 1e-9
"""s: a cycle this close to a sub-step's end is at that end (it belongs to that sub-step
and sees the scene there) despite rounding."""


@dataclass(frozen=True)
class RadarSchedule:
    """When each radar fires (immutable).

    Attributes:
        synchronous: ``True`` under ``timing="substep"``: one cycle of all radars at the
            end of every simulation sub-step; ``False`` (``"async"``): each radar on its
            own clock, cycles between the sub-steps.
        rates_hz: ``(M,)`` each radar's cycle rate under ``"async"``, Hz.
        phases_s: ``(M,)`` each radar's phase under ``"async"``, s, in ``[0, 1 / rate)``.
        substep_s: the simulation sub-step, s.
    """

    synchronous: bool
    rates_hz: tuple[float, ...]
    phases_s: tuple[float, ...]
    substep_s: float

    __deepcopy__ = frozen_deepcopy  # immutable: itself

    @classmethod
    def of(cls, config: RadarConfig, substep_s: float) -> RadarSchedule:
        """The schedule of ``config``'s radars in a simulation of sub-step ``substep_s`` s."""
        return cls(
            synchronous=config.timing == "substep",
            rates_hz=tuple(config.cycle_rates.tolist()),
            phases_s=tuple(config.cycle_phases.tolist()),
            substep_s=float(substep_s),
        )

    @property
    def timing(self) -> str:
        """``"substep"`` or ``"async"``: the ``timing`` setting this schedule follows."""
        return "substep" if self.synchronous else "async"

    @property
    def n_radars(self) -> int:
        """Number of radars ``M``."""
        return len(self.rates_hz)

    @property
    def radars(self) -> tuple[int, ...]:
        """Every radar's index."""
        return tuple(range(self.n_radars))

    @property
    def periods(self) -> NDArray[np.float64]:
        """``(M,)`` s, each radar's cycle period (the sub-step when synchronous)."""
        if self.synchronous:
            return np.full(self.n_radars, self.substep_s)
        return 1.0 / np.array(self.rates_hz, dtype=float)

    @property
    def slowest_period(self) -> float:
        """s, the longest period: in that time every radar scans at least once."""
        return float(np.max(self.periods))

    def between(self, start: float, end: float) -> list[tuple[float, tuple[int, ...]]]:
        """The cycles due in ``(start, end]`` s: ``(time, radars)`` in time order.

        Synchronous: one cycle of all radars at ``end``. Otherwise every ``phase_j +
        n / rate_j`` in the interval (a cycle at a sub-step's end, within rounding, belongs
        to that sub-step; the cycle at 0 is the reset's), radars due at the same instant
        together. Consecutive intervals (``start`` the previous ``end``) partition time.
        """
        if self.synchronous:
            return [(end, self.radars)]
        low, high = start + TIME_TOLERANCE_S, end + TIME_TOLERANCE_S
        events: list[tuple[float, int]] = []
        floor = math.floor
        for j, (phase, rate) in enumerate(zip(self.phases_s, self.rates_hz, strict=True)):
            n = max(0, floor((start - phase) * rate) - 1)
            t = phase + n / rate
            while t <= high:
                if t > low:
                    events.append((t, j))
                n += 1
                t = phase + n / rate
        if len(events) < 2:
            return [(t, (j,)) for t, j in events]
        events.sort()
        due: list[tuple[float, tuple[int, ...]]] = []
        for t, j in events:
            if due and due[-1][0] == t:  # due at the same instant: one cycle
                due[-1] = (t, (*due[-1][1], j))
            else:
                due.append((t, (j,)))
        return due
