"""Tests of the highway-env radar scene: truth, Doppler, geometry, road edges, side slip."""

from __future__ import annotations

import math

import gymnasium as gym
import highway_env  # noqa: F401  (registers the highway-env ids)
import numpy as np
import pytest
from gymnasium.error import DependencyNotInstalled
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.dynamics import BicycleVehicle
from highway_env.vehicle.kinematics import Vehicle

from radar_ego_env.envs import base_env_ids
from radar_ego_env.highway import (
    HighwayRadarScene,
    SideSlip,
    ego_motion_state,
    rear_axle_pose,
)
from radar_ego_env.radar import LABEL_MOVING, LABEL_STATIONARY, RadarConfig

NOISE_FREE = {
    "sigma_azimuth": 0.0,
    "sigma_velocity": 0.0,
    "sigma_range": 0.0,
    "clutter_per_scan": 0.0,
    "detection_probability": 1.0,
    "max_detections": 100_000,
}

SCENARIOS = list(base_env_ids())


def _make(env_id: str, seed: int = 0, **config):
    try:
        env = gym.make(env_id, config=config) if config else gym.make(env_id)
    except DependencyNotInstalled as err:  # a scenario whose extra is not installed
        pytest.skip(str(err))
    env.reset(seed=seed)
    return env


def _body_velocity_from_poses(pose0: np.ndarray, pose1: np.ndarray, dt: float) -> np.ndarray:
    """(yaw_rate, vx, vy) of the rear axle by finite differences of ISO world poses."""
    yaw = pose0[2]
    dx, dy = (pose1[:2] - pose0[:2]) / dt
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([(pose1[2] - pose0[2]) / dt, c * dx + s * dy, -s * dx + c * dy])


def _road() -> Road:
    return Road(RoadNetwork.straight_road_network(3), np_random=np.random.RandomState(0))


# --------------------------------------------------------------------------- ego truth


@pytest.mark.parametrize("steering", [0.0, 0.15, -0.3])
def test_kinematic_truth_matches_finite_differences_of_the_rear_axle(steering: float) -> None:
    vehicle = Vehicle(_road(), [30.0, 4.0], heading=0.4, speed=14.0)
    vehicle.act({"steering": steering, "acceleration": 1.5})
    dt = 1e-5
    for _ in range(3):
        truth = ego_motion_state(vehicle)
        pose0 = rear_axle_pose(vehicle)
        vehicle.step(dt)
        fd = _body_velocity_from_poses(pose0, rear_axle_pose(vehicle), dt)
        np.testing.assert_allclose(truth, fd, atol=1e-3)
        assert truth[2] == pytest.approx(0.0, abs=1e-12)  # Ackermann: no slip at rear axle
    if steering:
        assert abs(truth[0]) > 0.1
        # highway-env's heading turns toward +y_hw (drawn downward): ISO yaw rate has the
        # opposite sign of the steering angle.
        assert np.sign(truth[0]) == -np.sign(steering)


def test_bicycle_truth_matches_finite_differences_of_the_rear_axle() -> None:
    vehicle = BicycleVehicle(_road(), [30.0, 4.0], heading=-0.2, speed=12.0)
    vehicle.lateral_speed = 0.8
    vehicle.yaw_rate = 0.3
    vehicle.act({"steering": 0.1, "acceleration": 0.5})
    dt = 1e-5
    truth = ego_motion_state(vehicle)
    pose0 = rear_axle_pose(vehicle)
    vehicle.step(dt)
    fd = _body_velocity_from_poses(pose0, rear_axle_pose(vehicle), dt)
    np.testing.assert_allclose(truth, fd, atol=1e-3)
    assert abs(truth[2]) > 0.01  # the dynamic model slips at the rear axle


@pytest.mark.parametrize("env_id", ["highway-fast-v0", "racetrack-v1"])
def test_env_ego_truth_matches_finite_differences(env_id: str) -> None:
    env = _make(env_id)
    env.action_space.seed(0)
    for _ in range(3):
        env.step(env.action_space.sample())
    ego = env.unwrapped.vehicle
    assert not ego.crashed  # a crash displaces the car by its impact, not by its velocity
    truth = ego_motion_state(ego)
    pose0 = rear_axle_pose(ego)
    ego.step(1e-5)
    fd = _body_velocity_from_poses(pose0, rear_axle_pose(ego), 1e-5)
    np.testing.assert_allclose(truth, fd, atol=1e-3)


@pytest.mark.parametrize("vehicle_class", [Vehicle, BicycleVehicle])
def test_side_slip_moves_the_ego_and_enters_the_truth(vehicle_class: type) -> None:
    slip = SideSlip({"gain": 0.2, "max_lateral_speed": 5.0})
    vehicle = vehicle_class(_road(), [30.0, 4.0], heading=0.1, speed=10.0)
    reference = vehicle_class(_road(), [30.0, 4.0], heading=0.1, speed=10.0)
    for v in (vehicle, reference):
        v.act({"steering": 0.2, "acceleration": 0.0})
    slip.reset(None, vehicle, np.random.default_rng(0))
    dt = 1e-4
    for _ in range(200):  # let the bicycle's yaw rate build up
        vehicle.step(dt)
        slip.apply(vehicle, dt)
        reference.step(dt)
    truth = ego_motion_state(vehicle, slip.lateral_speed_of(vehicle))
    no_slip = ego_motion_state(reference)
    expected_vy = -0.2 * truth[0] * truth[1]
    assert slip.lateral_speed_of(vehicle) == pytest.approx(expected_vy, rel=1e-9)
    assert abs(expected_vy) > 0.05
    np.testing.assert_allclose(truth[2] - no_slip[2], expected_vy, atol=2e-3)
    pose0 = rear_axle_pose(vehicle)
    vehicle.step(1e-5)
    slip.apply(vehicle, 1e-5)
    fd = _body_velocity_from_poses(pose0, rear_axle_pose(vehicle), 1e-5)
    np.testing.assert_allclose(truth, fd, atol=1e-3)
    # The ego really left the no-slip path, sideways.
    assert np.linalg.norm(vehicle.position - reference.position) > 1e-3


def test_crashed_vehicle_truth_has_no_steering() -> None:
    vehicle = Vehicle(_road(), [30.0, 4.0], heading=0.0, speed=10.0)
    vehicle.act({"steering": 0.3, "acceleration": 0.0})
    vehicle.crashed = True
    truth = ego_motion_state(vehicle)
    pose0 = rear_axle_pose(vehicle)
    vehicle.step(1e-5)
    np.testing.assert_allclose(
        truth, _body_velocity_from_poses(pose0, rear_axle_pose(vehicle), 1e-5), atol=1e-3
    )
    assert truth[0] == 0.0


def test_side_slip_is_off_by_default_and_patches_raise_the_gain() -> None:
    scene = HighwayRadarScene()
    assert not scene.side_slip.enabled
    env = _make("racetrack-v1")
    scene.reset(env.unwrapped, np.random.default_rng(0))
    before = env.unwrapped.vehicle.position.copy()
    scene.apply_side_slip(env.unwrapped, 0.1)
    np.testing.assert_array_equal(env.unwrapped.vehicle.position, before)
    slip = SideSlip(
        {"gain": 0.0, "patches": [{"center": (10.0, 20.0), "radius": 5.0, "gain": 0.3}]}
    )
    assert slip.gain_at(np.array([12.0, 21.0])) == 0.3
    assert slip.gain_at(np.array([30.0, 21.0])) == 0.0
    random_patches = SideSlip({"random_patches": 4, "patch_radius": 7.0})
    random_patches.reset(env.unwrapped.road, env.unwrapped.vehicle, np.random.default_rng(1))
    assert random_patches.patches.shape == (4, 4)
    assert np.all(random_patches.patches[:, 2] == 7.0)


# --------------------------------------------------------------------------- the scene


def _iso_world(pose: np.ndarray, body_xy: np.ndarray) -> np.ndarray:
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return pose[:2] + body_xy @ np.array([[c, s], [-s, c]])


def test_scene_doppler_of_stationary_and_moving_targets() -> None:
    env = _make("highway-v0", seed=3)
    for _ in range(2):
        env.step(0)  # lane change: non-zero steering
    u = env.unwrapped
    scene = HighwayRadarScene(NOISE_FREE)
    rng = np.random.default_rng(0)
    scene.reset(u, rng)
    cycle, cycle_truth = scene.scan(u, rng)
    stationary = cycle_truth.label == LABEL_STATIONARY
    moving = cycle_truth.label == LABEL_MOVING
    assert stationary.sum() > 20 and moving.sum() > 3
    # Stationary: the Doppler equation of the reported truth, exactly.
    omega, vx, vy = cycle_truth.ego_state
    m = cycle.mounts[cycle.sensor]
    theta = m[:, 2] + cycle.azimuth
    rhs = (
        omega * (m[:, 0] * np.sin(theta) - m[:, 1] * np.cos(theta))
        + vx * np.cos(theta)
        + vy * np.sin(theta)
    )
    np.testing.assert_allclose(-cycle.radial_velocity[stationary], rhs[stationary], atol=1e-9)
    # Moving: the range rate of the reflecting body point, by central finite differences of
    # highway-env's own integration of both vehicles (ego and target).
    ego = u.vehicle
    pose = rear_axle_pose(ego)
    world_iso = _iso_world(pose, cycle.positions()[moving])
    sensors_iso = _iso_world(pose, m[moving, :2])
    others = [v for v in u.road.vehicles if v is not ego]
    centres = np.array([[v.position[0], -v.position[1]] for v in others])
    owner = np.argmin(np.linalg.norm(world_iso[:, None] - centres[None], axis=2), axis=1)
    targets = [others[i] for i in owner]

    def body_coordinates(vehicle, point_iso):
        yaw = -vehicle.heading
        d = point_iso - (vehicle.position[0], -vehicle.position[1])
        return np.array(
            [
                math.cos(yaw) * d[0] + math.sin(yaw) * d[1],
                -math.sin(yaw) * d[0] + math.cos(yaw) * d[1],
            ]
        )

    def world_of(vehicle, body):
        yaw = -vehicle.heading
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([vehicle.position[0], -vehicle.position[1]]) + np.array(
            [c * body[0] - s * body[1], s * body[0] + c * body[1]]
        )

    target_body = [body_coordinates(t, p) for t, p in zip(targets, world_iso, strict=True)]
    mount_body = m[moving, :2] - (2.5, 0.0)  # relative to the ego's body centre
    sensor_body = [
        body_coordinates(ego, _iso_world(pose, mb + np.array([2.5, 0.0]))) for mb in mount_body
    ]
    np.testing.assert_allclose([world_of(ego, b) for b in sensor_body], sensors_iso, atol=1e-9)

    import copy

    dt = 1e-5
    ranges = []
    for sign in (+1.0, -1.0):
        vehicles = copy.deepcopy([ego, *others])  # deep copies share one copied road
        ego_c, others_c = vehicles[0], vehicles[1:]
        for v in vehicles:
            v.step(sign * dt)
        targets_c = [others_c[i] for i in owner]
        ranges.append(
            [
                np.linalg.norm(world_of(t, tb) - world_of(ego_c, sb))
                for t, tb, sb in zip(targets_c, target_body, sensor_body, strict=True)
            ]
        )
    range_rate = (np.array(ranges[0]) - np.array(ranges[1])) / (2 * dt)
    np.testing.assert_allclose(cycle.radial_velocity[moving], range_rate, atol=2e-3)


def test_scene_respects_field_of_view_range_and_occlusion() -> None:
    env = _make("highway-v0", seed=1)
    env.step(1)
    u = env.unwrapped
    cfg = NOISE_FREE | {"max_range": 60.0}
    scene = HighwayRadarScene(cfg)
    rng = np.random.default_rng(0)
    scene.reset(u, rng)
    cycle, _cycle_truth = scene.scan(u, rng)
    assert np.all(np.abs(cycle.azimuth) <= RadarConfig().fov + 1e-12)
    assert np.all(cycle.range <= 60.0 + 1e-12)
    # Independent occlusion check: sample each line of sight and test it against every
    # other vehicle's polygon (highway-env's own corners).
    pose = rear_axle_pose(u.vehicle)
    m = cycle.mounts[cycle.sensor]
    ends = _iso_world(pose, cycle.positions())
    starts = _iso_world(pose, m[:, :2])

    def blocked(starts, ends):
        polys = [v.polygon()[:4] * (1, -1) for v in u.road.vehicles if v is not u.vehicle]
        t = np.linspace(0.0, 1.0, 400)[:, None]
        out = np.zeros(len(starts), bool)
        for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
            pts = a + t * (b - a)
            pts = pts[np.linalg.norm(pts - b, axis=1) > 0.05]  # not the reflecting face
            for poly in polys:
                o, ea, eb = poly[0], poly[1] - poly[0], poly[3] - poly[0]
                p = (pts - o) @ ea / (ea @ ea)
                q = (pts - o) @ eb / (eb @ eb)
                if np.any((p > 0.01) & (p < 0.99) & (q > 0.01) & (q < 0.99)):
                    out[i] = True
        return out

    assert not blocked(starts, ends).any()
    # Without occlusion the same scene has detections whose line of sight is blocked.
    free = HighwayRadarScene(cfg | {"occlusion": False})
    free.reset(u, np.random.default_rng(0))
    c2, _c2_truth = free.scan(u, np.random.default_rng(0))
    assert len(c2) > len(cycle)
    hidden = blocked(_iso_world(pose, c2.mounts[c2.sensor, :2]), _iso_world(pose, c2.positions()))
    assert hidden.sum() >= len(c2) - len(cycle) - 2


@pytest.mark.parametrize("env_id", SCENARIOS)
def test_reflectors_line_the_road_edges_of_every_scenario(env_id: str) -> None:
    env = _make(env_id)
    u = env.unwrapped
    cfg = RadarConfig.from_dict({"reflector_offset": 1.0, "reflector_jitter": 0.3})
    scene = HighwayRadarScene(cfg)
    rng = np.random.default_rng(0)
    scene.reset(u, rng)
    # At least the outer side of the longest lane is lined, one post per spacing.
    longest = max(lane.length for lane in u.road.network.lanes_list())
    assert scene.reflectors.shape[0] >= longest / cfg.reflector_spacing - 1
    assert not any(o.__class__.__name__ == "Reflector" for o in u.road.objects)
    lanes = u.road.network.lanes_list()
    obstacle_boxes = scene.obstacle_boxes
    for p in scene.reflectors[:: max(1, scene.reflectors.shape[0] // 300)]:
        # Off every lane (highway-env's own lane coordinates) ...
        gaps = []
        for lane in lanes:
            s, lat = lane.local_coordinates(p)
            if 0.0 <= s <= lane.length:
                gaps.append(abs(lat) - lane.width_at(s) / 2.0)
        on_obstacle = any(
            np.min(np.linalg.norm(box - p, axis=1))
            < np.max(np.linalg.norm(box - box.mean(0), axis=1)) + 0.1
            for box in obstacle_boxes
        )
        if on_obstacle:
            continue
        assert gaps, f"{env_id}: reflector {p} beside no lane"
        # (1 mm: the local coordinates of highway-env's PolyLane are piecewise linear)
        assert min(gaps) >= 0.5 - 1e-3
        # ... and about reflector_offset beyond the edge of the lane it lines.
        assert min(gaps) <= 1.0 + 0.3 + 1e-3
    # The radars see the edges from the first cycle on.
    _cycle, cycle_truth = scene.scan(u, rng)
    assert np.sum(cycle_truth.label == LABEL_STATIONARY) > 5


def test_static_obstacles_are_reflectors_and_occluders() -> None:
    env = _make("merge-v1")
    u = env.unwrapped
    scene = HighwayRadarScene()
    scene.reset(u, np.random.default_rng(0))
    (obstacle,) = [o for o in u.road.objects if o.__class__.__name__ == "Obstacle"]
    assert scene.obstacle_boxes.shape == (1, 4, 2)
    d = np.linalg.norm(scene.reflectors - obstacle.position, axis=1)
    assert np.sum(d < 1.5) >= 4
    parking = _make("parking-v0")
    scene.reset(parking.unwrapped, np.random.default_rng(0))
    assert scene.obstacle_boxes.shape[0] == 4  # the walls
    assert len(scene.scan(parking.unwrapped, np.random.default_rng(0)).cycle) > 0


def test_scene_is_deterministic_and_leaves_the_traffic_alone() -> None:
    def rollout(with_radar: bool):
        env = _make("highway-fast-v0", seed=7)
        u = env.unwrapped
        scene = HighwayRadarScene()
        rng = np.random.default_rng(123)
        scene.reset(u, rng)
        cycles = []
        for _ in range(4):
            env.step(1)
            if with_radar:
                cycles.append(scene.scan(u, rng).cycle)
        return np.array([v.position for v in u.road.vehicles]), scene.reflectors, cycles

    pos_a, refl_a, cyc_a = rollout(True)
    pos_b, refl_b, cyc_b = rollout(True)
    pos_c, _, _ = rollout(False)
    np.testing.assert_array_equal(pos_a, pos_c)  # traffic unchanged by the radar
    np.testing.assert_array_equal(pos_a, pos_b)
    np.testing.assert_array_equal(refl_a, refl_b)
    for a, b in zip(cyc_a, cyc_b, strict=True):
        for key, value in a.to_dict().items():
            np.testing.assert_array_equal(value, b.to_dict()[key])


def test_traffic_outline_points_face_the_radar() -> None:
    """A car alongside the ego shows its near side, never its far side."""
    env = _make("highway-v0", seed=0, vehicles_count=1)
    u = env.unwrapped
    ego = u.vehicle
    other = next(v for v in u.road.vehicles if v is not ego)
    # Put the other car 12 m ahead and 5 m to the left (ISO) of the ego, parallel.
    h = ego.heading
    forward = np.array([math.cos(h), math.sin(h)])
    iso_left = np.array([math.sin(h), -math.cos(h)])  # in highway-env's axes (y down)
    other.position = ego.position + 12.0 * forward + 5.0 * iso_left
    other.heading = h
    u.road.vehicles = [ego, other]
    centre = np.array([other.position[0], -other.position[1]])
    yaw = -other.heading
    pose = rear_axle_pose(ego)

    def car_points(config: dict) -> tuple[np.ndarray, np.ndarray]:
        """(lateral, longitudinal) m of the other car's detections in its own frame."""
        scene = HighwayRadarScene(config)
        scene.reset(u, np.random.default_rng(0))
        cycle, cycle_truth = scene.scan(u, np.random.default_rng(0))
        pts = _iso_world(pose, cycle.positions()[cycle_truth.label == LABEL_MOVING]) - centre
        lateral = -pts[:, 0] * math.sin(yaw) + pts[:, 1] * math.cos(yaw)
        return lateral, pts[:, 0] * math.cos(yaw) + pts[:, 1] * math.sin(yaw)

    facing = NOISE_FREE | {"points_per_vehicle": 16, "max_range": 40.0}
    lateral, longitudinal = car_points(facing)
    assert lateral.size >= 2
    # The ego is behind and to the right (ISO) of the other car: only its right side
    # (lateral -1 m) and its rear face (longitudinal -2.5 m) can be seen.
    right_side = np.isclose(lateral, -1.0)
    rear_face = np.isclose(longitudinal, -2.5)
    assert np.all(right_side | rear_face)
    assert right_side.any() and rear_face.any()
    # The far side is hidden by the car's own box: without occlusion it is detected too.
    lateral, longitudinal = car_points(facing | {"occlusion": False})
    assert np.any(np.isclose(lateral, 1.0)) and np.any(np.isclose(longitudinal, 2.5))


def test_side_slip_separates_2dof_and_3dof_estimates() -> None:
    """The paper's icy corner: with side slip only the 3-DOF model fits the Doppler."""
    from types import SimpleNamespace

    from radar_ego_env.estimation import EgoMotionEstimator

    errors = {}
    for slip in (None, {"gain": 0.1}):
        road = _road()
        vehicle = Vehicle(road, [30.0, 4.0], heading=0.0, speed=10.0)
        vehicle.act({"steering": 0.12, "acceleration": 0.0})
        road.vehicles = [vehicle]
        env = SimpleNamespace(road=road, vehicle=vehicle)
        scene = HighwayRadarScene(NOISE_FREE | {"side_slip": slip, "max_range": 100.0})
        rng = np.random.default_rng(0)
        scene.reset(env, rng)
        for _ in range(10):
            vehicle.step(0.05)
            scene.apply_side_slip(env, 0.05)
        cycle, cycle_truth = scene.scan(env, rng)
        assert len(cycle) > 20
        for dof in (2, 3):
            est = EgoMotionEstimator(
                cycle.mounts, dof=dof, solver="lsq", outlier_rejection=False, seed=0
            )
            result = est.estimate(
                sensor=cycle.sensor, azimuth=cycle.azimuth, radial_velocity=cycle.radial_velocity
            )
            errors[(slip is not None, dof)] = np.abs(result.state - cycle_truth.ego_state)
        if slip is not None:
            assert abs(cycle_truth.ego_state[2]) > 0.05  # vy from the slip
    for dof in (2, 3):
        assert errors[(False, dof)].max() < 1e-6  # no slip: both models exact
    assert errors[(True, 3)].max() < 1e-6
    assert errors[(True, 2)][0] > 0.005  # 2-DOF yaw rate biased by the unmodelled vy


def test_outline_points_lie_evenly_on_the_rectangle() -> None:
    from radar_ego_env.highway.scene import _outline_offsets

    length, width, count = np.array([5.0, 12.0]), np.array([2.0, 2.5]), 10
    off = _outline_offsets(length, width, count)
    assert off.shape == (2, count, 2)
    for v in range(2):
        x, y = off[v, :, 0], off[v, :, 1]
        on_x = np.isclose(np.abs(x), length[v] / 2) & (np.abs(y) <= width[v] / 2 + 1e-12)
        on_y = np.isclose(np.abs(y), width[v] / 2) & (np.abs(x) <= length[v] / 2 + 1e-12)
        assert np.all(on_x | on_y)
        # Consecutive points are one perimeter/count apart along the outline (L1 distance
        # equals arc length except across a corner, where it is still arc length).
        step = np.abs(np.diff(np.vstack([off[v], off[v][:1]]), axis=0)).sum(axis=1)
        np.testing.assert_allclose(step, 2 * (length[v] + width[v]) / count)
