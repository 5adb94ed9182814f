"""Snapshots of a highway-env scene's moving part, for radars between sub-steps (adapter).

Asynchronous radars (``RadarConfig(timing="async")``) scan between highway-env's sub-steps:
the scene keeps a :class:`SceneSnapshot` at each sub-step's end and interpolates the ego
and the traffic to each cycle's time (:meth:`HighwayRadarScene.capture_between`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["SceneSnapshot"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SceneSnapshot:
    """The moving part of a scene at one instant (for asynchronous radars).

    Attributes:
        rear_to_centre: m, the ego's rear axle to body centre distance.
        state: ``(3,)`` the ego's true motion state (ISO, rear axle).
        centre_pose_iso: ``(3,)`` the ego's body-centre pose, ISO world.
        ids: identity (``id``) of the ego, then of each other vehicle (row of ``traffic``).
        traffic: ``(V, 8)`` other vehicles: centre x, y (m), heading (rad), centre
            velocity x, y (m/s), half length, half width (m), heading rate (rad/s), all in
            highway-env's world frame.
    """

    rear_to_centre: float
    state: FloatArray
    centre_pose_iso: FloatArray
    ids: tuple[int, ...]
    traffic: FloatArray
