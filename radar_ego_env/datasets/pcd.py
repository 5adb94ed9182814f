"""A small reader of PCD point-cloud files (PCL's format, v0.7), as nuScenes stores its radars.

Header lines ``VERSION, FIELDS, SIZE, TYPE, COUNT, WIDTH, HEIGHT, VIEWPOINT, POINTS, DATA``
(``#`` comments allowed), then the points. ``DATA ascii`` and ``DATA binary`` (packed
little-endian records, fields in the header's order) are read; ``binary_compressed`` is
not (nuScenes does not use it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from radar_ego_env.datasets.recording import DatasetFormatError

__all__ = ["read_pcd"]

_TYPES = {"F": "f", "I": "i", "U": "u"}
_HEADER_KEYS = ("FIELDS", "SIZE", "TYPE", "WIDTH", "HEIGHT", "POINTS", "DATA")


def read_pcd(path: str | Path) -> np.ndarray:
    """The points of a PCD file as a structured array (one named field per PCD field).

    Fields with ``COUNT`` > 1 become sub-arrays.

    Raises:
        DatasetFormatError: missing file, a malformed header, an unsupported ``DATA``
            kind, fewer bytes than the header announces (one line naming the file).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DatasetFormatError(f"{path}: file not found") from None
    except OSError as err:
        raise DatasetFormatError(f"{path}: cannot read ({err.strerror})") from None
    header: dict[str, list[str]] = {}
    position = 0
    while "DATA" not in header:
        end = raw.find(b"\n", position)
        if end < 0:
            raise DatasetFormatError(f"{path}: PCD header has no DATA line")
        try:
            line = raw[position:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise DatasetFormatError(f"{path}: not a PCD file (binary header)") from None
        position = end + 1
        if line and not line.startswith("#"):
            key, *values = line.split()
            header[key.upper()] = values
    missing = [k for k in _HEADER_KEYS if k not in header]
    if missing:
        raise DatasetFormatError(f"{path}: PCD header has no {missing[0]} line")
    names = header["FIELDS"]
    sizes, kinds = header["SIZE"], header["TYPE"]
    counts = header.get("COUNT", ["1"] * len(names))
    if not len(names) == len(sizes) == len(kinds) == len(counts):
        raise DatasetFormatError(f"{path}: PCD header FIELDS/SIZE/TYPE/COUNT lengths differ")
    try:
        formats = []
        for size, kind, count in zip(sizes, kinds, counts, strict=True):
            base = np.dtype(f"<{_TYPES[kind.upper()]}{int(size)}")
            formats.append(base if int(count) == 1 else (base, (int(count),)))
        n_points = int(header["POINTS"][0])
        dtype = np.dtype({"names": names, "formats": formats})
    except (KeyError, ValueError, TypeError, IndexError):
        raise DatasetFormatError(f"{path}: PCD header has an unsupported SIZE/TYPE/COUNT") from None
    kind = header["DATA"][0].lower() if header["DATA"] else ""
    if kind == "binary":
        need = n_points * dtype.itemsize
        if len(raw) - position < need:
            raise DatasetFormatError(
                f"{path}: PCD data has {len(raw) - position} bytes, {n_points} points of "
                f"{dtype.itemsize} bytes need {need}"
            )
        return np.frombuffer(raw, dtype=dtype, count=n_points, offset=position).copy()
    if kind == "ascii":
        text = raw[position:].decode("ascii", errors="replace").split()
        width = sum(int(c) for c in counts)
        if len(text) < n_points * width:
            raise DatasetFormatError(f"{path}: PCD ascii data has fewer than {n_points} points")
        values = np.array(text[: n_points * width], dtype=float).reshape(n_points, width)
        out = np.zeros(n_points, dtype=dtype)
        column = 0
        for name, count in zip(names, counts, strict=True):
            c = int(count)
            out[name] = values[:, column] if c == 1 else values[:, column : column + c]
            column += c
        return out
    raise DatasetFormatError(f"{path}: PCD 'DATA {kind}' is not supported (binary or ascii)")
