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


@pytest.fixture(autouse=True)
def _traffic_as_in_a_fresh_process():
    """highway-env's intersection scenario sets class attributes of its traffic's vehicle
    class (``IDMVehicle.DISTANCE_WANTED`` ...) and never undoes them, so every later env in
    the process drives other traffic under the same seed: each test starts from the values
    of a fresh process and leaves the classes as it found them."""
    from radar_ego_env.envs.vehicle_classes import VehicleClassGuard  # after NUMBA_CACHE_DIR

    with VehicleClassGuard():
        yield
