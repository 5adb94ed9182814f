"""highway-env vehicles: the one rear-axle distance, the one kinematic bicycle, the truth.

Frames: highway-env's world has y pointing down and its heading turns toward +y. At this
boundary ``y_iso = -y_hw`` and ``yaw_iso = -heading_hw``; what leaves this module is ISO
8855 (vehicle frame: origin at the middle of the rear axle, which for highway-env's
kinematic car is the rear bumper, ``LENGTH / 2`` behind the body centre).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from highway_env.vehicle.dynamics import BicycleVehicle
from numpy.typing import NDArray

__all__ = [
    "body_motion_hw",
    "centre_pose_hw",
    "centre_pose_iso",
    "ego_motion_state",
    "is_dynamical",
    "rear_axle_distance",
    "rear_axle_from_centre_iso",
    "rear_axle_pose",
    "rear_axle_position_hw",
]

FloatArray = NDArray[np.float64]


def is_dynamical(vehicle: Any) -> bool:
    """Whether ``vehicle`` is highway-env's dynamical ``BicycleVehicle`` (tyre slip)."""
    return isinstance(vehicle, BicycleVehicle)


def rear_axle_distance(vehicle: Any) -> float:
    """Distance (m) from the body centre back to the rear axle: the one definition.

    ``LENGTH_B`` for ``BicycleVehicle``; ``LENGTH / 2`` for the kinematic model, whose
    bicycle has ``lf = lr = LENGTH / 2`` (the rear axle sits at the rear bumper).
    """
    if isinstance(vehicle, BicycleVehicle):
        return float(vehicle.LENGTH_B)
    return float(vehicle.LENGTH) / 2.0


def body_motion_hw(vehicle: Any) -> tuple[float, float, float]:
    """Centre velocity in highway-env's body axes (m/s, y toward +y_hw) and heading rate.

    The one kinematic bicycle (``Vehicle.step``): slip angle ``beta = arctan(tan(delta)/2)``,
    centre velocity ``speed * (cos beta, sin beta)``, heading rate
    ``speed * sin(beta) / (LENGTH / 2)``. ``BicycleVehicle``: ``(speed, lateral_speed)``
    and its ``yaw_rate``.
    """
    speed = float(vehicle.speed)
    if isinstance(vehicle, BicycleVehicle):
        return speed, float(vehicle.lateral_speed), float(vehicle.yaw_rate)
    # Vehicle.clip_actions zeroes the steering of a crashed vehicle before it integrates.
    steering = 0.0 if vehicle.crashed else float(vehicle.action["steering"])
    beta = math.atan(0.5 * math.tan(steering))
    lateral = speed * math.sin(beta)
    return speed * math.cos(beta), lateral, lateral / (0.5 * float(vehicle.LENGTH))


def ego_motion_state(vehicle: Any, lateral_slip: float = 0.0) -> FloatArray:
    """True motion state ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` at the rear axle, ISO 8855.

    The instantaneous state of highway-env's model at the vehicle's current pose with the
    action it currently holds (what its next integration step uses), slip angle of the
    centre included (``Vehicle.velocity`` drops it). ``lateral_slip`` (m/s, ISO left) is
    an injected side slip (:class:`~radar_ego_env.highway.scene.SideSlip`) added to ``vy``.
    """
    vx_c, vy_c_hw, heading_rate = body_motion_hw(vehicle)
    yaw_rate = -heading_rate
    # v_rear = v_centre + omega x r_rear with r_rear = (-a, 0): vy_rear = vy_centre - a omega.
    vy = -vy_c_hw - rear_axle_distance(vehicle) * yaw_rate + float(lateral_slip)
    return np.array([yaw_rate, vx_c, vy])


def rear_axle_from_centre_iso(
    x: float, y: float, yaw: float, rear_to_centre: float
) -> tuple[float, float, float, float]:
    """Rear-axle position ``(x, y)`` in highway-env's world (m, y down) and ``cos h, sin h``
    of its heading ``h``, from a body-centre pose ``(x, y, yaw)`` in the ISO world: the one
    rear-axle-from-centre conversion (plain floats, libm)."""
    c, s = math.cos(-yaw), math.sin(-yaw)
    return x - rear_to_centre * c, -y - rear_to_centre * s, c, s


def rear_axle_position_hw(vehicle: Any) -> tuple[float, float, float, float]:
    """Rear-axle position ``(x, y)`` in highway-env's world (m) and ``cos h, sin h``."""
    x, y_hw = vehicle.position.tolist()  # plain floats: float(position[i]) exactly
    return rear_axle_from_centre_iso(x, -y_hw, -float(vehicle.heading), rear_axle_distance(vehicle))


def rear_axle_pose(vehicle: Any) -> FloatArray:
    """Pose ``(x [m], y [m], yaw [rad])`` of the rear axle in the ISO world frame."""
    x, y_hw, _, _ = rear_axle_position_hw(vehicle)
    return np.array([x, -y_hw, -float(vehicle.heading)])


def centre_pose_iso(vehicle: Any) -> FloatArray:
    """Pose ``(x, y, yaw)`` of the body centre in the ISO world frame (m, m, rad)."""
    return np.array([float(vehicle.position[0]), -float(vehicle.position[1]), -vehicle.heading])


def centre_pose_hw(pose_iso: FloatArray) -> FloatArray:
    """An ISO world pose as highway-env's ``(x, y, heading)`` (y down, heading clockwise)."""
    return np.array([pose_iso[0], -pose_iso[1], -pose_iso[2]])
