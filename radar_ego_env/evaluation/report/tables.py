"""Plain-text and Markdown tables of results: the one place that formats numbers for people.

Example:
    >>> from radar_ego_env.evaluation.report.tables import format_number, text_table
    >>> print(text_table(["metric", "value"], [["nees", format_number(2.9871, ".2f")],
    ...                                        ["drift", format_number(float("nan"), ".2f")]]))
    metric  value
    nees     2.99
    drift     n/a
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

__all__ = ["comparison_rows", "comparison_table", "format_number", "markdown_table", "text_table"]

MISSING = "n/a"
"""What a missing or non-finite number prints as."""


def format_number(value: Any, spec: str = ".4g") -> str:
    """``format(value, spec)``, or :data:`MISSING` for ``None`` and non-finite floats."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return MISSING
    try:
        if not math.isfinite(float(value)):
            return MISSING
    except (TypeError, ValueError):
        return str(value)
    return format(value, spec)


def text_table(
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    widths: Sequence[int] | None = None,
    left: int = 1,
) -> str:
    """A fixed-width table: the first ``left`` columns left-aligned, the others right-aligned.

    Args:
        header: column titles (empty: no title line).
        rows: cells as strings (use :func:`format_number`).
        widths: column widths (default: the widest cell plus two spaces between columns).
        left: how many leading columns are left-aligned (labels).
    """
    table = [header, *rows] if header else list(rows)
    columns = len(table[0]) if table else 0
    if widths is None:
        widths = [
            max(len(str(r[c])) for r in table) + (2 if c < columns - 1 else 0)
            for c in range(columns)
        ]

    def line(cells: Sequence[str]) -> str:
        out = []
        for c, cell in enumerate(cells):
            if c < left:
                out.append(f"{cell!s:<{widths[c]}}")
            else:
                out.append(f"{cell!s:>{widths[c]}}")
        return "".join(out).rstrip()

    return "\n".join(line(r) for r in table)


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A GitHub Markdown table as lines (first column left-aligned, the others right)."""
    lines = ["| " + " | ".join(header) + " |"]
    lines.append("|" + "|".join([":---"] + ["---:"] * (len(header) - 1)) + "|")
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return lines


#: Driving metrics of the comparison table and their number formats.
DRIVING_ROWS: tuple[tuple[str, str], ...] = (
    ("episode_return", ".3f"),
    ("collision_rate", ".2f"),
    ("mean_speed", ".2f"),
    ("lateral_error_rms", ".4f"),
    ("lane_departures", ".2f"),
    ("offroad_fraction", ".3f"),
    ("speed_error_rms", ".3f"),
    ("steering_rms", ".4f"),
    ("acceleration_rms", ".3f"),
    ("time_gap_violations", ".2f"),
)
#: Estimation metrics (radar run only) and their formats.
RADAR_ROWS: tuple[tuple[str, str], ...] = (
    ("yaw_rate_rmse", ".5f"),
    ("vx_rmse", ".4f"),
    ("vy_rmse", ".4f"),
    ("nees", ".2f"),
    ("stationary_precision", ".4f"),
    ("stationary_recall", ".4f"),
    ("drift_percent", ".3f"),
    ("valid_fraction", ".4f"),
    ("cycles", "d"),
)


def _delta_cells(delta: dict[str, Any] | None, spec: str) -> list[str]:
    if not delta:
        return ["", ""]
    low, high = (delta.get("ci95") or [None, None])[:2]
    mean = delta.get("mean")
    sign = "+" + spec if spec != "d" else spec
    cell = f"{format_number(mean, sign)} [{format_number(low, sign)}, {format_number(high, sign)}]"
    return [cell, str(delta.get("verdict", ""))]


def comparison_rows(metrics: dict[str, dict[str, Any]]) -> list[list[str]]:
    """Rows ``[metric, truth, radar, delta [95 % CI], verdict]`` of an evaluation summary."""
    truth, radar = metrics["truth"], metrics["radar"]
    deltas = metrics.get("delta") or {}
    rows = [
        [
            key,
            format_number(truth.get(key), spec),
            format_number(radar.get(key), spec),
            *_delta_cells(deltas.get(key), spec),
        ]
        for key, spec in DRIVING_ROWS
        if key in truth or key in radar
    ]
    rows += [
        ["  " + key, "", format_number(radar.get(key), spec), "", ""] for key, spec in RADAR_ROWS
    ]
    return rows


def comparison_table(metrics: dict[str, dict[str, Any]]) -> str:
    """The plain-text table ``radar-ego evaluate`` prints: truth, radar, the paired
    difference radar - truth with its 95 % CI and the verdict (``metrics["delta"]``)."""
    header = ["metric", "truth", "radar", "radar - truth [95% CI]", "verdict"]
    table = text_table(header, comparison_rows(metrics), widths=[24, 10, 10, 32, 14])
    pose = metrics["radar"].get("drift_pose")
    return table + (f"\n(drift of the {pose.replace('_', ' ')} pose)" if pose else "")
