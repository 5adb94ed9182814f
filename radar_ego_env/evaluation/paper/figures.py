"""Fig. 6 (speed, drift) and Fig. 7 (targets, clutter) of the paper, with the CRLB (PNG)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.paper.sweeps import SweepResult

__all__ = ["plot_figures"]

PANELS: dict[str, list[tuple[str, str]]] = {
    "fig6.png": [("speed", "speed v [m/s] (vy = 0)"), ("drift", "drift vy [m/s] (v = 10 m/s)")],
    "fig7.png": [
        ("targets", "number of stationary targets"),
        ("clutter", "number of clutter targets (100 stationary)"),
    ],
}
TITLES = {
    "fig6.png": "Fig. 6: yaw-rate error vs. motion",
    "fig7.png": "Fig. 7: yaw-rate error vs. environment",
}
COLOURS = {"ODR2": "tab:blue", "ODR3": "tab:orange", "ODR3 no rejection": "tab:red"}


def _clutter_scale(ax: Any, x: np.ndarray, points: list[SweepResult]) -> float:
    """Linear axis around the clean std (off-scale values are annotated); its top."""
    clean = points[0].estimators["ODR3"].yaw_rate_std
    top = 2.6 * clean
    ax.axhline(2 * clean, color="grey", lw=0.8)
    ax.text(
        x[0],
        2 * clean,
        " 2x clean std (paper: reached at 330 clutter)",
        va="bottom",
        fontsize=8,
        color="grey",
    )
    ax.set_ylim(0, top)
    return top


def _panel(ax: Any, kind: str, xlabel: str, sweeps: Sequence[SweepResult]) -> None:
    points = sorted((p for p in sweeps if p.kind == kind), key=lambda p: p.value)
    if not points:
        return
    x = np.array([p.value for p in points], dtype=float)
    top = _clutter_scale(ax, x, points) if kind == "clutter" else None
    for name in points[0].estimators:
        std = np.array([p.estimators[name].yaw_rate_std for p in points])
        bias = np.array([abs(p.estimators[name].yaw_rate_bias) for p in points])
        colour = COLOURS.get(name)
        ax.plot(x, std, "-o", color=colour, label=f"{name} std")
        if top is None or "no rejection" not in name:  # its bias is off scale too
            ax.plot(x, bias, ":", marker="x", color=colour, label=f"{name} |bias|")
        if top is not None and np.any(std > top):
            i = int(np.argmax(std > top))
            ax.annotate(
                f"{name}: std {std[i]:.0f} deg/s at {x[i]:.0f}, off scale",
                xy=(x[i], top),
                xytext=(x[i], 0.9 * top),
                fontsize=8,
                color=colour,
                arrowprops={"arrowstyle": "->", "color": colour},
            )
    for dof, style in (("2", "--"), ("3", "-.")):
        if dof in points[0].crlb:
            bound = [p.crlb[dof] for p in points]
            ax.plot(x, bound, style, color="k", label=f"CRLB {dof} DOF (std)")
    ax.set_xlabel(xlabel)
    ax.set_ylabel("yaw-rate error [deg/s]")
    if kind == "targets":
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)


def plot_figures(out: Path, sweeps: Sequence[SweepResult]) -> list[Path]:
    """Write ``fig6.png`` and ``fig7.png`` into ``out``; return their paths."""
    from radar_ego_env.evaluation.report.figures import pyplot, save_figure

    plt = pyplot()
    written = []
    for filename, kinds in PANELS.items():
        fig, axes = plt.subplots(2, 1, figsize=(7, 8), constrained_layout=True)
        for ax, (kind, xlabel) in zip(axes, kinds, strict=True):
            _panel(ax, kind, xlabel, sweeps)
        fig.suptitle(TITLES[filename])
        written.append(save_figure(fig, Path(out) / filename, dpi=120))
    return written
