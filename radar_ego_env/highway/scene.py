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

from radar_ego_env.highway.batched_scans import MOVING_SPEED, BatchedScans, CycleRequest
from radar_ego_env.highway.geometry import box_corners, road_edge_reflectors
from radar_ego_env.highway.geometry import outline_offsets as _outline_offsets
from radar_ego_env.highway.snapshot import SceneSnapshot, traffic_rows_from_world, wrap_angle
from radar_ego_env.highway.vehicle import (
    body_motion_hw,
    centre_pose_iso,
    ego_motion_state,
    rear_axle_distance,
    rear_axle_pose,
)
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH, RadarConfig
from radar_ego_env.radar.sensor import RadarCycle, RadarSensorModel
from radar_ego_env.radar.slip import SideSlipConfig, slip_lateral_speed

__all__ = [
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


class HighwayRadarScene(BatchedScans):
    """Radar cycles of the ego vehicle of a highway-env simulation.

    Args:
        config: radar settings (:class:`RadarConfig`, a dict, or ``None``).

    Use: ``scene.reset(env.unwrapped, rng)`` after the env's reset, then at every
    sub-step after ``road.step(dt)``: ``scene.apply_side_slip(env.unwrapped, dt)`` and
    ``cycle = scene.scan(env.unwrapped, rng)``. ``rng`` is the radar's own generator, so
    highway-env's traffic under a seed is untouched.

    Attributes:
        model: the :class:`RadarSensorModel`.
        side_slip: the :class:`SideSlip` (disabled unless ``config.side_slip``).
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
        self._xs = np.zeros(0)  # reflector x, sorted
        self._obstacle_radius = np.zeros(0)
        # Static obstacles: centre and heading unit vector (ISO world, complex), half extents.
        self._obstacle_centre = np.zeros(0, complex)
        self._obstacle_axis = np.zeros(0, complex)
        self._obstacle_half = np.zeros((2, 0))
        self._reflectors_iso = np.zeros(0, complex)
        self._n_outline = self.config.points_per_vehicle
        template = _outline_offsets(
            np.array([VEHICLE_LENGTH]), np.array([VEHICLE_WIDTH]), self._n_outline
        )[0]
        self._template_conj = template[:, 0] - 1j * template[:, 1]
        # Farthest a point can be from the rear axle and still be seen (plus half a car).
        self._reach = self.model.reach + 0.5 * float(np.hypot(VEHICLE_LENGTH, VEHICLE_WIDTH))
        self._road: Any = None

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
            self._obstacle_radius = 0.5 * np.hypot(lengths, widths)
            self._obstacle_centre = centres[:, 0] - 1j * centres[:, 1]  # ISO world
            self._obstacle_axis = np.exp(-1j * headings)
            self._obstacle_half = np.stack([0.5 * lengths, 0.5 * widths])
        else:
            boxes = np.zeros((0, 4, 2))
            obstacle_points = np.zeros((0, 2))
            self._obstacle_radius = np.zeros(0)
            self._obstacle_centre = np.zeros(0, complex)
            self._obstacle_axis = np.zeros(0, complex)
            self._obstacle_half = np.zeros((2, 0))
        points = np.concatenate([edges, obstacle_points])
        order = np.argsort(points[:, 0], kind="stable")
        self._xs = points[:, 0][order]
        self._reflectors_iso = self._xs - 1j * points[:, 1][order]  # ISO world
        self._reflectors_hw = None
        self._unsorted = (points, order)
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

    # ------------------------------------------------------------------ per sub-step
    def apply_side_slip(self, env: Any, dt: float) -> None:
        """Displace the ego by the injected side slip over ``dt`` (s); no-op when it is off."""
        if self.side_slip.enabled:
            self.side_slip.apply(getattr(env, "unwrapped", env).vehicle, dt)

    def scan(self, env: Any, rng: np.random.Generator) -> RadarCycle:
        """One radar cycle of the ego ``env.vehicle`` at the current simulation state.

        Traffic is ``env.road.vehicles`` minus the ego; stationary reflectors are the ones
        built by :meth:`reset` (which is called here if the road changed). Points on a
        vehicle's outline are labelled moving (1) if their over-ground speed exceeds
        1 mm/s, else stationary (0), so a parked car counts as stationary.
        """
        state, ox, oy, c, s, traffic = self._ego_now(env, rng)
        return self._sample_at(ox, oy, c, s, state, traffic, rng, None)

    def snapshot(self, env: Any) -> SceneSnapshot:
        """The moving part of the scene now (ego and traffic), for :meth:`scan_between`."""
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
            ids=tuple(map(id, others)),
            traffic=np.array(rows, dtype=float).reshape(-1, 8),
        )

    def scan_between(
        self,
        env: Any,
        before: SceneSnapshot,
        after: SceneSnapshot,
        fraction: float,
        rng: np.random.Generator,
        sensors: NDArray[np.intp] | None = None,
    ) -> tuple[RadarCycle, FloatArray]:
        """A cycle of ``sensors`` at ``fraction`` in ``[0, 1]`` of a sub-step.

        The ego's rear-axle pose and true motion state and every other vehicle's pose,
        velocity and yaw rate are interpolated linearly between the snapshots taken at the
        sub-step's start and end (headings along the shorter arc); highway-env's explicit
        Euler moves every vehicle on a straight segment with constant velocity within a
        sub-step, so positions are exact there. Vehicles that appeared during the sub-step
        take their ``after`` state.

        Returns:
            The cycle and the ego's body-centre pose ``(x, y, yaw)`` (ISO world) then.
        """
        env = getattr(env, "unwrapped", env)
        if env.road is not self._road:
            self.reset(env, rng)
        f = float(fraction)
        # highway-env moves the body centre on a straight segment and turns the heading
        # at a constant rate within a sub-step; the rear axle follows rigidly.
        ego0, ego1 = before.centre_pose_iso, after.centre_pose_iso
        heading = -(ego0[2] + f * wrap_angle(ego1[2] - ego0[2]))
        c, s = math.cos(heading), math.sin(heading)
        a = after.rear_to_centre
        ox = ego0[0] + f * (ego1[0] - ego0[0]) - a * c
        oy = -(ego0[1] + f * (ego1[1] - ego0[1])) - a * s
        state = before.state + f * (after.state - before.state)
        p0, p1 = before.centre_pose_iso, after.centre_pose_iso
        pose = np.array([*(p0[:2] + f * (p1[:2] - p0[:2])), p0[2] + f * wrap_angle(p1[2] - p0[2])])
        world = after.traffic.copy()
        if world.shape[0] and before.traffic.shape[0]:
            index = {vid: i for i, vid in enumerate(before.ids)}
            pairs = [(i, index[v]) for i, v in enumerate(after.ids) if v in index]
            if pairs:
                now, then = np.array(pairs).T
                old = before.traffic[then]
                delta = world[now] - old
                delta[:, 2] = wrap_angle(delta[:, 2])
                world[now] = old + f * delta
        traffic = traffic_rows_from_world(world, float(ox), float(oy), c, s, self._reach)
        cycle = self._sample_at(float(ox), float(oy), c, s, state, traffic, rng, sensors)
        return cycle, pose

    def _sample_at(
        self,
        ox: float,
        oy: float,
        c: float,
        s: float,
        state: FloatArray,
        traffic: tuple[NDArray[np.complex128], bool] | None,
        rng: np.random.Generator,
        sensors: NDArray[np.intp] | None,
    ) -> RadarCycle:
        """The cycle seen from the rear axle at ``(ox, oy)`` (hw world) heading ``(c, s)``."""
        # Planar vectors as complex numbers. ISO world = conj(highway-env world); ISO world
        # -> ISO vehicle frame is a rotation by -yaw = +heading.
        origin = ox - 1j * oy
        to_body = complex(c, s)
        reach = self._reach

        lo, hi = np.searchsorted(self._xs, (ox - reach, ox + reach))
        stationary = (self._reflectors_iso[lo:hi] - origin) * to_body

        box_c, box_u, box_h = [], [], []
        if self._obstacle_centre.shape[0]:
            rel = self._obstacle_centre - origin
            near = np.abs(rel) <= reach + self._obstacle_radius
            if near.any():
                box_c.append(rel[near] * to_body)
                box_u.append(self._obstacle_axis[near] * to_body)
                box_h.append(self._obstacle_half[:, near])

        z, vel, labels = stationary, None, None
        if traffic is not None:
            rows, standard_size = traffic
            centre, axis, velocity = rows[:, 0], rows[:, 1], rows[:, 2]
            half = rows[:, 3:5].real.T
            box_c.append(centre)
            box_u.append(axis)
            box_h.append(half)
            if self._n_outline:
                # Outline offsets: along the heading and along highway-env's body y axis,
                # which is the ISO right, so r = axis * conj(offset).
                if standard_size:
                    offsets = self._template_conj
                else:
                    off = _outline_offsets(2.0 * half[0], 2.0 * half[1], self._n_outline)
                    offsets = off[..., 0] - 1j * off[..., 1]
                r = axis[:, None] * offsets
                t_z = (centre[:, None] + r).ravel()
                t_vel = (velocity[:, None] + rows[:, 5:6] * r).ravel()  # v + i omega r
                n_stat = stationary.shape[0]
                z = np.concatenate([stationary, t_z])
                vel = np.concatenate([np.zeros(n_stat, complex), t_vel])
                labels = np.concatenate(
                    [np.zeros(n_stat, np.int8), (np.abs(t_vel) > MOVING_SPEED).view(np.int8)]
                )
        if vel is None:
            vel = np.zeros(z.shape[0], complex)
            labels = np.zeros(z.shape[0], np.int8)
        box_params = None
        if box_c:
            if len(box_c) == 1:
                box_params = (box_c[0], box_u[0], box_h[0])
            else:
                box_params = (
                    np.concatenate(box_c),
                    np.concatenate(box_u),
                    np.concatenate(box_h, axis=1),
                )
        return self.model.sample_complex(z, vel, labels, state, rng, box_params, None, sensors)

    @staticmethod
    def _traffic_rows(
        vehicles: list[Any], ego: Any, ox: float, oy: float, c: float, s: float, reach: float
    ) -> tuple[NDArray[np.complex128], bool] | None:
        """Vehicles within ``reach`` of the ego's rear axle, in the ego's ISO frame.

        Returns ``(V, 6)`` complex rows: centre (m), heading unit vector, velocity of the
        centre over ground (m/s), half length and half width (m, real) and ``i * yaw_rate``
        (rad/s), all as ``x + iy`` in the vehicle frame; and whether every vehicle has the
        standard 5 m x 2 m size. ``None`` when no vehicle is near.
        """
        rows = []
        standard = True
        reach2 = reach * reach
        for v in vehicles:
            if v is ego:
                continue
            px, py = v.position.tolist()  # plain floats: float(position[i]) exactly
            px -= ox
            py -= oy
            if px * px + py * py > reach2:
                continue
            h = float(v.heading)
            ch, sh = math.cos(h), math.sin(h)
            length, width = float(v.LENGTH), float(v.WIDTH)
            vb, wb, rate = body_motion_hw(v)
            vx = ch * vb - sh * wb  # hw world axes
            vy = sh * vb + ch * wb
            standard = standard and length == VEHICLE_LENGTH and width == VEHICLE_WIDTH
            rows.append(
                (
                    complex(px * c + py * s, px * s - py * c),
                    complex(ch * c + sh * s, ch * s - sh * c),
                    complex(vx * c + vy * s, vx * s - vy * c),
                    0.5 * length,
                    0.5 * width,
                    complex(0.0, -rate),
                )
            )
        return (np.array(rows, dtype=complex), standard) if rows else None
