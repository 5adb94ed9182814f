"""A wrapper that attaches Doppler radars to every controlled vehicle of a multi-agent env."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from radar_ego_env import highway
from radar_ego_env.highway.multi_agent import (
    controlled_vehicle_views,
    is_multi_agent,
    n_controlled_vehicles,
)
from radar_ego_env.wrappers._display import ensure_runtime_dir
from radar_ego_env.wrappers.radar_sensor import RADAR_SEED_STREAM
from radar_ego_env.wrappers.vehicle_radars import VehicleRadars

__all__ = ["ROAD_SEED_STREAM", "MultiAgentRadarSensor", "per_vehicle", "vehicle_radar_rng"]

#: Stream id mixed into the env seed for the road's reflectors (shared by all vehicles).
ROAD_SEED_STREAM = 0x50AD

#: Radar keys that describe the road, not the car: equal for every vehicle.
ROAD_KEYS = ("reflector_spacing", "reflector_offset", "reflector_jitter")


def per_vehicle(value: Any, count: int, name: str) -> list[Any]:
    """``count`` settings from one for all (a dict or ``None``) or a list of one per vehicle.

    Raises:
        ValueError: a list of another length, or entries that are neither dicts nor ``None``.
    """
    if value is None or isinstance(value, dict):
        return [value] * count
    if isinstance(value, Sequence) and not isinstance(value, str):
        items = list(value)
        if len(items) != count:
            raise ValueError(
                f"{name} lists {len(items)} settings for {count} controlled vehicles; "
                f"give one dict for all or one per vehicle"
            )
        for i, item in enumerate(items):
            if item is not None and not isinstance(item, dict):
                raise ValueError(f"{name}[{i}] must be a dict or None, got {type(item).__name__}")
        return items
    raise ValueError(
        f"{name} must be a dict (all vehicles) or a list of dicts (one per vehicle), "
        f"got {type(value).__name__}"
    )


def vehicle_radar_rng(seed: int | None, index: int) -> np.random.Generator:
    """Radar noise generator of controlled vehicle ``index`` for an env seed: child
    ``index`` of the radar stream's ``SeedSequence`` (independent of the env's, the road's
    and every other vehicle's)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(
        np.random.SeedSequence(seed, spawn_key=(RADAR_SEED_STREAM, int(index)))
    )


def _road_rng(seed: int | None) -> np.random.Generator:
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ROAD_SEED_STREAM,)))


class MultiAgentRadarSensor(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Attach radars to every controlled vehicle; ``info["radar"]`` is a tuple of their cycles.

    The multi-agent counterpart of :class:`~radar_ego_env.wrappers.RadarSensor`, for an env
    that observes each controlled vehicle (highway-env's ``MultiAgentObservation``, e.g.
    ``intersection-multi-agent-v2`` or any scenario configured with ``controlled_vehicles:
    N``). Each vehicle carries its own radars (by default the same four corner radars),
    with its own mounts, timing and faults when ``radar``/``faults`` are lists of one dict
    per vehicle (one dict: the same for all), its own schedule and its own noise stream
    (child ``k`` of the env seed's radar stream, :func:`vehicle_radar_rng`). Every
    vehicle's radars see all other vehicles, the other controlled ones included, as moving
    targets, and the same roadside reflectors (drawn once per road from the road's own
    stream, :data:`ROAD_SEED_STREAM`; the road keys :data:`ROAD_KEYS` must therefore be
    equal for all). The traffic under a seed is the base env's.

    ``info["radar"]`` is a tuple in controlled-vehicle order (as highway-env's
    ``info["agents_rewards"]``) of each vehicle's :class:`~radar_ego_env.wrappers.info.
    RadarInfo`, with the keys and meanings of the single-agent one.

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import MultiAgentRadarSensor
        >>> base = gym.make("intersection-multi-agent-v2").unwrapped
        >>> env = MultiAgentRadarSensor(base, faults=[{}, {"dropout_sensors": [0]}])
        >>> obs, info = env.reset(seed=0)
        >>> len(obs), len(info["radar"])
        (2, 2)
        >>> obs, *_, info = env.step(env.action_space.sample())
        >>> bool(np.any(info["radar"][1]["sensor"] == 0))
        False

    Change logs:
        v0.2.0: initial version.
    """

    def __init__(
        self,
        env: gym.Env,
        radar: dict[str, Any] | list[dict[str, Any] | None] | None = None,
        faults: dict[str, Any] | list[dict[str, Any] | None] | None = None,
        seed: int | None = None,
    ) -> None:
        """Wrap ``env``.

        Args:
            env: a highway-env env observing its controlled vehicles
                (``MultiAgentObservation``).
            radar: sensor settings (:meth:`RadarConfig.default_config` keys) for all
                vehicles, or a list of one per controlled vehicle.
            faults: fault injection for all vehicles, or a list of one per vehicle.
            seed: seed of the radar generators when ``reset`` is called without a seed.

        Raises:
            ValueError: not a multi-agent highway-env env, lists of the wrong length,
                different road keys, or invalid settings.
        """
        gym.utils.RecordConstructorArgs.__init__(self, radar=radar, faults=faults, seed=seed)
        gym.Wrapper.__init__(self, env)
        if getattr(env.unwrapped, "render_mode", None) is not None:
            ensure_runtime_dir()
        if not highway.is_highway_env(env) or not is_multi_agent(env):
            raise ValueError(
                "MultiAgentRadarSensor needs a highway-env env with a MultiAgentObservation "
                f"(got {type(env.unwrapped).__name__}); use RadarSensor for one vehicle"
            )
        self._radar, self._faults = radar, faults
        self._seed = seed
        self._substeps = 0
        self._road: np.random.Generator | None = None
        self._hook = highway.SubstepHook(self._on_substep)
        self.vehicle_radars = self._build(n_controlled_vehicles(env))
        """One :class:`~radar_ego_env.wrappers.vehicle_radars.VehicleRadars` per
        controlled vehicle, in the env's order."""

    def _build(self, count: int) -> tuple[VehicleRadars, ...]:
        simulation_frequency, _ = highway.frequencies(self.env)
        radars = per_vehicle(self._radar, count, "radar")
        faults = per_vehicle(self._faults, count, "faults")
        built = tuple(
            VehicleRadars(r, f, 1.0 / simulation_frequency)
            for r, f in zip(radars, faults, strict=True)
        )
        for key in ROAD_KEYS:
            values = {getattr(v.radar_config, key) for v in built}
            if len(values) > 1:
                raise ValueError(
                    f"radar {key!r} describes the road, so it must be the same for every "
                    f"vehicle; got {sorted(values)}"
                )
        return built

    @property
    def n_vehicles(self) -> int:
        """The number of controlled vehicles with radars."""
        return len(self.vehicle_radars)

    def set_faults(self, faults: dict[str, Any] | list[dict[str, Any] | None] | None) -> None:
        """Change the fault injection of all vehicles (a dict) or of each (a list) from the
        next cycle on (the mounting-yaw errors are fixed at construction)."""
        for radars, item in zip(
            self.vehicle_radars, per_vehicle(faults, self.n_vehicles, "faults"), strict=True
        ):
            radars.set_faults(item)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env, then every vehicle's radar scene; each scans once at reset."""
        for radars in self.vehicle_radars:
            radars.flush()
        obs, info = self.env.reset(seed=seed, options=options)
        count = n_controlled_vehicles(self.env)
        if count != self.n_vehicles:  # the env was reconfigured
            self.vehicle_radars = self._build(count)
        for k, radars in enumerate(self.vehicle_radars):
            if seed is not None:
                radars.rng = vehicle_radar_rng(seed, k)
            elif radars.rng is None:
                radars.rng = vehicle_radar_rng(self._seed, k)
        if seed is not None:
            self._road = _road_rng(seed)
        elif self._road is None:
            self._road = _road_rng(self._seed)
        road_seed = int(self._road.integers(2**63))
        self._hook.attach(self.env)
        simulation_frequency, _ = highway.frequencies(self.env)
        self._substeps = 0
        for radars, view in zip(
            self.vehicle_radars, controlled_vehicle_views(self.env), strict=True
        ):
            radars.road_rng = np.random.default_rng(road_seed)  # the same road for all
            radars.reset(view, 1.0 / simulation_frequency)
        return obs, self._add_info(info)

    def step(self, action: Any) -> tuple[Any, Any, Any, Any, dict[str, Any]]:
        """Step the env; every vehicle's radar cycles of every sub-step are captured."""
        self._hook.attach(self.env)
        views = controlled_vehicle_views(self.env)
        previous = [r.begin_step(v) for r, v in zip(self.vehicle_radars, views, strict=True)]
        obs, reward, terminated, truncated, info = self.env.step(action)
        for radars, before in zip(self.vehicle_radars, previous, strict=True):
            radars.end_step(before)
        return obs, reward, terminated, truncated, self._add_info(info)

    def render(self) -> Any:
        """Render with every controlled vehicle's fields of view and detections on top."""
        ensure_runtime_dir()
        frame = self.env.render()
        if not highway.overlays.can_draw(self.env):
            return frame
        for radars, view in zip(
            self.vehicle_radars, controlled_vehicle_views(self.env), strict=True
        ):
            radars.draw(view)
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _on_substep(self, dt: float) -> None:
        """The sub-step hook: each vehicle's radars capture their cycles of it."""
        self._substeps += 1
        views = controlled_vehicle_views(self.env)
        for radars, view in zip(self.vehicle_radars, views, strict=True):
            radars.on_substep(view, dt, self._substeps)

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["radar"] = tuple(radars.info() for radars in self.vehicle_radars)
        return info
