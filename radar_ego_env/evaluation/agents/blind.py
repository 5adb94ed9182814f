"""The *blind* arm: the same controller without ego-motion feedback.

``evaluate --arms truth,radar,blind`` drives every episode a third time with the policy's
own model in place of the measured ego motion, on the truth env (so the lane camera,
traffic and conditions are those of the other arms). What each built-in policy uses
instead of the measurement (:data:`BLIND_SOURCES`):

* ``pilot``: slip and yaw rate from its kinematic bicycle and its last steering command
  (``beta = atan(tan(delta) / 2)``, ``r = v sin(beta) / (L / 2)``); speed as wheel
  odometry gives it (the magnitude of the true velocity); through a lane-camera dropout
  it dead-reckons its lane offset with these. It has no understeer estimate (the truth
  and radar pilots estimate the steering effectiveness from the measured yaw rate and
  compensate it; blind, the model's yaw rate is its own prediction, so it steers with
  ``k = 1``). On highway-env's kinematic car without
  exogenous disturbances this is exactly the truth, so the blind arm drives as the truth
  arm does (tested).
* ``lane-keeping``: lateral speed and yaw rate predicted by its linear dynamic bicycle
  from the last state and steering command (zero at reset).

* a ``model.zip`` (a learned policy, on a ``Kinematics`` observation with a pose): the
  ego row's pose, velocity and ego-motion features dead-reckoned from its own steering
  commands through highway-env's kinematic bicycle, speed from wheel odometry
  (:class:`OwnModelOdometry`); ``radar-ego train --observation blind`` trains on the same.

Other policies (meta-action ``controller``, ``idle``, ``random``) have no model of their
own motion to drive on; the blind arm is refused for them.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.agents.policies import Policy

__all__ = [
    "BLIND_SOURCES",
    "BlindEgoMotionObservation",
    "BlindSB3Policy",
    "OwnModelOdometry",
    "blind_policy",
    "check_blind_supported",
]

BLIND_SOURCES: dict[str, str] = {
    "pilot": "own kinematic model: slip and yaw rate of its last steering command; "
    "speed from wheel odometry; no understeer estimate (steering effectiveness 1)",
    "lane-keeping": "own linear dynamic bicycle: lateral speed and yaw rate predicted from "
    "its last state and steering command",
    "model.zip": "pose, velocity and ego-motion features dead-reckoned from its own steering "
    "commands (kinematic bicycle), speed from wheel odometry",
}
"""What each policy that has a blind arm uses in place of the measured ego motion."""


def check_blind_supported(policy: str) -> None:
    """Raise ``ValueError`` (one line) unless ``policy`` has a blind arm."""
    if str(policy).endswith(".zip"):
        return
    if policy not in BLIND_SOURCES:
        raise ValueError(
            f"the blind arm needs a policy with a model of its own motion "
            f"({', '.join(BLIND_SOURCES)}); {policy!r} has none"
        )


def blind_policy(policy: str, target_speed: float | None = None) -> Policy:
    """The policy ``policy`` driving on its own model (:data:`BLIND_SOURCES`);
    ``target_speed`` m/s as :func:`~radar_ego_env.evaluation.agents.policies.make_policy`."""
    check_blind_supported(policy)
    if str(policy).endswith(".zip"):
        return BlindSB3Policy(str(policy))
    from radar_ego_env.evaluation.agents.controllers import LaneKeepingController, PilotController
    from radar_ego_env.evaluation.agents.policies import check_target_speed

    check_target_speed(policy, target_speed)
    if policy == "pilot":
        speed = {} if target_speed is None else {"target_speed": float(target_speed)}
        return PilotController(ego_motion="model", **speed)
    return LaneKeepingController(ego_motion="model")


class OwnModelOdometry:
    """A learned policy's blind ego motion: its own commands through the kinematic bicycle.

    What the blind arm of a ``model.zip`` observes in place of the measured ego motion, on
    a ``Kinematics`` observation (the pilot's layout, any ``ego_motion`` mode): the ego
    row's pose ``x, y, heading, cos_h, sin_h`` is dead-reckoned from reset with highway-env's
    own kinematic bicycle (``Vehicle.step``: ``beta = atan(tan(delta) / 2)``, position +=
    ``v (cos, sin)(heading + beta) dt``, heading += ``v sin(beta) / (L / 2) dt``, one Euler
    step a simulation step) driven by the policy's last steering command ``delta`` and the
    speed ``v`` as wheel odometry gives it (the magnitude of the true velocity, linear
    between two policy steps); ``vx, vy`` are that speed along the model's course, and the
    extra features (``yaw_rate``, ``vx_body``, ``vy_body``, ``slip_angle``; ``std_*`` 0,
    ``valid`` 1) the model's motion. Lane camera (``lat_off``, ``ang_off``) and the other
    vehicles' rows are left as the env gives them. Without exogenous disturbances this is
    exactly the truth (tested); a crosswind gust or a low-friction patch moves the car where
    the model does not.

    Args:
        env: the env the policy acts in (its ``ContinuousAction`` steering range and
            ``Kinematics`` features are read at construction).

    Raises:
        ValueError: no ``Kinematics`` ego row with a pose, or no lateral ``ContinuousAction``.
    """

    POSE = ("x", "y", "heading", "cos_h", "sin_h", "vx", "vy")

    def __init__(self, env: gym.Env) -> None:
        from radar_ego_env import highway

        unwrapped = env.unwrapped
        observation = unwrapped.config.get("observation") or {}
        features = list(observation.get("features") or [])
        action_type = getattr(unwrapped, "action_type", None)
        steering = getattr(action_type, "steering_range", None)
        if observation.get("type") != "Kinematics" or not {"x", "y", "heading"} <= set(features):
            raise ValueError(
                "the blind arm of a learned policy dead-reckons the ego row of a Kinematics "
                "observation: it needs the features x, y and heading"
            )
        if observation.get("normalize", True) or steering is None or not action_type.lateral:
            raise ValueError(
                "the blind arm of a learned policy needs a Kinematics observation with "
                "normalize=False and a ContinuousAction with lateral control"
            )
        try:
            extra = list(env.get_wrapper_attr("extra_features"))
        except AttributeError:
            extra = []
        self.columns = {name: features.index(name) for name in self.POSE if name in features}
        self.extra_features = extra
        self.extra_offset = len(features)
        self.steering_half_range = float(steering[1])
        self.steering_index = int(env.action_space.shape[0]) - 1
        self.rear_to_centre = highway.rear_axle_distance(unwrapped.vehicle)
        frequency = int(unwrapped.config["simulation_frequency"])
        self.substeps = max(frequency // int(unwrapped.config["policy_frequency"]), 1)
        self.dt = 1.0 / frequency
        self.pose = np.zeros(3)  # x m, y m, heading rad: highway-env's world (y down)
        self.speed = 0.0
        self.steering = 0.0

    def _speed_of(self, obs: NDArray[np.float32]) -> float:
        row = obs[0]
        return float(math.hypot(row[self.columns["vx"]], row[self.columns["vy"]]))

    def reset(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        """Start at the observed pose and speed (the odometry's origin); no command yet."""
        row = obs[0]
        self.pose = np.array([row[self.columns[k]] for k in ("x", "y", "heading")], float)
        self.speed, self.steering = self._speed_of(obs), 0.0
        return self._write(obs)

    def step(self, obs: NDArray[np.float32], action: Any) -> NDArray[np.float32]:
        """Advance the model over the policy step the policy commanded ``action`` for."""
        command = float(np.clip(np.asarray(action, float).reshape(-1)[self.steering_index], -1, 1))
        self.steering = command * self.steering_half_range
        beta = math.atan(0.5 * math.tan(self.steering))
        speed_after = self._speed_of(obs)
        x, y, heading = self.pose
        for k in range(self.substeps):
            v = self.speed + (speed_after - self.speed) * k / self.substeps
            x += v * math.cos(heading + beta) * self.dt
            y += v * math.sin(heading + beta) * self.dt
            heading += v * math.sin(beta) / self.rear_to_centre * self.dt
        self.pose = np.array([x, y, heading])
        self.speed = speed_after
        return self._write(obs)

    def _write(self, obs: NDArray[np.float32]) -> NDArray[np.float32]:
        from radar_ego_env.wrappers.features import extra_feature_values

        obs = np.array(obs, dtype=np.float32, copy=True)
        beta = math.atan(0.5 * math.tan(self.steering))
        x, y, heading = self.pose
        values = {
            "x": x,
            "y": y,
            "heading": heading,
            "cos_h": math.cos(heading),
            "sin_h": math.sin(heading),
            "vx": self.speed * math.cos(heading + beta),
            "vy": self.speed * math.sin(heading + beta),
        }
        for name, column in self.columns.items():
            obs[0, column] = values[name]
        if self.extra_features:
            # rear axle, ISO (y left): no lateral speed at the kinematic car's rear axle
            yaw_rate = -self.speed * math.sin(beta) / self.rear_to_centre
            state = np.array([yaw_rate, self.speed * math.cos(beta), 0.0])
            extra = extra_feature_values(
                self.extra_features, state, np.zeros((3, 3)), True, self.rear_to_centre
            )
            obs[0, self.extra_offset : self.extra_offset + extra.size] = extra
        return obs


class BlindEgoMotionObservation(gym.Wrapper):
    """The training env of ``radar-ego train --observation blind``: :class:`OwnModelOdometry`
    written into the observation. Wrap it outermost (around the driving conditions), so it
    sees the agent's own command, not the disturbed steering the car gets."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.model: OwnModelOdometry | None = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and the model at the start pose."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.model = OwnModelOdometry(self.env)
        return self.model.reset(obs), info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; the observation's ego motion from the model of ``action``."""
        if self.model is None:
            raise RuntimeError("BlindEgoMotionObservation.step called before reset")
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self.model.step(obs, action), reward, terminated, truncated, info


class BlindSB3Policy:
    """A ``model.zip`` driving blind: :class:`OwnModelOdometry` in place of the ego motion.

    Args:
        path: the ``model.zip`` (loaded as
            :class:`~radar_ego_env.evaluation.agents.policies.SB3Policy` loads it).
    """

    def __init__(self, path: str) -> None:
        from radar_ego_env.evaluation.agents.policies import SB3Policy

        self.policy = SB3Policy(path)
        self.model: OwnModelOdometry | None = None
        self._action: Any = None

    @property
    def SETTLE_TIME(self) -> float:
        """s of start transient left out of the control metrics (the model's)."""
        return float(self.policy.SETTLE_TIME)

    def reset(self, env: gym.Env, seed: int) -> None:
        """Check the model against ``env`` and build the own-motion model."""
        self.policy.reset(env, seed)
        self.model = OwnModelOdometry(env)
        self._action = None

    def act(self, observation: Any) -> Any:
        """The model's action on the observation with the own-model ego motion."""
        if self.model is None:
            raise RuntimeError("BlindSB3Policy.act called before reset")
        if self._action is None:
            observation = self.model.reset(observation)
        else:
            observation = self.model.step(observation, self._action)
        self._action = self.policy.act(observation)
        return self._action
