"""Write a simulated drive (``datasets.sample.SimDrive``) as a ROS 1 or ROS 2 bag, the way radar
drivers and robot stacks record it, with rosbags' writers and typestore serialisers.

* ``/radar_<id>/points``: ``sensor_msgs/PointCloud2`` in frame ``radar_<id>``, one message per
  radar cycle at ``header.stamp`` (the bag time is 5 ms later: transport latency), fields
  ``x, y, z`` (float32, radar frame), a Doppler field whose name varies by radar (a
  vendor's ``doppler``, ``v_r``, ``velocity`` reported approaching-positive,
  ``radial_velocity``), ``rcs`` and an ``int16`` id, with padding between fields;
* ``/tf_static``: ``base_link`` -> each radar frame. ``base_link`` sits ``base_ahead`` m in
  front of the rear axle; radar 2 is pitched 3 deg down, radar 4 hangs upside down (rolled
  180 deg) behind an intermediate ``radar_4_mount`` frame, so the loader must compose the
  chain in 3-D. Radars 2 and 3 see their targets at elevations of up to 4 deg, with the
  3-D Doppler ``v_D cos(elevation)`` of a planar motion;
* ``/odom``: ``nav_msgs/Odometry`` at 100 Hz on the reference clock: pose of ``base_link``
  in ``odom``, twist in ``base_link`` (so ``vy = yaw_rate * base_ahead``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from scipy.spatial.transform import Rotation

from radar_ego_env.datasets.sample import SimDrive

EPOCH_NS = 1_700_000_000_000_000_000
LATENCY_NS = 5_000_000
DOPPLER_NAMES = {1: "doppler", 2: "v_r", 3: "velocity", 4: "radial_velocity"}
DOPPLER_SIGN = {1: 1.0, 2: 1.0, 3: -1.0, 4: 1.0}  # radar 3's driver: approaching positive
PITCH = {2: np.deg2rad(-3.0)}
ELEVATION_MAX = {2: np.deg2rad(4.0), 3: np.deg2rad(4.0)}


def sensor_rotation(sid: int, yaw: float) -> np.ndarray:
    """Sensor-to-vehicle rotation of radar ``sid`` (3, 3)."""
    r = Rotation.from_euler("z", yaw)
    if sid in PITCH:
        r = r * Rotation.from_euler("y", -PITCH[sid])  # nose down: rotate about y
    if sid == 4:
        r = r * Rotation.from_euler("x", np.pi)
    return r.as_matrix()


def elevations(drive: SimDrive, k: int) -> np.ndarray:
    c = drive.cycles[k]
    limit = ELEVATION_MAX.get(c["sensor_id"], 0.0)
    return np.random.default_rng(1000 + k).uniform(-limit, limit, len(c["azimuth"]))


def _typestore(ros: int):
    if ros == 1:
        store = get_typestore(Stores.ROS1_NOETIC)
        tf = "geometry_msgs/TransformStamped[] transforms"
        store.register(get_types_from_msg(tf, "tf2_msgs/msg/TFMessage"))
        return store
    return get_typestore(Stores.ROS2_HUMBLE)


def _header(store, ros: int, stamp_ns: int, frame: str):
    stamp = store.types["builtin_interfaces/msg/Time"](
        sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000)
    )
    header = store.types["std_msgs/msg/Header"]
    if ros == 1:
        return header(seq=0, stamp=stamp, frame_id=frame)
    return header(stamp=stamp, frame_id=frame)


def _cloud(store, ros: int, stamp_ns: int, frame: str, columns: dict[str, np.ndarray]):
    """A PointCloud2 with float32 fields (int16 for 'id'), 2 bytes of padding after each."""
    field_t = store.types["sensor_msgs/msg/PointField"]
    layout, fields, offset = [], [], 0
    for name in columns:
        kind, datatype, size = ("<i2", 3, 2) if name == "id" else ("<f4", 7, 4)
        layout.append((name, kind, offset))
        fields.append(field_t(name=name, offset=offset, datatype=datatype, count=1))
        offset += size + 2
    point_step = offset
    n = len(next(iter(columns.values())))
    dtype = np.dtype(
        {"names": [x[0] for x in layout], "formats": [x[1] for x in layout],
         "offsets": [x[2] for x in layout], "itemsize": point_step}
    )  # fmt: skip
    points = np.zeros(n, dtype=dtype)
    for name, values in columns.items():
        points[name] = values
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=_header(store, ros, stamp_ns, frame),
        height=1,
        width=n,
        fields=fields,
        is_bigendian=False,
        point_step=point_step,
        row_step=point_step * n,
        data=np.frombuffer(points.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


def _transform(store, ros, parent, child, translation, rotation):
    t = store.types
    q = Rotation.from_matrix(rotation).as_quat()  # x, y, z, w
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(store, ros, EPOCH_NS, parent),
        child_frame_id=child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](
                x=translation[0], y=translation[1], z=translation[2]
            ),
            rotation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
        ),
    )


def radar_messages(drive: SimDrive, store, ros: int, signs: dict[int, float]):
    """(stamp_ns, topic, PointCloud2) of every radar cycle."""
    for k, c in enumerate(drive.cycles):
        sid = c["sensor_id"]
        _, _, yaw = drive.mounts[sid]
        el = elevations(drive, k)
        rng = c["range"]
        # line of sight in vehicle axes (level), then into the (pitched / rolled) radar frame
        theta = yaw + c["azimuth"]
        los_v = np.stack([np.cos(el) * np.cos(theta), np.cos(el) * np.sin(theta), np.sin(el)], 1)
        los_s = los_v @ sensor_rotation(sid, yaw)  # R^T applied to each row
        columns = {
            "x": rng * los_s[:, 0],
            "y": rng * los_s[:, 1],
            "z": rng * los_s[:, 2],
            DOPPLER_NAMES[sid]: signs[sid] * c["vr"] * np.cos(el),
            "rcs": np.full(len(rng), 3.0),
            "id": np.arange(len(rng)),
        }
        stamp = EPOCH_NS + c["stamp"] * 1000
        yield stamp, f"/radar_{sid}/points", _cloud(store, ros, stamp, f"radar_{sid}", columns)


def static_transforms(drive: SimDrive, store, ros: int, base_ahead: float):
    out = []
    for sid, (x, y, yaw) in drive.mounts.items():
        translation = (x - base_ahead, y, 0.6)
        rotation = sensor_rotation(sid, yaw)
        if sid == 4:  # base_link -> radar_4_mount (level) -> radar_4 (rolled 180 deg)
            level = Rotation.from_euler("z", yaw).as_matrix()
            out.append(_transform(store, ros, "base_link", "radar_4_mount", translation, level))
            roll = level.T @ rotation
            out.append(_transform(store, ros, "radar_4_mount", "radar_4", (0, 0, 0), roll))
        else:
            out.append(_transform(store, ros, "base_link", f"radar_{sid}", translation, rotation))
    return store.types["tf2_msgs/msg/TFMessage"](transforms=out)


def odometry_messages(drive: SimDrive, store, ros: int, base_ahead: float):
    t = store.types
    for k, time in enumerate(drive.odo_time):
        x, y, yaw, vx, yaw_rate = drive.odo[k]
        q = Rotation.from_euler("z", yaw).as_quat()
        stamp = EPOCH_NS + round(time * 1e9)
        msg = t["nav_msgs/msg/Odometry"](
            header=_header(store, ros, stamp, "odom"),
            child_frame_id="base_link",
            pose=t["geometry_msgs/msg/PoseWithCovariance"](
                pose=t["geometry_msgs/msg/Pose"](
                    position=t["geometry_msgs/msg/Point"](
                        x=x + base_ahead * np.cos(yaw), y=y + base_ahead * np.sin(yaw), z=0.0
                    ),
                    orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                ),
                covariance=np.zeros(36),
            ),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](
                twist=t["geometry_msgs/msg/Twist"](
                    linear=t["geometry_msgs/msg/Vector3"](x=vx, y=yaw_rate * base_ahead, z=0.0),
                    angular=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=yaw_rate),
                ),
                covariance=np.zeros(36),
            ),
        )
        yield stamp, "/odom", msg


def extra_messages(drive: SimDrive, store, ros: int, base_ahead: float):
    """A lidar cloud without Doppler, a second odometry topic and a body-frame CAN twist."""
    t = store.types
    for stamp, _, msg in odometry_messages(drive, store, ros, base_ahead):
        yield stamp, "/odom_gnss", msg
        twist = t["geometry_msgs/msg/TwistStamped"](
            header=_header(store, ros, stamp, "base_link"), twist=msg.twist.twist
        )
        yield stamp, "/vehicle/twist", twist
    for k in range(0, len(drive.odo_time), 10):
        stamp = EPOCH_NS + round(drive.odo_time[k] * 1e9)
        xyz = np.random.default_rng(k).normal(size=(3, 50))
        columns = {"x": xyz[0], "y": xyz[1], "z": xyz[2], "intensity": np.ones(50)}
        yield stamp, "/lidar/points", _cloud(store, ros, stamp, "lidar", columns)


def write_rosbag(
    path: Path,
    drive: SimDrive,
    ros: int = 2,
    base_ahead: float = 1.4,
    radar_3_approaching_positive: bool = True,
    extras: bool = False,
    mcap: bool = False,
) -> Path:
    """Write the drive as a ROS 1 ``.bag`` (``ros=1``) or a ROS 2 bag directory (sqlite3, or
    MCAP with ``mcap``); ``extras`` adds :func:`extra_messages`."""
    store = _typestore(ros)
    signs = dict(DOPPLER_SIGN) if radar_3_approaching_positive else dict.fromkeys(DOPPLER_SIGN, 1.0)
    messages = [
        *radar_messages(drive, store, ros, signs),
        *odometry_messages(drive, store, ros, base_ahead),
        *(extra_messages(drive, store, ros, base_ahead) if extras else ()),
    ]
    messages.sort(key=lambda m: m[0])
    tf = static_transforms(drive, store, ros, base_ahead)
    serialize = store.serialize_ros1 if ros == 1 else store.serialize_cdr
    if ros == 1:
        writer = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if mcap else StoragePlugin.SQLITE3
        writer = Writer2(path, version=9, storage_plugin=plugin)
    with writer:
        conns = {}

        def connection(topic, msgtype):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=store)
            return conns[topic]

        first = messages[0][0]
        writer.write(connection("/tf_static", tf.__msgtype__), first, serialize(tf, tf.__msgtype__))
        for stamp, topic, msg in messages:
            data = serialize(msg, msg.__msgtype__)
            writer.write(connection(topic, msg.__msgtype__), stamp + LATENCY_NS, data)
    return path
