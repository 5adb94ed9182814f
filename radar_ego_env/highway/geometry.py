"""Static geometry of a highway-env road for the radar scene (part of the adapter).

Road-edge reflectors sampled along the drawn lane sides of any road network (vectorised
``lane.position`` / ``lane.local_coordinates`` for highway-env's lane types), rectangle
corners of static obstacles, and points spread around vehicle outlines.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane
from numpy.typing import NDArray

from radar_ego_env.kinematics import wrap_angle

__all__ = ["box_corners", "outline_offsets", "road_edge_reflectors"]

FloatArray = NDArray[np.float64]

_EDGE_TYPES = (LineType.STRIPED, LineType.CONTINUOUS, LineType.CONTINUOUS_LINE)


# --------------------------------------------------------------------------- road edges


def _lane_positions(lane: Any, s: FloatArray, lat: FloatArray) -> FloatArray:
    """Vectorised ``lane.position(s, lat)`` (highway-env world, m) -> ``(n, 2)``."""
    if isinstance(lane, SineLane):
        lat = lat + lane.amplitude * np.sin(lane.pulsation * s + lane.phase)
    # Per coordinate (1-D arrays: broadcasting over a trailing axis of 2 is slow), with
    # the arithmetic of ``start + s * direction + lat * direction_lateral``.
    if isinstance(lane, StraightLane):
        (sx, sy), (dx, dy) = lane.start, lane.direction
        lx, ly = lane.direction_lateral
        return np.stack([sx + s * dx + lat * lx, sy + s * dy + lat * ly], axis=1)
    if isinstance(lane, CircularLane):
        phi = lane.direction * s / lane.radius + lane.start_phase
        r = lane.radius - lat * lane.direction
        cx, cy = lane.center
        return np.stack([cx + r * np.cos(phi), cy + r * np.sin(phi)], axis=1)
    return np.array([lane.position(a, b) for a, b in zip(s, lat, strict=True)]).reshape(-1, 2)


def _minus(points: FloatArray, origin: Any) -> FloatArray:
    """``points - origin`` for ``(n, 2)`` points: one contiguous complex subtraction (exact)."""
    x, y = (float(v) for v in origin)
    flat = np.ascontiguousarray(points, dtype=np.float64).view(np.complex128).ravel()
    return (flat - complex(x, y)).view(np.float64).reshape(-1, 2)


def _lane_local(lane: Any, points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Vectorised ``lane.local_coordinates`` -> (longitudinal, lateral) arrays (m)."""
    if isinstance(lane, StraightLane):
        delta = _minus(points, lane.start)
        s = delta @ lane.direction
        lat = delta @ lane.direction_lateral
        if isinstance(lane, SineLane):
            lat = lat - lane.amplitude * np.sin(lane.pulsation * s + lane.phase)
        return s, lat
    if isinstance(lane, CircularLane):
        delta = _minus(points, lane.center)
        phi = np.arctan2(delta[:, 1], delta[:, 0])
        phi = lane.start_phase + wrap_angle(phi - lane.start_phase)
        r = np.hypot(delta[:, 0], delta[:, 1])
        return lane.direction * (phi - lane.start_phase) * lane.radius, lane.direction * (
            lane.radius - r
        )
    coords = np.array([lane.local_coordinates(p) for p in points], dtype=float).reshape(-1, 2)
    return coords[:, 0], coords[:, 1]


def road_edge_reflectors(
    road: Any, spacing: float, offset: float, jitter: float, rng: np.random.Generator
) -> FloatArray:
    """Stationary reflectors along the road edges of a highway-env road (world frame, m).

    Every lane side drawn with a line (striped or continuous; highway-env leaves the
    sides inside junctions undrawn) is sampled every ``spacing`` m at
    ``offset`` m beyond the lane edge, each point displaced by up to ``jitter`` m along and
    across the edge (uniform, from ``rng``); points that fall on any lane (within half the
    offset of its edge) are dropped, so shared or inner lines give none.

    Returns:
        ``(K, 2)`` positions in highway-env world coordinates (y down).
    """
    lanes = road.network.lanes_list()
    chunks = []
    for lane in lanes:
        length = float(lane.length)
        if not np.isfinite(length) or length <= 0.0:
            continue
        width = float(lane.width_at(0.0))
        n = max(int(np.floor(length / spacing)), 1)
        for side, sign in ((0, -1.0), (1, 1.0)):
            if lane.line_types is None or lane.line_types[side] not in _EDGE_TYPES:
                continue
            s = (np.arange(n) + 0.5) * (length / n)
            lat = np.full(n, sign * (width / 2.0 + offset))
            if jitter > 0.0:
                s = s + rng.uniform(-jitter, jitter, n)
                lat = lat + rng.uniform(-jitter, jitter, n)
            chunks.append(_lane_positions(lane, s, lat))
    if not chunks:
        return np.zeros((0, 2))
    points = np.concatenate(chunks)
    keep = np.ones(points.shape[0], dtype=bool)
    margin = 0.5 * offset
    for lane in lanes:
        s, lat = _lane_local(lane, points)
        width = float(lane.width_at(0.0))
        on_lane = (np.abs(lat) < width / 2.0 + margin) & (s >= 0.0) & (s <= lane.length)
        keep &= ~on_lane
    return points[keep]


def box_corners(centre: FloatArray, heading: FloatArray, length: FloatArray, width: FloatArray):
    """``(V, 4, 2)`` rectangle corners (highway-env's ``polygon`` order) in world frame."""
    c, s = np.cos(heading), np.sin(heading)
    local = np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5], [0.5, -0.5]])
    lx = local[None, :, 0] * length[:, None]
    ly = local[None, :, 1] * width[:, None]
    x = centre[:, None, 0] + c[:, None] * lx - s[:, None] * ly
    y = centre[:, None, 1] + s[:, None] * lx + c[:, None] * ly
    return np.stack([x, y], axis=-1)


def outline_offsets(length: FloatArray, width: FloatArray, count: int) -> FloatArray:
    """``(V, P, 2)`` body-frame offsets of ``count`` points spread evenly around each outline.

    Points sit at arc lengths ``(k + 1/2) * perimeter / count`` from the rear-left corner,
    so none lies exactly on a corner.
    """
    perimeter = 2.0 * (length + width)
    arc = (np.arange(count) + 0.5)[None, :] / count * perimeter[:, None]
    L = length[:, None]
    W = width[:, None]
    half_l, half_w = L / 2.0, W / 2.0
    x = np.where(
        arc < L,
        -half_l + arc,
        np.where(arc < L + W, half_l, np.where(arc < 2 * L + W, half_l - (arc - L - W), -half_l)),
    )
    y = np.where(
        arc < L,
        -half_w,
        np.where(
            arc < L + W,
            -half_w + (arc - L),
            np.where(arc < 2 * L + W, half_w, half_w - (arc - 2 * L - W)),
        ),
    )
    return np.stack([x, y], axis=-1)
