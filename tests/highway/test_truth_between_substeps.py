"""Between two sub-steps the truth is the motion that moves the vehicle (issue 18.4).

highway-env's explicit Euler moves every vehicle on a straight segment within a sub-step
(velocity and turn rate fixed at the sub-step's start). A cycle between two sub-steps must
report that segment's motion for the ego and for every other vehicle. References, all
from highway-env's own poses recorded after every sub-step by the test's hook: finite
differences over the sub-step, and the reported motion integrated over it (which must give
back highway-env's pose change), in a lane change.
"""

from __future__ import annotations

import math

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np
import pytest

from radar_ego_env import highway

FRACTIONS = (0.05, 0.25, 0.5, 0.75, 0.95)
LANE_CHANGES = (0, 2, 0, 2)  # LANE_LEFT, LANE_RIGHT: the steering changes every sub-step


def _poses(env) -> dict[int, np.ndarray]:
    """Every vehicle's body-centre pose (x, y, heading) in highway-env's world, by id."""
    return {id(v): np.array([*v.position.tolist(), float(v.heading)]) for v in env.road.vehicles}


def _run(base_id: str, simulation_frequency: int):
    """Per sub-step: (start pose dict, end pose dict, snapshots before/after, dt, scene)."""
    env = gym.make(
        base_id, config={"vehicles_count": 8, "simulation_frequency": simulation_frequency}
    ).unwrapped
    env.reset(seed=4)
    scene = highway.HighwayRadarScene()
    scene.reset(env, np.random.default_rng(0))
    substeps = []
    state = {"poses": _poses(env), "snapshot": scene.snapshot(env)}

    def on_substep(dt: float) -> None:
        poses, snapshot = _poses(env), scene.snapshot(env)
        substeps.append((state["poses"], poses, state["snapshot"], snapshot, dt))
        state["poses"], state["snapshot"] = poses, snapshot

    hook = highway.SubstepHook(on_substep)
    for action in LANE_CHANGES:
        hook.attach(env)
        state["poses"], state["snapshot"] = _poses(env), scene.snapshot(env)
        env.step(action)
    return env, scene, substeps


def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize(("base_id", "frequency"), [("highway-fast-v0", 5), ("highway-v0", 10)])
def test_ego_motion_between_substeps_is_the_segments(base_id: str, frequency: int) -> None:
    env, scene, substeps = _run(base_id, frequency)
    ego = id(env.vehicle)
    a = highway.rear_axle_distance(env.vehicle)
    turning = 0
    for start, end, before, after, dt in substeps:
        (x0, y0, h0), (x1, y1, h1) = start[ego], end[ego]
        due = [(f * dt, None) for f in FRACTIONS]
        requests = scene.capture_between(before, after, 0.0, dt, due)
        # Finite differences of highway-env's poses: the segment's yaw rate (ISO, -heading)
        # and the centre's velocity over ground (ISO world: y up).
        yaw_rate = -_wrap(h1 - h0) / dt
        v_world = np.array([x1 - x0, -(y1 - y0)]) / dt
        for f, request in zip(FRACTIONS, requests, strict=True):
            omega, vx, vy = request.state
            yaw = request.pose[2]
            np.testing.assert_allclose(yaw, -(h0 + f * _wrap(h1 - h0)), atol=1e-12)
            assert omega == pytest.approx(yaw_rate, abs=1e-9)
            # The rear axle's velocity back to the centre's, then to the world frame.
            vy_centre = vy + a * omega
            world = np.array(
                [
                    math.cos(yaw) * vx - math.sin(yaw) * vy_centre,
                    math.sin(yaw) * vx + math.cos(yaw) * vy_centre,
                ]
            )
            np.testing.assert_allclose(world, v_world, atol=1e-9)
            turning += abs(yaw_rate) > 0.02
        # Integrating the reported motion over the sub-step gives highway-env's pose change.
        grid = np.linspace(0.0, 1.0, 201)[1:-1]
        fine = scene.capture_between(before, after, 0.0, dt, [(g * dt, None) for g in grid])
        states = np.array([r.state for r in fine])
        yaws = np.array([r.pose[2] for r in fine])
        centre_vy = states[:, 2] + a * states[:, 0]
        vxw = np.cos(yaws) * states[:, 1] - np.sin(yaws) * centre_vy
        vyw = np.sin(yaws) * states[:, 1] + np.cos(yaws) * centre_vy
        np.testing.assert_allclose(np.mean(states[:, 0]) * dt, -_wrap(h1 - h0), atol=1e-12)
        np.testing.assert_allclose(np.mean(vxw) * dt, x1 - x0, atol=1e-9)
        np.testing.assert_allclose(np.mean(vyw) * dt, -(y1 - y0), atol=1e-9)
    assert turning >= 5  # the lane changes turned the ego within sub-steps


def test_traffic_motion_between_substeps_is_the_segments() -> None:
    env, scene, substeps = _run("highway-v0", 10)
    checked = 0
    for start, end, before, after, dt in substeps:
        requests = scene.capture_between(
            before, after, 0.0, dt, [(f * dt, None) for f in FRACTIONS]
        )
        for f, request in zip(FRACTIONS, requests, strict=True):
            if request.traffic is None:
                continue
            # Rows back to the ISO world: centre, velocity over ground, yaw rate.
            centre = request.origin + request.traffic[:, 0] / request.to_body
            velocity = request.traffic[:, 2] / request.to_body
            rate = request.traffic[:, 5].imag
            for vid in start:
                if vid == id(env.vehicle) or vid not in end:
                    continue
                (x0, y0, h0), (x1, y1, h1) = start[vid], end[vid]
                here = complex(x0 + f * (x1 - x0), -(y0 + f * (y1 - y0)))
                match = np.flatnonzero(np.abs(centre - here) < 1e-6)
                if match.size == 0:
                    continue  # out of reach
                (row,) = match
                fd_velocity = complex(x1 - x0, -(y1 - y0)) / dt
                assert abs(velocity[row] - fd_velocity) < 1e-9
                assert rate[row] == pytest.approx(-_wrap(h1 - h0) / dt, abs=1e-9)
                checked += 1
    assert checked > 100
