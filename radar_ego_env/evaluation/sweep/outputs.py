"""``sweep.csv`` and ``sweep.png`` of a degradation sweep (see :mod:`.sweep`).

Both are made from the points of ``sweep.json``: ``{"values": {key: value}, "delta":
{metric: {"mean", "ci95", ...}}, "ci95": {"truth"|"radar"|"blind": {metric: {"mean",
"ci95", "n"}}}, "verdict": {"verdict", ...}}`` (with the blind arm also ``"value"``, blind
- radar). Means are over episodes, CIs are paired t 95 % intervals (exact binomial for
the rare-event rates of the ``delta`` and ``value`` blocks).
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

__all__ = ["CSV_COLUMNS", "format_summary", "iter_metric_names", "plot_sweep", "write_csv"]

CSV_COLUMNS: tuple[str, ...] = (
    "metric",
    "truth_mean",
    "truth_ci_low",
    "truth_ci_high",
    "radar_mean",
    "radar_ci_low",
    "radar_ci_high",
    "delta_mean",
    "delta_ci_low",
    "delta_ci_high",
    "delta_relative",
    "delta_significant",
    "delta_verdict",
    "blind_mean",
    "blind_ci_low",
    "blind_ci_high",
    "value_mean",
    "value_ci_low",
    "value_ci_high",
    "value_verdict",
    "value_recovered",
    "verdict",
    "episodes",
)
"""Columns of ``sweep.csv`` after ``point`` and one column per ``--vary`` key: per metric
the truth, radar (and blind) means with their 95 % intervals, the paired ``delta`` (radar
- truth) and ``value`` (blind - radar; empty without the blind arm) with intervals and
verdicts, and the point's overall ``verdict`` (the same on each of its rows)."""


def _metric_names(points: Sequence[Mapping[str, Any]]) -> list[str]:
    return iter_metric_names(points)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.9g}"
    return str(value)


def write_csv(points: Sequence[Mapping[str, Any]], keys: Sequence[str], path: Path) -> Path:
    """One row per point and metric (long format), columns ``point, *keys, *CSV_COLUMNS``.

    Values of the ``--vary`` keys are written as JSON (``0.1``, ``"lsq"`` -> ``lsq``); an
    empty cell is a missing or non-finite number.
    """
    rows = []
    for p in points:
        keyed = [v if isinstance(v, str) else json.dumps(v) for v in (p["values"][k] for k in keys)]
        ci = p.get("ci95", {})
        for metric in _metric_names([p]):
            truth = ci.get("truth", {}).get(metric, {})
            radar = ci.get("radar", {}).get(metric, {})
            delta = p.get("delta", {}).get(metric, {})
            blind = ci.get("blind", {}).get(metric, {})
            value = (p.get("value") or {}).get(metric, {})
            t_lo, t_hi = (truth.get("ci95") or [None, None])[:2]
            r_lo, r_hi = (radar.get("ci95") or [None, None])[:2]
            d_lo, d_hi = (delta.get("ci95") or [None, None])[:2]
            b_lo, b_hi = (blind.get("ci95") or [None, None])[:2]
            v_lo, v_hi = (value.get("ci95") or [None, None])[:2]
            rows.append(
                [
                    p["index"],
                    *keyed,
                    metric,
                    truth.get("mean"),
                    t_lo,
                    t_hi,
                    radar.get("mean"),
                    r_lo,
                    r_hi,
                    delta.get("mean"),
                    d_lo,
                    d_hi,
                    delta.get("relative"),
                    delta.get("significant"),
                    delta.get("verdict"),
                    blind.get("mean"),
                    b_lo,
                    b_hi,
                    value.get("mean"),
                    v_lo,
                    v_hi,
                    value.get("verdict"),
                    value.get("recovered"),
                    (p.get("verdict") or {}).get("verdict"),
                    radar.get("n", truth.get("n")),
                ]
            )
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["point", *keys, *CSV_COLUMNS])
        writer.writerows([[_cell(c) for c in row] for row in rows])
    tmp.replace(path)
    return path


def _numeric(values: Sequence[Any]) -> bool:
    return all(isinstance(v, int | float) and not isinstance(v, bool) for v in values)


def _stat(point: Mapping[str, Any], run: str, metric: str) -> tuple[float, float, float]:
    entry = point.get("ci95", {}).get(run, {}).get(metric)
    if not entry:
        return math.nan, math.nan, math.nan
    lo, hi = entry.get("ci95") or [None, None]

    def num(x: Any) -> float:
        return math.nan if x is None else float(x)

    return num(entry.get("mean")), num(lo), num(hi)


#: Units of the settings a sweep varies most (the x axis), by the key's last part.
KEY_UNITS: dict[str, str] = {
    "mount_yaw_error": "rad",
    "sigma_velocity": "m/s",
    "sigma_azimuth": "rad",
    "sigma_range": "m",
    "max_range": "m",
    "fov": "rad",
    "dropout_probability": "probability",
    "detection_probability": "probability",
    "clutter_per_scan": "detections per scan",
    "duration": "s",
    "vehicles_count": "vehicles",
}


REFERENCE_COLORS: dict[str, str] = {"truth": "black", "blind": "tab:gray"}
"""Colours of the runs a sweep's points share (truth, blind) when one serves every point."""


def _verdict_line(points: Sequence[Mapping[str, Any]], keys: Sequence[str], shown: int = 8) -> str:
    """``overall verdict: key=v: verdict, ...`` of the first ``shown`` points ("" if none)."""
    items = []
    for p in points:
        verdict = (p.get("verdict") or {}).get("verdict")
        if verdict:
            label = ", ".join(f"{k}={json.dumps(p['values'][k])}" for k in keys)
            items.append(f"{label}: {verdict}")
    if not items:
        return ""
    more = f", ... ({len(items) - shown} more in sweep.json)" if len(items) > shown else ""
    return "\noverall verdict: " + "; ".join(items[:shown]) + more


def _key_unit(key: str) -> str:
    unit = KEY_UNITS.get(key.rsplit(".", 1)[-1])
    return f" [{unit}]" if unit else ""


def _zero_everywhere(points: Sequence[Mapping[str, Any]], metric: str) -> bool:
    """Whether ``metric`` is exactly zero, with a zero interval, at every point and run."""
    for point in points:
        for run in ("truth", "radar", "blind"):
            mean, lo, hi = _stat(point, run, metric)
            if any(not math.isnan(v) and v != 0.0 for v in (mean, lo, hi)):
                return False
    return True


def plot_sweep(
    points: Sequence[Mapping[str, Any]],
    keys: Sequence[str],
    path: Path,
    truth_shared: bool = True,
    columns: int = 4,
) -> Path:
    """``sweep.png``: one panel per metric against the first ``--vary`` key.

    The radar run is a line with its 95 % CI band, one line per combination of the other
    keys; the truth is the black dashed reference with open squares and its band (one
    line when the truth is shared by every point), drawn over the radar so that both show
    where they agree; the blind run (``--arms truth,radar,blind``) a grey dotted one with
    open triangles. The title gives each point's overall verdict. Every y axis has its
    unit (:data:`METRIC_UNITS`). Metrics that are zero at every point in every run (a
    controller that does not steer: ``steering_rms``) get no panel; the figure names them.
    Non-numeric values (``estimator.solver``) are categories; positive numbers spanning a
    factor of 20 or more get a log axis.
    """
    from radar_ego_env.evaluation.report.figures import METRIC_UNITS, pyplot, save_figure

    plt = pyplot()
    every = _metric_names(points)
    zero = [m for m in every if _zero_everywhere(points, m)]
    metrics = [m for m in every if m not in zero] or every[:1]
    x_key, other = keys[0], list(keys[1:])
    x_values: list[Any] = []
    for p in points:
        if p["values"][x_key] not in x_values:
            x_values.append(p["values"][x_key])
    numeric = _numeric(x_values)
    if numeric:
        positions = {json.dumps(v): float(v) for v in x_values}
    else:
        positions = {json.dumps(v): float(i) for i, v in enumerate(x_values)}
    series: dict[str, list[Mapping[str, Any]]] = {}
    for p in points:
        label = ", ".join(f"{k}={json.dumps(p['values'][k])}" for k in other)
        series.setdefault(label, []).append(p)
    rows = max(1, math.ceil(len(metrics) / columns))
    fig, axes = plt.subplots(
        rows,
        columns,
        figsize=(4.0 * columns, 3.0 * rows + 0.6),
        squeeze=False,
        layout="constrained",
    )
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, metric in zip(axes.flat, metrics, strict=False):
        for s, (label, members) in enumerate(series.items()):
            members = sorted(members, key=lambda p: positions[json.dumps(p["values"][x_key])])
            x = [positions[json.dumps(p["values"][x_key])] for p in members]
            color = colors[s % len(colors)]
            for run, style in (("radar", "-"), ("truth", "--"), ("blind", ":")):
                reference = run in ("truth", "blind")  # shared by the points of a group
                if reference and truth_shared and s > 0:
                    continue
                stats = [_stat(p, run, metric) for p in members]
                mean = [m for m, _, _ in stats]
                if all(math.isnan(m) for m in mean):
                    continue
                shade = REFERENCE_COLORS[run] if reference and truth_shared else color
                name = run + (f" ({label})" if label and not (reference and truth_shared) else "")
                if run == "blind":  # dotted with open triangles, under the truth
                    ax.plot(x, mean, style, marker="^", ms=5, mfc="none", lw=1.6,
                            color=shade, label=name, zorder=3)  # fmt: skip
                elif run == "truth":  # on top, dashed with open squares: visible over the radar
                    ax.plot(x, mean, style, marker="s", ms=5, mfc="none", lw=1.4,
                            color=shade, label=name, zorder=4)  # fmt: skip
                else:
                    ax.plot(x, mean, style, marker="o", ms=3.5, lw=2.2, alpha=0.85,
                            color=shade, label=name, zorder=2)  # fmt: skip
                ax.fill_between(
                    x,
                    [lo for _, lo, _ in stats],
                    [hi for _, _, hi in stats],
                    color=shade,
                    alpha=0.18,
                    linewidth=0,
                )
        has_truth = any(metric in p.get("ci95", {}).get("truth", {}) for p in points)
        ax.set_title(metric + ("" if has_truth else " (radar only)"), fontsize=10)
        ax.set_ylabel(METRIC_UNITS.get(metric, ""), fontsize=8)
        ax.tick_params(labelsize=8)
        low, high = ax.get_ylim()
        centre = 0.5 * (low + high)
        if high - low < 1e-9 * max(1.0, abs(centre)):  # constant: a readable range around it
            half = 0.05 * abs(centre) or 1.0
            ax.set_ylim(centre - half, centre + half)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(True, alpha=0.3)
        if numeric and min(positions.values()) > 0:
            if max(positions.values()) / min(positions.values()) >= 20:
                ax.set_xscale("log")
        if not numeric:
            ax.set_xticks(list(positions.values()), [str(v) for v in x_values])
        ax.set_xlabel(f"{x_key}{_key_unit(x_key)}", fontsize=8)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.axis("off")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    rank = {"truth": 0, "blind": 1}
    order = sorted(range(len(labels)), key=lambda i: rank.get(labels[i].split(" ")[0], 2))
    handles, labels = [handles[i] for i in order], [labels[i] for i in order]
    if handles:
        fig.legend(
            handles,
            labels,
            loc="outside lower center",
            ncol=min(len(labels), 4),
            fontsize=9,
            frameon=False,
        )
    episodes = points[0]["ci95"]["radar"].get("episode_return", {}).get("n") if points else None
    fig.suptitle(
        f"radar-ego sweep: per-episode means, 95 % t CI"
        f"{f' ({episodes} episodes per point)' if episodes else ''}"
        + _verdict_line(points, keys)
        + (f"\nzero at every point in every run, not shown: {', '.join(zero)}" if zero else ""),
        fontsize=11,
    )
    return save_figure(fig, path)


def iter_metric_names(points: Iterable[Mapping[str, Any]]) -> list[str]:
    """Metric names of the points: those with a delta first, then radar-only ones."""
    delta: dict[str, None] = {}
    radar: dict[str, None] = {}
    for p in points:
        delta.update(dict.fromkeys(p.get("delta", {})))
        radar.update(dict.fromkeys(p.get("ci95", {}).get("radar", {})))
    return list(delta) + [n for n in radar if n not in delta]


def _interval_cell(entry: Mapping[str, Any]) -> str:
    from radar_ego_env.evaluation.report.tables import format_number

    lo, hi = (entry.get("ci95") or [None, None])[:2]
    text = (
        f"{format_number(entry.get('mean'), '+.3f')} [{format_number(lo, '+.3f')}, "
        f"{format_number(hi, '+.3f')}]"
    )
    verdict = entry.get("verdict")
    return f"{text} {verdict}" if verdict and verdict not in ("descriptive", "n/a") else text


def format_summary(result: Mapping[str, Any], metrics: Sequence[str] = ()) -> str:
    """A text table: one row per point, the radar - truth ``delta`` of the main metrics
    (with the blind arm also the blind - radar ``value``), the radar's odometry errors and
    the point's overall verdict (with the metrics that decided it)."""
    from radar_ego_env.evaluation.report.tables import format_number, text_table

    points = result.get("points", [])
    names = list(metrics) or [
        m
        for m in ("episode_return", "collision_rate")
        if any(m in p.get("delta", {}) for p in points)
    ]
    blind = any(p.get("value") for p in points)
    extra = [m for m in ("vx_rmse", "vy_rmse", "yaw_rate_rmse") if not metrics]
    rows = []
    for p in points:
        label = ", ".join(f"{k}={json.dumps(v)}" for k, v in p["values"].items())
        cells = [label]
        for m in names:
            cells.append(_interval_cell(p.get("delta", {}).get(m, {})))
            if blind:
                cells.append(_interval_cell((p.get("value") or {}).get(m, {})))
        cells += [format_number(p.get("radar", {}).get(m), ".4f") for m in extra]
        verdict = p.get("verdict") or {}
        because = list(verdict.get("because") or [])
        shown = ", ".join(because[:3]) + (", ..." if len(because) > 3 else "")
        cells.append(f"{verdict.get('verdict', '')}" + (f" ({shown})" if shown else ""))
        rows.append(cells)
    header = ["point"]
    for m in names:
        header.append(f"d {m} [95% CI]")
        if blind:
            header.append(f"value {m} [95% CI]")
    header += [*extra, "verdict"]
    table = [header, *rows]
    widths = [max(len(r[c]) for r in table) + 2 for c in range(len(header))]
    return text_table(header, rows, widths=widths)
