"""Radar cycles captured at sub-steps and simulated together (part of the adapter).

A cycle needs two things from highway-env: the scene at the cycle's time (the ego's pose
and motion, the traffic near it) and random draws. :meth:`BatchedScans.capture` (one cycle
of all radars now) and :meth:`BatchedScans.capture_between` (unsynchronised radars: the
cycles due within a sub-step, on the scene interpolated between its snapshots) read the
scene into a :class:`CycleRequest`, which holds everything the cycle needs;
:meth:`BatchedScans.sample` simulates any number of them in one vectorised pass of the
sensor model (:meth:`~radar_ego_env.radar.RadarSensorModel.sample_cycles`). The result is
exactly :meth:`HighwayRadarScene.scan <radar_ego_env.highway.HighwayRadarScene.scan>` /
``scan_between`` at each capture, called in order with the same generator (tested), at a
fraction of the cost: ``RadarSensor`` captures at every sub-step and samples once a step.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.highway.geometry import outline_offsets
from radar_ego_env.highway.snapshot import SceneSnapshot, wrap_angle
from radar_ego_env.highway.vehicle import ego_motion_state, rear_axle_position_hw
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH
from radar_ego_env.radar.multi_cycle import CycleInputs
from radar_ego_env.radar.sensor import RadarCycle

__all__ = ["MOVING_SPEED", "BatchedScans", "CycleRequest"]

FloatArray = NDArray[np.float64]
MOVING_SPEED = 1e-3
"""m/s: a point of a vehicle slower than this over ground is labelled stationary."""


class CycleRequest(NamedTuple):
    """One radar cycle to simulate: the scene seen from the ego at the cycle's time.

    Attributes:
        origin: the rear axle in the ISO world (complex ``x + iy``, m).
        to_body: ISO world -> vehicle frame rotation (complex unit, ``cos h + i sin h``
            of highway-env's heading ``h``).
        x: the rear axle's highway-env world x (m), for the reflector window.
        y: its highway-env world y (m, down).
        state: ``(3,)`` true motion state ``(yaw_rate, vx, vy)``.
        traffic: ``(V, 6)`` complex rows of the vehicles in reach (see
            ``HighwayRadarScene._traffic_rows``) or ``None``.
        standard: every vehicle in ``traffic`` has highway-env's 5 m x 2 m size.
        sensors: sorted indices of the radars that scan, or ``None`` (all).
    """

    origin: complex
    to_body: complex
    x: float
    y: float
    state: FloatArray
    traffic: NDArray[np.complex128] | None
    standard: bool
    sensors: NDArray[np.intp] | None


class BatchedScans:
    """Mixin of :class:`~radar_ego_env.highway.HighwayRadarScene`: capture now, sample later.

    Uses the scene's reflector arrays, obstacles and outline template (set by its
    ``reset``/``__init__``); a request refers to the road the scene was reset with, so
    sample the pending requests before the scene is reset for a new road
    (:meth:`needs_reset`).
    """

    model: Any
    side_slip: Any

    def needs_reset(self, env: Any) -> bool:
        """Whether ``env``'s road is not the one the scene was built for."""
        return getattr(env, "unwrapped", env).road is not self._road

    def capture(self, env: Any, rng: np.random.Generator) -> CycleRequest:
        """The request for one cycle of all radars at the current simulation state.

        ``rng`` is used only if the road changed (the scene is reset, as :meth:`scan` does).
        """
        state, ox, oy, c, s, traffic = self._ego_now(env, rng)
        rows, standard = traffic if traffic is not None else (None, True)
        return CycleRequest(ox - 1j * oy, complex(c, s), ox, oy, state, rows, standard, None)

    def _ego_now(self, env: Any, rng: np.random.Generator) -> tuple[Any, ...]:
        """The ego's motion state, rear-axle pose ``(x, y, cos, sin)`` (highway-env frame)
        and traffic rows now; resets the scene first if the road changed."""
        env = getattr(env, "unwrapped", env)
        road = env.road
        if road is not self._road:
            self.reset(env, rng)
        ego = env.vehicle
        state = ego_motion_state(ego, self.side_slip.lateral_speed_of(ego))
        ox, oy, c, s = rear_axle_position_hw(ego)
        return (
            state,
            ox,
            oy,
            c,
            s,
            self._traffic_rows(road.vehicles, ego, ox, oy, c, s, self._reach),
        )

    def capture_between(
        self,
        before: SceneSnapshot,
        after: SceneSnapshot,
        fractions: list[float],
        sensors: list[NDArray[np.intp]],
    ) -> list[tuple[CycleRequest, FloatArray]]:
        """Requests of cycles at ``fractions`` of a sub-step (``scan_between``, vectorised).

        Returns:
            Per cycle the request and the ego's body-centre pose ``(x, y, yaw)`` (ISO world).
        """
        n = len(fractions)
        if n == 0:
            return []
        # Plain floats per cycle (a few cycles a sub-step): the same IEEE operations, in the
        # same order, as scan_between's NumPy scalars (wrap_angle is a floored modulo).
        fractions = [float(f) for f in fractions]
        e0x, e0y, e0h = before.centre_pose_iso.tolist()
        e1x, e1y, e1h = after.centre_pose_iso.tolist()
        dx, dy = e1x - e0x, e1y - e0y
        turn = (e1h - e0h + math.pi) % (2.0 * math.pi) - math.pi
        a = after.rear_to_centre
        cos, sin = math.cos, math.sin  # libm, as scan_between
        poses_list, ox_list, oy_list, cos_h, sin_h = [], [], [], [], []
        for f in fractions:
            yaw = e0h + f * turn
            c, s = cos(-yaw), sin(-yaw)
            px, py = e0x + f * dx, e0y + f * dy
            poses_list.append((px, py, yaw))
            ox_list.append(px - a * c)
            oy_list.append(-py - a * s)
            cos_h.append(c)
            sin_h.append(s)
        f = np.array(fractions)
        states = before.state + f[:, None] * (after.state - before.state)
        poses = np.array(poses_list)
        rows_per_cycle = self._traffic_between(
            before, after, f, np.array(ox_list), np.array(oy_list), np.array(cos_h), np.array(sin_h)
        )
        return [
            (
                CycleRequest(
                    ox_list[i] - 1j * oy_list[i],
                    complex(cos_h[i], sin_h[i]),
                    ox_list[i],
                    oy_list[i],
                    states[i],
                    *rows_per_cycle[i],
                    sensors[i],
                ),
                poses[i],
            )
            for i in range(n)
        ]

    def _traffic_between(
        self,
        before: SceneSnapshot,
        after: SceneSnapshot,
        f: FloatArray,
        ox: FloatArray,
        oy: FloatArray,
        c: FloatArray,
        s: FloatArray,
    ) -> list[tuple[NDArray[np.complex128] | None, bool]]:
        """Per cycle the traffic rows in reach (``traffic_rows_from_world``, vectorised)."""
        n = f.shape[0]
        after_world = after.traffic
        if after.ids == before.ids and after_world.shape[0]:  # the same vehicles: all move
            old = before.traffic
            delta = after_world - old
            delta[:, 2] = wrap_angle(delta[:, 2])
            worlds = old + f[:, None, None] * delta
        else:
            worlds = np.broadcast_to(after_world, (n, *after_world.shape)).copy()
        if after.ids != before.ids and after_world.shape[0] and before.traffic.shape[0]:
            index = {vid: i for i, vid in enumerate(before.ids)}
            pairs = [(i, index[v]) for i, v in enumerate(after.ids) if v in index]
            if pairs:
                now, then = np.array(pairs).T
                old = before.traffic[then]
                delta = after_world[now] - old
                delta[:, 2] = wrap_angle(delta[:, 2])
                worlds[:, now] = old + f[:, None, None] * delta
        px = worlds[:, :, 0] - ox[:, None]
        py = worlds[:, :, 1] - oy[:, None]
        near = px * px + py * py <= self._reach * self._reach
        cycle, vehicle = np.nonzero(near)
        if cycle.size == 0:
            return [(None, True)] * n
        w = worlds[cycle, vehicle]
        px, py = px[cycle, vehicle], py[cycle, vehicle]
        cc, ss = c[cycle], s[cycle]
        ch, sh = np.cos(w[:, 2]), np.sin(w[:, 2])
        vx, vy = w[:, 3], w[:, 4]
        rows = np.empty((w.shape[0], 6), dtype=complex)
        rows[:, 0] = (px * cc + py * ss) + 1j * (px * ss - py * cc)
        rows[:, 1] = (ch * cc + sh * ss) + 1j * (ch * ss - sh * cc)
        rows[:, 2] = (vx * cc + vy * ss) + 1j * (vx * ss - vy * cc)
        rows[:, 3] = w[:, 5]
        rows[:, 4] = w[:, 6]
        rows[:, 5] = -1j * w[:, 7]
        odd = (w[:, 5] != 0.5 * VEHICLE_LENGTH) | (w[:, 6] != 0.5 * VEHICLE_WIDTH)
        odd_per_cycle = np.bincount(cycle[odd], minlength=n).tolist()
        bounds = np.searchsorted(cycle, np.arange(n + 1)).tolist()
        return [
            (rows[bounds[i] : bounds[i + 1]], odd_per_cycle[i] == 0)
            if bounds[i + 1] > bounds[i]
            else (None, True)
            for i in range(n)
        ]

    def sample_one(self, request: CycleRequest, rng: np.random.Generator) -> RadarCycle:
        """One request through the reference path (``scan``'s own sampler)."""
        traffic = None if request.traffic is None else (request.traffic, request.standard)
        to_body = request.to_body
        return self._sample_at(
            request.x,
            request.y,
            to_body.real,
            to_body.imag,
            request.state,
            traffic,
            rng,
            request.sensors,
        )

    def sample(self, requests: list[CycleRequest], rng: np.random.Generator) -> list[RadarCycle]:
        """The cycles of ``requests`` in one vectorised pass (same as one by one, in order)."""
        return self.model.sample_cycles(self.cycle_inputs(requests), rng)

    def cycle_inputs(self, requests: list[CycleRequest]) -> CycleInputs:
        """The sensor model's batched input for ``requests`` (vehicle frames, per cycle)."""
        n = len(requests)
        origin = np.array([r.origin for r in requests], dtype=complex)
        to_body = np.array([r.to_body for r in requests], dtype=complex)
        x = np.array([r.x for r in requests], dtype=float)
        states = np.concatenate([r.state for r in requests]).reshape(n, 3).astype(float)
        reach = self._reach
        window = np.searchsorted(self._xs, np.concatenate([x - reach, x + reach]))
        lo, hi = window[:n], window[n:]
        lengths = hi - lo
        cycle_s = np.repeat(np.arange(n), lengths)
        first = np.cumsum(lengths) - lengths  # each cycle's first entry in the gather
        index = np.arange(cycle_s.shape[0]) + np.repeat(lo - first, lengths)
        stationary = (self._reflectors_iso[index] - origin[cycle_s]) * to_body[cycle_s]

        box_c, box_u, box_h, box_cycle = [], [], [], []
        if self._obstacle_centre.shape[0]:
            rel = self._obstacle_centre[None, :] - origin[:, None]
            near = np.abs(rel) <= reach + self._obstacle_radius
            ci, si = np.nonzero(near)
            if ci.size:
                box_c.append(rel[ci, si] * to_body[ci])
                box_u.append(self._obstacle_axis[si] * to_body[ci])
                box_h.append(self._obstacle_half[:, si])
                box_cycle.append(ci)

        points, velocities, labels, point_cycle = [stationary], [], [], [cycle_s]
        velocities.append(np.zeros(stationary.shape[0], complex))
        labels.append(np.zeros(stationary.shape[0], np.int8))
        moving = [c for c in range(n) if requests[c].traffic is not None]
        if moving:
            rows = np.concatenate([requests[c].traffic for c in moving])
            counts = [requests[c].traffic.shape[0] for c in moving]
            cycle_t = np.repeat(np.array(moving, dtype=np.intp), counts)
            centre, axis, velocity = rows[:, 0], rows[:, 1], rows[:, 2]
            half = rows[:, 3:5].real.T
            box_c.append(centre)
            box_u.append(axis)
            box_h.append(half)
            box_cycle.append(cycle_t)
            n_outline = self._n_outline
            if n_outline:
                if all(requests[c].standard for c in moving):
                    offsets = self._template_conj
                else:
                    off = outline_offsets(2.0 * half[0], 2.0 * half[1], n_outline)
                    offsets = off[..., 0] - 1j * off[..., 1]
                r = axis[:, None] * offsets
                t_vel = (velocity[:, None] + rows[:, 5:6] * r).ravel()
                points.append((centre[:, None] + r).ravel())
                velocities.append(t_vel)
                labels.append((np.abs(t_vel) > MOVING_SPEED).view(np.int8))
                point_cycle.append(np.repeat(cycle_t, n_outline))
        scanning = None
        given = [c for c, r in enumerate(requests) if r.sensors is not None]
        if given:
            scanning = np.ones((n, self.model.n_sensors), dtype=bool)
            scanning[given] = False
            chosen = [requests[c].sensors for c in given]
            lengths = [radars.shape[0] for radars in chosen]
            scanning[np.repeat(given, lengths), np.concatenate(chosen)] = True
        return CycleInputs(
            points=np.concatenate(points),
            velocities=np.concatenate(velocities),
            labels=np.concatenate(labels),
            point_cycle=np.concatenate(point_cycle).astype(np.intp, copy=False),
            states=states,
            box_centre=np.concatenate(box_c) if box_c else np.zeros(0, complex),
            box_axis=np.concatenate(box_u) if box_u else np.zeros(0, complex),
            box_half=np.concatenate(box_h, axis=1) if box_h else np.zeros((2, 0)),
            box_cycle=(
                np.concatenate(box_cycle).astype(np.intp, copy=False)
                if box_cycle
                else np.zeros(0, np.intp)
            ),
            scanning=scanning,
        )
