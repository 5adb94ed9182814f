"""The radars of one vehicle: scene, schedule, faults, noise stream and the step's cycles.

Gym-free state behind :class:`~radar_ego_env.wrappers.RadarSensor` (one vehicle, the ego)
and :class:`~radar_ego_env.wrappers.MultiAgentRadarSensor` (one per controlled vehicle).
The wrapper owns the sub-step hook and the env; it hands :class:`VehicleRadars` the env as
its vehicle sees it (the env itself, or a
:class:`~radar_ego_env.highway.multi_agent.ControlledVehicleView`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env import highway
from radar_ego_env.radar import CycleTruth, RadarConfig, RadarCycle, RadarSchedule
from radar_ego_env.radar.faults import FaultSettings
from radar_ego_env.wrappers.info import RadarInfo

__all__ = ["VehicleRadars", "readonly"]


def readonly(array: NDArray[Any]) -> NDArray[Any]:
    """``array``, made read-only (shared arrays users must not change)."""
    array.flags.writeable = False
    return array


#: keys of :meth:`VehicleRadars.info` whose values nothing can change in place (frozen
#: cycles and truths of read-only arrays, tuples of ints, read-only arrays, numbers, the
#: frozen schedule): a deep copy of the info shares them (:class:`RadarInfo`)
UNCHANGEABLE_KEYS = frozenset(
    {
        "cycles",
        "truth",
        "cycle_times",
        "cycle_sensors_down",
        "cycle_sensors",
        "schedule",
        "timing",
        "cycle_periods",
        "n_cycles",
        "sigma_azimuth",
        "sigma_velocity",
    }
)


class VehicleRadars:
    """The radars of one vehicle and the cycles they scanned in the current step.

    Args:
        radar: sensor settings (keys of :meth:`RadarConfig.default_config`) or ``None``.
        faults: fault injection (keys of :meth:`FaultSettings.default_config`) or ``None``.
        substep_s: the env's sub-step, s (``1 / simulation_frequency``).

    Attributes:
        radar_config: the settings as given (what the estimator is told: ``mounts``).
        mounts: ``(M, 3)`` the mounts the cycles report.
        faults: the :class:`FaultSettings` in force.
        true_radar_config: the settings the radars really have (mount-yaw errors applied).
        scene: the :class:`~radar_ego_env.highway.HighwayRadarScene` of the true radars.
        schedule: when each radar fires (:class:`~radar_ego_env.radar.RadarSchedule`).
        rng: the noise generator (set by :meth:`reset`).
        road_rng: the generator of the road's reflectors (``None``: :attr:`rng`); vehicles
            that share a road get equal copies, so they see the same reflectors.
    """

    def __init__(
        self, radar: dict[str, Any] | None, faults: dict[str, Any] | None, substep_s: float
    ) -> None:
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
        self.schedule = RadarSchedule.of(self.radar_config, substep_s)
        self.rng: np.random.Generator | None = None
        self.road_rng: np.random.Generator | None = None
        self.cycles: list[RadarCycle] = []
        self.truths: list[CycleTruth] = []
        self.down: list[tuple[int, ...]] = []
        self.scanned: list[tuple[int, ...]] = []
        self.snapshot: Any = None
        self._radar_arrays: dict[tuple[int, ...], NDArray[np.intp]] = {}
        self._pending: list[highway.CycleRequest] = []

    def set_faults(self, faults: dict[str, Any] | None) -> None:
        """Change the fault injection from the next cycle on (see ``RadarSensor.set_faults``)."""
        new = FaultSettings.from_dict(faults).check_radars(len(self.mounts))
        if not np.array_equal(
            new.yaw_errors(len(self.mounts)), self.faults.yaw_errors(len(self.mounts))
        ):
            raise ValueError("fault 'mount_yaw_error' is fixed at construction")
        self.faults = new

    def _road_rng(self) -> np.random.Generator:
        return self.rng if self.road_rng is None else self.road_rng

    # ------------------------------------------------------------------ episode
    def reset(self, env: Any, substep_s: float) -> None:
        """After the env's reset: the scene of its road, the schedule, the reset's cycle.

        ``env`` is the env as this vehicle sees it; :attr:`rng` must be set. (:meth:`flush`
        before the env's reset: sub-steps run outside a step draw with the old stream.)
        """
        self.scene.reset(env, self._road_rng())
        if self.schedule.substep_s != substep_s:  # the env was reconfigured
            self.schedule = RadarSchedule.of(self.radar_config, substep_s)
        self.start_step()
        # Every radar scans once at reset, through the same pass as every other cycle.
        self._capture([self.scene.capture(env, self._road_rng())], self.schedule.radars)
        self.flush()
        if not self.schedule.synchronous:
            self.snapshot = self.scene.snapshot(env)

    def begin_step(self, env: Any) -> tuple[Any, ...]:
        """Before the env's step: start a new list of cycles; returns the last step's."""
        self.flush()
        previous = (self.cycles, self.truths, self.down, self.scanned)
        self.start_step()
        if not self.schedule.synchronous and not self.scene.holds(env, self.snapshot):
            # the same scene as the last sub-step's end, re-taken when its vehicles are
            # other objects (a pickled or deep-copied env, a reset behind our back)
            self.snapshot = self.scene.snapshot(env)
        return previous

    def end_step(self, previous: tuple[Any, ...]) -> None:
        """After the env's step: simulate its cycles; none: keep publishing ``previous``."""
        self.flush()  # the step's cycles, simulated in one pass
        if not self.cycles:  # no cycle in this step: keep publishing the last cycles
            self.cycles, self.truths, self.down, self.scanned = previous

    def start_step(self) -> None:
        """Forget the current step's cycles (and any not yet simulated)."""
        self.cycles, self.truths, self.down, self.scanned = [], [], [], []
        self._pending = []

    def draw(self, env: Any) -> None:
        """Draw the fields of view and the last cycle's detections (coloured by the
        simulator's label) on ``env``'s viewer, for the vehicle ``env`` shows; nothing
        before the first cycle."""
        if self.cycles:
            highway.overlays.draw_radar(
                env,
                self.cycles[-1],
                self.mounts,
                self.radar_config.fov,
                self.radar_config.max_range,
                labels=self.truths[-1].label,
            )

    def on_substep(self, env: Any, dt: float, substeps: int) -> None:
        """Capture the cycles the schedule has in sub-step number ``substeps`` (from 1)
        of ``dt`` s (simulated at the step's end, :meth:`flush`): all radars at its end,
        or (asynchronous radars) each cycle on the scene interpolated between the
        snapshots at the sub-step's start and end."""
        if dt > 0:
            self.scene.apply_side_slip(env, dt)
        start, end = (substeps - 1) * dt, substeps * dt
        due = self.schedule.between(start, end)
        if due and self.scene.needs_reset(env):
            self.flush()  # the old road's cycles draw before the new road's reflectors
            self.scene.reset(env, self._road_rng())
        if self.schedule.synchronous:
            self._capture([self.scene.capture(env, self._road_rng(), end)], self.schedule.radars)
            return
        after = self.scene.snapshot(env)
        if due:
            arrays = [(time, self._radar_array(radars)) for time, radars in due]
            requests = self.scene.capture_between(self.snapshot, after, start, dt, arrays)
            self._pending.extend(requests)
            self.scanned.extend(radars for _, radars in due)
        self.snapshot = after

    def _capture(self, requests: list[highway.CycleRequest], radars: tuple[int, ...]) -> None:
        """Queue cycles of ``radars`` for the next :meth:`flush` (their data come in order)."""
        self._pending.extend(requests)
        self.scanned.extend([radars] * len(requests))

    def flush(self) -> None:
        """Simulate the captured cycles, in order, in one vectorised pass (faults included)."""
        if not self._pending:
            return
        requests, self._pending = self._pending, []
        sampled = self.scene.sample(requests, self.rng, self.faults, self.mounts)
        self.cycles.extend(sampled.cycles)
        self.truths.extend(sampled.truths)
        self.down.extend(sampled.sensors_down)

    def _radar_array(self, radars: tuple[int, ...]) -> NDArray[np.intp]:
        """The (read-only, shared) index array of a set of radars."""
        array = self._radar_arrays.get(radars)
        if array is None:
            array = self._radar_arrays[radars] = readonly(np.array(radars, dtype=np.intp))
        return array

    def info(self) -> RadarInfo:
        """The step's :class:`RadarInfo` (fresh arrays: users keep infos)."""
        cycle = self.cycles[-1]
        radar_info: dict[str, Any] = {
            name: np.array(value) for name, value in cycle.to_dict().items()
        }
        radar_info["n_cycles"] = len(self.cycles)
        radar_info["sensors_down"] = list(self.down[-1])
        radar_info["sigma_azimuth"] = float(self.radar_config.sigma_azimuth)
        radar_info["sigma_velocity"] = float(self.radar_config.sigma_velocity)
        radar_info["cycles"] = tuple(self.cycles)  # read-only arrays (the sampler's)
        radar_info["truth"] = tuple(self.truths)  # apart: never the estimator's input
        radar_info["cycle_times"] = readonly(np.array([c.time for c in self.cycles], float))
        radar_info["cycle_sensors_down"] = tuple(self.down)
        radar_info["cycle_sensors"] = tuple(self.scanned)
        radar_info["schedule"] = self.schedule
        radar_info["timing"] = self.schedule.timing
        radar_info["cycle_periods"] = readonly(self.schedule.periods)
        return RadarInfo(radar_info, UNCHANGEABLE_KEYS)
