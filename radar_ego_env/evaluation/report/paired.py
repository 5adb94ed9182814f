"""``paired.png``: the per-episode paired differences of an evaluation, against the margins.

One row per judged metric; each dot is one episode's difference (radar - truth, and
blind - radar when there is a blind arm), divided by the metric's equivalence margin so
that every metric shares one axis: inside the grey band (+-1) an episode is within the
margin, beyond the dashed lines (+-materiality / margin) it changed by what matters. The
bar is the 95 % interval the verdict is read from, in the same units. Worse is to the
right for radar - truth; for blind - radar the radar is better to the right.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.report.figures import pyplot, save_figure

__all__ = ["plot_paired_differences"]


def _oriented(metric: str) -> float:
    from radar_ego_env.evaluation.metrics.verdict import CRITERIA

    return -1.0 if CRITERIA[metric].higher_is_better else 1.0


def plot_paired_differences(metrics: dict[str, Any], path: str | Path) -> Path:
    """Write the figure of ``metrics["episodes"]`` (``metrics.json`` of ``evaluate``)."""
    plt = pyplot()
    episodes = metrics.get("episodes") or []
    blocks = [("delta", "radar", "truth", "tab:red")]
    if "value" in metrics:
        blocks.append(("value", "blind", "radar", "tab:blue"))
    names = [
        m
        for m, e in (metrics.get("delta") or {}).items()
        if "margin" in e and e.get("verdict") != "n/a"
    ]
    fig, ax = plt.subplots(figsize=(8.0, 0.42 * max(len(names), 1) + 1.6))
    for row, metric in enumerate(names):
        margin = metrics["delta"][metric]["margin"]
        material = metrics["delta"][metric]["materiality"] / margin
        ax.plot([-material, -material], [row - 0.4, row + 0.4], "k--", lw=0.6)
        ax.plot([material, material], [row - 0.4, row + 0.4], "k--", lw=0.6)
        for k, (block, first, second, colour) in enumerate(blocks):
            offset = row + (0.18 if k else -0.18) * (len(blocks) > 1)
            sign = _oriented(metric)
            values = [
                sign * (e[first][metric] - e[second][metric]) / margin
                for e in episodes
                if e.get(first, {}).get(metric) is not None
                and e.get(second, {}).get(metric) is not None
                and math.isfinite(e[first][metric])
                and math.isfinite(e[second][metric])
            ]
            jitter = np.linspace(-0.08, 0.08, len(values)) if values else []
            values = np.clip(values, -11.5, 11.5)  # beyond the axis: at its edge
            ax.scatter(values, offset + np.asarray(jitter), s=9, color=colour, alpha=0.7)
            entry = metrics[block][metric]
            lo, hi = (sign * v / margin for v in entry["ci95"])
            lo, hi = max(min(lo, hi), -12.0), min(max(lo, hi), 12.0)
            if math.isfinite(lo) and math.isfinite(hi):
                ax.plot([lo, hi], [offset, offset], color=colour, lw=2.5)
    ax.axvspan(-1, 1, color="0.9", zorder=0)
    ax.axvline(0, color="0.5", lw=0.6)
    ax.set_yticks(range(len(names)), names)
    ax.invert_yaxis()
    ax.set_xlim(-12, 12)
    ax.set_xlabel("paired difference / equivalence margin (worse for the radar to the right)")
    labels = ["radar - truth"] + (["blind - radar (radar better to the right)"] * (len(blocks) > 1))
    handles = [plt.Line2D([], [], color=c, lw=2.5) for *_, c in blocks]
    ax.legend(handles, labels, loc="lower right", fontsize=8)
    verdict = (metrics.get("verdict") or {}).get("verdict", "")
    ax.set_title(f"per-episode paired differences; verdict: {verdict}", fontsize=10)
    return save_figure(fig, path)
