"""A small simulated recording the package writes itself, in RadarScenes' layout and as tables.

For trying ``radar-ego replay`` without a download (``radar-ego sample-recording``), for
the docs' examples and for the loaders' tests. A drive of ``duration`` seconds (straight,
then weaving, the speed varying) seen by four unsynchronised radars at 13-14 Hz at
RadarScenes' mounting positions; the detections come from the package's radar model
(:class:`~radar_ego_env.radar.RadarSensorModel`, one model per radar, each firing at its
own rate and phase with the ego motion of its own time). Written:

* RadarScenes (:func:`write_radarscenes`): ``data/sensors.json``,
  ``data/sequence_N/scenes.json`` and ``data/sequence_N/radar_data.h5`` with the compound
  datasets ``radar_data`` and ``odometry`` and the published field names (timestamps in
  microseconds); needs h5py;
* tables (:func:`write_tables`): detections / mounts / reference as CSV or Parquet; needs
  pyarrow.

Both are in the ``data`` extra (``pip install -e ".[data]"``), which the loaders need too.
The reference clock can read ``clock_offset`` s ahead of the radar clock (reference time
minus radar time), its speed can be scaled (a CAN speed reading low), and radars can be
mounted off their nominal yaw, so that ``replay --calibrate`` has something to find.

Example:
    >>> import tempfile
    >>> from radar_ego_env.datasets.sample import simulate_drive
    >>> drive = simulate_drive(duration=1.0, seed=0)
    >>> sorted(drive.mounts), len(drive.cycles) > 40
    ([1, 2, 3, 4], True)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from radar_ego_env.datasets._io import import_h5py, import_pyarrow
from radar_ego_env.radar import RadarSensorModel

__all__ = [
    "EPOCH_US",
    "RADARSCENES_MOUNTS",
    "SAMPLE_DRIVE",
    "SimDrive",
    "radarscenes_label",
    "simulate_drive",
    "truth_state",
    "write_radarscenes",
    "write_sample_recording",
    "write_tables",
]

# RadarScenes' published mounting (sensor ids 1..4), rear-axle origin, ISO 8855
RADARSCENES_MOUNTS = {
    1: (3.663, -0.873, -1.48418552),
    2: (3.86, -0.70, -0.436185662),
    3: (3.86, 0.70, 0.436),
    4: (3.663, 0.873, 1.484),
}
RADAR_DTYPE = np.dtype(
    [
        ("timestamp", "<i8"),
        ("sensor_id", "u1"),
        ("range_sc", "<f4"),
        ("azimuth_sc", "<f4"),
        ("rcs", "<f4"),
        ("vr", "<f4"),
        ("vr_compensated", "<f4"),
        ("x_cc", "<f4"),
        ("y_cc", "<f4"),
        ("x_seq", "<f4"),
        ("y_seq", "<f4"),
        ("uuid", "S36"),
        ("track_id", "S36"),
        ("label_id", "u1"),
    ]
)
ODOMETRY_DTYPE = np.dtype(
    [
        ("timestamp", "<i8"),
        ("x_seq", "<f4"),
        ("y_seq", "<f4"),
        ("yaw_seq", "<f4"),
        ("vx", "<f4"),
        ("yaw_rate", "<f4"),
    ]
)
EPOCH_US = 1_524_000_000_000_000  # an arbitrary origin, as in the data set


def truth_state(t: np.ndarray | float, straight_until: float = 0.0) -> np.ndarray:
    """(yaw_rate, vx, vy) of the simulated drive at radar time t (s): straight until
    ``straight_until``, then weaving; the speed varies throughout."""
    t = np.asarray(t, dtype=float)
    omega = np.where(t < straight_until, 0.0, 0.15 * np.sin(2 * np.pi * t / 5.0 + 0.3))
    vx = 11.0 + 4.0 * np.sin(2 * np.pi * t / 7.0)
    return np.stack([omega, vx, np.zeros_like(t)], axis=-1)


@dataclass
class SimDrive:
    """A simulated drive: the radars' cycles, the reference readings and the true pose."""

    mounts: dict[int, tuple[float, float, float]]  #: sensor id -> (x m, y m, yaw rad), ISO 8855
    cycles: list[dict]  #: time, stamp, sensor_id, azimuth, range, vr, label (model label)
    odo_time: np.ndarray  #: reference clock, s
    odo: np.ndarray  #: (K, 5) x, y, yaw, vx, yaw_rate (reference readings)
    clock_offset: float  #: reference minus radar time, s
    speed_scale: float  #: the reference speed over the true one
    straight_until: float  #: radar time (s) the drive goes straight until
    pose_time: np.ndarray  #: (T,) radar time, s, of ``true_pose``
    true_pose: np.ndarray  #: (T, 3) x m, y m, yaw rad in the sequence frame

    def pose(self, t: np.ndarray) -> np.ndarray:
        """The true (x, y, yaw) at radar times ``t`` (s), interpolated."""
        return np.stack([np.interp(t, self.pose_time, c) for c in self.true_pose.T], axis=-1)


def simulate_drive(
    duration: float = 10.0,
    seed: int = 0,
    clock_offset: float = 0.0,
    speed_scale: float = 1.0,
    mount_yaw_error: dict[int, float] | None = None,
    n_static: int = 40,
    n_moving: int = 4,
    straight_until: float = 0.0,
    doppler_bias_std: float = 0.0,
    azimuth_bias_std: float = 0.0,
) -> SimDrive:
    """Simulate the drive (seeded; ``mount_yaw_error``: sensor id -> rad added to its yaw).

    ``n_static`` stationary and ``n_moving`` moving reflections a cycle, one clutter
    detection on average; the reference is sampled at 100 Hz on its own clock.
    ``doppler_bias_std`` (m/s) and ``azimuth_bias_std`` (rad): cycle-level correlated
    error, one Doppler offset and one azimuth offset (a mount-yaw jitter) per radar cycle,
    shared by all its detections (drawn from their own stream: the rest of the drive is
    the same with or without them).
    """
    rng = np.random.default_rng(seed)
    bias_rng = np.random.default_rng([seed, 7])
    errors = mount_yaw_error or {}
    grid = np.arange(-1.0, duration + 1.0, 1e-3)
    st = truth_state(grid, straight_until)
    yaw = np.concatenate(([0.0], np.cumsum(0.5 * (st[1:, 0] + st[:-1, 0]) * 1e-3)))
    vxw, vyw = st[:, 1] * np.cos(yaw), st[:, 1] * np.sin(yaw)
    xw = np.concatenate(([0.0], np.cumsum(0.5 * (vxw[1:] + vxw[:-1]) * 1e-3)))
    yw = np.concatenate(([0.0], np.cumsum(0.5 * (vyw[1:] + vyw[:-1]) * 1e-3)))
    c0, s0 = np.cos(2.5), np.sin(2.5)  # the sequence frame: rotated, arbitrary origin
    pose = np.stack([c0 * xw - s0 * yw - 140.0, s0 * xw + c0 * yw - 210.0, yaw + 2.5], axis=1)

    cycles = []
    for sid, (x, y, mount_yaw) in RADARSCENES_MOUNTS.items():
        model = RadarSensorModel(
            {
                "mounts": [(x, y, mount_yaw + errors.get(sid, 0.0))],
                "fov": np.deg2rad(60),
                "max_range": 60.0,
                "clutter_per_scan": 1.0,
                "detection_probability": 0.95,
                "occlusion": False,
            }
        )
        rate = rng.uniform(13.0, 14.0)
        t = rng.uniform(0.0, 1.0 / rate)
        while t < duration:
            state = truth_state(t, straight_until)
            points = model.random_points_in_view(n_static + n_moving, rng)
            labels = np.zeros(n_static + n_moving, dtype=int)
            labels[n_static:] = 1
            velocity = np.zeros_like(points)
            velocity[n_static:] = rng.normal(0.0, 6.0, (n_moving, 2))
            cycle, truth = model.sample_cycle(points, velocity, labels, state, rng)
            bias, jitter = bias_rng.normal(0.0, 1.0, 2) * (doppler_bias_std, azimuth_bias_std)
            cycles.append(
                {
                    "time": t,
                    "sensor_id": sid,
                    "azimuth": np.asarray(cycle.azimuth) + jitter,
                    "range": np.asarray(cycle.range),
                    "vr": np.asarray(cycle.radial_velocity) + bias,
                    "label": np.asarray(truth.label),
                }
            )
            t += 1.0 / rate + rng.normal(0.0, 1e-3)
    cycles.sort(key=lambda c: c["time"])
    # unique microsecond timestamps, as in the data set (one scene per timestamp)
    last = -1
    for c in cycles:
        stamp = round(c["time"] * 1e6)
        stamp = max(stamp, last + 1)
        c["time"], c["stamp"], last = stamp * 1e-6, stamp, stamp
    odo_time = np.arange(-0.5, duration + 0.5, 0.01)  # reference clock
    radar_time = odo_time - clock_offset
    truth = truth_state(radar_time, straight_until)
    p = np.stack([np.interp(radar_time, grid, pose[:, k]) for k in range(3)], axis=1)
    odo = np.stack([p[:, 0], p[:, 1], p[:, 2], truth[:, 1] * speed_scale, truth[:, 0]], axis=1)
    return SimDrive(
        dict(RADARSCENES_MOUNTS), cycles, odo_time, odo, clock_offset, speed_scale,
        straight_until, grid, pose,
    )  # fmt: skip


def radarscenes_label(model_label: np.ndarray) -> np.ndarray:
    """Model labels to RadarScenes label_id: stationary and clutter 11 (static
    environment: only moving objects are annotated), moving 0 (passenger car)."""
    return np.where(model_label == 1, 0, 11).astype(np.uint8)


def write_radarscenes(root: str | Path, drive: SimDrive, sequence: str = "sequence_1") -> Path:
    """Write ``root/data/{sensors.json, sequence/…}``; return the sequence directory."""
    h5py = import_h5py()
    root = Path(root)
    data = root / "data"
    seq = data / sequence
    seq.mkdir(parents=True, exist_ok=True)
    sensors = {
        f"radar_{sid}": {"id": sid, "x": x, "y": y, "yaw": yaw}
        for sid, (x, y, yaw) in drive.mounts.items()
    }
    (data / "sensors.json").write_text(json.dumps(sensors, indent=2))
    rows = []
    scenes = {}
    start = 0
    odo_stamps = EPOCH_US + np.round(drive.odo_time * 1e6).astype(np.int64)
    for k, c in enumerate(drive.cycles):
        n = len(c["azimuth"])
        sid = c["sensor_id"]
        x, y, yaw = drive.mounts[sid]
        theta = yaw + c["azimuth"]
        x_cc = x + c["range"] * np.cos(theta)
        y_cc = y + c["range"] * np.sin(theta)
        px, py, pyaw = drive.pose(np.array([c["time"]]))[0]
        state = truth_state(c["time"], drive.straight_until)
        vsx, vsy = state[1] - state[0] * y, state[0] * x
        block = np.zeros(n, dtype=RADAR_DTYPE)
        block["timestamp"] = EPOCH_US + c["stamp"]
        block["sensor_id"] = sid
        block["range_sc"] = c["range"]
        block["azimuth_sc"] = c["azimuth"]
        block["rcs"] = np.random.default_rng(k).normal(0.0, 5.0, n)
        block["vr"] = c["vr"]
        block["vr_compensated"] = c["vr"] + vsx * np.cos(theta) + vsy * np.sin(theta)
        block["x_cc"], block["y_cc"] = x_cc, y_cc
        block["x_seq"] = px + np.cos(pyaw) * x_cc - np.sin(pyaw) * y_cc
        block["y_seq"] = py + np.sin(pyaw) * x_cc + np.cos(pyaw) * y_cc
        block["uuid"] = [f"{k:08x}-0000-4000-8000-{i:012x}".encode() for i in range(n)]
        block["track_id"] = [b"" if lab != 1 else b"track-%d" % k for lab in c["label"]]
        block["label_id"] = radarscenes_label(c["label"])
        rows.append(block)
        stamp = EPOCH_US + c["stamp"]
        odo_index = int(np.argmin(np.abs(odo_stamps - stamp)))
        scenes[str(stamp)] = {
            "sensor_id": sid,
            "prev_timestamp": None,
            "next_timestamp": None,
            "prev_timestamp_same_sensor": None,
            "next_timestamp_same_sensor": None,
            "odometry_timestamp": int(odo_stamps[odo_index]),
            "odometry_index": odo_index,
            "image_name": f"{stamp}.jpg",
            "radar_indices": [start, start + n],
        }
        start += n
    stamps = sorted(int(s) for s in scenes)
    for prev, cur, nxt in zip([None, *stamps[:-1]], stamps, [*stamps[1:], None], strict=True):
        scenes[str(cur)]["prev_timestamp"], scenes[str(cur)]["next_timestamp"] = prev, nxt
    odometry = np.zeros(len(drive.odo_time), dtype=ODOMETRY_DTYPE)
    odometry["timestamp"] = odo_stamps
    for name, column in zip(
        ("x_seq", "y_seq", "yaw_seq", "vx", "yaw_rate"), drive.odo.T, strict=True
    ):
        odometry[name] = column
    # the data set's yaw_seq lies in (-pi, pi]
    odometry["yaw_seq"] = np.angle(np.exp(1j * drive.odo[:, 2]))
    radar = np.concatenate(rows) if rows else np.zeros(0, RADAR_DTYPE)
    with h5py.File(seq / "radar_data.h5", "w") as f:
        f.create_dataset("radar_data", data=radar)
        f.create_dataset("odometry", data=odometry)
    meta = {
        "sequence_name": sequence,
        "category": "train",
        "first_timestamp": stamps[0],
        "last_timestamp": stamps[-1],
        "scenes": scenes,
    }
    (seq / "scenes.json").write_text(json.dumps(meta))
    return seq


def write_tables(root: str | Path, drive: SimDrive, fmt: str = "csv") -> dict[str, Path]:
    """Detections, mounts and reference tables (CSV or Parquet); return their paths."""
    pa, pa_csv, pq = import_pyarrow()
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    det = {k: [] for k in ("time", "sensor", "azimuth", "range", "radial_velocity", "label")}
    for c in drive.cycles:
        n = len(c["azimuth"])
        det["time"].append(np.full(n, c["time"]))
        det["sensor"].append(np.full(n, c["sensor_id"]))
        det["azimuth"].append(c["azimuth"])
        det["range"].append(c["range"])
        det["radial_velocity"].append(c["vr"])
        det["label"].append(np.asarray(c["label"], dtype=np.int8))  # the model's classes
    det_table = pa.table({k: np.concatenate(v) for k, v in det.items()})
    ref_table = pa.table(
        {
            "time": drive.odo_time,
            "x": drive.odo[:, 0],
            "y": drive.odo[:, 1],
            "yaw": drive.odo[:, 2],
            "vx": drive.odo[:, 3],
            "yaw_rate": drive.odo[:, 4],
        }
    )
    suffix = ".csv" if fmt == "csv" else ".parquet"
    paths = {"detections": root / f"detections{suffix}", "reference": root / f"reference{suffix}"}
    for table, path in ((det_table, paths["detections"]), (ref_table, paths["reference"])):
        if fmt == "csv":
            pa_csv.write_csv(table, path)
        else:
            pq.write_table(table, path)
    paths["mounts"] = root / "mounts.csv"
    lines = ["sensor,x,y,yaw"] + [f"{s},{x},{y},{yaw}" for s, (x, y, yaw) in drive.mounts.items()]
    paths["mounts"].write_text("\n".join(lines) + "\n")
    return paths


#: The sample of ``radar-ego sample-recording``: 30 s, the reference clock 110 ms late and its
#: speed 1.15 % low, radars 1 and 3 mounted +0.34 deg and -0.23 deg off.
SAMPLE_DRIVE: dict = {
    "duration": 30.0,
    "seed": 1,
    "clock_offset": 0.11,
    "speed_scale": 0.9885,
    "mount_yaw_error": {1: 0.006, 3: -0.004},
    "straight_until": 10.0,
}


def write_sample_recording(
    out: str | Path, duration: float | None = None, seed: int | None = None
) -> dict[str, Path]:
    """Write the sample drive (:data:`SAMPLE_DRIVE`) in both layouts under ``out``.

    ``out/RadarScenes/data/sequence_1`` (RadarScenes) and ``out/table/{detections.csv,
    mounts.csv, reference.csv}``; ``duration`` (s) and ``seed`` replace the sample's.

    Returns:
        ``{"radarscenes": sequence directory, "detections": ..., "mounts": ...,
        "reference": ...}``.
    """
    settings = dict(SAMPLE_DRIVE)
    if duration is not None:
        settings["duration"] = float(duration)
    if seed is not None:
        settings["seed"] = int(seed)
    if settings["duration"] <= 0:
        raise ValueError(f"duration must be positive, got {settings['duration']}")
    settings["straight_until"] = min(settings["straight_until"], settings["duration"] / 3)
    out = Path(out)
    drive = simulate_drive(**settings)
    paths = {"radarscenes": write_radarscenes(out / "RadarScenes", drive, "sequence_1")}
    paths.update(write_tables(out / "table", drive, "csv"))
    return paths
