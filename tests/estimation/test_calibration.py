"""calibrate_mounts recovers known mounting-yaw errors from radar cycles alone.

Cycles come straight from the radar sensor model with the *true* (erroneous) mounts; the
calibration gets the nominal ones. Accuracy is checked against the reported standard
deviations (z-test), and against an absolute bound. By default only the offsets relative
to each other are estimated (the known errors minus their mean); the common rotation on
request. With exact mounts the calibration must change nothing material.
"""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import (
    CalibrationStatus,
    EgoMotionEstimator,
    as_mount_array,
    calibrate_mounts,
    stack_cycles,
)
from radar_ego_env.estimation.calibration import NO_SLIP_ASSUMPTION
from radar_ego_env.radar import RadarSensorModel, default_mounts

NOMINAL = as_mount_array(default_mounts())  # four corner radars, 5 m x 2 m car
# a few tenths of a degree up to 0.1 rad
ERRORS = np.array([np.deg2rad(0.3), np.deg2rad(-0.5), 0.1, np.deg2rad(-1.7)])


def drive(errors, n_cycles=300, seed=0, turning_every=5, slip_angle=0.0):
    """Straight cycles at 5..25 m/s, every ``turning_every``-th a turn with side slip (the
    2-DOF model is wrong there: the calibration must not use them); 10 % moving targets
    and clutter. ``slip_angle`` (rad): the car moves at this angle to its x axis also when
    driving straight (a thrust angle of the rear axle: the no-slip assumption broken)."""
    true = NOMINAL.copy()
    true[:, 2] += errors
    model = RadarSensorModel({"mounts": true.tolist(), "clutter_per_scan": 4, "occlusion": False})
    rng = np.random.default_rng(seed)
    cycles, turning = [], []
    for k in range(n_cycles):
        turn = turning_every > 0 and k % turning_every == 0
        omega = rng.choice([-0.2, 0.2]) if turn else 0.0
        speed = rng.uniform(5.0, 25.0)
        state = [omega, speed, 0.1 * np.sign(omega) + np.tan(slip_angle) * speed]
        points = model.random_points_in_view(60, rng)
        labels = np.zeros(60, int)
        labels[:6] = 1
        velocity = np.zeros((60, 2))
        velocity[:6] = rng.normal(0.0, 8.0, (6, 2))
        cycles.append(model.sample_cycle(points, velocity, labels, state, rng).cycle)
        turning.append(turn)
    return cycles, np.array(turning)


RELATIVE = ERRORS - ERRORS.mean()  # what the data determine without assumptions


def relative_z(r, errors):
    """z of the determined directions of ``r`` against the known errors."""
    err = r.directions.T @ (r.yaw_offset - errors)
    return err[r.determined] * np.sqrt(r.information[r.determined])


def immaterial(r, cycles, dof):
    """The calibrated mounts move no cycle's estimate by its own noise: RMS over the cycles
    of (estimate with r.mounts - estimate with the nominal mounts) / reported std < 1 for
    yaw rate and vx (the physical meaning of "changes nothing material")."""
    shift = []
    for m in (NOMINAL, r.mounts):
        est = EgoMotionEstimator(m, dof=dof, seed=0)
        shift.append(est.estimate_batch(*stack_cycles(cycles)))
    ok = shift[0].valid & shift[1].valid
    z = (shift[1].state - shift[0].state)[ok, :2] / shift[0].std[ok, :2]
    return np.sqrt(np.mean(z * z, axis=0))


@pytest.fixture(scope="module")
def cycles_and_turns():
    return drive(ERRORS)


@pytest.mark.parametrize("dof", [2, 3])
def test_default_estimates_the_relative_offsets_only(cycles_and_turns, dof):
    cycles, turning = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=dof)
    assert r.status == CalibrationStatus.CONVERGED and r.success and r.applied, r.message
    assert r.validation is not None and r.validation.improved
    assert r.validation.interval[0] > 0
    # the common rotation is not estimated: no component, no information, no assumption
    u = np.full(4, 0.5)
    np.testing.assert_allclose(r.common_direction, u)
    assert abs(u @ r.yaw_offset) < 1e-9
    assert r.common_rotation_std == np.inf and r.assumption == ""
    assert r.determined.sum() == 3
    common = np.flatnonzero(np.abs(np.abs(r.directions.T @ u) - 1) < 1e-9)
    assert common.size == 1 and r.information[common[0]] == 0.0
    assert not r.determined[common[0]]
    assert "common rotation not estimated" in r.message
    # the relative offsets are recovered within the reported std
    z = relative_z(r, ERRORS)
    assert np.all(np.abs(z) < 4.0), z
    assert np.all(np.abs(r.yaw_offset - RELATIVE) < 4 * r.yaw_offset_std + 1e-12)
    assert np.all(np.abs(r.yaw_offset - RELATIVE) < np.deg2rad(0.2))
    assert np.allclose(r.mounts[:, 2], NOMINAL[:, 2] + r.yaw_offset)
    assert np.allclose(r.mounts[:, :2], NOMINAL[:, :2])
    # turns (side slip) are never used; held-out cycles are never fitted
    assert not r.used[turning].any() and not (r.used & r.held_out).any()
    assert 0.4 < r.held_out.mean() < 0.6
    assert r.n_used == r.used.sum() and r.n_cycles == len(cycles)


def test_2dof_common_rotation_on_request_names_its_assumption():
    cycles, _ = drive(ERRORS, n_cycles=600, seed=1)
    r = calibrate_mounts(cycles, NOMINAL, dof=2, common_rotation=True)
    assert r.success, r.message
    assert r.determined.all()  # radars at x = 0 and x = 5 separate the common rotation
    assert r.assumption == NO_SLIP_ASSUMPTION and "side slip" in r.assumption
    z = (r.yaw_offset - ERRORS) / r.yaw_offset_std
    assert np.all(np.abs(z) < 4.0), z
    assert np.all(np.abs(r.yaw_offset - ERRORS) < np.deg2rad(0.15))
    u = r.common_direction
    assert np.isfinite(r.common_rotation_std)
    assert r.common_rotation_std == pytest.approx(np.sqrt(u @ r.covariance @ u))
    # the assumed spread of the slip angle adds to the common rotation's variance only
    slip = np.deg2rad(0.2)
    r2 = calibrate_mounts(cycles, NOMINAL, dof=2, common_rotation=True, slip_angle_std=slip)
    assert r2.common_rotation_std == pytest.approx(np.hypot(r.common_rotation_std, slip))
    np.testing.assert_allclose(r2.covariance - r.covariance, slip**2 * np.outer(u, u), atol=1e-15)


def test_3dof_common_rotation_is_never_determined_by_straight_driving(cycles_and_turns):
    cycles, _ = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=3, common_rotation=True)
    assert r.success, r.message
    # in 3 DOF a common rotation of all radars is side slip when driving straight
    assert r.determined.sum() == 3
    weak = r.directions[:, ~r.determined][:, 0]
    assert np.allclose(np.abs(weak), 0.5, atol=0.02)
    assert "not determined" in r.message and r.assumption == ""
    assert r.common_rotation_std == np.inf
    assert abs(weak @ r.yaw_offset) < 1e-9  # the gauge: no component along it
    z = relative_z(r, ERRORS)
    assert np.all(np.abs(z) < 4.0), z


@pytest.mark.parametrize("dof", [2, 3])
def test_turning_drive_recovers_the_relative_offsets(dof):
    cycles, turning = drive(ERRORS, n_cycles=400, seed=2, turning_every=2)
    r = calibrate_mounts(cycles, NOMINAL, dof=dof)
    assert r.success, r.message
    assert not r.used[turning].any()
    z = relative_z(r, ERRORS)
    assert np.all(np.abs(z) < 4.0), z


@pytest.mark.parametrize(("dof", "seed", "turning_every"), [(2, 3, 5), (3, 3, 5), (2, 6, 2)])
def test_exact_mounts_change_nothing_material(dof, seed, turning_every):
    cycles, _ = drive(np.zeros(4), n_cycles=300, seed=seed, turning_every=turning_every)
    r = calibrate_mounts(cycles, NOMINAL, dof=dof)
    assert r.validation is not None
    if not r.validation.improved:
        assert r.status == CalibrationStatus.REFUSED and not r.applied
        assert np.array_equal(r.mounts, NOMINAL) and "refused" in r.message
    assert np.all(immaterial(r, cycles, dof) < 1.0)
    # and the fitted offsets themselves are noise: within the reported std
    assert np.all(np.abs(relative_z(r, np.zeros(4))) < 4.0)


def test_a_thrust_angle_is_not_taken_for_a_mount_error():
    """Exact mounts, but the car moves 0.25 deg off its x axis (thrust angle): by default
    nothing material changes; the 2-DOF common rotation, on request, takes the direction
    of travel for the x axis, as its named assumption says."""
    slip = np.deg2rad(0.25)
    cycles, _ = drive(np.zeros(4), n_cycles=600, seed=7, slip_angle=slip)
    r = calibrate_mounts(cycles, NOMINAL, dof=2)
    if not r.validation.improved:
        assert r.status == CalibrationStatus.REFUSED and np.array_equal(r.mounts, NOMINAL)
    assert np.all(immaterial(r, cycles, 2) < 1.0)
    assert np.all(np.abs(relative_z(r, np.zeros(4))) < 4.0)
    common = calibrate_mounts(cycles, NOMINAL, dof=2, common_rotation=True)
    assert common.assumption == NO_SLIP_ASSUMPTION
    angle = common.common_direction @ common.yaw_offset / 2.0  # mean offset of 4 radars
    assert abs(abs(angle) - slip) < 4 * common.common_rotation_std / 2.0, (angle, slip)


def test_no_usable_cycles_changes_nothing():
    cycles, _ = drive(ERRORS, n_cycles=40, turning_every=1)  # turns only
    r = calibrate_mounts(cycles, NOMINAL, dof=2)
    assert r.status == CalibrationStatus.TOO_FEW_CYCLES and not r.success and not r.applied
    assert np.array_equal(r.mounts, NOMINAL)
    assert np.all(r.yaw_offset == 0.0)
    assert "straight" in r.message


def test_offsets_stay_bounded(cycles_and_turns):
    cycles, _ = cycles_and_turns
    r = calibrate_mounts(cycles, NOMINAL, dof=2, max_offset=0.05)
    assert r.status in (CalibrationStatus.BOUNDED, CalibrationStatus.REFUSED)
    assert "bound" in r.message


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"dof": 4}, "dof"),
        ({"sigma_velocity": 0.0}, "sigma_velocity"),
        ({"max_offset": -1.0}, "max_offset"),
        ({"sigma_azimuth": float("nan")}, "sigma_azimuth"),
        ({"validation_blocks": 1}, "validation_blocks"),
        ({"confidence": 1.0}, "confidence"),
        ({"slip_angle_std": -0.1}, "slip_angle_std"),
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
    # the common rotation is that of the radars with data
    np.testing.assert_allclose(r.common_direction, [3**-0.5] * 3 + [0.0])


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
    z = relative_z(r, ERRORS)
    assert np.all(np.abs(z) < 4.0), z
    with pytest.raises(ValueError, match="times"):
        calibrate_mounts(cycles, NOMINAL, dof=2, times=times[:-1])
