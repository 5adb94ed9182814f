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

__all__ = ["RadarInfo", "RadarSensor"]

#: Stream id mixed into the env seed for the radar's own generator (never the env's).
RADAR_SEED_STREAM = 0x5ADA


def radar_rng(seed: int | None) -> np.random.Generator:
    """Radar noise generator for an env seed (independent of the env's own ``np_random``)."""
    if seed is None:
        return np.random.default_rng()
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(RADAR_SEED_STREAM,)))


def _readonly(array: NDArray[Any]) -> NDArray[Any]:
    array.flags.writeable = False
    return array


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

    Example:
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
        if radar is not None and not isinstance(radar, dict):
            raise ValueError(f"radar must be a dict of RadarConfig keys, got {type(radar)}")
        self.radar_config = RadarConfig.from_dict(radar)
        self.mounts: NDArray[np.float64] = self.radar_config.mount_array
        self.faults = FaultSettings.from_dict(faults).check_radars(len(self.mounts))
        true_mounts = self.mounts.copy()
        true_mounts[:, 2] += self.faults.yaw_errors(len(self.mounts))
        self.true_radar_config = RadarConfig.from_dict(
            {**self.radar_config.to_dict(), "mounts": true_mounts}
        )
        self.scene = highway.HighwayRadarScene(self.true_radar_config)
        self._hook = highway.SubstepHook(self._on_substep)
        self._seed = seed
        self._rng: np.random.Generator | None = None
        simulation_frequency, _ = highway.frequencies(env)
        self.schedule = RadarSchedule.of(self.radar_config, 1.0 / simulation_frequency)
        """When each radar fires (:class:`~radar_ego_env.radar.RadarSchedule`)."""
        self._cycles: list[RadarCycle] = []
        self._truths: list[CycleTruth] = []
        self._down: list[tuple[int, ...]] = []
        self._scanned: list[tuple[int, ...]] = []
        self._substeps = 0
        self._snapshot: Any = None
        self._radar_arrays: dict[tuple[int, ...], NDArray[np.intp]] = {}
        # Cycles captured at sub-steps, simulated together once a step (_flush).
        self._pending: list[highway.CycleRequest] = []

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
        new = FaultSettings.from_dict(faults).check_radars(len(self.mounts))
        if not np.array_equal(
            new.yaw_errors(len(self.mounts)), self.faults.yaw_errors(len(self.mounts))
        ):
            raise ValueError("fault 'mount_yaw_error' is fixed at construction")
        self.faults = new

    @property
    def timing(self) -> str:
        """``"substep"`` or ``"async"``: the radar timing (:attr:`schedule` says when each
        radar fires)."""
        return self.schedule.timing

    @property
    def step_cycles(self) -> tuple[RadarCycle, ...]:
        """The cycles of the last ``step`` (the single cycle of ``reset``), oldest first."""
        self._flush()
        return tuple(self._cycles)

    @property
    def step_truths(self) -> tuple[CycleTruth, ...]:
        """The truths of :attr:`step_cycles`, in the same order."""
        self._flush()
        return tuple(self._truths)

    # ------------------------------------------------------------------ gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset the env, then the radar scene; the first cycle is scanned at reset."""
        self._flush()  # sub-steps run outside step() draw as they always did
        obs, info = self.env.reset(seed=seed, options=options)
        if seed is not None:
            self._rng = radar_rng(seed)
        elif self._rng is None:
            self._rng = radar_rng(self._seed)
        self.scene.reset(self.env, self._rng)
        self._hook.attach(self.env)
        simulation_frequency, _ = highway.frequencies(self.env)
        if self.schedule.substep_s != 1.0 / simulation_frequency:  # the env was reconfigured
            self.schedule = RadarSchedule.of(self.radar_config, 1.0 / simulation_frequency)
        self._start_step()
        self._substeps = 0
        # Every radar scans once at reset, through the same pass as every other cycle.
        self._capture([self.scene.capture(self.env, self._rng)], self.schedule.radars)
        self._flush()
        if not self.schedule.synchronous:
            self._snapshot = self.scene.snapshot(self.env)
        return obs, self._add_info(info)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step the env; the radars' cycles of every simulation sub-step are captured."""
        self._hook.attach(self.env)  # re-attaches if the road was rebuilt behind our back
        self._flush()
        previous = (self._cycles, self._truths, self._down, self._scanned)
        self._start_step()
        if not self.schedule.synchronous and not self.scene.holds(self.env, self._snapshot):
            # the same scene as the last sub-step's end, re-taken when its vehicles are
            # other objects (a pickled or deep-copied env, a reset behind our back)
            self._snapshot = self.scene.snapshot(self.env)
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._flush()  # the step's cycles, simulated in one pass
        if not self._cycles:  # no cycle in this step: keep publishing the last cycles
            self._cycles, self._truths, self._down, self._scanned = previous
        return obs, reward, terminated, truncated, self._add_info(info)

    def render(self) -> Any:
        """Render the env with the fields of view and the detections drawn on top.

        Detections are coloured by the simulator's label (an
        :class:`EgoMotionObservation` on top recolours them by its own estimate).
        """
        ensure_runtime_dir()  # render_mode may have been set after construction
        frame = self.env.render()
        if not self._cycles or not highway.overlays.can_draw(self.env):
            return frame
        highway.overlays.draw_radar(
            self.env,
            self._cycles[-1],
            self.mounts,
            self.radar_config.fov,
            self.radar_config.max_range,
            labels=self._truths[-1].label,
        )
        refreshed = highway.overlays.refresh_frame(self.env)
        return refreshed if refreshed is not None else frame

    # ------------------------------------------------------------------ internals
    def _start_step(self) -> None:
        self._cycles, self._truths, self._down, self._scanned = [], [], [], []
        self._pending = []

    def _on_substep(self, dt: float) -> None:
        """Capture the cycles the schedule has in this sub-step (simulated at the step's
        end, :meth:`_flush`): all radars at its end, or (asynchronous radars) each cycle on
        the scene interpolated between the snapshots at the sub-step's start and end."""
        self._substeps += 1
        env = self.env
        if dt > 0:
            self.scene.apply_side_slip(env, dt)
        start, end = (self._substeps - 1) * dt, self._substeps * dt
        due = self.schedule.between(start, end)
        if due and self.scene.needs_reset(env):
            self._flush()  # the old road's cycles draw before the new road's reflectors
            self.scene.reset(env, self._rng)
        if self.schedule.synchronous:
            self._capture([self.scene.capture(env, self._rng, end)], self.schedule.radars)
            return
        after = self.scene.snapshot(env)
        if due:
            arrays = [(time, self._radar_array(radars)) for time, radars in due]
            requests = self.scene.capture_between(self._snapshot, after, start, dt, arrays)
            self._pending.extend(requests)
            self._scanned.extend(radars for _, radars in due)
        self._snapshot = after

    def _capture(self, requests: list[highway.CycleRequest], radars: tuple[int, ...]) -> None:
        """Queue cycles of ``radars`` for the next :meth:`_flush` (their data come in order)."""
        self._pending.extend(requests)
        self._scanned.extend([radars] * len(requests))

    def _flush(self) -> None:
        """Simulate the captured cycles, in order, in one vectorised pass (faults included)."""
        if not self._pending:
            return
        requests, self._pending = self._pending, []
        sampled = self.scene.sample(requests, self._rng, self.faults, self.mounts)
        self._cycles.extend(sampled.cycles)
        self._truths.extend(sampled.truths)
        self._down.extend(sampled.sensors_down)

    def _radar_array(self, radars: tuple[int, ...]) -> NDArray[np.intp]:
        """The (read-only, shared) index array of a set of radars."""
        array = self._radar_arrays.get(radars)
        if array is None:
            array = self._radar_arrays[radars] = _readonly(np.array(radars, dtype=np.intp))
        return array

    def _add_info(self, info: dict[str, Any]) -> dict[str, Any]:
        cycle = self._cycles[-1]
        # Fresh arrays every call: users keep infos (rollout buffers), never share them.
        radar_info: dict[str, Any] = {
            name: np.array(value) for name, value in cycle.to_dict().items()
        }
        radar_info["n_cycles"] = len(self._cycles)
        radar_info["sensors_down"] = list(self._down[-1])
        radar_info["sigma_azimuth"] = float(self.radar_config.sigma_azimuth)
        radar_info["sigma_velocity"] = float(self.radar_config.sigma_velocity)
        radar_info["cycles"] = tuple(self._cycles)  # read-only arrays (the sampler's)
        radar_info["truth"] = tuple(self._truths)  # apart: never the estimator's input
        radar_info["cycle_times"] = _readonly(np.array([c.time for c in self._cycles], float))
        radar_info["cycle_sensors_down"] = tuple(self._down)
        radar_info["cycle_sensors"] = tuple(self._scanned)
        radar_info["schedule"] = self.schedule
        radar_info["timing"] = self.schedule.timing
        radar_info["cycle_periods"] = _readonly(self.schedule.periods)
        info = dict(info)
        info["radar"] = RadarInfo(radar_info)
        return info
