"""Suite-wide settings: the tests write nothing into the checkout."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

# Hypothesis caches (``constants/``, ...) go to the system's temporary directory instead of
# ``.hypothesis/`` in the working directory (set before any test module is collected), and
# there is no example database: the property tests are derandomised.
set_hypothesis_home_dir(Path(tempfile.gettempdir()) / "radar-ego-env-hypothesis")
settings.register_profile("radar-ego", database=None)
settings.load_profile("radar-ego")

# numba's compiled kernels: set before numba is imported (the estimator imports it
# lazily), so they are cached once per machine in the temporary directory, not in the
# package's __pycache__ (read-only installs, parallel pytest-xdist workers). A
# developer's own NUMBA_CACHE_DIR wins.
_uid = getattr(os, "getuid", lambda: 0)()
os.environ.setdefault(
    "NUMBA_CACHE_DIR", str(Path(tempfile.gettempdir()) / f"radar-ego-env-numba-{_uid}")
)


# highway-env's intersection scenario sets class attributes of its traffic's vehicle class
# when it makes its vehicles (``IDMVehicle.DISTANCE_WANTED = 7``, ``COMFORT_ACC_MAX``,
# ``COMFORT_ACC_MIN``: intersection_env.py), so every later env in the same process drives
# other traffic under the same seed. Each test starts from the classes as imported.
_TRAFFIC_CLASS_ATTRIBUTES = ("DISTANCE_WANTED", "COMFORT_ACC_MAX", "COMFORT_ACC_MIN")


def _traffic_classes() -> list[type]:
    from highway_env.vehicle.behavior import IDMVehicle

    found, pending = [], [IDMVehicle]
    while pending:
        cls = pending.pop()
        found.append(cls)
        pending.extend(cls.__subclasses__())
    return found


@pytest.fixture(autouse=True)
def _restore_highway_env_traffic_classes():
    saved = {
        (cls, name): vars(cls).get(name, _ABSENT)
        for cls in _traffic_classes()
        for name in _TRAFFIC_CLASS_ATTRIBUTES
    }
    yield
    for (cls, name), value in saved.items():
        if value is _ABSENT:
            if name in vars(cls):
                delattr(cls, name)
        else:
            setattr(cls, name, value)


_ABSENT = object()
