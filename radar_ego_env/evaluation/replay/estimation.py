"""``radar-ego replay``'s estimation: the env's tracker over a recording's cycles.

:func:`radar_cycles` turns the recording's one-radar cycles into the tracker's input (all
detections with one time stamp form one cycle, as a synchronous radar cycle or the
env's reset scan does) and :func:`recording_timing` tells the timing;
:func:`track_recording` runs :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`
over them, ``CHUNK`` cycles a batch (the progress granularity), exactly as the env runs it
over a step's cycles.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.tracker import EgoMotionTracker, TrackerResult
from radar_ego_env.estimation.tracker_settings import TrackerSettings

__all__ = ["CHUNK", "ReplayCycle", "radar_cycles", "recording_timing", "track_recording"]

CHUNK = 256  # cycles estimated at once (progress granularity)


@dataclass(frozen=True, repr=False)
class ReplayCycle:
    """The detections of one time stamp (one radar's, or every radar's at once).

    Attributes:
        time: s, radar clock; scanned: the radars (mount rows) in it.
        sensor, azimuth, radial_velocity, range: ``(N,)`` in radar order.
        label: ``(N,)`` int8 classes, or ``None``.
    """

    time: float
    scanned: tuple[int, ...]
    sensor: NDArray[np.int64]
    azimuth: NDArray[np.float64]
    radial_velocity: NDArray[np.float64]
    range: NDArray[np.float64]
    label: NDArray[np.int8] | None

    def __len__(self) -> int:
        return int(self.sensor.shape[0])


def radar_cycles(cycles: Any) -> list[ReplayCycle]:
    """The recording's non-empty cycles, those with one time stamp merged (radar order)."""
    out: list[ReplayCycle] = []
    batch: list[Any] = []
    for cycle in [*cycles, None]:
        if batch and (cycle is None or cycle.time != batch[0].time):
            batch.sort(key=lambda c: int(c.sensor[0]))
            labels = [c.label for c in batch]
            out.append(
                ReplayCycle(
                    time=float(batch[0].time),
                    scanned=tuple(sorted({int(s) for c in batch for s in np.unique(c.sensor)})),
                    sensor=np.concatenate([c.sensor for c in batch]).astype(np.int64),
                    azimuth=np.concatenate([c.azimuth for c in batch]).astype(float),
                    radial_velocity=np.concatenate([c.radial_velocity for c in batch]).astype(
                        float
                    ),
                    range=np.concatenate([c.range for c in batch]).astype(float),
                    label=None if any(lb is None for lb in labels) else np.concatenate(labels),
                )
            )
            batch = []
        if cycle is not None and len(cycle.sensor):
            batch.append(cycle)
    return out


def recording_timing(cycles: list[ReplayCycle], n_radars: int) -> str:
    """``"substep"`` when every cycle holds every radar (synchronised radars), else
    ``"async"``."""
    full = all(len(c.scanned) == n_radars for c in cycles)
    return "substep" if full and n_radars > 1 else "async"


def cycle_periods(cycles: list[ReplayCycle], n_radars: int) -> NDArray[np.float64] | None:
    """``(M,)`` s, each radar's median time between its cycles (``None`` if unknown)."""
    periods = []
    for j in range(n_radars):
        times = np.array([c.time for c in cycles if j in c.scanned])
        if times.size < 2:
            return None
        periods.append(float(np.median(np.diff(times))))
    return np.array(periods)


def track_recording(
    cycles: list[ReplayCycle],
    mounts: NDArray[np.float64],
    settings: TrackerSettings,
    *,
    sigma_azimuth: float,
    sigma_velocity: float,
    timing: str,
    seed: int | np.random.SeedSequence,
    progress: Any | None,
) -> tuple[EgoMotionTracker, TrackerResult]:
    """The tracker over the cycles, ``CHUNK`` at a time."""
    tracker = EgoMotionTracker(
        mounts,
        settings,
        sigma_azimuth=sigma_azimuth,
        sigma_velocity=sigma_velocity,
        timing=timing,
        cycle_periods=cycle_periods(cycles, len(mounts)),
        seed=np.random.default_rng(seed),
    )
    results = []
    for start in range(0, len(cycles), CHUNK):
        chunk = cycles[start : start + CHUNK]
        results.append(tracker.update_batch(chunk, scanned=[c.scanned for c in chunk]))
        if progress is not None:
            progress.update(len(chunk))
    return tracker, TrackerResult.concatenate(results)
