"""EgoMotionTracker: the batch equals the per-cycle loop, the steps are inspectable, and
nothing invalid is published (zero before the first valid cycle, then the held value)."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.datasets import RecordedCycle
from radar_ego_env.estimation import stationary_radial_velocity
from radar_ego_env.estimation.tracker import EgoMotionTracker
from radar_ego_env.estimation.tracker_settings import RECORDING_OVERRIDES, TrackerSettings

MOUNTS = np.array([[3.5, 0.8, 0.7], [3.5, -0.8, -0.7], [-1.0, 0.8, 2.4], [-1.0, -0.8, -2.4]])
NOISE = {"sigma_azimuth": 0.01, "sigma_velocity": 0.1}


def motion(t: float) -> np.ndarray:
    return np.array([0.2 * np.sin(t), 12.0 + t, 0.3 * np.cos(t)])


def one_radar_cycle(rng, t: float, radar: int, n: int = 15, outliers: int = 3) -> RecordedCycle:
    azimuth = rng.uniform(-0.6, 0.6, n)
    x, y, yaw = MOUNTS[radar]
    vr = stationary_radial_velocity(motion(t), yaw + azimuth, x, y)
    vr = vr + rng.normal(0.0, NOISE["sigma_velocity"], n)
    vr[:outliers] += rng.uniform(5.0, 15.0, outliers)  # moving targets
    return RecordedCycle(t, np.full(n, radar), azimuth, vr, np.full(n, 20.0))


def every_radar_cycle(rng, t: float) -> RecordedCycle:
    parts = [one_radar_cycle(rng, t, j) for j in range(len(MOUNTS))]
    return RecordedCycle(
        t, *(np.concatenate([getattr(p, k) for p in parts]) for k in ("sensor", "azimuth")),
        np.concatenate([p.radial_velocity for p in parts]),
        np.concatenate([p.range for p in parts]),
    )  # fmt: skip


def stream(timing: str, count: int = 40, seed: int = 0) -> list[RecordedCycle]:
    rng = np.random.default_rng(seed)
    if timing == "substep":
        return [every_radar_cycle(rng, 0.05 * k) for k in range(count)]
    cycles = [every_radar_cycle(rng, 0.0)]  # the env's reset scan
    cycles += [one_radar_cycle(rng, 0.013 * k, k % 4) for k in range(1, count)]
    cycles[7] = RecordedCycle(  # a radar that saw nothing
        cycles[7].time, np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0)
    )
    return cycles


PATHS = [("substep", "filter"), ("async", "filter"), ("async", "groups")]


def tracker(timing: str, estimator: str, **settings) -> EgoMotionTracker:
    return EgoMotionTracker(
        MOUNTS,
        {"async_estimator": estimator, "group_window_s": 0.06, **settings},
        timing=timing,
        cycle_periods=np.full(4, 0.052),
        seed=3,
        **NOISE,
    )


@pytest.mark.parametrize(("timing", "estimator"), PATHS)
def test_update_batch_equals_update_cycle_by_cycle(timing: str, estimator: str) -> None:
    cycles = stream(timing)
    batched = tracker(timing, estimator)
    parts = [batched.update_batch(cycles[:1]), batched.update_batch(cycles[1:9])]
    parts.append(batched.update_batch(cycles[9:]))
    looped = tracker(timing, estimator)
    singles = []
    for c in cycles:
        looped.predict(c.time)  # a hold in between changes nothing
        singles.append(looped.update(c))
    for name in ("state", "covariance", "measurement", "pose", "innovation", "dt"):
        a = np.concatenate([getattr(p, name) for p in parts])
        b = np.concatenate([getattr(s, name) for s in singles])
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12, err_msg=name)
    for name in ("valid", "fresh", "hold_cycles", "status", "n_inliers"):
        a = np.concatenate([getattr(p, name) for p in parts])
        b = np.concatenate([getattr(s, name) for s in singles])
        np.testing.assert_array_equal(a, b, err_msg=name)
    valid = np.concatenate([p.valid for p in parts])
    assert valid.mean() > 0.8
    state = np.concatenate([p.state for p in parts])[valid]
    truth = np.array([motion(c.time) for c in cycles])[valid]
    assert np.abs(state - truth).max(axis=0)[0] < 0.1  # yaw rate, rad/s


def test_the_filter_innovation_is_the_gate_distance() -> None:
    """The prior, y and S the tracker exposes give the kernel's squared distance."""
    cycles = stream("async")
    t = tracker("async", "filter")
    t.update_batch(cycles[:20])
    for c in cycles[20:]:
        t.update(c)
        if t.y is not None and np.isfinite(t.gate_distance):
            assert t.y @ np.linalg.solve(t.S, t.y) == pytest.approx(t.gate_distance, rel=1e-9)
            assert t.x_prior.shape == (3,) and t.P_prior.shape == (3, 3)


@pytest.mark.parametrize(("timing", "estimator"), PATHS)
def test_nothing_invalid_is_published(timing: str, estimator: str) -> None:
    """Before the first valid cycle: zero motion and the prior covariance growing; an
    invalid cycle then publishes the held value, never the rejected fit."""
    t = tracker(timing, estimator)
    rng = np.random.default_rng(1)
    garbage = RecordedCycle(0.0, np.array([0, 0, 0]), np.zeros(3), rng.normal(size=3), np.ones(3))
    out = t.update(garbage)  # too few detections for any fit
    assert not out.valid[0] and out.held[0] and out.hold_cycles[0] == 1
    np.testing.assert_array_equal(out.state[0], np.zeros(3))
    assert np.all(np.diag(out.covariance[0]) >= np.asarray(t.settings.initial_std) ** 2)
    good = t.update_batch(stream(timing, 12)[1:])
    assert good.valid[-1]
    later = good.time[-1] + 0.2  # the other radars' cycles are out of the groups' window
    prior, prior_covariance = t.predict(later)
    empty = RecordedCycle(later, np.zeros(0, np.int64), np.zeros(0), np.zeros(0), np.zeros(0))
    out = t.update(empty, scanned=[0])
    assert not out.valid[0] and out.held[0] and out.hold_cycles[0] == 1
    assert np.isnan(out.measurement[0]).all() or estimator != "filter"
    # the held value: the last valid estimate (the filter: its prediction), never a fit
    np.testing.assert_allclose(out.state[0], prior, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out.covariance[0], prior_covariance, rtol=1e-12, atol=1e-12)
    if estimator != "filter":
        np.testing.assert_array_equal(out.state[0], good.state[-1])


def test_the_named_defaults_are_the_envs_and_the_recordings() -> None:
    """``"env"``: exactly the class's defaults (what the env runs); ``"recording"``:
    RECORDING_OVERRIDES over them; overrides on top of either; unknown names refused."""
    assert TrackerSettings.defaults_for("env") == TrackerSettings()
    recording = TrackerSettings.defaults_for("recording")
    assert recording.estimator.dof == RECORDING_OVERRIDES["estimator"]["dof"] == 2
    assert recording.filter_noise_profile == RECORDING_OVERRIDES["filter_noise_profile"]
    env = TrackerSettings.defaults_for("env", {"filter_gate": 20.0})
    assert env.filter_gate == 20.0 and env.estimator.dof == TrackerSettings().estimator.dof
    with pytest.raises(ValueError, match="tracker defaults"):
        TrackerSettings.defaults_for("simulation")
