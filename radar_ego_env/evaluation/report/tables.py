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

__all__ = [
    "comparison_rows",
    "comparison_table",
    "format_number",
    "markdown_table",
    "multi_agent_comparison_table",
    "text_table",
]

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
    ("offroad_rate", ".2f"),
    ("catastrophic_rate", ".2f"),
    ("mean_speed", ".2f"),
    ("lateral_error_rms", ".4f"),
    ("centring_error_rms", ".4f"),
    ("tracking_error_rms", ".4f"),
    ("lane_change_overshoot", ".4f"),
    ("lane_departures", ".2f"),
    ("offroad_fraction", ".3f"),
    ("lateral_acceleration_rms", ".3f"),
    ("lateral_jerk_rms", ".3f"),
    ("speed_error_rms", ".3f"),
    ("steering_rms", ".4f"),
    ("acceleration_rms", ".3f"),
    ("time_gap_error_rms", ".3f"),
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


def _margin_cell(entry: dict[str, Any] | None) -> str:
    if not entry or "margin" not in entry:
        return ""
    return f"{format_number(entry['margin'], '.3g')}/{format_number(entry['materiality'], '.3g')}"


def comparison_rows(metrics: dict[str, dict[str, Any]]) -> list[list[str]]:
    """Rows ``[metric, margin/materiality, truth, radar, (blind,) delta [95 % CI], verdict,
    (value [95 % CI], value verdict)]`` of an evaluation summary."""
    truth, radar, blind = metrics["truth"], metrics["radar"], metrics.get("blind")
    deltas = metrics.get("delta") or {}
    values = metrics.get("value") or {}
    rows = []
    for key, spec in DRIVING_ROWS:
        if key not in truth and key not in radar:
            continue
        row = [key, _margin_cell(deltas.get(key)), format_number(truth.get(key), spec)]
        row.append(format_number(radar.get(key), spec))
        if blind is not None:
            row.append(format_number(blind.get(key), spec))
        row += _delta_cells(deltas.get(key), spec)
        if blind is not None:
            row += _delta_cells(values.get(key), spec)
        rows.append(row)
    width = len(rows[0]) if rows else 5
    for key, spec in RADAR_ROWS:
        row = ["  " + key, "", "", format_number(radar.get(key), spec)]
        rows.append(row + [""] * (width - len(row)))
    return rows


def comparison_table(metrics: dict[str, dict[str, Any]]) -> str:
    """The plain-text table ``radar-ego evaluate`` prints: truth, radar (and blind), the
    paired difference radar - truth with its 95 % CI and verdict (``metrics["delta"]``),
    blind - radar (``metrics["value"]``), then the overall verdict, the catastrophic
    episodes per arm and the worst episodes."""
    blind = "blind" in metrics
    header = ["metric", "margin/mat.", "truth", "radar"] + (["blind"] if blind else [])
    header += ["radar - truth [95% CI]", "verdict"]
    widths = [26, 13, 10, 10] + ([10] if blind else []) + [32, 14]
    if blind:
        header += ["blind - radar [95% CI]", "value"]
        widths += [32, 14]
    table = text_table(header, comparison_rows(metrics), widths=widths)
    lines = [table]
    pose = metrics["radar"].get("drift_pose")
    if pose:
        lines.append(f"(drift of the {pose.replace('_', ' ')} pose)")
    lines += verdict_lines(metrics)
    return "\n".join(lines)


def multi_agent_comparison_table(metrics: dict[str, Any]) -> str:
    """The tables ``radar-ego evaluate`` prints for a multi-agent scenario: the
    :func:`comparison_table` of every vehicle, then the pooled one (``metrics`` is
    ``{"vehicles": [...], "pooled": {...}}``)."""
    vehicles = metrics["vehicles"]
    blocks = [f"vehicle {k}\n{comparison_table(v)}" for k, v in enumerate(vehicles)]
    blocks.append(
        f"pooled over {len(vehicles)} vehicles (the episode is the unit: driving metrics are "
        "means over the vehicles, an event if any vehicle has it; estimation metrics pool "
        f"every vehicle's cycles)\n{comparison_table(metrics['pooled'])}"
    )
    return "\n\n".join(blocks)


def verdict_lines(metrics: dict[str, Any], worst: int = 3) -> list[str]:
    """The overall verdict, catastrophic episodes per arm and the worst episodes."""
    lines = []
    verdict = metrics.get("verdict")
    if verdict:
        because = ", ".join(verdict.get("because") or [])
        line = f"verdict: {verdict['verdict']}"
        if verdict["verdict"] in ("degraded", "worse_than_blind"):
            line += f" (Holm-corrected, materially worse: {because})"
        elif verdict["verdict"] == "inconclusive":
            line += f" (undecided: {because}); "
            needed = verdict.get("episodes_needed")
            line += (
                f"about {needed} episodes would decide every metric"
                if needed
                else "some metric lies between its margin and materiality: no number of "
                "episodes decides it"
            )
        lines.append(line)
    arms = [a for a in ("truth", "radar", "blind") if a in metrics]
    cells = []
    for arm in arms:
        m = metrics[arm]
        if "catastrophic_episodes" in m:
            lo, hi = m.get("catastrophic_rate_ci95") or [None, None]
            cells.append(
                f"{arm} {m['catastrophic_episodes']}/{m['episodes']} "
                f"[{format_number(lo, '.2f')}, {format_number(hi, '.2f')}]"
            )
    if cells:
        lines.append(
            "catastrophic episodes (collision or off road > 1 s; exact 95 % CI of the rate): "
            + ", ".join(cells)
        )
    lines += _worst_lines(metrics, worst)
    return lines


def _worst_lines(metrics: dict[str, Any], worst: int) -> list[str]:
    episodes = metrics.get("episodes") or []
    if not episodes:
        return []
    metric = "lateral_error_rms"
    because = (metrics.get("verdict") or {}).get("because") or []
    for name in because:
        if not name.endswith("_rate") and name in (metrics.get("delta") or {}):
            metric = name
            break
    lines = []
    for first, second in (("radar", "truth"), ("blind", "radar")):
        if first not in episodes[0] or second not in episodes[0]:
            continue
        diffs = []
        for row in episodes:
            a, b = row[first].get(metric), row[second].get(metric)
            if a is not None and b is not None and math.isfinite(a) and math.isfinite(b):
                diffs.append((a - b, row["episode"], row["seed"]))
        diffs.sort(reverse=first == "radar")
        shown = ", ".join(f"#{i} (seed {seed}) {d:+.3g}" for d, i, seed in diffs[:worst])
        if shown:
            lines.append(f"worst episodes ({first} - {second}, {metric}): {shown}")
    return lines
