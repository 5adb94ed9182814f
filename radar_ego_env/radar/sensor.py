"""The radar sensor model: one cycle of detections from reflectors around the vehicle.

Pure NumPy, independent of gymnasium and highway-env. Everything is in the ISO 8855
vehicle frame (origin at the middle of the rear axle, x forward, y left). A cycle applies,
per radar, in this order: field of view and range, occlusion by boxes (vehicles,
obstacles), detection probability, noise (azimuth, range, radial velocity), clutter, and
the per-radar cap. The Doppler comes from :mod:`radar_ego_env.estimation.model`, the one
place the measurement equation lives.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.model import radial_velocity, sensor_velocity
from radar_ego_env.radar.batch import StationaryBatch, draw_stationary_batch
from radar_ego_env.radar.config import RadarConfig
from radar_ego_env.radar.multi_cycle import CycleInputs, MultiCycleSampling

__all__ = [
    "LABEL_CLUTTER",
    "LABEL_MOVING",
    "LABEL_STATIONARY",
    "RadarCycle",
    "RadarSensorModel",
]

LABEL_STATIONARY = 0
"""Label of a detection of a stationary reflector."""
LABEL_MOVING = 1
"""Label of a detection of a moving object (another vehicle)."""
LABEL_CLUTTER = 2
"""Label of a false detection (clutter)."""

FloatArray = NDArray[np.float64]
_EPS_SHORTEN = 1e-2  # m: lines of sight stop this short of the point (self-occlusion test)


def _readonly(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@dataclass(frozen=True, repr=False)
class RadarCycle:
    """One radar cycle of all radars: ``N`` detections and the truth beside them.

    Attributes:
        sensor: ``(N,)`` int, index of the radar (row of ``mounts``) of each detection.
        azimuth: ``(N,)`` rad, azimuth in the radar's own frame (counter-clockwise from
            its boresight).
        range: ``(N,)`` m, distance from the radar.
        radial_velocity: ``(N,)`` m/s, range rate (positive when the target recedes).
        label: ``(N,)`` int8 truth label: 0 stationary reflector, 1 moving object,
            2 clutter.
        mounts: ``(M, 3)`` mount poses ``(x [m], y [m], yaw [rad])`` in the vehicle frame.
        ego_state: ``(3,)`` true ego motion ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` at
            the rear axle in the vehicle frame.
    """

    sensor: NDArray[np.int64]
    azimuth: FloatArray
    range: FloatArray
    radial_velocity: FloatArray
    label: NDArray[np.int8]
    mounts: FloatArray
    ego_state: FloatArray

    def __len__(self) -> int:
        return int(self.sensor.shape[0])

    def __repr__(self) -> str:
        counts = np.bincount(self.label, minlength=3) if len(self) else np.zeros(3, int)
        w, vx, vy = (float(v) for v in self.ego_state)
        return (
            f"RadarCycle(n={len(self)}, sensors={self.mounts.shape[0]}, "
            f"stationary={counts[0]}, moving={counts[1]}, clutter={counts[2]}, "
            f"ego_state=(yaw_rate={w:.4g} rad/s, vx={vx:.4g} m/s, vy={vy:.4g} m/s))"
        )

    @classmethod
    def empty(cls, mounts: ArrayLike, ego_state: ArrayLike) -> RadarCycle:
        """A cycle without detections."""
        return cls(
            sensor=_readonly(np.zeros(0, np.int64)),
            azimuth=_readonly(np.zeros(0)),
            range=_readonly(np.zeros(0)),
            radial_velocity=_readonly(np.zeros(0)),
            label=_readonly(np.zeros(0, np.int8)),
            mounts=_readonly(np.array(mounts, float).reshape(-1, 3)),
            ego_state=_readonly(np.array(ego_state, float).reshape(3)),
        )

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
        """The arrays as a dict, the layout of ``info["radar"]`` (read-only arrays)."""
        return {
            "sensor": self.sensor,
            "azimuth": self.azimuth,
            "range": self.range,
            "radial_velocity": self.radial_velocity,
            "label": self.label,
            "mounts": self.mounts,
            "ego_state": self.ego_state,
        }


def boxes_from_corners(boxes: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Centre ``(V, 2)``, unit first axis ``(V, 2)`` and half extents ``(V, 2)`` of rectangles.

    Args:
        boxes: ``(V, 4, 2)`` corners in order around the rectangle (any rotation); the
            first axis runs from corner 0 to corner 1, the second from corner 0 to corner 3.
    """
    corner0 = boxes[:, 0, :]
    edge_a = boxes[:, 1, :] - corner0
    edge_b = boxes[:, 3, :] - corner0
    len_a = np.hypot(edge_a[:, 0], edge_a[:, 1])
    len_b = np.hypot(edge_b[:, 0], edge_b[:, 1])
    if np.any(len_a <= 0.0) or np.any(len_b <= 0.0):
        raise ValueError("occluder boxes must have positive side lengths")
    centre = corner0 + 0.5 * (edge_a + edge_b)
    return centre, edge_a / len_a[:, None], np.stack([0.5 * len_a, 0.5 * len_b], axis=1)


class RadarSensorModel(MultiCycleSampling):
    """Samples radar cycles from reflectors given in the vehicle frame.

    Args:
        config: the radar settings (:class:`RadarConfig`, a dict for
            :meth:`RadarConfig.from_dict`, or ``None`` for the defaults).

    Example:
        >>> import numpy as np
        >>> from radar_ego_env.radar import RadarConfig, RadarSensorModel
        >>> model = RadarSensorModel(RadarConfig.from_dict({"clutter_per_scan": 0}))
        >>> rng = np.random.default_rng(0)
        >>> points = model.random_points_in_view(100, rng)
        >>> cycle = model.sample_cycle(points, np.zeros_like(points), np.zeros(100, int),
        ...                            ego_state=[0.1, 10.0, 0.0], rng=rng)
        >>> 0 < len(cycle) <= 100
        True
    """

    def __init__(self, config: RadarConfig | dict[str, Any] | None = None) -> None:
        self.config = RadarConfig.from_dict(config)
        mounts = self.config.mount_array
        self.mounts: FloatArray = _readonly(mounts)
        self._mx = mounts[:, 0].copy()
        self._my = mounts[:, 1].copy()
        self._yaw = mounts[:, 2].copy()
        self._cos_fov = float(np.cos(self.config.fov))
        self._mount_c = (self._mx + 1j * self._my)[:, None]  # (M, 1) positions as x + iy
        self._rot_c = np.exp(-1j * self._yaw)[:, None]  # vehicle -> sensor frame rotation
        cfg = self.config
        self._any_noise = cfg.sigma_azimuth > 0 or cfg.sigma_range > 0 or cfg.sigma_velocity > 0
        self._grid_theta = self._yaw[:, None] + np.linspace(-cfg.fov, cfg.fov, 9)[None, :]
        self._m = float(len(mounts))
        self._sigma_column = np.array(
            [[cfg.sigma_azimuth], [cfg.sigma_range], [cfg.sigma_velocity]]
        )
        # clutter rows (azimuth, range, -, radar, label) from uniform draws: u * scale + offset
        self._clutter_scale = np.array(
            [[2.0 * cfg.fov], [cfg.max_range - cfg.min_range], [1.0], [self._m], [0.0]]
        )
        self._clutter_offset = np.array(
            [[-cfg.fov], [cfg.min_range], [0.0], [0.0], [LABEL_CLUTTER]], dtype=float
        )
        self.reach: float = float(self.config.max_range + np.max(np.hypot(self._mx, self._my)))
        """Distance (m) from the origin beyond which no point can be detected."""

    @property
    def n_sensors(self) -> int:
        """Number of radars ``M``."""
        return int(self.mounts.shape[0])

    def random_points_in_view(
        self, n: int, rng: np.random.Generator, min_range: float | None = None
    ) -> FloatArray:
        """``n`` points (vehicle frame, m) uniformly over the radars' fields of view.

        Each point picks a radar uniformly, an azimuth uniformly in its field of view and
        a range uniformly in ``[min_range, max_range]`` (the paper's "random over all
        fields of view"). With ``detection_probability=1`` and no occluders every point is
        detected (by its radar at least).

        Args:
            n: number of points.
            rng: the random generator.
            min_range: smallest range (m); default ``max(config.min_range, 1)``.
        """
        if n < 0:
            raise ValueError(f"n must be >= 0, got {n}")
        cfg = self.config
        low = max(cfg.min_range, 1.0) if min_range is None else float(min_range)
        if not 0.0 <= low <= cfg.max_range:
            raise ValueError(f"min_range must be in [0, max_range], got {low}")
        sensor = rng.integers(0, self.n_sensors, n)
        theta = self._yaw[sensor] + rng.uniform(-cfg.fov, cfg.fov, n)
        rng_range = rng.uniform(low, cfg.max_range, n)
        return np.stack(
            [
                self._mx[sensor] + rng_range * np.cos(theta),
                self._my[sensor] + rng_range * np.sin(theta),
            ],
            axis=1,
        )

    def draw_stationary_batch(
        self, n_cycles: int, n_targets: int, rng: np.random.Generator
    ) -> StationaryBatch:
        """``n_cycles`` cycles of ``n_targets`` stationary reflectors in free space, batched.

        For Monte-Carlo studies (every reflector detected, no clutter, no occlusion); see
        :func:`radar_ego_env.radar.batch.draw_stationary_batch`. The result gives the
        noisy detections at any ego motion (:meth:`StationaryBatch.detections`).
        """
        return draw_stationary_batch(self, n_cycles, n_targets, rng)

    def sample_cycle(
        self,
        points_xy: ArrayLike,
        points_velocity: ArrayLike,
        labels: ArrayLike,
        ego_state: ArrayLike,
        rng: np.random.Generator,
        occluders: ArrayLike | None = None,
        point_owner: ArrayLike | None = None,
    ) -> RadarCycle:
        """Sample one cycle of all radars.

        Args:
            points_xy: ``(K, 2)`` reflector positions (m) in the vehicle frame.
            points_velocity: ``(K, 2)`` the reflectors' over-ground velocities (m/s),
                expressed in the vehicle frame (zero for stationary ones).
            labels: ``(K,)`` truth labels, 0 stationary or 1 moving.
            ego_state: ``(3,)`` true ego motion ``(yaw_rate, vx, vy)`` at the rear axle.
            rng: generator for detection, noise, clutter and the cap.
            occluders: optional ``(V, 4, 2)`` rectangles (corners in order, vehicle frame)
                that hide what lies behind them (ignored if ``config.occlusion`` is off).
                A point on a box's outline is hidden by that box only when it is on the
                far side (lines of sight stop 1 cm short of the point).
            point_owner: optional ``(K,)`` index into ``occluders`` of the box on whose
                outline each point lies, or -1. A point inside its owner box is never
                hidden by that box (useful for points that stand for a whole object).

        Returns:
            The :class:`RadarCycle`, detections grouped by radar, in random order within
            a radar.

        Raises:
            ValueError: inconsistent shapes or non-finite input.
        """
        xy = np.asarray(points_xy, dtype=float)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"points_xy must have shape (K, 2), got {xy.shape}")
        k = xy.shape[0]
        vel = np.asarray(points_velocity, dtype=float)
        if vel.shape != (k, 2):
            raise ValueError(f"points_velocity must have shape ({k}, 2), got {vel.shape}")
        lab = np.asarray(labels)
        if lab.shape != (k,):
            raise ValueError(f"labels must have shape ({k},), got {lab.shape}")
        if k and not np.all((lab == LABEL_STATIONARY) | (lab == LABEL_MOVING)):
            raise ValueError("labels must be 0 (stationary) or 1 (moving)")
        state = np.asarray(ego_state, dtype=float)
        if state.shape != (3,):
            raise ValueError(f"ego_state must be (yaw_rate, vx, vy), got shape {state.shape}")
        finite = np.all(np.isfinite(xy)) and np.all(np.isfinite(vel))
        if not (finite and np.all(np.isfinite(state))):
            raise ValueError("points_xy, points_velocity and ego_state must be finite")
        if not isinstance(rng, np.random.Generator):
            raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        box_params = None
        n_boxes = 0
        if occluders is not None:
            boxes = np.asarray(occluders, dtype=float)
            if boxes.ndim != 3 or boxes.shape[1:] != (4, 2):
                raise ValueError(f"occluders must have shape (V, 4, 2), got {boxes.shape}")
            if not np.all(np.isfinite(boxes)):
                raise ValueError("occluders must be finite")
            n_boxes = boxes.shape[0]
            if n_boxes:
                centre, axis, half = boxes_from_corners(boxes)
                box_params = (
                    centre[:, 0] + 1j * centre[:, 1],
                    axis[:, 0] + 1j * axis[:, 1],
                    np.ascontiguousarray(half.T),
                )
        owner = None
        if point_owner is not None:
            owner = np.asarray(point_owner)
            if owner.shape != (k,) or not (k == 0 or np.issubdtype(owner.dtype, np.integer)):
                raise ValueError(f"point_owner must be an int array of shape ({k},)")
            if k and (owner.min() < -1 or owner.max() >= n_boxes):
                raise ValueError("point_owner entries must be -1 or index into occluders")
            owner = owner.astype(np.int64)
        return self._sample(
            xy[:, 0] + 1j * xy[:, 1],
            vel[:, 0] + 1j * vel[:, 1],
            lab.astype(np.int8),
            state,
            rng,
            box_params,
            owner,
        )

    def sample_complex(
        self,
        points: NDArray[np.complex128],
        velocities: NDArray[np.complex128],
        labels: NDArray[np.int8],
        ego_state: FloatArray,
        rng: np.random.Generator,
        occluders: tuple[NDArray[np.complex128], NDArray[np.complex128], FloatArray] | None = None,
        point_owner: NDArray[np.int64] | None = None,
        sensors: NDArray[np.intp] | None = None,
    ) -> RadarCycle:
        """:meth:`sample_cycle` on trusted arrays, without validation (for hot loops).

        Planar vectors are complex numbers ``x + iy`` in the vehicle frame: ``points`` the
        ``(K,)`` positions (m), ``velocities`` their over-ground velocities (m/s),
        ``labels`` ``(K,)`` int8; ``occluders`` is ``(centre (V,), unit first axis (V,),
        half extents (2, V))``; ``point_owner`` ``(K,)`` the occluder each point lies on
        (-1 none). ``sensors``: sorted indices of the radars that scan in this cycle
        (``None`` = all); clutter then scales to their share of ``clutter_per_scan``.
        The caller guarantees shapes and dtypes (the adapter's scene does).
        """
        return self._sample(
            points, velocities, labels, ego_state, rng, occluders, point_owner, sensors
        )

    def sample_cycles(self, inputs: CycleInputs, rng: np.random.Generator) -> list[RadarCycle]:
        """``C`` cycles in one vectorised pass (:mod:`radar_ego_env.radar.multi_cycle`).

        Exactly the cycles that ``C`` calls of :meth:`sample_complex` (the reference) give
        with the same generator, in order: same draws, same values. The arrays of the
        cycles are read-only views into shared buffers.
        """
        flat = self._sample_flat(inputs, rng)
        bounds = np.concatenate([[0], np.cumsum(flat.counts)]).tolist()
        new, cls, mounts = object.__new__, RadarCycle, self.mounts
        sensor, azimuth, ranges = flat.sensor, flat.azimuth, flat.range
        radial, label, states = flat.radial_velocity, flat.label, flat.states
        cycles = []
        for c, (a, b) in enumerate(itertools.pairwise(bounds)):
            # RadarCycle(...) without the frozen dataclass's per-field __setattr__ (the
            # arrays are read-only views; hundreds of cycles a step with async radars)
            cycle = new(cls)
            cycle.__dict__.update(
                sensor=sensor[a:b],
                azimuth=azimuth[a:b],
                range=ranges[a:b],
                radial_velocity=radial[a:b],
                label=label[a:b],
                mounts=mounts,
                ego_state=states[c],
            )
            cycles.append(cycle)
        return cycles

    def _sample(
        self,
        z: NDArray[np.complex128],
        vel: NDArray[np.complex128],
        labels: NDArray[np.int8],
        state: FloatArray,
        rng: np.random.Generator,
        box_params: tuple[NDArray[np.complex128], NDArray[np.complex128], FloatArray] | None,
        owner: NDArray[np.int64] | None,
        sensors: NDArray[np.intp] | None = None,
    ) -> RadarCycle:
        """:meth:`sample_cycle` on validated arrays (the hot path of the highway scene).

        Planar vectors are complex numbers ``x + iy`` (vehicle frame): ``z`` the ``(K,)``
        point positions (m), ``vel`` their over-ground velocities (m/s). ``box_params`` is
        ``(centre (V,), unit first axis (V,), half extents (2, V))`` of the occluders.
        """
        cfg = self.config
        k = z.shape[0]
        # Every point in every radar's own frame: (M, K) flattened radar-major.
        if sensors is None:
            local = ((z - self._mount_c) * self._rot_c).ravel()
        else:  # a subset of the radars scans (asynchronous radars)
            local = ((z - self._mount_c[sensors]) * self._rot_c[sensors]).ravel()
        dist = np.abs(local)
        # |azimuth| <= fov  <=>  forward component >= dist cos(fov)  (fov <= pi).
        in_view = (local.real >= dist * self._cos_fov) & (dist <= cfg.max_range)
        if cfg.min_range > 0.0:
            in_view &= dist >= cfg.min_range
        pair = np.flatnonzero(in_view)
        if cfg.detection_probability < 1.0 and pair.size:
            pair = pair[rng.random(pair.size) < cfg.detection_probability]
        sensor, point = np.divmod(pair, k)
        if sensors is not None:
            sensor = sensors[sensor]
        seen = local[pair]  # sensor-frame positions of the candidate detections
        ranges = dist[pair]
        if cfg.occlusion and box_params is not None and pair.size:
            visible = self._visible(sensor, point, seen, ranges, z, box_params, owner)
            sensor, point = sensor[visible], point[visible]
            seen, ranges = seen[visible], ranges[visible]
        theta_s = np.angle(seen)  # sensor frame, (-pi, pi]
        theta = theta_s + self._yaw[sensor]  # vehicle frame
        # Doppler through the shared measurement model.
        vsx, vsy = sensor_velocity(state, self._mx, self._my)
        target = vel[point]
        v_d = radial_velocity(theta, vsx[sensor], vsy[sensor], target.real, target.imag)
        n = sensor.size
        point_labels = labels[point]
        if cfg.clutter_per_scan > 0.0 and cfg.clutter_velocity_range is None:
            low, high = self._clutter_interval(v_d, point_labels, vsx, vsy, sensors)
        # Rows: sensor azimuth, range, radial velocity, radar index, label.
        block = np.array([theta_s, ranges, v_d, sensor, point_labels], dtype=float)
        if n and self._any_noise:
            block[:3] += self._sigma_column * rng.standard_normal((3, n))
            np.abs(block[1], out=block[1])
        if cfg.clutter_per_scan > 0.0:
            share = 1.0 if sensors is None else sensors.size / self._m
            n_clutter = int(rng.poisson(cfg.clutter_per_scan * share))
            if n_clutter:
                if cfg.clutter_velocity_range is not None:
                    low, high = cfg.clutter_velocity_range
                clutter = rng.random((5, n_clutter))
                clutter *= np.array(
                    [
                        [2.0 * cfg.fov],
                        [cfg.max_range - cfg.min_range],
                        [high - low],
                        [self._m],
                        [0.0],
                    ]
                )
                clutter += np.array([[-cfg.fov], [cfg.min_range], [low], [0.0], [LABEL_CLUTTER]])
                if sensors is not None:  # uniform over the scanning radars
                    pick = (clutter[3] * (sensors.size / self._m)).astype(np.intp)
                    clutter[3] = sensors[np.minimum(pick, sensors.size - 1)]
                np.floor(clutter[3], out=clutter[3])
                block = np.concatenate([block, clutter], axis=1)
        # Group by radar in random order within a radar, and cap each radar's list.
        n = block.shape[1]
        if n:
            block = block[:, np.argsort(block[3] + rng.random(n))]
            if n > cfg.max_detections:
                sensor_sorted = block[3].astype(np.intp)
                counts = np.bincount(sensor_sorted, minlength=self.n_sensors)
                if counts.max() > cfg.max_detections:
                    rank = np.arange(n) - (np.cumsum(counts) - counts)[sensor_sorted]
                    block = block[:, rank < cfg.max_detections]
        return RadarCycle(
            sensor=_readonly(block[3].astype(np.int64)),
            azimuth=_readonly(block[0]),
            range=_readonly(block[1]),
            radial_velocity=_readonly(block[2]),
            label=_readonly(block[4].astype(np.int8)),
            mounts=self.mounts,
            ego_state=_readonly(state.copy()),
        )

    def _visible(
        self,
        sensor: NDArray[np.intp],
        point: NDArray[np.intp],
        seen: NDArray[np.complex128],
        length: FloatArray,
        z: NDArray[np.complex128],
        box_params: tuple[NDArray[np.complex128], NDArray[np.complex128], FloatArray],
        owner: NDArray[np.int64] | None,
    ) -> NDArray[np.bool_]:
        """Whether the line of sight of each (radar, point) pair misses every box.

        Separating-axis test of each segment against each rectangle, in the box's frame:
        they overlap unless one of the box's two axes or the segment's normal separates
        them (strictly, so a segment that only grazes a box is not blocked). Lines of sight
        stop 1 cm short of the point, so a point on a box's near face is not hidden by it.

        Args:
            sensor: radar index of each pair.
            point: point index of each pair.
            seen: the points in their radar's frame (complex, m).
            length: their ranges (m).
            z: all points in the vehicle frame (complex, m), for the owner test.
            box_params: centres, unit first axes (complex, vehicle frame), half extents.
            owner: optional owner box of each point.
        """
        centre, axis, half = box_params
        to_box = np.conj(axis)
        half_a, half_b = half[0], half[1]
        # Radar position in each box's frame (M, V); sensor frame -> box frame rotation.
        start = ((self._mount_c - centre) * to_box)[sensor]
        sensor_to_box = (np.conj(self._rot_c) * to_box)[sensor]
        # Half of the shortened line of sight, in each box's frame (N, V).
        scale = 0.5 - (0.5 * _EPS_SHORTEN) / np.maximum(length, _EPS_SHORTEN)
        half_seg = (seen * scale)[:, None] * sensor_to_box
        mid = start + half_seg
        extent_a = np.abs(half_seg.real)
        extent_b = np.abs(half_seg.imag)
        hit = np.abs(mid.real) < half_a + extent_a
        hit &= np.abs(mid.imag) < half_b + extent_b
        cross = start.real * half_seg.imag - start.imag * half_seg.real
        hit &= np.abs(cross) < half_a * extent_b + half_b * extent_a
        if owner is not None:
            own = owner[point]
            has_owner = np.nonzero(own >= 0)[0]
            if has_owner.size:
                ob = own[has_owner]
                rel = (z[point[has_owner]] - centre[ob]) * to_box[ob]
                inside = (np.abs(rel.real) < half_a[ob] - _EPS_SHORTEN) & (
                    np.abs(rel.imag) < half_b[ob] - _EPS_SHORTEN
                )
                hit[has_owner[inside], ob[inside]] = False
        return ~hit.any(axis=1)

    def clutter_velocity_range(self, ego_state: ArrayLike) -> tuple[float, float]:
        """Interval (m/s) of stationary radial velocities over all fields of view.

        The configured ``clutter_velocity_range`` if set; otherwise the span of the radial
        velocities that stationary targets can have in any radar's field of view at this
        ego motion, widened symmetrically to at least 1 m/s. A cycle draws its clutter in
        the span of its own stationary detections (the paper's choice) and falls back to
        this interval when it has fewer than two of them.
        """
        if self.config.clutter_velocity_range is not None:
            return self.config.clutter_velocity_range
        vsx, vsy = sensor_velocity(np.asarray(ego_state, dtype=float), self._mx, self._my)
        v_d = radial_velocity(self._grid_theta, vsx[:, None], vsy[:, None])
        return _widened(float(v_d.min()), float(v_d.max()))

    def _clutter_interval(
        self,
        v_d: FloatArray,
        labels: NDArray[np.int8],
        vsx: FloatArray,
        vsy: FloatArray,
        sensors: NDArray[np.intp] | None = None,
    ) -> tuple[float, float]:
        """Clutter radial-velocity interval of one cycle (noise-free ``v_d`` of its points)."""
        stationary = v_d[labels == LABEL_STATIONARY]
        if stationary.size < 2:
            grid = self._grid_theta
            if sensors is not None:
                grid, vsx, vsy = grid[sensors], vsx[sensors], vsy[sensors]
            v_grid = radial_velocity(grid, vsx[:, None], vsy[:, None])
            return _widened(float(v_grid.min()), float(v_grid.max()))
        return _widened(float(stationary.min()), float(stationary.max()))


def _widened(low: float, high: float, min_width: float = 1.0) -> tuple[float, float]:
    """``(low, high)`` widened symmetrically to at least ``min_width``."""
    widen = max(0.0, 0.5 * (min_width - (high - low)))
    return low - widen, high + widen
