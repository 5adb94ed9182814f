"""Figures of ``radar-ego replay`` (matplotlib Agg, PNG).

* :func:`plot_replay_estimate` -- estimate (±2σ) and the time-aligned reference over time;
* :func:`plot_replay_errors` -- error histograms and the normalised errors against N(0, 1);
* :func:`plot_replay_trajectory` -- dead-reckoned estimate against the reference path.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.metrics.estimation import dead_reckon
from radar_ego_env.evaluation.report.figures import pyplot, save_figure

__all__ = [
    "held",
    "plot_replay_errors",
    "plot_replay_estimate",
    "plot_replay_trajectory",
    "trajectories",
]

_NAMES = (("yaw_rate", "rad/s"), ("vx", "m/s"), ("vy", "m/s"))


def _rows(result: Any) -> list[int]:
    dof3 = result.metrics.get("dof") == 3
    return [0, 1, 2] if dof3 else [0, 1]


def plot_replay_estimate(result: Any, path: str | Path) -> Path:
    """Estimate with its reported ±2σ band and the reference at the aligned time."""
    plt = pyplot()
    rows = _rows(result)
    fig, axes = plt.subplots(len(rows), 1, figsize=(9, 2.4 * len(rows) + 0.6), sharex=True)
    t = result.time
    ok = result.valid
    std = np.sqrt(np.clip(np.diagonal(result.covariance, axis1=1, axis2=2), 0, None))
    offset = result.metrics.get("clock_offset_s")
    for ax, i in zip(axes, rows, strict=True):
        ax.fill_between(
            t,
            result.state[:, i] - 2 * std[:, i],
            result.state[:, i] + 2 * std[:, i],
            where=ok,
            color="C0",
            alpha=0.25,
            step="mid",
            label="±2σ",
        )
        ax.plot(t[ok], result.state[ok, i], ".", ms=2, color="C0", label="radar estimate")
        if np.isfinite(result.reference_state[:, i]).any():
            label = "reference" + (f" (shifted {offset * 1e3:+.0f} ms)" if offset else "")
            ax.plot(t, result.reference_state[:, i], "-", color="k", lw=1.0, label=label)
        name, unit = _NAMES[i]
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    axes[0].set_title(f"{result.name}: radar ego-motion vs reference")
    axes[-1].set_xlabel("radar time [s]")
    return save_figure(fig, path)


def plot_replay_errors(result: Any, path: str | Path) -> Path:
    """Histograms of estimate minus reference and of the errors divided by the reported std."""
    plt = pyplot()
    rows = _rows(result)
    fig, axes = plt.subplots(1, len(rows) + 1, figsize=(3.6 * (len(rows) + 1), 3.4))
    err = result.state - result.reference_state
    std = np.sqrt(np.clip(np.diagonal(result.covariance, axis1=1, axis2=2), 0, None))
    ok = result.valid & np.isfinite(err[:, 1])
    for ax, i in zip(axes[:-1], rows, strict=True):
        e = err[ok, i]
        e = e[np.isfinite(e)]
        name, unit = _NAMES[i]
        if e.size:
            lim = np.percentile(np.abs(e), 99.5) or 1.0
            ax.hist(e, bins=60, range=(-lim, lim), color="C1", alpha=0.8)
            ax.axvline(0, color="k", lw=0.6)
            ax.set_title(f"{name}: RMSE {np.sqrt(np.mean(e * e)):.3g} {unit}", fontsize=9)
        ax.set_xlabel(f"estimate - reference [{unit}]")
        ax.grid(True, alpha=0.3)
    ax = axes[-1]
    scaled = result.reference_state.copy()
    scaled[:, 1:] /= result.reference_speed_scale  # as the NEES: reference speed scale removed
    err = result.state - scaled
    z = np.concatenate([(err[ok, i] / std[ok, i]) for i in rows])
    z = z[np.isfinite(z)]
    if z.size:
        ax.hist(z, bins=80, range=(-6, 6), density=True, color="C0", alpha=0.7, label="error / σ")
        grid = np.linspace(-6, 6, 200)
        ax.plot(grid, np.exp(-0.5 * grid**2) / np.sqrt(2 * np.pi), "k-", lw=1, label="N(0, 1)")
        beyond = float(np.mean(np.abs(z) > 3))
        ax.set_title(f"normalised: {beyond:.1%} beyond 3σ (0.3% if consistent)", fontsize=9)
        ax.legend(fontsize=8)
    ax.set_xlabel("error / reported σ (reference speed-scaled)")
    return save_figure(fig, path)


def plot_replay_trajectory(result: Any, path: str | Path) -> Path:
    """Dead-reckoned radar odometry and the reference path, in the first pose's frame."""
    plt = pyplot()
    estimate, reference = trajectories(result)
    fig, ax = plt.subplots(figsize=(6.5, 5))
    if reference is not None:
        ax.plot(reference[:, 0], reference[:, 1], "k-", lw=1.2, label="reference")
    ax.plot(estimate[:, 0], estimate[:, 1], "--", color="C0", label="radar dead reckoning")
    ax.plot(*estimate[-1, :2], "x", color="C0")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (start frame, forward)")
    ax.set_ylabel("y [m] (left)")
    ax.set_title(f"{result.name}: trajectory")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best")
    return save_figure(fig, path)


def held(state: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """States with invalid cycles replaced by the last valid one (zero before the first)."""
    ok = valid & np.all(np.isfinite(state), axis=1)
    index = np.where(ok, np.arange(len(state)), -1)
    last = np.maximum.accumulate(index) if index.size else index
    return np.where((last >= 0)[:, None], state[np.clip(last, 0, None)], 0.0)


def trajectories(result: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """Dead-reckoned estimate and the reference path, both in the first reference pose's
    frame (m); the reference is ``None`` without poses."""
    t = result.time
    dt = np.diff(t, append=t[-1])
    estimate = dead_reckon(held(result.state, result.valid), dt)[:-1]
    pose = result.reference_pose
    ok = np.all(np.isfinite(pose), axis=1)
    if not ok.any():
        return estimate, None
    first = np.flatnonzero(ok)[0]
    x0, y0, yaw0 = pose[first]
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    dx, dy = pose[:, 0] - x0, pose[:, 1] - y0
    ref = np.stack([c * dx - s * dy, s * dx + c * dy, pose[:, 2] - yaw0], axis=1)
    ref[~ok] = np.nan
    # start the dead reckoning where the reference starts
    estimate = estimate - estimate[first] if first else estimate
    return estimate, ref
