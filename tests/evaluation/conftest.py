"""Fixtures shared by the evaluation tests."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

#: the folders of the evaluation tests (pytest puts a test module's own folder on sys.path)
_TEST_DIRS = os.pathsep.join(
    str(d) for d in sorted(Path(__file__).resolve().parent.iterdir()) if d.is_dir()
)


@pytest.fixture(scope="module")
def ray_local():
    """A local Ray instance with 2 CPUs for one test module; no Ray process outlives it."""
    ray = pytest.importorskip("ray", reason="Ray is not installed (the ray extra)")
    os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
    ray.init(
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        object_store_memory=75 * 2**20,  # Ray's minimum
        logging_level="warning",
        # the workers import the test modules' task functions (the package's are importable)
        runtime_env={"env_vars": {"PYTHONPATH": _TEST_DIRS}},
    )
    try:
        yield ray
    finally:
        ray.shutdown()
