"""``errors.png`` (issue 14): all episodes as a median and 10-90 % band, or chosen ones."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from radar_ego_env.evaluation.loop.rollout import EpisodeRecord
from radar_ego_env.evaluation.report import figures


def _record(
    seed: int, vx_error: float, cycles: int, invalid: tuple[int, ...] = ()
) -> EpisodeRecord:
    truth = np.tile([0.01, 20.0, 0.0], (cycles, 1))
    estimate = truth.copy()
    estimate[:, 1] += vx_error
    valid = np.ones(cycles, bool)
    for k in invalid:
        valid[k] = False
        estimate[k] = 1e6  # an invalid cycle's value must not enter the band
    covariance = np.tile(np.diag([1e-4, 4e-4, 1e-2]), (cycles, 1, 1))
    return EpisodeRecord(
        seed=seed,
        mode="radar",
        time=0.2 * np.arange(cycles),
        dt=np.full(cycles, 0.2),
        estimate=estimate,
        truth=truth,
        covariance=covariance,
        valid=valid,
        confusion=np.zeros((cycles, 4), np.int64),
        detections=np.full(cycles, 10),
        cycle_seconds=np.zeros(cycles),
    )


def _capture(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    saved: list[Any] = []

    def save(fig: Any, path: str | Path, **kwargs: Any) -> Path:
        saved.append(fig)
        return Path(path)

    monkeypatch.setattr(figures, "save_figure", save)
    return saved


def test_band_is_the_spread_over_episodes() -> None:
    # 11 episodes with constant vx errors 0, 0.1, ..., 1.0 m/s; the last one is shorter and
    # cycle 3 of episode 0 is invalid
    records = [_record(100 + e, 0.1 * e, 8 if e < 10 else 5, invalid=(3,) if e == 0 else ())
               for e in range(11)]  # fmt: skip
    t, low, mid, high, two_sigma = figures._error_band(records)
    assert t == pytest.approx(0.2 * np.arange(8))
    errors = 0.1 * np.arange(11)
    assert mid[0, 1] == pytest.approx(0.5) and low[0, 1] == pytest.approx(0.1)
    assert high[0, 1] == pytest.approx(0.9)  # numpy's linear 10th / 90th percentiles of 11
    assert mid[3, 1] == pytest.approx(np.median(errors[1:]))  # episode 0 invalid there
    assert mid[6, 1] == pytest.approx(np.median(errors[:10]))  # episode 10 has ended
    assert two_sigma[0] == pytest.approx(2 * np.sqrt([1e-4, 4e-4, 1e-2]))
    assert np.all(mid[:, [0, 2]] == 0.0)


def test_plot_errors_all_episodes_or_chosen_by_index(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    saved = _capture(monkeypatch)
    records = [_record(1000 + e, 0.05 * e, 6) for e in range(4)]
    figures.plot_errors(records, tmp_path / "errors.png")
    title = saved[-1].axes[0].get_title()
    assert "4 episodes" in title and "10-90 %" in title
    figures.plot_errors(records, tmp_path / "errors.png", episodes=[1, 3])
    labels = saved[-1].axes[0].get_legend_handles_labels()[1]
    assert "episode 1 (seed 1001)" in labels and "episode 3 (seed 1003)" in labels
    assert "episodes 1, 3" in saved[-1].axes[0].get_title()
    figures.plot_errors(records, tmp_path / "errors.png", 2)  # the old positional form
    assert "episode 2" in saved[-1].axes[0].get_title()
    with pytest.raises(ValueError, match="out of range"):
        figures.plot_errors(records, tmp_path / "errors.png", episodes=[4])


def test_plot_errors_writes_a_png(tmp_path: Path) -> None:
    path = figures.plot_errors([_record(1, 0.1, 5), _record(2, -0.1, 5)], tmp_path / "e.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
