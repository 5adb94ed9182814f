"""The guard that runs envs under highway-env's pristine class-level traffic parameters."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import highway_env  # noqa: F401  (registers the base ids)
import pytest
from highway_env.vehicle.behavior import AggressiveVehicle, IDMVehicle

from radar_ego_env.envs.vehicle_classes import (
    PARAMETERS,
    VehicleClassGuard,
    guard_for_config,
    pristine_values,
)

INTERSECTION = {"DISTANCE_WANTED": 7, "COMFORT_ACC_MAX": 6, "COMFORT_ACC_MIN": -3}


def idm_values(cls: type = IDMVehicle) -> dict:
    return {name: getattr(cls, name) for name in PARAMETERS}


@pytest.fixture
def restore_classes(monkeypatch):
    """Undo, at teardown, whatever a test's plain highway-env envs set on the classes."""
    for cls in pristine_values():
        for name in PARAMETERS:
            if name in vars(cls):
                monkeypatch.setattr(cls, name, vars(cls)[name])


def test_pristine_values_are_a_fresh_process_values(restore_classes) -> None:
    gym.make("intersection-v2", config={"initial_vehicle_count": 3}).close()
    assert idm_values() == INTERSECTION  # highway-env leaves its intersection tuning
    code = (
        "from highway_env.vehicle.behavior import IDMVehicle as C; "
        f"print([getattr(C, n) for n in {PARAMETERS!r}])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert str(list(pristine_values()[IDMVehicle].values())) == out.stdout.strip()
    assert set(pristine_values()[AggressiveVehicle]) <= set(PARAMETERS)


def test_guard_sets_pristine_values_inside_and_restores_outside(restore_classes) -> None:
    gym.make("intersection-v2", config={"initial_vehicle_count": 3}).close()
    with VehicleClassGuard():
        assert idm_values() == pristine_values()[IDMVehicle]
        env = gym.make("intersection-v2", config={"initial_vehicle_count": 3})
        env.reset(seed=0)
        assert idm_values() == INTERSECTION  # the intersection still gets its own tuning
        AggressiveVehicle.COMFORT_ACC_MAX = 1.0  # shadowing a parent's value ...
        env.close()
        with guard_for_config({"vehicles_count": 3}):  # nested
            assert idm_values() == pristine_values()[IDMVehicle]
            assert "COMFORT_ACC_MAX" not in vars(AggressiveVehicle)  # ... is dropped
        assert idm_values() == INTERSECTION
    assert idm_values() == INTERSECTION  # the caller's values are back
    assert "COMFORT_ACC_MAX" not in vars(AggressiveVehicle)
