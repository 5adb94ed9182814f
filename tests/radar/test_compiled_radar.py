"""The compiled radar pass (``radar/_compiled.py``) against the NumPy reference of
``sample_flat``: the same draws from the radar's generator and bit-identical cycles, over
every radar setting, radar subsets (unsynchronised radars), occluders with owners,
faults, and the cycles of a highway-env run."""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest
from test_multi_cycle import CONFIGS, FAULTS, _inputs, _random_cycles

from radar_ego_env.estimation.kernels import numba_available
from radar_ego_env.highway import HighwayRadarScene
from radar_ego_env.radar import RadarConfig, RadarSensorModel
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.radar.multi_cycle import CycleInputs, FlatCycles, sample_flat

pytestmark = pytest.mark.skipif(not numba_available(), reason="numba not installed")


def _assert_identical(reference: FlatCycles, compiled: FlatCycles) -> None:
    for name in ("sensor", "azimuth", "range", "radial_velocity", "label", "counts", "states"):
        a, b = getattr(reference, name), getattr(compiled, name)
        assert a.dtype == b.dtype, name
        # bit for bit (NaN-free): the same values, the same zeros' signs aside
        np.testing.assert_array_equal(a, b, err_msg=name, strict=True)
    assert reference.sensors_down == compiled.sensors_down


def _both(model: RadarSensorModel, inputs: CycleInputs, seed: int, faults=None):
    rng_ref, rng = np.random.default_rng(seed), np.random.default_rng(seed)
    reference = sample_flat(model.geometry, inputs, rng_ref, faults, kernel="numpy")
    compiled = sample_flat(model.geometry, inputs, rng, faults, kernel="numba")
    _assert_identical(reference, compiled)
    # the same numbers were drawn: the generators are in the same state
    assert rng.bit_generator.state == rng_ref.bit_generator.state
    return compiled


def _with_owners(inputs: CycleInputs, rng: np.random.Generator) -> CycleInputs:
    """Some points on a box of their cycle (inside, on and beyond its outline)."""
    owner = np.full(inputs.points.shape[0], -1, np.intp)
    for b, c in enumerate(inputs.box_cycle.tolist()):
        mine = np.flatnonzero((inputs.point_cycle == c) & (owner < 0))[:3]
        owner[mine] = b
    points = inputs.points.copy()
    owned = np.flatnonzero(owner >= 0)
    b = owner[owned]
    local = rng.uniform(-1.2, 1.2, (2, owned.size)) * inputs.box_half[:, b]
    points[owned] = inputs.box_centre[b] + inputs.box_axis[b] * (local[0] + 1j * local[1])
    return replace(inputs, points=points, point_owner=owner)


@pytest.mark.parametrize("name", sorted(CONFIGS))
@pytest.mark.parametrize("subsets", [False, True], ids=["all radars", "radar subsets"])
def test_compiled_pass_is_bit_identical_to_the_reference(name: str, subsets: bool) -> None:
    model = RadarSensorModel(RadarConfig.from_dict(CONFIGS[name]))
    m = model.n_sensors
    n_detections = 0
    for seed in range(4):
        rng = np.random.default_rng(seed)
        inputs = _inputs(_random_cycles(rng, 23, m, subsets), m, subsets)
        if seed % 2:
            inputs = _with_owners(inputs, rng)
        n_detections += _both(model, inputs, 300 + seed).sensor.shape[0]
    assert n_detections > 100  # the cycles are not empty


@pytest.mark.parametrize("faults", sorted(FAULTS))
@pytest.mark.parametrize("subsets", [False, True], ids=["all radars", "radar subsets"])
def test_compiled_pass_with_faults_is_bit_identical(faults: str, subsets: bool) -> None:
    model = RadarSensorModel(RadarConfig.from_dict(CONFIGS["small cap"]))
    settings = FaultSettings.from_dict(FAULTS[faults]).check_radars(model.n_sensors)
    m = model.n_sensors
    for seed in range(3):
        inputs = _inputs(_random_cycles(np.random.default_rng(seed), 17, m, subsets), m, subsets)
        _both(model, inputs, 400 + seed, settings)


def test_compiled_pass_on_empty_and_no_cycles() -> None:
    model = RadarSensorModel()
    empty = CycleInputs(
        points=np.zeros(0, complex),
        velocities=np.zeros(0, complex),
        labels=np.zeros(0, np.int8),
        point_cycle=np.zeros(0, np.intp),
        states=np.zeros((3, 3)),
        box_centre=np.zeros(0, complex),
        box_axis=np.zeros(0, complex),
        box_half=np.zeros((2, 0)),
        box_cycle=np.zeros(0, np.intp),
    )
    assert _both(model, empty, 0).counts.sum() > 0  # clutter only
    _both(model, replace(empty, states=np.zeros((0, 3))), 0)


@pytest.mark.parametrize("env_id", ["highway-fast-v0", "intersection-v2"])
def test_compiled_pass_on_highway_env_cycles(env_id: str) -> None:
    """The cycles a highway-env run asks for (asynchronous radars: one radar a cycle,
    traffic boxes owning their outline points, road-edge reflectors)."""
    env = gym.make(env_id).unwrapped
    env.reset(seed=3)
    scene = HighwayRadarScene()
    scene.reset(env, np.random.default_rng(0))
    requests = []
    for step in range(8):
        env.step(env.action_space.sample())
        sensors = np.array([step % scene.model.n_sensors], np.intp)
        requests.append(scene.capture(env, np.random.default_rng(0), 0.1 * step, sensors))
    requests.append(scene.capture(env, np.random.default_rng(0), 1.0))  # all radars
    inputs = __import__("radar_ego_env.highway.batched_scans", fromlist=["x"]).cycle_inputs(
        scene.static, requests
    )
    assert _both(scene.model, inputs, 5).sensor.shape[0] > 0
    env.close()


def test_kernel_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    assert RadarSensorModel().kernel == "numba"
    assert RadarSensorModel(kernel="numpy").kernel == "numpy"
    monkeypatch.setenv("RADAR_EGO_KERNEL", "numpy")
    assert RadarSensorModel().kernel == "numpy"
    with pytest.raises(ValueError, match="unknown kernel 'fast'"):
        RadarSensorModel(kernel="fast")


def test_compiled_draws_from_any_bit_generator() -> None:
    """The compiled draw loop takes numbers from the generator it is given (Philox here)."""
    model = RadarSensorModel()
    inputs = _inputs(_random_cycles(np.random.default_rng(2), 9, 4, True), 4, True)
    rng_ref, rng = (np.random.Generator(np.random.Philox(3)) for _ in range(2))
    reference = sample_flat(model.geometry, inputs, rng_ref, kernel="numpy")
    _assert_identical(reference, sample_flat(model.geometry, inputs, rng, kernel="numba"))
    np.testing.assert_array_equal(rng.random(8), rng_ref.random(8))  # the same state after


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 8, 9, 64, 257])
def test_the_kernels_merge_sort_orders_as_numpysstable_argsort(n: int) -> None:
    """The shuffle within each radar: the kernels' own merge sort (cheaper to compile than
    numba's ``np.argsort``) gives NumPy's stable order, ties in their input order."""
    from radar_ego_env.radar._compiled_arrays import stable_argsort

    rng = np.random.default_rng(n)
    for key in (rng.random(n), rng.integers(0, 3, n).astype(float), np.zeros(n)):
        padded = np.concatenate([key, rng.random(5)])  # only the first n are sorted
        order, scratch = np.full(n + 5, -1), np.full(n + 5, -1)
        stable_argsort(padded, n, order, scratch)
        np.testing.assert_array_equal(order[:n], np.argsort(key, kind="stable"))
        assert np.all(order[n:] == -1)


def test_a_large_noise_free_cycle_is_bit_identical() -> None:
    """5000 reflectors in view without noise: the draws have no noise rows (a kernel that
    read noise beyond its zero columns gave NaN velocities here)."""
    cycles = []
    for kernel in ("numpy", "numba"):
        rng = np.random.default_rng(9)
        model = RadarSensorModel(
            CONFIGS["noise-free"] | {"clutter_per_scan": 0.0, "max_detections": 5000}, kernel=kernel
        )
        points = model.random_points_in_view(5000, rng)
        cycle, _truth = model.sample_cycle(
            points, np.zeros_like(points), np.zeros(5000, int), [0.2, 10.0, 0.0], rng
        )
        cycles.append(cycle)
    assert len(cycles[1]) > 4000 and np.all(np.isfinite(cycles[1].radial_velocity))
    for name in ("sensor", "azimuth", "range", "radial_velocity"):
        np.testing.assert_array_equal(getattr(cycles[0], name), getattr(cycles[1], name))
