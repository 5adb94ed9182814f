"""ROS 1 / ROS 2 bags written here (rosbags' writers, the drivers' message layout) read back
against the simulated truth: cycles, mounts through a 3-D /tf_static chain, the reference
moved from base_link to the rear axle; bad inputs give one-line errors."""

from __future__ import annotations

import numpy as np
import pytest
from _rosbags import ELEVATION_MAX, EPOCH_NS, LATENCY_NS, elevations, write_rosbag

from radar_ego_env.datasets import DatasetFormatError, PointCloudFields, load_rosbag
from radar_ego_env.datasets.sample import RADARSCENES_MOUNTS

pytest.importorskip("rosbags")

BASE_AHEAD = 1.4  # base_link in front of the rear axle (m), as written
RADAR_3_FIX = {"/radar_3/points": PointCloudFields(velocity_sign=-1)}
FRAMES = ("radar_1", "radar_2", "radar_3", "radar_4")


@pytest.fixture(scope="module", params=["ros1", "ros2-sqlite3", "ros2-mcap"])
def bag(request, tmp_path_factory, small_drive):
    root = tmp_path_factory.mktemp(request.param)
    if request.param == "ros1":
        return write_rosbag(root / "drive.bag", small_drive, ros=1, base_ahead=BASE_AHEAD)
    mcap = request.param.endswith("mcap")
    return write_rosbag(root / "drive", small_drive, ros=2, base_ahead=BASE_AHEAD, mcap=mcap)


@pytest.fixture(scope="module")
def bag_with_extras(tmp_path_factory, small_drive):
    root = tmp_path_factory.mktemp("extras")
    return write_rosbag(root / "drive", small_drive, ros=2, base_ahead=BASE_AHEAD, extras=True)


def _angle_error(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def test_round_trip(bag, small_drive):
    rec = load_rosbag(bag, fields=RADAR_3_FIX, reference_point=(-BASE_AHEAD, 0.0))
    drive = small_drive
    assert rec.sensor_ids == FRAMES
    want = np.array([RADARSCENES_MOUNTS[i] for i in (1, 2, 3, 4)])
    # /tf_static in base_link, radar 2 pitched, radar 4 rolled 180 deg behind a mount frame
    assert np.allclose(rec.mounts[:, :2], want[:, :2], atol=1e-9)
    assert np.all(_angle_error(rec.mounts[:, 2], want[:, 2]) < 1e-9)
    assert len(rec.cycles) == len(drive.cycles) and not rec.has_labels
    t0 = drive.cycles[0]["time"]
    assert rec.metadata["time_origin_ns"] == EPOCH_NS + drive.cycles[0]["stamp"] * 1000
    for k, (got, c) in enumerate(zip(rec.cycles, drive.cycles, strict=True)):
        assert got.time == pytest.approx(c["time"] - t0, abs=1e-9)  # header.stamp, not bag time
        assert rec.sensor_ids[int(got.sensor[0])] == f"radar_{c['sensor_id']}"
        # float32 x, y, z and Doppler in the file: errors of float32 rounding only
        assert np.max(_angle_error(got.azimuth, c["azimuth"])) < 1e-6
        assert np.allclose(got.radial_velocity, c["vr"], rtol=1e-6, atol=1e-5)  # 3-D -> planar
        assert np.allclose(got.range, c["range"], rtol=1e-6)
        if k == 0:
            assert got.label is None
    # the reference: base_link's odometry moved to the rear axle (vy = 0 there, no slip)
    ref = rec.reference
    assert np.allclose(ref.time, drive.odo_time - t0, atol=1e-9)
    assert np.allclose(ref.vx, drive.odo[:, 3], atol=1e-9)
    assert np.allclose(ref.yaw_rate, drive.odo[:, 4], atol=1e-9)
    assert np.allclose(ref.vy, 0.0, atol=1e-9)
    assert np.allclose(ref.x, drive.odo[:, 0], atol=1e-9)
    assert np.allclose(ref.y, drive.odo[:, 1], atol=1e-9)
    assert np.all(_angle_error(ref.yaw, drive.odo[:, 2]) < 1e-9)


def test_elevated_detections_are_made_planar(bag, small_drive):
    """Radars 2 and 3 see targets up to 4 deg above/below: the 3-D Doppler is divided by
    cos(elevation); without the correction it is short by exactly that factor."""
    fields = {"/radar_3/points": PointCloudFields(velocity_sign=-1, correct_elevation=False)}
    fields["/radar_2/points"] = PointCloudFields(correct_elevation=False)
    rec = load_rosbag(bag, radar_topics=["/radar_2/points", "/radar_3/points"], fields=fields)
    assert rec.sensor_ids == ("radar_2", "radar_3")
    cycles = [(k, c) for k, c in enumerate(small_drive.cycles) if c["sensor_id"] in (2, 3)]
    assert len(cycles) == len(rec.cycles)
    for got, (k, c) in zip(rec.cycles[::9], cycles[::9], strict=True):
        factor = np.cos(elevations(small_drive, k))
        assert np.allclose(got.radial_velocity, c["vr"] * factor, rtol=1e-6, atol=1e-5)
        assert np.max(np.arccos(factor)) <= ELEVATION_MAX[c["sensor_id"]]


def test_frames_and_signs_as_recorded_without_options(bag, small_drive):
    """No reference point: mounts and odometry stay at base_link (vy = yaw_rate * 1.4 m);
    radar 3's driver reports approaching targets positive, read as is its sign is flipped."""
    rec = load_rosbag(bag, time_source="bag")
    assert np.allclose(
        rec.mounts[:, 0], [RADARSCENES_MOUNTS[i][0] - BASE_AHEAD for i in (1, 2, 3, 4)]
    )
    assert np.allclose(rec.reference.vy, small_drive.odo[:, 4] * BASE_AHEAD, atol=1e-9)
    # the bag's receive times are 5 ms late, on both topics alike
    assert (
        rec.metadata["time_origin_ns"]
        == EPOCH_NS + small_drive.cycles[0]["stamp"] * 1000 + LATENCY_NS
    )
    radar_3 = next(
        (got, c)
        for got, c in zip(rec.cycles, small_drive.cycles, strict=True)
        if c["sensor_id"] == 3
    )
    assert np.allclose(radar_3[0].radial_velocity, -radar_3[1]["vr"], rtol=1e-6, atol=1e-5)


def test_explicit_mounts_replace_tf_static(bag, tmp_path):
    given = {f"radar_{i}": (1.0 + i, -0.5 * i, 0.1 * i) for i in (1, 2, 3, 4)}
    given["/radar_3/points"] = given.pop("radar_3")  # by topic works too
    rec = load_rosbag(bag, mounts=given, fields=RADAR_3_FIX, reference_point=(-BASE_AHEAD, 0))
    assert np.allclose(rec.mounts, [(1.0 + i, -0.5 * i, 0.1 * i) for i in (1, 2, 3, 4)])
    mounts_csv = tmp_path / "mounts.csv"
    mounts_csv.write_text("sensor,x,y,yaw\nradar_1,1,2,0.5\nradar_2,1,2,0.5\n")
    with pytest.raises(DatasetFormatError, match=r"radar frame 'radar_3'.*no entry"):
        load_rosbag(bag, mounts=mounts_csv)


def test_topic_discovery_and_other_references(bag_with_extras, small_drive):
    """A lidar PointCloud2 without Doppler is not taken for a radar; two Odometry topics need
    a choice; a body-frame TwistStamped (CAN) is a reference too, its pose integrated."""
    with pytest.raises(DatasetFormatError, match=r"several nav_msgs/Odometry.*/odom, /odom_gnss"):
        load_rosbag(bag_with_extras)
    rec = load_rosbag(
        bag_with_extras, reference_topic="/vehicle/twist", reference_point=(-BASE_AHEAD, 0.0)
    )
    assert rec.metadata["radar_topics"] == [f"/radar_{i}/points" for i in (1, 2, 3, 4)]
    ref = rec.reference
    assert np.allclose(ref.vx, small_drive.odo[:, 3], atol=1e-9)
    assert np.allclose(ref.yaw_rate, small_drive.odo[:, 4], atol=1e-9)
    assert np.allclose(ref.vy, 0.0, atol=1e-9)
    # pose integrated by the trapezoid rule from 0: yaw within the rule's error bound,
    # h^2/12 max|yaw_rate''| T (yaw_rate'' <= 0.15 (2 pi / 5)^2) plus h/2 times the jump of
    # the simulated yaw rate at t = 0 (0 before, 0.15 sin(0.3) after: the drive's start)
    h, span = np.max(np.diff(ref.time)), ref.time[-1] - ref.time[0]
    bound = h**2 / 12 * 0.15 * (2 * np.pi / 5) ** 2 * span + h / 2 * 0.15 * np.sin(0.3)
    yaw_truth = small_drive.odo[:, 2] - small_drive.odo[0, 2]
    assert np.max(np.abs(ref.yaw - yaw_truth)) < bound + 1e-12
    with pytest.raises(DatasetFormatError, match="'/lidar/points' is sensor_msgs/msg/PointCloud2"):
        load_rosbag(bag_with_extras, reference_topic="/lidar/points")
    with pytest.raises(DatasetFormatError, match="no radial-velocity field"):
        load_rosbag(bag_with_extras, radar_topics=["/lidar/points"], reference_topic="/odom")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"radar_topics": ["/radar_9/points"]}, "no topic '/radar_9/points'"),
        ({"radar_topics": ["/odom"]}, "is nav_msgs/msg/Odometry, not sensor_msgs/PointCloud2"),
        ({"reference_topic": "/gps"}, "no reference topic '/gps'"),
        (
            {"base_frame": "chassis"},
            "no transform from 'chassis' to radar frame 'radar_1' .topic /radar_1/points",
        ),
        ({"fields": PointCloudFields(radial_velocity="dopp")}, "no PointCloud2 topic with"),
        (
            {"radar_topics": ["/radar_1/points"], "fields": PointCloudFields(radial_velocity="v")},
            "no radial-velocity field v",
        ),
    ],
)
def test_bad_requests_fail_in_one_line(bag, kwargs, match):
    with pytest.raises(DatasetFormatError, match=match) as err:
        load_rosbag(bag, **kwargs)
    assert "\n" not in str(err.value)


def test_bad_files_fail_in_one_line(tmp_path):
    text = tmp_path / "notes.txt"
    text.write_text("hello")
    broken = tmp_path / "broken.bag"
    broken.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 64)
    empty_dir = tmp_path / "not_a_bag"
    empty_dir.mkdir()
    for path, match in (
        (tmp_path / "missing.bag", "file not found"),
        (text, "not a ROS bag"),
        (empty_dir, "not a ROS bag"),
        (broken, "not a readable ROS bag"),
    ):
        with pytest.raises(DatasetFormatError, match=match) as err:
            load_rosbag(path)
        assert "\n" not in str(err.value)
    with pytest.raises(ValueError, match="velocity_sign"):
        PointCloudFields(velocity_sign=2)


def _message(points: np.ndarray, datatypes: dict[str, int], height: int, pad: int, big: bool):
    """A PointCloud2-like message: ``height`` rows, ``pad`` bytes after each row."""
    from types import SimpleNamespace

    fields = [
        SimpleNamespace(name=n, offset=points.dtype.fields[n][1], datatype=datatypes[n], count=1)
        for n in points.dtype.names
    ]
    width = len(points) // height
    rows = points.tobytes()
    step = points.dtype.itemsize
    data = b"".join(
        rows[r * width * step : (r + 1) * width * step] + b"\0" * pad for r in range(height)
    )
    return SimpleNamespace(
        width=width, height=height, is_bigendian=big, fields=fields, point_step=step,
        row_step=width * step + pad, data=np.frombuffer(data, dtype=np.uint8),
    )  # fmt: skip


def test_point_cloud_layouts():
    """Spherical fields in degrees, big-endian float64/int32, two rows with padding, an
    empty cloud: decoded against the values packed."""
    from radar_ego_env.datasets.pointcloud import SensorMount, cloud_columns, cloud_detections

    rng = np.random.default_rng(0)
    n = 6
    dtype = np.dtype({"names": ["azimuth", "range", "range_rate", "ring"],
                      "formats": [">f8", ">f4", ">f8", ">i4"], "offsets": [0, 8, 16, 24],
                      "itemsize": 32})  # fmt: skip
    points = np.zeros(n, dtype=dtype)
    points["azimuth"] = rng.uniform(-60, 60, n)
    points["range"] = rng.uniform(1, 50, n)
    points["range_rate"] = rng.normal(0, 5, n)
    points["ring"] = np.arange(n)
    msg = _message(points, {"azimuth": 8, "range": 7, "range_rate": 8, "ring": 5}, 2, 7, True)
    columns = cloud_columns(msg, "test")
    assert np.array_equal(columns["ring"], np.arange(n))
    mount = SensorMount(pose=(1.0, 0.0, 0.3), rotation=_frames_rotation_z(0.3))
    fields = PointCloudFields(angle_unit="deg")
    azimuth, rng_out, vr, dropped = cloud_detections(columns, fields, mount, "test")
    assert dropped == 0
    assert np.allclose(azimuth, np.deg2rad(points["azimuth"]), atol=1e-12)
    assert np.allclose(rng_out, points["range"]) and np.allclose(vr, points["range_rate"])
    empty = _message(points[:0], {"azimuth": 8, "range": 7, "range_rate": 8, "ring": 5}, 1, 0, True)
    assert cloud_detections(cloud_columns(empty, "e"), fields, mount, "e")[0].shape == (0,)
    short = _message(points, {"azimuth": 8, "range": 7, "range_rate": 8, "ring": 5}, 2, 7, True)
    short.data = short.data[:-10]
    with pytest.raises(DatasetFormatError, match=r"data has \d+ bytes, expected height 2"):
        cloud_columns(short, "short")


def _frames_rotation_z(yaw):
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_missing_rosbags_is_one_line_with_the_install_hint(bag, monkeypatch):
    import builtins

    from radar_ego_env.datasets import MissingDependencyError

    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name.startswith("rosbags"):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingDependencyError, match=r'needs rosbags.*pip install -e "\.\[data\]"'):
        load_rosbag(bag)
