"""Figures of an evaluation (matplotlib, Agg backend, PNG files).

* :func:`plot_trajectories` -- the truth and the radar odometry, both dead-reckoned from
  the per-cycle motion with the same integrator, one colour per episode;
* :func:`plot_errors` -- estimate minus truth of (yaw_rate, vx, vy) over time: the median
  and 10-90 % band over all episodes, or chosen episodes (by index) with their +-2 sigma;
* :func:`plot_label_confusion` -- the stationary mask against the simulator labels.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.rollout import EpisodeRecord
from radar_ego_env.evaluation.metrics.estimation import STATE_NAMES, LabelConfusion
from radar_ego_env.kinematics import hold_last_valid, integrate_poses_iso

__all__ = [
    "METRIC_UNITS",
    "plot_errors",
    "plot_label_confusion",
    "plot_state_over_time",
    "plot_trajectories",
    "pyplot",
    "save_figure",
]

STATE_UNITS: tuple[str, str, str] = ("rad/s", "m/s", "m/s")


def save_figure(fig: Any, path: str | Path, *, dpi: int = 110, tight_layout: bool = True) -> Path:
    """Lay out (unless the figure has its own layout engine), write as PNG, close; its path.

    The one save helper of every figure of the package (evaluation, demo, paper study).
    """
    if tight_layout and fig.get_layout_engine() is None:
        fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    pyplot().close(fig)
    return path


def pyplot() -> Any:
    """``matplotlib.pyplot`` on the non-interactive Agg backend (unless one is chosen)."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _held(record: EpisodeRecord) -> np.ndarray:
    return hold_last_valid(record.estimate, record.valid).states


#: Units of the metrics in ``metrics.json`` (axis labels of the figures).
METRIC_UNITS: dict[str, str] = {
    "episode_return": "reward per episode",
    "collision_rate": "collisions per episode",
    "mean_speed": "m/s",
    "mean_steps": "steps",
    "lateral_error_rms": "m",
    "lane_departures": "per episode",
    "offroad_fraction": "fraction of time",
    "speed_error_rms": "m/s",
    "steering_rms": "rad",
    "acceleration_rms": "m/s²",
    "time_gap_violations": "steps per episode",
    "cycles": "radar cycles",
    "yaw_rate_rmse": "rad/s",
    "vx_rmse": "m/s",
    "vy_rmse": "m/s",
    "nees": "NEES (dof expected)",
    "stationary_precision": "fraction",
    "stationary_recall": "fraction",
    "drift_percent": "% of distance",
    "valid_fraction": "fraction of cycles",
    "seconds_per_cycle": "s",
    "detections_per_cycle": "detections",
}


def plot_trajectories(records: Sequence[EpisodeRecord], path: str | Path) -> Path:
    """Truth against dead-reckoned radar odometry, per episode, in metres.

    Top: the paths on equal axes (x forward, y left, in each episode's start frame), truth
    solid, radar dashed, one colour per episode, the ends marked. Bottom: how far the radar
    odometry is from the truth (m) against the distance driven (m): the drift the top
    panel's equal axes make too small to see.
    """
    plt = pyplot()
    fig, (ax, drift) = plt.subplots(
        2, 1, figsize=(9, 6.5), height_ratios=(1.0, 1.6), layout="constrained"
    )
    shown = [r for r in records if r.cycles]
    for index, record in enumerate(shown):
        color = f"C{index % 10}"
        truth = integrate_poses_iso(record.truth, record.dt)
        odometry = integrate_poses_iso(_held(record), record.dt)
        ax.plot(truth[:, 0], truth[:, 1], "-", color=color, lw=1.6)
        ax.plot(odometry[:, 0], odometry[:, 1], "--", color=color, lw=1.2)
        ax.plot(*truth[-1, :2], "o", color=color, ms=5)
        ax.plot(*odometry[-1, :2], "x", color=color, ms=7, mew=1.5)
        step = np.hypot(*np.diff(truth[:, :2], axis=0).T)
        distance = np.concatenate(([0.0], np.cumsum(step)))
        error = np.hypot(*(odometry[:, :2] - truth[:, :2]).T)
        drift.plot(distance, error, "-", color=color, lw=1.2)
    ax.set_aspect("equal", adjustable="box")  # a long drive is a thin strip: metres are metres
    ax.set_xlabel("x [m] (forward, each episode's start frame)")
    ax.set_ylabel("y [m] (left)")
    ax.set_title("Paths: truth (solid) and radar dead reckoning (dashed), equal axes")
    ax.grid(True, alpha=0.3)
    drift.set_xlabel("distance driven [m]")
    drift.set_ylabel("radar odometry − truth [m]")
    drift.set_title("Position error of the radar dead reckoning")
    drift.grid(True, alpha=0.3)
    if shown:
        from matplotlib.lines import Line2D

        keys = [
            Line2D([], [], color="0.2", ls="-", label="truth"),
            Line2D([], [], color="0.2", ls="--", label="radar odometry"),
            Line2D([], [], color="0.2", ls="", marker="o", label="end, truth"),
            Line2D([], [], color="0.2", ls="", marker="x", mew=1.5, label="end, radar"),
        ]
        keys.append(Line2D([], [], color="none", label="colour: one per episode"))
        fig.legend(handles=keys, loc="outside lower center", ncol=5, fontsize=8, frameon=False)
    return save_figure(fig, path)


def _error_band(
    records: Sequence[EpisodeRecord],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per cycle index: time, 10 / 50 / 90 % of the error over episodes, median 2σ."""
    length = max(r.cycles for r in records)
    error = np.full((len(records), length, 3), np.nan)
    two_sigma = np.full((len(records), length, 3), np.nan)
    time = np.full((len(records), length), np.nan)
    for e, record in enumerate(records):
        n, ok = record.cycles, record.valid
        std = np.sqrt(np.clip(np.diagonal(record.covariance, axis1=1, axis2=2), 0, None))
        error[e, :n][ok] = (record.estimate - record.truth)[ok]
        two_sigma[e, :n][ok] = 2 * std[ok]
        time[e, :n] = record.time
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: no valid cycle
        low, mid, high = np.nanpercentile(error, [10, 50, 90], axis=0)
        return np.nanmedian(time, axis=0), low, mid, high, np.nanmedian(two_sigma, axis=0)


def plot_errors(
    records: Sequence[EpisodeRecord],
    path: str | Path,
    episode: int | None = None,
    episodes: Sequence[int] | None = None,
) -> Path:
    """Estimate minus truth of (yaw_rate, vx, vy) over time.

    By default over all episodes: the median error and its 10-90 % band across episodes
    at each radar cycle, with the median reported ±2σ as dashed lines. With ``episodes``
    (or one ``episode``), 0-based indices into ``records``, those episodes' errors with
    their reported ±2σ band, each named by its index and seed.

    Raises:
        ValueError: an index out of range.
    """
    plt = pyplot()
    chosen = list(episodes) if episodes is not None else None
    if chosen is None and episode is not None:
        chosen = [int(episode)]
    for index in chosen or ():
        if not 0 <= index < len(records):
            raise ValueError(f"episode index {index} out of range for {len(records)} episodes")
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    if chosen is None:
        with_cycles = [r for r in records if r.cycles]
        if with_cycles:
            t, low, mid, high, two_sigma = _error_band(with_cycles)
            for i, ax in enumerate(axes):
                ax.fill_between(t, low[:, i], high[:, i], color="C1", alpha=0.3,
                                label="10-90 % of episodes", step="mid")  # fmt: skip
                ax.plot(t, mid[:, i], "-", color="C1", lw=1.0, label="median error")
                ax.plot(t, two_sigma[:, i], "--", color="C0", lw=0.8, label="±2σ (median reported)")
                ax.plot(t, -two_sigma[:, i], "--", color="C0", lw=0.8)
            axes[0].set_title(
                f"Estimation error over {len(with_cycles)} episode"
                f"{'s' if len(with_cycles) != 1 else ''}: median and 10-90 % band"
            )
    else:
        for k, index in enumerate(chosen):
            record = records[index]
            if not record.cycles:
                continue
            colour = f"C{(k + 1) % 10}"
            error = record.estimate - record.truth
            std = np.sqrt(np.clip(np.diagonal(record.covariance, axis1=1, axis2=2), 0, None))
            t, ok = record.time, record.valid
            for i, ax in enumerate(axes):
                ax.fill_between(t, -2 * std[:, i], 2 * std[:, i], where=ok, color=colour,
                                alpha=0.15, step="mid",
                                label="±2σ (reported)" if k == 0 else None)  # fmt: skip
                ax.plot(t[ok], error[ok, i], ".-", color=colour, ms=3, lw=0.8,
                        label=f"episode {index} (seed {record.seed})")  # fmt: skip
                if (~ok).any():
                    ax.plot(t[~ok], np.zeros((~ok).sum()), "|", color=colour, ms=8)
        names = ", ".join(str(i) for i in chosen)
        axes[0].set_title(f"Estimation error, episode{'s' if len(chosen) > 1 else ''} {names}")
    for i, ax in enumerate(axes):
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{STATE_NAMES[i]} [{STATE_UNITS[i]}]")
        ax.grid(True, alpha=0.3)
    if axes[0].has_data():
        axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time [s]")
    return save_figure(fig, path)


def plot_state_over_time(record: EpisodeRecord, path: str | Path) -> Path:
    """Estimate and truth of (yaw_rate, vx, vy) over time with the ±2σ band (the demo)."""
    plt = pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(8, 6.5), sharex=True)
    t = record.time
    std = np.sqrt(np.clip(np.diagonal(record.covariance, axis1=1, axis2=2), 0, None))
    for i, ax in enumerate(axes):
        ok = record.valid
        ax.plot(t, record.truth[:, i], "-", color="k", lw=1.2, label="truth")
        ax.fill_between(
            t,
            record.estimate[:, i] - 2 * std[:, i],
            record.estimate[:, i] + 2 * std[:, i],
            where=ok,
            color="C0",
            alpha=0.25,
            label="±2σ",
            step="mid",
        )
        ax.plot(t[ok], record.estimate[ok, i], ".", color="C0", ms=3, label="radar estimate")
        ax.set_ylabel(f"{STATE_NAMES[i]} [{STATE_UNITS[i]}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title("Radar ego-motion estimate vs truth")
    axes[-1].set_xlabel("time [s]")
    return save_figure(fig, path)


def plot_label_confusion(records: Sequence[EpisodeRecord], path: str | Path) -> Path:
    """2x2 confusion of the stationary mask (columns) against labels (rows), all cycles."""
    plt = pyplot()
    counts = np.zeros(4, dtype=np.int64)
    for record in records:
        if record.cycles:
            counts += record.confusion.sum(axis=0)
    matrix = LabelConfusion(*(int(c) for c in counts)).as_matrix()
    totals = matrix.sum(axis=1, keepdims=True)
    fractions = np.divide(matrix, totals, out=np.zeros(matrix.shape), where=totals > 0)
    fig, ax = plt.subplots(figsize=(4.8, 4))
    ax.imshow(fractions, cmap="Blues", vmin=0, vmax=1)
    for (row, col), count in np.ndenumerate(matrix):
        ax.text(
            col,
            row,
            f"{count}\n({fractions[row, col]:.1%})",
            ha="center",
            va="center",
            color="white" if fractions[row, col] > 0.5 else "black",
        )
    ax.set_xticks([0, 1], ["stationary", "rejected"])
    ax.set_yticks([0, 1], ["label 0\n(stationary)", "label 1/2\n(moving, clutter)"])
    ax.set_xlabel("estimator")
    ax.set_ylabel("simulator label")
    ax.set_title("Stationary-target labelling")
    return save_figure(fig, path)
