"""The piecewise-constant process model against independent references.

A motion constant within each interval of ``T`` s and jumping at ``phase + k T`` (what
highway-env's kinematic car does between its sub-steps): the filter's estimate inside a
segment is the information-weighted mean of the propagated prior and every Doppler row
of the segment's cycles (written out here from the rows, in information form), the jump
variance ``q**2 T`` is added once per change crossed and never within a segment, and on
a truth drawn from that process the Monte-Carlo NEES is the DOF.
"""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation import stationary_radial_velocity
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.estimation.process_models import motion_jumps, propagation
from radar_ego_env.estimation.result import EstimateStatus
from radar_ego_env.estimation.tracker import EgoMotionTracker
from radar_ego_env.estimation.tracker_settings import TrackerSettings

MOUNTS = np.array([[3.6, 0.8, 0.75], [3.6, -0.8, -0.75], [-0.9, 0.85, 2.4], [-0.9, -0.85, -2.4]])
FOV = 0.7  # rad, half-angle
PERIOD = 0.2  # s, highway-fast's sub-step
PHASE = 0.03  # s


def _schedule(rng, duration, rates=(13.0, 15.3, 17.7, 20.0)):
    events = []
    for j, rate in enumerate(rates):
        phase = rng.uniform(0, 1 / rate)
        events += [(t, j) for t in np.arange(phase, duration, 1 / rate)]
    return sorted(events)


def _cycle(rng, state, j, n=25, sigma_v=0.1):
    az = rng.uniform(-FOV, FOV, n)
    vr = stationary_radial_velocity(state, MOUNTS[j, 2] + az, MOUNTS[j, 0], MOUNTS[j, 1])
    return np.full(n, j), az, vr + sigma_v * rng.standard_normal(n)


def test_jumps_count_the_changes_between_and_a_change_instant_has_both_sides() -> None:
    """One jump per change between two times; a time at a change (to rounding) has the
    steering-driven yaw rate and vy of the segment that ends there and the speed of the
    one that starts (highway-env's explicit Euler: the speed is updated at a sub-step's
    end, the steering at the next sub-step's start). Counted here by hand."""
    previous = np.array([0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2 - 1e-12, 0.2, 0.0, 0.05, 0.25])
    times = np.array([0.15, 0.3, 0.2, 0.7, 0.2 + 1e-12, 0.3, 0.4, 0.7, 0.1, 0.25, 0.3])
    steering = [0, 1, 0, 3, 0, 1, 1, 3, 1, 1, 0]
    speed = [0, 1, 1, 3, 0, 0, 1, 2, 0, 1, 0]
    expected = np.column_stack([steering, speed, steering])
    np.testing.assert_array_equal(motion_jumps(previous, times, 0.2, 0.0), expected)
    np.testing.assert_array_equal(
        motion_jumps([0.02, 0.06], [0.04, 0.26], 0.2, 0.05), [[0, 0, 0], [1, 1, 1]]
    )
    times = np.array([0.05, 0.1, 0.2, 0.2, 0.61, 1.05])
    rate = np.array([1.0, 4.0, 9.0])
    dt, jumps = propagation(times, 0.0, (0.2, 0.0), rate)
    np.testing.assert_array_equal(dt, 0.0)  # nothing continuous: all of it at the changes
    counts = np.column_stack([[1, 0, 0, 0, 3, 2], [0, 0, 1, 0, 2, 2], [1, 0, 0, 0, 3, 2]])
    np.testing.assert_allclose(jumps, counts * rate * 0.2, rtol=1e-15)
    dt, jumps = propagation(times, None, (0.2, 0.0), rate)
    assert not jumps[0].any()  # the first after reset is not propagated
    # continuous models: the time elapsed, no jumps
    dt, jumps = propagation(times, 0.0, None, rate[:2])
    np.testing.assert_array_equal(dt, np.diff(times, prepend=0.0))
    assert jumps.shape == (6, 2) and not jumps.any()


@pytest.mark.parametrize("dof", [2, 3])
def test_the_estimate_is_the_weighted_mean_of_the_segments_cycles_and_the_prior(dof) -> None:
    """Written out in information form from the Doppler rows: at each change the
    posterior's covariance grows by ``q**2 T`` per change crossed; within a segment every
    cycle's rows add information with its own residual variance (no forgetting)."""
    rng = np.random.default_rng(4)
    q = np.array([1.74, 2.15, 0.5])[:dof]
    prior_std = np.array([1.0, 40.0, 10.0])[:dof]
    f = AsyncEgoMotionFilter(
        MOUNTS,
        dof=dof,
        process_model="piecewise_constant",
        process_noise=(1.74, 2.15, 0.5),
        gate=np.inf,
        initial_std=(1.0, 40.0, 10.0),
        fit={"solver": "lsq", "outlier_rejection": False, "em_iterations": 0, "seed": 0},
        motion_change_period_s=PERIOD,
        motion_change_phase_s=PHASE,
    )
    mean, cov = np.zeros(dof), np.diag(prior_std**2)
    info, vector = np.linalg.inv(cov), np.linalg.inv(cov) @ mean
    segment = None
    events = [e for e in _schedule(rng, 1.3) if e[0] > 0.0]
    events.insert(5, (events[4][0] + 0.25, 2))  # one gap across a change and a half
    events.sort()
    for t, j in events:
        k = np.ceil((t - PHASE - 1e-9) / PERIOD)
        truth = np.array([0.1 + 0.05 * k, 14.0 - 0.3 * k, 0.2 if dof == 3 else 0.0])
        sensor, az, vr = _cycle(rng, truth, j)
        out = f.push(t, sensor, az, vr)
        if segment is not None and k != segment:  # a change: the prior is the posterior
            cov = np.linalg.inv(info) + np.diag(q**2 * PERIOD * (k - segment))
            mean = np.linalg.solve(info, vector)
            info, vector = np.linalg.inv(cov), np.linalg.inv(cov) @ mean
        segment = k
        theta = MOUNTS[j, 2] + az
        a = np.column_stack([np.cos(theta), np.sin(theta)])
        u = np.linalg.lstsq(a, -vr, rcond=None)[0]
        variance = np.sum((a @ u + vr) ** 2) / (len(vr) - 2)
        yaw_column = MOUNTS[j, 0] * np.sin(theta) - MOUNTS[j, 1] * np.cos(theta)
        rows = np.column_stack([yaw_column, a])[:, :dof]
        info = info + rows.T @ rows / variance
        vector = vector + rows.T @ (-vr) / variance
        np.testing.assert_allclose(
            out.state[0, :dof], np.linalg.solve(info, vector), rtol=1e-8, atol=1e-8
        )
        np.testing.assert_allclose(
            out.covariance[0, :dof, :dof], np.linalg.inv(info), rtol=1e-6, atol=1e-12
        )
    # a hold within the segment predicts nothing new; across a change it adds one jump
    inside = 0.5 * (events[-1][0] + PHASE + segment * PERIOD)  # before the segment's end
    state, covariance = f.predicted(inside)
    np.testing.assert_array_equal(state, out.state[0])
    np.testing.assert_array_equal(covariance, out.covariance[0])
    later = PHASE + (segment + 0.5) * PERIOD
    _, covariance = f.predicted(later)
    np.testing.assert_allclose(
        np.diag(covariance)[:dof], np.diag(out.covariance[0])[:dof] + q**2 * PERIOD, rtol=1e-12
    )


@pytest.mark.parametrize("dof", [2, 3])
def test_nees_is_consistent_on_piecewise_constant_motion(dof) -> None:
    """Truth constant within each segment, a jump uniform over ``[-J, J]`` at each change
    with ``J**2 / 3 = q**2 T`` (the process_models derivation): the Monte-Carlo mean NEES
    over independent runs is the DOF within 4 standard errors."""
    q = np.array([1.74, 2.15, 0.5])
    jump = np.sqrt(3.0 * q**2 * PERIOD)
    runs = []
    for seed in range(12):
        rng = np.random.default_rng(200 + seed)
        f = AsyncEgoMotionFilter(
            MOUNTS,
            dof=dof,
            process_model="piecewise_constant",
            process_noise=q,
            fit={"seed": seed, "sigma_velocity": 0.1, "sigma_azimuth": 1e-4},
            motion_change_period_s=PERIOD,
        )
        state = np.array([0.05, 20.0, 0.2 if dof == 3 else 0.0])
        last, values = None, []
        for k, (t, j) in enumerate(_schedule(rng, 6.0)):
            if last is not None:  # the truth's jumps: one per change crossed
                for _ in range(int(np.floor(t / PERIOD) - np.floor(last / PERIOD))):
                    state[:dof] += rng.uniform(-jump[:dof], jump[:dof])
            last = t
            out = f.push(t, *_cycle(rng, state, j))
            if k >= 20 and out.valid[0]:
                e = (out.state[0] - state)[:dof]
                values.append(e @ np.linalg.solve(out.covariance[0, :dof, :dof], e))
        runs.append(np.mean(values))
    mean, se = np.mean(runs), np.std(runs, ddof=1) / np.sqrt(len(runs))
    assert abs(mean - dof) < 4 * se + 0.05 * dof, (mean, se)


def test_settings_choose_the_model_from_the_changes_and_refuse_contradictions() -> None:
    assert TrackerSettings().process_model == "constant_acceleration"  # recordings
    given = TrackerSettings.from_dict({"motion_change_period_s": 0.2})
    assert given.process_model == "piecewise_constant"
    assert given.process_noise == (1.74, 2.15, 0.5)
    with pytest.raises(ValueError, match="motion_change_period_s"):
        TrackerSettings.from_dict(
            {"filter_process": "constant_acceleration", "motion_change_period_s": 0.2}
        )
    with pytest.raises(ValueError, match="motion_change_period_s"):
        EgoMotionTracker(
            MOUNTS,
            {"filter_process": "piecewise_constant"},
            sigma_azimuth=0.01,
            sigma_velocity=0.1,
        )
    tracker = EgoMotionTracker(MOUNTS, given, sigma_azimuth=0.01, sigma_velocity=0.1)
    assert tracker.filter.motion_changes == (0.2, 0.0)


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_refits_consistent_with_a_wrong_track_do_not_keep_it_from_re_acquiring(kernel) -> None:
    """A wrong track (as after a one-radar fit right after a change, the jumped directions
    determined by that fit alone) and, every third cycle, a few detections moving with it:
    the radars' own fits of the stationary world are rejected, the refits on the
    detections consistent with the prediction are accepted. Those refits agree with the
    track by construction: the rejections in a row go on across them, so after
    ``max_rejections`` of them the candidate track replaces the wrong one within the
    segment; meanwhile (and while the held track is widened by the candidate's offset, not
    yet determined) no published valid estimate is outside the chi-square 99.9 %
    bound (3 DOF) of its covariance."""
    truth, wrong = np.array([0.0, 25.0, 0.0]), np.array([-1.6, 25.0, -0.3])
    rng = np.random.default_rng(11)
    f = AsyncEgoMotionFilter(
        MOUNTS,
        process_model="piecewise_constant",
        process_noise=(1.74, 2.15, 0.5),
        fit={"seed": 3, "sigma_velocity": 0.1, "kernel": kernel},
        motion_change_period_s=PERIOD,
    )
    f.reset(0.01, wrong, np.diag([0.1, 0.02, 0.2]) ** 2)
    bound = 16.26623619623813  # scipy.stats.chi2.ppf(0.999, 3)
    guided, times = 0, np.linspace(0.02, 0.19, 18)  # all in the segment (0, 0.2)
    for k, t in enumerate(times):
        j = k % len(MOUNTS)
        sensor, azimuth, radial = _cycle(rng, truth, j)
        if k % 3 == 2:  # a few targets moving with the wrong track, spread over the FOV
            az = np.linspace(-FOV, FOV, 5)
            vr = stationary_radial_velocity(wrong, MOUNTS[j, 2] + az, *MOUNTS[j, :2])
            sensor, azimuth = np.r_[sensor, np.full(5, j)], np.r_[azimuth, az]
            radial = np.r_[radial, vr]
        out = f.push(t, sensor, azimuth, radial)
        accepted = out.status[0] != EstimateStatus.INNOVATION_GATE
        guided += int(accepted and abs(out.state[0, 0] - wrong[0]) < 0.5)
        if out.valid[0]:
            e = out.state[0] - truth
            assert e @ np.linalg.solve(out.covariance[0], e) < bound, (t, out.state[0])
    assert guided >= 2  # the refits on the wrong track's movers were accepted
    assert f.max_rejections + guided < len(times)
    assert np.all(np.abs(f.state - truth) < (0.05, 0.05, 0.1)), f.state  # re-acquired
