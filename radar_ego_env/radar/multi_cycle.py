"""Many radar cycles in one vectorised pass, with the draws of sampling them one by one.

:meth:`RadarSensorModel.sample_cycles <radar_ego_env.radar.RadarSensorModel.sample_cycles>`
returns exactly the cycles that ``C`` calls of :meth:`~radar_ego_env.radar.RadarSensorModel.
sample_complex` (the reference, one cycle at a time) would return in order with the same
generator: the same random draws in the same order, the same arithmetic per element. The
geometry of all cycles (radar frames, fields of view, occlusion, Doppler) is computed in one
pass over (radars x points of all cycles); only the random draws stay in a loop over the
cycles (detection, noise, clutter count and clutter, the shuffle within a radar), in the
reference's order, and noise, clutter, grouping and the per-radar cap are then applied to
all cycles at once. A cycle costs a few small NumPy calls instead of about a hundred, which
is what the env's sub-step cycles and the unsynchronised radars' many single-radar cycles
need. Pure NumPy, like the rest of :mod:`radar_ego_env.radar`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.model import radial_velocity, sensor_velocity

__all__ = ["CycleInputs", "FlatCycles", "MultiCycleSampling"]

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]

_EPS_SHORTEN = 1e-2  # m: as in radar/sensor.py (lines of sight stop this short of the point)
_LABEL_STATIONARY = 0
_LABEL_CLUTTER = 2


@dataclass(frozen=True)
class CycleInputs:
    """The reflectors of ``C`` cycles, each in its own vehicle frame (complex ``x + iy``).

    Within a cycle the points must be in the order the reference would get them (the
    order of ``points`` restricted to the cycle); cycles may interleave.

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

    @property
    def n_cycles(self) -> int:
        """Number of cycles ``C``."""
        return int(self.states.shape[0])


@dataclass(frozen=True)
class FlatCycles:
    """The detections of ``C`` cycles, concatenated cycle by cycle (read-only arrays).

    ``counts[c]`` detections belong to cycle ``c``; ``states`` ``(C, 3)`` the truth.
    """

    sensor: NDArray[np.int64]
    azimuth: FloatArray
    range: FloatArray
    radial_velocity: FloatArray
    label: NDArray[np.int8]
    counts: NDArray[np.intp]
    states: FloatArray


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


def _widened(low: FloatArray, high: FloatArray, min_width: float = 1.0) -> tuple[Any, Any]:
    """Element-wise ``radar.sensor._widened``: ``(low, high)`` widened to ``min_width``."""
    widen = np.maximum(0.0, 0.5 * (min_width - (high - low)))
    return low - widen, high + widen


class MultiCycleSampling:
    """Mixin of :class:`~radar_ego_env.radar.RadarSensorModel`: cycles in one pass.

    Uses the model's precomputed mount geometry (set by its ``__init__``).
    """

    config: Any
    n_sensors: int

    def _sample_flat(self, inputs: CycleInputs, rng: np.random.Generator) -> FlatCycles:
        """The detections of every cycle of ``inputs`` (see the module docstring)."""
        cfg = self.config
        n_cycles = inputs.n_cycles
        z = inputs.points
        k = z.shape[0]
        point_cycle = inputs.point_cycle
        if inputs.scanning is None:
            # (M, K) every point in every radar's frame, flattened radar-major.
            local = ((z - self._mount_c) * self._rot_c).ravel()
        else:  # only the (radar, point) pairs whose radar scans in the point's cycle
            candidate_point, candidate_radar = _scanning_pairs(inputs.scanning, point_cycle)
            mount, rotation = self._mount_c[:, 0], self._rot_c[:, 0]
            points = z if candidate_point is None else z[candidate_point]
            local = (points - mount[candidate_radar]) * rotation[candidate_radar]
            if candidate_point is None:  # one radar a cycle: the pairs are the points
                candidate_point = np.arange(k)
        dist = np.abs(local)
        in_view = (local.real >= dist * self._cos_fov) & (dist <= cfg.max_range)
        if cfg.min_range > 0.0:
            in_view &= dist >= cfg.min_range
        pair = np.flatnonzero(in_view)
        # Cycle by cycle; within one, radar-major then point order (the reference's).
        if inputs.scanning is None:
            sensor, point = np.divmod(pair, k) if k else (pair, pair)
            cycle = point_cycle[point]
            order = np.argsort(cycle, kind="stable")
        else:
            sensor, point = candidate_radar[pair], candidate_point[pair]
            cycle = point_cycle[point]
            # candidate pairs run point by point, so a stable sort by (cycle, radar) keeps
            # each radar's points in order: the (cycle, radar, point) order
            order = np.argsort(cycle * self.n_sensors + sensor, kind="stable")
        pair, sensor, point, cycle = pair[order], sensor[order], point[order], cycle[order]
        seen = local[pair]
        ranges = dist[pair]
        if cfg.occlusion and inputs.box_cycle.size and pair.size:
            keep = self._visible_many(sensor, cycle, seen, ranges, inputs)
        else:
            keep = np.ones(pair.size, dtype=bool)
        n_pairs = np.bincount(cycle, minlength=n_cycles)
        ends = np.cumsum(n_pairs).tolist()
        pair_counts = n_pairs.tolist()

        # The draws, cycle by cycle in the reference's order.
        detect = cfg.detection_probability < 1.0
        noisy = self._any_noise
        clutter_rate = cfg.clutter_per_scan
        if inputs.scanning is None:
            shares = [1.0] * n_cycles
        else:
            shares = (inputs.scanning.sum(axis=1) / self._m).tolist()
        if not detect:
            kept_counts = np.bincount(cycle[keep], minlength=n_cycles).tolist()
        noise_parts: list[FloatArray] = []
        clutter_parts: list[FloatArray] = []
        shuffle_parts: list[FloatArray] = []
        n_clutter = [0] * n_cycles
        # Uniform draws that follow each other in the reference (a cycle's clutter, its
        # shuffle and the next cycle's detection draw) come from one call: the same numbers.
        detect_next = pair_counts[0] if detect and n_cycles else 0
        u_detect = rng.random(detect_next) if detect_next else None
        for c in range(n_cycles):
            if detect:
                p = pair_counts[c]
                if p:
                    end = ends[c]
                    part = keep[end - p : end]
                    part &= u_detect < cfg.detection_probability
                    n = int(np.count_nonzero(part))
                else:
                    n = 0
            else:
                n = kept_counts[c]
            if n and noisy:
                noise_parts.append(rng.standard_normal((3, n)))
            count = 0
            if clutter_rate > 0.0:
                count = int(rng.poisson(clutter_rate * shares[c]))
                n_clutter[c] = count
            total = n + count
            detect_next = pair_counts[c + 1] if detect and c + 1 < n_cycles else 0
            size = 5 * count + total + detect_next
            if size:
                u = rng.random(size)
                if count:
                    clutter_parts.append(u[: 5 * count].reshape(5, count))
                if total:
                    shuffle_parts.append(u[5 * count : 5 * count + total])
                u_detect = u[5 * count + total :]

        # Detections of all cycles at once.
        kept = np.flatnonzero(keep)
        sensor, point, cycle = sensor[kept], point[kept], cycle[kept]
        seen, ranges = seen[kept], ranges[kept]
        theta_s = np.angle(seen)
        theta = theta_s + self._yaw[sensor]
        vsx, vsy = sensor_velocity(inputs.states[:, None, :], self._mx, self._my)  # (C, M)
        target = inputs.velocities[point]
        v_d = radial_velocity(
            theta, vsx[cycle, sensor], vsy[cycle, sensor], target.real, target.imag
        )
        point_labels = inputs.labels[point]
        block = np.array([theta_s, ranges, v_d, sensor, point_labels], dtype=float)
        if noise_parts:
            block[:3] += self._sigma_column * np.concatenate(noise_parts, axis=1)
            np.abs(block[1], out=block[1])
        block_cycle = cycle
        if clutter_parts:
            clutter, clutter_cycle = self._clutter_rows(
                clutter_parts, n_clutter, v_d, point_labels, cycle, vsx, vsy, inputs.scanning
            )
            block = np.concatenate([block, clutter], axis=1)
            block_cycle = np.concatenate([cycle, clutter_cycle])
            by_cycle = np.argsort(block_cycle, kind="stable")  # detections, then clutter
            block, block_cycle = block[:, by_cycle], block_cycle[by_cycle]
        if shuffle_parts:
            key = block[3] + np.concatenate(shuffle_parts)
            order = np.lexsort((key, block_cycle))
            block, block_cycle = block[:, order], block_cycle[order]
            block, block_cycle = self._capped(block, block_cycle, n_cycles)
        sensor_out = block[3].astype(np.int64)
        label_out = block[4].astype(np.int8)
        arrays = (sensor_out, block[0], block[1], block[2], label_out)
        for array in arrays:
            array.flags.writeable = False
        states = inputs.states.copy()
        states.flags.writeable = False
        return FlatCycles(
            *arrays, counts=np.bincount(block_cycle, minlength=n_cycles), states=states
        )

    def _capped(
        self, block: FloatArray, block_cycle: NDArray[np.intp], n_cycles: int
    ) -> tuple[FloatArray, NDArray[np.intp]]:
        """Keep the first ``max_detections`` of each radar in each cycle (block sorted)."""
        cap = self.config.max_detections
        n = block.shape[1]
        if n <= cap:
            return block, block_cycle
        m = self.n_sensors
        group = block_cycle * m + block[3].astype(np.intp)
        counts = np.bincount(group, minlength=n_cycles * m)
        if counts.max() <= cap:
            return block, block_cycle
        rank = np.arange(n) - (np.cumsum(counts) - counts)[group]
        keep = rank < cap
        return block[:, keep], block_cycle[keep]

    def _clutter_rows(
        self,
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
        cfg = self.config
        n_cycles = len(n_clutter)
        counts = np.asarray(n_clutter, dtype=np.intp)
        clutter_cycle = np.repeat(np.arange(n_cycles), counts)
        clutter = np.concatenate(parts, axis=1)
        if cfg.clutter_velocity_range is not None:
            low_c, high_c = cfg.clutter_velocity_range
            span, low = high_c - low_c, low_c
        else:
            low_all, high_all = self._clutter_intervals(
                v_d, labels, cycle, vsx, vsy, scanning, counts
            )
            span = (high_all - low_all)[clutter_cycle]
            low = low_all[clutter_cycle]
        clutter[2] *= span
        clutter *= self._clutter_scale  # the reference's constants, (5, 1)
        clutter[2] += low
        clutter += self._clutter_offset
        if scanning is not None:  # uniform over each cycle's scanning radars
            n_scanning = scanning.sum(axis=1)
            share = (n_scanning / self._m)[clutter_cycle]
            pick = (clutter[3] * share).astype(np.intp)
            radars = np.argsort(~scanning, axis=1, kind="stable")  # scanning ones first
            limit = n_scanning[clutter_cycle] - 1
            clutter[3] = radars[clutter_cycle, np.minimum(pick, limit)]
        np.floor(clutter[3], out=clutter[3])
        return clutter, clutter_cycle

    def _clutter_intervals(
        self,
        v_d: FloatArray,
        labels: NDArray[np.int8],
        cycle: NDArray[np.intp],
        vsx: FloatArray,
        vsy: FloatArray,
        scanning: NDArray[np.bool_] | None,
        n_clutter: NDArray[np.intp],
    ) -> tuple[FloatArray, FloatArray]:
        """``(C,)`` each cycle's clutter interval (m/s), as the model's ``_clutter_interval``."""
        n_cycles = n_clutter.shape[0]
        stationary = labels == _LABEL_STATIONARY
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
            grid, sx, sy = self._grid_theta, vsx[c], vsy[c]
            if scanning is not None:
                radars = np.flatnonzero(scanning[c])
                grid, sx, sy = grid[radars], sx[radars], sy[radars]
            v_grid = radial_velocity(grid, sx[:, None], sy[:, None])
            low[c], high[c] = float(v_grid.min()), float(v_grid.max())
        return _widened(low, high)

    def _visible_many(
        self,
        sensor: NDArray[np.intp],
        cycle: NDArray[np.intp],
        seen: ComplexArray,
        length: FloatArray,
        inputs: CycleInputs,
    ) -> NDArray[np.bool_]:
        """``RadarSensorModel._visible`` for pairs of many cycles, each against its own boxes.

        One flat list of (pair, box of the pair's cycle) entries, the same test per entry.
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
        start = ((self._mount_c - inputs.box_centre) * to_box).ravel()[flat]
        sensor_to_box = (np.conj(self._rot_c) * to_box).ravel()[flat]
        half_a, half_b = inputs.box_half[0][box], inputs.box_half[1][box]
        scale = 0.5 - (0.5 * _EPS_SHORTEN) / np.maximum(length, _EPS_SHORTEN)
        half_seg = (seen * scale)[pair_of] * sensor_to_box
        mid = start + half_seg
        extent_a = np.abs(half_seg.real)
        extent_b = np.abs(half_seg.imag)
        hit = np.abs(mid.real) < half_a + extent_a
        hit &= np.abs(mid.imag) < half_b + extent_b
        cross = start.real * half_seg.imag - start.imag * half_seg.real
        hit &= np.abs(cross) < half_a * extent_b + half_b * extent_a
        visible = np.ones(cycle.shape[0], dtype=bool)
        visible[pair_of[hit]] = False
        return visible
