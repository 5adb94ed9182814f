"""Tests of the radar sensor model against closed forms and brute-force geometry."""

from __future__ import annotations

import math

import numpy as np
import pytest

from radar_ego_env.radar import (
    LABEL_CLUTTER,
    LABEL_MOVING,
    LABEL_STATIONARY,
    RadarConfig,
    RadarCycle,
    RadarMount,
    RadarSensorModel,
    default_mounts,
)

NOISE_FREE = {
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0.0,
    "detection_probability": 1.0,
    "max_detections": 100_000,
}


def _rigid_sensor_velocity(state, x, y):
    """Velocity of a vehicle point (rigid body, written out independently of the model)."""
    omega, vx, vy = state
    return vx - omega * y, vy + omega * x


def _reconstruct(cycle: RadarCycle) -> np.ndarray:
    mounts = np.array([[m.x, m.y, m.yaw] for m in default_mounts()])
    theta = mounts[cycle.sensor, 2] + cycle.azimuth
    return mounts[cycle.sensor, :2] + cycle.range[:, None] * np.stack(
        [np.cos(theta), np.sin(theta)], 1
    )


# --------------------------------------------------------------------------- config


def test_default_mounts_are_the_corners_of_the_car() -> None:
    mounts = default_mounts()
    expected = [(5.0, 1.0, 45.0), (5.0, -1.0, -45.0), (0.0, 1.0, 135.0), (0.0, -1.0, -135.0)]
    assert len(mounts) == 4
    for mount, (x, y, yaw_deg) in zip(mounts, expected, strict=True):
        assert isinstance(mount, RadarMount)
        assert (mount.x, mount.y) == (x, y)
        assert math.isclose(mount.yaw, math.radians(yaw_deg))


def test_default_config_lists_every_key_with_the_papers_noise() -> None:
    cfg = RadarConfig.default_config()
    for key in (
        "mounts",
        "fov",
        "max_range",
        "sigma_azimuth",
        "sigma_velocity",
        "sigma_range",
        "clutter_per_scan",
        "detection_probability",
        "max_detections",
        "reflector_spacing",
        "reflector_offset",
        "points_per_vehicle",
        "side_slip",
    ):
        assert key in cfg
    assert math.isclose(cfg["fov"], math.radians(40))
    assert math.isclose(cfg["sigma_azimuth"], math.radians(1))
    assert cfg["sigma_velocity"] == 0.1
    assert cfg["side_slip"] is None
    assert RadarConfig.from_dict(cfg) == RadarConfig()


def test_from_dict_merges_and_accepts_array_mounts() -> None:
    arr = np.array([[3.0, 0.5, 0.2], [1.0, -0.5, -2.0]])
    cfg = RadarConfig.from_dict({"mounts": arr, "sigma_velocity": 0.05})
    assert cfg.n_sensors == 2
    np.testing.assert_array_equal(cfg.mount_array, arr)
    assert cfg.sigma_velocity == 0.05
    assert cfg.max_range == RadarConfig().max_range
    assert RadarConfig.from_dict(None) == RadarConfig()


@pytest.mark.parametrize(
    ("bad", "match"),
    [
        ({"sigma_azmuth": 0.1}, "unknown radar config key"),
        ({"sigma_velocity": -0.1}, "sigma_velocity"),
        ({"sigma_azimuth": -1.0}, "sigma_azimuth"),
        ({"fov": 0.0}, "fov"),
        ({"fov": 4.0}, "fov"),
        ({"max_range": -5.0}, "max_range"),
        ({"min_range": 100.0}, "min_range"),
        ({"detection_probability": 1.5}, "detection_probability"),
        ({"detection_probability": 0.0}, "detection_probability"),
        ({"clutter_per_scan": -1}, "clutter_per_scan"),
        ({"max_detections": 0}, "max_detections"),
        ({"max_detections": 2.5}, "max_detections"),
        ({"mounts": []}, "mounts"),
        ({"mounts": np.zeros((2, 2))}, "mounts"),
        ({"mounts": [[0.0, 0.0, float("nan")]]}, "mounts"),
        ({"reflector_spacing": 0.0}, "reflector_spacing"),
        ({"points_per_vehicle": -1}, "points_per_vehicle"),
        ({"clutter_velocity_range": (3.0, 1.0)}, "clutter_velocity_range"),
        ({"sigma_range": "big"}, "sigma_range"),
        ({"occlusion": "yes"}, "occlusion"),
        ({"side_slip": 3}, "side_slip"),
        ({"side_slip": {"gian": 0.1}}, "unknown side_slip key"),
        ({"side_slip": {"gain": -0.1}}, "gain"),
        ({"side_slip": {"patches": [{"radius": 3}]}}, "center"),
    ],
)
def test_bad_config_raises_value_error(bad: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        RadarConfig.from_dict(bad)


def test_config_must_be_a_dict() -> None:
    with pytest.raises(ValueError, match="dict"):
        RadarConfig.from_dict([("fov", 1.0)])  # type: ignore[arg-type]


# --------------------------------------------------------------------------- Doppler


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noise_free_stationary_cycle_satisfies_the_doppler_equation(seed: int) -> None:
    rng = np.random.default_rng(seed)
    model = RadarSensorModel(NOISE_FREE)
    state = rng.normal(size=3) * np.array([0.5, 15.0, 2.0])
    points = model.random_points_in_view(300, rng)
    cycle, cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(300, int), state, rng
    )
    assert len(cycle) >= 300  # every point seen by at least its own radar
    mounts = cycle.mounts
    xj, yj = mounts[cycle.sensor, 0], mounts[cycle.sensor, 1]
    theta = mounts[cycle.sensor, 2] + cycle.azimuth
    omega, vx, vy = state
    # -v_D = omega (x_j sin - y_j cos) + vx cos + vy sin   (rigid body, stationary target)
    rhs = (
        omega * (xj * np.sin(theta) - yj * np.cos(theta)) + vx * np.cos(theta) + vy * np.sin(theta)
    )
    np.testing.assert_allclose(-cycle.radial_velocity, rhs, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(cycle_truth.ego_state, state)
    np.testing.assert_array_equal(cycle_truth.label, LABEL_STATIONARY)


def test_noise_free_moving_target_doppler_is_the_range_rate() -> None:
    rng = np.random.default_rng(5)
    model = RadarSensorModel(NOISE_FREE)
    state = np.array([0.2, 12.0, -0.3])
    points = model.random_points_in_view(200, rng)
    velocity = rng.normal(size=(200, 2)) * 10.0
    cycle, cycle_truth = model.sample_cycle(points, velocity, np.ones(200, int), state, rng)
    # Range rate by finite differences of the distance between the moving point and the
    # moving sensor (vehicle frame frozen at t: both velocities are over-ground).
    recon = _reconstruct(cycle)
    idx = np.argmin(np.linalg.norm(recon[:, None, :] - points[None, :, :], axis=2), axis=1)
    dt = 1e-6
    mounts = cycle.mounts[cycle.sensor]
    vsx, vsy = _rigid_sensor_velocity(state, mounts[:, 0], mounts[:, 1])
    p0 = points[idx] - mounts[:, :2]
    relative_velocity = velocity[idx] - np.stack([vsx, vsy], 1)
    p_plus, p_minus = p0 + dt * relative_velocity, p0 - dt * relative_velocity
    range_rate = (np.linalg.norm(p_plus, axis=1) - np.linalg.norm(p_minus, axis=1)) / (2 * dt)
    np.testing.assert_allclose(cycle.radial_velocity, range_rate, atol=1e-6)
    np.testing.assert_array_equal(cycle_truth.label, LABEL_MOVING)


def test_positions_and_ranges_are_exact_without_noise() -> None:
    rng = np.random.default_rng(3)
    model = RadarSensorModel(NOISE_FREE)
    points = model.random_points_in_view(150, rng)
    cycle, _cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(150, int), [0, 5, 0], rng
    )
    recon = cycle.positions()
    nearest = np.min(np.linalg.norm(recon[:, None, :] - points[None, :, :], axis=2), axis=1)
    assert nearest.max() < 1e-9
    assert np.all(np.abs(cycle.azimuth) <= model.config.fov + 1e-12)


# --------------------------------------------------------------------------- geometry


def test_field_of_view_and_range_select_exactly_the_visible_pairs() -> None:
    rng = np.random.default_rng(11)
    cfg = RadarConfig.from_dict(NOISE_FREE | {"max_range": 30.0, "min_range": 2.0})
    model = RadarSensorModel(cfg)
    points = rng.uniform(-40, 45, size=(600, 2))
    cycle, _cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(600, int), [0, 1, 0], rng
    )
    expected = 0
    for mount in cfg.mounts:
        rel = points - (mount.x, mount.y)
        dist = np.hypot(rel[:, 0], rel[:, 1])
        az = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - mount.yaw)))
        expected += int(np.sum((np.abs(az) <= cfg.fov) & (dist <= 30.0) & (dist >= 2.0)))
    assert len(cycle) == expected
    assert np.all(cycle.range <= 30.0 + 1e-12)
    assert np.all(cycle.range >= 2.0 - 1e-12)
    assert np.all(np.abs(cycle.azimuth) <= cfg.fov + 1e-12)
    # A point straight ahead of the car is outside every +-40 deg corner field of view.
    ahead, _ahead_truth = model.sample_cycle([[30.0, 0.0]], [[0.0, 0.0]], [0], [0, 1, 0], rng)
    assert len(ahead) == 0


def _box(cx, cy, length, width, heading):
    c, s = math.cos(heading), math.sin(heading)
    local = np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5], [0.5, -0.5]]) * (length, width)
    return local @ np.array([[c, s], [-s, c]]) + (cx, cy)


def _depth_into_boxes(start, end, boxes, step=5e-3):
    """Deepest (m) any sample of the segment gets inside each box; negative: the segment
    stays at least that far outside it. Samples every ``step`` m along the segment."""
    n = int(np.ceil(np.linalg.norm(end - start) / step)) + 1
    pts = start + np.linspace(0.0, 1.0, n)[:, None] * (end - start)
    depth = np.empty(len(boxes))
    for j, box in enumerate(boxes):
        o, ea, eb = box[0], box[1] - box[0], box[3] - box[0]
        la, lb = np.linalg.norm(ea), np.linalg.norm(eb)
        u = (pts - o) @ ea / la
        v = (pts - o) @ eb / lb
        depth[j] = np.max(np.minimum(np.minimum(u, la - u), np.minimum(v, lb - v)))
    return depth


def test_occlusion_of_sample_cycle_matches_brute_force_sampling() -> None:
    """The visibility the model applies (not a helper) against sampled lines of sight.

    Every (radar, point) pair in view is decided by the oracle unless its line of sight
    comes within 1 cm of a box's outline without going 1 cm deep (a graze either way).
    """
    rng = np.random.default_rng(2)
    boxes = np.array(
        [_box(*rng.uniform(-25, 25, 2), 5.0, 2.0, rng.uniform(-3, 3)) for _ in range(8)]
    )
    points = rng.uniform(-30, 30, size=(400, 2))
    cfg = RadarConfig.from_dict(NOISE_FREE | {"max_range": 60.0})
    model = RadarSensorModel(cfg)
    cycle, _cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(400, int), [0, 1, 0], rng, boxes
    )
    seen = set()
    for sensor, position in zip(cycle.sensor, _reconstruct(cycle), strict=True):
        (index,) = np.flatnonzero(np.linalg.norm(points - position, axis=1) < 1e-6)
        seen.add((int(sensor), int(index)))
    assert len(seen) == len(cycle)  # every detection is one (radar, point) pair
    decided = hidden = grazing = 0
    for m, mount in enumerate(cfg.mounts):
        origin = np.array([mount.x, mount.y])
        rel = points - origin
        dist = np.hypot(rel[:, 0], rel[:, 1])
        az = np.angle(np.exp(1j * (np.arctan2(rel[:, 1], rel[:, 0]) - mount.yaw)))
        in_view = (np.abs(az) <= cfg.fov) & (dist <= cfg.max_range) & (dist >= cfg.min_range)
        assert not any((m, i) in seen for i in np.flatnonzero(~in_view))
        for i in np.flatnonzero(in_view):
            # Lines of sight stop 1 cm short of the point (a point on a near face is seen).
            end = points[i] - 0.01 * rel[i] / dist[i]
            depth = _depth_into_boxes(origin, end, boxes).max()
            if abs(depth) < 0.01:
                grazing += 1
                continue
            decided += 1
            hidden += bool(depth > 0)
            assert ((m, int(i)) in seen) == (depth < 0), (m, i, depth)
    assert 0 < hidden < decided and grazing < 0.02 * decided


def test_occlusion_hides_points_behind_a_box_but_not_its_near_face() -> None:
    model = RadarSensorModel(NOISE_FREE)
    fl = model.config.mounts[0]  # front-left radar, boresight +45 deg
    direction = np.array([math.cos(fl.yaw), math.sin(fl.yaw)])
    centre = np.array([fl.x, fl.y]) + 20.0 * direction
    box = _box(*centre, 4.0, 4.0, fl.yaw)  # square facing the radar
    near_face = np.array([fl.x, fl.y]) + 18.0 * direction
    far_face = np.array([fl.x, fl.y]) + 22.0 * direction
    behind = np.array([fl.x, fl.y]) + 40.0 * direction
    beside = np.array([fl.x, fl.y]) + 40.0 * np.array(
        [math.cos(fl.yaw + 0.3), math.sin(fl.yaw + 0.3)]
    )
    points = np.array([near_face, far_face, behind, beside])
    rng = np.random.default_rng(0)
    cycle, _cycle_truth = model.sample_cycle(
        points, np.zeros((4, 2)), np.zeros(4, int), [0, 1, 0], rng, [box]
    )
    seen = {tuple(np.round(p, 6)) for p in cycle.positions()}
    assert tuple(np.round(near_face, 6)) in seen
    assert tuple(np.round(beside, 6)) in seen
    assert tuple(np.round(far_face, 6)) not in seen
    assert tuple(np.round(behind, 6)) not in seen
    # Without occlusion all four are seen by the front-left radar.
    free = RadarSensorModel(NOISE_FREE | {"occlusion": False})
    all_seen, _all_seen_truth = free.sample_cycle(
        points, np.zeros((4, 2)), np.zeros(4, int), [0, 1, 0], rng, [box]
    )
    assert np.sum(all_seen.sensor == 0) == 4
    # A point inside its owner box (owner given) is not hidden by that box.
    inside, _inside_truth = model.sample_cycle(
        [centre], [[0.0, 0.0]], [0], [0, 1, 0], rng, [box], point_owner=np.array([0])
    )
    assert len(inside) == 1
    hidden, _hidden_truth = model.sample_cycle([centre], [[0.0, 0.0]], [0], [0, 1, 0], rng, [box])
    assert len(hidden) == 0


# --------------------------------------------------------------------------- statistics


def test_noise_has_the_configured_standard_deviations() -> None:
    rng = np.random.default_rng(7)
    sigma = {"sigma_azimuth": math.radians(1.0), "sigma_velocity": 0.1, "sigma_range": 0.2}
    noisy = RadarSensorModel(NOISE_FREE | sigma)
    clean = RadarSensorModel(NOISE_FREE)
    point = np.array([[20.0, 25.0]])  # seen by the front-left radar only
    state = np.array([0.1, 10.0, 0.0])
    truth, _ = clean.sample_cycle(point, [[0, 0]], [0], state, rng)
    az, vr, rg = [], [], []
    for _ in range(4000):
        c, _c_truth = noisy.sample_cycle(point, [[0, 0]], [0], state, rng)
        az.append(c.azimuth[0])
        vr.append(c.radial_velocity[0])
        rg.append(c.range[0])
    for values, true, s in (
        (az, truth.azimuth[0], sigma["sigma_azimuth"]),
        (vr, truth.radial_velocity[0], sigma["sigma_velocity"]),
        (rg, truth.range[0], sigma["sigma_range"]),
    ):
        err = np.asarray(values) - true
        assert abs(err.mean()) < 4 * s / math.sqrt(len(err))
        assert abs(err.std() / s - 1.0) < 0.05


def test_clutter_count_labels_and_support() -> None:
    rng = np.random.default_rng(9)
    model = RadarSensorModel(NOISE_FREE | {"clutter_per_scan": 6.0})
    state = np.array([0.2, 10.0, 0.0])
    counts = []
    for _ in range(1500):
        c, c_truth = model.sample_cycle(
            np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, int), state, rng
        )
        assert np.all(c_truth.label == LABEL_CLUTTER)
        assert np.all(np.abs(c.azimuth) <= model.config.fov)
        assert np.all((c.range >= model.config.min_range) & (c.range <= model.config.max_range))
        low, high = model.clutter_velocity_range(state)
        assert np.all((c.radial_velocity >= low) & (c.radial_velocity <= high))
        counts.append(len(c))
    counts = np.asarray(counts)
    # Poisson: mean = variance = 6.
    assert abs(counts.mean() - 6.0) < 4 * math.sqrt(6.0 / len(counts))
    assert abs(counts.var() / 6.0 - 1.0) < 0.15
    # The paper's clutter velocity range: the span of stationary Doppler over the FOVs.
    low, high = model.clutter_velocity_range(state)
    points = model.random_points_in_view(5000, rng)
    clean, _clean_truth = RadarSensorModel(NOISE_FREE).sample_cycle(
        points, np.zeros_like(points), np.zeros(5000, int), state, rng
    )
    assert low <= clean.radial_velocity.min() + 1e-9 and clean.radial_velocity.max() <= high + 1e-9
    assert clean.radial_velocity.min() - low < 0.05 and high - clean.radial_velocity.max() < 0.05


def test_detection_probability_and_cap() -> None:
    rng = np.random.default_rng(4)
    model = RadarSensorModel(NOISE_FREE | {"detection_probability": 0.7})
    points = model.random_points_in_view(20000, rng, min_range=5.0)
    exact, _exact_truth = RadarSensorModel(NOISE_FREE).sample_cycle(
        points, np.zeros_like(points), np.zeros(20000, int), [0, 1, 0], rng
    )
    cycle, _cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(20000, int), [0, 1, 0], rng
    )
    ratio = len(cycle) / len(exact)
    assert abs(ratio - 0.7) < 4 * math.sqrt(0.7 * 0.3 / len(exact))
    capped = RadarSensorModel(NOISE_FREE | {"max_detections": 10, "clutter_per_scan": 3.0})
    c, _c_truth = capped.sample_cycle(
        points[:500], np.zeros((500, 2)), np.zeros(500, int), [0, 1, 0], rng
    )
    assert np.all(np.bincount(c.sensor, minlength=4) == 10)
    assert np.all(np.diff(c.sensor) >= 0)  # grouped by radar


def test_same_seed_gives_the_same_cycle() -> None:
    model = RadarSensorModel()
    points = model.random_points_in_view(100, np.random.default_rng(0))
    args = (points, np.zeros_like(points), np.zeros(100, int), [0.1, 10.0, 0.2])
    a, a_truth = model.sample_cycle(*args, rng=np.random.default_rng(42))
    b, b_truth = model.sample_cycle(*args, rng=np.random.default_rng(42))
    c, _c_truth = model.sample_cycle(*args, rng=np.random.default_rng(43))
    for key, value in a.to_dict().items():
        np.testing.assert_array_equal(value, b.to_dict()[key])
    np.testing.assert_array_equal(a_truth.label, b_truth.label)
    assert len(a) != len(c) or not np.array_equal(a.azimuth, c.azimuth)


def test_cycle_is_immutable_and_exports_info_arrays() -> None:
    model = RadarSensorModel()
    rng = np.random.default_rng(0)
    points = model.random_points_in_view(50, rng)
    cycle, cycle_truth = model.sample_cycle(
        points, np.zeros_like(points), np.zeros(50, int), [0, 9, 0], rng
    )
    d = cycle.to_dict()
    assert set(d) >= {"sensor", "azimuth", "range", "radial_velocity", "mounts"}
    assert not set(d) & {"label", "ego_state"}  # the truth is a separate object
    assert d["mounts"].shape == (4, 3)
    assert cycle_truth.label.dtype == np.int8 and len(cycle_truth) == len(cycle)
    assert len(cycle) == d["azimuth"].shape[0]
    with pytest.raises(ValueError):
        d["azimuth"][0] = 1.0  # read-only
    with pytest.raises(ValueError):
        cycle_truth.label[0] = 1  # read-only
    assert "RadarCycle(time=" in repr(cycle)
    empty = RadarCycle.empty(model.mounts)
    assert len(empty) == 0


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points_xy": np.zeros((3, 3))}, "points_xy"),
        ({"points_velocity": np.zeros((2, 2))}, "points_velocity"),
        ({"labels": np.full(3, 2)}, "labels"),
        ({"ego_state": [1.0, 2.0]}, "ego_state"),
        ({"points_xy": np.full((3, 2), np.nan)}, "finite"),
        ({"occluders": np.zeros((1, 3, 2))}, "occluders"),
        ({"point_owner": np.array([0, 0, 5])}, "point_owner"),
        ({"rng": 3}, "rng"),
    ],
)
def test_sample_cycle_rejects_bad_input(kwargs: dict, match: str) -> None:
    args = {
        "points_xy": np.ones((3, 2)),
        "points_velocity": np.zeros((3, 2)),
        "labels": np.zeros(3, int),
        "ego_state": [0.0, 1.0, 0.0],
        "rng": np.random.default_rng(0),
        "occluders": None,
        "point_owner": None,
    }
    if "point_owner" in kwargs:
        args["occluders"] = np.array([_box(10, 10, 2, 2, 0)])
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        RadarSensorModel().sample_cycle(**args)


def test_clutter_velocity_spans_the_cycles_stationary_doppler() -> None:
    """The paper: clutter radial velocity random within the stationary targets' range."""
    rng = np.random.default_rng(12)
    state = np.array([0.3, 12.0, 0.0])
    clean = RadarSensorModel(NOISE_FREE)
    cluttered = RadarSensorModel(NOISE_FREE | {"clutter_per_scan": 400.0})
    points = clean.random_points_in_view(30, rng)
    labels = np.zeros(30, int)
    truth, _ = clean.sample_cycle(points, np.zeros_like(points), labels, state, rng)
    low, high = truth.radial_velocity.min(), truth.radial_velocity.max()
    assert high - low > 1.0
    cycle, cycle_truth = cluttered.sample_cycle(points, np.zeros_like(points), labels, state, rng)
    clutter = cycle.radial_velocity[cycle_truth.label == LABEL_CLUTTER]
    assert clutter.size > 300
    assert clutter.min() >= low - 1e-12 and clutter.max() <= high + 1e-12
    # Uniform over the span: both ends are reached.
    assert clutter.min() - low < 0.1 * (high - low)
    assert high - clutter.max() < 0.1 * (high - low)
    fixed = RadarSensorModel(
        NOISE_FREE | {"clutter_per_scan": 50.0, "clutter_velocity_range": (5, 6)}
    )
    c, c_truth = fixed.sample_cycle(points, np.zeros_like(points), labels, state, rng)
    v = c.radial_velocity[c_truth.label == LABEL_CLUTTER]
    assert v.size and np.all((v >= 5) & (v <= 6))
