"""Open any supported recording by its path: format detection, input checks, one loader call.

Used by ``radar-ego replay`` (the checks run before any work; messages name the command's
options) and by anyone who wants one entry point for every format.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from radar_ego_env.datasets.nuscenes import is_nuscenes, load_nuscenes
from radar_ego_env.datasets.radarscenes import load_radarscenes
from radar_ego_env.datasets.recording import Recording
from radar_ego_env.datasets.rosbag import is_rosbag, load_rosbag
from radar_ego_env.datasets.table import load_table

__all__ = ["FORMATS", "LOADER_OPTIONS", "check_inputs", "detect_format", "load_recording"]

FORMATS = ("radarscenes", "table", "rosbag", "nuscenes")
LOADER_OPTIONS = {
    "rosbag": ("radar_topics", "reference_topic", "base_frame", "fields", "reference_point"),
    "nuscenes": ("scene", "version", "channels", "reference_source"),
}
"""Keyword options :func:`load_recording` passes to each format's loader."""


def detect_format(path: str | Path) -> str:
    """``"radarscenes"`` for a sequence directory (or its scenes.json / radar_data.h5),
    ``"table"`` for a .csv/.parquet/.pq file, ``"rosbag"`` for a ROS 1 ``.bag`` or a ROS 2
    bag (directory with metadata.yaml, ``.db3``, ``.mcap``), ``"nuscenes"`` for a nuScenes
    data root (holding ``v1.0-*/``).

    Raises:
        ValueError: the path does not exist or is neither.
    """
    p = Path(path)
    if not p.exists():
        raise ValueError(f"recording not found: {p}")
    if p.is_dir() and ((p / "radar_data.h5").exists() or (p / "scenes.json").exists()):
        return "radarscenes"
    if p.is_file() and p.name in ("radar_data.h5", "scenes.json"):
        return "radarscenes"
    if p.is_file() and p.suffix.lower() in (".csv", ".parquet", ".pq"):
        return "table"
    if is_rosbag(p):
        return "rosbag"
    if is_nuscenes(p):
        return "nuscenes"
    raise ValueError(
        f"{p}: not a RadarScenes sequence directory, a .csv/.parquet detections table, a ROS "
        "bag nor a nuScenes data root (use --format)"
    )


def check_inputs(
    path: str | Path,
    fmt: str | None = None,
    mounts: str | Path | None = None,
    reference: str | Path | None = None,
    options: dict[str, Any] | None = None,
) -> str:
    """Validate the replay inputs before any work; return the format. ``options`` are the
    format's loader options (:data:`LOADER_OPTIONS`).

    Raises:
        ValueError: one line naming what is wrong.
    """
    fmt = fmt or detect_format(path)
    if fmt not in FORMATS:
        raise ValueError(f"unknown format {fmt!r}; choose {' or '.join(FORMATS)}")
    if not Path(path).exists():
        raise ValueError(f"recording not found: {path}")
    if fmt == "table" and mounts is None:
        raise ValueError("a detections table needs --mounts FILE (sensor, x, y, yaw)")
    if fmt != "table" and reference is not None:
        raise ValueError(f"{fmt} carries its own reference: --reference is for tables")
    if fmt == "nuscenes" and mounts is not None:
        raise ValueError("nuScenes carries its mounts (calibrated_sensor): --mounts is not used")
    wrong = sorted(set(options or {}) - set(LOADER_OPTIONS.get(fmt, ())))
    if wrong:
        allowed = ", ".join(LOADER_OPTIONS.get(fmt, ())) or "none"
        raise ValueError(f"option {wrong[0]!r} is not for {fmt} recordings (theirs: {allowed})")
    for name, value in (("--mounts", mounts), ("--reference", reference)):
        if value is not None and not Path(value).is_file():
            raise ValueError(f"{name} file not found: {value}")
    return fmt


def load_recording(
    path: str | Path,
    fmt: str | None = None,
    mounts: str | Path | None = None,
    reference: str | Path | None = None,
    **options: Any,
) -> Recording:
    """Load a recording in any format (``mounts`` overrides RadarScenes' sensors.json and a
    bag's /tf_static); ``options`` go to :func:`load_rosbag` / :func:`load_nuscenes`
    (``radar_topics``, ``reference_topic``, ``base_frame``; ``scene``, ``version``)."""
    fmt = check_inputs(path, fmt, mounts, reference, options)
    if fmt == "radarscenes":
        return load_radarscenes(path, sensors_json=mounts)
    if fmt == "rosbag":
        return load_rosbag(path, mounts=mounts, **options)
    if fmt == "nuscenes":
        return load_nuscenes(path, **options)
    assert mounts is not None
    return load_table(path, mounts, reference)
