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

from radar_ego_env.highway.vehicle import (
    rear_axle_distance,
    rear_axle_from_centre_iso,
    rear_axle_position_hw,
)

__all__ = [
    "LABEL_COLOURS",
    "LEGEND",
    "STATIONARY_COLOURS",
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
    "vehicle_to_world",
]

#: Colours (RGB) by the simulator's label: 0 stationary, 1 moving object, 2 clutter.
LABEL_COLOURS: tuple[tuple[int, int, int], ...] = ((40, 170, 60), (230, 120, 20), (150, 150, 150))
#: Colours by the estimator's label: index 0 not stationary (outlier), 1 stationary (inlier).
STATIONARY_COLOURS: tuple[tuple[int, int, int], ...] = ((220, 30, 30), (30, 160, 60))
FOV_COLOUR = (80, 140, 230)
TRUE_VELOCITY_COLOUR = (20, 60, 220)
ESTIMATED_VELOCITY_COLOUR = (220, 20, 200)
OUTLINE_COLOUR = (20, 20, 20)
TEXT_COLOUR = (20, 20, 20)
PANEL_COLOUR = (250, 250, 250, 215)  # RGBA: a light, slightly transparent box
POINT_RADIUS_PX = 4
ARROW_WIDTH_PX = 4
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


# ------------------------------------------------------------------ annotations

_FONTS: dict[int, Any] = {}


def _font(size: int) -> Any:
    import pygame

    if not pygame.font.get_init():
        pygame.font.init()
    font = _FONTS.get(size)
    try:
        font.size("x")  # highway-env's env.close() quits pygame: cached fonts then die
    except (AttributeError, pygame.error):
        font = _FONTS[size] = pygame.font.Font(None, size)
    return font


def _panel(surface: Any, rect: tuple[int, int, int, int]) -> None:
    import pygame

    box = pygame.Surface(rect[2:], pygame.SRCALPHA)
    box.fill(PANEL_COLOUR)
    surface.blit(box, rect[:2])
    pygame.draw.rect(surface, OUTLINE_COLOUR, rect, 1)


def _text(surface: Any, text: str, position: tuple[int, int], size: int = 18) -> int:
    """Blit ``text``; returns its width in px."""
    image = _font(size).render(text, True, TEXT_COLOUR)
    surface.blit(image, position)
    return int(image.get_width())


EGO_COLOUR = (50, 200, 0)  # highway-env's VehicleGraphics.EGO_COLOR
LEGEND: tuple[tuple[str, tuple[int, int, int], str], ...] = (
    ("car", EGO_COLOUR, "ego vehicle, carrying the radars"),
    ("dot", STATIONARY_COLOURS[1], "detection used (stationary)"),
    ("dot", STATIONARY_COLOURS[0], "detection rejected (moving, clutter)"),
    ("arrow", TRUE_VELOCITY_COLOUR, "true velocity (1 s of travel)"),
    ("arrow", ESTIMATED_VELOCITY_COLOUR, "radar estimate of the velocity"),
    ("line", FOV_COLOUR, "radar field of view"),
)
"""The legend's entries: marker, colour, label."""


def draw_legend(surface: Any, corner: tuple[int, int] = (6, 6), size: int = 18) -> None:
    """A legend box of :data:`LEGEND` at pixel ``corner`` (top left) of the frame."""
    import pygame

    row = size - 2
    width = 12 + 34 + max(_font(size).size(label)[0] for _, _, label in LEGEND)
    x0, y0 = corner
    _panel(surface, (x0, y0, width, 8 + row * len(LEGEND)))
    for i, (marker, colour, label) in enumerate(LEGEND):
        y = y0 + 4 + i * row + row // 2
        if marker == "dot":
            pygame.draw.circle(surface, OUTLINE_COLOUR, (x0 + 20, y), POINT_RADIUS_PX + 1)
            pygame.draw.circle(surface, colour, (x0 + 20, y), POINT_RADIUS_PX)
        elif marker == "car":
            pygame.draw.rect(surface, colour, (x0 + 8, y - 4, 26, 9))
            pygame.draw.rect(surface, OUTLINE_COLOUR, (x0 + 8, y - 4, 26, 9), 1)
        elif marker == "arrow":
            pygame.draw.line(surface, colour, (x0 + 6, y), (x0 + 28, y), ARROW_WIDTH_PX)
            pygame.draw.polygon(surface, colour, [(x0 + 36, y), (x0 + 27, y - 5), (x0 + 27, y + 5)])
        else:
            pygame.draw.line(surface, colour, (x0 + 6, y), (x0 + 34, y), 2)
        _text(surface, label, (x0 + 42, y - row // 2 + 3), size)


def draw_readout(surface: Any, title: str, rows: list[tuple[str, ...]], size: int = 18) -> None:
    """A small table in a box at the bottom right of the frame: ``title`` on top, then
    ``rows`` of cells (the first left-aligned, the others right-aligned in columns)."""
    font = _font(size)
    row = size - 2
    columns = max(len(r) for r in rows)
    widths = [max(font.size(r[c])[0] for r in rows if c < len(r)) for c in range(columns)]
    width = max(12 + sum(widths) + 12 * (columns - 1), 12 + font.size(title)[0])
    height = 8 + row * (len(rows) + 1)
    x0 = surface.get_width() - width - 6
    y0 = surface.get_height() - height - 6
    _panel(surface, (x0, y0, width, height))
    _text(surface, title, (x0 + 6, y0 + 5), size)
    for i, cells in enumerate(rows):
        y, x = y0 + 5 + (i + 1) * row, x0 + 6
        for c, cell in enumerate(cells):
            offset = 0 if c == 0 else widths[c] - font.size(cell)[0]
            _text(surface, cell, (x + offset, y), size)
            x += widths[c] + 12


def draw_scale_bar(
    surface: Any, metres: float = 10.0, corner: tuple[int, int] = (6, 6), size: int = 18
) -> None:
    """A ``metres`` long scale bar with its length written beside it, in a box at pixel
    ``corner`` (top left)."""
    import pygame

    length = surface.pix(metres)
    label = f"{metres:g} m"
    width = length + 26 + _font(size).size(label)[0]
    _panel(surface, (*corner, width, 22))
    x0, y = corner[0] + 8, corner[1] + 14
    pygame.draw.line(surface, OUTLINE_COLOUR, (x0, y), (x0 + length, y), 3)
    for x in (x0, x0 + length):
        pygame.draw.line(surface, OUTLINE_COLOUR, (x, y - 7), (x, y + 2), 2)
    _text(surface, label, (x0 + length + 8, y - 10), size)


def draw_annotations(
    env: Any, time: float, truth: NDArray[np.float64], estimate: NDArray[np.float64]
) -> None:
    """Legend, time and numbers (true vs estimated speed, lateral speed, yaw rate) and a
    scale bar: what a frame needs to be read without the README. They sit in the bottom
    corners (legend, scale bar at its right) and the bottom right, off the road."""
    surface = env.unwrapped.viewer.sim_surface
    size = 18
    legend_height = 8 + (size - 2) * len(LEGEND)
    draw_legend(surface, (6, surface.get_height() - legend_height - 6), size)
    legend_width = 12 + 34 + max(_font(size).size(label)[0] for _, _, label in LEGEND)
    draw_scale_bar(surface, 10.0, (legend_width + 14, surface.get_height() - 28), size)
    rows = [("", "true", "radar", "")]
    for name, unit, i, spec in (
        ("speed vx", "m/s", 1, ".2f"),
        ("lateral speed vy", "m/s", 2, ".2f"),
        ("yaw rate", "rad/s", 0, ".3f"),
    ):
        rows.append((name, f"{truth[i] + 0.0:{spec}}", f"{estimate[i] + 0.0:{spec}}", unit))
    draw_readout(surface, f"time {time:.1f} s", rows, size)
