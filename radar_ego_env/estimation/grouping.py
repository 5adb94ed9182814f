"""Groups of the latest cycle of each radar (pure NumPy): the one grouping of one-radar cycles.

Unsynchronised radars deliver one radar's cycle at a time. The multi-radar estimator
needs detections of several radars, so :class:`LatestCycleGroups` keeps the latest cycle
of every radar and, for each incoming cycle, returns the group of that cycle and the
latest cycles of the other radars no older than ``window_s``. The env's tracker streams
cycles through it; :func:`group_cycles` runs it over a whole recording (``"sliding"``) or
cuts the cycles into groups that share no cycle (``"disjoint"``, for the calibration and
noise fits that must not count a detection twice).

Time stamps: a :class:`GroupedCycle` carries two. ``cycle_time`` is the incoming
(newest) cycle's, when the group is complete: the tracker's clock (holding, gating,
dead reckoning). ``time`` is the detection-weighted mean member time: the motion is taken
constant over a group, so its estimate refers, to first order in the vehicle's
acceleration, to that time (it lags the newest cycle by at most ``window_s``); aligning
estimates with a reference clock uses it.

A cycle in which every radar scanned (synchronised radars) forms its own group, unchanged:
the grouping is then the identity.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["GroupedCycle", "LatestCycleGroups", "gate_innovations", "group_cycles"]


@dataclass(frozen=True, repr=False)
class GroupedCycle:
    """One estimator input: a cycle and the other radars' latest cycles.

    Has ``sensor``, ``azimuth`` and ``radial_velocity``, so a list of groups goes
    straight into :func:`radar_ego_env.estimation.stack_cycles`.

    Attributes:
        sensor, azimuth, radial_velocity: ``(N,)`` detections (rad, m/s); the incoming
            cycle's own ``n_own`` detections come first, in their order.
        detection_time: ``(N,)`` s, each detection's cycle time.
        n_own: number of detections of the incoming cycle.
        time: s, detection-weighted mean member time (what the estimate refers to; the
            incoming cycle's time for a group without detections).
        span: s, newest minus oldest member time.
        cycle_time: s, the incoming cycle's time.
        members: ids of the member cycles (as given to :meth:`LatestCycleGroups.push`;
            indices into the input of :func:`group_cycles`), in time order.
        range: ``(N,)`` m, or ``None`` if a member has none.
        label: ``(N,)`` int8 classes (``LABEL_STATIONARY`` ...), or ``None`` if a member
            has none.
    """

    sensor: NDArray[np.int64]
    azimuth: NDArray[np.float64]
    radial_velocity: NDArray[np.float64]
    detection_time: NDArray[np.float64]
    n_own: int
    time: float
    span: float
    cycle_time: float = 0.0
    members: tuple[int, ...] = ()
    range: NDArray[np.float64] | None = None
    label: NDArray[np.int8] | None = None

    def __len__(self) -> int:
        return int(self.sensor.shape[0])

    def __repr__(self) -> str:
        return (
            f"GroupedCycle(time={self.time:.4f} s, span={self.span * 1e3:.1f} ms, "
            f"n={len(self)}, own={self.n_own}, members={list(self.members)})"
        )


class LatestCycleGroups:
    """Keep the latest cycle of each radar; group each new cycle with the others' latest.

    Args:
        window_s: s, oldest admissible member relative to the incoming cycle (>= 0).

    Examples:
        >>> import numpy as np
        >>> groups = LatestCycleGroups(window_s=0.08)
        >>> ones = np.ones(2)
        >>> g = groups.push(0.00, [0], np.zeros(2, int), 0.1 * ones, -ones)
        >>> g = groups.push(0.05, [1], np.ones(2, int), 0.2 * ones, -ones)
        >>> g.sensor.tolist(), g.n_own, round(g.span, 3), round(g.time, 3)
        ([1, 1, 0, 0], 2, 0.05, 0.025)
        >>> groups.push(0.20, [1], np.ones(2, int), 0.2 * ones, -ones).sensor.tolist()
        [1, 1]
    """

    def __init__(self, window_s: float) -> None:
        window_s = float(window_s)
        if not (np.isfinite(window_s) and window_s >= 0.0):
            raise ValueError(f"window_s must be finite and >= 0, got {window_s!r}")
        self.window_s = window_s
        self._latest: dict[int, tuple[Any, ...]] = {}
        self._count = 0

    def reset(self) -> None:
        """Forget every radar's latest cycle."""
        self._latest = {}
        self._count = 0

    def push(
        self,
        time: float,
        scanned: Iterable[int],
        sensor: NDArray[np.int64],
        azimuth: NDArray[np.float64],
        radial_velocity: NDArray[np.float64],
        *,
        range: NDArray[np.float64] | None = None,
        label: NDArray[np.int8] | None = None,
        index: int | None = None,
    ) -> GroupedCycle:
        """Add a cycle of the radars ``scanned`` at ``time`` (s); return its group.

        A radar that scanned and saw nothing replaces its latest cycle by an empty one.
        ``range`` (m) and ``label`` are carried along when given; ``index`` names the
        cycle in :attr:`GroupedCycle.members` (default: a running count).
        """
        time = float(time)
        index = self._count if index is None else int(index)
        self._count += 1
        sensor = np.asarray(sensor)
        azimuth = np.asarray(azimuth, dtype=float)
        radial_velocity = np.asarray(radial_velocity, dtype=float)
        scanned = {int(j) for j in scanned} | {int(j) for j in np.unique(sensor)}
        for j in scanned:
            own = sensor == j
            self._latest[j] = (
                time,
                sensor[own],
                azimuth[own],
                radial_velocity[own],
                None if range is None else np.asarray(range, dtype=float)[own],
                None if label is None else np.asarray(label)[own],
                index,
            )
        others = [
            entry
            for j, entry in sorted(self._latest.items())
            if j not in scanned and time - entry[0] <= self.window_s
        ]
        n_own = int(sensor.shape[0])
        if not others:
            return GroupedCycle(
                sensor=sensor,
                azimuth=azimuth,
                radial_velocity=radial_velocity,
                detection_time=np.full(n_own, time),
                n_own=n_own,
                time=time,
                span=0.0,
                cycle_time=time,
                members=(index,),
                range=None if range is None else np.asarray(range, dtype=float),
                label=None if label is None else np.asarray(label),
            )
        counts = np.array([n_own, *(e[1].shape[0] for e in others)], dtype=float)
        stamps = np.array([time, *(e[0] for e in others)])
        total = counts.sum()
        mean_time = float(np.dot(counts, stamps) / total) if total else time
        ranges = [range, *(e[4] for e in others)]
        labels = [label, *(e[5] for e in others)]
        order = sorted(zip(stamps.tolist(), [index, *(e[6] for e in others)], strict=True))
        return GroupedCycle(
            sensor=np.concatenate([sensor, *(e[1] for e in others)]).astype(np.int64),
            azimuth=np.concatenate([azimuth, *(e[2] for e in others)]),
            radial_velocity=np.concatenate([radial_velocity, *(e[3] for e in others)]),
            detection_time=np.concatenate(
                [np.full(n_own, time), *(np.full(e[1].shape[0], e[0]) for e in others)]
            ),
            n_own=n_own,
            time=mean_time,
            span=float(time - min(e[0] for e in others)),
            cycle_time=time,
            members=tuple(i for _t, i in order),
            range=None if any(r is None for r in ranges) else np.concatenate(ranges),
            label=None if any(lb is None for lb in labels) else np.concatenate(labels),
        )


def group_cycles(
    cycles: Sequence[Any], window_s: float = 0.1, mode: str = "sliding"
) -> list[GroupedCycle]:
    """Group one-radar-at-a-time cycles (with ``time``, ``sensor``, ``azimuth``,
    ``radial_velocity``, ``range``, ``label``) into multi-radar estimator inputs.

    ``mode="sliding"``: one group per incoming cycle, :class:`LatestCycleGroups` over the
    sequence (a cycle takes part in several consecutive groups; an output at every radar
    cycle). ``mode="disjoint"``: a group is emitted when a radar repeats or the window is
    exceeded, and every cycle belongs to exactly one group (its detections in time order).
    Groups without detections are skipped. Time stamps: see the module docstring.

    Raises:
        ValueError: negative window, unknown mode, cycles out of time order.

    Examples:
        >>> import numpy as np
        >>> from radar_ego_env.datasets import RecordedCycle
        >>> def cycle(t, radar):
        ...     one = np.ones(3)
        ...     return RecordedCycle(t, np.full(3, radar), 0.1 * one, -one, 5 * one)
        >>> cycles = [cycle(0.00, 0), cycle(0.03, 1), cycle(0.07, 0), cycle(0.25, 1)]
        >>> [g.members for g in group_cycles(cycles, 0.1)]
        [(0,), (0, 1), (1, 2), (3,)]
        >>> [g.members for g in group_cycles(cycles, 0.1, mode="disjoint")]
        [(0, 1), (2,), (3,)]
    """
    window_s = float(window_s)
    if not (np.isfinite(window_s) and window_s >= 0.0):
        raise ValueError(f"window_s must be finite and >= 0, got {window_s!r}")
    if mode not in ("sliding", "disjoint"):
        raise ValueError(f"mode must be 'sliding' or 'disjoint', got {mode!r}")
    times = np.array([c.time for c in cycles], dtype=float)
    if times.size and np.any(np.diff(times) < 0):
        raise ValueError("cycles must be in time order")
    if mode == "sliding":
        stream = LatestCycleGroups(window_s)
        groups = []
        for i, c in enumerate(cycles):
            g = stream.push(
                c.time, np.unique(c.sensor), c.sensor, c.azimuth, c.radial_velocity,
                range=c.range, label=c.label, index=i,
            )  # fmt: skip
            if len(g):
                groups.append(g)
        return groups
    groups = []
    latest: dict[int, int] = {}  # radar -> cycle index
    for index, cycle in enumerate(cycles):
        radars = {int(s) for s in np.unique(cycle.sensor)} or {-1}
        stale = any(times[index] - times[i] > window_s for i in latest.values())
        if latest and (stale or radars & latest.keys()):
            groups.append(_merge(cycles, sorted(set(latest.values()))))
            latest = {}
        for radar in radars:
            latest[radar] = index
    if latest:
        groups.append(_merge(cycles, sorted(set(latest.values()))))
    return [g for g in groups if len(g)]


def _merge(cycles: Sequence[Any], indices: list[int]) -> GroupedCycle:
    """One group of the cycles ``indices``, detections in time order."""
    indices = sorted(indices, key=lambda i: (cycles[i].time, i))
    members = [cycles[i] for i in indices]
    n = np.array([len(c.sensor) for c in members], dtype=float)
    t = np.array([c.time for c in members], dtype=float)
    labels = [c.label for c in members]
    return GroupedCycle(
        sensor=np.concatenate([c.sensor for c in members]).astype(np.int64),
        azimuth=np.concatenate([c.azimuth for c in members]).astype(float),
        radial_velocity=np.concatenate([c.radial_velocity for c in members]).astype(float),
        detection_time=np.concatenate([np.full(len(c.sensor), c.time) for c in members]),
        n_own=int(n.sum()),  # no incoming cycle: the whole group is its own
        time=float(np.dot(n, t) / n.sum()) if n.sum() else float(t[-1]),
        span=float(t.max() - t.min()),
        cycle_time=float(t.max()),
        members=tuple(indices),
        range=np.concatenate([c.range for c in members]).astype(float),
        label=None if any(lb is None for lb in labels) else np.concatenate(labels),
    )


def gate_innovations(
    estimates: NDArray[np.float64],
    covariances: NDArray[np.float64],
    valid: NDArray[np.bool_],
    *,
    initial_state: NDArray[np.float64],
    initial_covariance: NDArray[np.float64],
    variance_rate: NDArray[np.float64],
    dt: NDArray[np.float64],
    threshold: float,
    max_rejections: int,
    distances: NDArray[np.float64] | None = None,
) -> NDArray[np.bool_]:
    """Reject estimates inconsistent with the last accepted one (a chi-square gate).

    Estimate ``b`` is kept when ``d^T S^-1 d <= threshold`` with ``d`` its difference to the
    last accepted estimate and ``S`` the sum of both covariances and the random-walk growth
    ``diag(variance_rate) * (time since)``. After ``max_rejections`` rejections in a row
    the next valid estimate is accepted whatever it is, so the gate cannot lock out.

    Sliding groups of unsynchronised radars mix cycles of different times; when the motion
    changes fast within a group, RANSAC can settle on a degenerate solution supported by
    one radar alone (a rear radar's detections fit a whole line of ``(yaw_rate, vx)``);
    this gate catches those.

    Args:
        estimates: ``(N, 3)`` states; covariances ``(N, 3, 3)``; valid ``(N,)``.
        initial_state, initial_covariance: the last accepted estimate before these.
        variance_rate: ``(3,)`` growth of the variance per second.
        dt: ``(N,)`` s, time since the previous cycle.
        threshold: chi-square threshold (3 DOF).
        max_rejections: rejections in a row after which the gate opens.
        distances: ``(N,)`` filled with each tested estimate's squared distance (NaN for
            the invalid ones), if given.

    Returns:
        ``(N,)`` the valid flags after the gate.
    """
    keep = np.asarray(valid, dtype=bool).copy()
    state = np.asarray(initial_state, dtype=float)
    covariance = np.asarray(initial_covariance, dtype=float)
    rate = np.asarray(variance_rate, dtype=float)
    elapsed = 0.0
    rejected = 0
    if distances is not None:
        distances[:] = np.nan
    for b in range(keep.shape[0]):
        elapsed += float(dt[b])
        if not keep[b]:
            continue
        d = estimates[b] - state
        s = covariances[b] + covariance + np.diag(rate * elapsed)
        active = np.diag(s) > 0  # a 2-DOF estimate has vy fixed: no variance there
        d, s = d[active], s[np.ix_(active, active)]
        try:
            distance = float(d @ np.linalg.solve(s, d))
        except np.linalg.LinAlgError:
            distance = np.inf
        if distances is not None:
            distances[b] = distance
        if distance > threshold and rejected < max_rejections:
            keep[b] = False
            rejected += 1
            continue
        state, covariance, elapsed, rejected = estimates[b], covariances[b], 0.0, 0
    return keep
