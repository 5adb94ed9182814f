"""The batched sampler's cycles and truths are complete dataclass instances (built without
the dataclass init)."""

from __future__ import annotations

import copy
import dataclasses
import pickle

import numpy as np

from radar_ego_env.radar import CycleTruth, RadarConfig, RadarCycle, RadarSensorModel
from radar_ego_env.radar.multi_cycle import CycleInputs


def test_batched_cycles_have_every_field_and_behave_like_dataclass_instances() -> None:
    model = RadarSensorModel(RadarConfig.from_dict({"detection_probability": 1.0}))
    rng = np.random.default_rng(0)
    points = model.random_points_in_view(30, rng)
    z = points[:, 0] + 1j * points[:, 1]
    inputs = CycleInputs(
        points=np.concatenate([z, z]),
        velocities=np.zeros(60, complex),
        labels=np.zeros(60, np.int8),
        point_cycle=np.repeat([0, 1], 30).astype(np.intp),
        states=np.array([[0.1, 10.0, 0.0], [0.0, 5.0, 0.1]]),
        box_centre=np.zeros(0, complex),
        box_axis=np.zeros(0, complex),
        box_half=np.zeros((2, 0)),
        box_cycle=np.zeros(0, np.intp),
        times=np.array([0.5, 0.75]),
    )
    sampled = model.sample_cycles(inputs, np.random.default_rng(1))
    names = [field.name for field in dataclasses.fields(RadarCycle)]
    truth_names = [field.name for field in dataclasses.fields(CycleTruth)]
    for c, (cycle, truth) in enumerate(zip(sampled.cycles, sampled.truths, strict=True)):
        assert isinstance(cycle, RadarCycle) and isinstance(truth, CycleTruth)
        assert sorted(vars(cycle)) == sorted(names)
        assert sorted(vars(truth)) == sorted(truth_names)
        np.testing.assert_array_equal(truth.ego_state, inputs.states[c])
        assert cycle.time == inputs.times[c] and len(truth.label) == len(cycle)
        assert len(cycle) > 0 and "RadarCycle(time=" in repr(cycle) and "CycleTruth(" in repr(truth)
        assert not set(names) & {"label", "ego_state", "pose"}  # no truth in a measurement
        again = pickle.loads(pickle.dumps(cycle))
        for name in names:
            np.testing.assert_array_equal(getattr(again, name), getattr(cycle, name))
        copied = copy.deepcopy(cycle)
        np.testing.assert_array_equal(copied.azimuth, cycle.azimuth)
        replaced = dataclasses.replace(cycle, azimuth=np.zeros(len(cycle)))
        np.testing.assert_array_equal(replaced.sensor, cycle.sensor)
        relabelled = dataclasses.replace(truth, label=np.zeros(len(cycle), np.int8))
        np.testing.assert_array_equal(relabelled.ego_state, truth.ego_state)
        try:
            cycle.sensor = None  # frozen
        except dataclasses.FrozenInstanceError:
            pass
        else:
            raise AssertionError("RadarCycle must stay frozen")


def test_deepcopy_shares_unchangeable_cycles_and_copies_the_others() -> None:
    """A cycle of read-only arrays (down to their memory) is its own deep copy, as a tuple
    of immutable values is; one holding a writeable array is copied field by field."""
    from radar_ego_env.radar.cycle import readonly

    base = readonly(np.arange(6.0))
    frozen = RadarCycle(
        time=0.1,
        sensor=readonly(np.zeros(3, np.int64)),
        azimuth=base[:3],
        range=base[3:],
        radial_velocity=readonly(np.ones(3)),
        mounts=readonly(np.zeros((1, 3))),
    )
    assert copy.deepcopy(frozen) is frozen
    writeable = np.arange(6.0)
    view = writeable[:3]
    view.flags.writeable = False  # read-only, but its memory can change through the base
    loose = RadarCycle(
        0.1, frozen.sensor, view, frozen.range, frozen.radial_velocity, frozen.mounts
    )
    twin = copy.deepcopy(loose)
    assert twin is not loose
    writeable[0] = 99.0
    assert twin.azimuth[0] == 0.0 and loose.azimuth[0] == 99.0
    np.testing.assert_array_equal(twin.range, loose.range)
