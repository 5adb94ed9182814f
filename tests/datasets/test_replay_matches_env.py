"""The proof that simulation and recordings run one estimator: a simulated episode written
to a detections table (``load_table``'s format) and replayed through ``radar-ego replay``'s
path gives the env's estimates, to floating-point precision, for both radar timings."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import radar_ego_env  # noqa: F401  (registers the ids)
from radar_ego_env.datasets import load_table
from radar_ego_env.estimation.tracker_settings import TrackerSettings
from radar_ego_env.evaluation.replay.run import replay
from radar_ego_env.wrappers.ego_motion_observation import ESTIMATOR_SEED_STREAM

SEED = 5
STEPS = 12


def simulate(timing: str):
    """The env's cycles (new ones only) and its per-cycle estimates over one episode."""
    env = gym.make(
        "RadarEgo/highway-fast-v0", radar={"timing": timing}, config={"vehicles_count": 8}
    )
    _, info = env.reset(seed=SEED)
    radar = info["radar"]
    steps = [(info["radar"], info["ego_motion"]["cycles"])]
    for action in [1, 3, 3, 1, 0, 0, 1, 4, 1, 3, 1, 1][:STEPS]:
        *_, info = env.step(action)
        steps.append((info["radar"], info["ego_motion"]["cycles"]))
    settings = TrackerSettings.combine(
        env.get_wrapper_attr("estimator_settings"), env.get_wrapper_attr("settings")
    )
    assert settings == env.get_wrapper_attr("tracker").settings
    env.close()
    return radar, steps, settings


def write_recording(tmp_path, radar, steps) -> tuple:
    """Detections (Parquet, float64 exact) and mounts (CSV, repr floats) of every new cycle;
    the env's per-cycle values for the same cycles."""
    columns = {k: [] for k in ("time", "sensor", "azimuth", "range", "radial_velocity", "label")}
    expected = {k: [] for k in ("time", "state", "covariance", "valid", "measurement")}
    last = -np.inf
    for info, record in steps:
        cycles = zip(info["cycle_times"], info["cycles"], info["truth"], strict=True)
        for c, (t, cycle, truth) in enumerate(cycles):
            if t <= last:
                continue  # republished (no new cycle in that step)
            last = t
            n = len(cycle.sensor)
            columns["time"].append(np.full(n, float(t)))
            columns["sensor"].append(np.asarray(cycle.sensor, np.int64))
            columns["azimuth"].append(np.asarray(cycle.azimuth, float))
            columns["range"].append(np.asarray(cycle.range, float))
            columns["radial_velocity"].append(np.asarray(cycle.radial_velocity, float))
            columns["label"].append(np.asarray(truth.label, np.int8))  # the annotation
            if n:  # a radar that saw nothing leaves no row in a table
                expected["time"].append(float(t))
                expected["state"].append(record.held_estimate[c])
                expected["covariance"].append(record.held_covariance[c])
                expected["valid"].append(record.valid[c])
                expected["measurement"].append(record.estimate[c])
    table = pa.table({k: np.concatenate(v) for k, v in columns.items()})
    pq.write_table(table, tmp_path / "detections.parquet")
    mounts = np.asarray(radar["mounts"], float).tolist()
    rows = ["sensor,x,y,yaw"] + [f"{j},{x!r},{y!r},{yaw!r}" for j, (x, y, yaw) in enumerate(mounts)]
    (tmp_path / "mounts.csv").write_text("\n".join(rows) + "\n")
    return {k: np.array(v) for k, v in expected.items()}


@pytest.mark.parametrize("timing", ["async", "substep"])
def test_replaying_a_simulated_episode_gives_the_envs_estimates(tmp_path, timing):
    radar, steps, settings = simulate(timing)
    expected = write_recording(tmp_path, radar, steps)
    recording = load_table(tmp_path / "detections.parquet", tmp_path / "mounts.csv")
    result = replay(
        recording,
        settings=settings,
        sigma_azimuth=float(radar["sigma_azimuth"]),
        sigma_velocity=float(radar["sigma_velocity"]),
        fit_noise_parameters=False,
        seed=np.random.SeedSequence(SEED, spawn_key=(ESTIMATOR_SEED_STREAM,)),
        progress=False,
    )
    track = result.track
    assert result.metrics["timing"] == timing
    assert result.settings.estimator.dof == 3  # the env's defaults, not the recordings'
    np.testing.assert_array_equal(track.time, expected["time"])
    assert track.valid.tolist() == expected["valid"].tolist()
    assert expected["valid"].mean() > 0.5  # the comparison covers real estimates
    for name, ours in (
        ("state", track.state),
        ("covariance", track.covariance),
        ("measurement", track.measurement),
    ):
        np.testing.assert_allclose(ours, expected[name], rtol=1e-9, atol=1e-12, err_msg=name)
