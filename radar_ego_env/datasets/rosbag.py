"""Loader for ROS 1 and ROS 2 bags (``rosbags``: pure Python, no ROS installation).

What is read (docs/datasets.md, "ROS bags"):

* radar detections: ``sensor_msgs/PointCloud2`` topics with a Doppler field, one message
  = one radar cycle at ``header.stamp``, in the radar's frame ``header.frame_id``. The
  field names vary by vendor: :class:`PointCloudFields` maps them (defaults: the first of
  :data:`DOPPLER_FIELD_NAMES` present; the line of sight from ``x, y[, z]``, or from
  ``azimuth[, elevation]`` and ``range`` when the cloud has no ``x, y``). The Doppler
  field must be the range rate (positive receding, not ego-compensated); a driver that
  reports approaching targets positive needs ``velocity_sign=-1``;
* mounts: ``/tf_static`` (``tf2_msgs/TFMessage``), the chain from ``base_frame`` to each
  radar frame composed in 3-D, then the planar ``(x, y, yaw)`` relative to the reference
  point (``reference_point``: the middle of the rear axle in ``base_frame``, default its
  origin, as REP 105's ``base_link`` is on most cars); or given explicitly (``mounts=``);
* reference: ``nav_msgs/Odometry`` (pose in its world frame, twist in ``child_frame_id``,
  moved rigidly to the reference point through ``/tf_static``), or a body-frame
  ``geometry_msgs/TwistStamped`` / ``TwistWithCovarianceStamped`` (speed and yaw rate,
  e.g. from CAN; the pose is then integrated from it).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.datasets import _frames
from radar_ego_env.datasets._io import import_rosbags
from radar_ego_env.datasets.pointcloud import (
    DOPPLER_FIELD_NAMES,
    PointCloudFields,
    SensorMount,
    cloud_columns,
    cloud_detections,
    doppler_field_of,
)
from radar_ego_env.datasets.recording import (
    DatasetFormatError,
    RecordedCycle,
    Recording,
    ReferenceOdometry,
    _readonly,
)
from radar_ego_env.datasets.table import read_mounts

__all__ = ["DOPPLER_FIELD_NAMES", "PointCloudFields", "is_rosbag", "load_rosbag"]

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
ODOMETRY = "nav_msgs/msg/Odometry"
TWIST_TYPES = ("geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/TwistWithCovarianceStamped")
TF_MESSAGES = ("tf2_msgs/msg/TFMessage", "tf/msg/tfMessage")  # tf2, and ROS 1's old tf


def is_rosbag(path: str | Path) -> bool:
    """A ``.bag`` file (ROS 1), a ROS 2 bag directory (``metadata.yaml``) or a ``.db3`` /
    ``.mcap`` storage file."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file()
    return p.is_file() and p.suffix.lower() in (".bag", ".db3", ".mcap")


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _frame(name: str) -> str:
    return str(name).lstrip("/")


class _TransformTree:
    """Static transforms (pose of each child in its parent), composed in 3-D."""

    def __init__(self) -> None:
        self.parent: dict[str, tuple[str, np.ndarray, np.ndarray]] = {}

    def add(self, msg: Any) -> None:
        for tf in msg.transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            rotation = _frames.rotation_from_quaternion(q.x, q.y, q.z, q.w)
            translation = np.array([t.x, t.y, t.z], dtype=float)
            self.parent[_frame(tf.child_frame_id)] = (
                _frame(tf.header.frame_id),
                rotation,
                translation,
            )

    def _to_root(self, frame: str) -> tuple[str, np.ndarray, np.ndarray]:
        rotation, translation = np.eye(3), np.zeros(3)
        seen = {frame}
        while frame in self.parent:
            parent, r, t = self.parent[frame]
            rotation, translation = r @ rotation, r @ translation + t
            frame = parent
            if frame in seen:
                break  # a loop in the tree: treat as a root
            seen.add(frame)
        return frame, rotation, translation

    def lookup(self, base: str, frame: str) -> tuple[np.ndarray, np.ndarray] | None:
        """``(R, t)``: pose of ``frame`` in ``base``, or ``None`` if not connected."""
        root_b, rb, tb = self._to_root(base)
        root_f, rf, tf = self._to_root(frame)
        if root_b != root_f:
            return None
        return rb.T @ rf, rb.T @ (tf - tb)

    @property
    def frames(self) -> list[str]:
        return sorted(set(self.parent) | {p for p, _, _ in self.parent.values()})


def _explicit_mounts(
    mounts: str | Path | Mapping[str, Sequence[float]],
) -> dict[str, tuple[float, float, float]]:
    if isinstance(mounts, str | Path):
        keys, array = read_mounts(mounts)
        return {_frame(k): tuple(float(v) for v in row) for k, row in zip(keys, array, strict=True)}
    out = {}
    for key, value in mounts.items():
        values = np.asarray(value, dtype=float).reshape(-1)
        if values.shape != (3,) or not np.all(np.isfinite(values)):
            raise ValueError(f"mounts[{key!r}] must be finite (x [m], y [m], yaw [rad])")
        out[_frame(key)] = (float(values[0]), float(values[1]), float(values[2]))
    return out


def _open(paths: list[Path], label: str) -> Any:
    highlevel, typesys = import_rosbags()
    try:
        reader = highlevel.AnyReader(
            paths, default_typestore=typesys.get_typestore(typesys.Stores.LATEST)
        )
        reader.open()
    except (highlevel.AnyReaderError, OSError, ValueError, KeyError) as err:
        first = (str(err).strip().splitlines() or [type(err).__name__])[0]
        raise DatasetFormatError(f"{label}: not a readable ROS bag ({first})") from None
    return reader


def load_rosbag(
    path: str | Path | Sequence[str | Path],
    radar_topics: Sequence[str] | None = None,
    reference_topic: str | None = None,
    base_frame: str = "base_link",
    mounts: str | Path | Mapping[str, Sequence[float]] | None = None,
    fields: PointCloudFields | Mapping[str, PointCloudFields] | None = None,
    reference_point: tuple[float, float] = (0.0, 0.0),
    tf_topic: str = "/tf_static",
    time_source: str = "header",
    name: str | None = None,
) -> Recording:
    """Load radar cycles, mounts and a reference from a ROS 1 or ROS 2 bag.

    Args:
        path: a ROS 1 ``.bag`` file (or a list of split ``.bag`` files), a ROS 2 bag
            directory (``metadata.yaml``) or its ``.db3`` / ``.mcap`` file.
        radar_topics: ``PointCloud2`` topics of the radars; default every
            ``PointCloud2`` topic whose first message has a Doppler field.
        reference_topic: ``nav_msgs/Odometry`` or body-frame ``TwistStamped`` /
            ``TwistWithCovarianceStamped`` topic; default the bag's only Odometry topic
            (none: no reference; several: name one).
        base_frame: the vehicle frame of ``/tf_static`` the mounts are looked up from.
        mounts: instead of ``/tf_static``: ``{frame_id or topic: (x, y, yaw)}`` or a mounts
            file (CSV/JSON ``sensor, x, y, yaw``, sensor = frame id or topic), ISO 8855 at
            the reference point (the radars are then taken as level).
        fields: :class:`PointCloudFields` for every radar topic, or ``{topic: fields}``
            (topics not listed get the defaults).
        reference_point: ``(x, y)`` m, the middle of the rear axle in ``base_frame``; mounts
            and the reference are moved to it (ignored for explicit ``mounts``, which are
            already relative to it).
        tf_topic: the static-transform topic.
        time_source: ``"header"`` (the messages' ``header.stamp``: measurement time) or
            ``"bag"`` (the time the recorder received the message).
        name: label for outputs (default the bag's file or directory name).

    Returns:
        The :class:`Recording`: one cycle per radar message, in time order, sensors by
        frame id (sorted); times in s from the first radar cycle
        (``metadata["time_origin_ns"]``); no labels (PointCloud2 has no standard one).

    Raises:
        DatasetFormatError: not a bag, a missing topic or field, a radar frame without a
            transform from ``base_frame``, a reference without one (one line).
        MissingDependencyError: rosbags is not installed (the ``data`` extra).
    """
    if time_source not in ("header", "bag"):
        raise ValueError(f"time_source must be 'header' or 'bag', got {time_source!r}")
    ref_x, ref_y = (float(v) for v in reference_point)
    raw_paths = [path] if isinstance(path, str | Path) else list(path)
    paths = [Path(p) for p in raw_paths]
    label = str(paths[0]) if len(paths) == 1 else f"{paths[0]} (+{len(paths) - 1})"
    if not paths:
        raise DatasetFormatError("load_rosbag: no bag given")
    for p in paths:
        if not p.exists():
            raise DatasetFormatError(f"{p}: file not found")
        if not is_rosbag(p):
            raise DatasetFormatError(
                f"{p}: not a ROS bag (a .bag file, a ROS 2 bag directory with metadata.yaml, "
                "or a .db3/.mcap file)"
            )
    explicit = _explicit_mounts(mounts) if mounts is not None else None
    base_frame = _frame(base_frame)
    reader = _open(paths, label)
    try:
        return _read(
            reader, label, paths, radar_topics, reference_topic, base_frame, explicit,
            fields, (ref_x, ref_y), tf_topic, time_source, name,
        )  # fmt: skip
    finally:
        reader.close()


def _topic_connections(reader: Any, topic: str) -> list[Any]:
    return [c for c in reader.connections if c.topic == topic]


def _first_message(reader: Any, topic: str) -> Any:
    conns = _topic_connections(reader, topic)
    for conn, _, raw in reader.messages(connections=conns):
        return reader.deserialize(raw, conn.msgtype)
    return None


def _read(
    reader: Any,
    label: str,
    paths: list[Path],
    radar_topics: Sequence[str] | None,
    reference_topic: str | None,
    base_frame: str,
    explicit: dict[str, tuple[float, float, float]] | None,
    fields: PointCloudFields | Mapping[str, PointCloudFields] | None,
    reference_point: tuple[float, float],
    tf_topic: str,
    time_source: str,
    name: str | None,
) -> Recording:
    topics = {t: info.msgtype for t, info in reader.topics.items()}
    clouds = sorted(t for t, m in topics.items() if m == POINTCLOUD2)

    def fields_of(topic: str) -> PointCloudFields:
        if fields is None:
            return PointCloudFields()
        if isinstance(fields, PointCloudFields):
            return fields
        return fields.get(topic, PointCloudFields())

    if radar_topics is not None:
        radar_topics = list(radar_topics)
        for topic in radar_topics:
            if topic not in topics:
                have = ", ".join(clouds) or "none"
                raise DatasetFormatError(
                    f"{label}: no topic {topic!r} (PointCloud2 topics: {have})"
                )
            if topics[topic] != POINTCLOUD2:
                raise DatasetFormatError(
                    f"{label}: topic {topic!r} is {topics[topic]}, not sensor_msgs/PointCloud2"
                )
    else:
        radar_topics = []
        for topic in clouds:
            first = _first_message(reader, topic)
            if first is not None and fields_of(topic).doppler_field([f.name for f in first.fields]):
                radar_topics.append(topic)
        if not radar_topics:
            raise DatasetFormatError(
                f"{label}: no PointCloud2 topic with a radial-velocity field "
                f"({' / '.join(DOPPLER_FIELD_NAMES)}); PointCloud2 topics: "
                f"{', '.join(clouds) or 'none'} (pass radar_topics= and fields=)"
            )
    if not radar_topics:
        raise DatasetFormatError(f"{label}: radar_topics is empty")

    if reference_topic is None:
        odometry = sorted(t for t, m in topics.items() if m == ODOMETRY)
        if len(odometry) > 1:
            raise DatasetFormatError(
                f"{label}: several nav_msgs/Odometry topics ({', '.join(odometry)}): "
                "choose one with reference_topic="
            )
        reference_topic = odometry[0] if odometry else None
    elif reference_topic not in topics:
        raise DatasetFormatError(f"{label}: no reference topic {reference_topic!r}")
    elif topics[reference_topic] not in (ODOMETRY, *TWIST_TYPES):
        raise DatasetFormatError(
            f"{label}: reference topic {reference_topic!r} is {topics[reference_topic]}; "
            "supported: nav_msgs/Odometry, geometry_msgs/TwistStamped, "
            "geometry_msgs/TwistWithCovarianceStamped"
        )

    tree = _TransformTree()
    if tf_topic in topics and topics[tf_topic] in TF_MESSAGES:
        for conn, _, raw in reader.messages(connections=_topic_connections(reader, tf_topic)):
            tree.add(reader.deserialize(raw, conn.msgtype))
    rear_axle = (reference_point[0], reference_point[1], 0.0)

    mounts: dict[str, SensorMount] = {}

    def mount_of(frame: str, topic: str) -> SensorMount:
        if frame in mounts:
            return mounts[frame]
        if explicit is not None:
            pose = explicit.get(frame, explicit.get(_frame(topic)))
            if pose is None:
                raise DatasetFormatError(
                    f"{label}: radar frame {frame!r} (topic {topic}) has no entry in the "
                    f"given mounts ({', '.join(explicit)})"
                )
            c, s = np.cos(pose[2]), np.sin(pose[2])
            rotation = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        else:
            found = tree.lookup(base_frame, frame) if frame else None
            if found is None:
                have = ", ".join(tree.frames) or "none"
                raise DatasetFormatError(
                    f"{label}: no transform from {base_frame!r} to radar frame {frame!r} "
                    f"(topic {topic}) on {tf_topic} (frames: {have}); pass mounts= or base_frame="
                )
            rotation = found[0]
            pose = tuple(_frames.compose(_frames.inverse(rear_axle), _frames.planar_pose(*found)))
        mounts[frame] = SensorMount(pose=pose, rotation=rotation)
        return mounts[frame]

    for topic in radar_topics:  # every radar's mount and fields, before reading the cycles
        first = _first_message(reader, topic)
        if first is None:
            continue
        where = f"{label}: {topic}"
        columns = cloud_columns(first, where)
        doppler_field_of(list(columns), fields_of(topic), where)
        mount = mount_of(_frame(first.header.frame_id), topic)
        cloud_detections(columns, fields_of(topic), mount, where)

    raw_cycles = []
    dropped = 0
    radar_conns = [c for t in radar_topics for c in _topic_connections(reader, t)]
    for conn, bag_ns, raw in reader.messages(connections=radar_conns):
        msg = reader.deserialize(raw, conn.msgtype)
        frame = _frame(msg.header.frame_id)
        stamp = _stamp_ns(msg.header.stamp) if time_source == "header" else int(bag_ns)
        where = f"{label}: {conn.topic} at {stamp} ns"
        mount = mount_of(frame, conn.topic)
        azimuth, rng, vr, n_bad = cloud_detections(
            cloud_columns(msg, where), fields_of(conn.topic), mount, where
        )
        dropped += n_bad
        raw_cycles.append((stamp, frame, azimuth, rng, vr))
    if not raw_cycles:
        raise DatasetFormatError(f"{label}: the radar topics have no messages")

    sensor_ids = tuple(sorted(mounts))
    index_of = {frame: i for i, frame in enumerate(sensor_ids)}
    t0 = min(c[0] for c in raw_cycles)
    raw_cycles.sort(key=lambda c: (c[0], index_of[c[1]]))
    cycles = tuple(
        RecordedCycle(
            time=(stamp - t0) * 1e-9,
            sensor=_readonly(np.full(az.shape[0], index_of[frame], dtype=np.int64)),
            azimuth=_readonly(az),
            radial_velocity=_readonly(vr),
            range=_readonly(rng),
        )
        for stamp, frame, az, rng, vr in raw_cycles
    )
    reference = None
    if reference_topic is not None:
        reference = _reference(
            reader, label, reference_topic, topics[reference_topic], tree, base_frame,
            rear_axle, time_source, t0,
        )  # fmt: skip
    return Recording(
        mounts=_readonly(np.array([mounts[f].pose for f in sensor_ids], dtype=float)),
        cycles=cycles,
        reference=reference,
        sensor_ids=sensor_ids,
        name=name or paths[0].stem,
        source=label,
        metadata={
            "format": "rosbag",
            "time_origin_ns": t0,
            "time_source": time_source,
            "radar_topics": list(radar_topics),
            "reference_topic": reference_topic,
            "base_frame": base_frame,
            "reference_point": list(reference_point),
            "mounts_from": "given" if explicit is not None else tf_topic,
            "dropped_non_finite_points": dropped,
        },
    )


def _reference(
    reader: Any,
    label: str,
    topic: str,
    msgtype: str,
    tree: _TransformTree,
    base_frame: str,
    rear_axle: tuple[float, float, float],
    time_source: str,
    t0: int,
) -> ReferenceOdometry:
    stamps, rows, frames = [], [], set()
    for conn, bag_ns, raw in reader.messages(connections=_topic_connections(reader, topic)):
        msg = reader.deserialize(raw, conn.msgtype)
        stamps.append(_stamp_ns(msg.header.stamp) if time_source == "header" else int(bag_ns))
        if msgtype == ODOMETRY:
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            yaw = _frames.planar_pose(_frames.rotation_from_quaternion(q.x, q.y, q.z, q.w), [0, 0])
            twist = msg.twist.twist
            rows.append((p.x, p.y, yaw[2], twist.linear.x, twist.linear.y, twist.angular.z))
            frames.add(_frame(msg.child_frame_id) or base_frame)
        else:
            twist = msg.twist.twist if msgtype.endswith("WithCovarianceStamped") else msg.twist
            rows.append((0.0, 0.0, 0.0, twist.linear.x, twist.linear.y, twist.angular.z))
            frames.add(_frame(msg.header.frame_id) or base_frame)
    where = f"{label}: {topic}"
    if len(frames) > 1:
        raise DatasetFormatError(f"{where}: the body frame changes ({', '.join(sorted(frames))})")
    if not rows:
        raise DatasetFormatError(f"{where}: no messages")
    body = frames.pop()
    if body == base_frame:
        body_in_base = (0.0, 0.0, 0.0)
    else:
        found = tree.lookup(base_frame, body)
        if found is None:
            raise DatasetFormatError(
                f"{where}: no transform from {base_frame!r} to the odometry frame {body!r}"
            )
        body_in_base = _frames.planar_pose(*found)
    offset = _frames.compose(_frames.inverse(body_in_base), rear_axle)
    stamps_ns = np.asarray(stamps, dtype=np.int64)
    order = np.argsort(stamps_ns, kind="stable")
    time = (stamps_ns[order] - t0) * 1e-9
    columns = np.asarray(rows, dtype=float)[order]
    x, y, yaw, vx, vy, yaw_rate = columns.T
    if msgtype != ODOMETRY:  # integrate the pose (body frame twist) for the trajectory figure
        yaw = _integrate(yaw_rate, time)
        x = _integrate(vx * np.cos(yaw) - vy * np.sin(yaw), time)
        y = _integrate(vx * np.sin(yaw) + vy * np.cos(yaw), time)
    moved = _frames.transfer_odometry(x, y, np.unwrap(yaw), vx, vy, yaw_rate, offset)
    x, y, yaw, vx, vy, yaw_rate = moved
    return ReferenceOdometry.from_arrays(time, x, y, yaw, vx, yaw_rate, vy=vy, source=where)


def _integrate(rate: np.ndarray, time: np.ndarray) -> np.ndarray:
    """Trapezoidal integral from 0 at ``time[0]``."""
    return np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(time))))
