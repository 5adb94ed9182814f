"""Between two sub-steps the truth is the motion that moves the vehicle (issue 18.4).

highway-env's explicit Euler moves every vehicle within a sub-step with the motion computed
at the sub-step's start (its body centre on a straight segment, its heading at a constant
rate). A cycle between two sub-steps must report that segment's motion, for the ego and
for every other vehicle. References, all from highway-env's own poses recorded after every
sub-step by the test's hook, in lane changes: finite differences over the sub-step, the
kinematic bicycle written out (the speed at the sub-step's start, the steering it held),
and one explicit-Euler step of the reported motion, which must give back highway-env's
pose change.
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
        # and the centre's velocity over ground (ISO world: y up), in the vehicle frame at
        # the segment's start (ISO yaw -h0), then at the rear axle (vy - a omega).
        yaw_rate = -_wrap(h1 - h0) / dt
        wx, wy = (x1 - x0) / dt, -(y1 - y0) / dt
        c, s = math.cos(-h0), math.sin(-h0)
        expected = [yaw_rate, c * wx + s * wy, -s * wx + c * wy - a * yaw_rate]
        for f, request in zip(FRACTIONS, requests, strict=True):
            np.testing.assert_allclose(request.pose[2], -(h0 + f * _wrap(h1 - h0)), atol=1e-12)
            np.testing.assert_allclose(request.state, expected, atol=1e-9)
            # the kinematic car: no lateral velocity at the rear axle (2-DOF exact)
            assert abs(request.state[2]) < 1e-9
            # one explicit-Euler step of the reported motion from the sub-step's start
            # (the centre, a ahead of the rear axle) is highway-env's pose change
            omega, vx, vy = request.state
            vy_centre = vy + a * omega
            step = (
                x0 + (c * vx - s * vy_centre) * dt,
                -y0 + (s * vx + c * vy_centre) * dt,
                -h0 + omega * dt,
            )
            np.testing.assert_allclose(step, (x1, -y1, -h0 - _wrap(h1 - h0)), atol=1e-9)
            turning += abs(yaw_rate) > 0.02
    assert turning >= 5  # the lane changes turned the ego within sub-steps


def test_ego_motion_between_substeps_is_the_kinematic_bicycles_of_the_substep() -> None:
    """The speed at the sub-step's start and the steering the sub-step used (what the car
    holds after it): highway-env's kinematic bicycle written out."""
    env = gym.make("highway-v0", config={"vehicles_count": 3, "simulation_frequency": 10})
    env = env.unwrapped
    env.reset(seed=4)
    scene = highway.HighwayRadarScene()
    scene.reset(env, np.random.default_rng(0))
    state = {"speed": float(env.vehicle.speed), "snapshot": scene.snapshot(env)}
    checked = []

    def on_substep(dt: float) -> None:
        after = scene.snapshot(env)
        (request,) = scene.capture_between(state["snapshot"], after, 0.0, dt, [(0.4 * dt, None)])
        beta = math.atan(0.5 * math.tan(env.vehicle.action["steering"]))
        speed = state["speed"]
        rate = speed * math.sin(beta) / (0.5 * env.vehicle.LENGTH)
        checked.append((request.state, [-rate, speed * math.cos(beta), 0.0]))
        state["speed"], state["snapshot"] = float(env.vehicle.speed), after

    hook = highway.SubstepHook(on_substep)
    for action in LANE_CHANGES:
        hook.attach(env)
        state["speed"], state["snapshot"] = float(env.vehicle.speed), scene.snapshot(env)
        env.step(action)
    got, want = np.array([c[0] for c in checked]), np.array([c[1] for c in checked])
    np.testing.assert_allclose(got, want, atol=1e-9)
    assert np.max(np.abs(want[:, 0])) > 0.05  # the lane changes turned the ego


def test_traffic_motion_between_substeps_is_the_segments() -> None:
    env, scene, substeps = _run("highway-v0", 10)
    checked = 0
    for start, end, before, after, dt in substeps:
        due = [(f * dt, None) for f in FRACTIONS]
        requests = scene.capture_between(before, after, 0.0, dt, due)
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
                # The finite-difference velocity, held in the vehicle frame of the
                # segment's start: in the world it turns with the heading (ISO: -h).
                turn = -_wrap(h1 - h0)
                fd_velocity = complex(x1 - x0, -(y1 - y0)) / dt * np.exp(1j * f * turn)
                assert abs(velocity[row] - fd_velocity) < 1e-9
                assert rate[row] == pytest.approx(turn / dt, abs=1e-9)
                checked += 1
    assert checked > 100
