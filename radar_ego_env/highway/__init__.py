"""The highway-env adapter: the only package that reads and writes highway-env objects.

* :mod:`.vehicle` -- the one rear-axle distance, the one kinematic bicycle, the ego's true
  motion state and poses, converted to ISO 8855 at this boundary;
* :mod:`.scene` -- :class:`HighwayRadarScene` (reflectors along the road edges, traffic
  outlines, occlusion; cycles captured and then simulated through the sensor model's one
  vectorised pass) and :class:`SideSlip`; :mod:`.batched_scans` -- the captures
  (:class:`CycleRequest`, now or between sub-steps with each vehicle's segment motion) and
  the pass's input; :mod:`.snapshot` -- the moving scene at a sub-step's end;
  :mod:`.geometry` -- road edges, outlines;
* :mod:`.hook` -- :class:`SubstepHook`, a callback after every simulation sub-step;
* :mod:`.observation` -- writers of an estimated ego motion into each observation type;
* :mod:`.derived` -- entries highway-env derives from the ego's motion (others' velocities
  over ground, time-to-collision grids, lane-keeping's ``derivative``), from the estimate;
* :mod:`.overlays` -- drawings on highway-env's viewer;
* :mod:`.probe` -- the ego's per-step control quantities and true body motion (truth);
* :mod:`.actions` -- :func:`make_base_env`: ``gym.make`` that also builds merge and
  roundabout with continuous actions (their rewards assume meta actions).

Everything outside this package (and ``envs/`` registration) talks to highway-env through
these functions; ``tests/test_architecture.py`` enforces it.
"""

from __future__ import annotations

from typing import Any

from radar_ego_env.highway import overlays
from radar_ego_env.highway.actions import make_base_env
from radar_ego_env.highway.hook import SubstepCallback, SubstepHook
from radar_ego_env.highway.observation import (
    EgoEstimate,
    ego_features,
    is_kinematics_array,
    observed_truth,
    write_ego_estimate,
)
from radar_ego_env.highway.probe import (
    PROBE_KEYS,
    current_lane,
    lateral_offset_from,
    probe_step,
    true_body_motion,
)
from radar_ego_env.highway.scene import (
    CycleRequest,
    HighwayRadarScene,
    SideSlip,
    road_edge_reflectors,
)
from radar_ego_env.highway.vehicle import (
    centre_pose_hw,
    centre_pose_iso,
    ego_motion_state,
    is_dynamical,
    rear_axle_distance,
    rear_axle_pose,
)

__all__ = [
    "PROBE_KEYS",
    "CycleRequest",
    "EgoEstimate",
    "HighwayRadarScene",
    "SideSlip",
    "SubstepCallback",
    "SubstepHook",
    "centre_pose_hw",
    "centre_pose_iso",
    "current_lane",
    "ego_features",
    "ego_motion_state",
    "ego_speed",
    "frequencies",
    "goal_reward",
    "is_dynamical",
    "is_highway_env",
    "is_kinematics_array",
    "lateral_offset_from",
    "make_base_env",
    "observed_truth",
    "overlays",
    "probe_step",
    "rear_axle_distance",
    "rear_axle_pose",
    "register_base_ids",
    "road_edge_reflectors",
    "true_body_motion",
    "write_ego_estimate",
]


def is_highway_env(env: Any) -> bool:
    """Whether ``env`` (or the env it wraps) is a highway-env ``AbstractEnv``."""
    from highway_env.envs.common.abstract import AbstractEnv

    return isinstance(getattr(env, "unwrapped", env), AbstractEnv)


def register_base_ids() -> None:
    """Make sure highway-env's own ids are registered with gymnasium (importing it does)."""
    import highway_env  # noqa: F401


def ego_speed(env: Any) -> float:
    """The ego's true speed (m/s, ``Vehicle.speed``), nan without an ego."""
    vehicle = getattr(env.unwrapped, "vehicle", None)
    return float(vehicle.speed) if vehicle is not None else float("nan")


def frequencies(env: Any) -> tuple[float, float]:
    """``(simulation_frequency, policy_frequency)`` of a highway-env env, Hz."""
    config = env.unwrapped.config
    return float(config["simulation_frequency"]), float(config["policy_frequency"])


def goal_reward(env: Any) -> Any:
    """The env's ``compute_reward`` (goal envs such as parking), or ``None``."""
    reward = getattr(env.unwrapped, "compute_reward", None)
    return reward if callable(reward) else None
