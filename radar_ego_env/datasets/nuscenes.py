"""Loader for nuScenes' own layout (no devkit needed): one scene's five radars and ego poses.

Layout read (nuScenes schema, docs/datasets.md "nuScenes")::

    <dataroot>/v1.0-<split>/{scene, sample, sample_data, calibrated_sensor, sensor,
                            ego_pose, log}.json
    <dataroot>/samples/RADAR_*/<log>__RADAR_*__<µs>.pcd     key frames
    <dataroot>/sweeps/RADAR_*/<log>__RADAR_*__<µs>.pcd      the sweeps between them

* cycles: every radar ``sample_data`` of the scene (key frames and sweeps), at its
  ``timestamp`` (µs), read with :func:`~radar_ego_env.datasets.pcd.read_pcd`. The radial
  velocity is the raw relative velocity ``(vx, vy)`` (radar frame, NOT the
  ego-motion-compensated ``vx_comp, vy_comp``) projected on the line of sight,
  ``(x vx + y vy) / sqrt(x² + y²)``: the range rate, positive receding. Points are kept by
  the devkit's default filters (``invalid_state == 0``, ``ambig_state == 3``, every
  ``dyn_prop``), configurable. No per-point labels (``label=None``).
* mounts: ``calibrated_sensor`` (translation and rotation ``[w, x, y, z]`` of the radar in
  the ego frame). nuScenes' ego frame is ISO 8855 with its origin at the middle of the rear
  axle (projected to the ground; devkit issues #108, #487), so nothing is moved.
* reference: ``ego_pose`` (the rear axle's pose in the map frame, from lidar
  localisation) of the scene's ``LIDAR_TOP`` sample data (20 Hz), differentiated by a local
  quadratic least-squares fit over +-``derivative_half_window_s`` (exact for constant
  acceleration): ``yaw_rate`` from the unwrapped yaw, ``(vx, vy)`` the map-frame velocity
  rotated into the vehicle frame at that pose. Or, with ``reference_source="can_bus"``, the CAN-bus
  expansion's ``can_bus/<scene>_pose.json`` (50 Hz: ``pos``, ``orientation``, and ``vel``,
  ``rotation_rate`` measured in the ego frame), nothing differentiated.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.datasets import _frames
from radar_ego_env.datasets.pcd import read_pcd
from radar_ego_env.datasets.recording import (
    DatasetFormatError,
    RecordedCycle,
    Recording,
    ReferenceOdometry,
    _readonly,
)

__all__ = ["NUSCENES_RADARS", "is_nuscenes", "load_nuscenes"]

NUSCENES_RADARS = (
    "RADAR_FRONT",
    "RADAR_FRONT_LEFT",
    "RADAR_FRONT_RIGHT",
    "RADAR_BACK_LEFT",
    "RADAR_BACK_RIGHT",
)
"""nuScenes' radar channels (the mount rows' order)."""

_TABLES = ("scene", "sample", "sample_data", "calibrated_sensor", "sensor", "ego_pose", "log")


def _version_dirs(root: Path) -> list[Path]:
    return sorted(p for p in root.glob("v1.0-*") if (p / "scene.json").is_file())


def is_nuscenes(path: str | Path) -> bool:
    """A nuScenes data root (holding a ``v1.0-*`` table directory) or such a directory."""
    p = Path(path)
    return p.is_dir() and (bool(_version_dirs(p)) or (p / "scene.json").is_file())


def _resolve(dataroot: str | Path, version: str | None) -> tuple[Path, Path]:
    root = Path(dataroot)
    if not root.is_dir():
        raise DatasetFormatError(f"{root}: not a nuScenes data root (directory not found)")
    if (root / "scene.json").is_file() and root.name.startswith("v1.0-"):
        if version is not None and version != root.name:
            raise DatasetFormatError(f"{root}: is version {root.name}, not {version}")
        return root.parent, root
    if version is not None:
        vdir = root / version
        if not (vdir / "scene.json").is_file():
            have = ", ".join(p.name for p in _version_dirs(root)) or "none"
            raise DatasetFormatError(f"{vdir}: no scene.json (versions here: {have})")
        return root, vdir
    found = _version_dirs(root)
    if not found:
        raise DatasetFormatError(f"{root}: no v1.0-*/scene.json (not a nuScenes data root)")
    if len(found) > 1:
        names = ", ".join(p.name for p in found)
        raise DatasetFormatError(f"{root}: several versions ({names}); choose one with version=")
    return root, found[0]


def _table(vdir: Path, name: str) -> list[dict[str, Any]]:
    path = vdir / f"{name}.json"
    if not path.is_file():
        raise DatasetFormatError(f"{path}: file not found")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetFormatError(f"{path}: invalid JSON ({err})") from None
    if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
        raise DatasetFormatError(f"{path}: expected a list of records")
    return data


def _field(record: dict[str, Any], key: str, where: str) -> Any:
    if key not in record:
        raise DatasetFormatError(f"{where}: record {record.get('token', '?')!r} has no {key!r}")
    return record[key]


def _pose(record: dict[str, Any], where: str) -> tuple[np.ndarray, np.ndarray]:
    """``(R, t)`` of a record with ``translation [x, y, z]`` and ``rotation [w, x, y, z]``."""
    translation = np.asarray(_field(record, "translation", where), dtype=float)
    rotation = np.asarray(_field(record, "rotation", where), dtype=float)
    if translation.shape != (3,) or rotation.shape != (4,):
        raise DatasetFormatError(
            f"{where}: record {record.get('token', '?')!r} needs translation [x, y, z] "
            "and rotation [w, x, y, z]"
        )
    try:
        w, x, y, z = rotation
        return _frames.rotation_from_quaternion(x, y, z, w), translation
    except ValueError as err:
        raise DatasetFormatError(f"{where}: record {record.get('token', '?')!r}: {err}") from None


def local_quadratic_derivative(
    time: np.ndarray, values: np.ndarray, half_window_s: float
) -> np.ndarray:
    """Derivative of ``values`` (``(K, D)``) at each ``time`` (s) from a least-squares
    quadratic ``a + b τ + c τ²`` over the samples within ``±half_window_s`` (at least the
    three nearest): ``b``. Exact for polynomials up to degree two; for a symmetric window
    of uniform samples the bias is about ``f''' h² / 10``."""
    time = np.asarray(time, dtype=float)
    values = np.asarray(values, dtype=float).reshape(time.shape[0], -1)
    out = np.empty_like(values)
    lo = np.searchsorted(time, time - half_window_s, side="left")
    hi = np.searchsorted(time, time + half_window_s, side="right")
    for k in range(time.shape[0]):
        a, b = int(lo[k]), int(hi[k])
        if b - a < 3:
            nearest = np.argsort(np.abs(time - time[k]), kind="stable")[:3]
            a, b = int(nearest.min()), int(nearest.max()) + 1
        tau = time[a:b] - time[k]
        design = np.stack([np.ones_like(tau), tau, tau * tau], axis=1)
        coef, *_ = np.linalg.lstsq(design, values[a:b] - values[k], rcond=None)
        out[k] = coef[1]
    return out


def load_nuscenes(
    dataroot: str | Path,
    scene: str | None = None,
    version: str | None = None,
    channels: Sequence[str] = NUSCENES_RADARS,
    invalid_states: Sequence[int] | None = (0,),
    ambig_states: Sequence[int] | None = (3,),
    dynprop_states: Sequence[int] | None = None,
    reference_source: str = "ego_pose",
    reference_channel: str = "LIDAR_TOP",
    derivative_half_window_s: float = 0.25,
    can_bus_dir: str | Path | None = None,
) -> Recording:
    """Load one nuScenes scene's radar sweeps, radar mounts and ego-pose reference.

    Args:
        dataroot: the directory holding ``v1.0-*/``, ``samples/`` and ``sweeps/`` (or
            the ``v1.0-*`` directory itself).
        scene: scene name (``"scene-0061"``) or token; may be omitted if there is one.
        version: ``"v1.0-mini"``, ``"v1.0-trainval"``, ...; default the only one present.
        channels: radar channels to read (default all five).
        invalid_states, ambig_states, dynprop_states: points kept by their
            ``invalid_state`` / ``ambig_state`` / ``dyn_prop`` (``None``: no filter); the
            defaults are the devkit's ``RadarPointCloud`` defaults.
        reference_source: ``"ego_pose"`` (differentiated poses, always present) or ``"can_bus"``
            (the CAN-bus expansion's ``pose`` messages, a separate download).
        reference_channel: whose ``ego_pose`` records make the reference (20 Hz lidar);
            all the scene's sample data if the channel is absent.
        derivative_half_window_s: s, half-width of the local quadratic fit that
            differentiates the poses.
        can_bus_dir: the CAN-bus expansion's directory; default ``<dataroot>/can_bus``, or
            ``can_bus`` beside the data root.

    Returns:
        The :class:`Recording`: one cycle per radar sample data (key frames and sweeps),
        in time order, times in s from the first radar timestamp
        (``metadata["time_origin_us"]``), sensors = channels, labels ``None``; the
        reference with ``vy``.

    Raises:
        DatasetFormatError: a missing table, field, scene or PCD file, a PCD without the
            radar fields (one line naming the file and the field).
    """
    root, vdir = _resolve(dataroot, version)
    if reference_source not in ("ego_pose", "can_bus"):
        raise ValueError(
            f"reference_source must be 'ego_pose' or 'can_bus', got {reference_source!r}"
        )
    half = float(derivative_half_window_s)
    if not (np.isfinite(half) and half > 0):
        raise ValueError(f"derivative_half_window_s must be > 0, got {derivative_half_window_s!r}")
    unknown = [c for c in channels if c not in NUSCENES_RADARS]
    if unknown or not channels:
        raise ValueError(f"channels must be among {', '.join(NUSCENES_RADARS)}, got {unknown}")
    tables = {name: _table(vdir, name) for name in _TABLES}
    where = {name: str(vdir / f"{name}.json") for name in _TABLES}

    scenes = tables["scene"]
    chosen = [s for s in scenes if scene in (s.get("name"), s.get("token"))]
    if scene is None:
        if len(scenes) != 1:
            names = ", ".join(str(s.get("name")) for s in scenes[:5])
            more = ", ..." if len(scenes) > 5 else ""
            raise DatasetFormatError(
                f"{vdir}: {len(scenes)} scenes ({names}{more}); choose one with scene="
            )
        chosen = scenes
    if not chosen:
        raise DatasetFormatError(f"{where['scene']}: no scene named or with token {scene!r}")
    record = chosen[0]
    scene_token = _field(record, "token", where["scene"])
    scene_name = str(record.get("name", scene_token))
    log = next((g for g in tables["log"] if g.get("token") == record.get("log_token")), {})

    sample_tokens = {
        _field(s, "token", where["sample"])
        for s in tables["sample"]
        if s.get("scene_token") == scene_token
    }
    sensors = {_field(s, "token", where["sensor"]): s for s in tables["sensor"]}
    calibrated = {
        _field(c, "token", where["calibrated_sensor"]): c for c in tables["calibrated_sensor"]
    }
    channel_of = {}
    for token, cs in calibrated.items():
        sensor = sensors.get(_field(cs, "sensor_token", where["calibrated_sensor"]))
        if sensor is None:
            raise DatasetFormatError(
                f"{where['calibrated_sensor']}: record {token!r} refers to an unknown sensor"
            )
        channel_of[token] = str(_field(sensor, "channel", where["sensor"]))
    scene_data = [sd for sd in tables["sample_data"] if sd.get("sample_token") in sample_tokens]
    radar_data = []
    for sd in scene_data:
        channel = channel_of.get(_field(sd, "calibrated_sensor_token", where["sample_data"]))
        if channel in channels:
            radar_data.append((int(_field(sd, "timestamp", where["sample_data"])), channel, sd))
    if not radar_data:
        raise DatasetFormatError(
            f"{where['sample_data']}: scene {scene_name} has no sample data of "
            + ", ".join(channels)
        )
    radar_data.sort(key=lambda item: (item[0], NUSCENES_RADARS.index(item[1])))
    files = [root / str(_field(sd, "filename", where["sample_data"])) for _, _, sd in radar_data]
    missing = [f for f in files if not f.is_file()]
    if missing:
        raise DatasetFormatError(
            f"{missing[0]}: file not found ({len(missing)} of {len(files)} radar files of "
            f"{scene_name} missing; download the radar blobs of its part)"
        )

    present = [c for c in NUSCENES_RADARS if any(ch == c for _, ch, _ in radar_data)]
    mount_rows, rotations = [], {}
    for channel in present:
        tokens = {sd["calibrated_sensor_token"] for _, ch, sd in radar_data if ch == channel}
        if len(tokens) != 1:
            raise DatasetFormatError(
                f"{where['sample_data']}: {channel} of {scene_name} has {len(tokens)} calibrations"
            )
        rotation, translation = _pose(calibrated[tokens.pop()], where["calibrated_sensor"])
        rotations[channel] = rotation
        mount_rows.append(_frames.planar_pose(rotation, translation))
    mounts = np.array(mount_rows, dtype=float)
    index_of = {c: i for i, c in enumerate(present)}

    filters = {
        "invalid_state": invalid_states,
        "ambig_state": ambig_states,
        "dyn_prop": dynprop_states,
    }
    t0 = radar_data[0][0]
    cycles = []
    for (stamp, channel, _), path in zip(radar_data, files, strict=True):
        points = read_pcd(path)
        names = points.dtype.names or ()
        needed = ("x", "y", "z", "vx", "vy", *(k for k, v in filters.items() if v is not None))
        for field in needed:
            if field not in names:
                raise DatasetFormatError(f"{path}: PCD has no field {field!r}")
        keep = np.ones(points.shape[0], dtype=bool)
        if points.shape[0] and np.isnan(points["x"][0]):  # the devkit's empty-cloud marker
            keep[:] = False
        for field, states in filters.items():
            if states is not None:
                keep &= np.isin(points[field], np.asarray(states))
        p = points[keep]
        x, y, z = (p[k].astype(float) for k in ("x", "y", "z"))
        vx, vy = p["vx"].astype(float), p["vy"].astype(float)
        horizontal = np.hypot(x, y)
        ok = np.isfinite(x + y + z + vx + vy) & (horizontal > 0)
        x, y, z, vx, vy, horizontal = (a[ok] for a in (x, y, z, vx, vy, horizontal))
        azimuth, _ = _frames.sensor_azimuth_elevation(
            np.stack([x, y, z], axis=1), rotations[channel], mounts[index_of[channel], 2]
        )
        cycles.append(
            RecordedCycle(
                time=(stamp - t0) * 1e-6,
                sensor=_readonly(np.full(x.shape[0], index_of[channel], dtype=np.int64)),
                azimuth=_readonly(azimuth),
                radial_velocity=_readonly((x * vx + y * vy) / horizontal),
                range=_readonly(np.sqrt(horizontal**2 + z**2)),
            )
        )

    if reference_source == "can_bus":
        ref = _can_bus_reference(_can_bus_file(root, can_bus_dir, scene_name), t0)
        ref_text = "can_bus pose messages"
    else:
        ref = _reference(tables, where, scene_data, channel_of, reference_channel, t0, half)
        ref_text = f"ego_pose of {reference_channel}, local quadratic +-{half} s"
    return Recording(
        mounts=_readonly(mounts),
        cycles=tuple(cycles),
        reference=ref,
        sensor_ids=tuple(present),
        name=scene_name,
        source=str(root),
        metadata={
            "format": "nuscenes",
            "version": vdir.name,
            "scene_token": scene_token,
            "log": {k: log.get(k) for k in ("logfile", "vehicle", "location", "date_captured")},
            "time_origin_us": t0,
            "filters": {k: None if v is None else list(v) for k, v in filters.items()},
            "reference": ref_text,
        },
    )


def _reference(
    tables: dict[str, list[dict[str, Any]]],
    where: dict[str, str],
    scene_data: list[dict[str, Any]],
    channel_of: dict[str, str],
    reference_channel: str,
    t0: int,
    half_window_s: float,
) -> ReferenceOdometry:
    chosen = [
        sd
        for sd in scene_data
        if channel_of.get(sd.get("calibrated_sensor_token")) == reference_channel
    ]
    tokens = {sd.get("ego_pose_token") for sd in (chosen or scene_data)}
    poses = {}
    for record in tables["ego_pose"]:
        if record.get("token") in tokens:
            stamp = int(_field(record, "timestamp", where["ego_pose"]))
            poses[stamp] = _pose(record, where["ego_pose"])
    if len(poses) < 3:
        raise DatasetFormatError(
            f"{where['ego_pose']}: {len(poses)} ego poses for the scene; the reference needs 3"
        )
    stamps = np.array(sorted(poses), dtype=np.int64)
    time = (stamps - t0) * 1e-6
    planar = np.array([_frames.planar_pose(*poses[int(s)]) for s in stamps])
    x, y, yaw = planar[:, 0], planar[:, 1], np.unwrap(planar[:, 2])
    rates = local_quadratic_derivative(time, np.stack([x, y, yaw], axis=1), half_window_s)
    c, s = np.cos(yaw), np.sin(yaw)
    vx = c * rates[:, 0] + s * rates[:, 1]
    vy = -s * rates[:, 0] + c * rates[:, 1]
    return ReferenceOdometry.from_arrays(
        time, x, y, yaw, vx, rates[:, 2], vy=vy, source=f"{where['ego_pose']}"
    )


def _can_bus_file(root: Path, can_bus_dir: str | Path | None, scene_name: str) -> Path:
    candidates = [Path(can_bus_dir)] if can_bus_dir is not None else [root / "can_bus"]
    if can_bus_dir is None:
        candidates.append(root.parent / "can_bus")
    for directory in candidates:
        path = directory / f"{scene_name}_pose.json"
        if path.is_file():
            return path
    raise DatasetFormatError(
        f"{candidates[0] / f'{scene_name}_pose.json'}: file not found (the CAN-bus expansion is "
        "a separate download; some scenes have none: use reference='ego_pose')"
    )


def _can_bus_reference(path: Path, t0: int) -> ReferenceOdometry:
    """The CAN-bus ``pose`` messages: ``utime`` (µs), ``pos`` (map frame), ``orientation``
    ``[w, x, y, z]``, ``vel`` and ``rotation_rate`` in the ego frame."""
    try:
        messages = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DatasetFormatError(f"{path}: invalid JSON ({err})") from None
    if not isinstance(messages, list) or len(messages) < 2:
        raise DatasetFormatError(f"{path}: expected a list of pose messages")
    rows = []
    for m in messages:
        try:
            w, qx, qy, qz = (float(v) for v in m["orientation"])
            rotation = _frames.rotation_from_quaternion(qx, qy, qz, w)
            rows.append(
                (int(m["utime"]), float(m["pos"][0]), float(m["pos"][1]),
                 _frames.planar_pose(rotation, (0.0, 0.0))[2], float(m["vel"][0]),
                 float(m["vel"][1]), float(m["rotation_rate"][2]))
            )  # fmt: skip
        except (KeyError, TypeError, ValueError, IndexError):
            raise DatasetFormatError(
                f"{path}: a message needs utime, pos [3], orientation [4], vel [3], "
                "rotation_rate [3]"
            ) from None
    stamps = np.array([r[0] for r in rows], dtype=np.int64)
    x, y, yaw, vx, vy, yaw_rate = np.array([r[1:] for r in rows], dtype=float).T
    return ReferenceOdometry.from_arrays(
        (stamps - t0) * 1e-6, x, y, yaw, vx, yaw_rate, vy=vy, source=str(path)
    )
