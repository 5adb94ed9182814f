"""Ego-motion estimation from several Doppler radars (NumPy, compiled with numba).

Knows nothing of gymnasium or highway-env, so it runs on real radar data too. A numba
kernel runs by default; the NumPy implementation is the reference and the fallback
(``kernel="numpy"``, see :mod:`radar_ego_env.estimation.kernels`).
The state is always ``(yaw_rate [rad/s], vx [m/s], vy [m/s])`` of the reference point
(the middle of the rear axle) in the ISO 8855 vehicle frame.

:class:`EgoMotionTracker` (with :class:`TrackerSettings`, returning :class:`TrackerResult`)
is the estimator in the loop: what the env's observation and ``radar-ego replay`` run.
"""

from radar_ego_env.estimation.calibration import (
    CalibrationResult,
    CalibrationStatus,
    calibrate_mounts,
)
from radar_ego_env.estimation.consistency import (
    ConsistencyFit,
    CovarianceModel,
    correlated_covariance,
    fit_covariance_model,
)
from radar_ego_env.estimation.estimator import (
    SOLVERS,
    EgoMotionEstimator,
    PreparedCycles,
    estimate_ego_motion,
    stack_cycles,
)
from radar_ego_env.estimation.kernels import numba_available
from radar_ego_env.estimation.model import (
    RadarMount,
    as_mount_array,
    cramer_rao_bound,
    effective_variance,
    radial_velocity,
    sensor_velocity,
    stationary_radial_velocity,
    system_matrix,
)
from radar_ego_env.estimation.multi import StateEstimate, estimate_states
from radar_ego_env.estimation.noise import NoiseFit, auto_noise_estimator, fit_noise
from radar_ego_env.estimation.result import (
    BatchEgoMotionResult,
    BlockEstimate,
    EgoMotionResult,
    EstimateStatus,
)
from radar_ego_env.estimation.tracker import EgoMotionTracker, TrackerResult
from radar_ego_env.estimation.tracker_settings import TrackerSettings

__all__ = [
    "SOLVERS",
    "BatchEgoMotionResult",
    "BlockEstimate",
    "CalibrationResult",
    "CalibrationStatus",
    "ConsistencyFit",
    "CovarianceModel",
    "EgoMotionEstimator",
    "EgoMotionResult",
    "EgoMotionTracker",
    "EstimateStatus",
    "NoiseFit",
    "PreparedCycles",
    "RadarMount",
    "StateEstimate",
    "TrackerResult",
    "TrackerSettings",
    "as_mount_array",
    "auto_noise_estimator",
    "calibrate_mounts",
    "correlated_covariance",
    "cramer_rao_bound",
    "effective_variance",
    "estimate_ego_motion",
    "estimate_states",
    "fit_covariance_model",
    "fit_noise",
    "numba_available",
    "radial_velocity",
    "sensor_velocity",
    "stack_cycles",
    "stationary_radial_velocity",
    "system_matrix",
]
