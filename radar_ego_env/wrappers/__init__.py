"""Gymnasium wrappers: radars on any highway-env env, and the radar ego-motion observation.

* :class:`RadarSensor`: simulates a radar cycle after every simulation sub-step and
  publishes all of them in ``info["radar"]`` (with fault injection).
* :class:`EgoMotionObservation`: reads them from ``info``, runs the estimator on every
  cycle, replaces the ego's true kinematic features in the observation with the estimate
  and publishes ``info["ego_motion"]``.
* :class:`TrueEgoMotionObservation`: the truth run's counterpart (the same writer and
  extra features with the true motion).
* :class:`MultiAgentRadarSensor`, :class:`MultiAgentEgoMotionObservation`: the same on
  every controlled vehicle of a multi-agent env (``info`` entries: tuples in
  controlled-vehicle order).
* :class:`ControlProbe`: publishes the ego's per-step control quantities in
  ``info["control"]`` (the evaluation's control metrics).

The wrappers talk to each other and to the evaluation through ``info`` only; the contract
is :mod:`radar_ego_env.wrappers.info`.
"""

from __future__ import annotations

from radar_ego_env.wrappers.radar_sensor import RadarSensor  # isort: skip
from radar_ego_env.wrappers.control_probe import ControlProbe
from radar_ego_env.wrappers.ego_motion_observation import EgoMotionObservation
from radar_ego_env.wrappers.multi_agent_ego_motion import MultiAgentEgoMotionObservation
from radar_ego_env.wrappers.multi_agent_radar_sensor import MultiAgentRadarSensor
from radar_ego_env.wrappers.true_ego_motion import TrueEgoMotionObservation

__all__ = [
    "ControlProbe",
    "EgoMotionObservation",
    "MultiAgentEgoMotionObservation",
    "MultiAgentRadarSensor",
    "RadarSensor",
    "TrueEgoMotionObservation",
]
