"""Built-in continuous-action controllers whose ego motion comes only from the observation.

* :class:`PilotController` (``--policy pilot``) drives the Kinematics scenarios (highway,
  merge, exit, roundabout...) with highway-env's ``ContinuousAction``
  ``[acceleration, steering]``: speed tracking and time-gap keeping on the estimated speed,
  lane centring on the lane-relative offset (``lat_off``, ``ang_off``: what a lane camera
  gives) with feedback of the estimated side slip (direction of the estimated velocity
  relative to the heading), a curvature feed-forward from the estimated yaw rate and a
  steering compensated by the understeer it estimates from the yaw rate
  (:mod:`.pilot_model`), and scheduled lane changes so that the lateral loop is
  exercised. :func:`pilot_env_config` (:mod:`.pilot_config`, re-exported here) returns the
  config overrides it needs.
* :class:`LaneKeepingController` (``--policy lane-keeping``) steers ``lane-keeping-v0``
  by LQR state feedback on the lane errors and the (estimated) lateral speed and yaw rate,
  gains from the env's linearised dynamic bicycle model (:mod:`.lane_keeping`, re-exported
  here, as is :func:`~radar_ego_env.evaluation.agents.lqr.lqr_gain`).

Gains, what each reads and what fails with a broken radar: docs/controllers.md.
Conventions inside: highway-env's world axes (y down, heading turning toward +y, lane
offsets positive to the right); the ego-motion features the wrapper appends
(``yaw_rate``, ``vx_body``, ``vy_body``, ``slip_angle``) are ISO 8855 (y left, yaw
counter-clockwise) and are converted here.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.agents.checks import require_positive
from radar_ego_env.evaluation.agents.lane_keeping import LaneKeepingController, lane_keeping_model
from radar_ego_env.evaluation.agents.lqr import lqr_gain, to_unit, wrap_angle
from radar_ego_env.evaluation.agents.pilot_config import (
    PILOT_ACCELERATION_RANGE,
    PILOT_FEATURES,
    PILOT_STEERING_RANGE,
    ego_motion_mode,
    kinematics_layout,
    pilot_env_config,
)
from radar_ego_env.evaluation.agents.pilot_model import (
    VEHICLE_LENGTH,
    SteeringEffectivenessEstimator,
    kinematic_lateral_model,
)

__all__ = [
    "PILOT_ACCELERATION_RANGE",
    "PILOT_FEATURES",
    "PILOT_STEERING_RANGE",
    "LaneKeepingController",
    "PilotController",
    "kinematic_lateral_model",
    "lane_keeping_model",
    "lqr_gain",
    "pilot_env_config",
]

FloatArray = NDArray[np.float64]

MOTION_FEATURES = ("yaw_rate", "vx_body", "vy_body", "slip_angle", "vx", "vy")
"""Ego-row columns that carry the ego motion (estimated in a RadarEgo env)."""
STD_FEATURES = ("std_yaw_rate", "std_vx", "std_vy")
EGO_MOTION_SOURCES = ("measured", "model")
"""Where the pilot's slip and yaw rate come from: the observation, or its own model (blind)."""


class PilotController:
    """Speed, time-gap and lane keeping with lane changes, on continuous actions.

    Reads only the observation (:func:`pilot_env_config` layout, normalised or not):

    * ego speed ``v`` (m/s): ``hypot(vx_body, vy_body)`` if the wrapper appends those
      features, else ``hypot(vx, vy)`` of the ego row;
    * lane offset ``e = lat_off`` (m) and heading offset ``psi = ang_off`` (rad) from the
      ego row (simulator-given, what a lane camera measures);
    * side slip ``beta`` (rad): ``-slip_angle``, else ``atan2(-vy_body, vx_body)``, else
      the ego row's velocity direction minus its heading (always zero in highway-env's
      Kinematics: the ego row's velocity is speed times the heading direction); averaged
      with ``asin(r L / 2v)`` from the estimated ``yaw_rate`` when both are there, and
      low-passed (``slip_time_constant``);
    * yaw rate ``r`` (rad/s, ``yaw_rate`` feature): the lane's heading rate is ``r`` minus
      the rate of change of ``ang_off``; its low-passed value is the curvature
      feed-forward;
    * other rows (relative x, y, vx, vy rotated into the ego frame with the ego heading):
      the lead vehicle of the time-gap law and the gaps of a lane change.

    Lateral law: ``beta = beta_ff - K [e - e_ref, psi + beta_ff, beta_hat - beta_ff]`` with
    ``K`` the LQR gain of :func:`kinematic_lateral_model` at the estimated speed (state
    cost ``(e / 0.5 m)^2 + (psi / 0.05 rad)^2``, input-rate cost ``(d beta / 0.01 rad)^2``,
    the rate cost is what makes the measured slip ``b`` enter); steering
    ``delta = atan(2 tan beta) / k`` with ``k`` the steering effectiveness estimated from
    the measured yaw rate against the one the kinematic bicycle predicts for the last
    command (:class:`~radar_ego_env.evaluation.agents.pilot_model.
    SteeringEffectivenessEstimator`, understeer: ``k < 1``; 1 when blind). Longitudinal:
    ``a = min(k_v (v_t - v), k_g (g - g*) + k_dv dv)`` with ``g* = g0 + T v``, braking
    hard below 2 s time to collision.
    Lane changes: ``first_lane_change`` s after reset to an adjacent lane (from the road
    map at reset), and back every ``lane_change_period`` s, each a cosine ramp of the lane
    reference over ``lane_change_duration`` s, postponed while the target gap is occupied.

    **An invalid estimate** (:meth:`estimate_usable` is false: the ``valid`` feature is 0,
    a ``std_yaw_rate`` / ``std_vx`` / ``std_vy`` feature exceeds ``max_std``, an
    ego-motion value is not finite, or the estimate is implausible: its speed more than
    ``GATE_SPEED`` from the speed the last one and the pilot's acceleration predict, or
    its yaw rate more than ``GATE_YAW_RATE`` from the kinematic bicycle's
    ``v sin(beta) / (L / 2)`` at the slip of the last steering command; a mounting-yaw
    error of 0.1 rad passes these, a 3-DOF solution from one radar's detections at 5 rad/s
    does not) is not steered on: the speed is dead-reckoned from the
    last usable one with the pilot's own acceleration commands (before any usable estimate:
    ``target_speed``, so the speed loop coasts), the slip ``beta_hat`` is replaced by the
    slip the pilot's last steering command gives in the kinematic bicycle
    (``atan(tan(delta) / 2)``, i.e. heading-and-offset lane centring on the model), and
    the curvature feed-forward is held and decays with ``fallback_time_constant``. The
    wrapper holds its last valid estimate on an invalid cycle (docs/environments.md),
    so without ``valid`` / ``std_*`` features the pilot cannot tell a held value from a
    fresh one: give it ``ego_motion={"extra_features": [..., "valid"]}``.

    Args:
        target_speed: m/s (20: the low end of highway-fast's traffic, so that the car
            drives free most of the time and ``speed_error_rms`` measures the speed loop).
        time_gap: desired time headway ``T``, s.
        standstill_gap: ``g0``, m.
        first_lane_change: s after reset (``None``: never change lanes).
        lane_change_period: s between lane changes.
        lane_change_duration: s.
        slip_weight: weight of the slip-angle path in ``beta_hat`` when the yaw rate is
            there too (0..1).
        curvature_time_constant: s, low-pass of the curvature feed-forward.
        slip_time_constant: s, first-order low-pass of ``beta_hat`` (0: none): keeps the
            estimate's cycle-to-cycle noise out of the steering; a bias passes unchanged.
        max_std: ``(yaw_rate rad/s, vx m/s, vy m/s)``: larger reported standard deviations
            (``std_*`` features, when present) make the estimate unusable.
        fallback_time_constant: s, decay of the held curvature feed-forward while the
            estimate is unusable.
        ego_motion: ``"measured"`` (default: slip, yaw rate and speed from the
            observation) or ``"model"`` (the *blind* arm: the slip and yaw rate its own
            kinematic bicycle predicts from its last steering command, the speed as wheel
            odometry gives it, ``hypot(vx_body, vy_body)``; no radar or true slip and yaw
            rate enter; no understeer estimate, ``k = 1``). On highway-env's kinematic car
            without exogenous disturbances both drive identically.
        understeer_time_constant: s, memory of the steering-effectiveness estimate
            (``None``: no estimate, ``k = 1``); its other parameters: the estimator's.

    Raises:
        ValueError: a non-positive time or speed, ``slip_weight`` outside [0, 1].

    Attributes:
        understeer: the :class:`~radar_ego_env.evaluation.agents.pilot_model.
            SteeringEffectivenessEstimator` (``None`` when blind or disabled); its
            ``effectiveness`` is this step's ``k``.
    """

    SPEED_GAIN = 0.5  # 1/s: speed error time constant 2 s
    GAP_GAIN = 0.25  # 1/s^2 on the spacing error
    GAP_RATE_GAIN = 0.75  # 1/s on the closing speed (spacing error damped, zeta ~ 0.9)
    MIN_TIME_TO_COLLISION = 2.0  # s: full braking below
    LANE_WIDTH = 4.0  # m, highway-env's AbstractLane.DEFAULT_WIDTH
    Q_LATERAL = np.diag([1 / 0.5**2, 1 / 0.05**2, 0.0])
    R_RATE = 1 / 0.01**2
    GATE_SPEED = 5.0  # m/s: estimated minus predicted speed beyond this is implausible
    GATE_YAW_RATE = 1.0  # rad/s: estimated minus kinematic yaw rate beyond this, too

    def __init__(
        self,
        target_speed: float = 20.0,
        time_gap: float = 1.5,
        standstill_gap: float = 5.0,
        first_lane_change: float | None = 4.0,
        lane_change_period: float = 10.0,
        lane_change_duration: float = 4.0,
        slip_weight: float = 0.5,
        curvature_time_constant: float = 1.0,
        slip_time_constant: float = 1.0,
        max_std: tuple[float, float, float] = (0.3, 1.0, 1.0),
        fallback_time_constant: float = 2.0,
        ego_motion: str = "measured",
        understeer_time_constant: float | None = 1.0,
    ) -> None:
        if ego_motion not in EGO_MOTION_SOURCES:
            raise ValueError(f"ego_motion must be one of {EGO_MOTION_SOURCES}, got {ego_motion!r}")
        self.ego_motion = ego_motion
        require_positive(
            (
                ("target_speed", target_speed),
                ("time_gap", time_gap),
                ("standstill_gap", standstill_gap),
                ("lane_change_period", lane_change_period),
                ("lane_change_duration", lane_change_duration),
                ("curvature_time_constant", curvature_time_constant),
                ("fallback_time_constant", fallback_time_constant),
                *zip(("max_std[0]", "max_std[1]", "max_std[2]"), max_std, strict=True),
            )
        )
        if first_lane_change is not None and not first_lane_change >= 0:
            raise ValueError(f"first_lane_change must be >= 0 or None, got {first_lane_change!r}")
        if not 0.0 <= slip_weight <= 1.0:
            raise ValueError(f"slip_weight must be in [0, 1], got {slip_weight!r}")
        self.target_speed = float(target_speed)
        self.time_gap = float(time_gap)
        self.standstill_gap = float(standstill_gap)
        self.first_lane_change = first_lane_change
        self.lane_change_period = float(lane_change_period)
        self.lane_change_duration = float(lane_change_duration)
        self.slip_weight = float(slip_weight)
        self.curvature_time_constant = float(curvature_time_constant)
        if not np.isfinite(slip_time_constant) or slip_time_constant < 0:
            raise ValueError(f"slip_time_constant must be >= 0, got {slip_time_constant!r}")
        self.slip_time_constant = float(slip_time_constant)
        self.max_std = tuple(float(v) for v in max_std)
        self.fallback_time_constant = float(fallback_time_constant)
        self.understeer = (  # blind: no measured yaw rate, nothing to estimate from
            None
            if understeer_time_constant is None or ego_motion == "model"
            else SteeringEffectivenessEstimator(understeer_time_constant)
        )
        self._env: gym.Env | None = None
        self._gains: dict[tuple[float, float], FloatArray] = {}

    # ------------------------------------------------------------------ episode
    def reset(self, env: gym.Env, seed: int) -> None:
        """Read the action ranges, step length and adjacent lanes of ``env``."""
        base = env.unwrapped
        action_type = getattr(base, "action_type", None)
        if not isinstance(env.action_space, gym.spaces.Box) or env.action_space.shape != (2,):
            raise ValueError(
                "the pilot needs ContinuousAction [acceleration, steering]: "
                "configure the env with pilot_env_config()"
            )
        self._acceleration_range = tuple(getattr(action_type, "acceleration_range", (-5, 5)))
        self._steering_range = tuple(getattr(action_type, "steering_range", (-0.785, 0.785)))
        self._dt = 1.0 / float(base.config["policy_frequency"])
        self._env = env
        self._time = 0.0
        self._crossings = 0
        self._previous_offset: float | None = None
        self._previous_psi: float | None = None
        self._curvature_rate = 0.0
        self._beta_command = 0.0
        self._slip_filtered: float | None = None
        self._slip_applied = 0.0  # rad: the kinematic slip the car is expected to deliver
        self._steering_applied = 0.0  # rad: the last steering command, clipped
        if self.understeer is not None:
            self.understeer.reset()
        self._speed_held: float | None = None  # m/s: last usable speed, dead-reckoned
        self._accel_applied = 0.0  # m/s^2: the last acceleration command, clipped
        self.unusable_steps = 0  # steps of this episode on an unusable estimate
        self.dead_reckoned_steps = 0  # steps without the lane camera (lat_off, ang_off NaN)
        self._camera: tuple[float, float] | None = None  # (e m, psi rad) seen or dead-reckoned
        self._camera_pose: tuple[float, float, float, float] | None = None  # x, y, lane h, t
        self._odometry = self.ego_motion == "measured" and ego_motion_mode(env) == "odometry"
        self.lateral_reference = 0.0  # m from the starting lane centre (published per step)
        self.lane_change_active = False
        self._reference = 0.0  # lateral reference, m, from the starting lane centre
        self._change: tuple[float, float, float] | None = None  # (t0, from, to)
        self._side = self._adjacent_side(base)
        self._next_change = (
            None if self.first_lane_change is None or self._side == 0 else self.first_lane_change
        )

    def _adjacent_side(self, base: Any) -> int:
        """+1 / -1: an adjacent lane to the right / left of the ego at reset; 0: none."""
        vehicle, road = base.vehicle, getattr(base, "road", None)
        if road is None or not getattr(vehicle, "lane_index", None):
            return 0
        sides = []
        for index in road.network.side_lanes(vehicle.lane_index):
            lateral = road.network.get_lane(index).local_coordinates(vehicle.position)[1]
            sides.append(-1 if lateral > 0 else 1)  # the ego is left of a lane to its right
        return sides[0] if sides else 0

    # ------------------------------------------------------------------ decoding
    def _ego_and_others(self, observation: Any) -> tuple[dict[str, float], dict[str, FloatArray]]:
        table = np.asarray(observation, dtype=float)
        if table.ndim != 2:
            raise ValueError(f"the pilot needs a Kinematics table, got shape {table.shape}")
        names, obs_type = kinematics_layout(self._env, table.shape[1])
        columns = {name: table[:, i].copy() for i, name in enumerate(names)}
        if getattr(obs_type, "normalize", False):
            for name, (low, high) in (getattr(obs_type, "features_range", None) or {}).items():
                if name in columns:
                    columns[name] = low + (columns[name] + 1.0) * 0.5 * (high - low)
        ego = {name: float(values[0]) for name, values in columns.items()}
        others = {name: values[1:] for name, values in columns.items()}
        if getattr(obs_type, "absolute", False):
            for key in ("x", "y", "vx", "vy"):
                if key in others:
                    others[key] = others[key] - ego[key]
        return ego, others

    @staticmethod
    def _heading(ego: dict[str, float]) -> float:
        if "heading" in ego:
            return ego["heading"]
        if "cos_h" in ego and "sin_h" in ego:
            return math.atan2(ego["sin_h"], ego["cos_h"])
        raise ValueError("the pilot needs the ego heading (heading or cos_h, sin_h)")

    def _speed(self, ego: dict[str, float]) -> float:
        if "vx_body" in ego:
            return math.hypot(ego["vx_body"], ego.get("vy_body", 0.0))
        return math.hypot(ego.get("vx", 0.0), ego.get("vy", 0.0))

    def _slip(self, ego: dict[str, float], speed: float, heading: float) -> float:
        """Estimated slip angle of the body centre, rad, highway-env's sign."""
        if "slip_angle" in ego:
            from_velocity = -ego["slip_angle"]
        elif "vx_body" in ego and "vy_body" in ego:
            from_velocity = math.atan2(-ego["vy_body"], ego["vx_body"])
        else:
            from_velocity = wrap_angle(math.atan2(ego.get("vy", 0.0), ego.get("vx", 1.0)) - heading)
        if "yaw_rate" not in ego or speed < 1.0:
            return from_velocity
        ratio = -ego["yaw_rate"] * 0.5 * VEHICLE_LENGTH / speed
        from_yaw = math.asin(float(np.clip(ratio, -1.0, 1.0)))
        w = self.slip_weight
        return w * from_velocity + (1.0 - w) * from_yaw

    def estimate_usable(self, ego: dict[str, float]) -> bool:
        """Whether the ego-motion features of the ego row ``ego`` can be used this step."""
        motion = [ego[name] for name in MOTION_FEATURES if name in ego]
        if not np.all(np.isfinite(motion)):
            return False
        if "valid" in ego and not ego["valid"] > 0.5:
            return False
        for name, limit in zip(STD_FEATURES, self.max_std, strict=True):
            if name in ego and not ego[name] <= limit:  # NaN: unusable too
                return False
        return True

    def _plausible(self, ego: dict[str, float]) -> bool:
        """The estimate agrees with the pilot's own prediction (gates ``GATE_*``)."""
        if self._speed_held is None:  # nothing to predict from yet
            return True
        predicted = max(self._speed_held + self._accel_applied * self._dt, 0.0)
        if not abs(self._speed(ego) - predicted) <= self.GATE_SPEED:
            return False
        if "yaw_rate" in ego:  # highway-env's heading rate is -yaw_rate (ISO)
            kinematic = predicted * math.sin(self._slip_applied) / (0.5 * VEHICLE_LENGTH)
            return abs(-ego["yaw_rate"] - kinematic) <= self.GATE_YAW_RATE
        return True

    def _usable_speed(self, ego: dict[str, float], usable: bool) -> float:
        """The speed, m/s: estimated, or dead-reckoned while the estimate is unusable."""
        if usable:
            self._speed_held = self._speed(ego)
        elif self._speed_held is not None:
            self._speed_held = max(self._speed_held + self._accel_applied * self._dt, 0.0)
        else:  # nothing usable yet: assume the target, so that the speed loop coasts
            return self.target_speed
        return self._speed_held

    def _gain(self, speed: float) -> FloatArray:
        key = (self._dt, round(max(speed, 1.0) * 2.0) / 2.0)  # 0.5 m/s bins
        if key not in self._gains:
            a, b = kinematic_lateral_model(key[1], self._dt)
            # cost r (beta - b)^2: Q gets r on b, R = r, cross term -r between b and beta
            q = self.Q_LATERAL + np.diag([0.0, 0.0, self.R_RATE])
            s = np.array([[0.0], [0.0], [-self.R_RATE]])
            self._gains[key] = lqr_gain(a, b, q, np.array([[self.R_RATE]]), s)[0]
        return self._gains[key]

    # ------------------------------------------------------------------ decisions
    def _lane_reference(self, rel: tuple, offset: float) -> float:
        """Lateral reference (m from the starting lane centre) with the lane-change schedule."""
        t = self._time
        if self._change is not None:
            t0, start, end = self._change
            phase = min((t - t0) / self.lane_change_duration, 1.0)
            self._reference = start + (end - start) * 0.5 * (1.0 - math.cos(math.pi * phase))
            if phase >= 1.0:
                self._change = None
                self._next_change = t + self.lane_change_period
        elif self._next_change is not None and t >= self._next_change:
            lane = round(self._reference / self.LANE_WIDTH)
            target = (lane + self._side) * self.LANE_WIDTH
            if self._target_lane_clear(rel, target - (self._crossings * self.LANE_WIDTH + offset)):
                self._change = (t, self._reference, target)
                self._side = -self._side  # the next change goes back
        return self._reference

    def _target_lane_clear(self, rel: tuple, lateral_shift: float) -> bool:
        dx, dy, dvx, present = rel
        in_lane = present & (np.abs(dy - lateral_shift) < 0.5 * self.LANE_WIDTH + 0.5)
        front = in_lane & (dx > 0) & (dx < 30.0)
        rear = in_lane & (dx <= 0) & (dx > -15.0 + 2.0 * np.minimum(dvx, 0.0))
        return not bool(np.any(front | rear))

    def _relative_body(self, others: dict[str, FloatArray], heading: float) -> tuple:
        """Other vehicles' position and velocity in the ego frame (x ahead, y right)."""
        c, s = math.cos(heading), math.sin(heading)
        x, y = others.get("x", np.zeros(0)), others.get("y", np.zeros(0))
        vx, vy = others.get("vx", np.zeros_like(x)), others.get("vy", np.zeros_like(x))
        present = others.get("presence", np.ones_like(x)) > 0.5
        return c * x + s * y, -s * x + c * y, c * vx + s * vy, present

    def _acceleration(self, speed: float, rel: tuple, lanes: list[float]) -> float:
        dx, dy, dvx, present = rel
        accel = self.SPEED_GAIN * (self.target_speed - speed)
        for shift in lanes:
            ahead = present & (dx > 0) & (np.abs(dy - shift) < 0.5 * self.LANE_WIDTH)
            if not ahead.any():
                continue
            i = np.flatnonzero(ahead)[np.argmin(dx[ahead])]
            gap = float(dx[i]) - VEHICLE_LENGTH
            closing = -float(dvx[i])
            if closing > 0 and gap / closing < self.MIN_TIME_TO_COLLISION:
                return self._acceleration_range[0]
            desired = self.standstill_gap + self.time_gap * max(speed, 0.0)
            accel = min(accel, self.GAP_GAIN * (gap - desired) - self.GAP_RATE_GAIN * closing)
        return accel

    def _heading_rate(self, ego: dict[str, float], speed: float, usable: bool) -> float | None:
        """Heading rate (rad/s, highway-env's sign): measured, or the model's (blind,
        unusable estimate) from the slip of the last steering command; ``None`` without a
        yaw-rate feature in measured mode."""
        if usable and "yaw_rate" in ego:
            return -ego["yaw_rate"]
        if self.ego_motion == "model":
            return max(speed, 0.0) * math.sin(self._slip_applied) / (0.5 * VEHICLE_LENGTH)
        return None

    def _effectiveness(self, speed: float, usable: bool, rate: float | None) -> float:
        """The steering effectiveness ``k`` estimated from the measured heading rate
        ``rate`` over the last step (forgetting toward 1 while it is unusable)."""
        if self.understeer is None:
            return 1.0
        if not usable or rate is None:
            return self.understeer.hold(self._dt)
        return self.understeer.update(rate, speed, self._steering_applied, self._dt)

    def _lane_errors(
        self,
        ego: dict[str, float],
        speed: float,
        heading: float,
        usable: bool,
        heading_rate: float | None,
    ) -> tuple[float, float, bool]:
        """``(e m, psi rad, camera)``: the lane camera's offset and heading, or, while it
        sees no marking (``lat_off`` / ``ang_off`` not finite), both dead-reckoned from the
        last ones over the policy step with the ego motion (measured slip and yaw rate, or
        the model's when blind or unusable): ``psi += dt (r - lane rate)``,
        ``e += dt v sin(psi + beta)``. In odometry mode (measured) the wrapper's
        dead-reckoned pose, which integrates every radar cycle rather than one sample a
        policy step, gives the displacement since the camera was lost instead."""
        offset, psi = ego.get("lat_off", 0.0), ego.get("ang_off", 0.0)
        if math.isfinite(offset) and math.isfinite(psi):
            self._camera = (offset, psi)
            if self._odometry:  # the odometry pose now, and the lane's heading in it
                lane_heading = heading - psi
                self._camera_pose = (ego.get("x", 0.0), ego.get("y", 0.0), lane_heading, 0.0)
            return offset, psi, True
        self.dead_reckoned_steps += 1
        if self._camera is None:  # no marking seen yet: assume the lane centre
            self._camera = (0.0, 0.0)
            return 0.0, 0.0, False
        if self._odometry and self._camera_pose is not None and "x" in ego:
            # the wrapper's odometry pose integrates every radar cycle: its displacement
            # since the camera was lost, in the lane frame then (lane turning at the held
            # curvature rate)
            x0, y0, lane_heading, elapsed = self._camera_pose
            elapsed += self._dt
            self._camera_pose = (x0, y0, lane_heading, elapsed)
            dx, dy = ego.get("x", 0.0) - x0, ego.get("y", 0.0) - y0
            lateral = -math.sin(lane_heading) * dx + math.cos(lane_heading) * dy
            psi_now = wrap_angle(heading - lane_heading - self._curvature_rate * elapsed)
            return self._camera[0] + lateral, psi_now, False
        e, psi = self._camera
        model_rate = max(speed, 0.0) * math.sin(self._slip_applied) / (0.5 * VEHICLE_LENGTH)
        rate = heading_rate if heading_rate is not None else model_rate
        beta = self._slip(ego, speed, heading) if usable else self._slip_applied
        psi_next = psi + self._dt * (rate - self._curvature_rate)
        e += self._dt * max(speed, 0.0) * math.sin(0.5 * (psi + psi_next) + beta)
        self._camera = (e, psi_next)
        return e, psi_next, False

    def act(self, observation: Any) -> FloatArray:
        """``[acceleration, steering]`` in [-1, 1] for ``observation``."""
        if self._env is None:
            raise RuntimeError("PilotController.act called before reset")
        ego, others = self._ego_and_others(observation)
        heading = self._heading(ego)
        if self.ego_motion == "model":  # blind: wheel odometry only, no measured slip / yaw
            usable = False
            speed = self._speed(ego)
            self._speed_held = speed
        else:
            usable = self.estimate_usable(ego) and self._plausible(ego)
            self.unusable_steps += not usable
            speed = self._usable_speed(ego, usable)
        heading_rate = self._heading_rate(ego, speed, usable)
        effectiveness = self._effectiveness(speed, usable, heading_rate)
        offset, psi, camera = self._lane_errors(ego, speed, heading, usable, heading_rate)
        if self._previous_offset is not None:
            jump = offset - self._previous_offset
            if abs(jump) > 0.5 * self.LANE_WIDTH:  # the closest lane changed
                self._crossings += 1 if jump < 0 else -1
        if not camera:  # dead reckoning: hold the lane's heading rate
            pass
        elif not usable and self.ego_motion == "measured":  # hold it, decaying
            self._curvature_rate *= math.exp(-self._dt / self.fallback_time_constant)
        elif heading_rate is not None and self._previous_psi is not None:
            dpsi = wrap_angle(psi - self._previous_psi)
            if abs(dpsi) < 0.3:  # a jump is a lane switch, not a curve
                lane_rate = heading_rate - dpsi / self._dt
                alpha = self._dt / (self._dt + self.curvature_time_constant)
                self._curvature_rate += alpha * (lane_rate - self._curvature_rate)
        self._previous_offset, self._previous_psi = offset, psi
        rel = self._relative_body(others, heading)
        position = self._crossings * self.LANE_WIDTH + offset  # from the starting lane centre
        reference = self._lane_reference(rel, offset)
        self.lateral_reference = reference
        self.lane_change_active = self._change is not None

        v = max(speed, 1.0)
        beta_ff = math.asin(float(np.clip(self._curvature_rate * 0.5 * VEHICLE_LENGTH / v, -1, 1)))
        # unusable: the slip of the last command in the kinematic bicycle instead
        beta_hat = self._slip(ego, speed, heading) if usable else self._slip_applied
        if self._slip_filtered is None or self.slip_time_constant == 0:
            self._slip_filtered = beta_hat
        else:
            alpha = self._dt / (self._dt + self.slip_time_constant)
            self._slip_filtered += alpha * (beta_hat - self._slip_filtered)
        beta_hat = self._slip_filtered
        state = np.array([position - reference, psi + beta_ff, beta_hat - beta_ff])
        beta = beta_ff - float(self._gain(speed) @ state)
        beta = float(np.clip(beta, -0.45, 0.45))
        self._beta_command = beta
        steering = math.atan(2.0 * math.tan(beta)) / effectiveness  # so the car delivers it
        applied = float(np.clip(steering, *self._steering_range))
        self._steering_applied = applied
        self._slip_applied = math.atan(0.5 * math.tan(applied * effectiveness))

        lanes = [0.0]
        if self._change is not None:
            lanes.append(self._change[2] - position)
        accel = self._acceleration(speed, rel, lanes)
        self._accel_applied = float(np.clip(accel, *self._acceleration_range))
        self._time += self._dt
        return np.array(
            [to_unit(accel, self._acceleration_range), to_unit(steering, self._steering_range)],
            dtype=np.float32,
        )
