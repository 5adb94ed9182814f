"""Oracles: the one-cycle-at-a-time reference implementations the fast paths are tested
against (they were the package's reference paths; the package keeps only the batched one).

* :func:`sample_one`: one cycle of the sensor model, point by point in the model's order
  of draws (``RadarSensorModel.sample_cycles`` must give the same cycles, draw for draw);
* :func:`inject_faults`: one cycle's faults drawn after its detections;
* :func:`scan_now` / :func:`scan_between`: one cycle of the highway scene now or at a
  fraction of a sub-step (the interpolation written out per cycle).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.model import radial_velocity, sensor_velocity
from radar_ego_env.highway.batched_scans import MOVING_SPEED
from radar_ego_env.highway.geometry import outline_offsets
from radar_ego_env.highway.vehicle import (
    body_motion_hw,
    ego_motion_state,
    rear_axle_distance,
)
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH
from radar_ego_env.radar.cycle import LABEL_CLUTTER, LABEL_STATIONARY
from radar_ego_env.radar.multi_cycle import EPS_SHORTEN as _EPS_SHORTEN

FloatArray = NDArray[np.float64]

ARRAYS = ("sensor", "azimuth", "range", "radial_velocity", "label")


def sampled(cycles) -> list[dict[str, np.ndarray]]:
    """The fast path's cycles (a ``SampledCycles``) in the oracles' layout."""
    return [
        {**cycle.to_dict(), "label": truth.label, "ego_state": truth.ego_state}
        for cycle, truth in zip(cycles.cycles, cycles.truths, strict=True)
    ]


def assert_same_cycles(reference, got) -> None:
    """Every array of every cycle equal, with the same dtype."""
    assert len(got) == len(reference)
    for ref, cycle in zip(reference, got, strict=True):
        for key, value in ref.items():
            if key == "mounts":
                continue
            np.testing.assert_array_equal(cycle[key], value, err_msg=key)
            assert np.asarray(cycle[key]).dtype == np.asarray(value).dtype, key


def sample_one(
    model: Any,
    z: NDArray[np.complex128],
    vel: NDArray[np.complex128],
    labels: NDArray[np.int8],
    state: FloatArray,
    rng: np.random.Generator,
    box_params: tuple[NDArray[np.complex128], NDArray[np.complex128], FloatArray] | None,
    owner: NDArray[np.int64] | None,
    sensors: NDArray[np.intp] | None = None,
) -> dict[str, np.ndarray]:
    """:meth:`sample_cycle` on validated arrays (the hot path of the highway scene).

    Planar vectors are complex numbers ``x + iy`` (vehicle frame): ``z`` the ``(K,)``
    point positions (m), ``vel`` their over-ground velocities (m/s). ``box_params`` is
    ``(centre (V,), unit first axis (V,), half extents (2, V))`` of the occluders.
    """
    g = model.geometry
    cfg = model.config
    k = z.shape[0]
    # Every point in every radar's own frame: (M, K) flattened radar-major.
    if sensors is None:
        local = ((z - g.mount) * g.to_sensor).ravel()
    else:  # a subset of the radars scans (asynchronous radars)
        local = ((z - g.mount[sensors]) * g.to_sensor[sensors]).ravel()
    dist = np.abs(local)
    # |azimuth| <= fov  <=>  forward component >= dist cos(fov)  (fov <= pi).
    in_view = (local.real >= dist * g.cos_fov) & (dist <= cfg.max_range)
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
        visible = _visible(g, sensor, point, seen, ranges, z, box_params, owner)
        sensor, point = sensor[visible], point[visible]
        seen, ranges = seen[visible], ranges[visible]
    theta_s = np.angle(seen)  # sensor frame, (-pi, pi]
    theta = theta_s + g.yaw[sensor]  # vehicle frame
    # Doppler through the shared measurement model.
    vsx, vsy = sensor_velocity(state, g.mx, g.my)
    target = vel[point]
    v_d = radial_velocity(theta, vsx[sensor], vsy[sensor], target.real, target.imag)
    n = sensor.size
    point_labels = labels[point]
    if cfg.clutter_per_scan > 0.0 and cfg.clutter_velocity_range is None:
        low, high = _clutter_interval(g, v_d, point_labels, vsx, vsy, sensors)
    # Rows: sensor azimuth, range, radial velocity, radar index, label.
    block = np.array([theta_s, ranges, v_d, sensor, point_labels], dtype=float)
    if n and g.any_noise:
        block[:3] += g.sigma * rng.standard_normal((3, n))
        np.abs(block[1], out=block[1])
    if cfg.clutter_per_scan > 0.0:
        share = 1.0 if sensors is None else sensors.size / float(g.n_sensors)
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
                    [float(g.n_sensors)],
                    [0.0],
                ]
            )
            clutter += np.array([[-cfg.fov], [cfg.min_range], [low], [0.0], [LABEL_CLUTTER]])
            if sensors is not None:  # uniform over the scanning radars
                pick = (clutter[3] * (sensors.size / float(g.n_sensors))).astype(np.intp)
                clutter[3] = sensors[np.minimum(pick, sensors.size - 1)]
            np.floor(clutter[3], out=clutter[3])
            block = np.concatenate([block, clutter], axis=1)
    # Group by radar in random order within a radar, and cap each radar's list.
    n = block.shape[1]
    if n:
        block = block[:, np.argsort(block[3] + rng.random(n))]
        if n > cfg.max_detections:
            sensor_sorted = block[3].astype(np.intp)
            counts = np.bincount(sensor_sorted, minlength=g.n_sensors)
            if counts.max() > cfg.max_detections:
                rank = np.arange(n) - (np.cumsum(counts) - counts)[sensor_sorted]
                block = block[:, rank < cfg.max_detections]
    return {
        "sensor": block[3].astype(np.int64),
        "azimuth": block[0],
        "range": block[1],
        "radial_velocity": block[2],
        "label": block[4].astype(np.int8),
        "ego_state": state.copy(),
    }


def _visible(
    g: Any,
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
    start = ((g.mount - centre) * to_box)[sensor]
    sensor_to_box = (np.conj(g.to_sensor) * to_box)[sensor]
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


def _clutter_interval(
    g: Any,
    v_d: FloatArray,
    labels: NDArray[np.int8],
    vsx: FloatArray,
    vsy: FloatArray,
    sensors: NDArray[np.intp] | None = None,
) -> tuple[float, float]:
    """Clutter radial-velocity interval of one cycle (noise-free ``v_d`` of its points)."""
    stationary = v_d[labels == LABEL_STATIONARY]
    if stationary.size < 2:
        grid = g.grid_theta
        if sensors is not None:
            grid, vsx, vsy = grid[sensors], vsx[sensors], vsy[sensors]
        v_grid = radial_velocity(grid, vsx[:, None], vsy[:, None])
        return _widened(float(v_grid.min()), float(v_grid.max()))
    return _widened(float(stationary.min()), float(stationary.max()))


def _widened(low: float, high: float, min_width: float = 1.0) -> tuple[float, float]:
    """``(low, high)`` widened symmetrically to at least ``min_width``."""
    widen = max(0.0, 0.5 * (min_width - (high - low)))
    return low - widen, high + widen


def inject_faults(
    arrays: dict[str, np.ndarray],
    faults: Any,
    radar: Any,
    rng: np.random.Generator,
    scanning: NDArray[np.intp] | None = None,
) -> tuple[dict[str, np.ndarray], tuple[int, ...]]:
    """One cycle's faults, drawn after its detections: the dropouts, then the burst
    decision, then the burst (to a random radar among ``scanning`` (all) not down)."""
    if not faults.active:
        return arrays, ()
    down: list[int] = []
    if faults.dropout_sensors:
        draws = rng.random(len(faults.dropout_sensors))
        down = [
            s
            for s, u in zip(faults.dropout_sensors, draws, strict=True)
            if u < faults.dropout_probability
        ]
    arrays = {name: np.asarray(arrays[name]) for name in ARRAYS} | {
        k: v for k, v in arrays.items() if k not in ARRAYS
    }
    if down:
        keep = ~np.isin(arrays["sensor"], down)
        arrays = {n: (v[keep] if n in ARRAYS else v) for n, v in arrays.items()}
    if faults.clutter_burst_size > 0 and rng.random() < faults.clutter_burst_probability:
        radars = np.arange(radar.n_sensors) if scanning is None else np.asarray(scanning)
        working = np.setdiff1d(radars, np.asarray(down, int))
        if working.size:
            count = faults.clutter_burst_size
            half_fov = float(radar.fov)
            vr = arrays["radial_velocity"]
            low, high = (float(vr.min()) - 1.0, float(vr.max()) + 1.0) if vr.size else (-1.0, 1.0)
            clutter = {
                "sensor": rng.choice(working, size=count),
                "azimuth": rng.uniform(-half_fov, half_fov, count),
                "range": rng.uniform(0.5, float(radar.max_range), count),
                "radial_velocity": rng.uniform(low, high, count),
                "label": np.full(count, LABEL_CLUTTER),
            }
            for name in ARRAYS:
                arrays[name] = np.concatenate(
                    [arrays[name], clutter[name].astype(arrays[name].dtype)]
                )
    return arrays, tuple(down)


# --------------------------------------------------------------------------- the scene


def _traffic_rows_from_world(
    world: FloatArray, ox: float, oy: float, c: float, s: float, reach: float
) -> tuple[NDArray[np.complex128], bool] | None:
    """Traffic rows (the fast path's layout) from snapshot rows, highway-env world."""
    px = world[:, 0] - ox
    py = world[:, 1] - oy
    near = px * px + py * py <= reach * reach
    if not near.any():
        return None
    w, px, py = world[near], px[near], py[near]
    ch, sh = np.cos(w[:, 2]), np.sin(w[:, 2])
    vx, vy = w[:, 3], w[:, 4]
    rows = np.empty((w.shape[0], 6), dtype=complex)
    rows[:, 0] = (px * c + py * s) + 1j * (px * s - py * c)
    rows[:, 1] = (ch * c + sh * s) + 1j * (ch * s - sh * c)
    rows[:, 2] = (vx * c + vy * s) + 1j * (vx * s - vy * c)
    rows[:, 3] = w[:, 5]
    rows[:, 4] = w[:, 6]
    rows[:, 5] = -1j * w[:, 7]
    standard = bool(np.all(w[:, 5] == 2.5) and np.all(w[:, 6] == 1.0))
    return rows, standard


def _wrap(angle: Any) -> Any:
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def scan_now(scene: Any, env: Any, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """One cycle of all radars at the current state, every vehicle read one by one."""
    env = getattr(env, "unwrapped", env)
    if scene.needs_reset(env):
        scene.reset(env, rng)
    ego = env.vehicle
    state = ego_motion_state(ego, scene.side_slip.lateral_speed_of(ego))
    h = float(ego.heading)
    c, s = math.cos(h), math.sin(h)
    a = rear_axle_distance(ego)
    ox, oy = float(ego.position[0]) - a * c, float(ego.position[1]) - a * s
    traffic = _traffic_rows_loop(env.road.vehicles, ego, ox, oy, c, s, scene.reach)
    return _sample_at(scene, ox, oy, c, s, state, traffic, rng, None)


def scan_between(
    scene: Any,
    before: Any,
    after: Any,
    fraction: float,
    duration: float,
    rng: np.random.Generator,
    sensors: NDArray[np.intp] | None = None,
) -> tuple[dict[str, np.ndarray], FloatArray]:
    """A cycle of ``sensors`` at ``fraction`` of a sub-step of ``duration`` s.

    Poses on each vehicle's straight segment between the snapshots; inside the sub-step
    the motion is the segment's (constant turn rate, the chord velocity held in the vehicle
    frame of the segment's start), the ego's at its rear axle; at the end ``after``'s
    state.
    Returns the cycle and the ego's body-centre pose (ISO world).
    """
    f = float(fraction)
    p0, p1 = before.centre_pose_iso, after.centre_pose_iso
    turn = _wrap(p1[2] - p0[2])
    yaw = p0[2] + f * turn
    heading = -yaw
    c, s = math.cos(heading), math.sin(heading)
    a = after.rear_to_centre
    ox = p0[0] + f * (p1[0] - p0[0]) - a * c
    oy = -(p0[1] + f * (p1[1] - p0[1])) - a * s
    if 0.0 < f < 1.0:
        w = turn / duration
        v = (p1[:2] - p0[:2]) / duration  # the centre's velocity, ISO world
        cy, sy = math.cos(p0[2]), math.sin(p0[2])  # the vehicle frame at the segment's start
        body = (cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1])  # R(-yaw0) v
        state = np.array([w, body[0], body[1] - a * w])
    else:
        state = after.state if f >= 1.0 else before.state
    pose = np.array([*(p0[:2] + f * (p1[:2] - p0[:2])), yaw])
    world = after.traffic.copy()
    if world.shape[0] and before.traffic.shape[0]:
        index = {vid: i for i, vid in enumerate(before.ids[1:])}
        pairs = [(i, index[v]) for i, v in enumerate(after.ids[1:]) if v in index]
        if pairs:
            now, then = np.array(pairs).T
            old = before.traffic[then]
            delta = world[now] - old
            delta[:, 2] = _wrap(delta[:, 2])
            moved = old + f * delta
            if 0.0 < f < 1.0:  # the chord's velocity held in the frame of the segment's
                # start (x along the heading), turned to the heading then
                c0, s0 = np.cos(old[:, 2]), np.sin(old[:, 2])
                cx, cy = delta[:, 0] / duration, delta[:, 1] / duration
                bx, by = c0 * cx + s0 * cy, c0 * cy - s0 * cx
                ch, sh = np.cos(moved[:, 2]), np.sin(moved[:, 2])
                moved[:, 3], moved[:, 4] = ch * bx - sh * by, sh * bx + ch * by
                moved[:, 7] = delta[:, 2] / duration
            elif f <= 0.0:
                moved[:, 3:5], moved[:, 7] = old[:, 3:5], old[:, 7]
            else:
                moved[:, 3:5], moved[:, 7] = world[now][:, 3:5], world[now][:, 7]
            world[now] = moved
    traffic = _traffic_rows_from_world(world, float(ox), float(oy), c, s, scene.reach)
    return _sample_at(scene, float(ox), float(oy), c, s, state, traffic, rng, sensors), pose


def _sample_at(
    scene: Any,
    ox: float,
    oy: float,
    c: float,
    s: float,
    state: FloatArray,
    traffic: tuple[NDArray[np.complex128], bool] | None,
    rng: np.random.Generator,
    sensors: NDArray[np.intp] | None,
) -> dict[str, np.ndarray]:
    """The cycle seen from the rear axle at ``(ox, oy)`` (hw world) heading ``(c, s)``."""
    # Planar vectors as complex numbers. ISO world = conj(highway-env world); ISO world
    # -> ISO vehicle frame is a rotation by -yaw = +heading.
    origin = ox - 1j * oy
    to_body = complex(c, s)
    static = scene.static
    reach = static.reach

    lo, hi = np.searchsorted(static.reflector_x, (ox - reach, ox + reach))
    stationary = (static.reflectors[lo:hi] - origin) * to_body

    box_c, box_u, box_h = [], [], []
    if static.obstacle_centre.shape[0]:
        rel = static.obstacle_centre - origin
        near = np.abs(rel) <= reach + static.obstacle_radius
        if near.any():
            box_c.append(rel[near] * to_body)
            box_u.append(static.obstacle_axis[near] * to_body)
            box_h.append(static.obstacle_half[:, near])

    z, vel, labels = stationary, None, None
    if traffic is not None:
        rows, standard_size = traffic
        centre, axis, velocity = rows[:, 0], rows[:, 1], rows[:, 2]
        half = rows[:, 3:5].real.T
        box_c.append(centre)
        box_u.append(axis)
        box_h.append(half)
        if static.n_outline:
            # Outline offsets: along the heading and along highway-env's body y axis,
            # which is the ISO right, so r = axis * conj(offset).
            if standard_size:
                offsets = static.outline
            else:
                off = outline_offsets(2.0 * half[0], 2.0 * half[1], static.n_outline)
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
    return sample_one(scene.model, z, vel, labels, state, rng, box_params, None, sensors)


def _traffic_rows_loop(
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
