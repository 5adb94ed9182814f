"""Cycle-level correlated error as a fault: one Doppler and one azimuth offset per radar and
cycle, shared by that radar's detections (``doppler_bias_std``, ``azimuth_bias_std``)."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.estimation.consistency import mean_nees_interval
from radar_ego_env.radar import RadarSensorModel
from radar_ego_env.radar.faults import FaultSettings


def cycles(n, rng, faults):
    """``n`` pairs (without, with ``faults``) of one cycle from the same generator state:
    the faults are drawn after the cycle's detections, so the detections are the same."""
    model = RadarSensorModel({"occlusion": False})
    for _ in range(n):
        points = model.random_points_in_view(40, rng)
        args = (points, np.zeros((40, 2)), np.zeros(40, int), [0.1, 10.0, 0.0])
        state = rng.bit_generator.state
        clean = model.sample_cycle(*args, rng).cycle
        rng.bit_generator.state = state
        yield clean, model.sample_cycle(*args, rng, faults=faults).cycle


@pytest.mark.parametrize(("field", "name", "std"), [
    ("doppler_bias_std", "radial_velocity", 0.05),
    ("azimuth_bias_std", "azimuth", np.deg2rad(0.3)),
])  # fmt: skip
def test_one_offset_per_radar_and_cycle_with_the_set_spread(field, name, std):
    faults = FaultSettings.from_dict({field: std})
    assert faults.active
    rng = np.random.default_rng(0)
    offsets = []
    for cycle, out in cycles(500, rng, faults):
        delta = np.asarray(getattr(out, name)) - np.asarray(getattr(cycle, name))
        sensor = np.asarray(cycle.sensor)
        for j in np.unique(sensor):
            assert np.ptp(delta[sensor == j]) < 1e-12  # shared by the radar's detections
            offsets.append(delta[sensor == j][0])
        other = "azimuth" if name == "radial_velocity" else "radial_velocity"
        assert np.array_equal(getattr(out, other), getattr(cycle, other))
    z2 = np.mean((np.array(offsets) / std) ** 2)  # ~ chi-square(1) mean
    lo, hi = mean_nees_interval(len(offsets), 1, confidence=0.99)
    assert lo <= z2 <= hi


def test_off_by_default_and_validated():
    assert not FaultSettings.from_dict({}).active
    rng = np.random.default_rng(1)
    cycle, out = next(cycles(1, rng, FaultSettings.from_dict({})))
    for name in ("sensor", "azimuth", "range", "radial_velocity"):
        np.testing.assert_array_equal(getattr(out, name), getattr(cycle, name))
    with pytest.raises(ValueError, match="doppler_bias_std"):
        FaultSettings.from_dict({"doppler_bias_std": -0.1})
