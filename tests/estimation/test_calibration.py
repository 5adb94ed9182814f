"""calibrate_mounts recovers known mounting-yaw errors from radar cycles alone.

Cycles come straight from the radar sensor model with the *true* (erroneous) mounts; the
calibration gets the nominal ones. Accuracy is checked against the reported standard
deviations (z-test), and against an absolute bound.
"""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import CalibrationStatus, as_mount_array, calibrate_mounts
from radar_ego_env.radar import RadarSensorModel, default_mounts

NOMINAL = as_mount_array(default_mounts())  # four corner radars, 5 m x 2 m car
# a few tenths of a degree up to 0.1 rad
ERRORS = np.array([np.deg2rad(0.3), np.deg2rad(-0.5), 0.1, np.deg2rad(-1.7)])


def drive(errors, n_cycles=300, seed=0, turning_every=5):
    """Straight cycles at 5..25 m/s, every ``turning_every``-th a turn with side slip (the
    2-DOF model is wrong there: the calibration must not use them); 10 % moving targets
    and clutter."""
    true = NOMINAL.copy()
    true[:, 2] += errors
    model = RadarSensorModel({"mounts": true.tolist(), "clutter_per_scan": 4, "occlusion": False})
    rng = np.random.default_rng(seed)
    cycles, turning = [], []
    for k in range(n_cycles):
        turn = turning_every > 0 and k % turning_every == 0
        omega = rng.choice([-0.2, 0.2]) if turn else 0.0
        state = [omega, rng.uniform(5.0, 25.0), 0.1 * np.sign(omega)]
        points = model.random_points_in_view(60, rng)
        labels = np.zeros(60, int)
        labels[:6] = 1
        velocity = np.zeros((60, 2))
        velocity[:6] = rng.normal(0.0, 8.0, (6, 2))
        cycles.append(model.sample_cycle(points, velocity, labels, state, rng).cycle)
        turning.append(turn)
    return cycles, np.array(turning)


@pytest.fixture(scope="module")
def cycles_and_turns():
    return drive(ERRORS)


def test_2dof_recovers_offsets_within_reported_std(cycles_and_turns):
    cycles, turning = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=2)
    assert r.status == CalibrationStatus.CONVERGED and r.success, r.message
    assert r.determined.all()  # radars at x = 0 and x = 5 separate the common rotation
    z = (r.yaw_offset - ERRORS) / r.yaw_offset_std
    assert np.all(np.abs(z) < 4.0), z
    # stated accuracy: better than 0.15 deg per radar from 300 cycles (~0.03-0.06 deg std)
    assert np.all(np.abs(r.yaw_offset - ERRORS) < np.deg2rad(0.15))
    assert np.all(r.yaw_offset_std < np.deg2rad(0.1))
    assert np.allclose(r.mounts[:, 2], NOMINAL[:, 2] + r.yaw_offset)
    assert np.allclose(r.mounts[:, :2], NOMINAL[:, :2])
    # turns (side slip) are never used; most straight cycles are
    assert not r.used[turning].any()
    assert r.used[~turning].mean() > 0.6
    assert r.n_used == r.used.sum() and r.n_cycles == len(cycles)


def test_3dof_leaves_the_common_rotation_alone(cycles_and_turns):
    cycles, _ = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=3)
    assert r.status == CalibrationStatus.CONVERGED, r.message
    # in 3 DOF a common rotation of all radars is side slip when driving straight
    assert r.determined.sum() == 3
    weak = r.directions[:, ~r.determined][:, 0]
    assert np.allclose(np.abs(weak), 0.5, atol=0.02)
    assert "left alone" in r.message
    assert abs(weak @ r.yaw_offset) < 1e-9  # the gauge: no component along it (~ zero sum)
    # the determined directions are recovered: z-test in the eigenbasis
    err = r.directions.T @ (r.yaw_offset - ERRORS)
    z = err[r.determined] * np.sqrt(r.information[r.determined])
    assert np.all(np.abs(z) < 4.0), z


def test_no_usable_cycles_changes_nothing():
    cycles, _ = drive(ERRORS, n_cycles=40, turning_every=1)  # turns only
    r = calibrate_mounts(cycles, NOMINAL, dof=2)
    assert r.status == CalibrationStatus.TOO_FEW_CYCLES and not r.success
    assert np.array_equal(r.mounts, NOMINAL)
    assert np.all(r.yaw_offset == 0.0)
    assert "straight" in r.message


def test_offsets_stay_bounded(cycles_and_turns):
    cycles, _ = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=2, max_offset=0.05)
    assert np.all(np.abs(r.yaw_offset) <= 0.05 + 1e-12)
    assert r.status == CalibrationStatus.BOUNDED
    assert "bound" in r.message


def test_perfect_mounts_stay_put():
    cycles, _ = drive(np.zeros(4), n_cycles=150, seed=3)
    r = calibrate_mounts(cycles, NOMINAL, dof=2)
    assert r.success
    assert np.all(np.abs(r.yaw_offset / r.yaw_offset_std) < 4.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dof": 4}, "dof"),
        ({"sigma_velocity": 0.0}, "sigma_velocity"),
        ({"max_offset": -1.0}, "max_offset"),
        ({"sigma_azimuth": float("nan")}, "sigma_azimuth"),
    ],
)
def test_bad_settings(cycles_and_turns, kwargs, match):
    cycles, _ = cycles_and_turns
    with pytest.raises(ValueError, match=match):
        calibrate_mounts(cycles[:5], NOMINAL, **kwargs)


def test_a_silent_radar_is_left_alone():
    cycles, _ = drive(ERRORS, n_cycles=150, seed=4)
    without = [
        (c.sensor[c.sensor != 3], c.azimuth[c.sensor != 3], c.radial_velocity[c.sensor != 3])
        for c in cycles
    ]
    r = calibrate_mounts(without, NOMINAL, dof=2)
    assert r.yaw_offset[3] == pytest.approx(0.0, abs=1e-12)
    silent = np.abs(r.directions[3]) > 0.99
    assert silent.sum() == 1 and not r.determined[silent][0]
    assert "left alone" in r.message


def test_detection_times_absorb_acceleration_within_a_group():
    """Radars firing 0, 18, 36, 54 ms into a group while the car accelerates hard: with
    each detection's time the cycle motion is linear in time and the offsets stay
    unbiased (the group's motion is not constant)."""
    rng = np.random.default_rng(5)
    true = NOMINAL.copy()
    true[:, 2] += ERRORS
    models = [
        RadarSensorModel({"mounts": [row.tolist()], "clutter_per_scan": 1, "occlusion": False})
        for row in true
    ]
    cycles, times = [], []
    for k in range(250):
        parts, stamps = [], []
        for j, model in enumerate(models):
            t = 0.075 * k + 0.018 * j
            state = [0.0, 12.0 + 5.0 * np.sin(2 * np.pi * t / 3.0), 0.0]  # up to 10 m/s^2
            c = model.sample_cycle(
                model.random_points_in_view(15, rng), np.zeros((15, 2)), np.zeros(15, int),
                state, rng,
            ).cycle  # fmt: skip
            parts.append((np.full(len(c), j), c.azimuth, c.radial_velocity))
            stamps.append(np.full(len(c), t))
        cycles.append(tuple(np.concatenate(p) for p in zip(*parts, strict=True)))
        times.append(np.concatenate(stamps))
    r = calibrate_mounts(cycles, NOMINAL, dof=2, times=times)
    assert r.success, r.message
    z = (r.yaw_offset - ERRORS) / r.yaw_offset_std
    assert np.all(np.abs(z) < 4.0), z
    with pytest.raises(ValueError, match="times"):
        calibrate_mounts(cycles, NOMINAL, dof=2, times=times[:-1])
