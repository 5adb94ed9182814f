"""Radar sensor model (NumPy, and a numba kernel of the sampling pass; it knows nothing of
highway-env).

Public API::

    from radar_ego_env.radar import RadarConfig, RadarSensorModel, default_mounts
    from radar_ego_env.radar import RadarCycle, CycleTruth  # measurement, truth
    from radar_ego_env.radar import RadarSchedule  # when each radar fires
    from radar_ego_env.radar import StationaryBatch, BatchDetections  # many cycles at once
    from radar_ego_env.radar.faults import FaultSettings

The highway-env scene that feeds it is in the adapter, :mod:`radar_ego_env.highway`.
"""

from __future__ import annotations

from radar_ego_env.estimation.model import RadarMount
from radar_ego_env.radar.batch import (
    BatchDetections,
    StationaryBatch,
    add_uniform_clutter,
    draw_stationary_batch,
)
from radar_ego_env.radar.config import VEHICLE_LENGTH, VEHICLE_WIDTH, RadarConfig, default_mounts
from radar_ego_env.radar.cycle import (
    LABEL_CLUTTER,
    LABEL_MOVING,
    LABEL_STATIONARY,
    CycleTruth,
    RadarCycle,
    SampledCycles,
    SimulatedCycle,
)
from radar_ego_env.radar.schedule import RadarSchedule
from radar_ego_env.radar.sensor import RadarSensorModel
from radar_ego_env.radar.slip import SideSlipConfig, slip_lateral_speed

__all__ = [
    "LABEL_CLUTTER",
    "LABEL_MOVING",
    "LABEL_STATIONARY",
    "VEHICLE_LENGTH",
    "VEHICLE_WIDTH",
    "BatchDetections",
    "CycleTruth",
    "RadarConfig",
    "RadarCycle",
    "RadarMount",
    "RadarSchedule",
    "RadarSensorModel",
    "SampledCycles",
    "SideSlipConfig",
    "SimulatedCycle",
    "StationaryBatch",
    "add_uniform_clutter",
    "default_mounts",
    "draw_stationary_batch",
    "slip_lateral_speed",
]
