"""Policies the evaluation drives with: idle, random, a built-in controller, or an SB3 model.

A policy is anything with ``reset(env, seed)`` and ``act(observation) -> action``. The
built-in :class:`SpeedLaneKeepingController` decides from the observation alone (the ego's
own speed as the observation reports it, which is the radar estimate in a ``RadarEgo``
env, and the gaps to the vehicles ahead), so an odometry error changes its decisions the
way it would change a learned policy's.

Use :func:`make_policy` with a name (``"idle"``, ``"random"``, ``"controller"``, ``"pilot"``,
``"lane-keeping"``) or the path of a stable-baselines3 ``model.zip``. ``pilot`` and
``lane-keeping`` are the continuous-action controllers of
:mod:`radar_ego_env.evaluation.agents.controllers`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from radar_ego_env.evaluation.agents.checks import require_positive
from radar_ego_env.evaluation.agents.sb3 import DROPOUT_FILL, NORMALIZATION, import_sb3

__all__ = [
    "BUILTIN_POLICIES",
    "TARGET_SPEED_POLICIES",
    "IdlePolicy",
    "Policy",
    "RandomPolicy",
    "SB3Policy",
    "SpeedLaneKeepingController",
    "check_target_speed",
    "load_sb3_model",
    "make_policy",
]

BUILTIN_POLICIES: tuple[str, ...] = ("idle", "random", "controller", "pilot", "lane-keeping")
"""Names :func:`make_policy` accepts besides a path to a ``model.zip``."""


class Policy(Protocol):
    """What the evaluation needs from a policy."""

    def reset(self, env: gym.Env, seed: int) -> None:
        """Prepare for an episode of ``env`` (called after ``env.reset``)."""

    def act(self, observation: Any) -> Any:
        """Return the action for ``observation``."""


def _meta_action_index(env: gym.Env, name: str) -> int | None:
    """Index of a highway-env meta action (``"IDLE"``, ``"FASTER"``...) or None."""
    action_type = getattr(env.unwrapped, "action_type", None)
    indexes = getattr(action_type, "actions_indexes", None)
    if isinstance(indexes, dict) and name in indexes:
        return int(indexes[name])
    return None


def _neutral_action(env: gym.Env) -> Any:
    idle = _meta_action_index(env, "IDLE")
    if idle is not None:
        return idle
    space = env.action_space
    if isinstance(space, gym.spaces.Box):
        return np.zeros(space.shape, dtype=space.dtype)
    if isinstance(space, gym.spaces.Discrete):
        return int(space.start)
    return space.sample()


class IdlePolicy:
    """Always the neutral action: ``IDLE`` for meta actions, zeros for continuous ones."""

    def __init__(self) -> None:
        self._action: Any = None

    def reset(self, env: gym.Env, seed: int) -> None:
        """Find the neutral action of ``env``."""
        self._action = _neutral_action(env)

    def act(self, observation: Any) -> Any:
        """Return the neutral action."""
        return self._action


class RandomPolicy:
    """Uniform random actions from a copy of the action space seeded per episode.

    The truth and radar runs of an episode get the same seed, hence the same actions.
    """

    def __init__(self) -> None:
        self._space: gym.Space | None = None

    def reset(self, env: gym.Env, seed: int) -> None:
        """Seed a private copy of ``env.action_space`` with ``seed``."""
        import copy

        self._space = copy.deepcopy(env.action_space)
        self._space.seed(int(seed))

    def act(self, observation: Any) -> Any:
        """Sample an action."""
        if self._space is None:
            raise RuntimeError("RandomPolicy.act called before reset")
        return self._space.sample()


class SpeedLaneKeepingController:
    """Hold a target speed in the current lane, slowing for the vehicle ahead.

    Reads the highway-env ``Kinematics`` observation (denormalised with the env's own
    feature ranges): the ego row's speed ``hypot(vx, vy)`` (m/s) and, for the other rows,
    the longitudinal gap and closing speed of the nearest vehicle in the ego's lane. With
    ``DiscreteMetaAction`` it returns ``FASTER``/``SLOWER``/``IDLE`` (the vehicle's own
    low-level controller keeps the lane); with a continuous action it returns
    ``[acceleration, steering]`` from a proportional speed law and zero steering.

    Args:
        target_speed: desired speed, m/s.
        time_gap: minimum time headway to the vehicle ahead, s.
        min_time_to_collision: slow down when the vehicle ahead is closer than this, s.
        speed_tolerance: dead band around the target speed, m/s.
        speed_gain: proportional gain of the continuous speed law, 1/s.

    Raises:
        ValueError: a non-positive parameter.
    """

    def __init__(
        self,
        target_speed: float = 25.0,
        time_gap: float = 1.5,
        min_time_to_collision: float = 4.0,
        speed_tolerance: float = 1.0,
        speed_gain: float = 0.5,
    ) -> None:
        require_positive(
            (
                ("target_speed", target_speed),
                ("time_gap", time_gap),
                ("min_time_to_collision", min_time_to_collision),
                ("speed_tolerance", speed_tolerance),
                ("speed_gain", speed_gain),
            )
        )
        self.target_speed = float(target_speed)
        self.time_gap = float(time_gap)
        self.min_time_to_collision = float(min_time_to_collision)
        self.speed_tolerance = float(speed_tolerance)
        self.speed_gain = float(speed_gain)
        self._env: gym.Env | None = None

    def reset(self, env: gym.Env, seed: int) -> None:
        """Remember ``env`` to read its observation layout."""
        self._env = env

    def _decode(self, observation: Any) -> dict[str, np.ndarray] | None:
        """Denormalised feature columns of a Kinematics observation, or None."""
        obs_type = getattr(self._env.unwrapped, "observation_type", None) if self._env else None
        features = getattr(obs_type, "features", None)
        if isinstance(observation, dict):
            # KinematicsGoal (parking): one ego row, features divided by ``scales``.
            row = observation.get("observation")
            scales = getattr(obs_type, "scales", None)
            if row is None or features is None or scales is None:
                return None
            row = np.asarray(row, dtype=float).ravel()
            if row.shape[0] != len(features):
                return None
            return {name: np.array([row[i] * scales[i]]) for i, name in enumerate(features)}
        try:
            table = np.asarray(observation, dtype=float)
        except (TypeError, ValueError):
            return None
        if features is None or table.ndim != 2 or table.shape[1] != len(features):
            return None
        columns = {name: table[:, i].copy() for i, name in enumerate(features)}
        ranges = getattr(obs_type, "features_range", None) or {}
        if getattr(obs_type, "normalize", False):
            for name, (low, high) in ranges.items():
                if name in columns:
                    columns[name] = low + (columns[name] + 1.0) * 0.5 * (high - low)
        if not getattr(obs_type, "absolute", False):
            columns["relative"] = np.ones(1)
        return columns

    def _lead_vehicle(self, columns: dict[str, np.ndarray]) -> tuple[float, float] | None:
        """(gap [m], closing speed [m/s]) of the nearest vehicle ahead in the ego lane."""
        if not {"x", "y", "vx"} <= columns.keys():
            return None
        present = columns.get("presence", np.ones_like(columns["x"])) > 0.5
        x, y, vx = columns["x"], columns["y"], columns["vx"]
        if "relative" in columns:
            dx, dy, dvx = x[1:], y[1:], vx[1:]
        else:
            dx, dy, dvx = x[1:] - x[0], y[1:] - y[0], vx[1:] - vx[0]
        lane_half_width = 2.0  # m, half of highway-env's 4 m lane
        ahead = present[1:] & (dx > 0.0) & (np.abs(dy) < lane_half_width)
        if not ahead.any():
            return None
        index = np.flatnonzero(ahead)[np.argmin(dx[ahead])]
        vehicle_length = 5.0  # m
        return float(dx[index] - vehicle_length), float(-dvx[index])

    def act(self, observation: Any) -> Any:
        """Return the action for ``observation`` (see the class docstring)."""
        if self._env is None:
            raise RuntimeError("SpeedLaneKeepingController.act called before reset")
        columns = self._decode(observation)
        if columns is None or "vx" not in columns:
            return _neutral_action(self._env)
        speed = float(np.hypot(columns["vx"][0], columns.get("vy", np.zeros(1))[0]))
        desired = self.target_speed
        lead = self._lead_vehicle(columns)
        danger = False
        if lead is not None:
            gap, closing = lead
            too_close = gap < self.time_gap * max(speed, 1.0)
            ttc = gap / closing if closing > 1e-6 else np.inf
            danger = too_close or ttc < self.min_time_to_collision
        if isinstance(self._env.action_space, gym.spaces.Box):
            acceleration = -1.0 if danger else self.speed_gain * (desired - speed) / 5.0
            action = np.zeros(self._env.action_space.shape, dtype=self._env.action_space.dtype)
            action[0] = np.clip(acceleration, -1.0, 1.0)
            return action
        if danger or speed > desired + self.speed_tolerance:
            name = "SLOWER"
        elif speed < desired - self.speed_tolerance:
            name = "FASTER"
        else:
            name = "IDLE"
        index = _meta_action_index(self._env, name)
        return index if index is not None else _neutral_action(self._env)


def load_sb3_model(path: str | Path) -> Any:
    """Load a stable-baselines3 model from ``model.zip``.

    The algorithm is read from ``training.json`` next to the file (written by
    :func:`radar_ego_env.evaluation.training.train.train`), else each SB3 algorithm is tried.

    Raises:
        ValueError: the file is missing or no SB3 algorithm can load it.
        ImportError: stable-baselines3 is not installed.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"model file not found: {path}")
    sb3 = import_sb3()

    candidates = ["PPO", "DQN", "A2C", "SAC", "TD3", "DDPG"]
    meta = path.with_name("training.json")
    if meta.is_file():
        try:
            algo = str(json.loads(meta.read_text())["algo"]).upper()
            candidates.insert(0, algo)
        except (KeyError, ValueError):
            pass
    errors = []
    for name in dict.fromkeys(candidates):
        cls = getattr(sb3, name, None)
        if cls is None:
            continue
        try:
            # The saved policy object does the predicting, so the first algorithm class
            # that loads the file acts exactly as the trained model.
            return cls.load(str(path), device="cpu")
        except Exception as err:
            errors.append(f"{name}: {err}")
    raise ValueError(f"cannot load {path} as a stable-baselines3 model ({'; '.join(errors)})")


def _load_normalization(path: Path) -> Any:
    """The ``VecNormalize`` statistics saved beside ``model.zip`` (None if there are none).

    Only its ``normalize_obs`` is used (running mean and variance, clipping), so it is
    unpickled without an env, frozen.
    """
    import pickle

    stats = path.with_name(NORMALIZATION)
    if not stats.is_file():
        return None
    with stats.open("rb") as handle:
        normalization = pickle.load(handle)
    normalization.training = False
    return normalization


def _layout(space: gym.Space) -> Any:
    """A space's shape, or ``{key: shape}`` for a dict space."""
    if isinstance(space, gym.spaces.Dict):
        return {key: sub.shape for key, sub in space.spaces.items()}
    return space.shape


class SB3Policy:
    """A stable-baselines3 model acting deterministically.

    Args:
        path: the ``model.zip`` to load.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self.model = load_sb3_model(self.path)
        self.normalization = _load_normalization(self.path)

    SETTLE_TIME = 0.0
    """s of start transient left out of the control metrics (set by :meth:`reset`)."""

    def reset(self, env: gym.Env, seed: int) -> None:
        """Check that the model's observation space matches ``env``'s.

        On ``lane-keeping-v0`` (a dict observation with ``state`` and ``reference_state``)
        the control metrics skip the scenario's start transient, as for the built-in
        ``lane-keeping`` controller (``LaneKeepingController.SETTLE_TIME``).
        """
        model_space, env_space = self.model.observation_space, env.observation_space
        if _layout(model_space) != _layout(env_space):
            raise ValueError(
                f"model {self.path} expects observations {_layout(model_space)}, the "
                f"environment gives {_layout(env_space)} (evaluate with the --config and "
                "--ego-motion it was trained with: see its training.json)"
            )
        if isinstance(env_space, gym.spaces.Dict) and {"state", "reference_state"} <= set(
            env_space.spaces
        ):
            from radar_ego_env.evaluation.agents.controllers import LaneKeepingController

            self.SETTLE_TIME = LaneKeepingController.SETTLE_TIME
        else:
            self.SETTLE_TIME = 0.0

    def act(self, observation: Any) -> Any:
        """Predict the deterministic action.

        A NaN in an array observation (a lane-camera dropout of the driving conditions)
        reads as the training envs' fill value; a model trained with ``normalize`` sees
        its observations through the saved ``VecNormalize`` statistics.
        """
        if isinstance(observation, np.ndarray) and observation.dtype.kind == "f":
            observation = np.nan_to_num(observation, nan=DROPOUT_FILL)
        if self.normalization is not None:
            observation = self.normalization.normalize_obs(observation)
        action, _ = self.model.predict(observation, deterministic=True)
        if isinstance(action, np.ndarray) and action.shape == ():
            return int(action)
        return action


TARGET_SPEED_POLICIES: tuple[str, ...] = ("controller", "pilot")
"""Built-in policies with a target speed (``make_policy(..., target_speed=)``)."""


def check_target_speed(spec: str, target_speed: float | None) -> None:
    """Raise ``ValueError`` (one line) for a target speed that is not a positive number of
    m/s, or one given to a policy without a target speed (None is always fine)."""
    if target_speed is None:
        return
    name = str(spec).strip()
    if name not in TARGET_SPEED_POLICIES:
        raise ValueError(
            f"--target-speed sets the speed the {' or '.join(TARGET_SPEED_POLICIES)} holds; "
            f"--policy {name} has no target speed"
        )
    if isinstance(target_speed, bool) or not np.isfinite(target_speed) or target_speed <= 0:
        raise ValueError(f"--target-speed must be a positive number of m/s, got {target_speed!r}")


def make_policy(spec: str, target_speed: float | None = None) -> Policy:
    """Build a policy from a name in :data:`BUILTIN_POLICIES` or a path to ``model.zip``.

    ``target_speed`` (m/s, :data:`TARGET_SPEED_POLICIES` only): the speed the controller
    or pilot holds; None: its default (25 m/s for the controller, 20 m/s for the pilot).

    Raises:
        ValueError: an unknown name, a missing / unloadable model file, a bad target speed
            or one for a policy without a target speed.
    """
    name = str(spec).strip()
    check_target_speed(name, target_speed)
    speed = {} if target_speed is None else {"target_speed": float(target_speed)}
    if name == "idle":
        return IdlePolicy()
    if name == "random":
        return RandomPolicy()
    if name == "controller":
        return SpeedLaneKeepingController(**speed)
    if name in ("pilot", "lane-keeping"):
        # continuous-action controllers (evaluation/agents/controllers.py, docs/controllers.md)
        from radar_ego_env.evaluation.agents.controllers import (
            LaneKeepingController,
            PilotController,
        )

        return PilotController(**speed) if name == "pilot" else LaneKeepingController()
    if name.endswith(".zip") or Path(name).suffix or "/" in name:
        return SB3Policy(name)
    raise ValueError(
        f"unknown policy {spec!r}: use one of {', '.join(BUILTIN_POLICIES)} or a path to model.zip"
    )
