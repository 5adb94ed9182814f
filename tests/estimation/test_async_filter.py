"""The asynchronous filter against independent references (batch least squares, NEES)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from radar_ego_env.estimation import EstimateStatus, stationary_radial_velocity
from radar_ego_env.estimation.async_filter import (
    ACCELERATION_PRIOR_STD,
    AsyncEgoMotionFilter,
    measurement_matrix,
    sensor_velocity_estimator,
)

MOUNTS = np.array([[3.6, 0.8, 0.75], [3.6, -0.8, -0.75], [-0.9, 0.85, 2.4], [-0.9, -0.85, -2.4]])
FOV = 0.7  # rad, half-angle


def _cycle(rng, state, j, n=25, sigma_v=0.1, moving=0):
    """One radar's cycle: ``n`` stationary detections (+ ``moving`` on one moving car)."""
    az = rng.uniform(-FOV, FOV, n + moving)
    vr = stationary_radial_velocity(state, MOUNTS[j, 2] + az, MOUNTS[j, 0], MOUNTS[j, 1])
    vr = vr + sigma_v * rng.standard_normal(n + moving)
    vr[n:] += 8.0  # a car receding at 8 m/s more than the ground
    return np.full(n + moving, j), az, vr


def _schedule(rng, duration, rates=(13.0, 15.3, 17.7, 20.0)):
    events = []
    for j, rate in enumerate(rates):
        phase = rng.uniform(0, 1 / rate)
        events += [(t, j) for t in np.arange(phase, duration, 1 / rate)]
    return sorted(events)


@pytest.mark.parametrize("model", ["random_walk", "constant_acceleration"])
@pytest.mark.parametrize("dof", [2, 3])
def test_zero_process_noise_equals_batch_least_squares(dof, model):
    """No process noise: the filter is the weighted batch LSQ of every Doppler row of every
    cycle (each cycle weighted by its own residual variance) with the prior, computed here
    from the rows directly: unknowns ``s`` (random walk: the motion is constant) or
    ``(s, ds/dt)`` at the first cycle's time (constant acceleration: ``s + (t - t1) ds/dt``)."""
    rng = np.random.default_rng(1)
    truth = np.array([0.12, 14.0, 0.3 if dof == 3 else 0.0])
    prior_std = np.array([1.0, 40.0, 10.0])
    ca = model == "constant_acceleration"
    f = AsyncEgoMotionFilter(
        MOUNTS,
        dof=dof,
        process_model=model,
        process_noise=(0.0, 0.0, 0.0),
        gate=np.inf,
        initial_std=prior_std,
        fit={"solver": "lsq", "outlier_rejection": False, "em_iterations": 0, "seed": 0},
    )
    prior = prior_std[:dof] ** 2
    if ca:
        prior = np.concatenate([prior, np.asarray(ACCELERATION_PRIOR_STD[:dof]) ** 2])
    info = np.diag(1.0 / prior)
    vector = np.zeros(len(prior))
    events = _schedule(rng, 0.6)
    for k, (t, j) in enumerate(events):
        sensor, az, vr = _cycle(rng, truth + (0.1 * (t - events[0][0]) if ca else 0.0), j)
        out = f.push(t, sensor, az, vr)
        theta = MOUNTS[j, 2] + az
        a = np.column_stack([np.cos(theta), np.sin(theta)])
        u = np.linalg.lstsq(a, -vr, rcond=None)[0]
        variance = np.sum((a @ u + vr) ** 2) / (len(vr) - 2)
        yaw_column = MOUNTS[j, 0] * np.sin(theta) - MOUNTS[j, 1] * np.cos(theta)
        rows = np.column_stack([yaw_column, a])[:, :dof]  # [x sin - y cos, cos, sin]
        elapsed = t - events[0][0]
        if ca:
            rows = np.column_stack([rows, elapsed * rows])
        info += rows.T @ rows / variance
        vector += rows.T @ (-vr) / variance
        theta_hat, cov = np.linalg.solve(info, vector), np.linalg.inv(info)
        to_now = np.eye(dof, len(prior))  # s(t) = s1 + elapsed * ds/dt
        if ca:
            to_now[:, dof:] = elapsed * np.eye(dof)
        np.testing.assert_allclose(out.state[0, :dof], to_now @ theta_hat, rtol=1e-8, atol=1e-8)
        np.testing.assert_allclose(
            out.covariance[0, :dof, :dof], to_now @ cov @ to_now.T, rtol=1e-6, atol=1e-12
        )
        if dof == 2:
            assert out.state[0, 2] == 0 and not out.covariance[0, 2].any()
        if k >= 3:
            assert out.valid[0] and out.status[0] == EstimateStatus.OK


def test_sensor_velocity_estimator_gives_each_radars_velocity():
    rng = np.random.default_rng(2)
    state = np.array([0.3, 9.0, -0.4])
    est = sensor_velocity_estimator(MOUNTS, seed=0, sigma_velocity=0.01)
    h = measurement_matrix(MOUNTS, 3)
    for j in range(4):
        sensor, az, vr = _cycle(rng, state, j, sigma_v=0.0)
        r = est.estimate(sensor, az, vr)
        np.testing.assert_allclose([r.state[1], r.state[0]], h[j] @ state, atol=1e-9)


def _simulate(rng, model, q, dof, duration=6.0):
    """Truth from the stated process (exact discretisation) and async cycles of it."""
    events = _schedule(rng, duration)
    d = dof
    x = np.zeros(2 * d)
    x[:d] = [0.05, 12.0, 0.2][:d]
    q2 = np.asarray(q[:d]) ** 2
    last = events[0][0]
    for t, j in events:
        dt = t - last
        last = t
        if model == "random_walk":
            x[:d] += np.sqrt(q2 * dt) * rng.standard_normal(d)
        else:
            cov = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
            chol = np.linalg.cholesky(cov + 1e-15 * np.eye(2))
            noise = (chol @ rng.standard_normal((2, d))) * np.sqrt(q2)
            x[:d] += dt * x[d:] + noise[0]
            x[d:] += noise[1]
        state = np.zeros(3)
        state[:d] = x[:d]
        yield t, j, state


@pytest.mark.parametrize(
    ("model", "q", "dof"),
    [
        ("random_walk", (0.5, 1.0, 0.3), 2),
        ("random_walk", (0.5, 1.0, 0.3), 3),
        ("constant_acceleration", (3.0, 3.0, 1.0), 3),
    ],
)
def test_nees_is_consistent_on_the_stated_process(model, q, dof):
    """Monte-Carlo: with the true process and noise the mean NEES is the DOF (within 4
    standard errors of the mean over independent runs)."""
    runs = []
    for seed in range(12):
        rng = np.random.default_rng(100 + seed)
        f = AsyncEgoMotionFilter(
            MOUNTS,
            dof=dof,
            process_model=model,
            process_noise=q,
            fit={"seed": seed, "sigma_velocity": 0.1, "sigma_azimuth": 1e-4},
        )
        values = []
        for k, (t, j, state) in enumerate(_simulate(rng, model, q, dof)):
            out = f.push(t, *_cycle(rng, state, j))
            if k >= 20 and out.valid[0]:
                e = (out.state[0] - state)[:dof]
                values.append(e @ np.linalg.solve(out.covariance[0, :dof, :dof], e))
        runs.append(np.mean(values))
    mean, se = np.mean(runs), np.std(runs, ddof=1) / np.sqrt(len(runs))
    assert abs(mean - dof) < 4 * se + 0.05 * dof, (mean, se)


def test_moving_targets_are_not_stationary_and_a_moving_car_is_gated():
    rng = np.random.default_rng(3)
    state = np.array([0.0, 15.0, 0.0])
    f = AsyncEgoMotionFilter(  # random walk: a rejected cycle holds the state exactly
        MOUNTS, dof=2, process_model="random_walk", fit={"seed": 0, "sigma_velocity": 0.1}
    )
    for k, (t, j) in enumerate(_schedule(rng, 0.5)):
        sensor, az, vr = _cycle(rng, state, j, n=20, moving=8)
        out = f.push(t, sensor, az, vr)
        if k >= 2:
            assert out.valid[0]
            assert not out.stationary[0][20:].any() and out.stationary[0][:20].mean() > 0.9
    np.testing.assert_allclose(out.state[0, :2], state[:2], atol=0.1)
    before = f.state
    # a radar that sees only one car (consistent with 8 m/s less ego speed): gated
    sensor, az, vr = _cycle(rng, state, 0, n=0, moving=20)
    out = f.push(t + 0.01, sensor, az, vr)
    assert not out.valid[0] and out.status[0] == EstimateStatus.INNOVATION_GATE
    assert "gate" in out.reason[0] and not out.stationary[0].any()
    np.testing.assert_allclose(out.state[0], before)
    # ... until 2 M rejections in a row open the gate
    for i in range(2 * len(MOUNTS)):
        out = f.push(t + 0.02 + 0.001 * i, sensor, az, vr)
    assert out.valid[0]


def test_three_dof_needs_two_radar_positions():
    rng = np.random.default_rng(4)
    state = np.array([0.1, 10.0, 0.2])
    f = AsyncEgoMotionFilter(MOUNTS, dof=3, fit={"seed": 0})
    out = f.push(0.0, *_cycle(rng, state, 0))
    assert not out.valid[0] and out.status[0] == EstimateStatus.UNOBSERVABLE
    out = f.push(0.01, *_cycle(rng, state, 2))
    assert out.valid[0]
    np.testing.assert_allclose(out.state[0], state, atol=0.1)


def test_a_cycle_of_every_radar_is_one_update_per_radar_and_batches_match():
    rng = np.random.default_rng(5)
    state = np.array([0.2, 8.0, 0.0])
    cycles = [_cycle(rng, state, j) for j in range(4)]
    joint = [np.concatenate(parts) for parts in zip(*cycles, strict=True)]
    one = AsyncEgoMotionFilter(MOUNTS, dof=2, fit={"seed": 0}).push(0.0, *joint)
    seq = AsyncEgoMotionFilter(MOUNTS, dof=2, fit={"seed": 0})
    for c in cycles:
        last = seq.push(0.0, *c)
    np.testing.assert_allclose(one.state, last.state, rtol=1e-9)
    assert one.stationary[0].shape == joint[0].shape and one.valid[0]
    # push_batch equals push one at a time; the pure-Python loop equals the compiled one
    times = np.arange(4) * 0.02
    batch = AsyncEgoMotionFilter(MOUNTS, dof=3, fit={"seed": 0}).push_batch(
        times, *zip(*cycles, strict=True)
    )
    for kernel in ("numba", "numpy"):
        f = AsyncEgoMotionFilter(MOUNTS, dof=3, fit={"seed": 0, "kernel": kernel})
        outs = [f.push(t, *c) for t, c in zip(times, cycles, strict=True)]
        np.testing.assert_allclose(np.vstack([o.state for o in outs]), batch.state, rtol=1e-8)
        assert [o.status[0] for o in outs] == batch.status.tolist()


def test_bad_input_is_refused():
    f = AsyncEgoMotionFilter(MOUNTS, dof=2)
    f.push(1.0, [0], [0.1], [-3.0])
    with pytest.raises(ValueError, match="before the filter"):
        f.push(0.5, [0], [0.1], [-3.0])
    with pytest.raises(ValueError, match="sensor indices"):
        f.push(2.0, [7], [0.1], [-3.0])
    with pytest.raises(ValueError, match="process_model"):
        AsyncEgoMotionFilter(MOUNTS, process_model="kalman")
    out = f.push(2.0, [], [], [], scanned=[1])
    assert not out.valid[0] and out.status[0] == EstimateStatus.TOO_FEW_DETECTIONS


@pytest.mark.parametrize("fade", [0.0, 5.0])
def test_a_change_faster_than_the_process_fades_the_prediction_instead_of_gating(fade):
    """vx jumps by 0.3 m/s (far beyond the process model): with ``fade`` the fits are
    accepted with a faded prediction at once and the filter follows to 0.05 m/s within a
    few cycles; without, they are gated until 2 M rejections in a row open the gate."""
    rng = np.random.default_rng(6)
    f = AsyncEgoMotionFilter(
        MOUNTS,
        dof=2,
        process_model="random_walk",
        process_noise=(0.01, 0.01, 0.01),
        fade=fade,
        fit={"seed": 0},
    )
    events = _schedule(rng, 1.0)
    status = []
    for k, (t, j) in enumerate(events):
        state = np.array([0.05, 12.0 if k < 40 else 12.3, 0.0])
        out = f.push(t, *_cycle(rng, state, j, sigma_v=0.02))
        if k >= 40:
            status.append(int(out.status[0]))
    gated = status[:8].count(int(EstimateStatus.INNOVATION_GATE))
    if fade:
        assert gated == 0 and abs(out.state[0, 1] - 12.3) < 0.05
    else:
        assert gated == 2 * len(MOUNTS)


@pytest.mark.parametrize("model", ["random_walk", "constant_acceleration"])
def test_a_jump_beyond_fading_is_reacquired_and_the_held_covariance_admits_it(model):
    """vx drops by 6 m/s at once (a crashed car in highway-env) and the yaw rate steps by
    1 rad/s, far beyond gate and fading: the fits are rejected, the held prediction's
    covariance grows to cover the change they show (NEES against the truth within the
    3-DOF chi-square quantile at 1 - 1e-4), and after 2 M rejections the candidate track
    started from them replaces the track, which then agrees with the truth (an
    independent reference) within 4 of its reported stds."""
    rng = np.random.default_rng(8)
    f = AsyncEgoMotionFilter(
        MOUNTS, dof=3, process_model=model, process_noise=(0.1, 0.1, 0.05), fit={"seed": 0}
    )
    before, after = np.array([0.0, 30.0, 0.0]), np.array([-1.0, 24.0, 0.0])
    events = _schedule(rng, 1.0)
    held, nees = [], []
    for k, (t, j) in enumerate(events):
        state = before if k < 30 else after
        out = f.push(t, *_cycle(rng, state, j, sigma_v=0.05))
        if k >= 30:
            held.append(not out.valid[0])
            e = out.state[0] - after
            nees.append(e @ np.linalg.solve(out.covariance[0], e))
    assert held[: 2 * len(MOUNTS)] == [True] * (2 * len(MOUNTS))
    assert not any(held[2 * len(MOUNTS) :])
    # from the second rejected fit on (two radars: the change determined in 3 DOF) the held
    # value admits it; the first radar alone leaves one direction of the change unseen
    assert max(nees[1 : 2 * len(MOUNTS)]) < chi2.ppf(1 - 1e-4, 3)
    std = np.sqrt(np.diag(out.covariance[0]))
    assert np.all(np.abs(out.state[0] - after) < 4 * std + 1e-9)
