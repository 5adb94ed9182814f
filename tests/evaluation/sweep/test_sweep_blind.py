"""``radar-ego sweep --arms truth,radar,blind``: the blind arm at every point, as evaluate."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.loop.arms import DELTA_METRICS
from radar_ego_env.evaluation.loop.closed_loop import evaluate
from radar_ego_env.evaluation.loop.rollout import RunSettings, episode_seeds
from radar_ego_env.evaluation.metrics.verdict import OVERALL_VERDICTS
from radar_ego_env.evaluation.sweep import run as sweep_module

ENV = "highway-fast-v0"
ARGS = [
    "sweep", "--env", ENV, "--policy", "pilot", "--duration", "2", "--max-steps", "3",
    "--episodes", "2", "--seed", "5", "--vary", "faults.mount_yaw_error=0,0.08",
    "--arms", "truth,radar,blind", "--no-progress", "--no-figures",
]  # fmt: skip


@pytest.fixture(scope="module")
def blind_sweep(tmp_path_factory: pytest.TempPathFactory, counted_sweep) -> dict[str, Any]:
    """A 2-point, 2-episode sweep with the blind arm, counting the episode runs."""
    return counted_sweep(ARGS, tmp_path_factory.mktemp("sweep") / "blind")


def test_blind_runs_once_per_seed_shared_by_the_points(blind_sweep: dict[str, Any]) -> None:
    seeds = episode_seeds(5, 2)
    modes = [(mode, seed) for mode, seed, _ in blind_sweep["calls"]]
    # blind, like the truth, does not see the radar: one run per seed for both points
    assert sorted(m for m in modes if m[0] == "blind") == sorted(("blind", s) for s in seeds)
    assert sorted(m for m in modes if m[0] == "truth") == sorted(("truth", s) for s in seeds)
    assert len([m for m in modes if m[0] == "radar"]) == 4
    data = blind_sweep["json"]
    assert data["arms"] == ["truth", "radar", "blind"]
    first, second = data["points"]
    assert first["blind"] == second["blind"]
    for point in data["points"]:
        assert set(point) >= {"blind", "value", "truth_value", "verdict"}
        assert point["verdict"]["verdict"] in OVERALL_VERDICTS
        assert set(point["ci95"]) == {"truth", "radar", "blind"}


def test_blind_drives_as_the_truth_without_conditions(blind_sweep: dict[str, Any]) -> None:
    """highway-env's kinematic car does what the pilot's model predicts (docs/driving.md):
    with no condition the blind arm is the truth arm, so exact ego motion buys nothing."""
    point = blind_sweep["json"]["points"][0]
    for name in ("lateral_error_rms", "steering_rms", "speed_error_rms", "episode_return"):
        assert point["blind"][name] == pytest.approx(point["truth"][name], abs=1e-12)
        assert point["truth_value"][name]["mean"] == pytest.approx(0.0, abs=1e-12)


def test_value_and_verdict_match_evaluate_at_the_same_seeds(
    blind_sweep: dict[str, Any],
) -> None:
    """The point with the 0.08 rad mounting error, judged as ``evaluate`` judges it."""
    point = blind_sweep["json"]["points"][1]
    settings = RunSettings(
        f"RadarEgo/{ENV}",
        policy="pilot",
        config={"duration": 2},
        faults={"mount_yaw_error": 0.08},
        max_steps=3,
    )
    result = evaluate(
        settings, episodes=2, seed=5, progress=False, arms=("truth", "radar", "blind")
    )
    for block in ("delta", "value", "truth_value"):
        for name in DELTA_METRICS:
            ours, theirs = point[block][name], result.metrics[block][name]
            assert ours["verdict"] == theirs["verdict"], (block, name)
            # sweep.json stores a non-finite number as null
            mean = math.nan if ours["mean"] is None else ours["mean"]
            ci = [math.nan if v is None else v for v in ours["ci95"]]
            assert mean == pytest.approx(theirs["mean"], abs=1e-9, nan_ok=True), (block, name)
            assert ci == pytest.approx(theirs["ci95"], abs=1e-9, nan_ok=True), (block, name)
    assert point["verdict"]["verdict"] == result.metrics["verdict"]["verdict"]
    assert point["verdict"]["because"] == result.metrics["verdict"]["because"]
    # the value is blind - radar: the difference of the two arms' means (no episode NaN)
    for name in ("lateral_error_rms", "lane_departures"):
        difference = point["blind"][name] - point["radar"][name]
        assert point["value"][name]["mean"] == pytest.approx(difference, abs=1e-9)


def test_csv_and_table_carry_the_blind_arm(
    blind_sweep: dict[str, Any], capsys: pytest.CaptureFixture[str]
) -> None:
    with (blind_sweep["out"] / "sweep.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    lateral = [r for r in rows if r["metric"] == "lateral_error_rms"]
    points = blind_sweep["json"]["points"]
    assert [r["verdict"] for r in lateral] == [p["verdict"]["verdict"] for p in points]
    for row, point in zip(lateral, points, strict=True):
        assert float(row["blind_mean"]) == pytest.approx(point["blind"]["lateral_error_rms"])
        value = point["value"]["lateral_error_rms"]
        assert float(row["value_mean"]) == pytest.approx(value["mean"])
        assert row["value_verdict"] == value["verdict"]
    text = sweep_module.format_summary(blind_sweep["json"])
    assert "value episode_return" in text and points[1]["verdict"]["verdict"] in text


def test_a_sweep_with_other_arms_is_refused_and_blind_needs_a_model(
    blind_sweep: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = blind_sweep["out"]
    before = (out / "sweep.json").read_text()
    two_arms = [a if a != "truth,radar,blind" else "truth,radar" for a in ARGS]
    assert main([*two_arms, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "holds a sweep with other settings (arms)" in err, err
    assert (out / "sweep.json").read_text() == before
    never = tmp_path / "never"
    controller = [a if a != "pilot" else "controller" for a in ARGS]
    assert main([*controller, "--out", str(never)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "the blind arm needs a policy with a model" in err, err
    assert not never.exists()
