"""The vectorised many-cycle sampler against the one-cycle oracle (same draws, same values),
with and without faults."""

from __future__ import annotations

import numpy as np
import pytest
from cycle_oracles import assert_same_cycles, inject_faults, sample_one, sampled

from radar_ego_env.radar import RadarConfig, RadarSensorModel
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.radar.multi_cycle import CycleInputs

CONFIGS = {
    "default": {},
    "every reflector": {"detection_probability": 1.0},
    "fixed clutter span": {"clutter_velocity_range": [-4.0, 2.0], "clutter_per_scan": 12.0},
    "noise-free": {"sigma_azimuth": 0.0, "sigma_range": 0.0, "sigma_velocity": 0.0},
    "small cap": {"max_detections": 5, "clutter_per_scan": 20.0},
    "no occlusion, no clutter": {"occlusion": False, "clutter_per_scan": 0.0, "min_range": 0.0},
}


def _random_cycles(rng: np.random.Generator, n_cycles: int, m: int, subsets: bool):
    """Per cycle: points, velocities, labels, state, boxes (or None), scanning radars."""
    cycles = []
    for c in range(n_cycles):
        k = int(rng.integers(0, 60)) if c % 4 else 0 if c % 8 == 0 else 40
        k = max(k, 0)
        z = rng.uniform(-70, 70, k) + 1j * rng.uniform(-70, 70, k)
        vel = np.where(rng.random(k) < 0.3, rng.normal(0, 10, k) + 1j * rng.normal(0, 3, k), 0)
        labels = (vel != 0).astype(np.int8)
        state = np.array([rng.normal(0, 0.3), rng.uniform(-5, 30), rng.normal(0, 0.5)])
        boxes = None
        n_boxes = int(rng.integers(0, 5))
        if n_boxes:
            centre = rng.uniform(-30, 30, n_boxes) + 1j * rng.uniform(-30, 30, n_boxes)
            axis = np.exp(1j * rng.uniform(-np.pi, np.pi, n_boxes))
            half = np.stack([rng.uniform(0.5, 3, n_boxes), rng.uniform(0.5, 1.5, n_boxes)])
            boxes = (centre, axis, half)
        sensors = None
        if subsets:
            sensors = np.flatnonzero(rng.random(m) < 0.5)
            if sensors.size == 0:
                sensors = np.array([int(rng.integers(m))])
        cycles.append((z, vel.astype(complex), labels, state, boxes, sensors))
    return cycles


def _inputs(cycles, m: int, subsets: bool) -> CycleInputs:
    """Cycles interleaved: first half of every cycle's points, then the second halves."""
    firsts, seconds = [], []
    for c, (z, vel, labels, _, _, _) in enumerate(cycles):
        h = z.shape[0] // 2
        firsts.append((z[:h], vel[:h], labels[:h], np.full(h, c)))
        seconds.append((z[h:], vel[h:], labels[h:], np.full(z.shape[0] - h, c)))
    parts = firsts + seconds
    boxes = [(b, c) for c, (*_, b, _) in enumerate(cycles) if b is not None]
    scanning = None
    if subsets:
        scanning = np.zeros((len(cycles), m), dtype=bool)
        for c, (*_, sensors) in enumerate(cycles):
            scanning[c, sensors] = True
    return CycleInputs(
        points=np.concatenate([p[0] for p in parts]),
        velocities=np.concatenate([p[1] for p in parts]),
        labels=np.concatenate([p[2] for p in parts]).astype(np.int8),
        point_cycle=np.concatenate([p[3] for p in parts]).astype(np.intp),
        states=np.array([c[3] for c in cycles]),
        box_centre=np.concatenate([b[0] for b, _ in boxes] or [np.zeros(0, complex)]),
        box_axis=np.concatenate([b[1] for b, _ in boxes] or [np.zeros(0, complex)]),
        box_half=np.concatenate([b[2] for b, _ in boxes] or [np.zeros((2, 0))], axis=1),
        box_cycle=np.concatenate(
            [np.full(b[0].shape[0], c) for b, c in boxes] or [np.zeros(0, int)]
        ).astype(np.intp),
        scanning=scanning,
    )


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("subsets", [False, True], ids=["all radars", "radar subsets"])
def test_many_cycles_equal_the_reference_one_by_one(name: str, subsets: bool) -> None:
    model = RadarSensorModel(RadarConfig.from_dict(CONFIGS[name]))
    m = model.n_sensors
    for seed in range(3):
        cycles = _random_cycles(np.random.default_rng(seed), 17, m, subsets)
        rng_ref = np.random.default_rng(100 + seed)
        reference = [
            sample_one(model, z, vel, labels, state, rng_ref, boxes, None, sensors)
            for z, vel, labels, state, boxes, sensors in cycles
        ]
        rng = np.random.default_rng(100 + seed)
        batched = model.sample_cycles(_inputs(cycles, m, subsets), rng)
        assert len(batched) == len(reference)
        got = sampled(batched)
        assert_same_cycles(reference, got)
        for cycle in got:
            for key in ("sensor", "azimuth", "range", "radial_velocity", "label", "ego_state"):
                assert not cycle[key].flags.writeable
        # The generators are in the same state afterwards (same number of draws).
        assert rng.random() == rng_ref.random()


FAULTS = {
    "dropouts": {"dropout_sensors": [0, 2], "dropout_probability": 0.4},
    "bursts": {"clutter_burst_probability": 0.5, "clutter_burst_size": 7},
    "both": {
        "dropout_sensors": [1],
        "dropout_probability": 0.5,
        "clutter_burst_probability": 0.3,
        "clutter_burst_size": 4,
    },
    "yaw error only": {"mount_yaw_error": 0.02},
    "correlated": {"doppler_bias_std": 0.05, "azimuth_bias_std": 0.005},
    "bursts and offsets": {
        "clutter_burst_probability": 0.5,
        "clutter_burst_size": 3,
        "doppler_bias_std": 0.05,
    },
}


@pytest.mark.parametrize("faults", sorted(FAULTS))
@pytest.mark.parametrize("name", ["default", "every reflector", "small cap"])
@pytest.mark.parametrize("subsets", [False, True], ids=["all radars", "radar subsets"])
def test_faults_in_the_one_pass_equal_the_oracle_cycle_by_cycle(
    faults: str, name: str, subsets: bool
) -> None:
    """Each cycle's fault draws follow its detections' (oracle: one cycle, then its faults)."""
    model = RadarSensorModel(RadarConfig.from_dict(CONFIGS[name]))
    settings = FaultSettings.from_dict(FAULTS[faults]).check_radars(model.n_sensors)
    m = model.n_sensors
    for seed in range(3):
        cycles = _random_cycles(np.random.default_rng(seed), 17, m, subsets)
        rng_ref = np.random.default_rng(200 + seed)
        reference, reference_down = [], []
        for z, vel, labels, state, boxes, sensors in cycles:
            one = sample_one(model, z, vel, labels, state, rng_ref, boxes, None, sensors)
            one, down = inject_faults(one, settings, model.config, rng_ref, sensors)
            reference.append(one)
            reference_down.append(down)
        rng = np.random.default_rng(200 + seed)
        mounts = np.zeros((m, 3))
        batched = model.sample_cycles(_inputs(cycles, m, subsets), rng, settings, mounts)
        assert_same_cycles(reference, sampled(batched))
        assert list(batched.sensors_down) == reference_down
        assert all(c.mounts is batched.cycles[0].mounts for c in batched.cycles)
        np.testing.assert_array_equal(batched.cycles[0].mounts, mounts)  # as reported
        assert rng.random() == rng_ref.random()


def test_no_cycles_and_empty_cycles() -> None:
    model = RadarSensorModel(RadarConfig.from_dict({"clutter_per_scan": 0.0}))
    empty = CycleInputs(
        points=np.zeros(0, complex),
        velocities=np.zeros(0, complex),
        labels=np.zeros(0, np.int8),
        point_cycle=np.zeros(0, np.intp),
        states=np.zeros((2, 3)),
        box_centre=np.zeros(0, complex),
        box_axis=np.zeros(0, complex),
        box_half=np.zeros((2, 0)),
        box_cycle=np.zeros(0, np.intp),
    )
    cycles = model.sample_cycles(empty, np.random.default_rng(0))
    assert [len(c) for c in cycles.cycles] == [0, 0]
    assert [len(t) for t in cycles.truths] == [0, 0]
    none = CycleInputs(**{**empty.__dict__, "states": np.zeros((0, 3))})
    assert len(model.sample_cycles(none, np.random.default_rng(0))) == 0
