"""``radar-ego replay`` on a ROS bag and on a nuScenes scene written in their real layouts:
the format found from the path, the loaders' options on the command line, the clock offset
recovered and the estimate tracking the reference; options of the wrong format refused."""

from __future__ import annotations

import json

import pytest
from _nuscenes import write_nuscenes
from _rosbags import write_rosbag

from radar_ego_env.cli import main
from radar_ego_env.datasets.sample import simulate_drive

pytest.importorskip("rosbags")
OFFSET_TOLERANCE_S = 0.005  # stated accuracy of the clock-offset estimate (docs/datasets.md)
CLOCK_OFFSET_S = 0.06


@pytest.fixture(scope="module")
def drive():
    return simulate_drive(duration=6.0, seed=4, clock_offset=CLOCK_OFFSET_S)


def _replay(args, out):
    assert main(["replay", *args, "--out", str(out), "--no-progress", "--no-figures"]) == 0
    return json.loads((out / "metrics.json").read_text())


def test_replay_rosbag(drive, tmp_path):
    bag = write_rosbag(
        tmp_path / "drive.bag", drive, ros=1, base_ahead=1.4, radar_3_approaching_positive=False
    )
    m = _replay([str(bag), "--reference-point", "-1.4", "0"], tmp_path / "out")
    assert abs(m["clock_offset_s"] - CLOCK_OFFSET_S) < OFFSET_TOLERANCE_S
    assert m["yaw_rate_rmse"] < 0.015 and m["vx_rmse"] < 0.06
    assert m["vy_rmse"] is not None and m["vy_rmse"] < 0.06  # odometry has vy (0 at the axle)
    assert m.get("stationary_precision") is None  # PointCloud2 carries no labels


def test_replay_nuscenes(drive, tmp_path):
    root = write_nuscenes(tmp_path / "nuscenes", drive)
    m = _replay([str(root), "--scene", "scene-0001"], tmp_path / "out")
    # ego_pose shares the radars' clock; the reference is differentiated poses
    assert abs(m["clock_offset_s"]) < OFFSET_TOLERANCE_S
    assert m["yaw_rate_rmse"] < 0.015 and m["vx_rmse"] < 0.08


def test_wrong_options_are_refused_before_any_work(drive, tmp_path, capsys):
    root = write_nuscenes(tmp_path / "nuscenes", drive)
    out = tmp_path / "out"
    for args, message in (
        ([str(root), "--radar-topic", "/radar"], "'radar_topics' is not for nuscenes"),
        ([str(root), "--reference", str(root)], "--reference is for tables"),
        ([str(root), "--format", "rosbag"], "not a ROS bag"),
    ):
        assert main(["replay", *args, "--out", str(out), "--no-progress"]) == 2
        assert message in capsys.readouterr().err
    assert not out.exists() or not any(out.iterdir())


def test_replay_nuscenes_can_bus_with_calibration(drive, tmp_path):
    root = write_nuscenes(tmp_path / "nuscenes", drive)
    args = [str(root), "--scene", "scene-0001", "--nuscenes-reference", "can_bus", "--calibrate"]
    m = _replay(args, tmp_path / "out")
    assert abs(m["clock_offset_s"]) < OFFSET_TOLERANCE_S
    assert m["yaw_rate_rmse"] < 0.015 and m["vx_rmse"] < 0.06
    assert m["calibration"]["status"]
