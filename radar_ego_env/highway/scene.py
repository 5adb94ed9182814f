"""The radar scene of a highway-env simulation (part of the adapter :mod:`radar_ego_env.highway`).

* Stationary reflectors (guard-rail posts, signs, poles) along the road edges of any
  highway-env road network, generated at reset into arrays of our own (never into
  ``road.objects``), plus outline points of the scenario's static obstacles.
* Moving traffic: reflection points on each vehicle's outline, each with the Doppler of
  that point's true velocity (the target's yaw rate included).
* Occlusion by other vehicles and obstacles, through the sensor model.
* The ego's true motion state (:func:`~radar_ego_env.highway.vehicle.ego_motion_state`) and
  an optional injected side slip (:class:`SideSlip`, whose state lives here, never on
  highway-env's vehicle).

Frames: see :mod:`radar_ego_env.highway.vehicle`; everything handed to the sensor model is
in the ISO vehicle frame.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from highway_env.vehicle.objects import Obstacle
from numpy.typing import NDArray

from radar_ego_env.highway.batched_scans import (
    MOVING_SPEED,
    CycleRequest,
    StaticScene,
    capture_between,
    capture_now,
    cycle_inputs,
)
from radar_ego_env.highway.geometry import box_corners, road_edge_reflectors
from radar_ego_env.highway.geometry import outline_offsets as _outline_offsets
from radar_ego_env.highway.snapshot import SceneSnapshot
from radar_ego_env.highway.vehicle import (
    body_motion_hw,
    centre_pose_iso,
    ego_motion_state,
    rear_axle_distance,
    rear_axle_pose,
)
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH, RadarConfig
from radar_ego_env.radar.cycle import SampledCycles, SimulatedCycle
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.radar.sensor import RadarSensorModel
from radar_ego_env.radar.slip import SideSlipConfig, slip_lateral_speed

__all__ = [
    "MOVING_SPEED",
    "CycleRequest",
    "HighwayRadarScene",
    "SceneSnapshot",
    "SideSlip",
    "road_edge_reflectors",
]

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- side slip


class SideSlip:
    """Side slip that really moves the ego sideways (highway-env side of :mod:`radar.slip`).

    Built from ``RadarConfig.side_slip`` (``None`` = off). After every sub-step the scene
    calls :meth:`apply`: it displaces the ego by the lateral speed held here (``vy * dt``
    toward the ISO left, i.e. highway-env's ``(sin h, -cos h)``), then computes the slip for
    the current state, ``vy = -gain * yaw_rate * vx`` with the gain of the road or of a
    low-friction patch the rear axle is on. So the held slip is the one the next step
    applies, and the truth (:meth:`lateral_speed_of`) is the rear axle's forward
    derivative. The state is kept here, for the one vehicle it was reset with.

    Args:
        config: the ``side_slip`` dict (keys of :meth:`SideSlipConfig.default_config`),
            a :class:`SideSlipConfig`, or ``None`` (off).
    """

    def __init__(self, config: dict[str, Any] | SideSlipConfig | None) -> None:
        self.enabled = config is not None
        self.config = SideSlipConfig.from_dict(config)
        self.patches: FloatArray = self.config.patch_array()
        """``(P, 4)`` active patches: centre x, y (highway-env world, m), radius (m), gain (s)."""
        self._vehicle: Any = None
        self._vy = 0.0

    def reset(self, road: Any, vehicle: Any, rng: np.random.Generator) -> None:
        """Place the random patches on the lanes and initialise the ego's slip."""
        fixed = self.config.patch_array()
        n = self.config.random_patches if self.enabled else 0
        if n:
            lanes = road.network.lanes_list()
            lengths = np.array([float(lane.length) for lane in lanes])
            lane_ids = rng.choice(len(lanes), size=n, p=lengths / lengths.sum())
            s = rng.uniform(0.0, 1.0, n) * lengths[lane_ids]
            centres = np.array(
                [lanes[i].position(si, 0.0) for i, si in zip(lane_ids, s, strict=True)]
            ).reshape(-1, 2)
            extra = np.column_stack(
                [centres, np.full(n, self.config.patch_radius), np.full(n, self.config.patch_gain)]
            )
            self.patches = np.concatenate([fixed, extra])
        else:
            self.patches = fixed
        self._vehicle = vehicle
        self._vy = 0.0
        if vehicle is not None and self.enabled:
            self._vy = self.lateral_speed(vehicle)

    def lateral_speed_of(self, vehicle: Any) -> float:
        """The held slip lateral speed (m/s, ISO left) of ``vehicle`` (0 for any other)."""
        return self._vy if vehicle is self._vehicle else 0.0

    def gain_at(self, position_hw: FloatArray) -> float:
        """Slip gain (s) at a highway-env world position: the road's, or a patch's if larger."""
        gain = self.config.gain
        if self.patches.shape[0]:
            d = np.hypot(self.patches[:, 0] - position_hw[0], self.patches[:, 1] - position_hw[1])
            inside = d <= self.patches[:, 2]
            if inside.any():
                gain = max(gain, float(self.patches[inside, 3].max()))
        return gain

    def lateral_speed(self, vehicle: Any) -> float:
        """Slip lateral speed (m/s, ISO left positive) for the vehicle's current state."""
        vx_c, _, heading_rate = body_motion_hw(vehicle)
        pose = rear_axle_pose(vehicle)
        gain = self.gain_at(np.array([pose[0], -pose[1]]))
        return float(slip_lateral_speed(-heading_rate, vx_c, gain, self.config.max_lateral_speed))

    def apply(self, vehicle: Any, dt: float) -> None:
        """Move the ego sideways by its held slip over ``dt`` (s), then update the slip."""
        if not self.enabled or vehicle is None:
            return
        vy = self.lateral_speed_of(vehicle)
        if vy != 0.0:
            heading = float(vehicle.heading)
            vehicle.position = vehicle.position + vy * dt * np.array(
                [np.sin(heading), -np.cos(heading)]
            )
        self._vehicle = vehicle
        self._vy = self.lateral_speed(vehicle)


# --------------------------------------------------------------------------- the scene


class HighwayRadarScene:
    """Radar cycles of the ego vehicle of a highway-env simulation.

    Args:
        config: radar settings (:class:`RadarConfig`, a dict, or ``None``).

    Use: ``scene.reset(env.unwrapped, rng)`` after the env's reset, then at every
    sub-step after ``road.step(dt)``: ``scene.apply_side_slip(env.unwrapped, dt)`` and
    ``request = scene.capture(env.unwrapped, rng)`` (or, for cycles between sub-steps,
    :meth:`snapshot` at each sub-step's end and :meth:`capture_between`); then
    ``scene.sample(requests, rng)`` simulates all captured cycles in one pass (the one way
    a cycle is made). ``scene.scan(env, rng)`` is both for one cycle now. ``rng`` is the
    radar's own generator, so highway-env's traffic under a seed is untouched.

    Attributes:
        model: the :class:`RadarSensorModel`.
        side_slip: the :class:`SideSlip` (disabled unless ``config.side_slip``).
        static: the :class:`~radar_ego_env.highway.batched_scans.StaticScene` of the road
            the scene was reset with (reflectors, obstacles).
        reflectors: ``(K, 2)`` world positions (highway-env frame, y down) of all
            stationary reflectors (road-edge posts and obstacle outlines), for rendering
            (built on first use after a reset).
        obstacle_boxes: ``(S, 4, 2)`` world corners of the static obstacles.
    """

    def __init__(self, config: RadarConfig | dict[str, Any] | None = None) -> None:
        self.config = RadarConfig.from_dict(config)
        self.model = RadarSensorModel(self.config)
        self.side_slip = SideSlip(self.config.side_slip)
        self._reflectors_hw: FloatArray | None = np.zeros((0, 2))
        self.obstacle_boxes: FloatArray = np.zeros((0, 4, 2))
        n_outline = self.config.points_per_vehicle
        template = _outline_offsets(
            np.array([VEHICLE_LENGTH]), np.array([VEHICLE_WIDTH]), n_outline
        )[0]
        self._outline = template[:, 0] - 1j * template[:, 1]
        # Farthest a point can be from the rear axle and still be seen (plus half a car).
        self.reach = self.model.reach + 0.5 * float(np.hypot(VEHICLE_LENGTH, VEHICLE_WIDTH))
        """m: farthest a vehicle's centre can be from the ego's rear axle and be seen."""
        self.static = self._static(np.zeros((0, 2)), None)
        self._unsorted: tuple[FloatArray, Any] = (np.zeros((0, 2)), np.zeros(0, int))
        self._road: Any = None

    def _static(self, points: FloatArray, obstacles: tuple[Any, ...] | None) -> StaticScene:
        """The static scene of reflector ``points`` (hw world) and obstacle arrays."""
        order = np.argsort(points[:, 0], kind="stable")
        xs = points[:, 0][order]
        self._unsorted = (points, order)
        if obstacles is None:
            centre, axis = np.zeros(0, complex), np.zeros(0, complex)
            half, radius = np.zeros((2, 0)), np.zeros(0)
        else:
            centre, axis, half, radius = obstacles
        return StaticScene(
            reflector_x=xs,
            reflectors=xs - 1j * points[:, 1][order],  # ISO world
            obstacle_centre=centre,
            obstacle_axis=axis,
            obstacle_half=half,
            obstacle_radius=radius,
            outline=self._outline,
            n_outline=self.config.points_per_vehicle,
            reach=self.reach,
            n_sensors=self.model.n_sensors,
        )

    # ------------------------------------------------------------------ reset
    def reset(self, env: Any, rng: np.random.Generator) -> None:
        """Build the stationary scene of the env's current road (call after ``env.reset``).

        Args:
            env: the highway-env env (wrappers are unwrapped).
            rng: the radar's generator (reflector jitter, random slip patches).
        """
        env = getattr(env, "unwrapped", env)
        road = env.road
        cfg = self.config
        edges = road_edge_reflectors(
            road, cfg.reflector_spacing, cfg.reflector_offset, cfg.reflector_jitter, rng
        )
        obstacles = [o for o in road.objects if isinstance(o, Obstacle)]
        arrays = None
        if obstacles:
            centres = np.array([o.position for o in obstacles], dtype=float).reshape(-1, 2)
            headings = np.array([o.heading for o in obstacles], dtype=float)
            lengths = np.array([o.LENGTH for o in obstacles], dtype=float)
            widths = np.array([o.WIDTH for o in obstacles], dtype=float)
            boxes = box_corners(centres, headings, lengths, widths)
            pts = []
            step = max(min(cfg.reflector_spacing / 2.0, 1.5), 0.25)
            for i in range(len(obstacles)):
                count = max(4, int(np.ceil(2.0 * (lengths[i] + widths[i]) / step)))
                off = _outline_offsets(lengths[i : i + 1], widths[i : i + 1], count)[0]
                c, s = np.cos(headings[i]), np.sin(headings[i])
                pts.append(centres[i] + off @ np.array([[c, s], [-s, c]]))
            obstacle_points = np.concatenate(pts)
            arrays = (
                centres[:, 0] - 1j * centres[:, 1],  # ISO world
                np.exp(-1j * headings),
                np.stack([0.5 * lengths, 0.5 * widths]),
                0.5 * np.hypot(lengths, widths),
            )
        else:
            boxes = np.zeros((0, 4, 2))
            obstacle_points = np.zeros((0, 2))
        self.static = self._static(np.concatenate([edges, obstacle_points]), arrays)
        self._reflectors_hw = None
        self.obstacle_boxes = boxes
        self._road = road
        self.side_slip.reset(road, env.vehicle, rng)

    @property
    def reflectors(self) -> FloatArray:
        """``(K, 2)`` world positions (highway-env frame, y down) of the stationary
        reflectors (road-edge posts and obstacle outlines), sorted by x; for rendering."""
        if self._reflectors_hw is None:
            points, order = self._unsorted
            self._reflectors_hw = points[order]
        return self._reflectors_hw

    def needs_reset(self, env: Any) -> bool:
        """Whether ``env``'s road is not the one the scene was built for (sample the
        pending requests of the old road before :meth:`reset`)."""
        return getattr(env, "unwrapped", env).road is not self._road

    # ------------------------------------------------------------------ per sub-step
    def apply_side_slip(self, env: Any, dt: float) -> None:
        """Displace the ego by the injected side slip over ``dt`` (s); no-op when it is off."""
        if self.side_slip.enabled:
            self.side_slip.apply(getattr(env, "unwrapped", env).vehicle, dt)

    def capture(
        self,
        env: Any,
        rng: np.random.Generator,
        time: float = 0.0,
        sensors: NDArray[np.intp] | None = None,
    ) -> CycleRequest:
        """The request for one cycle of ``sensors`` (``None``: all) at the current
        simulation state, at ``time`` s.

        Traffic is ``env.road.vehicles`` minus the ego. ``rng`` is used only if the road
        changed (the scene is reset first).
        """
        env = getattr(env, "unwrapped", env)
        if env.road is not self._road:
            self.reset(env, rng)
        slip = self.side_slip.lateral_speed_of(env.vehicle)
        return capture_now(env, time, slip, self.reach, sensors)

    def snapshot(self, env: Any) -> SceneSnapshot:
        """The moving part of the scene now (ego and traffic), for :meth:`capture_between`."""
        env = getattr(env, "unwrapped", env)
        ego = env.vehicle
        others = [v for v in env.road.vehicles if v is not ego]
        rows = []
        cos, sin = math.cos, math.sin
        for v in others:
            vb, wb, rate = body_motion_hw(v)
            h = float(v.heading)
            ch, sh = cos(h), sin(h)
            x, y = v.position.tolist()  # plain floats: float(position[i]) exactly
            rows.append(
                (
                    x,
                    y,
                    h,
                    ch * vb - sh * wb,
                    sh * vb + ch * wb,
                    0.5 * float(v.LENGTH),
                    0.5 * float(v.WIDTH),
                    rate,
                )
            )
        return SceneSnapshot(
            rear_to_centre=rear_axle_distance(ego),
            state=ego_motion_state(ego, self.side_slip.lateral_speed_of(ego)),
            centre_pose_iso=centre_pose_iso(ego),
            ids=(id(ego), *map(id, others)),
            traffic=np.array(rows, dtype=float).reshape(-1, 8),
        )

    def holds(self, env: Any, snapshot: SceneSnapshot | None) -> bool:
        """Whether ``snapshot`` was taken of the very vehicles of ``env`` now (object
        identities, which a pickled or deep-copied env does not keep). Between two steps
        nothing moves them, so a snapshot at the last sub-step's end still holds."""
        if snapshot is None:
            return False
        env = getattr(env, "unwrapped", env)
        ego = env.vehicle
        ids = snapshot.ids
        vehicles = env.road.vehicles
        if len(ids) != len(vehicles) or not ids or ids[0] != id(ego):
            return False
        return ids[1:] == tuple(id(v) for v in vehicles if v is not ego)

    def capture_between(
        self,
        before: SceneSnapshot,
        after: SceneSnapshot,
        start: float,
        duration: float,
        due: list[tuple[float, NDArray[np.intp]]],
    ) -> list[CycleRequest]:
        """Requests of the cycles ``due`` (time s, radars) within the sub-step from
        ``start`` (s) of ``duration`` (s) between the snapshots ``before`` and ``after``
        (:func:`~radar_ego_env.highway.batched_scans.capture_between`: poses along each
        vehicle's straight segment, the segment's motion)."""
        return capture_between(before, after, start, duration, due, self.reach)

    def sample(
        self,
        requests: list[CycleRequest],
        rng: np.random.Generator,
        faults: FaultSettings | None = None,
        mounts: FloatArray | None = None,
    ) -> SampledCycles:
        """The cycles of ``requests`` in one vectorised pass, in order, with their truths
        (:meth:`RadarSensorModel.sample_cycles`; ``faults`` drawn per cycle, ``mounts``
        the ones the cycles report)."""
        return self.model.sample_cycles(cycle_inputs(self.static, requests), rng, faults, mounts)

    def scan(self, env: Any, rng: np.random.Generator, time: float = 0.0) -> SimulatedCycle:
        """One cycle of all radars now: :meth:`capture` and :meth:`sample` in one call.

        Points on a vehicle's outline are labelled moving (1) if their over-ground speed
        exceeds 1 mm/s, else stationary (0), so a parked car counts as stationary.
        """
        return self.sample([self.capture(env, rng, time)], rng)[0]
