"""Nothing invalid reaches the observation: over many resets with sparse and noisy radars,
an estimate is either valid and consistent with the truth, or the documented fallback
(zero before the first valid estimate, then the held prediction) with ``valid`` False."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import radar_ego_env  # noqa: F401  (registers the ids)

#: chi-square quantile of 3 degrees of freedom at 1 - 1e-6 (scipy.stats.chi2.ppf): a
#: consistent estimator exceeds it once in a million cycles.
NEES_BOUND = 30.664

RADARS = {
    "sparse": {"detection_probability": 0.5},
    "sparse-noisy": {"detection_probability": 0.5, "sigma_velocity": 0.3},
}


@pytest.mark.slow
@pytest.mark.parametrize("radar", list(RADARS), ids=list(RADARS))
def test_many_resets_publish_nothing_invalid(radar: str) -> None:
    env = gym.make(
        "RadarEgo/highway-fast-v0",
        radar=RADARS[radar],
        ego_motion={"extra_features": ["yaw_rate", "valid"]},
    )
    valid_resets = 0
    for seed in range(150):
        obs, info = env.reset(seed=seed)
        motion = info["ego_motion"]
        estimate, truth = motion["estimate"], motion["truth"]
        # the observation carries exactly what info publishes
        assert obs[0, -2] == pytest.approx(estimate[0], abs=1e-6)
        assert bool(obs[0, -1]) == motion["valid"]
        if motion["valid"]:
            valid_resets += 1
            error = estimate - truth
            nees = float(error @ np.linalg.solve(motion["covariance"], error))
            assert nees < NEES_BOUND, (seed, estimate, truth)
        else:  # no valid estimate yet: zero motion
            np.testing.assert_array_equal(estimate, np.zeros(3))
        last_valid = estimate if motion["valid"] else None
        for action in (1, 1):
            obs, *_, info = env.step(action)
            motion = info["ego_motion"]
            assert np.all(np.isfinite(motion["estimate"]))
            assert bool(obs[0, -1]) == motion["valid"]
            if motion["valid"]:
                last_valid = motion["estimate"]
            elif last_valid is None:
                np.testing.assert_array_equal(motion["estimate"], np.zeros(3))
            else:  # held: a prediction from the last valid estimate, never a rejected fit
                assert motion["held"] and motion["hold_cycles"] > 0
                assert abs(motion["estimate"][0] - last_valid[0]) < 1.0
    env.close()
    assert valid_resets > 100
