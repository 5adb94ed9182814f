"""Frame conversions the bag and nuScenes loaders share (3-D extrinsics to ISO 8855 mounts).

A mount is the planar pose ``(x [m], y [m], yaw [rad])`` of a radar in the vehicle frame
(ISO 8855: x forward, y left, z up, origin at the middle of the rear axle). Recorded
extrinsics are 3-D (a translation and a rotation); the planar pose keeps the translation's
x, y and the heading of the sensor's x-axis (boresight) projected on the ground plane.
Detections are converted through the full 3-D rotation, so a pitched, rolled or upside-down
mounted radar still gets its azimuth counter-clockwise from the projected boresight.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]


def rotation_from_quaternion(x: float, y: float, z: float, w: float) -> FloatArray:
    """``(3, 3)`` rotation matrix of a unit quaternion (scalar last, as ROS writes it).

    Raises:
        ValueError: a zero or non-finite quaternion.
    """
    q = np.array([x, y, z, w], dtype=float)
    norm = float(np.linalg.norm(q))
    if not (np.all(np.isfinite(q)) and norm > 1e-9):
        raise ValueError(f"quaternion (x, y, z, w) = {tuple(q)} is zero or not finite")
    return Rotation.from_quat(q / norm).as_matrix()


def planar_pose(rotation: FloatArray, translation: FloatArray) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of a 3-D pose: the translation's x, y and the heading of the frame's
    x-axis projected on the parent's ground plane, ``atan2(R[1, 0], R[0, 0])``."""
    return (
        float(translation[0]),
        float(translation[1]),
        float(np.arctan2(rotation[1, 0], rotation[0, 0])),
    )


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, ...]:
    """Planar pose ``a ∘ b`` (b given in a's frame)."""
    ca, sa = np.cos(a[2]), np.sin(a[2])
    return (a[0] + ca * b[0] - sa * b[1], a[1] + sa * b[0] + ca * b[1], a[2] + b[2])


def inverse(a: tuple[float, float, float]) -> tuple[float, float, float]:
    """Planar pose ``a⁻¹``."""
    ca, sa = np.cos(a[2]), np.sin(a[2])
    return (-ca * a[0] - sa * a[1], sa * a[0] - ca * a[1], -a[2])


def wrap_angle(angle: FloatArray) -> FloatArray:
    """Angles in ``(-pi, pi]``."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)


def sensor_azimuth_elevation(
    direction: FloatArray, rotation: FloatArray, mount_yaw: float
) -> tuple[FloatArray, FloatArray]:
    """Azimuth (rad, CCW from the projected boresight) and elevation (rad, above the
    vehicle's ground plane) of line-of-sight vectors given in the sensor frame.

    Args:
        direction: ``(N, 3)`` line-of-sight vectors in the sensor frame (any length > 0).
        rotation: ``(3, 3)`` sensor-to-vehicle rotation.
        mount_yaw: rad, the mount's planar yaw (:func:`planar_pose` of ``rotation``).
    """
    d = np.asarray(direction, dtype=float) @ np.asarray(rotation, dtype=float).T
    horizontal = np.hypot(d[:, 0], d[:, 1])
    azimuth = wrap_angle(np.arctan2(d[:, 1], d[:, 0]) - mount_yaw)
    elevation = np.arctan2(d[:, 2], horizontal)
    return azimuth, elevation


def transfer_odometry(
    x: FloatArray,
    y: FloatArray,
    yaw: FloatArray,
    vx: FloatArray,
    vy: FloatArray,
    yaw_rate: FloatArray,
    offset: tuple[float, float, float],
) -> tuple[FloatArray, ...]:
    """Odometry of a frame ``c`` moved rigidly to a frame ``r`` at ``offset`` (pose of r in c).

    Pose: ``(x, y, yaw)_r = (x, y, yaw)_c ∘ offset``. Velocity (planar rigid body): the
    velocity of r's origin is ``v_c + ω × d`` in c, i.e. ``(vx - ω dy, vy + ω dx)``, then
    rotated by ``-dyaw`` into r; the yaw rate is the same in both.

    Returns:
        ``(x, y, yaw, vx, vy, yaw_rate)`` of frame r (world pose, body-frame velocity).
    """
    dx, dy, dyaw = offset
    c, s = np.cos(yaw), np.sin(yaw)
    xr, yr = x + c * dx - s * dy, y + s * dx + c * dy
    ux, uy = vx - yaw_rate * dy, vy + yaw_rate * dx
    cd, sd = np.cos(dyaw), np.sin(dyaw)
    return xr, yr, yaw + dyaw, cd * ux + sd * uy, -sd * ux + cd * uy, yaw_rate
