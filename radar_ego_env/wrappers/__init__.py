"""Gymnasium wrappers: radars on any highway-env env, and the radar ego-motion observation.

* :class:`RadarSensor`: simulates a radar cycle after every simulation sub-step and
  publishes the latest one in ``info["radar"]`` (with fault injection).
* :class:`EgoMotionObservation`: runs the estimator on every cycle and replaces the ego's
  true kinematic features in the observation with the estimate.
"""

from __future__ import annotations

from radar_ego_env.wrappers.radar_sensor import RadarSensor  # isort: skip
from radar_ego_env.wrappers.ego_motion_observation import EgoMotionObservation

__all__ = ["EgoMotionObservation", "RadarSensor"]
