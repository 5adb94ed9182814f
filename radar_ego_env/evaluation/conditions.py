"""Driving conditions in which the ego motion is information: named presets for evaluate.

In highway-env's kinematic car a controller's own model predicts its motion exactly, so a
measured ego motion (truth or radar) tells it nothing it does not know and the blind arm
drives as the truth arm does. Each preset therefore contains something no model predicts,
applied identically in every arm (truth, radar, blind) of an evaluation, under the same
seeds, by :class:`DrivingConditions` around the env:

* ``lane-dropout``: the lane camera loses the markings (the ego row's ``lat_off`` and
  ``ang_off`` become NaN) for 3 s at a time, first 5 s after reset, then after gaps of
  3-7 s (seeded per episode), in gusty crosswind: a road-wheel steering disturbance that
  moves linearly, over 2 s each, between gust peaks drawn uniformly in +-0.012 rad (up to
  1 m/s^2 of lateral acceleration at 20 m/s: a strong gust, as behind a truck or on a
  bridge). Through a dropout the controller must
  dead-reckon its lane offset from the ego motion; a constant pull would not do: the
  blind controller's curvature estimate learns it like an integrator while the camera
  sees.
* ``low-friction``: patches of 60 m in every 200 m of road (their phase seeded per
  episode) where the tyres deliver only half the commanded steering (understeer on a
  low-friction surface). The motion the radar measures and the truth are the car's real
  motion; the controller's model expects the full steering.
* ``curves``: curved roads (refused on a scenario whose lanes are all straight, e.g.
  ``highway-fast-v0``: use ``racetrack-v1``) with 20 % understeer everywhere (the tyres
  at cornering slip give less than the kinematic model's lateral force).

Presets combine (``--conditions low-friction,lane-dropout``): each effect applies; the
steering factors multiply and the offsets add. ``info["conditions"]`` of every step says
what applied (``lane_camera`` 1/0, ``steering_factor``, ``steering_offset`` rad), and
``info["control"]["lane_camera"]`` carries the camera flag to the control metrics.

The radar's own ``radar={"side_slip": ...}`` injection moves the car in the radar run
only (the truth env has no radar scene), so it is not used here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

__all__ = [
    "CONDITION_PRESETS",
    "ConditionSettings",
    "DrivingConditions",
    "parse_conditions",
]


@dataclass(frozen=True)
class ConditionSettings:
    """The combined effect of one or more presets (module docstring).

    Attributes:
        steering_offset: rad added to the road-wheel steering everywhere.
        steering_factor: fraction of the commanded steering the tyres deliver everywhere.
        patch_factor: fraction delivered on a low-friction patch (1: no patches).
        patch_length: m of each patch; patch_period: m from one patch to the next.
        dropout_first: s after reset of the first lane-camera dropout (None: none).
        dropout_duration: s of each dropout; dropout_gap: (min, max) s between dropouts.
        curved_road: the scenario must have curved lanes.
        gust_amplitude: rad of road-wheel steering a crosswind gust is worth at most (0:
            no gusts); each ``gust_period`` s a new gust, uniform in +-amplitude.
    """

    steering_offset: float = 0.0
    steering_factor: float = 1.0
    patch_factor: float = 1.0
    patch_length: float = 60.0
    patch_period: float = 200.0
    dropout_first: float | None = None
    dropout_duration: float = 3.0
    dropout_gap: tuple[float, float] = (3.0, 7.0)
    curved_road: bool = False
    gust_amplitude: float = 0.0
    gust_period: float = 2.0


CONDITION_PRESETS: dict[str, dict[str, Any]] = {
    "lane-dropout": {"dropout_first": 5.0, "gust_amplitude": 0.012},
    "low-friction": {"patch_factor": 0.5},
    "curves": {"curved_road": True, "steering_factor": 0.8},
}
"""Preset name -> the :class:`ConditionSettings` fields it sets."""


def parse_conditions(names: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"low-friction,lane-dropout"`` (or a list) -> validated, sorted, unique names.

    Raises:
        ValueError: an unknown preset (one line, naming the known ones).
    """
    if names is None:
        return ()
    items = names.split(",") if isinstance(names, str) else list(names)
    items = [str(n).strip() for n in items if str(n).strip()]
    unknown = [n for n in items if n not in CONDITION_PRESETS]
    if unknown:
        raise ValueError(
            f"unknown condition {unknown[0]!r}; presets: {', '.join(CONDITION_PRESETS)}"
        )
    return tuple(sorted(set(items)))


def combine(names: Sequence[str]) -> ConditionSettings:
    """The :class:`ConditionSettings` of several presets together."""
    offset, factor, patch, first, curved, gust = 0.0, 1.0, 1.0, None, False, 0.0
    for name in parse_conditions(names):
        preset = CONDITION_PRESETS[name]
        offset += preset.get("steering_offset", 0.0)
        factor *= preset.get("steering_factor", 1.0)
        patch *= preset.get("patch_factor", 1.0)
        first = preset.get("dropout_first", first)
        curved = curved or preset.get("curved_road", False)
        gust = max(gust, preset.get("gust_amplitude", 0.0))
    return ConditionSettings(
        gust_amplitude=gust,
        steering_offset=offset,
        steering_factor=factor,
        patch_factor=patch,
        dropout_first=first,
        curved_road=curved,
    )


def _steering_layout(env: gym.Env) -> tuple[int, float]:
    """(index of the steering in the action, half-width of its range in rad)."""
    action_type = getattr(env.unwrapped, "action_type", None)
    steering_range = getattr(action_type, "steering_range", None)
    if steering_range is None or not getattr(action_type, "lateral", False):
        raise ValueError(
            "driving conditions act on the steering: they need a ContinuousAction with "
            "lateral control (--policy pilot or lane-keeping)"
        )
    low, high = (float(v) for v in steering_range)
    if not math.isclose(low, -high):
        raise ValueError(f"driving conditions need a symmetric steering range, got {low, high}")
    return int(env.action_space.shape[0]) - 1, high


def _lane_columns(env: gym.Env) -> tuple[int, int]:
    """Columns of ``lat_off`` and ``ang_off`` in the Kinematics observation."""
    observation = env.unwrapped.config.get("observation") or {}
    features = list(observation.get("features") or [])
    if observation.get("type") != "Kinematics" or not {"lat_off", "ang_off"} <= set(features):
        raise ValueError(
            "lane-dropout hides the lane camera's lat_off and ang_off: it needs a Kinematics "
            "observation with those features (--policy pilot)"
        )
    return features.index("lat_off"), features.index("ang_off")


def _has_curves(env: gym.Env) -> bool:
    road = getattr(env.unwrapped, "road", None)
    for lane in road.network.lanes_list() if road is not None else []:
        length = float(min(getattr(lane, "length", 0.0), 1e4))
        s = np.linspace(0.0, length, 9)
        headings = np.unwrap([float(lane.heading_at(si)) for si in s])
        if np.ptp(headings) > 0.05:
            return True
    return False


class DrivingConditions(gym.Wrapper):
    """Apply :class:`ConditionSettings` to an env: steering disturbances, camera dropouts.

    Wrap the outermost env of each arm (around :class:`~radar_ego_env.wrappers.ControlProbe`
    so the probe records the steering the car really gets). The schedule (dropout times,
    patch phase) is drawn at ``reset(seed=...)`` from ``np.random.default_rng([seed,
    19])``: the same in every arm of an episode.

    Args:
        env: a highway-env env with ``ContinuousAction`` steering.
        conditions: preset names (:data:`CONDITION_PRESETS`).
        dropout_fill: what a hidden ``lat_off`` / ``ang_off`` reads (default NaN, which
            the built-in pilot understands; a number for a learned policy, whose network
            cannot take NaN).

    Raises:
        ValueError: an unknown preset, or an env the presets cannot act on (at reset).
    """

    def __init__(
        self, env: gym.Env, conditions: Sequence[str], dropout_fill: float | None = None
    ) -> None:
        super().__init__(env)
        self.dropout_fill = dropout_fill
        self.names = parse_conditions(conditions)
        self.condition_settings = combine(self.names)
        self._dropouts: list[tuple[float, float]] = []
        self._patch_phase = 0.0
        self._time = 0.0
        self._dt = 1.0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env and draw this episode's schedule from ``seed``."""
        obs, info = self.env.reset(seed=seed, options=options)
        self._steering_index, self._half_range = _steering_layout(self.env)
        if self.condition_settings.dropout_first is not None:
            self._lane_cols = _lane_columns(self.env)
        if self.condition_settings.curved_road and not _has_curves(self.env):
            raise ValueError(
                "the curves condition needs a road with curved lanes (e.g. racetrack-v1); "
                f"{self.env.unwrapped.spec.id if self.env.unwrapped.spec else 'this env'} "
                "has only straight ones"
            )
        rng = np.random.default_rng([0 if seed is None else int(seed), 19])
        self._patch_phase = float(rng.uniform(0.0, self.condition_settings.patch_period))
        self._dropouts = []
        if self.condition_settings.dropout_first is not None:
            start = self.condition_settings.dropout_first
            while start < 3600.0:
                self._dropouts.append((start, start + self.condition_settings.dropout_duration))
                start += self.condition_settings.dropout_duration + float(
                    rng.uniform(*self.condition_settings.dropout_gap)
                )
        gusts = int(3600.0 / self.condition_settings.gust_period) + 2
        amplitude = self.condition_settings.gust_amplitude
        self._gusts = rng.uniform(-amplitude, amplitude, gusts) if amplitude else np.zeros(2)
        if amplitude:
            self._gusts[0] = 0.0  # calm at reset
        self._dt = 1.0 / float(self.env.unwrapped.config["policy_frequency"])
        self._time = 0.0
        return self._observe(obs, info)

    def _steering_disturbance(self) -> float:
        """rad added to the steering now: the constant offset and the current gust."""
        gust = 0.0
        if self.condition_settings.gust_amplitude:  # linear between gust peaks: a 2 s rise, no jump
            phase = self._time / self.condition_settings.gust_period
            index = min(int(phase), self._gusts.size - 2)
            w = min(phase - index, 1.0)
            gust = float((1.0 - w) * self._gusts[index] + w * self._gusts[index + 1])
        return self.condition_settings.steering_offset + gust

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step with the disturbed steering; the observation without the camera if it is out."""
        factor = self._steering_factor()
        action = np.array(action, dtype=float, copy=True).reshape(-1)
        steering = action[self._steering_index] * factor
        disturbance = self._steering_disturbance()
        steering += disturbance / self._half_range
        action[self._steering_index] = steering
        obs, reward, terminated, truncated, info = self.env.step(action.astype(np.float32))
        self._time += self._dt
        info = dict(info)
        info["conditions"] = {
            "steering_factor": factor,
            "steering_offset": disturbance,
        }
        obs, info = self._observe(obs, info)
        return obs, reward, terminated, truncated, info

    def _steering_factor(self) -> float:
        factor = self.condition_settings.steering_factor
        settings = self.condition_settings
        if settings.patch_factor != 1.0:
            x = float(self._position_x())
            if (x + self._patch_phase) % settings.patch_period < settings.patch_length:
                factor *= settings.patch_factor
        return factor

    def _position_x(self) -> float:
        from radar_ego_env import highway

        return float(highway.centre_pose_iso(self.env.unwrapped.vehicle)[0])  # x: same axis

    def camera_visible(self) -> bool:
        """Whether the lane camera sees the markings now."""
        return not any(a <= self._time + 1e-9 < b for a, b in self._dropouts)

    def _observe(self, obs: Any, info: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
        visible = self.camera_visible()
        if self.condition_settings.dropout_first is not None and not visible:
            obs = np.array(obs, dtype=np.float32, copy=True)
            fill = np.nan if self.dropout_fill is None else float(self.dropout_fill)
            obs[0, list(self._lane_cols)] = fill
        info = dict(info)
        conditions = dict(info.get("conditions") or {})
        conditions["lane_camera"] = float(visible)
        info["conditions"] = conditions
        if isinstance(info.get("control"), dict):
            info["control"] = {**info["control"], "lane_camera": float(visible)}
        return obs, info
