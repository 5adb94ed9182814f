"""Read the ego's per-step control quantities and true body motion (the ground truth).

It reads, it never changes the simulation.

* :func:`probe_step` -- what :mod:`~radar_ego_env.evaluation.metrics.control` needs for one
  policy step: lane-relative offset, on-road flag, speed, applied action, gap to the lead
  (published per step as ``info["control"]`` by
  :class:`~radar_ego_env.wrappers.ControlProbe`).
* :func:`true_body_motion` -- the true ego motion as the ``yaw_rate``, ``vx_body``,
  ``vy_body``, ``slip_angle`` features a truth run exposes beside the radar run's estimate.
"""

from __future__ import annotations

from typing import Any

from highway_env.envs.lane_keeping_env import LaneKeepingEnv

from radar_ego_env.highway.vehicle import ego_motion_state, rear_axle_distance
from radar_ego_env.kinematics import BODY_FEATURES, body_motion_features

__all__ = [
    "BODY_FEATURES",
    "PROBE_KEYS",
    "body_motion_features",  # re-exported from kinematics (pure)
    "current_lane",
    "lateral_offset_from",
    "probe_step",
    "true_body_motion",
]

PROBE_KEYS: tuple[str, ...] = (
    "lateral_offset",
    "heading_offset",
    "on_road",
    "speed",
    "steering",
    "acceleration",
    "lead_gap",
    "lead_speed",
)
"""Keys of :func:`probe_step`, in order."""


def true_body_motion(env: Any) -> dict[str, float]:
    """The ego's true :data:`BODY_FEATURES` (see :func:`~radar_ego_env.kinematics.
    body_motion_features`)."""
    vehicle = env.unwrapped.vehicle
    return body_motion_features(ego_motion_state(vehicle), rear_axle_distance(vehicle))


def _reference_lane(env: Any, vehicle: Any) -> Any:
    # lane-keeping-v0 keeps its own reference lane (its reward is measured against it);
    # other envs' ``lane`` attributes (racetrack's last built lane) are not the ego's.
    if isinstance(env, LaneKeepingEnv) and getattr(env, "lane", None) is not None:
        return env.lane
    return vehicle.lane


def current_lane(env: Any) -> Any:
    """The lane the ego vehicle is on now (highway-env's lane object: pass it back to
    :func:`lateral_offset_from`)."""
    base = env.unwrapped
    return base.road.network.get_lane(base.vehicle.lane_index)


def lateral_offset_from(env: Any, lane: Any) -> float:
    """m, the ego's body centre from the centre of ``lane`` (a :func:`current_lane`),
    highway-env's sign (positive to the right of the lane direction)."""
    return float(lane.local_coordinates(env.unwrapped.vehicle.position)[1])


def probe_step(env: Any) -> dict[str, float]:
    """The ego's control quantities now (call after ``reset`` and after every ``step``).

    Returns:
        * ``lateral_offset``: m, ``lane.local_coordinates(position)[1]`` of the body centre
          in the ego's closest lane (lane-keeping-v0: its reference lane); highway-env's
          sign: positive to the right of the lane direction.
        * ``heading_offset``: rad, heading relative to that lane.
        * ``on_road``: 1.0 if the centre lies on its lane, else 0.0.
        * ``speed``: m/s, highway-env's ``vehicle.speed``.
        * ``steering``: rad, ``acceleration``: m/s^2, the action the vehicle holds (after
          highway-env's clipping).
        * ``lead_gap``: m, bumper to bumper to the vehicle ahead in the ego's lane (NaN if
          none), ``lead_speed``: m/s, its speed (NaN if none).
    """
    base = env.unwrapped
    vehicle = base.vehicle
    lane = _reference_lane(base, vehicle)
    s, lateral = lane.local_coordinates(vehicle.position)
    heading_offset = float(lane.local_angle(vehicle.heading, s))
    action = getattr(vehicle, "action", None) or {}
    gap = lead_speed = float("nan")
    road = getattr(base, "road", None)
    if road is not None and getattr(vehicle, "lane_index", None):
        front, _ = road.neighbour_vehicles(vehicle, vehicle.lane_index)
        if front is not None:
            ego_lane = road.network.get_lane(vehicle.lane_index)
            ds = (
                ego_lane.local_coordinates(front.position)[0]
                - ego_lane.local_coordinates(vehicle.position)[0]
            )
            gap = float(ds - 0.5 * (front.LENGTH + vehicle.LENGTH))
            lead_speed = float(front.speed)
    return {
        "lateral_offset": float(lateral),
        "heading_offset": heading_offset,
        "on_road": float(bool(lane.on_lane(vehicle.position))),
        "speed": float(vehicle.speed),
        "steering": float(action.get("steering", 0.0)),
        "acceleration": float(action.get("acceleration", 0.0)),
        "lead_gap": gap,
        "lead_speed": lead_speed,
    }
