"""Radar cycles in one vectorised pass: the one way the package makes a radar cycle.

:func:`sample_flat` simulates ``C`` cycles of reflectors given in each cycle's vehicle frame
(:class:`CycleInputs`): the geometry of all cycles (radar frames, fields of view,
occlusion, Doppler) in one pass over (radars x points of all cycles); only the random draws
stay in a loop over the cycles, in a fixed order per cycle (detection, noise, clutter
count and clutter, the shuffle within a radar, then the faults' dropouts, burst decision
and burst), and noise, clutter, grouping, the per-radar cap and the faults are then
applied to all cycles at once. A cycle costs a few small NumPy calls instead of about a
hundred, which is what the env's sub-step cycles and the unsynchronised radars' many
single-radar cycles need. The one-cycle-at-a-time form of the same draws is kept in the
tests as the oracle this pass is tested against (``tests/radar/_oracle.py``).

The model's precomputed mount geometry is a :class:`SensorGeometry` (public, immutable),
the faults a :class:`~radar_ego_env.radar.faults.FaultSettings`.

Two implementations of the geometry before the draws and of the detections after them:
the NumPy reference here, and the compiled kernels of :mod:`radar_ego_env.radar._compiled`
(numba, imported on first use), which run by default when numba imports (``kernel=``,
or ``RADAR_EGO_KERNEL=numpy`` for the reference). The draws between them are the same
code for both, so both take the same numbers from the radar's generator and give
bit-identical cycles (``tests/radar/test_compiled_radar.py``).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.model import radial_velocity, sensor_velocity
from radar_ego_env.radar.config import RadarConfig
from radar_ego_env.radar.cycle import LABEL_CLUTTER, LABEL_STATIONARY, readonly
from radar_ego_env.radar.faults import FaultDraws, FaultSettings, apply_faults
from radar_ego_env.radar.kernels import compiled_module

__all__ = ["EPS_SHORTEN", "CycleInputs", "FlatCycles", "SensorGeometry", "sample_flat"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

EPS_SHORTEN = 1e-2
"""m: lines of sight stop this short of the point (a point on a box's near face is seen)."""


@dataclass(frozen=True)
class SensorGeometry:
    """The radars' precomputed geometry and constants (built once per sensor model).

    Planar vectors are complex numbers ``x + iy`` in the vehicle frame.

    Attributes:
        config: the radar settings (the radars' true mounts).
        mx, my, yaw: ``(M,)`` mount positions (m) and yaws (rad).
        mount: ``(M, 1)`` mount positions.
        to_sensor: ``(M, 1)`` rotations vehicle -> sensor frame (``exp(-i yaw)``).
        cos_fov: cosine of the half field of view.
        grid_theta: ``(M, 9)`` vehicle-frame azimuths across each field of view (rad), for
            the clutter span of a cycle with fewer than two stationary detections.
        sigma: ``(3, 1)`` noise of azimuth (rad), range (m), radial velocity (m/s).
        clutter_scale, clutter_offset: ``(5, 1)`` clutter rows (azimuth, range, -, radar,
            label) from uniform draws: ``u * scale + offset``.
    """

    config: RadarConfig
    mx: FloatArray
    my: FloatArray
    yaw: FloatArray
    mount: ComplexArray
    to_sensor: ComplexArray
    cos_fov: float
    grid_theta: FloatArray
    sigma: FloatArray
    clutter_scale: FloatArray
    clutter_offset: FloatArray

    @classmethod
    def of(cls, config: RadarConfig) -> SensorGeometry:
        """The geometry of ``config``'s radars."""
        mounts = config.mount_array
        mx, my, yaw = (mounts[:, k].copy() for k in range(3))
        m = float(len(mounts))
        return cls(
            config=config,
            mx=mx,
            my=my,
            yaw=yaw,
            mount=(mx + 1j * my)[:, None],
            to_sensor=np.exp(-1j * yaw)[:, None],
            cos_fov=float(np.cos(config.fov)),
            grid_theta=yaw[:, None] + np.linspace(-config.fov, config.fov, 9)[None, :],
            sigma=np.array([[config.sigma_azimuth], [config.sigma_range], [config.sigma_velocity]]),
            clutter_scale=np.array(
                [[2.0 * config.fov], [config.max_range - config.min_range], [1.0], [m], [0.0]]
            ),
            clutter_offset=np.array(
                [[-config.fov], [config.min_range], [0.0], [0.0], [LABEL_CLUTTER]], dtype=float
            ),
        )

    @property
    def n_sensors(self) -> int:
        """Number of radars ``M``."""
        return int(self.mx.shape[0])

    @cached_property
    def any_noise(self) -> bool:
        """Whether any measurement is noisy (then the cycles draw noise)."""
        return bool(np.any(self.sigma > 0.0))

    @cached_property
    def columns(self) -> tuple[FloatArray, ...]:
        """The compiled pass's arguments, made once (contiguous; do not change): the real
        and imaginary parts of ``to_sensor``, ``sigma``, ``clutter_scale``, ``clutter_offset``
        (``(M,)``, ``(M,)``, ``(3,)``, ``(5,)``, ``(5,)``)."""
        parts = (self.to_sensor.real, self.to_sensor.imag, self.sigma, self.clutter_scale)
        return tuple(part[:, 0].copy() for part in (*parts, self.clutter_offset))


@dataclass(frozen=True)
class CycleInputs:
    """The reflectors of ``C`` cycles, each in its own vehicle frame (complex ``x + iy``).

    Within a cycle the points are in the order the draws follow (the order of ``points``
    restricted to the cycle); cycles may interleave.

    Attributes:
        points: ``(K,)`` positions (m) in the vehicle frame of the point's cycle.
        velocities: ``(K,)`` over-ground velocities (m/s), same frame.
        labels: ``(K,)`` int8, 0 stationary or 1 moving.
        point_cycle: ``(K,)`` the cycle of each point.
        states: ``(C, 3)`` true ego motion ``(yaw_rate, vx, vy)`` of each cycle.
        box_centre: ``(B,)`` occluder centres (complex, vehicle frame of their cycle).
        box_axis: ``(B,)`` unit first axes.
        box_half: ``(2, B)`` half extents (m).
        box_cycle: ``(B,)`` the cycle of each occluder.
        scanning: ``None`` (every radar scans in every cycle) or ``(C, M)`` bool, the
            radars that scan in each cycle (clutter scales to their share).
        times: ``None`` (all 0) or ``(C,)`` s, each cycle's time.
        poses: ``None`` (unknown: NaN) or ``(C, 3)`` the ego's true body-centre pose
            ``(x, y, yaw)`` in the ISO world, passed to the cycles' truth.
        point_owner: ``None`` or ``(K,)`` the occluder (index into the boxes) on whose
            outline each point lies, or -1: a point inside its owner box is never hidden
            by that box.
    """

    points: ComplexArray
    velocities: ComplexArray
    labels: NDArray[np.int8]
    point_cycle: NDArray[np.intp]
    states: FloatArray
    box_centre: ComplexArray
    box_axis: ComplexArray
    box_half: FloatArray
    box_cycle: NDArray[np.intp]
    scanning: NDArray[np.bool_] | None = None
    times: FloatArray | None = None
    poses: FloatArray | None = None
    point_owner: NDArray[np.intp] | None = None

    @property
    def n_cycles(self) -> int:
        """Number of cycles ``C``."""
        return int(self.states.shape[0])


@dataclass(frozen=True)
class FlatCycles:
    """The detections of ``C`` cycles, concatenated cycle by cycle (read-only arrays).

    ``counts[c]`` detections belong to cycle ``c``; ``states`` ``(C, 3)`` the truth;
    ``sensors_down`` the radars down in each cycle (faults).
    """

    sensor: NDArray[np.int64]
    azimuth: FloatArray
    range: FloatArray
    radial_velocity: FloatArray
    label: NDArray[np.int8]
    counts: NDArray[np.intp]
    states: FloatArray
    sensors_down: list[tuple[int, ...]]


def _scanning_pairs(
    scanning: NDArray[np.bool_], point_cycle: NDArray[np.intp]
) -> tuple[NDArray[np.intp] | None, NDArray[np.intp]]:
    """(point, radar) of every point with each radar that scans in the point's cycle.

    ``point`` is ``None`` when one radar scans in every cycle (the pairs are the points).
    """
    radars = np.argsort(~scanning, axis=1, kind="stable")  # each cycle's scanning radars first
    per_cycle = scanning.sum(axis=1)
    if per_cycle.min(initial=1) == 1 and per_cycle.max(initial=1) == 1:  # one radar a cycle
        return None, radars[point_cycle, 0]
    repeats = per_cycle[point_cycle]
    point = np.repeat(np.arange(point_cycle.shape[0]), repeats)
    slot = np.arange(point.shape[0]) - np.repeat(np.cumsum(repeats) - repeats, repeats)
    return point, radars[point_cycle[point], slot]


def widened(low: Any, high: Any, min_width: float = 1.0) -> tuple[Any, Any]:
    """``(low, high)`` widened symmetrically to at least ``min_width`` (element-wise)."""
    widen = np.maximum(0.0, 0.5 * (min_width - (high - low)))
    return low - widen, high + widen


_NO_U = np.zeros(0)  # no fault decisions to make (offsets only)


def sample_flat(
    geometry: SensorGeometry,
    inputs: CycleInputs,
    rng: np.random.Generator,
    faults: FaultSettings | None = None,
    kernel: str = "auto",
) -> FlatCycles:
    """The detections of every cycle of ``inputs`` (see the module docstring).

    Args:
        geometry: the radars (their true mounts).
        inputs: the reflectors of the cycles.
        rng: the radar's generator.
        faults: radar faults drawn per cycle after its detections (``None``: off).
        kernel: ``"auto"`` (the compiled pass when numba imports, unless
            ``RADAR_EGO_KERNEL=numpy``), ``"numba"`` or ``"numpy"`` (the reference). Both
            draw the same numbers in the same order and give bit-identical cycles.
    """
    g, cfg = geometry, geometry.config
    n_cycles = inputs.n_cycles
    compiled = compiled_module(kernel)
    if compiled is None:
        pairs = _visible_pairs(g, inputs)
    else:
        pairs = compiled.visible_pairs_of(g, inputs)
    sensor, point, cycle, seen, ranges, keep, n_pairs = pairs
    if compiled is None or (faults is not None and faults.active):
        draws = _draw_cycles(g, inputs, rng, faults, keep, cycle, n_pairs)
    else:  # the same draws in the compiled loop
        keep, noise, clutter, n_clutter, shuffle = compiled.draws_of(g, inputs, rng, keep, n_pairs)
        draws = CycleDraws(keep, noise, clutter, shuffle, n_clutter, FaultDraws())
    if compiled is None:
        block, block_cycle = _detections(g, inputs, draws, sensor, point, cycle, seen, ranges)
    else:
        block, block_cycle = compiled.detections_of(
            g, inputs, draws, sensor, point, cycle, seen, ranges
        )
    down: list[tuple[int, ...]] = [()] * n_cycles
    if faults is not None and faults.active:
        block, block_cycle, down = apply_faults(block, block_cycle, n_cycles, draws.faults, cfg)
    sensor_out = block[3].astype(np.int64)
    label_out = block[4].astype(np.int8)
    block.flags.writeable = False  # its rows are the cycles' arrays: unchangeable
    arrays = (sensor_out, block[0], block[1], block[2], label_out)
    for array in arrays:
        array.flags.writeable = False
    return FlatCycles(
        *arrays,
        counts=np.bincount(block_cycle, minlength=n_cycles),
        states=readonly(inputs.states.copy()),
        sensors_down=down,
    )


Pairs = tuple[
    NDArray[np.intp], NDArray[np.intp], NDArray[np.intp], ComplexArray, FloatArray,
    NDArray[np.bool_], NDArray[np.intp],
]  # fmt: skip
"""(radar, point, cycle, point in the radar frame, range, visible, pairs per cycle)."""


def _visible_pairs(g: SensorGeometry, inputs: CycleInputs) -> Pairs:
    """The (radar, point) pairs in view, in (cycle, radar, point) order, and whether each
    line of sight is free (the NumPy reference)."""
    cfg = g.config
    m = g.n_sensors
    z = inputs.points
    k = z.shape[0]
    point_cycle = inputs.point_cycle
    if inputs.scanning is None:
        # (M, K) every point in every radar's frame, flattened radar-major.
        local = ((z - g.mount) * g.to_sensor).ravel()
    else:  # only the (radar, point) pairs whose radar scans in the point's cycle
        candidate_point, candidate_radar = _scanning_pairs(inputs.scanning, point_cycle)
        mount, rotation = g.mount[:, 0], g.to_sensor[:, 0]
        points = z if candidate_point is None else z[candidate_point]
        local = (points - mount[candidate_radar]) * rotation[candidate_radar]
        if candidate_point is None:  # one radar a cycle: the pairs are the points
            candidate_point = np.arange(k)
    dist = np.abs(local)
    in_view = (local.real >= dist * g.cos_fov) & (dist <= cfg.max_range)
    if cfg.min_range > 0.0:
        in_view &= dist >= cfg.min_range
    pair = np.flatnonzero(in_view)
    # Cycle by cycle; within one, radar-major then point order.
    if inputs.scanning is None:
        sensor, point = np.divmod(pair, k) if k else (pair, pair)
        cycle = point_cycle[point]
        order = np.argsort(cycle, kind="stable")
    else:
        sensor, point = candidate_radar[pair], candidate_point[pair]
        cycle = point_cycle[point]
        # candidate pairs run point by point, so a stable sort by (cycle, radar) keeps
        # each radar's points in order: the (cycle, radar, point) order
        order = np.argsort(cycle * m + sensor, kind="stable")
    pair, sensor, point, cycle = pair[order], sensor[order], point[order], cycle[order]
    seen = local[pair]
    ranges = dist[pair]
    if cfg.occlusion and inputs.box_cycle.size and pair.size:
        keep = _visible_many(g, sensor, point, cycle, seen, ranges, inputs)
    else:
        keep = np.ones(pair.size, dtype=bool)
    n_pairs = np.bincount(cycle, minlength=inputs.n_cycles)
    return sensor, point, cycle, seen, ranges, keep, n_pairs


@dataclass
class CycleDraws:
    """The random numbers of one pass, drawn cycle by cycle: per cycle parts
    (:func:`_draw_cycles`), or joined arrays from the compiled draw loop."""

    keep: NDArray[np.bool_]
    noise: list[FloatArray] | FloatArray
    clutter: list[FloatArray] | FloatArray
    shuffle: list[FloatArray] | FloatArray
    n_clutter: list[int] | NDArray[np.int64]
    faults: FaultDraws


def _draw_cycles(
    g: SensorGeometry,
    inputs: CycleInputs,
    rng: np.random.Generator,
    faults: FaultSettings | None,
    keep: NDArray[np.bool_],
    cycle: NDArray[np.intp],
    n_pairs: NDArray[np.intp],
) -> CycleDraws:
    """Every cycle's draws in their fixed order (both paths): detection (``keep`` is
    updated in place: visible and detected), noise, clutter count and clutter, the
    shuffle within a radar, the faults' decisions and bursts."""
    cfg = g.config
    n_cycles = inputs.n_cycles
    m = g.n_sensors
    ends = np.cumsum(n_pairs).tolist()
    pair_counts = n_pairs.tolist()
    detect = cfg.detection_probability < 1.0
    noisy = g.any_noise
    clutter_rate = cfg.clutter_per_scan
    if inputs.scanning is None:
        shares = [1.0] * n_cycles
    else:
        shares = (inputs.scanning.sum(axis=1) / float(m)).tolist()
    active = faults is not None and faults.active
    n_fault_u = len(faults.dropout_sensors) + (faults.clutter_burst_size > 0) if active else 0
    draws = CycleDraws(keep, [], [], [], [0] * n_cycles, FaultDraws())
    if not detect:
        kept_counts = np.bincount(cycle[keep], minlength=n_cycles).tolist()
    # Uniform draws that follow each other (a cycle's clutter, its shuffle, its fault
    # decisions and, without faults, the next cycle's detection draw) come from one call:
    # the same numbers as one call each.
    u_detect = None
    for c in range(n_cycles):
        if detect:
            p = pair_counts[c]
            if p:
                if u_detect is None:
                    u_detect = rng.random(p)
                end = ends[c]
                part = keep[end - p : end]
                part &= u_detect < cfg.detection_probability
                n = int(np.count_nonzero(part))
            else:
                n = 0
            u_detect = None
        else:
            n = kept_counts[c]
        if n and noisy:
            draws.noise.append(rng.standard_normal((3, n)))
        count = 0
        if clutter_rate > 0.0:
            count = int(rng.poisson(clutter_rate * shares[c]))
            draws.n_clutter[c] = count
        total = n + count
        detect_next = pair_counts[c + 1] if detect and not active and c + 1 < n_cycles else 0
        size = 5 * count + total + n_fault_u + detect_next
        if size:
            u = rng.random(size)
            if count:
                draws.clutter.append(u[: 5 * count].reshape(5, count))
            if total:
                draws.shuffle.append(u[5 * count : 5 * count + total])
            if detect_next:
                u_detect = u[size - detect_next :]
        if active:  # after the cycle's own draws (n_fault_u > 0 implies size > 0)
            decisions = u[5 * count + total : 5 * count + total + n_fault_u] if n_fault_u else _NO_U
            draws.faults.draw(c, decisions, faults, inputs.scanning, m, rng)
    return draws


def _detections(
    g: SensorGeometry,
    inputs: CycleInputs,
    draws: CycleDraws,
    sensor: NDArray[np.intp],
    point: NDArray[np.intp],
    cycle: NDArray[np.intp],
    seen: ComplexArray,
    ranges: FloatArray,
) -> tuple[FloatArray, NDArray[np.intp]]:
    """The rows ``(5, N)`` (azimuth, range, radial velocity, radar, label) of all cycles'
    detections and clutter, shuffled within each radar and capped, and their cycles (the
    NumPy reference)."""
    cfg = g.config
    n_cycles = inputs.n_cycles
    m = g.n_sensors
    kept = np.flatnonzero(draws.keep)
    sensor, point, cycle = sensor[kept], point[kept], cycle[kept]
    seen, ranges = seen[kept], ranges[kept]
    theta_s = np.angle(seen)
    theta = theta_s + g.yaw[sensor]
    vsx, vsy = sensor_velocity(inputs.states[:, None, :], g.mx, g.my)  # (C, M)
    target = inputs.velocities[point]
    v_d = radial_velocity(theta, vsx[cycle, sensor], vsy[cycle, sensor], target.real, target.imag)
    point_labels = inputs.labels[point]
    block = np.array([theta_s, ranges, v_d, sensor, point_labels], dtype=float)
    if draws.noise:
        block[:3] += g.sigma * np.concatenate(draws.noise, axis=1)
        np.abs(block[1], out=block[1])
    block_cycle = cycle
    if draws.clutter:
        clutter, clutter_cycle = _clutter_rows(
            g, draws.clutter, draws.n_clutter, v_d, point_labels, cycle, vsx, vsy,
            inputs.scanning,
        )  # fmt: skip
        block = np.concatenate([block, clutter], axis=1)
        block_cycle = np.concatenate([cycle, clutter_cycle])
        by_cycle = np.argsort(block_cycle, kind="stable")  # detections, then clutter
        block, block_cycle = block[:, by_cycle], block_cycle[by_cycle]
    if draws.shuffle:
        key = block[3] + np.concatenate(draws.shuffle)
        order = np.lexsort((key, block_cycle))
        block, block_cycle = block[:, order], block_cycle[order]
        block, block_cycle = _capped(block, block_cycle, n_cycles, m, cfg.max_detections)
    return block, block_cycle


def _capped(
    block: FloatArray, block_cycle: NDArray[np.intp], n_cycles: int, m: int, cap: int
) -> tuple[FloatArray, NDArray[np.intp]]:
    """Keep the first ``cap`` detections of each radar in each cycle (block sorted)."""
    n = block.shape[1]
    if n <= cap:
        return block, block_cycle
    group = block_cycle * m + block[3].astype(np.intp)
    counts = np.bincount(group, minlength=n_cycles * m)
    if counts.max() <= cap:
        return block, block_cycle
    rank = np.arange(n) - (np.cumsum(counts) - counts)[group]
    keep = rank < cap
    return block[:, keep], block_cycle[keep]


def _clutter_rows(
    g: SensorGeometry,
    parts: list[FloatArray],
    n_clutter: list[int],
    v_d: FloatArray,
    labels: NDArray[np.int8],
    cycle: NDArray[np.intp],
    vsx: FloatArray,
    vsy: FloatArray,
    scanning: NDArray[np.bool_] | None,
) -> tuple[FloatArray, NDArray[np.intp]]:
    """The clutter detections ``(5, N)`` of every cycle from their uniform draws."""
    cfg = g.config
    n_cycles = len(n_clutter)
    counts = np.asarray(n_clutter, dtype=np.intp)
    clutter_cycle = np.repeat(np.arange(n_cycles), counts)
    clutter = np.concatenate(parts, axis=1)
    if cfg.clutter_velocity_range is not None:
        low_c, high_c = cfg.clutter_velocity_range
        span, low = high_c - low_c, low_c
    else:
        low_all, high_all = _clutter_intervals(g, v_d, labels, cycle, vsx, vsy, scanning, counts)
        span = (high_all - low_all)[clutter_cycle]
        low = low_all[clutter_cycle]
    clutter[2] *= span
    clutter *= g.clutter_scale
    clutter[2] += low
    clutter += g.clutter_offset
    if scanning is not None:  # uniform over each cycle's scanning radars
        n_scanning = scanning.sum(axis=1)
        share = (n_scanning / float(g.n_sensors))[clutter_cycle]
        pick = (clutter[3] * share).astype(np.intp)
        radars = np.argsort(~scanning, axis=1, kind="stable")  # scanning ones first
        limit = n_scanning[clutter_cycle] - 1
        clutter[3] = radars[clutter_cycle, np.minimum(pick, limit)]
    np.floor(clutter[3], out=clutter[3])
    return clutter, clutter_cycle


def _clutter_intervals(
    g: SensorGeometry,
    v_d: FloatArray,
    labels: NDArray[np.int8],
    cycle: NDArray[np.intp],
    vsx: FloatArray,
    vsy: FloatArray,
    scanning: NDArray[np.bool_] | None,
    n_clutter: NDArray[np.intp],
) -> tuple[FloatArray, FloatArray]:
    """``(C,)`` each cycle's clutter interval (m/s): the span of its noise-free stationary
    radial velocities, or with fewer than two of them the span over its radars' fields of
    view; widened to at least 1 m/s."""
    n_cycles = n_clutter.shape[0]
    stationary = labels == LABEL_STATIONARY
    values = v_d[stationary]
    counts = np.bincount(cycle[stationary], minlength=n_cycles)
    low = np.zeros(n_cycles)
    high = np.zeros(n_cycles)
    filled = counts > 0
    if values.size:
        starts = (np.cumsum(counts) - counts)[filled]
        low[filled] = np.minimum.reduceat(values, starts)
        high[filled] = np.maximum.reduceat(values, starts)
    for c in np.flatnonzero((counts < 2) & (n_clutter > 0)).tolist():
        grid, sx, sy = g.grid_theta, vsx[c], vsy[c]
        if scanning is not None:
            radars = np.flatnonzero(scanning[c])
            grid, sx, sy = grid[radars], sx[radars], sy[radars]
        v_grid = radial_velocity(grid, sx[:, None], sy[:, None])
        low[c], high[c] = float(v_grid.min()), float(v_grid.max())
    return widened(low, high)


def _visible_many(
    g: SensorGeometry,
    sensor: NDArray[np.intp],
    point: NDArray[np.intp],
    cycle: NDArray[np.intp],
    seen: ComplexArray,
    length: FloatArray,
    inputs: CycleInputs,
) -> NDArray[np.bool_]:
    """Whether the line of sight of each (radar, point) pair misses every box of its cycle.

    Separating-axis test of each segment against each rectangle, in the box's frame: they
    overlap unless one of the box's two axes or the segment's normal separates them
    (strictly, so a segment that only grazes a box is not blocked). Lines of sight stop
    :data:`EPS_SHORTEN` short of the point. One flat list of (pair, box of the pair's
    cycle) entries, the same test per entry.
    """
    box_cycle = inputs.box_cycle
    n_boxes = box_cycle.shape[0]
    per_cycle = np.bincount(box_cycle, minlength=inputs.n_cycles)
    by_cycle = np.argsort(box_cycle, kind="stable")
    first_box = np.cumsum(per_cycle) - per_cycle
    per_pair = per_cycle[cycle]
    pair_of = np.repeat(np.arange(cycle.shape[0]), per_pair)
    first_entry = np.cumsum(per_pair) - per_pair
    box = by_cycle[
        np.arange(pair_of.shape[0]) + np.repeat(first_box[cycle] - first_entry, per_pair)
    ]
    to_box = np.conj(inputs.box_axis)
    # Radar position and sensor -> box rotation for every (radar, box), then per entry.
    flat = sensor[pair_of] * n_boxes + box
    start = ((g.mount - inputs.box_centre) * to_box).ravel()[flat]
    sensor_to_box = (np.conj(g.to_sensor) * to_box).ravel()[flat]
    half_a, half_b = inputs.box_half[0][box], inputs.box_half[1][box]
    scale = 0.5 - (0.5 * EPS_SHORTEN) / np.maximum(length, EPS_SHORTEN)
    half_seg = (seen * scale)[pair_of] * sensor_to_box
    mid = start + half_seg
    extent_a = np.abs(half_seg.real)
    extent_b = np.abs(half_seg.imag)
    hit = np.abs(mid.real) < half_a + extent_a
    hit &= np.abs(mid.imag) < half_b + extent_b
    cross = start.real * half_seg.imag - start.imag * half_seg.real
    hit &= np.abs(cross) < half_a * extent_b + half_b * extent_a
    if inputs.point_owner is not None:
        owned = inputs.point_owner[point[pair_of]] == box
        entry = np.flatnonzero(owned & hit)
        if entry.size:
            ob = box[entry]
            rel = (inputs.points[point[pair_of[entry]]] - inputs.box_centre[ob]) * to_box[ob]
            inside = (np.abs(rel.real) < inputs.box_half[0][ob] - EPS_SHORTEN) & (
                np.abs(rel.imag) < inputs.box_half[1][ob] - EPS_SHORTEN
            )
            hit[entry[inside]] = False
    visible = np.ones(cycle.shape[0], dtype=bool)
    visible[pair_of[hit]] = False
    return visible
