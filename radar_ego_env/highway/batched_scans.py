"""Radar cycles captured at sub-steps and simulated together (part of the adapter).

A cycle needs two things from highway-env: the scene at the cycle's time (the ego's pose
and motion, the traffic near it) and random draws. :func:`capture_now` (a cycle now) and
:func:`capture_between` (unsynchronised radars: the cycles due within a sub-step, on the
scene interpolated between its snapshots) read the scene into a :class:`CycleRequest`,
which holds everything the cycle needs; :func:`cycle_inputs` turns any number of them,
with the scene's static part (:class:`StaticScene`), into the sensor model's batched input
(:class:`~radar_ego_env.radar.multi_cycle.CycleInputs`), simulated in one vectorised pass.

Within a sub-step highway-env's explicit Euler moves every vehicle with the motion
computed at the sub-step's start (``Vehicle.step``: the speed it has, the steering
``act()`` just set): its body centre on a straight segment, its heading at a constant
rate. So a cycle inside a sub-step sees every vehicle at the pose interpolated along that
segment *and with that segment's motion*, not an interpolation between the motion states
at the two ends (which belong to two different segments): the turn rate and the velocity
of the sub-step's finite differences, the velocity in the vehicle frame at the segment's
start (the ego's at its rear axle: :func:`~radar_ego_env.kinematics.substep_motion`'s
state), held over the sub-step. One explicit-Euler step of that motion
(:func:`~radar_ego_env.kinematics.euler_step_iso`, as highway-env integrates) gives back
highway-env's pose change. A cycle exactly at a sub-step's end reports the instantaneous
state there, as synchronous radars do.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.highway.geometry import outline_offsets
from radar_ego_env.highway.snapshot import SceneSnapshot
from radar_ego_env.highway.vehicle import (
    body_motion_hw,
    centre_pose_iso,
    ego_motion_state,
    rear_axle_distance,
    rear_axle_from_centre_iso,
)
from radar_ego_env.kinematics import wrap_angle
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH
from radar_ego_env.radar.multi_cycle import CycleInputs
from radar_ego_env.radar.schedule import TIME_TOLERANCE_S

__all__ = [
    "MOVING_SPEED",
    "CycleRequest",
    "StaticScene",
    "capture_between",
    "capture_now",
    "cycle_inputs",
    "traffic_rows",
]

FloatArray = NDArray[np.float64]
MOVING_SPEED = 1e-3
"""m/s: a point of a vehicle slower than this over ground is labelled stationary."""


class CycleRequest(NamedTuple):
    """One radar cycle to simulate: the scene seen from the ego at the cycle's time.

    Attributes:
        time: s, the cycle's time since reset.
        origin: the rear axle in the ISO world (complex ``x + iy``, m).
        to_body: ISO world -> vehicle frame rotation (complex unit, ``cos h + i sin h``
            of highway-env's heading ``h``).
        x: the rear axle's highway-env world x (m), for the reflector window.
        state: ``(3,)`` true motion state ``(yaw_rate, vx, vy)``.
        pose: ``(3,)`` the ego's true body-centre pose ``(x, y, yaw)``, ISO world.
        traffic: ``(V, 6)`` complex rows of the vehicles in reach (:func:`traffic_rows`)
            or ``None``.
        standard: every vehicle in ``traffic`` has highway-env's 5 m x 2 m size.
        sensors: sorted indices of the radars that scan, or ``None`` (all).
    """

    time: float
    origin: complex
    to_body: complex
    x: float
    state: FloatArray
    pose: FloatArray
    traffic: NDArray[np.complex128] | None
    standard: bool
    sensors: NDArray[np.intp] | None


@dataclass(frozen=True)
class StaticScene:
    """The stationary part of a scene, built at reset (ISO world, complex ``x + iy``).

    Attributes:
        reflector_x: ``(K,)`` highway-env world x of the reflectors, sorted (m).
        reflectors: ``(K,)`` the reflectors in that order, ISO world (m).
        obstacle_centre: ``(S,)`` static obstacles' centres, ISO world (m).
        obstacle_axis: ``(S,)`` their heading unit vectors, ISO world.
        obstacle_half: ``(2, S)`` their half length and half width (m).
        obstacle_radius: ``(S,)`` their half diagonals (m).
        outline: ``(P,)`` conjugated outline offsets of a standard 5 m x 2 m vehicle.
        n_outline: reflection points on each vehicle's outline.
        reach: m, farthest a vehicle's centre can be from the rear axle and be seen.
        n_sensors: number of radars.
    """

    reflector_x: FloatArray
    reflectors: NDArray[np.complex128]
    obstacle_centre: NDArray[np.complex128]
    obstacle_axis: NDArray[np.complex128]
    obstacle_half: FloatArray
    obstacle_radius: FloatArray
    outline: NDArray[np.complex128]
    n_outline: int
    reach: float
    n_sensors: int


def traffic_rows(
    vehicles: list[Any], ego: Any, ox: float, oy: float, c: float, s: float, reach: float
) -> tuple[NDArray[np.complex128], bool] | None:
    """Vehicles within ``reach`` of the ego's rear axle ``(ox, oy)`` (highway-env world,
    heading ``(c, s)``), in the ego's ISO frame.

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


def capture_now(
    env: Any, time: float, lateral_slip: float, reach: float, sensors: NDArray[np.intp] | None
) -> CycleRequest:
    """The request for a cycle of ``sensors`` (``None``: all) at the current state of the
    (unwrapped) ``env``; ``lateral_slip`` (m/s) is the ego's injected side slip."""
    ego = env.vehicle
    state = ego_motion_state(ego, lateral_slip)
    pose = centre_pose_iso(ego)
    x, y, yaw = pose.tolist()
    ox, oy, c, s = rear_axle_from_centre_iso(x, y, yaw, rear_axle_distance(ego))
    traffic = traffic_rows(env.road.vehicles, ego, ox, oy, c, s, reach)
    rows, standard = traffic if traffic is not None else (None, True)
    return CycleRequest(time, ox - 1j * oy, complex(c, s), ox, state, pose, rows, standard, sensors)


def capture_between(
    before: SceneSnapshot,
    after: SceneSnapshot,
    start: float,
    duration: float,
    due: list[tuple[float, NDArray[np.intp]]],
    reach: float,
) -> list[CycleRequest]:
    """Requests of the cycles ``due`` (time s, radars) within the sub-step from ``start``
    (s) of ``duration`` (s) whose ends are the snapshots ``before`` and ``after``.

    Poses are interpolated along each vehicle's straight segment, the motion is the
    segment's (the chord velocity and turn rate, see the module docstring); a cycle at the
    sub-step's end (within :data:`~radar_ego_env.radar.schedule.TIME_TOLERANCE_S`, or in a
    sub-step of no duration) is at the end: ``after``'s pose and state.
    """
    if not due:
        return []
    end = start + duration - TIME_TOLERANCE_S
    fractions = [
        1.0 if duration <= 0 or time >= end else min(max((time - start) / duration, 0.0), 1.0)
        for time, _ in due
    ]
    e0x, e0y, e0h = before.centre_pose_iso.tolist()
    e1x, e1y, e1h = after.centre_pose_iso.tolist()
    dx, dy = e1x - e0x, e1y - e0y
    turn = float(wrap_angle(e1h - e0h))
    a = after.rear_to_centre
    inside = duration > 0
    if inside:  # the segment's motion: its yaw rate, its velocity in the vehicle frame
        wx, wy, yaw_rate = dx / duration, dy / duration, turn / duration
        c0, s0 = math.cos(e0h), math.sin(e0h)  # at the segment's start (explicit Euler)
        vx_c, vy_c = c0 * wx + s0 * wy, -s0 * wx + c0 * wy  # body centre
        segment = np.array([yaw_rate, vx_c, vy_c - a * yaw_rate])  # rear axle
    poses, states, ox, oy, cos_h, sin_h = [], [], [], [], [], []
    for f in fractions:
        px, py, yaw = e0x + f * dx, e0y + f * dy, e0h + f * turn
        x, y, c, s = rear_axle_from_centre_iso(px, py, yaw, a)
        poses.append((px, py, yaw))
        ox.append(x)
        oy.append(y)
        cos_h.append(c)
        sin_h.append(s)
        if f >= 1.0 or not inside:
            states.append(after.state)
        elif f <= 0.0:
            states.append(before.state)
        else:
            states.append(segment)
    pose_rows = np.array(poses)
    if after.traffic.shape[0]:
        every = all(0.0 < x < 1.0 for x in fractions)
        rows_per_cycle = _traffic_between(
            before, after, np.array(fractions), every, duration, np.array(ox), np.array(oy),
            np.array(cos_h), np.array(sin_h), reach,
        )  # fmt: skip
    else:  # no traffic at the sub-step's end: none in any cycle
        rows_per_cycle = [(None, True)] * len(due)
    return [
        CycleRequest(
            due[i][0],
            ox[i] - 1j * oy[i],
            complex(cos_h[i], sin_h[i]),
            ox[i],
            states[i],
            pose_rows[i],
            *rows_per_cycle[i],
            due[i][1],
        )
        for i in range(len(due))
    ]


def _traffic_between(
    before: SceneSnapshot,
    after: SceneSnapshot,
    f: FloatArray,
    every: bool,
    duration: float,
    ox: FloatArray,
    oy: FloatArray,
    c: FloatArray,
    s: FloatArray,
    reach: float,
) -> list[tuple[NDArray[np.complex128] | None, bool]]:
    """Per cycle the traffic rows in reach: every vehicle of both snapshots on its segment
    with its segment's motion, the others as in ``after`` (``every``: all fractions ``f``
    inside the sub-step)."""
    n = f.shape[0]
    after_world = after.traffic
    if not after_world.shape[0]:  # no traffic at the sub-step's end: none in any cycle
        return [(None, True)] * n
    same = after.ids[1:] == before.ids[1:]  # the same vehicles: all move, no matching
    now = then = None
    if after_world.shape[0] and before.traffic.shape[0]:
        if same:
            now = then = slice(None)
        else:
            index = {vid: i for i, vid in enumerate(before.ids[1:])}
            pairs = [(i, index[v]) for i, v in enumerate(after.ids[1:]) if v in index]
            if pairs:
                now, then = np.array(pairs).T
    body = None  # the segments' velocities in the frame of their start, per after-row
    if now is not None:
        old = before.traffic[then]
        delta = after_world[now] - old
        delta[:, 2] = wrap_angle(delta[:, 2])
        moved = old + f[:, None, None] * delta
        if duration > 0:  # the segment's motion inside the sub-step: its turn rate, and
            # its chord velocity held in the vehicle frame (turning with the heading)
            c0, s0 = np.cos(old[:, 2]), np.sin(old[:, 2])
            cx, cy = delta[:, 0] / duration, delta[:, 1] / duration
            body = (c0 * cx + s0 * cy, c0 * cy - s0 * cx)
            moved[:, :, 7] = delta[:, 2] / duration
            if not every:  # at a sub-step's end (start): the snapshot's motion
                moved[f <= 0.0, :, 3:5] = old[:, 3:5]
                moved[f <= 0.0, :, 7] = old[:, 7]
                moved[f >= 1.0, :, 3:5] = after_world[now][:, 3:5]
                moved[f >= 1.0, :, 7] = after_world[now][:, 7]
            if not same:
                full = np.zeros((2, after_world.shape[0]))
                full[:, now] = body
                body = (full[0], full[1])
    if now is not None and same:
        worlds = moved
    else:  # vehicles that appeared during the sub-step take their ``after`` state
        worlds = np.broadcast_to(after_world, (n, *after_world.shape)).copy()
        if now is not None:
            worlds[:, now] = moved
    px = worlds[:, :, 0] - ox[:, None]
    py = worlds[:, :, 1] - oy[:, None]
    near = px * px + py * py <= reach * reach
    cycle, vehicle = np.nonzero(near)
    if cycle.size == 0:
        return [(None, True)] * n
    w = worlds[cycle, vehicle]
    px, py = px[cycle, vehicle], py[cycle, vehicle]
    cc, ss = c[cycle], s[cycle]
    ch, sh = np.cos(w[:, 2]), np.sin(w[:, 2])
    vx, vy = w[:, 3], w[:, 4]
    if body is not None:  # the segment's velocity, in the world at the heading then
        bx, by = body[0][vehicle], body[1][vehicle]
        seg_x, seg_y = ch * bx - sh * by, sh * bx + ch * by
        if every and same:
            vx, vy = seg_x, seg_y
        else:
            use = ((f > 0.0) & (f < 1.0))[cycle]
            if not same:
                matched = np.zeros(after_world.shape[0], dtype=bool)
                matched[now] = True
                use &= matched[vehicle]
            vx, vy = np.where(use, seg_x, vx), np.where(use, seg_y, vy)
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


def _joined(parts: list[NDArray[Any]]) -> NDArray[Any]:
    """``np.concatenate(parts)``; the one part itself (new in this pass) when alone."""
    return parts[0] if len(parts) == 1 else np.concatenate(parts)


def cycle_inputs(static: StaticScene, requests: list[CycleRequest]) -> CycleInputs:
    """The sensor model's batched input for ``requests`` (vehicle frames, per cycle)."""
    n = len(requests)
    times, origins, to_bodies, xs, state_rows, pose_rows, _, _, sensors = zip(
        *requests, strict=True
    )
    origin = np.array(origins, dtype=complex)
    to_body = np.array(to_bodies, dtype=complex)
    states = np.concatenate(state_rows).reshape(n, 3).astype(float)
    reach = static.reach
    # each cycle's window of the road's reflectors (sorted by x): [x - reach, x + reach]
    window = np.searchsorted(
        static.reflector_x, [x - reach for x in xs] + [x + reach for x in xs]
    ).tolist()
    lo, hi = window[:n], window[n:]
    lengths = [b - a for a, b in zip(lo, hi, strict=True)]
    cycle_s = np.repeat(np.arange(n), lengths)
    index = np.concatenate([np.arange(a, b) for a, b in zip(lo, hi, strict=True)])
    stationary = (static.reflectors[index] - origin[cycle_s]) * to_body[cycle_s]

    box_c, box_u, box_h, box_cycle = [], [], [], []
    if static.obstacle_centre.shape[0]:
        rel = static.obstacle_centre[None, :] - origin[:, None]
        near = np.abs(rel) <= reach + static.obstacle_radius
        ci, si = np.nonzero(near)
        if ci.size:
            box_c.append(rel[ci, si] * to_body[ci])
            box_u.append(static.obstacle_axis[si] * to_body[ci])
            box_h.append(static.obstacle_half[:, si])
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
        n_outline = static.n_outline
        if n_outline:
            # Outline offsets: along the heading and along highway-env's body y axis,
            # which is the ISO right, so r = axis * conj(offset).
            if all(requests[c].standard for c in moving):
                offsets = static.outline
            else:
                off = outline_offsets(2.0 * half[0], 2.0 * half[1], n_outline)
                offsets = off[..., 0] - 1j * off[..., 1]
            r = axis[:, None] * offsets
            t_vel = (velocity[:, None] + rows[:, 5:6] * r).ravel()  # v + i omega r
            points.append((centre[:, None] + r).ravel())
            velocities.append(t_vel)
            labels.append((np.abs(t_vel) > MOVING_SPEED).view(np.int8))
            point_cycle.append(np.repeat(cycle_t, n_outline))
    scanning = None
    if any(radars is not None for radars in sensors):
        # (C, M): the chosen radars of each cycle, all of them where none was chosen
        table = []
        for radars in sensors:
            row = [radars is None] * static.n_sensors
            if radars is not None:
                for j in radars.tolist():
                    row[j] = True
            table.append(row)
        scanning = np.array(table, dtype=bool)
    return CycleInputs(
        points=_joined(points),
        velocities=_joined(velocities),
        labels=_joined(labels),
        point_cycle=_joined(point_cycle).astype(np.intp, copy=False),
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
        times=np.array(times, dtype=float),
        poses=np.array(pose_rows, dtype=float).reshape(n, 3),
    )
