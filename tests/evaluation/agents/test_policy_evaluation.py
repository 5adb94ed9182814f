"""evaluate with the continuous-action controllers: configuration, control metrics, delta."""

from __future__ import annotations

import json

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.agents.controllers import LaneKeepingController, PilotController
from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy
from radar_ego_env.evaluation.loop.closed_loop import DELTA_METRICS, delta_metrics
from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings, run_episode
from radar_ego_env.evaluation.metrics.control import CONTROL_METRICS, metric_options
from radar_ego_env.evaluation.report.tables import comparison_table


def records(mode: str, lateral: list[float], returns: list[float]) -> list[EpisodeRecord]:
    out = []
    for seed, (lat, ret) in enumerate(zip(lateral, returns, strict=True)):
        control = dict.fromkeys(CONTROL_METRICS, 0.0) | {"lateral_error_rms": lat}
        out.append(EpisodeRecord(seed=seed, mode=mode, episode_return=ret, control=control))
    return out


def test_delta_block_is_the_paired_difference_with_verdicts() -> None:
    truth = records("truth", [0.20, 0.30, 0.21, 0.25, 0.31, 0.24], [10, 11, 12, 13, 14, 15])
    radar = records("radar", [0.31, 0.42, 0.28, 0.35, 0.40, 0.33], [10, 11, 12, 13, 14, 15.01])
    delta = delta_metrics(truth, radar)
    assert set(delta) == set(DELTA_METRICS)
    lateral = delta["lateral_error_rms"]
    # by hand: differences 0.11 0.12 0.07 0.10 0.09 0.09, mean 0.58 / 6; truth mean 1.51 / 6
    assert lateral["mean"] == pytest.approx(0.58 / 6)
    assert lateral["relative"] == pytest.approx(0.58 / 1.51)
    assert lateral["ci95"][0] > 0 and lateral["significant"] and lateral["n"] == 6
    # issue 19: margins in metres (0.10 m equivalent, 0.20 m material), not +25 %: a
    # +0.097 m change whose interval crosses the margin is inconclusive
    assert lateral["margin"] == 0.10 and lateral["materiality"] == 0.20
    assert lateral["verdict"] == "inconclusive"
    assert delta["episode_return"]["verdict"] == "descriptive"  # reward: no physical unit
    assert delta["steering_rms"]["verdict"] == "equivalent"  # all zero differences
    assert delta["collision_rate"]["verdict"] == "inconclusive"  # 0 of 6: exact bounds
    with pytest.raises(ValueError, match="paired"):
        delta_metrics(truth, radar[::-1])


def test_metric_options_follow_the_policy() -> None:
    pilot = metric_options(PilotController(), 5.0)
    assert pilot["target_speed"] == 20.0 and pilot["skip_steps"] == 0
    assert pilot["dt"] == 0.2 and pilot["time_gap"] == 1.5 and pilot["standstill_gap"] == 5.0
    lk = metric_options(LaneKeepingController(), 10.0)
    assert lk["target_speed"] is None and lk["skip_steps"] == 60  # SETTLE_TIME 6 s at 10 Hz
    assert lk["time_gap"] is None


def test_configure_for_policy_sets_the_pilot_action_and_features() -> None:
    settings = RunSettings(
        "RadarEgo/highway-fast-v0",
        policy="pilot",
        config={"duration": 5},
        ego_motion={"extra_features": ["valid", "yaw_rate"]},
    )
    configured = configure_for_policy(settings)
    assert configured.config["action"]["type"] == "ContinuousAction"
    assert configured.config["observation"]["type"] == "Kinematics"
    assert configured.config["duration"] == 5
    assert configured.ego_motion["extra_features"] == [
        *("valid", "yaw_rate", "vx_body", "vy_body", "slip_angle")
    ]
    assert configure_for_policy(configured) == configured  # idempotent
    other = RunSettings("RadarEgo/highway-fast-v0", policy="controller")
    assert configure_for_policy(other) is other


def test_both_runs_record_control_metrics_from_info() -> None:
    settings = configure_for_policy(
        RunSettings("RadarEgo/highway-fast-v0", policy="pilot", config={"duration": 3})
    )
    truth = run_episode(settings, seed=5, mode="truth")
    radar = run_episode(settings, seed=5, mode="radar")
    for record in (truth, radar):
        assert set(record.control) == set(CONTROL_METRICS)
        assert np.isfinite(record.control["lateral_error_rms"])
        assert record.control["speed_error_rms"] > 0  # spawns off the 20 m/s target
    # same seed, default radar: nearly the same drive
    assert radar.control["lateral_error_rms"] == pytest.approx(
        truth.control["lateral_error_rms"], abs=0.05
    )


def test_cli_pilot_writes_delta_and_records_the_action(tmp_path, capsys) -> None:
    out = tmp_path / "pilot"
    argv = ["evaluate", "--env", "highway-fast-v0", "--policy", "pilot", "--episodes", "2"]
    argv += ["--config", '{"duration": 2, "vehicles_count": 5}', "--out", str(out)]
    assert main([*argv, "--no-figures", "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"truth", "radar", "delta", "verdict", "episodes"}  # issue 19
    for key in CONTROL_METRICS:
        assert key in metrics["truth"] and key in metrics["radar"]
    assert set(metrics["delta"]["lateral_error_rms"]) >= {
        *("mean", "ci95", "significant", "relative", "n", "verdict", "margin", "materiality")
    }
    run = json.loads((out / "run.json").read_text())
    assert run["policy_env"]["action"]["type"] == "ContinuousAction"
    assert run["settings"]["config"]["action"]["type"] == "ContinuousAction"
    assert "slip_angle" in run["policy_env"]["extra_features"]
    printed = capsys.readouterr().out
    assert "radar - truth [95% CI]" in printed and "lateral_error_rms" in printed


@pytest.mark.parametrize(
    ("env_id", "policy", "match"),
    [
        ("two-way-v0", "pilot", "cannot drive two-way-v0.*highway-fast-v0"),
        ("highway-fast-v0", "lane-keeping", "lane-keeping-v0"),
    ],
)
def test_cli_unsupported_scenario_is_one_line_before_any_output(
    tmp_path, capsys, env_id: str, policy: str, match: str
) -> None:
    out = tmp_path / "never"
    argv = ["evaluate", "--env", env_id, "--policy", policy, "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("radar-ego: error:")
    import re

    assert re.search(match, err), err
    assert not out.exists()


def test_comparison_table_shows_delta_and_verdict() -> None:
    truth = records("truth", [0.20, 0.30, 0.21], [10, 11, 12])
    radar = records("radar", [0.31, 0.42, 0.28], [10, 11, 12])
    metrics = {
        "truth": {"episode_return": 11.0, "lateral_error_rms": 0.2367},
        "radar": {"episode_return": 11.0, "lateral_error_rms": 0.3367, "nees": 3.0},
        "delta": delta_metrics(truth, radar),
    }
    lines = comparison_table(metrics).splitlines()
    lateral = next(line for line in lines if line.startswith("lateral_error_rms"))
    assert "+0.1000 [" in lateral and lateral.rstrip().endswith(
        metrics["delta"]["lateral_error_rms"]["verdict"]
    )
