"""nuScenes' layout written here (tables + binary radar PCDs) read back against the simulated
truth; the PCD reader; the ego-pose derivative against its error bound; one-line errors."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from _nuscenes import CHANNEL, EMPTY_CYCLE, PCD_HEADER, kept_mask, write_nuscenes

from radar_ego_env.datasets import DatasetFormatError, load_nuscenes, read_pcd
from radar_ego_env.datasets.nuscenes import local_quadratic_derivative
from radar_ego_env.datasets.sample import truth_state

HALF_WINDOW = 0.25  # the loader's default, s


@pytest.fixture(scope="module")
def dataroot(tmp_path_factory, small_drive):
    return write_nuscenes(tmp_path_factory.mktemp("nuscenes"), small_drive)


def _angle_error(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def test_round_trip(dataroot, small_drive):
    drive = small_drive
    rec = load_nuscenes(dataroot, scene="scene-0001")
    assert rec.name == "scene-0001" and rec.metadata["log"]["vehicle"] == "n008"
    assert rec.sensor_ids == (
        "RADAR_FRONT",
        "RADAR_FRONT_LEFT",
        "RADAR_FRONT_RIGHT",
        "RADAR_BACK_LEFT",
    )
    sid_of = {ch: sid for sid, ch in CHANNEL.items()}
    want = np.array([drive.mounts[sid_of[ch]] for ch in rec.sensor_ids])
    assert np.allclose(rec.mounts[:, :2], want[:, :2], atol=1e-12)
    assert np.all(_angle_error(rec.mounts[:, 2], want[:, 2]) < 1e-12)
    assert len(rec.cycles) == len(drive.cycles) and not rec.has_labels
    t0 = drive.cycles[0]["time"]
    for k, (got, c) in enumerate(zip(rec.cycles, drive.cycles, strict=True)):
        assert got.time == pytest.approx(c["time"] - t0, abs=1e-9)
        keep = kept_mask(drive, k)  # devkit filters: invalid_state 0, ambig_state 3
        assert len(got) == keep.sum()
        if k == EMPTY_CYCLE:
            continue
        assert rec.sensor_ids[int(got.sensor[0])] == CHANNEL[c["sensor_id"]]
        # raw (vx, vy) projected on the line of sight: the written tangential part and the
        # compensated velocities leave no trace; float32 rounding only
        assert np.max(_angle_error(got.azimuth, c["azimuth"][keep])) < 1e-6
        assert np.allclose(got.radial_velocity, c["vr"][keep], rtol=1e-6, atol=1e-5)
        assert np.allclose(got.range, c["range"][keep], rtol=1e-6)
    assert len(rec.cycles[EMPTY_CYCLE]) == 0


def test_reference_from_ego_poses_within_the_derivative_bound(dataroot, small_drive):
    """The LIDAR_TOP ego poses (rear axle, 20 Hz) differentiated by a local quadratic over
    +-h: for a symmetric window the error is at most max|f'''| h^2 / 6 (the cubic term
    through sum(tau^4) / sum(tau^2) <= h^2), f''' from the simulated drive's closed form."""
    rec = load_nuscenes(dataroot, scene="scene-0001")
    ref = rec.reference
    t0 = small_drive.cycles[0]["time"]
    t = ref.time + t0
    assert np.allclose(np.diff(ref.time), 0.05, atol=1e-6)  # the lidar's, not the cameras'
    pose = small_drive.pose(t)
    assert np.allclose(ref.x, pose[:, 0], atol=1e-9) and np.allclose(ref.y, pose[:, 1], atol=1e-9)
    truth = truth_state(t)
    interior = (ref.time >= ref.time[0] + HALF_WINDOW) & (ref.time <= ref.time[-1] - HALF_WINDOW)
    assert interior.sum() > 50
    # vx = 11 + 4 sin(2 pi t / 7), yaw_rate = 0.15 sin(2 pi t / 5 + 0.3)
    a_v, w_v, a_w, w_w = 4.0, 2 * np.pi / 7, 0.15, 2 * np.pi / 5
    v_max, w_max = 15.0, a_w
    # second derivative of the map-frame velocity vx (cos yaw, sin yaw), bounded termwise
    jerk = a_v * w_v**2 + 2 * a_v * w_v * w_max + v_max * (a_w * w_w + w_max**2)
    bound_v = jerk * HALF_WINDOW**2 / 6
    bound_w = a_w * w_w**2 * HALF_WINDOW**2 / 6
    speed_error = np.hypot(ref.vx - truth[:, 1], ref.vy - truth[:, 2])
    assert np.max(speed_error[interior]) < bound_v
    assert np.max(np.abs(ref.yaw_rate - truth[:, 0])[interior]) < bound_w


def test_reference_from_the_can_bus_expansion(dataroot, small_drive, tmp_path):
    rec = load_nuscenes(dataroot, scene="scene-0001", reference_source="can_bus")
    ref = rec.reference
    t = ref.time + small_drive.cycles[0]["time"]
    assert np.allclose(np.diff(ref.time), 0.02, atol=1e-6)
    truth = truth_state(t)
    assert np.allclose(ref.vx, truth[:, 1], atol=1e-9) and np.allclose(ref.vy, 0.0)
    assert np.allclose(ref.yaw_rate, truth[:, 0], atol=1e-9)
    assert np.allclose(ref.x, small_drive.pose(t)[:, 0], atol=1e-9)
    # beside the data root (a common layout) is found too; missing is one line
    moved = tmp_path / "root"
    shutil.copytree(dataroot, moved / "nuscenes")
    shutil.move(moved / "nuscenes" / "can_bus", moved / "can_bus")
    assert len(
        load_nuscenes(moved / "nuscenes", scene="scene-0001", reference_source="can_bus").reference
    )
    shutil.rmtree(moved / "can_bus")
    with pytest.raises(DatasetFormatError, match=r"scene-0001_pose\.json: file not found"):
        load_nuscenes(moved / "nuscenes", scene="scene-0001", reference_source="can_bus")


def test_local_quadratic_derivative_is_exact_for_quadratics():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 5.0, 60))
    values = np.stack([2.0 - 3.0 * t + 0.7 * t**2, 1.5 * t], axis=1)
    got = local_quadratic_derivative(t, values, 0.2)
    assert np.allclose(got, np.stack([-3.0 + 1.4 * t, np.full_like(t, 1.5)], axis=1), atol=1e-9)


def test_filters_and_selection(dataroot, small_drive):
    rec = load_nuscenes(
        dataroot / "v1.0-mini", scene="scene-a", invalid_states=None, ambig_states=None
    )
    counts = [len(c) for c in rec.cycles]
    assert counts == [
        0 if k == EMPTY_CYCLE else len(c["vr"]) for k, c in enumerate(small_drive.cycles)
    ]
    assert np.allclose(
        rec.cycles[3].radial_velocity, small_drive.cycles[3]["vr"], rtol=1e-6, atol=1e-5
    )
    front = load_nuscenes(dataroot, scene="scene-0001", channels=["RADAR_FRONT"])
    assert front.sensor_ids == ("RADAR_FRONT",) and front.mounts.shape == (1, 3)
    with pytest.raises(DatasetFormatError, match=r"2 scenes \(scene-0001, scene-0002\); choose"):
        load_nuscenes(dataroot)
    with pytest.raises(DatasetFormatError, match="no scene named or with token 'scene-9'"):
        load_nuscenes(dataroot, scene="scene-9")
    with pytest.raises(
        DatasetFormatError, match=r"file not found \(1 of 1 radar files of scene-0002"
    ):
        load_nuscenes(dataroot, scene="scene-0002")
    with pytest.raises(ValueError, match="channels must be among"):
        load_nuscenes(dataroot, scene="scene-0001", channels=["CAM_FRONT"])


def test_bad_layouts_fail_in_one_line(tmp_path, dataroot):
    root = tmp_path / "copy"
    shutil.copytree(dataroot / "v1.0-mini", root / "v1.0-mini")
    shutil.copytree(dataroot / "v1.0-mini", root / "v1.0-trainval")
    cases = [(tmp_path / "nothing", "directory not found"), (tmp_path, "no v1.0-")]
    cases.append((root, "several versions .v1.0-mini, v1.0-trainval.; choose one with version="))
    for path, match in cases:
        with pytest.raises(DatasetFormatError, match=match) as err:
            load_nuscenes(path, scene="scene-0001")
        assert "\n" not in str(err.value)
    (root / "v1.0-trainval" / "ego_pose.json").write_text("{not json")
    with pytest.raises(DatasetFormatError, match=r"ego_pose\.json: invalid JSON"):
        load_nuscenes(root, scene="scene-0001", version="v1.0-trainval")
    (root / "v1.0-mini" / "calibrated_sensor.json").unlink()
    with pytest.raises(DatasetFormatError, match=r"calibrated_sensor\.json: file not found"):
        load_nuscenes(root, scene="scene-0001", version="v1.0-mini")


def test_pcd_reader(tmp_path, dataroot):
    files = sorted((dataroot / "sweeps" / "RADAR_FRONT").glob("*.pcd"))
    points = read_pcd(files[0])
    assert points.dtype.names[:8] == ("x", "y", "z", "dyn_prop", "id", "rcs", "vx", "vy")
    assert points.dtype["dyn_prop"] == np.int8 and points.dtype["id"] == np.int16
    # ascii, the same points
    ascii_header = PCD_HEADER.format(n=len(points)).replace("DATA binary", "DATA ascii")
    rows = "\n".join(" ".join(repr(v.item()) for v in p) for p in points)
    text = tmp_path / "ascii.pcd"
    text.write_text(ascii_header + rows + "\n")
    again = read_pcd(text)
    for name in points.dtype.names:
        assert np.array_equal(again[name], points[name]), name
    raw = files[0].read_bytes()
    cases = {
        "short.pcd": (raw[:-5], "PCD data has"),
        "lzf.pcd": (raw.replace(b"DATA binary", b"DATA binary_compressed"), "not supported"),
        "noheader.pcd": (b"VERSION 0.7\nFIELDS x\n", "no DATA line"),
        "nosize.pcd": (
            b"VERSION 0.7\nFIELDS x\nTYPE F\nWIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA binary\n",
            "no SIZE",
        ),
    }
    for name, (content, match) in cases.items():
        (tmp_path / name).write_bytes(content)
        with pytest.raises(DatasetFormatError, match=match) as err:
            read_pcd(tmp_path / name)
        assert "\n" not in str(err.value)
    # a radar PCD without the raw velocity is refused by the loader, naming the field
    bad_root = tmp_path / "bad"
    shutil.copytree(dataroot, bad_root)
    sample_data = json.loads((bad_root / "v1.0-mini" / "sample_data.json").read_text())
    first = next(sd for sd in sample_data if sd["token"] == "sd-radar-0")
    path = bad_root / first["filename"]
    path.write_bytes(path.read_bytes().replace(b" vx vy ", b" ux uy ", 1))
    with pytest.raises(DatasetFormatError, match="PCD has no field 'vx'"):
        load_nuscenes(bad_root, scene="scene-0001")
