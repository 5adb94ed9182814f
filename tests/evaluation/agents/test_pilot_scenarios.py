"""The pilot on merge and roundabout (ContinuousAction there: ``highway.make_base_env``).

merge-v1: equivalent to the truth on the default radar, materially worse laterally with a
mounting-yaw error, judged by the ``"delta"`` verdicts (TOST within the margins of
``stats.DEFAULT_CRITERIA`` / significant and material), as ``test_sensitivity.py`` does for
highway. Short episodes (8 s: the first lane change and the approach to the merge) keep CI
time small. roundabout-v1: the pilot runs there (it has no yielding or route logic, so it
collides in most episodes, on the truth as on the radar; docs/environments.md).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from radar_ego_env.evaluation import RunSettings, evaluate

MERGE = RunSettings("RadarEgo/merge-v1", policy="pilot", max_steps=40)
# issue 19: the reward is descriptive and 0 collisions in 6 episodes inconclusive (exact)
DRIVING = ("lateral_error_rms", "steering_rms")


def deltas(settings: RunSettings, episodes: int = 6) -> dict[str, dict]:
    return evaluate(settings, episodes=episodes, seed=3, progress=False).metrics["delta"]


@pytest.mark.slow
def test_pilot_on_merge_with_the_default_radar_is_equivalent_to_the_truth() -> None:
    delta = deltas(MERGE)
    for metric in (*DRIVING, "speed_error_rms", "lane_departures"):
        assert delta[metric]["verdict"] == "equivalent", (metric, delta[metric])


@pytest.mark.slow
def test_pilot_on_merge_sees_a_mounting_yaw_error() -> None:
    delta = deltas(replace(MERGE, faults={"mount_yaw_error": 0.08}))
    assert delta["lateral_error_rms"]["verdict"] == "degraded", delta["lateral_error_rms"]


def test_pilot_runs_on_the_roundabout() -> None:
    settings = RunSettings("RadarEgo/roundabout-v1", policy="pilot", max_steps=25)
    result = evaluate(settings, episodes=2, seed=1, progress=False)
    assert result.settings.config["action"]["type"] == "ContinuousAction"
    for run in ("truth", "radar"):
        metrics = result.metrics[run]
        assert metrics["episodes"] == 2 and metrics["mean_steps"] > 3
        assert np.isfinite(metrics["lateral_error_rms"]) and np.isfinite(metrics["steering_rms"])
    assert result.metrics["radar"]["valid_fraction"] > 0.9
    assert result.metrics["delta"]["lateral_error_rms"]["verdict"] != "degraded"
