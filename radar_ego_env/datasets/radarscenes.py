"""Loader for the RadarScenes layout (Schumann et al. 2021, radar-scenes.com).

Layout read (published description of the data set; the official devkit ``radar_scenes``
is not needed)::

    data/sensors.json                 {"radar_1": {"id": 1, "x": .., "y": .., "yaw": ..}, ...}
    data/sequence_N/scenes.json       {"sequence_name", "first_timestamp", "last_timestamp",
                                       "scenes": {"<timestamp>": {"sensor_id",
                                       "radar_indices": [start, end], ...}}}
    data/sequence_N/radar_data.h5     compound datasets "radar_data" and "odometry"

``radar_data`` columns used: ``timestamp`` (µs, integer), ``sensor_id`` (integer),
``range_sc`` (m), ``azimuth_sc`` (rad, sensor frame, counter-clockwise),
``vr`` (m/s, radial velocity, negative approaching: the range rate) and, if present,
``label_id`` (11 = static environment). ``odometry`` columns: ``timestamp`` (µs),
``x_seq``, ``y_seq`` (m), ``yaw_seq`` (rad), ``vx`` (m/s), ``yaw_rate`` (rad/s).

Frames: RadarScenes' car coordinate system has its origin at the middle of the rear
axle, x forward, y left, angles counter-clockwise (``x_cc = x + r cos(yaw + azimuth_sc)``),
which is ISO 8855 as used here: mounts and azimuths are taken as they are. Times become
seconds from the first radar timestamp; the odometry uses the same origin.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.datasets._io import import_h5py
from radar_ego_env.datasets.recording import (
    DatasetFormatError,
    RecordedCycle,
    Recording,
    ReferenceOdometry,
    _readonly,
)
from radar_ego_env.radar import LABEL_MOVING, LABEL_STATIONARY

__all__ = ["RADARSCENES_STATIC_LABEL", "load_radarscenes", "read_sensors_json"]

RADARSCENES_STATIC_LABEL = 11
"""``label_id`` of the static environment in RadarScenes."""

_RADAR_FIELDS = ("timestamp", "sensor_id", "range_sc", "azimuth_sc", "vr")
_ODOMETRY_FIELDS = ("timestamp", "x_seq", "y_seq", "yaw_seq", "vx", "yaw_rate")
_INTEGER_FIELDS = ("timestamp", "sensor_id", "label_id")


def read_sensors_json(path: str | Path) -> tuple[tuple[int, ...], np.ndarray]:
    """Sensor ids (sorted) and ``(M, 3)`` mounts ``(x, y, yaw)`` from a ``sensors.json``.

    Accepts RadarScenes' ``{"radar_<id>": {"x", "y", "yaw"[, "id"]}}``.

    Raises:
        DatasetFormatError: missing file, invalid JSON, missing or non-numeric x/y/yaw.
    """
    path = Path(path)
    data = _read_json(path)
    if not isinstance(data, dict) or not data:
        raise DatasetFormatError(f"{path}: expected an object of radar entries")
    rows: dict[int, tuple[float, float, float]] = {}
    for key, entry in data.items():
        if not isinstance(entry, dict):
            raise DatasetFormatError(f"{path}: entry {key!r} is not an object")
        sensor_id = entry.get("id")
        if sensor_id is None:
            suffix = str(key).rsplit("_", 1)[-1]
            if not suffix.isdigit():
                raise DatasetFormatError(f"{path}: entry {key!r} has no integer 'id'")
            sensor_id = int(suffix)
        values = []
        for name in ("x", "y", "yaw"):
            value = entry.get(name)
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise DatasetFormatError(f"{path}: entry {key!r} field {name!r} must be a number")
            if not np.isfinite(value):
                raise DatasetFormatError(f"{path}: entry {key!r} field {name!r} is not finite")
            values.append(float(value))
        rows[int(sensor_id)] = (values[0], values[1], values[2])
    ids = tuple(sorted(rows))
    return ids, np.array([rows[i] for i in ids], dtype=float)


def _read_json(path: Path) -> Any:
    if not path.is_file():
        raise DatasetFormatError(f"{path}: file not found")
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetFormatError(f"{path}: invalid JSON ({err})") from None


def _resolve(sequence_dir: str | Path) -> Path:
    path = Path(sequence_dir)
    if path.is_file() and path.name in ("scenes.json", "radar_data.h5"):
        path = path.parent
    if not path.is_dir():
        raise DatasetFormatError(f"{path}: not a RadarScenes sequence directory")
    return path


def _table(h5: Any, h5_path: Path, name: str, required: tuple[str, ...]) -> np.ndarray:
    if name not in h5:
        raise DatasetFormatError(f"{h5_path}: no dataset {name!r}")
    dataset = h5[name]
    names = dataset.dtype.names
    if names is None:
        raise DatasetFormatError(f"{h5_path}: dataset {name!r} is not a compound table")
    for field in required:
        if field not in names:
            raise DatasetFormatError(f"{h5_path}: dataset {name!r} has no field {field!r}")
    wanted = [f for f in names if f in required or f == "label_id"]
    data = dataset.fields(wanted)[()] if len(wanted) > 1 else dataset[()]
    for field in wanted:
        kind = data.dtype[field].kind
        expected = "iu" if field in _INTEGER_FIELDS else "f"
        if kind not in expected:
            what = "an integer" if expected == "iu" else "a float"
            raise DatasetFormatError(
                f"{h5_path}: {name}.{field} must be {what} field, got dtype {data.dtype[field]}"
            )
    return np.atleast_1d(data)


def load_radarscenes(sequence_dir: str | Path, sensors_json: str | Path | None = None) -> Recording:
    """Load one RadarScenes sequence as a :class:`Recording`.

    Args:
        sequence_dir: ``data/sequence_N`` (or its ``scenes.json`` / ``radar_data.h5``).
        sensors_json: the mounts file; default ``data/sensors.json`` (the sequence
            directory's parent).

    Returns:
        The recording: one cycle per scene (one radar measurement), in time order;
        labels where the file has ``label_id``: ``LABEL_STATIONARY`` for 11 (static
        environment, which includes RadarScenes' clutter), ``LABEL_MOVING`` otherwise;
        the odometry as reference (no lateral speed).

    Raises:
        DatasetFormatError: a missing file, dataset or field, a wrong dtype, scene indices
            outside the table, a scene whose rows disagree with its sensor id or timestamp.
        MissingDependencyError: h5py is not installed (the ``data`` extra).
    """
    seq = _resolve(sequence_dir)
    if sensors_json is not None:
        sensors_path = Path(sensors_json)
    else:  # the published text also calls it "sensor.json"
        sensors_path = seq.parent / "sensors.json"
        if not sensors_path.is_file() and (seq.parent / "sensor.json").is_file():
            sensors_path = seq.parent / "sensor.json"
    if not sensors_path.is_file():
        raise DatasetFormatError(
            f"{sensors_path}: file not found (RadarScenes keeps the mounts in data/sensors.json;"
            " pass sensors_json=...)"
        )
    sensor_ids, mounts = read_sensors_json(sensors_path)
    scenes_path = seq / "scenes.json"
    scenes_json = _read_json(scenes_path)
    if not isinstance(scenes_json, dict) or not isinstance(scenes_json.get("scenes"), dict):
        raise DatasetFormatError(f"{scenes_path}: field 'scenes' missing or not an object")
    h5_path = seq / "radar_data.h5"
    if not h5_path.is_file():
        raise DatasetFormatError(f"{h5_path}: file not found")
    h5py = import_h5py()
    try:
        with h5py.File(h5_path, "r") as h5:
            radar = _table(h5, h5_path, "radar_data", _RADAR_FIELDS)
            odometry = _table(h5, h5_path, "odometry", _ODOMETRY_FIELDS)
    except OSError as err:
        raise DatasetFormatError(f"{h5_path}: not a readable HDF5 file ({err})") from None

    n_rows = radar.shape[0]
    index_of = {sid: i for i, sid in enumerate(sensor_ids)}
    unknown = sorted({int(s) for s in np.unique(radar["sensor_id"])} - set(index_of))
    if unknown:
        raise DatasetFormatError(
            f"{h5_path}: radar_data.sensor_id {unknown[0]} has no mount in {sensors_path}"
        )
    for field in ("range_sc", "azimuth_sc", "vr"):
        if not np.all(np.isfinite(radar[field])):
            raise DatasetFormatError(f"{h5_path}: radar_data.{field} has non-finite values")
    timestamps_us = radar["timestamp"].astype(np.int64)
    t0 = int(timestamps_us.min()) if n_rows else 0
    azimuth = radar["azimuth_sc"].astype(float)
    vr = radar["vr"].astype(float)
    rng = radar["range_sc"].astype(float)
    label = None
    if "label_id" in radar.dtype.names:  # static environment, else a moving object class
        static = radar["label_id"] == RADARSCENES_STATIC_LABEL
        label = np.where(static, LABEL_STATIONARY, LABEL_MOVING).astype(np.int8)

    cycles = []
    for key, scene in scenes_json["scenes"].items():
        where = f"{scenes_path}: scene {key}"
        try:
            start, end = (int(v) for v in scene["radar_indices"])
            sensor_id = int(scene["sensor_id"])
            stamp = int(key)
        except (KeyError, TypeError, ValueError):
            raise DatasetFormatError(
                f"{where}: needs an integer timestamp key, 'sensor_id' and 'radar_indices'"
            ) from None
        if not 0 <= start <= end <= n_rows:
            raise DatasetFormatError(
                f"{where}: radar_indices [{start}, {end}] outside radar_data ({n_rows} rows)"
            )
        if sensor_id not in index_of:
            raise DatasetFormatError(f"{where}: sensor_id {sensor_id} has no mount")
        rows = slice(start, end)
        if np.any(radar["sensor_id"][rows] != sensor_id):
            raise DatasetFormatError(f"{where}: radar_data.sensor_id rows disagree with the scene")
        if np.any(timestamps_us[rows] != stamp):
            raise DatasetFormatError(f"{where}: radar_data.timestamp rows disagree with the scene")
        cycles.append(
            (
                stamp,
                RecordedCycle(
                    time=(stamp - t0) * 1e-6,
                    sensor=_readonly(np.full(end - start, index_of[sensor_id], dtype=np.int64)),
                    azimuth=_readonly(azimuth[rows].copy()),
                    radial_velocity=_readonly(vr[rows].copy()),
                    range=_readonly(rng[rows].copy()),
                    label=None if label is None else _readonly(label[rows].copy()),
                ),
            )
        )
    cycles.sort(key=lambda item: item[0])

    odo_t = (odometry["timestamp"].astype(np.int64) - t0) * 1e-6
    reference = ReferenceOdometry.from_arrays(
        odo_t,
        odometry["x_seq"],
        odometry["y_seq"],
        odometry["yaw_seq"],
        odometry["vx"],
        odometry["yaw_rate"],
        source=f"{h5_path}: odometry",
    )
    return Recording(
        mounts=_readonly(mounts),
        cycles=tuple(c for _, c in cycles),
        reference=reference,
        sensor_ids=sensor_ids,
        name=str(scenes_json.get("sequence_name", seq.name)),
        source=str(seq),
        metadata={"format": "radarscenes", "time_origin_us": t0},
    )
