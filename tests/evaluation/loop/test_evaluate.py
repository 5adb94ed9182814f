"""Truth-vs-radar evaluation: seeds, per-cycle records, workers, held estimates."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.envs.vehicle_classes import pristine_values
from radar_ego_env.evaluation.loop.closed_loop import evaluate
from radar_ego_env.evaluation.loop.rollout import (
    RunSettings,
    base_env_id,
    episode_seeds,
    run_episode,
    validate_env_id,
)
from radar_ego_env.kinematics import hold_last_valid

CONFIG = {"duration": 2, "vehicles_count": 5}


def test_episode_seeds_are_deterministic_and_distinct() -> None:
    assert episode_seeds(7, 5) == episode_seeds(7, 5)
    assert len(set(episode_seeds(7, 50))) == 50
    assert episode_seeds(7, 3) != episode_seeds(8, 3)
    assert episode_seeds(7, 3) == episode_seeds(7, 6)[:3]
    with pytest.raises(ValueError, match="positive"):
        episode_seeds(0, 0)


def test_env_ids() -> None:
    assert base_env_id("RadarEgo/merge-v1") == "merge-v1"
    assert base_env_id("radar_ego_env:RadarEgo/merge-v1") == "merge-v1"
    assert validate_env_id("highway-fast-v0") == "RadarEgo/highway-fast-v0"
    with pytest.raises(ValueError, match="unknown environment id"):
        validate_env_id("RadarEgo/highway-slow-v9")


def test_held_estimates() -> None:
    est = np.array([[9, 9, 9], [1, 2, 3], [np.nan, 0, 0], [7, 7, 7], [5, 5, 5]], float)
    valid = np.array([False, True, True, False, True])
    expected = [[0, 0, 0], [1, 2, 3], [1, 2, 3], [1, 2, 3], [5, 5, 5]]
    np.testing.assert_array_equal(hold_last_valid(est, valid).states, expected)


def test_radar_run_records_every_sub_step_with_truth_from_the_simulator() -> None:
    # Synchronous radars: one cycle of all radars per sub-step (the cycle count and times
    # below); the unsynchronised default's clocks are tested in tests/wrappers.
    settings = RunSettings(
        "RadarEgo/highway-fast-v0", policy="idle", config=CONFIG, radar={"timing": "substep"}
    )
    record = run_episode(settings, seed=2, mode="radar")
    assert record.steps == 2
    assert record.cycles == 1 + 2 * 5
    np.testing.assert_allclose(np.diff(record.time), 0.2)
    # IDLE on a straight highway: no yaw, no side slip; the speed is the MDP target speed.
    np.testing.assert_allclose(record.truth[:, 0], 0.0, atol=1e-12)
    np.testing.assert_allclose(record.truth[:, 2], 0.0, atol=1e-12)
    assert record.mean_speed == pytest.approx(np.mean(record.truth[5::5, 1]), rel=0.05)
    # The radar estimate is close to the truth, within a few reported sigmas.
    std = np.sqrt(np.diagonal(record.covariance, axis1=1, axis2=2))
    assert np.all(np.abs(record.estimate[:, 1] - record.truth[:, 1]) < 6 * std[:, 1] + 1e-3)
    # Every cycle, the reset one too, carries its detections and labels (road edges are
    # always in view on a highway).
    assert np.all(record.detections > 0)
    assert record.confusion.sum() == record.detections.sum()
    assert np.all(record.confusion[:, 0] > 0)  # stationary reflections used as stationary


@pytest.mark.slow
def test_workers_give_the_same_result_as_one_process() -> None:
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="controller", config=CONFIG)
    serial = evaluate(settings, episodes=2, seed=11, workers=1, progress=False)
    parallel = evaluate(settings, episodes=2, seed=11, workers=2, progress=False)
    assert serial.seeds == parallel.seeds
    for a, b in zip(serial.radar, parallel.radar, strict=True):
        np.testing.assert_array_equal(a.estimate, b.estimate)
        np.testing.assert_array_equal(a.truth, b.truth)
    assert serial.metrics["radar"]["vx_rmse"] == parallel.metrics["radar"]["vx_rmse"]


def test_runs_do_not_depend_on_an_intersection_env_made_before(monkeypatch) -> None:
    """highway-env's (1.12) intersection env sets IDM parameters on the shared IDMVehicle
    class for the rest of the process; an episode must still run as in a fresh (worker)
    process. The test sets them itself, so it does not depend on upstream keeping that."""
    from highway_env.vehicle.behavior import IDMVehicle

    for cls, values in pristine_values().items():  # start pristine, undo all at teardown
        for name, value in values.items():
            monkeypatch.setattr(cls, name, value)
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="controller", config=CONFIG)
    seed = episode_seeds(11, 1)[0]
    fresh = run_episode(settings, seed, "radar")
    left = {"DISTANCE_WANTED": 7, "COMFORT_ACC_MAX": 6}  # the intersection's tuning
    for name, value in left.items():
        monkeypatch.setattr(IDMVehicle, name, value)
    after = run_episode(settings, seed, "radar")
    np.testing.assert_array_equal(after.truth, fresh.truth)
    np.testing.assert_array_equal(after.estimate, fresh.estimate)
    assert after.episode_return == fresh.episode_return
    # The caller's class state is given back.
    assert {name: getattr(IDMVehicle, name) for name in left} == left


def test_evaluate_rejects_bad_counts() -> None:
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config=CONFIG)
    with pytest.raises(ValueError, match="episodes"):
        evaluate(settings, episodes=0)
    with pytest.raises(ValueError, match="workers"):
        evaluate(settings, episodes=1, workers=0)


def test_mount_yaw_error_shows_as_rotated_velocity_and_inconsistent_nees() -> None:
    """All radars turned by delta: the estimated velocity is the true one rotated by delta.

    Boresights really at beta + delta but believed at beta put every target delta off in
    azimuth, so the estimator sees the velocity rotated: vy_err ~ -vx sin(delta) (sign
    aside, its size is |vx| delta), and the NEES, blind to the bias, blows up.
    """
    delta = 0.05  # rad
    base = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config=CONFIG)
    faulty = RunSettings(
        "RadarEgo/highway-fast-v0", policy="idle", config=CONFIG,
        faults={"mount_yaw_error": delta},
    )  # fmt: skip
    clean = evaluate(base, episodes=1, seed=5, progress=False)
    broken = evaluate(faulty, episodes=1, seed=5, progress=False)
    record = broken.radar[0]
    # the estimate is NaN in cycles the asynchronous filter gates (held, not estimated)
    vy_error = np.nanmean(record.estimate[:, 2] - record.truth[:, 2])
    expected = np.mean(record.truth[:, 1]) * np.sin(delta)
    assert abs(vy_error) == pytest.approx(expected, rel=0.3)
    assert broken.metrics["radar"]["nees"] > 10 * clean.metrics["radar"]["nees"]
    assert clean.metrics["radar"]["nees"] < 3 * clean.metrics["radar"]["nees_dof"]
