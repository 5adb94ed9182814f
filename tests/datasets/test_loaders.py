"""Loaders read back files written here in the real layouts; bad files give one-line errors."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from radar_ego_env.datasets import (
    LABEL_CLUTTER,
    LABEL_MOVING,
    LABEL_STATIONARY,
    DatasetFormatError,
    MissingDependencyError,
    load_radarscenes,
    load_table,
)
from radar_ego_env.datasets.sample import (
    EPOCH_US,
    RADARSCENES_MOUNTS,
    write_radarscenes,
    write_tables,
)


@pytest.fixture
def sequence(tmp_path, small_drive):
    return write_radarscenes(tmp_path, small_drive)


def _check_against_drive(rec, drive, labels_expected=True):
    assert len(rec.cycles) == len(drive.cycles)
    times = rec.times
    assert np.all(np.diff(times) > 0)
    t0 = drive.cycles[0]["time"]
    for got, want in zip(rec.cycles[::37], drive.cycles[::37], strict=True):
        assert got.time == pytest.approx(
            want["time"] - t0 if rec.metadata["format"] == "radarscenes" else want["time"], abs=1e-9
        )
        assert rec.sensor_ids[int(got.sensor[0])] in (want["sensor_id"], str(want["sensor_id"]))
        assert np.allclose(got.azimuth, want["azimuth"], atol=1e-6)
        assert np.allclose(got.radial_velocity, want["vr"], atol=1e-5)
        assert np.allclose(got.range, want["range"], atol=1e-4)
        if labels_expected:
            # int8 classes; RadarScenes annotates moving objects only (clutter is "static")
            expected = want["label"]
            if rec.metadata["format"] == "radarscenes":
                expected = np.where(expected == LABEL_MOVING, LABEL_MOVING, LABEL_STATIONARY)
            assert got.label.dtype == np.int8 and np.array_equal(got.label, expected)


def test_radarscenes_round_trip(sequence, small_drive):
    rec = load_radarscenes(sequence)
    assert rec.name == "sequence_1"
    assert rec.sensor_ids == (1, 2, 3, 4)
    assert np.allclose(rec.mounts, [RADARSCENES_MOUNTS[i] for i in (1, 2, 3, 4)])
    assert rec.has_labels
    _check_against_drive(rec, small_drive)
    # times: seconds from the first radar timestamp, the odometry on the same origin
    assert rec.cycles[0].time == 0.0
    assert rec.metadata["time_origin_us"] == EPOCH_US + small_drive.cycles[0]["stamp"]
    t0 = small_drive.cycles[0]["time"]
    ref = rec.reference
    assert np.allclose(ref.time, small_drive.odo_time - t0, atol=1e-9)
    # yaw unwrapped (the file holds it in (-pi, pi]) and interpolation at any time
    assert np.all(np.abs(np.diff(ref.yaw)) < 0.1)
    mid = 0.5 * (ref.time[10] + ref.time[11])
    sample = ref.at(mid)
    assert sample.vx == pytest.approx(0.5 * (ref.vx[10] + ref.vx[11]))
    assert np.isnan(ref.at(ref.time[-1] + 1.0).vx)
    assert np.isnan(sample.vy) and not ref.has_vy
    # the same file is found from its scenes.json path
    assert len(load_radarscenes(sequence / "scenes.json").cycles) == len(rec.cycles)


def test_radarscenes_accepts_other_integer_and_float_widths(tmp_path, small_drive):
    seq = write_radarscenes(tmp_path, small_drive)
    with h5py.File(seq / "radar_data.h5", "r+") as f:
        radar, odo = f["radar_data"][()], f["odometry"][()]
        wide = [
            (
                n,
                "<u8"
                if n == "timestamp"
                else ("<f8" if radar.dtype[n].kind == "f" else radar.dtype[n].str),
            )
            for n in radar.dtype.names
        ]
        del f["radar_data"]
        f.create_dataset("radar_data", data=radar.astype(wide))
        del f["odometry"]
        f.create_dataset(
            "odometry",
            data=odo.astype([(n, "<f8" if n != "timestamp" else "<u8") for n in odo.dtype.names]),
        )
    rec = load_radarscenes(seq)
    _check_against_drive(rec, small_drive)


def test_tables_round_trip_csv_and_parquet(tmp_path, small_drive):
    for fmt in ("csv", "parquet"):
        paths = write_tables(tmp_path / fmt, small_drive, fmt)
        rec = load_table(paths["detections"], paths["mounts"], paths["reference"])
        assert rec.sensor_ids == ("1", "2", "3", "4")
        assert rec.metadata["format"] == "table"
        _check_against_drive(rec, small_drive)
        assert np.allclose(rec.reference.vx, small_drive.odo[:, 3])


def test_table_mounts_json_and_string_sensors(tmp_path, small_drive):
    paths = write_tables(tmp_path, small_drive, "csv")
    mounts = tmp_path / "mounts.json"
    mounts.write_text(
        json.dumps(
            {
                str(k): dict(zip("x y yaw".split(), v, strict=True))
                for k, v in RADARSCENES_MOUNTS.items()
            }
        )
    )
    rec = load_table(paths["detections"], mounts)
    assert rec.reference is None
    assert np.allclose(rec.mounts[:, 2], [RADARSCENES_MOUNTS[i][2] for i in (1, 2, 3, 4)])


def _rewrite(path, transform):
    with h5py.File(path, "r+") as f:
        name, data = transform(f)
        del f[name]
        f.create_dataset(name, data=data)


@pytest.mark.parametrize(
    ("breakage", "words"),
    [
        ("drop_vr", ["radar_data", "'vr'"]),
        ("float_timestamp", ["radar_data.timestamp", "integer"]),
        ("drop_yaw_rate", ["odometry", "'yaw_rate'"]),
        ("no_sensors_json", ["sensors.json", "not found"]),
        ("bad_indices", ["scenes.json", "radar_indices"]),
        ("wrong_sensor", ["scenes.json", "sensor_id"]),
        ("bad_mount", ["sensors.json", "'yaw'"]),
        ("not_hdf5", ["radar_data.h5", "HDF5"]),
    ],
)
def test_radarscenes_bad_files_name_file_and_field(sequence, breakage, words):
    h5 = sequence / "radar_data.h5"
    scenes_path = sequence / "scenes.json"
    sensors_path = sequence.parent / "sensors.json"

    def drop(table, field):
        def transform(f):
            data = f[table][()]
            keep = [n for n in data.dtype.names if n != field]
            return table, np.array(data[keep].tolist(), dtype=[(n, data.dtype[n]) for n in keep])

        return transform

    if breakage == "drop_vr":
        _rewrite(h5, drop("radar_data", "vr"))
    elif breakage == "drop_yaw_rate":
        _rewrite(h5, drop("odometry", "yaw_rate"))
    elif breakage == "float_timestamp":

        def transform(f):
            data = f["radar_data"][()]
            dt = [(n, "<f8" if n == "timestamp" else data.dtype[n]) for n in data.dtype.names]
            return "radar_data", data.astype(dt)

        _rewrite(h5, transform)
    elif breakage == "no_sensors_json":
        sensors_path.unlink()
    elif breakage in ("bad_indices", "wrong_sensor"):
        meta = json.loads(scenes_path.read_text())
        key = next(iter(meta["scenes"]))
        if breakage == "bad_indices":
            meta["scenes"][key]["radar_indices"] = [0, 10**9]
        else:
            meta["scenes"][key]["sensor_id"] = 1 + meta["scenes"][key]["sensor_id"] % 4
        scenes_path.write_text(json.dumps(meta))
    elif breakage == "bad_mount":
        sensors = json.loads(sensors_path.read_text())
        sensors["radar_2"]["yaw"] = "north"
        sensors_path.write_text(json.dumps(sensors))
    elif breakage == "not_hdf5":
        h5.write_bytes(b"this is not an HDF5 file")
    with pytest.raises(DatasetFormatError) as info:
        load_radarscenes(sequence)
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    ("which", "content", "words"),
    [
        (
            "detections",
            "time,sensor,azimuth,range\n0,1,0.1,5\n",
            ["detections", "'radial_velocity'"],
        ),
        (
            "detections",
            "time,sensor,azimuth,range,radial_velocity\n0,9,0.1,5,1\n",
            ["'sensor'", "9"],
        ),
        ("detections", "time,sensor,azimuth,range,radial_velocity\nx,1,0.1,5,1\n", ["'time'"]),
        (
            "detections",
            "time,sensor,azimuth,range,radial_velocity,label\n0,1,0.1,5,1,7\n",
            ["'label'"],
        ),
        ("mounts", "sensor,x,y\n1,0,0\n", ["mounts", "'yaw'"]),
        ("reference", "time,x,y,yaw,vx\n0,0,0,0,1\n1,0,0,0,1\n", ["reference", "'yaw_rate'"]),
    ],
)
def test_table_bad_files_name_file_and_field(tmp_path, which, content, words):
    files = {
        "detections": "time,sensor,azimuth,range,radial_velocity\n0,1,0.1,5,1\n",
        "mounts": "sensor,x,y,yaw\n1,3.6,0.8,1.4\n",
        "reference": "time,x,y,yaw,vx,yaw_rate\n0,0,0,0,1,0\n1,1,0,0,1,0\n",
    }
    files[which] = content
    paths = {}
    for name, text in files.items():
        paths[name] = tmp_path / f"{name}.csv"
        paths[name].write_text(text)
    with pytest.raises(DatasetFormatError) as info:
        load_table(paths["detections"], paths["mounts"], paths["reference"])
    message = str(info.value)
    assert "\n" not in message
    for word in words:
        assert word in message


def test_missing_file_and_suffix(tmp_path):
    with pytest.raises(DatasetFormatError, match="not found"):
        load_table(tmp_path / "nope.csv", tmp_path / "m.csv")
    (tmp_path / "m.csv").write_text("sensor,x,y,yaw\n1,0,0,0\n")
    (tmp_path / "d.txt").write_text("x")
    with pytest.raises(DatasetFormatError, match="unknown table format"):
        load_table(tmp_path / "d.txt", tmp_path / "m.csv")
    with pytest.raises(DatasetFormatError, match="not a RadarScenes sequence"):
        load_radarscenes(tmp_path / "missing")


def test_missing_optional_dependency_gives_install_hint(monkeypatch, tmp_path, small_drive):
    import builtins

    seq = write_radarscenes(tmp_path, small_drive)
    real_import = builtins.__import__

    def fake_import(name, *args, **kwargs):
        if name == "h5py" or name.startswith("pyarrow"):
            raise ModuleNotFoundError(f"No module named {name!r}")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake_import)
    with pytest.raises(MissingDependencyError, match=r'pip install -e "\.\[data\]"'):
        load_radarscenes(seq)
    (tmp_path / "m.csv").write_text("sensor,x,y,yaw\n1,0,0,0\n")
    with pytest.raises(MissingDependencyError, match="pyarrow"):
        load_table(tmp_path / "m.csv", tmp_path / "m.csv")


def test_table_text_sensor_ids(tmp_path):
    (tmp_path / "d.csv").write_text(
        "time,sensor,azimuth,range,radial_velocity,label\n"
        "0.0,RADAR_FRONT,0.1,5,-1,stationary\n0.0,RADAR_FRONT,0.2,6,-1,moving\n"
        "0.0,RADAR_BACK_LEFT,0.3,7,-2,clutter\n0.05,RADAR_FRONT,0.1,5,-1,0\n"
    )
    (tmp_path / "m.json").write_text(
        json.dumps(
            [
                {"sensor": "RADAR_FRONT", "x": 3.4, "y": 0.0, "yaw": 0.0},
                {"sensor": "RADAR_BACK_LEFT", "x": -1.0, "y": 0.8, "yaw": 2.0},
            ]
        )
    )
    rec = load_table(tmp_path / "d.csv", tmp_path / "m.json")
    assert rec.sensor_ids == ("RADAR_FRONT", "RADAR_BACK_LEFT")
    assert [(c.time, int(c.sensor[0]), len(c)) for c in rec.cycles] == [
        (0.0, 0, 2),
        (0.0, 1, 1),
        (0.05, 0, 1),
    ]
    assert rec.cycles[0].label.tolist() == [LABEL_STATIONARY, LABEL_MOVING]
    assert rec.cycles[1].label.tolist() == [LABEL_CLUTTER]


def test_table_true_false_labels_are_refused(tmp_path):
    """true/false could mean either class: a one-line error naming the encoding."""
    (tmp_path / "d.csv").write_text(
        "time,sensor,azimuth,range,radial_velocity,label\n0,1,0.1,5,-1,true\n"
    )
    (tmp_path / "m.csv").write_text("sensor,x,y,yaw\n1,3.4,0,0\n")
    with pytest.raises(DatasetFormatError, match="0 = stationary, 1 = moving, 2 = clutter"):
        load_table(tmp_path / "d.csv", tmp_path / "m.csv")
