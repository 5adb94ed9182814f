"""The wrapper's whole-step helpers against the per-cycle functions they replace."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from radar_ego_env.estimation import stack_cycles
from radar_ego_env.estimation.step_arrays import (
    dead_reckon,
    finite_non_decreasing,
    hold_valid,
    stack_radar_cycles,
)
from radar_ego_env.kinematics import euler_step_iso, hold_last_valid, substep_motion


def _cycles(rng, lengths):
    return [
        SimpleNamespace(
            sensor=rng.integers(0, 4, n).astype(np.int8),
            azimuth=rng.uniform(-1, 1, n),
            radial_velocity=rng.normal(size=n),
        )
        for n in lengths
    ]


@pytest.mark.parametrize("lengths", [(5,), (3, 0, 7, 7, 1), (0, 0), (12, 4)])
def test_stack_radar_cycles_equals_stack_cycles(lengths):
    cycles = _cycles(np.random.default_rng(len(lengths)), lengths)
    for ours, reference in zip(stack_radar_cycles(cycles), stack_cycles(cycles), strict=True):
        assert ours.dtype == reference.dtype
        np.testing.assert_array_equal(ours, reference)


@pytest.mark.parametrize("invalid", [(), (1,), (0, 4), (0, 1, 2, 3, 4)])
def test_hold_valid_equals_hold_last_valid(invalid):
    rng = np.random.default_rng(3)
    states = rng.normal(size=(5, 3))
    a = rng.normal(size=(5, 3, 3))
    covariances = a @ a.transpose(0, 2, 1)
    valid = np.ones(5, bool)
    valid[list(invalid)] = False
    kwargs = dict(
        initial_state=rng.normal(size=3),
        initial_covariance=np.eye(3),
        initial_hold_cycles=2,
        variance_rate=np.array([0.1, 0.2, 0.3]),
        dt=0.2,
    )
    ours = hold_valid(states, valid, covariances, **kwargs)
    reference = hold_last_valid(states, valid, covariances, **kwargs)
    for x, y in zip(ours, reference, strict=True):
        assert x.dtype == y.dtype
        np.testing.assert_array_equal(x, y)
    assert not np.shares_memory(ours.states, states)


def _reference_poses(pose, previous, states, dt, a):
    poses = []
    for b, state in enumerate(states):
        if np.ndim(dt) > 0:
            if dt[b] > 0:
                pose = euler_step_iso(pose, previous, dt[b], a)
        elif dt > 0:
            pose = euler_step_iso(pose, substep_motion(previous, state, a), dt, a)
        previous = state
        poses.append(pose)
    return np.array(poses)


@pytest.mark.parametrize("dt", [0.2, 0.0, np.array([0.1, 0.0, 0.05, 0.3])])
def test_dead_reckon_equals_euler_steps_bit_for_bit(dt):
    rng = np.random.default_rng(5)
    states = rng.normal([0.0, 20.0, 0.0], [0.1, 5.0, 0.3], size=(4, 3))
    states[2] = 0.0  # a standing cycle: substep_motion keeps the previous state
    pose, previous = np.array([10.0, -3.0, 0.4]), np.array([0.05, 18.0, 0.1])
    ours = dead_reckon(pose, previous, states, dt, 2.5)
    reference = _reference_poses(pose, previous, states, dt, 2.5)
    assert ours.tobytes() == reference.tobytes()


@pytest.mark.parametrize(
    "times",
    [
        [],
        [0.5],
        [0.0, 0.0, 0.1],
        [0.0, 0.2, 0.1],
        [0.0, np.nan, 0.2],
        [0.0, np.inf],
        [-np.inf, 0.0],
        [np.nan],
        list(np.cumsum(np.random.default_rng(0).random(20))),
    ],
)
def test_finite_non_decreasing_equals_the_array_check(times):
    array = np.asarray(times, dtype=float)
    expected = bool(np.all(np.isfinite(array)) and not np.any(np.diff(array) < 0))
    assert finite_non_decreasing(array.tolist()) is expected
