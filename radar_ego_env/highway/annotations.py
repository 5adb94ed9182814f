"""The annotations of the rendered frame: legend, read-out, scale bar, and their layout.

They adapt to the frame: :func:`draw_annotations` places them in the bands (or, failing
that, the corners) the road leaves free (:func:`road_pixels`, read from highway-env's lanes),
with a font that scales with the frame, and leaves out what fits nowhere. The colours are
shared with :mod:`radar_ego_env.highway.overlays`, which draws the detections and arrows.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "ANNOTATION_PARTS",
    "COMPACT_LEGEND",
    "EGO_COLOUR",
    "ESTIMATED_VELOCITY_COLOUR",
    "FOV_COLOUR",
    "LABEL_COLOURS",
    "LEGEND",
    "OUTLINE_COLOUR",
    "STATIONARY_COLOURS",
    "TRUE_VELOCITY_COLOUR",
    "draw_annotations",
    "draw_legend",
    "draw_readout",
    "draw_scale_bar",
    "road_pixels",
    "road_rows",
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


def draw_readout(
    surface: Any,
    title: str,
    rows: list[tuple[str, ...]],
    size: int = 18,
    corner: tuple[int, int] | None = None,
) -> None:
    """A small table in a box at pixel ``corner`` (top left; default the frame's bottom
    right): ``title`` on top, then ``rows`` of cells (the first left-aligned, the others
    right-aligned in columns)."""
    font = _font(size)
    row = size - 2
    columns = max(len(r) for r in rows)
    widths = [max(font.size(r[c])[0] for r in rows if c < len(r)) for c in range(columns)]
    width = max(12 + sum(widths) + 12 * (columns - 1), 12 + font.size(title)[0])
    height = 8 + row * (len(rows) + 1)
    x0 = surface.get_width() - width - 6
    y0 = surface.get_height() - height - 6
    if corner is not None:
        x0, y0 = corner
    _panel(surface, (x0, y0, width, height))
    _text(surface, title, (x0 + 6, y0 + 5), size)
    for i, cells in enumerate(rows):
        y, x = y0 + 5 + (i + 1) * row, x0 + 6
        for c, cell in enumerate(cells):
            offset = 0 if c == 0 else widths[c] - font.size(cell)[0]
            _text(surface, cell, (x + offset, y), size)
            x += widths[c] + 12


def draw_scale_bar(
    surface: Any,
    metres: float = 10.0,
    corner: tuple[int, int] = (6, 6),
    size: int = 18,
    box_height: int = 22,
) -> None:
    """A ``metres`` long scale bar with its length written beside it, in a box
    ``box_height`` px high at pixel ``corner`` (top left)."""
    import pygame

    length = surface.pix(metres)
    label = f"{metres:g} m"
    width = length + 26 + _font(size).size(label)[0]
    _panel(surface, (*corner, width, box_height))
    x0, y = corner[0] + 8, corner[1] + box_height - 8
    pygame.draw.line(surface, OUTLINE_COLOUR, (x0, y), (x0 + length, y), 3)
    for x in (x0, x0 + length):
        pygame.draw.line(surface, OUTLINE_COLOUR, (x, y - 7), (x, y + 2), 2)
    _text(surface, label, (x0 + length + 8, corner[1] + (box_height - size) // 2 + 2), size)


#: The parts of the annotation overlay (``ego_motion={"render_overlay": [...]}``).
ANNOTATION_PARTS = ("legend", "readout", "scale_bar")
_GAP = 6  # px between boxes and from the frame's edge
#: The one-line legend of small frames: marker, colour, short label.
COMPACT_LEGEND: tuple[tuple[str, tuple[int, int, int], str], ...] = (
    ("car", EGO_COLOUR, "ego"),
    ("dot", STATIONARY_COLOURS[1], "used"),
    ("dot", STATIONARY_COLOURS[0], "rejected"),
    ("arrow", TRUE_VELOCITY_COLOUR, "true v"),
    ("arrow", ESTIMATED_VELOCITY_COLOUR, "radar v"),
    ("line", FOV_COLOUR, "field of view"),
)


def road_pixels(env: Any, samples: int = 48) -> NDArray[np.int_]:
    """``(N, 2)`` pixel positions (x, y) on the frame covered by the road's lanes.

    Every lane is sampled across the frame's width around the ego at five lateral offsets
    from edge to edge (highway-env lanes: ``local_coordinates``, ``position``,
    ``width_at``); points off the frame's columns are dropped, rows are kept as they are.
    """
    base = env.unwrapped
    surface = base.viewer.sim_surface
    width = surface.get_width()
    span = width / float(surface.scaling)  # m of world across the frame
    ego = np.asarray(base.vehicle.position, float)
    points: list[tuple[int, int]] = []
    for lane in base.road.network.lanes_list():
        along, _ = lane.local_coordinates(ego)
        for s in np.linspace(along - span, along + span, samples):
            if not 0.0 <= s <= float(lane.length):
                continue
            half = float(lane.width_at(s)) / 2
            for lateral in np.linspace(-half, half, 5):
                x, y = surface.vec2pix(lane.position(s, lateral))
                if 0 <= x < width:
                    points.append((int(x), int(y)))
    return np.array(points, dtype=int).reshape(-1, 2)


def road_rows(env: Any) -> tuple[int, int] | None:
    """Pixel rows ``(top, bottom)`` the road covers on the frame, None if it does not show."""
    height = env.unwrapped.viewer.sim_surface.get_height()
    rows = road_pixels(env)[:, 1]
    if rows.size == 0 or rows.max() < 0 or rows.min() >= height:
        return None
    return max(0, int(rows.min())), min(height, int(rows.max()))


def _corner_layout(
    surface: Any,
    parts: tuple[str, ...],
    road: NDArray[np.int_],
    size: int,
    rows: list[tuple[str, ...]],
    line: str,
) -> dict[str, tuple[int, int, int, int, bool]]:
    """Where no band beside the road is free (a roundabout): each part, as a box or else as
    one line, in a corner of the frame that holds no road pixel, the read-out first; parts
    that fit nowhere are left out. Returns ``{part: (x, y, width, height, compact)}``."""
    width, height = surface.get_width(), surface.get_height()
    placed: dict[str, tuple[int, int, int, int, bool]] = {}
    for part in sorted(parts, key=("readout", "legend", "scale_bar").index):
        for compact in (False, True):
            w, h = _part_size(surface, part, compact, size, rows, line)
            for x, y in ((width - w - _GAP, height - h - _GAP), (_GAP, height - h - _GAP),
                         (width - w - _GAP, _GAP), (_GAP, _GAP)):  # fmt: skip
                inside = (road[:, 0] >= x - 2) & (road[:, 0] <= x + w + 2)
                inside &= (road[:, 1] >= y - 2) & (road[:, 1] <= y + h + 2)
                taken = any(x < a + c and a < x + w and y < b + d and b < y + h
                            for a, b, c, d, _ in placed.values())  # fmt: skip
                if x >= 0 and y >= 0 and not inside.any() and not taken:
                    placed[part] = (x, y, w, h, compact)
                    break
            if part in placed:
                break
    return placed


def _readout_rows(
    truth: NDArray[np.float64], estimate: NDArray[np.float64]
) -> list[tuple[str, ...]]:
    rows = [("", "true", "radar", "")]
    for name, unit, i, spec in (
        ("speed vx", "m/s", 1, ".2f"),
        ("lateral speed vy", "m/s", 2, ".2f"),
        ("yaw rate", "rad/s", 0, ".3f"),
    ):
        rows.append((name, f"{truth[i] + 0.0:{spec}}", f"{estimate[i] + 0.0:{spec}}", unit))
    return rows


def _readout_line(time: float, truth: NDArray[np.float64], estimate: NDArray[np.float64]) -> str:
    return (
        f"t {time:.1f} s   true | radar:   vx {truth[1] + 0.0:.2f} | {estimate[1] + 0.0:.2f} m/s"
        f"   vy {truth[2] + 0.0:.2f} | {estimate[2] + 0.0:.2f} m/s"
        f"   yaw rate {truth[0] + 0.0:.3f} | {estimate[0] + 0.0:.3f} rad/s"
    )


def _marker(
    surface: Any, marker: str, colour: tuple[int, int, int], x0: int, y: int, w: int
) -> None:
    """A legend marker ``w`` px wide starting at ``x0``, centred on row ``y``."""
    import pygame

    if marker == "dot":
        pygame.draw.circle(surface, OUTLINE_COLOUR, (x0 + w // 2, y), POINT_RADIUS_PX + 1)
        pygame.draw.circle(surface, colour, (x0 + w // 2, y), POINT_RADIUS_PX)
    elif marker == "car":
        pygame.draw.rect(surface, colour, (x0 + 2, y - 4, w - 4, 9))
        pygame.draw.rect(surface, OUTLINE_COLOUR, (x0 + 2, y - 4, w - 4, 9), 1)
    elif marker == "arrow":
        pygame.draw.line(surface, colour, (x0, y), (x0 + w - 8, y), 3)
        pygame.draw.polygon(
            surface, colour, [(x0 + w, y), (x0 + w - 8, y - 4), (x0 + w - 8, y + 4)]
        )
    else:
        pygame.draw.line(surface, colour, (x0, y), (x0 + w, y), 2)


def _compact_legend(
    surface: Any, corner: tuple[int, int], size: int, draw: bool = True
) -> tuple[int, int]:
    """The one-line legend at ``corner``; returns its (width, height) in px."""
    font = _font(size)
    marker_w = max(14, size)
    width = 6 + sum(marker_w + 4 + font.size(label)[0] + 10 for _, _, label in COMPACT_LEGEND)
    height = size + 4
    if draw:
        _panel(surface, (*corner, width, height))
        x, y = corner[0] + 6, corner[1] + height // 2
        for marker, colour, label in COMPACT_LEGEND:
            _marker(surface, marker, colour, x, y, marker_w)
            x += marker_w + 4
            x += _text(surface, label, (x, corner[1] + 3), size) + 10
    return width, height


def _part_size(
    surface: Any, part: str, compact: bool, size: int, rows: list[tuple[str, ...]], line: str
) -> tuple[int, int]:
    font = _font(size)
    row = size - 2
    if part == "legend":
        if compact:
            return _compact_legend(surface, (0, 0), size, draw=False)
        return 12 + 34 + max(font.size(label)[0] for _, _, label in LEGEND), 8 + row * len(LEGEND)
    if part == "readout":
        if compact:
            return 12 + font.size(line)[0], size + 4
        columns = max(len(r) for r in rows)
        widths = [max(font.size(r[c])[0] for r in rows if c < len(r)) for c in range(columns)]
        return max(
            12 + sum(widths) + 12 * (columns - 1), 12 + font.size("time 000.0 s")[0]
        ), 8 + row * (len(rows) + 1)
    length = surface.pix(10.0)
    return length + 26 + font.size("10 m")[0], max(size + 4, 16)


def _layout(
    surface: Any,
    parts: tuple[str, ...],
    bands: dict[str, int],
    compact: bool,
    size: int,
    rows: list[tuple[str, ...]],
    line: str,
) -> dict[str, tuple[int, int, int, int]] | None:
    """Place the parts in the free bands (bottom first), left to right in rows that stack
    away from the frame's edge. Returns ``{part: (x, y, width, height)}`` in px, or None if
    one does not fit."""
    width, height = surface.get_width(), surface.get_height()
    lines: dict[str, list[list[Any]]] = {band: [] for band in bands}  # [used, height, parts]
    sizes = {p: _part_size(surface, p, compact, size, rows, line) for p in parts}
    for part in parts:
        w, h = sizes[part]
        for band, free in bands.items():
            stacked = sum(r[1] + _GAP for r in lines[band])
            row = next((r for r in lines[band] if r[0] + w + _GAP <= width
                        and stacked - r[1] + max(r[1], h) + _GAP <= free), None)  # fmt: skip
            if row is not None:
                row[0] += w + _GAP
                row[1] = max(row[1], h)
                row[2].append(part)
                break
            if w + 2 * _GAP <= width and stacked + h + 2 * _GAP <= free:
                lines[band].append([_GAP + w + _GAP, h, [part]])
                break
        else:
            return None
    placed: dict[str, tuple[int, int, int, int]] = {}
    for band, band_rows in lines.items():
        offset = _GAP
        for _used, row_height, row_parts in band_rows:
            x = _GAP
            for i, part in enumerate(row_parts):
                w, h = sizes[part]
                if i == len(row_parts) - 1 and part == "readout":
                    x = width - w - _GAP  # the read-out sits at the right
                y = height - offset - h if band == "bottom" else offset + row_height - h
                placed[part] = (x, y, w, h)
                x += w + _GAP
            offset += row_height + _GAP
    return placed


def draw_annotations(
    env: Any,
    time: float,
    truth: NDArray[np.float64],
    estimate: NDArray[np.float64],
    parts: tuple[str, ...] = ANNOTATION_PARTS,
) -> None:
    """Legend, time and numbers (true vs estimated speed, lateral speed, yaw rate) and a
    10 m scale bar, in the bands of the frame the road leaves free (:func:`road_rows`).

    The layout adapts to the frame: boxes with a font of up to 18 px (less on frames
    smaller than 960 x 320) down to 12 px while they fit
    beside the road (bottom band first, then the top one), else one line each (16 px down to
    10 px; at highway-env's default 600 x 150), else one line each in the corners the road
    leaves free (a roundabout), leaving out what fits nowhere: the road and the cars stay
    visible. ``parts``: any of :data:`ANNOTATION_PARTS`.
    """
    parts = tuple(p for p in ANNOTATION_PARTS if p in parts)
    if not parts:
        return
    surface = env.unwrapped.viewer.sim_surface
    height = surface.get_height()
    road = road_rows(env)
    bands = (
        {"bottom": height, "top": 0}
        if road is None
        else {"bottom": height - road[1], "top": road[0]}
    )
    rows, line = _readout_rows(truth, estimate), _readout_line(time, truth, estimate)
    order = tuple(p for p in ("legend", "scale_bar", "readout") if p in parts)
    layout = None
    # the largest font: 18 px on frames of 960 x 320 and more, smaller on smaller ones
    largest = int(np.clip(round(min(surface.get_width() / 53, height / 17.8)), 12, 18))
    for compact, sizes in ((False, range(largest, 11, -1)), (True, range(16, 9, -1))):
        for size in sizes:
            layout = _layout(surface, order, bands, compact, size, rows, line)
            if layout is not None:
                break
        if layout is not None:
            break
    if layout is None:  # in the corners free of road, as boxes or one line; those that fit
        size = 12
        placed = _corner_layout(surface, order, road_pixels(env), size, rows, line)
    else:
        placed = {part: (*box, compact) for part, box in layout.items()}
    for part, (x, y, w, h, part_compact) in placed.items():
        if part == "legend":
            if part_compact:
                _compact_legend(surface, (x, y), size)
            else:
                draw_legend(surface, (x, y), size)
        elif part == "scale_bar":
            draw_scale_bar(surface, 10.0, (x, y), size, box_height=h)
        elif part_compact:
            _panel(surface, (x, y, w, h))
            _text(surface, line, (x + 6, y + 3), size)
        else:
            draw_readout(surface, f"time {time:.1f} s", rows, size, corner=(x, y))
