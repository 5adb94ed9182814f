"""Fixtures of the recorded-data tests (simulator and writers: datasets.sample)."""

from __future__ import annotations

import pytest

from radar_ego_env.datasets.sample import SimDrive, simulate_drive


@pytest.fixture(scope="session")
def small_drive() -> SimDrive:
    """A 4 s drive, four unsynchronised radars, reference clock aligned."""
    return simulate_drive(duration=4.0, seed=1, clock_offset=0.0)
