"""Overlays drawn on highway-env's viewer: radar detections, fields of view, velocities.

Geometry: a detection of radar ``j`` at sensor azimuth ``theta_s`` (rad) and range ``r`` (m)
lies at ``(x_j + r cos(theta), y_j + r sin(theta))`` in the ISO vehicle frame (origin at the
rear axle, ``theta = yaw_j + theta_s``); highway-env's world has y down, so the vehicle's left
axis in world coordinates is ``(sin h, -cos h)`` for heading ``h``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.highway.annotations import (
    ANNOTATION_PARTS,
    ARROW_WIDTH_PX,
    COMPACT_LEGEND,
    EGO_COLOUR,
    ESTIMATED_VELOCITY_COLOUR,
    FOV_COLOUR,
    LABEL_COLOURS,
    LEGEND,
    OUTLINE_COLOUR,
    POINT_RADIUS_PX,
    STATIONARY_COLOURS,
    TRUE_VELOCITY_COLOUR,
    draw_annotations,
    draw_legend,
    draw_readout,
    draw_scale_bar,
    road_pixels,
    road_rows,
)
from radar_ego_env.highway.vehicle import (
    rear_axle_distance,
    rear_axle_from_centre_iso,
    rear_axle_position_hw,
)

__all__ = [
    "ANNOTATION_PARTS",
    "ARROW_WIDTH_PX",
    "COMPACT_LEGEND",
    "EGO_COLOUR",
    "ESTIMATED_VELOCITY_COLOUR",
    "FOV_COLOUR",
    "LABEL_COLOURS",
    "LEGEND",
    "OUTLINE_COLOUR",
    "STATIONARY_COLOURS",
    "TRUE_VELOCITY_COLOUR",
    "can_draw",
    "draw_annotations",
    "draw_estimate",
    "draw_fields_of_view",
    "draw_legend",
    "draw_points",
    "draw_radar",
    "draw_readout",
    "draw_scale_bar",
    "draw_velocity",
    "rear_axle_pose",
    "refresh_frame",
    "road_pixels",
    "road_rows",
    "vehicle_to_world",
]

#: The arrows run beside each other, this far (m) left (truth) and right (estimate) of
#: the ego's centre line, from its front bumper: both visible, the car not covered.
ARROW_OFFSET_M = 0.55


def rear_axle_pose(vehicle: Any) -> tuple[NDArray[np.float64], float]:
    """World position (m, highway-env axes) of the rear axle and the heading (rad)."""
    x, y, _, _ = rear_axle_position_hw(vehicle)
    return np.array([x, y]), float(vehicle.heading)


def vehicle_to_world(
    points: NDArray[np.float64], origin: NDArray[np.float64], heading: float
) -> NDArray[np.float64]:
    """Map ``(N, 2)`` ISO vehicle-frame points (m) to highway-env world coordinates (m)."""
    c, s = np.cos(heading), np.sin(heading)
    px, py = points[:, 0], points[:, 1]
    return np.stack([origin[0] + px * c + py * s, origin[1] + px * s - py * c], axis=-1)


def detection_points(
    sensor: NDArray[np.int_],
    azimuth: NDArray[np.float64],
    rng: NDArray[np.float64],
    mounts: NDArray[np.float64],
) -> NDArray[np.float64]:
    """ISO vehicle-frame positions ``(N, 2)`` (m) of detections (vectorised)."""
    mount = mounts[np.asarray(sensor, int)]
    theta = mount[:, 2] + azimuth
    return np.stack([mount[:, 0] + rng * np.cos(theta), mount[:, 1] + rng * np.sin(theta)], axis=-1)


def draw_points(
    surface: Any,
    world_points: NDArray[np.float64],
    colour_index: NDArray[np.int_],
    palette: tuple[tuple[int, int, int], ...],
    radius_m: float = 0.5,
) -> None:
    """Draw world points as filled circles coloured ``palette[colour_index]``, with a dark
    rim so they stand out on the road and the grass (at least 4 px in radius)."""
    import pygame

    radius = max(POINT_RADIUS_PX, surface.pix(radius_m))
    for point, index in zip(world_points, colour_index, strict=True):
        centre = surface.vec2pix(point)
        pygame.draw.circle(surface, OUTLINE_COLOUR, centre, radius + 1)
        pygame.draw.circle(surface, palette[int(index)], centre, radius)


def draw_fields_of_view(
    surface: Any,
    vehicle: Any,
    mounts: NDArray[np.float64],
    fov: float,
    max_range: float,
    n_arc: int = 12,
) -> None:
    """Outline every radar's field of view (half-angle ``fov``, rad) out to ``max_range`` m."""
    import pygame

    origin, heading = rear_axle_pose(vehicle)
    half = float(fov)
    for x, y, yaw in np.asarray(mounts, float):
        angles = yaw + np.linspace(-half, half, n_arc)
        arc = np.stack([x + max_range * np.cos(angles), y + max_range * np.sin(angles)], -1)
        outline = np.vstack([[x, y], arc, [x, y]])
        pixels = [surface.vec2pix(p) for p in vehicle_to_world(outline, origin, heading)]
        pygame.draw.lines(surface, FOV_COLOUR, False, pixels, 1)


def draw_velocity(
    surface: Any,
    vehicle: Any,
    state: NDArray[np.float64],
    colour: tuple[int, int, int],
    seconds: float = 1.0,
    width: int = ARROW_WIDTH_PX,
    offset: float = 0.0,
) -> None:
    """Draw the rear-axle velocity of ``state`` = (yaw_rate, vx, vy) (ISO) as an arrow.

    The arrow starts at the ego's front bumper, ``offset`` m to its left (ISO y; negative:
    right), spans the distance covered in ``seconds`` and ends in an arrowhead.
    """
    import pygame

    if not np.all(np.isfinite(state)):
        return
    origin, heading = rear_axle_pose(vehicle)
    front = float(vehicle.LENGTH) / 2 + rear_axle_offset(vehicle)
    start_v = np.array([front, offset])
    tip_v = start_v + np.array([state[1], state[2]]) * seconds
    length = float(np.hypot(*(tip_v - start_v)))
    if length <= 0:
        return
    direction = (tip_v - start_v) / length
    normal = np.array([-direction[1], direction[0]])
    head = min(2.5, 0.5 * length)  # m
    base = tip_v - direction * head
    wing = 0.7  # m, half the arrowhead's width
    shaft = np.array([start_v, base])
    triangle = np.array([tip_v, base + normal * wing, base - normal * wing])
    world = vehicle_to_world(np.vstack([shaft, triangle]), origin, heading)
    pixels = [surface.vec2pix(p) for p in world]
    pygame.draw.line(surface, OUTLINE_COLOUR, pixels[0], pixels[1], width + 2)
    pygame.draw.line(surface, colour, pixels[0], pixels[1], width)
    pygame.draw.polygon(surface, colour, pixels[2:])
    pygame.draw.polygon(surface, OUTLINE_COLOUR, pixels[2:], 1)


def rear_axle_offset(vehicle: Any) -> float:
    """Distance (m) from the rear axle forward to the body centre."""
    origin, _ = rear_axle_pose(vehicle)
    return float(np.hypot(*(np.asarray(vehicle.position, float) - origin)))


def refresh_frame(env: Any) -> NDArray[np.uint8] | None:
    """After drawing on ``viewer.sim_surface``: return the new frame, or show it (human)."""
    env = env.unwrapped
    viewer = env.viewer
    if viewer is None:
        return None
    if env.render_mode == "rgb_array":
        return viewer.get_image()
    if env.render_mode == "human" and not viewer.offscreen:
        import pygame

        viewer.screen.blit(viewer.sim_surface, (0, 0))
        pygame.display.flip()
    return None


def can_draw(env: Any) -> bool:
    """Whether ``env`` has a viewer and an ego vehicle to draw on (after a render)."""
    base = env.unwrapped
    return base.viewer is not None and base.vehicle is not None


def draw_radar(
    env: Any,
    cycle: Any,
    mounts: NDArray[np.float64],
    fov: float,
    max_range: float,
    labels: NDArray[np.int8] | None = None,
) -> None:
    """Draw the fields of view and one cycle's detections, coloured by the simulator's
    ``labels`` (the cycle's truth) when given."""
    base = env.unwrapped
    draw_fields_of_view(base.viewer.sim_surface, base.vehicle, mounts, fov, max_range)
    draw_detections(env, cycle, mounts, labels=labels)


def draw_detections(
    env: Any,
    cycle: Any,
    mounts: NDArray[np.float64],
    stationary: NDArray[np.bool_] | None = None,
    centre_pose_iso: NDArray[np.float64] | None = None,
    labels: NDArray[np.int8] | None = None,
) -> None:
    """Draw one cycle's detections: by the estimator's ``stationary`` mask when given (green
    inlier, red outlier), else by the simulator's ``labels`` (0 stationary, 1 moving,
    2 clutter; all as stationary without).

    ``centre_pose_iso``: the ego's body-centre pose ``(x, y, yaw)`` (ISO world) when the
    cycle was taken (``info["radar"]["truth"][c].pose``; an unsynchronised cycle is up to a
    radar period older than the frame); default the vehicle's pose now."""
    base = env.unwrapped
    points = detection_points(cycle.sensor, cycle.azimuth, cycle.range, mounts)
    if centre_pose_iso is None:
        origin, heading = rear_axle_pose(base.vehicle)
    else:
        x, y_iso, yaw = (float(v) for v in centre_pose_iso)
        ox, oy, _, _ = rear_axle_from_centre_iso(x, y_iso, yaw, rear_axle_distance(base.vehicle))
        origin, heading = np.array([ox, oy]), -yaw  # highway-env's axes: y down
    world = vehicle_to_world(points, origin, heading)
    surface = base.viewer.sim_surface
    if stationary is not None and len(stationary) == len(world):
        draw_points(surface, world, np.asarray(stationary, int), STATIONARY_COLOURS)
    else:
        kinds = np.zeros(len(world), int) if labels is None else np.asarray(labels, int)
        draw_points(surface, world, np.clip(kinds, 0, 2), LABEL_COLOURS)


def draw_estimate(env: Any, truth: NDArray[np.float64], estimate: NDArray[np.float64]) -> None:
    """Draw the true (blue) and estimated (magenta) rear-axle velocity as arrows side by
    side in front of the ego: truth on its left, the estimate on its right."""
    base = env.unwrapped
    surface = base.viewer.sim_surface
    draw_velocity(surface, base.vehicle, truth, TRUE_VELOCITY_COLOUR, offset=ARROW_OFFSET_M)
    draw_velocity(
        surface, base.vehicle, estimate, ESTIMATED_VELOCITY_COLOUR, offset=-ARROW_OFFSET_M
    )
