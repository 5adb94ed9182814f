"""``radar-ego replay`` end to end on simulated recordings written in the real layouts.

The simulated reference clock runs ``clock_offset`` ahead of the radars' and reads the
speed 1.15 % low (as measured on real CAN data); replay must recover both.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.datasets import ReferenceOdometry
from radar_ego_env.datasets.sample import (
    simulate_drive,
    truth_state,
    write_radarscenes,
    write_tables,
)
from radar_ego_env.evaluation.replay.run import estimate_clock_offset

OFFSET_TOLERANCE_S = 0.005  # stated accuracy of the clock-offset estimate (5 ms)


@pytest.fixture(scope="module")
def radarscenes_sequence(tmp_path_factory):
    drive = simulate_drive(duration=12.0, seed=7, clock_offset=0.11, speed_scale=0.9885)
    return write_radarscenes(tmp_path_factory.mktemp("rs"), drive)


def read_cycles_csv(path):
    with open(path) as f:
        header = f.readline().strip().split(",")
    return header, np.loadtxt(path, delimiter=",", skiprows=1)


@pytest.mark.slow
def test_replay_radarscenes_recovers_clock_offset_and_speed_scale(
    radarscenes_sequence, tmp_path, capsys
):
    out = tmp_path / "out"
    assert main(["replay", str(radarscenes_sequence), "--out", str(out), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "clock_offset_s" in printed and "wrote" in printed
    m = json.loads((out / "metrics.json").read_text())
    assert abs(m["clock_offset_s"] - 0.11) < OFFSET_TOLERANCE_S
    assert not m["clock_offset_at_search_bound"]
    assert m["reference_speed_scale"] == pytest.approx(0.9885, abs=0.002)
    assert m["valid_fraction"] > 0.95
    # aligned and speed-scaled, the estimate matches; unaligned it does not
    assert m["vx_rmse_speed_scaled"] < 0.06
    assert m["vx_rmse_unaligned"] > 2 * m["vx_rmse_speed_scaled"]
    assert m["yaw_rate_rmse"] < 0.015
    assert m["vy_rmse"] is None  # RadarScenes' odometry has no lateral speed
    assert m["stationary_precision"] > 0.95 and m["stationary_recall"] > 0.9
    assert m["nees_dof"] == 2 and m["nees"] > 0 and m["nees_before_noise_fit"] > 0
    assert m["noise_fit"]["success"]
    assert m["seconds_per_cycle"] > 0
    header, rows = read_cycles_csv(out / "cycles.csv")
    assert header[:3] == ["time", "time_reference", "valid"]
    assert rows.shape == (m["groups"], len(header))
    assert np.allclose(rows[:, 1] - rows[:, 0], m["clock_offset_s"])
    for name in ("replay_estimate.png", "replay_errors.png", "replay_trajectory.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_replay_table_with_calibration(tmp_path):
    drive = simulate_drive(
        duration=14.0,
        seed=8,
        clock_offset=-0.08,
        straight_until=8.0,
        mount_yaw_error={2: np.deg2rad(0.5), 3: np.deg2rad(-0.5)},
    )
    paths = write_tables(tmp_path / "tables", drive, "parquet")
    out = tmp_path / "out"
    argv = ["replay", str(paths["detections"]), "--mounts", str(paths["mounts"]),
            "--reference", str(paths["reference"]), "--calibrate", "--dof", "2",
            "--out", str(out), "--no-progress", "--no-figures"]  # fmt: skip
    assert main(argv) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["format"] == "table"
    assert abs(m["clock_offset_s"] + 0.08) < OFFSET_TOLERANCE_S
    cal = m["calibration"]
    assert cal["status"] == "CONVERGED"
    truth = np.deg2rad([0.0, 0.5, -0.5, 0.0])
    z = (np.array(cal["yaw_offset_rad"]) - truth) / np.array(cal["yaw_offset_std_rad"])
    assert np.all(np.abs(z) < 4.0), z
    assert not (out / "replay_estimate.png").exists()


def test_clock_offset_estimator_on_exact_signals():
    t = np.arange(0.0, 20.0, 0.02)
    state = truth_state(t)
    ref_t = np.arange(-1.0, 21.0, 0.01)
    true_offset = 0.137
    truth = truth_state(ref_t - true_offset)
    reference = ReferenceOdometry.from_arrays(
        ref_t, np.zeros_like(ref_t), np.zeros_like(ref_t), np.zeros_like(ref_t),
        1.02 * truth[:, 1], truth[:, 0],
    )  # fmt: skip
    cov = np.tile(np.diag([1e-4, 1e-3, 0.0]), (t.size, 1, 1))
    a = estimate_clock_offset(t, state, cov, np.ones(t.size, bool), reference)
    assert a.offset_s == pytest.approx(true_offset, abs=5e-4)
    assert a.speed_scale == pytest.approx(1.02, abs=1e-3)
    assert not a.at_bound and a.n_samples > 900


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["replay", "{tmp}/missing"], ["not found"]),
        (["replay", "{tables}/detections.csv"], ["--mounts"]),
        (["replay", "{seq}", "--reference", "{tables}/reference.csv"], ["--reference"]),
        (["replay", "{tables}/detections.csv", "--mounts", "{tmp}/nope.csv"], ["--mounts"]),
        (["replay", "{seq}", "--dof", "4"], ["--dof"]),
        (["replay", "{broken}"], ["radar_data.h5", "HDF5"]),
    ],
)
def test_replay_bad_input_is_one_line_exit_2(tmp_path, small_drive, capsys, argv, words):
    seq = write_radarscenes(tmp_path / "good", small_drive)
    tables = write_tables(tmp_path / "tables", small_drive, "csv")["detections"].parent
    broken = write_radarscenes(tmp_path / "broken", small_drive)
    (broken / "radar_data.h5").write_bytes(b"not hdf5")
    fill = {"tmp": tmp_path, "tables": tables, "seq": seq, "broken": broken}
    args = [a.format(**fill) for a in argv] + ["--out", str(tmp_path / "out"), "--no-progress"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and err.startswith("radar-ego")
    for word in words:
        assert word in err
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_replay_without_reference_still_estimates(tmp_path, small_drive):
    paths = write_tables(tmp_path / "tables", small_drive, "csv")
    out = tmp_path / "out"
    argv = ["replay", str(paths["detections"]), "--mounts", str(paths["mounts"]),
            "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["valid_fraction"] > 0.9
    assert "clock_offset_s" not in m and "vx_rmse" not in m
    assert m["stationary_precision"] > 0.9  # labels come with the table
    assert (out / "replay_trajectory.png").exists()


def test_replay_out_policy(tmp_path, small_drive, capsys):
    paths = write_tables(tmp_path / "tables", small_drive, "csv")
    out = tmp_path / "out"
    out.mkdir()
    (out / "replay_estimate.png").write_text("old")
    (out / "notes.txt").write_text("mine")
    base = ["replay", str(paths["detections"]), "--mounts", str(paths["mounts"]),
            "--out", str(out), "--no-progress", "--no-figures"]  # fmt: skip
    assert main(base) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert main([*base, "--overwrite"]) == 0
    # the previous run's figure is gone (not rewritten with --no-figures), other files stay
    assert not (out / "replay_estimate.png").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "metrics.json").exists()


def test_replay_filter_is_consistent_where_groups_are_not(radarscenes_sequence):
    """The asynchronous filter (default) and the sliding groups on the same recording:
    both recover the clock offset and track the reference; the groups' covariance omits
    the motion's change within a group (NEES well above 2), the filter's does not."""
    from radar_ego_env.evaluation.replay.run import load_recording, replay

    recording = load_recording(radarscenes_sequence, "radarscenes", None, None)
    runs = {
        name: replay(recording, dof=2, async_estimator=name, progress=False).metrics
        for name in ("filter", "groups")
    }
    for m in runs.values():
        assert abs(m["clock_offset_s"] - 0.11) < OFFSET_TOLERANCE_S
        assert m["yaw_rate_rmse"] < 0.015 and m["vx_rmse_speed_scaled"] < 0.06
        assert m["groups"] == len(recording.cycles)  # one estimate per radar cycle
    assert runs["filter"]["async_estimator"] == "filter"
    assert 1.0 < runs["filter"]["nees"] < 2.8 < runs["groups"]["nees"], runs
    with pytest.raises(ValueError, match="async_estimator"):
        replay(recording, async_estimator="kalman", progress=False)
