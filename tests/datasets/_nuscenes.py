"""Write a simulated drive (``radar_ego_env.datasets.sample.SimDrive``) in nuScenes' own layout.

``v1.0-mini/{log, scene, sample, sample_data, sensor, calibrated_sensor, ego_pose}.json`` with
the schema's fields and token links, and one binary PCD per radar cycle under
``samples/RADAR_*`` (the first cycle after each 2 Hz key frame) or ``sweeps/RADAR_*``, with
the 18 fields and the header of the nuScenes radar files (Continental ARS 408 clusters).

The radial velocity of a detection is written as nuScenes' ``vx, vy``: its radial part plus
a tangential part (which a projection on the line of sight must remove); ``vx_comp,
vy_comp`` are ego-compensated values (which the loader must not use). About 10 % of the
points are invalid (``invalid_state`` 1) or Doppler-ambiguous (``ambig_state`` 1); cycle
``EMPTY_CYCLE`` is the devkit's empty cloud (one NaN point). LIDAR_TOP (20 Hz) and CAM_FRONT
(12 Hz) sample data carry ego poses too; a second scene refers to a radar file that does
not exist. The CAN-bus expansion's ``can_bus/scene-0001_pose.json`` (50 Hz) holds the true
speed and yaw rate in the ego frame.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from radar_ego_env.datasets.sample import SimDrive, truth_state

EPOCH_US = 1_533_151_603_000_000
LOGFILE = "n008-2018-08-01-15-16-36-0400"
CHANNEL = {1: "RADAR_FRONT_RIGHT", 2: "RADAR_FRONT", 3: "RADAR_FRONT_LEFT", 4: "RADAR_BACK_LEFT"}
EMPTY_CYCLE = 7
PCD_DTYPE = np.dtype(
    [
        ("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("dyn_prop", "i1"), ("id", "<i2"),
        ("rcs", "<f4"), ("vx", "<f4"), ("vy", "<f4"), ("vx_comp", "<f4"), ("vy_comp", "<f4"),
        ("is_quality_valid", "i1"), ("ambig_state", "i1"), ("x_rms", "i1"), ("y_rms", "i1"),
        ("invalid_state", "i1"), ("pdh0", "i1"), ("vx_rms", "i1"), ("vy_rms", "i1"),
    ]
)  # fmt: skip
PCD_HEADER = (
    "# .PCD v0.7 - Point Cloud Data file format\n"
    "VERSION 0.7\n"
    "FIELDS x y z dyn_prop id rcs vx vy vx_comp vy_comp is_quality_valid ambig_state x_rms "
    "y_rms invalid_state pdh0 vx_rms vy_rms\n"
    "SIZE 4 4 4 1 2 4 4 4 4 4 1 1 1 1 1 1 1 1\n"
    "TYPE F F F I I F F F F F I I I I I I I I\n"
    "COUNT 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1\n"
    "WIDTH {n}\n"
    "HEIGHT 1\n"
    "VIEWPOINT 0 0 0 1 0 0 0\n"
    "POINTS {n}\n"
    "DATA binary\n"
)


def write_pcd(path: Path, points: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    header = PCD_HEADER.format(n=len(points)).encode("ascii")
    path.write_bytes(header + points.astype(PCD_DTYPE).tobytes())


def kept_mask(drive: SimDrive, k: int) -> np.ndarray:
    """Which detections of cycle k the writer marks valid and unambiguous."""
    n = len(drive.cycles[k]["azimuth"])
    if k == EMPTY_CYCLE:
        return np.zeros(n, dtype=bool)
    return np.random.default_rng(500 + k).uniform(size=n) > 0.1


def radar_points(drive: SimDrive, k: int) -> np.ndarray:
    c = drive.cycles[k]
    rng = np.random.default_rng(k)
    n = len(c["azimuth"])
    if k == EMPTY_CYCLE:
        empty = np.zeros(1, dtype=PCD_DTYPE)
        empty["x"] = np.nan
        return empty
    az, r, vr = c["azimuth"], c["range"], c["vr"]
    tangential = rng.uniform(-2.0, 2.0, n)
    points = np.zeros(n, dtype=PCD_DTYPE)
    points["x"], points["y"] = r * np.cos(az), r * np.sin(az)
    points["dyn_prop"] = rng.integers(0, 8, n)
    points["id"] = np.arange(n)
    points["rcs"] = rng.normal(5.0, 3.0, n)
    points["vx"] = vr * np.cos(az) - tangential * np.sin(az)
    points["vy"] = vr * np.sin(az) + tangential * np.cos(az)
    points["vx_comp"] = points["vx"] + 9.0  # not the raw velocity: must not be used
    points["vy_comp"] = points["vy"] - 1.0
    points["is_quality_valid"] = 1
    keep = kept_mask(drive, k)
    bad = ~keep
    which = rng.uniform(size=n) < 0.5
    points["ambig_state"] = np.where(bad & which, 1, 3)
    points["invalid_state"] = np.where(bad & ~which, 1, 0)
    points["x_rms"] = points["y_rms"] = points["vx_rms"] = points["vy_rms"] = 3
    points["pdh0"] = 1
    return points


def _quaternion_wxyz(yaw: float) -> list[float]:
    x, y, z, w = Rotation.from_euler("z", yaw).as_quat()
    return [float(w), float(x), float(y), float(z)]


def write_nuscenes(root: Path, drive: SimDrive, version: str = "v1.0-mini") -> Path:
    """Write the drive as scene ``scene-0001`` (and an incomplete ``scene-0002``)."""
    vdir = root / version
    vdir.mkdir(parents=True, exist_ok=True)
    start = drive.cycles[0]["time"]
    end = drive.cycles[-1]["time"]
    sensors, calibrated = [], []
    channels = {**{sid: ch for sid, ch in CHANNEL.items()}, 0: "LIDAR_TOP", -1: "CAM_FRONT"}
    for sid, channel in channels.items():
        modality = "radar" if sid > 0 else ("lidar" if sid == 0 else "camera")
        sensors.append({"token": f"sensor-{channel}", "channel": channel, "modality": modality})
        x, y, yaw = drive.mounts[sid] if sid > 0 else (0.94, 0.0, 0.0)
        calibrated.append(
            {
                "token": f"cs-{channel}",
                "sensor_token": f"sensor-{channel}",
                "translation": [x, y, 0.5],
                "rotation": _quaternion_wxyz(yaw),
                "camera_intrinsic": [],
            }
        )
    sample_times = np.arange(start, end + 0.5, 0.5)
    samples = [
        {
            "token": f"sample-{i}",
            "timestamp": EPOCH_US + round(t * 1e6),
            "scene_token": "scene-a",
            "prev": f"sample-{i - 1}" if i else "",
            "next": f"sample-{i + 1}" if i + 1 < len(sample_times) else "",
        }
        for i, t in enumerate(sample_times)
    ]
    samples.append(
        {
            "token": "sample-b",
            "timestamp": EPOCH_US,
            "scene_token": "scene-b",
            "prev": "",
            "next": "",
        }
    )
    sample_data, ego_poses = [], []
    keyframe_done: set[tuple[int, str]] = set()

    def add(token, channel, t_s, filename, sample_index):
        stamp = EPOCH_US + round(t_s * 1e6)
        px, py, pyaw = drive.pose(np.array([t_s]))[0]
        ego_poses.append(
            {
                "token": f"ego-{token}",
                "timestamp": stamp,
                "translation": [px, py, 0.0],
                "rotation": _quaternion_wxyz(pyaw),
            }
        )
        key = (sample_index, channel) not in keyframe_done
        keyframe_done.add((sample_index, channel))
        sample_data.append(
            {
                "token": token,
                "sample_token": f"sample-{sample_index}",
                "ego_pose_token": f"ego-{token}",
                "calibrated_sensor_token": f"cs-{channel}",
                "timestamp": stamp,
                "fileformat": "pcd",
                "is_key_frame": key,
                "height": 0,
                "width": 0,
                "filename": filename(key, stamp),
                "prev": "",
                "next": "",
            }
        )

    def index_of(t_s):
        return int(np.clip(np.searchsorted(sample_times, t_s, side="right") - 1, 0, None))

    for k, c in enumerate(drive.cycles):
        channel = CHANNEL[c["sensor_id"]]

        def radar_file(key, stamp, channel=channel):
            folder = "samples" if key else "sweeps"
            return f"{folder}/{channel}/{LOGFILE}__{channel}__{stamp}.pcd"

        add(f"sd-radar-{k}", channel, c["time"], radar_file, index_of(c["time"]))
        write_pcd(root / sample_data[-1]["filename"], radar_points(drive, k))
    lidar = "samples/LIDAR_TOP/{}__LIDAR_TOP__{}.pcd.bin"
    cam = "sweeps/CAM_FRONT/{}__CAM_FRONT__{}.jpg"
    for j, t in enumerate(np.arange(start, end, 0.05)):
        add(f"sd-lidar-{j}", "LIDAR_TOP", t, lambda _, st: lidar.format(LOGFILE, st), index_of(t))
    for j, t in enumerate(np.arange(start + 0.013, end, 1 / 12)):
        add(f"sd-cam-{j}", "CAM_FRONT", t, lambda _, st: cam.format(LOGFILE, st), index_of(t))
    sample_data.append(
        {
            "token": "sd-b",
            "sample_token": "sample-b",
            "ego_pose_token": "ego-sd-radar-0",
            "calibrated_sensor_token": "cs-RADAR_FRONT",
            "timestamp": EPOCH_US,
            "fileformat": "pcd",
            "is_key_frame": True,
            "height": 0,
            "width": 0,
            "filename": f"samples/RADAR_FRONT/{LOGFILE}__RADAR_FRONT__{EPOCH_US}.pcd",
            "prev": "",
            "next": "",
        }
    )
    scenes = [
        {
            "token": "scene-a",
            "log_token": "log-0",
            "nbr_samples": len(sample_times),
            "first_sample_token": "sample-0",
            "last_sample_token": f"sample-{len(sample_times) - 1}",
            "name": "scene-0001",
            "description": "simulated weaving drive",
        },
        {
            "token": "scene-b",
            "log_token": "log-0",
            "nbr_samples": 1,
            "first_sample_token": "sample-b",
            "last_sample_token": "sample-b",
            "name": "scene-0002",
            "description": "radar blob missing",
        },
    ]
    log = [
        {
            "token": "log-0",
            "logfile": LOGFILE,
            "vehicle": "n008",
            "date_captured": "2018-08-01",
            "location": "boston-seaport",
        }
    ]
    can = root / "can_bus"
    can.mkdir(exist_ok=True)
    can_times = np.arange(start, end, 0.02)
    poses, states = drive.pose(can_times), truth_state(can_times)
    can_pose = [
        {"utime": EPOCH_US + round(t * 1e6), "pos": [p[0], p[1], 0.0],
         "orientation": _quaternion_wxyz(p[2]), "vel": [s[1], s[2], 0.0],
         "accel": [0.0, 0.0, 9.81], "rotation_rate": [0.0, 0.0, s[0]]}
        for t, p, s in zip(can_times, poses, states, strict=True)
    ]  # fmt: skip
    (can / "scene-0001_pose.json").write_text(json.dumps(can_pose))
    for name, table in (
        ("log", log),
        ("scene", scenes),
        ("sample", samples),
        ("sample_data", sample_data),
        ("sensor", sensors),
        ("calibrated_sensor", calibrated),
        ("ego_pose", ego_poses),
    ):
        (vdir / f"{name}.json").write_text(json.dumps(table, indent=0))
    return root
