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
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.model import radial_velocity, sensor_velocity
from radar_ego_env.radar.batch import StationaryBatch, draw_stationary_batch
from radar_ego_env.radar.config import RadarConfig
from radar_ego_env.radar.cycle import (
    LABEL_MOVING,
    LABEL_STATIONARY,
    CycleTruth,
    RadarCycle,
    SampledCycles,
    SimulatedCycle,
    readonly,
)
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.radar.kernels import compiled_module, resolve_kernel
from radar_ego_env.radar.multi_cycle import (
    CycleInputs,
    SensorGeometry,
    sample_flat,
    widened,
)

__all__ = ["RadarSensorModel", "boxes_from_corners"]

FloatArray = NDArray[np.float64]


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


class RadarSensorModel:
    """Samples radar cycles from reflectors given in the vehicle frame.

    Args:
        config: the radar settings (:class:`RadarConfig`, a dict for
            :meth:`RadarConfig.from_dict`, or ``None`` for the defaults).
        kernel: ``"auto"`` (default), ``"numba"`` or ``"numpy"``: which implementation of
            the sampling pass runs (:attr:`kernel`).

    Examples:
        >>> import numpy as np
        >>> from radar_ego_env.radar import RadarConfig, RadarSensorModel
        >>> model = RadarSensorModel(RadarConfig.from_dict({"clutter_per_scan": 0}))
        >>> rng = np.random.default_rng(0)
        >>> points = model.random_points_in_view(100, rng)
        >>> cycle, truth = model.sample_cycle(points, np.zeros_like(points), np.zeros(100, int),
        ...                                   ego_state=[0.1, 10.0, 0.0], rng=rng)
        >>> 0 < len(cycle) <= 100, len(truth.label) == len(cycle)
        (True, True)
    """

    def __init__(
        self, config: RadarConfig | dict[str, Any] | None = None, kernel: str = "auto"
    ) -> None:
        self.config = RadarConfig.from_dict(config)
        self.kernel = resolve_kernel(kernel)
        """``"numba"`` (the compiled sampling pass) or ``"numpy"`` (the reference): the
        ``kernel`` asked for, ``"auto"`` resolved as for the estimator (numba when it
        imports, unless ``RADAR_EGO_KERNEL=numpy``); both give bit-identical cycles."""
        compiled_module(self.kernel)  # compiled (first run on a machine) or loaded now
        self.geometry = SensorGeometry.of(self.config)
        """The radars' precomputed geometry (:class:`SensorGeometry`)."""
        self.mounts: FloatArray = readonly(self.config.mount_array)
        g = self.geometry
        self.reach: float = float(self.config.max_range + np.max(np.hypot(g.mx, g.my)))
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
        g = self.geometry
        theta = g.yaw[sensor] + rng.uniform(-cfg.fov, cfg.fov, n)
        rng_range = rng.uniform(low, cfg.max_range, n)
        return np.stack(
            [
                g.mx[sensor] + rng_range * np.cos(theta),
                g.my[sensor] + rng_range * np.sin(theta),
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
        time: float = 0.0,
        faults: FaultSettings | None = None,
    ) -> SimulatedCycle:
        """Sample one cycle of all radars (:meth:`sample_cycles` on one validated cycle).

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
            time: s, the cycle's time stamp.
            faults: drawn after the cycle's detections (``None``: none; see
                :meth:`sample_cycles`).

        Returns:
            The :class:`RadarCycle` (detections grouped by radar, in random order within
            a radar) and its :class:`CycleTruth` (``ego_state``, the detections' labels),
            a pair.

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
        n_boxes = 0
        centre = axis = np.zeros(0, complex)
        half = np.zeros((2, 0))
        if occluders is not None:
            boxes = np.asarray(occluders, dtype=float)
            if boxes.ndim != 3 or boxes.shape[1:] != (4, 2):
                raise ValueError(f"occluders must have shape (V, 4, 2), got {boxes.shape}")
            if not np.all(np.isfinite(boxes)):
                raise ValueError("occluders must be finite")
            n_boxes = boxes.shape[0]
            if n_boxes:
                c, u, h = boxes_from_corners(boxes)
                centre, axis = c[:, 0] + 1j * c[:, 1], u[:, 0] + 1j * u[:, 1]
                half = np.ascontiguousarray(h.T)
        owner = None
        if point_owner is not None:
            owner = np.asarray(point_owner)
            if owner.shape != (k,) or not (k == 0 or np.issubdtype(owner.dtype, np.integer)):
                raise ValueError(f"point_owner must be an int array of shape ({k},)")
            if k and (owner.min() < -1 or owner.max() >= n_boxes):
                raise ValueError("point_owner entries must be -1 or index into occluders")
            owner = owner.astype(np.intp)
        inputs = CycleInputs(
            points=xy[:, 0] + 1j * xy[:, 1],
            velocities=vel[:, 0] + 1j * vel[:, 1],
            labels=lab.astype(np.int8),
            point_cycle=np.zeros(k, np.intp),
            states=state.reshape(1, 3),
            box_centre=centre,
            box_axis=axis,
            box_half=half,
            box_cycle=np.zeros(n_boxes, np.intp),
            times=np.array([float(time)]),
            point_owner=owner,
        )
        if faults is not None:
            faults = FaultSettings.from_dict(faults).check_radars(self.n_sensors)
        return self.sample_cycles(inputs, rng, faults)[0]

    def sample_cycles(
        self,
        inputs: CycleInputs,
        rng: np.random.Generator,
        faults: FaultSettings | None = None,
        mounts: FloatArray | None = None,
    ) -> SampledCycles:
        """``C`` cycles in one vectorised pass (:func:`~radar_ego_env.radar.multi_cycle.
        sample_flat`), with their truths and, with ``faults``, the faults drawn per cycle.

        The draws of each cycle are made in a fixed order, cycle after cycle, so any split
        of a run's cycles into passes gives the same cycles. The arrays are read-only views
        into shared buffers.

        Args:
            inputs: the reflectors of the cycles, in each cycle's vehicle frame.
            rng: the radar's generator.
            faults: dropouts and clutter bursts drawn per cycle (``None``: none).
            mounts: ``(M, 3)`` the mounts the cycles report (what the estimator believes,
                e.g. without a mounting-yaw error); default the model's own.
        """
        flat = sample_flat(self.geometry, inputs, rng, faults, self.kernel)
        n = inputs.n_cycles
        bounds = [0, *itertools.accumulate(flat.counts.tolist())]
        times = [0.0] * n if inputs.times is None else np.asarray(inputs.times, float).tolist()
        reported = self.mounts if mounts is None else readonly(np.array(mounts, float))
        poses = np.full((n, 3), np.nan) if inputs.poses is None else np.array(inputs.poses)
        cycles = RadarCycle.from_flat(
            times, bounds, flat.sensor, flat.azimuth, flat.range, flat.radial_velocity, reported
        )
        truths = CycleTruth.from_flat(flat.states, readonly(poses), bounds, flat.label)
        return SampledCycles(tuple(cycles), tuple(truths), tuple(flat.sensors_down))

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
        g = self.geometry
        vsx, vsy = sensor_velocity(np.asarray(ego_state, dtype=float), g.mx, g.my)
        v_d = radial_velocity(g.grid_theta, vsx[:, None], vsy[:, None])
        low, high = widened(float(v_d.min()), float(v_d.max()))
        return float(low), float(high)
