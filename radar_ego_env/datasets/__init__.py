"""Recorded radar data: loaders into one :class:`Recording` (the ``data`` extra).

* :func:`load_radarscenes` -- a RadarScenes sequence (HDF5 + JSON; needs h5py);
* :func:`load_table` -- a generic per-detection CSV/Parquet table with a mounts file and a
  reference-odometry table (needs pyarrow);
* :func:`load_rosbag` -- ROS 1/2 bags: PointCloud2 radar topics, ``/tf_static``, odometry
  (needs rosbags);
* :func:`load_nuscenes` -- one nuScenes scene: ``v1.0-*`` tables and the radar PCD files;
* :func:`load_recording` -- any of them by path (:func:`detect_format`);
* :func:`group_latest_per_sensor` -- one-radar-at-a-time cycles into multi-radar groups
  (the name of :func:`radar_ego_env.estimation.grouping.group_cycles` here; groups are
  :class:`~radar_ego_env.estimation.grouping.GroupedCycle`, ``CycleGroup`` here).

Labels are int8 classes, :data:`LABEL_STATIONARY` 0, :data:`LABEL_MOVING` 1,
:data:`LABEL_CLUTTER` 2 (the simulated radar's, defined in :mod:`radar_ego_env.radar`).

No data ship with the package; see ``docs/datasets.md`` for formats, frames and licences.
"""

from __future__ import annotations

from radar_ego_env.datasets._io import MissingDependencyError
from radar_ego_env.datasets.formats import detect_format, load_recording
from radar_ego_env.datasets.nuscenes import NUSCENES_RADARS, load_nuscenes
from radar_ego_env.datasets.pcd import read_pcd
from radar_ego_env.datasets.radarscenes import (
    RADARSCENES_STATIC_LABEL,
    load_radarscenes,
    read_sensors_json,
)
from radar_ego_env.datasets.recording import (
    DatasetFormatError,
    RecordedCycle,
    Recording,
    ReferenceOdometry,
    ReferenceSample,
)
from radar_ego_env.datasets.rosbag import DOPPLER_FIELD_NAMES, PointCloudFields, load_rosbag
from radar_ego_env.datasets.table import load_table, read_mounts
from radar_ego_env.estimation.grouping import GroupedCycle as CycleGroup
from radar_ego_env.estimation.grouping import group_cycles as group_latest_per_sensor
from radar_ego_env.radar import LABEL_CLUTTER, LABEL_MOVING, LABEL_STATIONARY

__all__ = [
    "DOPPLER_FIELD_NAMES",
    "LABEL_CLUTTER",
    "LABEL_MOVING",
    "LABEL_STATIONARY",
    "NUSCENES_RADARS",
    "RADARSCENES_STATIC_LABEL",
    "CycleGroup",
    "DatasetFormatError",
    "MissingDependencyError",
    "PointCloudFields",
    "RecordedCycle",
    "Recording",
    "ReferenceOdometry",
    "ReferenceSample",
    "detect_format",
    "group_latest_per_sensor",
    "load_nuscenes",
    "load_radarscenes",
    "load_recording",
    "load_rosbag",
    "load_table",
    "read_mounts",
    "read_pcd",
    "read_sensors_json",
]
