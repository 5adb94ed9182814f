"""Optional readers (the ``data`` extra), imported lazily with an install hint."""

from __future__ import annotations

from types import ModuleType

_HINT = 'pip install -e ".[data]" in a checkout of radar-ego-env'


class MissingDependencyError(ValueError):
    """An optional reader is not installed (one line with the install command)."""


def import_h5py() -> ModuleType:
    """Return ``h5py`` or raise :class:`MissingDependencyError` with the install hint."""
    try:
        import h5py
    except ModuleNotFoundError as err:
        raise MissingDependencyError(
            f"reading RadarScenes HDF5 files needs h5py; install the data extra: {_HINT}"
        ) from err
    return h5py


def import_pyarrow() -> tuple[ModuleType, ModuleType, ModuleType]:
    """Return ``(pyarrow, pyarrow.csv, pyarrow.parquet)`` or raise with the install hint."""
    try:
        import pyarrow
        import pyarrow.csv as pa_csv
        import pyarrow.parquet as pa_parquet
    except ModuleNotFoundError as err:
        raise MissingDependencyError(
            f"reading CSV/Parquet tables needs pyarrow; install the data extra: {_HINT}"
        ) from err
    return pyarrow, pa_csv, pa_parquet


def import_rosbags() -> tuple[ModuleType, ModuleType]:
    """Return ``(rosbags.highlevel, rosbags.typesys)`` or raise with the install hint."""
    try:
        import rosbags.highlevel as highlevel
        import rosbags.typesys as typesys
    except ModuleNotFoundError as err:
        raise MissingDependencyError(
            f"reading ROS 1/2 bags needs rosbags; install the data extra: {_HINT}"
        ) from err
    return highlevel, typesys
