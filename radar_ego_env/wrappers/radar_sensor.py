"""A wrapper that attaches Doppler radars to any highway-env env and records every sub-step."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from numpy.typing import NDArray

from radar_ego_env import highway
from radar_ego_env.radar import CycleTruth, RadarConfig, RadarCycle, RadarSchedule
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.wrappers._display import ensure_runtime_dir
from radar_ego_env.wrappers.info import RadarInfo
from radar_ego_env.wrappers.vehicle_radars import VehicleRadars

__all__ = ["RadarInfo", "RadarSensor"]

#: Stream id mixed into the env seed for the radar's own generator (never the env's).
RADAR_SEED_STREAM = 0x5ADA


def radar_rng(seed: int | None) -> np.random.Generator:
    """Radar noise generator for an env seed (independent of the env's own ``np_random``)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(RADAR_SEED_STREAM,)))


class RadarSensor(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Attach radars to a highway-env env and publish each radar cycle in ``info["radar"]``.

    By default (``radar={"timing": "async"}``) each radar scans on its own clock
    (``cycle_rates_hz``, ``cycle_phases_s``; default 13-20 Hz, independent of the env's
    ``simulation_frequency``), every cycle on the scene interpolated to its time between
    the snapshots at the ends of highway-env's sub-steps (the adapter's
    :class:`~radar_ego_env.highway.SubstepHook`;
    :meth:`~radar_ego_env.highway.HighwayRadarScene.capture_between`); ``cycle_sensors``
    says which radars scanned in each cycle. With ``radar={"timing": "substep"}`` a cycle
    of all radars is simulated after every simulation sub-step, so the cycle rate is the
    env's ``simulation_frequency``. Which radars fire when is the
    :class:`~radar_ego_env.radar.RadarSchedule`'s to say (``schedule``, rebuilt at every
    reset). The hook only captures the scene of each cycle
    (:meth:`~radar_ego_env.highway.HighwayRadarScene.capture`, ``capture_between``); the
    cycles of a step are simulated together when the step returns, in one vectorised pass
    (:meth:`~radar_ego_env.highway.HighwayRadarScene.sample`), faults included; the cycle
    at reset goes the same way. ``info["radar"]`` (a :class:`RadarInfo`, see
    :mod:`radar_ego_env.wrappers.info`) holds every cycle of the step: the measurements
    (``cycles``, :class:`~radar_ego_env.radar.RadarCycle`, what an estimator may read) and,
    apart, their truth (``truth``, :class:`~radar_ego_env.radar.CycleTruth`: the true ego
    motion and pose, the detections' labels 0 stationary / 1 moving / 2 clutter), plus
    ``cycle_times``, ``cycle_sensors``, ``cycle_sensors_down``, the ``schedule``; and the
    latest cycle's measurements as arrays (``sensor``, ``azimuth`` rad in the sensor frame,
    ``range`` m, ``radial_velocity`` m/s positive receding, ``mounts`` (M, 3) as the
    estimator should believe them), ``n_cycles``, ``sensors_down`` and the simulated noise
    ``sigma_azimuth`` rad, ``sigma_velocity`` m/s. ``step_cycles`` is the tuple of the last
    step's cycles, ``step_truths`` their truths.

    The radar noise draws from its own generator seeded from the env seed, so the traffic
    under a seed is exactly the base env's. Faults (:class:`~radar_ego_env.radar.faults.
    FaultSettings`, :meth:`default_faults`): radars
    dropping out, a mounting-yaw error (the radars' true boresights differ from the
    reported ``mounts`` by ``mount_yaw_error``), bursts of clutter.

    Examples:
        >>> import gymnasium as gym
        >>> import highway_env
        >>> from radar_ego_env.wrappers import RadarSensor
        >>> base = gym.make("highway-fast-v0", config={"vehicles_count": 5}).unwrapped
        >>> env = RadarSensor(base, radar={"clutter_per_scan": 0}, faults={"dropout_sensors": [1]})
        >>> obs, info = env.reset(seed=0)
        >>> info["radar"]["mounts"].shape
        (4, 3)
        >>> obs, *_, info = env.step(env.action_space.sample())
        >>> info["radar"]["timing"], len(env.step_cycles)  # each radar on its own clock
        ('async', 67)
        >>> bool(np.any(info["radar"]["sensor"] == 1))
        False

    Change logs:
        v0.1.0: initial version.
    """

    def __init__(
        self,
        env: gym.Env,
        radar: dict[str, Any] | None = None,
        faults: dict[str, Any] | None = None,
        seed: int | None = None,
    ) -> None:
        """Wrap ``env``.

        Args:
            env: a highway-env env (registered or user-made; any wrapper around one).
            radar: sensor settings overriding :meth:`RadarConfig.default_config`.
            faults: fault injection overriding :meth:`default_faults`.
            seed: seed of the radar generator when ``reset`` is called without a seed.

        Raises:
            ValueError: ``env`` is not a highway-env env, or invalid ``radar``/``faults``.
        """
        gym.utils.RecordConstructorArgs.__init__(self, radar=radar, faults=faults, seed=seed)
        gym.Wrapper.__init__(self, env)
        if getattr(env.unwrapped, "render_mode", None) is not None:
            ensure_runtime_dir()  # before SDL starts (headless: no XDG_RUNTIME_DIR line)
        if not highway.is_highway_env(env):
            raise ValueError(
                f"RadarSensor needs a highway-env env (AbstractEnv), got "
                f"{type(env.unwrapped).__name__}"
            )
        simulation_frequency, _ = highway.frequencies(env)
        self.radars = VehicleRadars(radar, faults, 1.0 / simulation_frequency)
        """The ego's radars (:class:`~radar_ego_env.wrappers.vehicle_radars.VehicleRadars`)."""
        self._hook = highway.SubstepHook(self._on_substep)
        self._seed = seed
        self._substeps = 0

    # ------------------------------------------------------------------ configuration
    @staticmethod
    def default_faults() -> dict[str, Any]:
        """Fault injection settings and their defaults (all off): see :class:`FaultSettings`."""
        return FaultSettings.default_config()

    def set_faults(self, faults: dict[str, Any] | None) -> None:
        """Change the fault injection from the next cycle on (e.g. a radar failing mid-run).

        The mounting-yaw error is fixed at construction (it moves the simulated radars).

        Raises:
            ValueError: invalid ``faults``, or a different ``mount_yaw_error``.
        """
        self.radars.set_faults(faults)

    @property
    def radar_config(self) -> RadarConfig:
        """The radar settings as given (the ``mounts`` the estimator is told)."""
        return self.radars.radar_config

    @property
    def true_radar_config(self) -> RadarConfig:
        """The settings the radars really have (the faults' mount-yaw errors applied)."""
        return self.radars.true_radar_config

    @property
    def mounts(self) -> NDArray[np.float64]:
        """``(M, 3)`` the mounts the cycles report."""
        return self.radars.mounts

    @property
    def faults(self) -> FaultSettings:
        """The fault injection in force (:class:`FaultSettings`)."""
        return self.radars.faults

    @property
    def scene(self) -> highway.HighwayRadarScene:
        """The radar scene of the true radars."""
        return self.radars.scene

    @property
    def schedule(self) -> RadarSchedule:
        """When each radar fires (:class:`~radar_ego_env.radar.RadarSchedule`)."""
        return self.radars.schedule

    @property
    def timing(self) -> str:
        """``"substep"`` or ``"async"``: the radar timing (:attr:`schedule` says when each
        radar fires)."""
        return self.radars.schedule.timing

    @property
    def step_cycles(self) -> tuple[RadarCycle, ...]:
        """The cycles of the last ``step`` (the single cycle of ``reset``), oldest first."""
        self.radars.flush()
        return tuple(self.radars.cycles)

    @property
    def step_truths(self) -> tuple[CycleTruth, ...]:
        """The truths of :attr:`step_cycles`, in the same order."""
        self.radars.flush()
        return tuple(self.radars.truths)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env, then the radar scene; the first cycle is scanned at reset."""
        radars = self.radars
        radars.flush()  # sub-steps run outside step() draw as they always did
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            radars.rng = radar_rng(seed)
        elif radars.rng is None:
            radars.rng = radar_rng(self._seed)
        self._hook.attach(self.env)
        simulation_frequency, _ = highway.frequencies(self.env)
        self._substeps = 0
        radars.reset(self.env, 1.0 / simulation_frequency)
        return obs, self._add_info(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the env; the radars' cycles of every simulation sub-step are captured."""
        self._hook.attach(self.env)  # re-attaches if the road was rebuilt behind our back
        previous = self.radars.begin_step(self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.radars.end_step(previous)
        return obs, reward, terminated, truncated, self._add_info(info)

    def render(self) -> Any:
        """Render the env with the fields of view and the detections drawn on top.

        Detections are coloured by the simulator's label (an
        :class:`EgoMotionObservation` on top recolours them by its own estimate).
        """
        ensure_runtime_dir()  # render_mode may have been set after construction
        frame = self.env.render()
        if not self.radars.cycles or not highway.overlays.can_draw(self.env):
            return frame
        self.radars.draw(self.env)
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _on_substep(self, dt: float) -> None:
        """The sub-step hook: the radars capture the cycles the schedule has in it."""
        self._substeps += 1
        self.radars.on_substep(self.env.unwrapped, dt, self._substeps)

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["radar"] = self.radars.info()
        return info
