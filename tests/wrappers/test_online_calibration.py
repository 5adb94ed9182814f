"""``estimator={"calibrate_mounts": True}``: a known mounting-yaw fault is calibrated away.

Reference: the same episode (same seed, same traffic, same radar noise stream) with
correctly mounted radars; and the injected fault itself for the offsets.
"""

from __future__ import annotations

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env.estimation.settings import EstimatorSettings
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor

# rad per radar, relative to each other (zero mean): by default the online calibration
# estimates the relative offsets only, as calibrate_mounts; a common rotation of every radar
# (2.9 deg) with calibration_common_rotation (the simulator has no side slip)
RELATIVE = np.array([0.05, -0.05, 0.03, -0.03])
COMMON = np.full(4, 0.05)
IDLE = 1


def make(faults: dict | None, calibrate: bool, common: bool = False) -> gym.Env:
    base = gym.make("highway-fast-v0", config={"vehicles_count": 5, "duration": 60}).unwrapped
    estimator = {"dof": 2, "calibrate_mounts": calibrate, "calibration_common_rotation": common}
    return EgoMotionObservation(RadarSensor(base, faults=faults), estimator=estimator)


def errors(env: gym.Env, steps: int) -> np.ndarray:
    out = []
    for _ in range(steps):
        *_, info = env.step(IDLE)
        cycles = info["ego_motion"]["cycles"]
        out.append(cycles.held_estimate - cycles.truth)
    return np.concatenate(out)


@pytest.mark.slow
@pytest.mark.parametrize(("fault", "common"), [(RELATIVE, False), (COMMON, True)])
def test_online_calibration_removes_the_cost_of_a_mount_yaw_fault(fault, common) -> None:
    calibrated = make({"mount_yaw_error": fault.tolist()}, calibrate=True, common=common)
    _, info = calibrated.reset(seed=0)
    assert info["ego_motion"]["calibration"]["converged"] is False
    steps = 0
    while not info["ego_motion"]["calibration"]["converged"]:
        *_, info = calibrated.step(IDLE)
        steps += 1
        assert steps <= 30, info["ego_motion"]["calibration"]  # 150 cycles at most
    summary = info["ego_motion"]["calibration"]
    offset, std = np.array(summary["yaw_offset"]), np.array(summary["yaw_offset_std"])
    assert np.all(std <= np.deg2rad(0.2))
    assert np.all(np.abs(offset - fault) < 4 * std + 1e-4), (offset, std)
    np.testing.assert_allclose(
        info["ego_motion"]["mounts"][:, 2], info["radar"]["mounts"][:, 2] + offset
    )
    after = errors(calibrated, 8)

    references = {}
    for name, faults, calibrate in (
        ("free", None, False),
        ("faulty", {"mount_yaw_error": fault.tolist()}, False),
    ):
        env = make(faults, calibrate)
        env.reset(seed=0)
        errors(env, steps)  # the same stretch of road before the comparison
        references[name] = errors(env, 8)
    rmse = {k: np.sqrt(np.mean(v**2, axis=0)) for k, v in {**references, "cal": after}.items()}
    # Stated tolerance: after convergence the calibrated yaw-rate and vx RMSE are within
    # 0.01 rad/s and 0.03 m/s of the fault-free radar's (a residual offset of 0.2 deg at
    # 25 m/s costs ~0.005 rad/s); the uncalibrated fault costs several times that.
    assert abs(rmse["cal"][0] - rmse["free"][0]) < 0.01, rmse
    assert abs(rmse["cal"][1] - rmse["free"][1]) < 0.03, rmse
    assert rmse["faulty"][0] > rmse["free"][0] + 0.05, rmse


def test_calibration_settings_and_no_calibration_by_default() -> None:
    defaults = EstimatorSettings.default_config()
    assert defaults["calibrate_mounts"] is False
    settings = EstimatorSettings.from_dict({"calibrate_mounts": True, "calibration_every": 10})
    settings.for_radar(0.01, 0.1).build(np.zeros((2, 3)), seed=0)  # not an estimator key
    env = make(None, calibrate=False)
    _, info = env.reset(seed=0)
    assert "calibration" not in info["ego_motion"]
