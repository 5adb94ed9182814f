"""Loader for a generic per-detection table (CSV or Parquet), so any recording fits.

Files (column names exact, units fixed; extra columns are ignored):

* detections: ``time`` (s), ``sensor`` (id matching the mounts file: integer or text),
  ``azimuth`` (rad, sensor frame, counter-clockwise from boresight), ``range`` (m),
  ``radial_velocity`` (m/s, range rate, positive receding: NOT ego-compensated), and
  optionally ``label``: the class of the detection, ``0`` or ``stationary``, ``1`` or
  ``moving``, ``2`` or ``clutter`` (the project's int8 classes, ``LABEL_STATIONARY`` ...
  of :mod:`radar_ego_env.radar`); a true/false column is refused (which way round would
  be a guess). Rows with the same ``(time, sensor)`` form one radar cycle.
* mounts: CSV with columns ``sensor, x, y, yaw`` or JSON (a list of
  ``{"sensor", "x", "y", "yaw"}`` objects, or ``{"<sensor>": {"x", "y", "yaw"}}``); m, m,
  rad in the ISO 8855 vehicle frame (origin rear axle, x forward, y left, yaw CCW).
* reference (optional): ``time`` (s, reference clock), ``x``, ``y`` (m), ``yaw`` (rad),
  ``vx`` (m/s), ``yaw_rate`` (rad/s), optional ``vy`` (m/s).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.datasets._io import import_pyarrow
from radar_ego_env.datasets.recording import (
    DatasetFormatError,
    RecordedCycle,
    Recording,
    ReferenceOdometry,
    _readonly,
)
from radar_ego_env.radar import LABEL_CLUTTER, LABEL_MOVING, LABEL_STATIONARY

__all__ = ["load_table", "read_columns", "read_mounts"]

_SUFFIXES = {".csv": "csv", ".parquet": "parquet", ".pq": "parquet"}


def read_columns(
    path: str | Path, required: tuple[str, ...], optional: tuple[str, ...] = ()
) -> dict[str, np.ndarray]:
    """Columns of a CSV or Parquet file as NumPy arrays (text columns as ``str``).

    Raises:
        DatasetFormatError: missing file, unknown suffix, unreadable file, missing column.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetFormatError(f"{path}: file not found")
    kind = _SUFFIXES.get(path.suffix.lower())
    if kind is None:
        raise DatasetFormatError(f"{path}: unknown table format (use .csv, .parquet or .pq)")
    pa, pa_csv, pa_parquet = import_pyarrow()
    try:
        table = pa_csv.read_csv(path) if kind == "csv" else pa_parquet.read_table(path)
    except (pa.ArrowInvalid, OSError) as err:
        first = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise DatasetFormatError(f"{path}: cannot read as {kind} ({first})") from None
    names = set(table.column_names)
    out = {}
    for name in required + optional:
        if name not in names:
            if name in required:
                have = ", ".join(table.column_names)
                raise DatasetFormatError(f"{path}: missing column {name!r} (columns: {have})")
            continue
        column = table.column(name)
        if pa.types.is_string(column.type) or pa.types.is_large_string(column.type):
            out[name] = np.asarray(column.to_pylist(), dtype=object)
        else:
            out[name] = column.to_numpy()
    return out


def _numeric(path: Path, name: str, values: np.ndarray, finite: bool = True) -> np.ndarray:
    if values.dtype.kind == "b":
        return values.astype(float)
    if values.dtype.kind not in "iuf":
        raise DatasetFormatError(f"{path}: column {name!r} must be numeric, got {values.dtype}")
    out = values.astype(float)
    if finite and not np.all(np.isfinite(out)):
        raise DatasetFormatError(f"{path}: column {name!r} has empty or non-finite values")
    return out


_LABEL_NAMES = {"stationary": LABEL_STATIONARY, "moving": LABEL_MOVING, "clutter": LABEL_CLUTTER}
_LABEL_RULE = "0/1/2 or stationary/moving/clutter (0 = stationary, 1 = moving, 2 = clutter)"


def _labels(path: Path, raw: np.ndarray) -> np.ndarray:
    """The ``label`` column as int8 classes (names or codes)."""
    if raw.dtype == object:
        text = np.char.strip(np.char.lower(raw.astype(str)))
        codes = {**_LABEL_NAMES, **{str(v): v for v in _LABEL_NAMES.values()}}
        unknown = sorted(set(text.tolist()) - codes.keys())
        if unknown:
            raise DatasetFormatError(
                f"{path}: column 'label' must be {_LABEL_RULE}, got {unknown[0]!r}"
            )
        return np.array([codes[t] for t in text.tolist()], dtype=np.int8)
    if raw.dtype.kind == "b":
        raise DatasetFormatError(f"{path}: column 'label' must be {_LABEL_RULE}, got true/false")
    values = _numeric(path, "label", raw)
    if not np.all(np.isin(values, list(_LABEL_NAMES.values()))):
        raise DatasetFormatError(f"{path}: column 'label' must be {_LABEL_RULE}")
    return values.astype(np.int8)


def _sensor_keys(values: Any) -> list[str]:
    """Sensor ids as comparable text (``1`` and ``1.0`` and ``"1"`` are the same radar)."""
    out = []
    for v in np.asarray(values, dtype=object).tolist():
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        out.append(str(v).strip())
    return out


def read_mounts(path: str | Path) -> tuple[tuple[str, ...], np.ndarray]:
    """Sensor ids and ``(M, 3)`` mounts ``(x, y, yaw)`` from a CSV or JSON mounts file.

    Raises:
        DatasetFormatError: missing file or field, non-numeric or repeated entries.
    """
    path = Path(path)
    if path.suffix.lower() == ".json":
        if not path.is_file():
            raise DatasetFormatError(f"{path}: file not found")
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise DatasetFormatError(f"{path}: invalid JSON ({err})") from None
        if isinstance(data, dict):
            entries = [{"sensor": k, **v} if isinstance(v, dict) else v for k, v in data.items()]
        elif isinstance(data, list):
            entries = data
        else:
            raise DatasetFormatError(f"{path}: expected a list or an object of mounts")
        ids, rows = [], []
        for index, entry in enumerate(entries):
            if not isinstance(entry, dict) or "sensor" not in entry:
                raise DatasetFormatError(f"{path}: mount {index} needs a 'sensor' field")
            row = []
            for name in ("x", "y", "yaw"):
                value = entry.get(name)
                if isinstance(value, bool) or not isinstance(value, int | float):
                    raise DatasetFormatError(
                        f"{path}: mount {entry['sensor']!r} field {name!r} must be a number"
                    )
                row.append(float(value))
            ids.append(entry["sensor"])
            rows.append(row)
        keys = _sensor_keys(ids)
        arr = np.array(rows, dtype=float).reshape(-1, 3)
    else:
        cols = read_columns(path, ("sensor", "x", "y", "yaw"))
        keys = _sensor_keys(cols["sensor"])
        arr = np.stack([_numeric(path, n, cols[n]) for n in ("x", "y", "yaw")], axis=1)
    if not keys:
        raise DatasetFormatError(f"{path}: no mounts")
    if not np.all(np.isfinite(arr)):
        raise DatasetFormatError(f"{path}: mount poses must be finite")
    if len(set(keys)) != len(keys):
        raise DatasetFormatError(f"{path}: field 'sensor' repeats a radar id")
    return tuple(keys), arr


def load_table(
    detections: str | Path,
    mounts: str | Path,
    reference: str | Path | None = None,
    name: str | None = None,
) -> Recording:
    """Load a recording from a detections table, a mounts file and a reference table.

    Args:
        detections: CSV/Parquet with ``time, sensor, azimuth, range, radial_velocity``
            [, ``label``] (see the module docstring for units and label classes).
        mounts: CSV/JSON with ``sensor, x, y, yaw``.
        reference: optional CSV/Parquet with ``time, x, y, yaw, vx, yaw_rate`` [, ``vy``].
        name: label for outputs (default the detections file's stem).

    Returns:
        The :class:`Recording`, one cycle per ``(time, sensor)``, in time order.

    Raises:
        DatasetFormatError: a missing file or column, non-numeric or non-finite values, a
            sensor without a mount (message names the file and the field).
        MissingDependencyError: pyarrow is not installed (the ``data`` extra).
    """
    det_path = Path(detections)
    sensor_ids, mount_array = read_mounts(mounts)
    cols = read_columns(
        det_path, ("time", "sensor", "azimuth", "range", "radial_velocity"), ("label",)
    )
    time = _numeric(det_path, "time", cols["time"])
    azimuth = _numeric(det_path, "azimuth", cols["azimuth"])
    rng = _numeric(det_path, "range", cols["range"])
    vr = _numeric(det_path, "radial_velocity", cols["radial_velocity"])
    label = None if "label" not in cols else _labels(det_path, cols["label"])
    index_of = {key: i for i, key in enumerate(sensor_ids)}
    raw_sensor = cols["sensor"]
    if raw_sensor.dtype == object:
        raw_sensor = raw_sensor.astype(str)
    values, inverse = np.unique(raw_sensor, return_inverse=True)  # few radars, many rows
    keys = _sensor_keys(values)
    missing = sorted(set(keys) - index_of.keys())
    if missing:
        raise DatasetFormatError(
            f"{det_path}: column 'sensor' value {missing[0]!r} has no mount in {mounts}"
        )
    sensor = np.array([index_of[k] for k in keys], dtype=np.int64)[inverse.reshape(-1)]
    order = np.lexsort((sensor, time))
    time, sensor, azimuth, rng, vr = (a[order] for a in (time, sensor, azimuth, rng, vr))
    if label is not None:
        label = label[order]
    if time.size:
        new = np.concatenate(([True], (np.diff(time) != 0) | (np.diff(sensor) != 0)))
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], time.size)
    else:
        starts = ends = np.zeros(0, dtype=np.int64)
    cycles = tuple(
        RecordedCycle(
            time=float(time[a]),
            sensor=_readonly(sensor[a:b].copy()),
            azimuth=_readonly(azimuth[a:b].copy()),
            radial_velocity=_readonly(vr[a:b].copy()),
            range=_readonly(rng[a:b].copy()),
            label=None if label is None else _readonly(label[a:b].copy()),
        )
        for a, b in zip(starts, ends, strict=True)
    )
    ref = None
    if reference is not None:
        ref_path = Path(reference)
        rc = read_columns(ref_path, ("time", "x", "y", "yaw", "vx", "yaw_rate"), ("vy",))
        ref = ReferenceOdometry.from_arrays(
            *(_numeric(ref_path, n, rc[n]) for n in ("time", "x", "y", "yaw", "vx", "yaw_rate")),
            vy=_numeric(ref_path, "vy", rc["vy"]) if "vy" in rc else None,
            source=str(ref_path),
        )
    return Recording(
        mounts=_readonly(mount_array),
        cycles=cycles,
        reference=ref,
        sensor_ids=sensor_ids,
        name=name or det_path.stem,
        source=str(det_path),
        metadata={"format": "table"},
    )
