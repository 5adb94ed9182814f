"""``replay`` fits the correlated-error covariance model truth-free and says which part of
the error is the reference's and which the radar's.

The simulated recording (RadarScenes layout, unsynchronised radars) carries one Doppler
offset and one azimuth offset per radar cycle, shared by its detections; its reference
clock is 80 ms off and its speed reads 1.15 % low.
"""

from __future__ import annotations

import numpy as np

from radar_ego_env.datasets.sample import simulate_drive, write_radarscenes
from radar_ego_env.estimation.consistency import mean_nees_interval
from radar_ego_env.evaluation.replay.run import format_summary, load_recording, replay


def test_replay_reports_the_covariance_model_and_the_error_budget(tmp_path):
    drive = simulate_drive(
        duration=30.0, seed=6, clock_offset=-0.08, speed_scale=0.9885,
        doppler_bias_std=0.05, azimuth_bias_std=np.deg2rad(0.3),
    )  # fmt: skip
    result = replay(load_recording(write_radarscenes(tmp_path, drive)), dof=2, progress=False)
    m = result.metrics
    model = m["covariance_model"]
    assert model["success"] and model["consistent"], model["message"]
    assert model["split"] == [[2, 3], [0, 1]]  # left against right radars
    assert model["doppler_bias_std"] > 3 * model["doppler_bias_std_se"]  # found
    # the group estimates' NEES against the (aligned, speed-scaled) reference: far beyond
    # the chi-square interval with the white covariance, inside it with the model
    nees = model["reference_nees"]
    lo, hi = mean_nees_interval(nees["groups"], nees["dof"], confidence=0.99)
    assert nees["before"] > 2 * hi
    assert lo <= nees["after"] <= hi, nees
    shares = model["group_error_shares"]
    assert all(s > 0 for s in shares["white"] + shares["correlated"])
    # error budget: the reference's clock offset and speed scale, the radar's remainder
    budget = m["error_budget"]
    ref = budget["reference"]
    assert abs(ref["clock_offset_s"] + 0.08) < 0.005
    assert abs(ref["speed_scale"] - 0.9885) < 0.002
    parts = [ref["vx_mse_share_clock_offset"], ref["vx_mse_share_speed_scale"]]
    assert all(0 < p < 1 for p in parts) and sum(parts) < 1
    assert 0 <= ref["yaw_rate_mse_share_clock_offset"] < 1
    assert budget["radar"]["vx_rmse"] == m["vx_rmse_speed_scaled"]
    text = format_summary(m)
    assert "correlated error" in text and "reference share of MSE" in text
