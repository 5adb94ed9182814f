"""Figures a reader understands alone (issue 22.7): ``trajectory.png`` on equal axes with
a separate drift panel and a legend for every line style and colour; ``sweep.png`` with
units, the truth visible where it equals the radar, no panels that are zero by construction.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from radar_ego_env.evaluation.loop.rollout import EpisodeRecord
from radar_ego_env.evaluation.report import figures
from radar_ego_env.evaluation.sweep import outputs


def _record(seed: int, yaw_rate_error: float, cycles: int = 150) -> EpisodeRecord:
    truth = np.tile([0.0, 20.0, 0.0], (cycles, 1))  # 600 m straight ahead in 30 s
    estimate = truth.copy()
    estimate[:, 0] += yaw_rate_error
    return EpisodeRecord(
        seed=seed, mode="radar", time=0.2 * np.arange(cycles), dt=np.full(cycles, 0.2),
        estimate=estimate, truth=truth, covariance=np.tile(np.eye(3) * 1e-4, (cycles, 1, 1)),
        valid=np.ones(cycles, bool), confusion=np.zeros((cycles, 4), np.int64),
        detections=np.full(cycles, 10), cycle_seconds=np.zeros(cycles),
    )  # fmt: skip


def _capture(monkeypatch: pytest.MonkeyPatch, module: Any) -> list[Any]:
    saved: list[Any] = []

    def save(fig: Any, path: str | Path, **kwargs: Any) -> Path:
        saved.append(fig)
        return Path(path)

    monkeypatch.setattr(module, "save_figure", save)
    return saved


def test_trajectory_has_equal_axes_a_drift_panel_and_a_legend(monkeypatch) -> None:
    saved = _capture(monkeypatch, figures)
    figures.plot_trajectories([_record(1, 1e-3), _record(2, -2e-3)], "trajectory.png")
    paths, drift = saved[0].axes
    assert paths.get_aspect() == 1.0  # metres are metres in both directions
    for ax in (paths, drift):
        assert "[m]" in ax.get_xlabel() and "[m]" in ax.get_ylabel()
    labels = [t.get_text() for t in saved[0].legends[0].get_texts()]
    assert {"truth", "radar odometry", "end, truth", "end, radar"} <= set(labels)
    assert "colour: one per episode" in labels
    # the drift panel: the end error of episode 2, against the closed form of a constant
    # yaw-rate error w over a straight drive: a circle of radius v / w
    v, w, t = 20.0, 2e-3, 0.2 * 149
    closed_form = np.hypot(v / w * np.sin(w * t) - v * t, v / w * (1 - np.cos(w * t)))
    end = drift.get_lines()[1].get_ydata()[-1]
    assert end == pytest.approx(closed_form, rel=0.02)


def _point(value: float, steering: float, lateral: tuple[float, float]) -> dict[str, Any]:
    def stat(mean: float) -> dict[str, Any]:
        return {"mean": mean, "ci95": [mean, mean], "n": 3}

    return {
        "values": {"faults.mount_yaw_error": value},
        "ci95": {
            "truth": {"steering_rms": stat(0.0), "lateral_error_rms": stat(lateral[0])},
            "radar": {
                "steering_rms": stat(steering),
                "lateral_error_rms": stat(lateral[1]),
                "episode_return": stat(10.0),
            },
        },
    }


def test_sweep_has_units_shows_the_truth_and_drops_zero_panels(monkeypatch) -> None:
    captured: list[Any] = []
    monkeypatch.setattr(
        figures, "save_figure", lambda fig, path, **kw: captured.append(fig) or Path(path)
    )
    points = [_point(v, 0.0, (0.1, 0.1 + v)) for v in (0.0, 0.05, 0.1)]
    outputs.plot_sweep(points, ["faults.mount_yaw_error"], Path("sweep.png"))
    fig = captured[0]
    titled = [ax for ax in fig.axes if ax.get_title()]
    titles = [ax.get_title() for ax in titled]
    assert not any(t.startswith("steering_rms") for t in titles)  # zero at every point
    assert "steering_rms" in fig.get_suptitle()
    lateral = next(ax for ax in titled if ax.get_title() == "lateral_error_rms")
    assert lateral.get_ylabel() == "m"
    assert lateral.get_xlabel() == "faults.mount_yaw_error [rad]"
    truth, radar = (next(ln for ln in lateral.get_lines() if ln.get_label() == name)
                    for name in ("truth", "radar"))  # fmt: skip
    assert truth.get_zorder() > radar.get_zorder()  # drawn over the radar where they agree
    assert truth.get_linestyle() == "--" and truth.get_marker() == "s"
