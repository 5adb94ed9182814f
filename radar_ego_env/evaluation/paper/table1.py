"""Table I: Monte-Carlo trials of the loop, every estimator on the same detections.

Each trial's 960 estimates are integrated to the end of the loop with the same exact
constant-rate integrator as the truth (:func:`radar_ego_env.kinematics.integrate_end_pose_iso`).
A chunk of trials returns per-trial sums (:class:`TrialSamples`), from which both the
table and the standard errors of the findings (:mod:`.findings`) are computed.

Definitions of the reported statistics (all trials, all cycles):

* yaw-rate and speed error of a cycle: estimate minus truth (speed = ``hypot(vx, vy)``);
  ``*_std`` is the population standard deviation, ``*_bias`` the signed mean (deg/s, m/s);
* end-position error of a trial: ``e = p_end_estimated - p_end_true`` (2-vector, m);
  ``d_bias = |mean(e)|`` and ``d_std = sqrt(mean(|e - mean(e)|^2))`` (the RMS radius of the
  end-point cloud about its mean), in metres.

Table I runs with outlier rejection (RANSAC) off, since its scenes have no outliers.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation import PreparedCycles, estimate_states
from radar_ego_env.estimation.model import cramer_rao_bound
from radar_ego_env.evaluation.paper.setup import (
    ESTIMATORS,
    LOOP_SPEED_MPS,
    N_STATIONARY,
    SLIPS,
    TURN_RATE_RADPS,
    PaperSetup,
    loop_schedule,
    make_estimator,
)
from radar_ego_env.kinematics import integrate_end_pose_iso
from radar_ego_env.radar import StationaryBatch

__all__ = [
    "BLOCK_TRIALS",
    "CRLB_GEOMETRIES",
    "ROW_KEYS",
    "SUM_COLUMNS",
    "Table1Chunk",
    "Table1Row",
    "Table1Task",
    "TrialSamples",
    "crlb_per_cycle",
    "simulate_chunk",
    "summarise_table",
    "table_crlb",
]

FloatArray = NDArray[np.float64]

BLOCK_TRIALS = 8  # trials per estimate_batch call (8 x 960 = 7680 cycles)
CRLB_GEOMETRIES = 200  # sampled target geometries per CRLB value

#: Rows of Table I, in order: (vy m/s, estimator name).
ROW_KEYS: tuple[tuple[float, str], ...] = tuple(
    (vy, spec.name) for vy in SLIPS for spec in ESTIMATORS
)

#: Columns of the per-trial sums (yaw rate in deg/s, speed in m/s), valid cycles only.
SUM_COLUMNS: tuple[str, ...] = (
    "cycles",
    "invalid",
    "yaw_sum",
    "yaw_sq",
    "speed_sum",
    "speed_sq",
)


@dataclass(frozen=True)
class Table1Task:
    """A chunk of trials (worker input): the setup, its size and its own seed."""

    setup: PaperSetup
    n_trials: int
    seed_sequence: np.random.SeedSequence


@dataclass(frozen=True)
class Table1Chunk:
    """Per-trial results of a chunk (worker output).

    Attributes:
        sums: ``(rows, trials, len(SUM_COLUMNS))`` per-trial sums, rows as in
            :data:`ROW_KEYS`.
        ends: ``(rows, trials, 2)`` end-position errors (m); NaN for a trial with an
            invalid estimate.
        cpu_seconds: CPU time the chunk took.
    """

    sums: FloatArray
    ends: FloatArray
    cpu_seconds: float


@dataclass(frozen=True)
class TrialSamples:
    """Per-trial sums and end errors of all trials (merged chunks, in chunk order).

    Attributes:
        sums: ``(rows, trials, len(SUM_COLUMNS))``.
        ends: ``(rows, trials, 2)`` end-position errors, m (NaN: trial had an invalid cycle).
        keys: the rows, (vy, estimator), as :data:`ROW_KEYS`.
    """

    sums: FloatArray
    ends: FloatArray
    keys: tuple[tuple[float, str], ...] = ROW_KEYS

    @classmethod
    def from_chunks(cls, chunks: Sequence[Table1Chunk]) -> TrialSamples:
        """Concatenate chunks along the trial axis (their order is the trial order)."""
        if not chunks:
            raise ValueError("no chunks to merge")
        return cls(
            np.concatenate([c.sums for c in chunks], axis=1),
            np.concatenate([c.ends for c in chunks], axis=1),
        )

    @property
    def n_trials(self) -> int:
        """Number of trials."""
        return int(self.sums.shape[1])

    def index(self, vy: float, name: str) -> int:
        """Row index of (vy, estimator)."""
        return self.keys.index((vy, name))

    def invalid(self) -> dict[str, int]:
        """Invalid estimates per row, keyed ``"name@vy"``."""
        totals = self.sums[:, :, SUM_COLUMNS.index("invalid")].sum(axis=1)
        return {f"{name}@{vy}": int(totals[r]) for r, (vy, name) in enumerate(self.keys)}


@dataclass(frozen=True)
class Table1Row:
    """One row of our Table I (see the module docstring for the definitions).

    Attributes:
        estimator: e.g. ``"ODR3"``.
        vy: side slip in the turns, m/s.
        d_std: RMS radius of the end points about their mean, m.
        d_bias: distance of the mean end point from the true one, m.
        yaw_rate_std: per-cycle yaw-rate error std, deg/s.
        yaw_rate_bias: signed mean yaw-rate error, deg/s.
        speed_std: per-cycle speed error std, m/s.
        speed_bias: signed mean speed error, m/s.
    """

    estimator: str
    vy: float
    d_std: float
    d_bias: float
    yaw_rate_std: float
    yaw_rate_bias: float
    speed_std: float
    speed_bias: float

    def to_dict(self) -> dict[str, float | str]:
        """The row as written to ``table1.json``."""
        return {
            "estimator": self.estimator,
            "vy": self.vy,
            "d_std": self.d_std,
            "d_bias": self.d_bias,
            "yaw_rate_std": self.yaw_rate_std,
            "yaw_rate_bias": self.yaw_rate_bias,
            "speed_std": self.speed_std,
            "speed_bias": self.speed_bias,
        }


def _speed(states: FloatArray) -> FloatArray:
    return np.hypot(states[..., 1], states[..., 2])


def _record(
    sums: FloatArray,
    ends: FloatArray,
    trials: slice,
    estimate: FloatArray,
    valid: NDArray[np.bool_],
    states: FloatArray,
    truth_end: FloatArray,
    dt: float,
) -> None:
    """Per-trial sums and end errors of one row's estimates of a block of trials."""
    n_block = trials.stop - trials.start
    n_cycles = states.shape[0] // n_block
    valid = valid & np.all(np.isfinite(estimate), axis=1)
    yaw_err = np.where(valid, (estimate[:, 0] - states[:, 0]) * (180.0 / np.pi), 0.0)
    speed_err = np.where(valid, _speed(estimate) - _speed(states), 0.0)
    shape = (n_block, n_cycles)
    sums[trials, 0] = valid.reshape(shape).sum(axis=1)
    sums[trials, 1] = (~valid).reshape(shape).sum(axis=1)
    sums[trials, 2] = yaw_err.reshape(shape).sum(axis=1)
    sums[trials, 3] = (yaw_err**2).reshape(shape).sum(axis=1)
    sums[trials, 4] = speed_err.reshape(shape).sum(axis=1)
    sums[trials, 5] = (speed_err**2).reshape(shape).sum(axis=1)
    per_trial = np.where(valid[:, None], estimate, np.nan).reshape(n_block, n_cycles, 3)
    ends[trials] = integrate_end_pose_iso(per_trial, dt)[:, :2] - truth_end


def simulate_chunk(task: Table1Task) -> Table1Chunk:
    """Simulate ``task.n_trials`` loops and run all estimators on them (worker entry).

    All estimators see the same detections, and both slip variants share the geometry and
    the noise draws (common random numbers). Cycles whose true state is the same in a slip
    variant as without slip (the straights) therefore have identical detections; their
    estimates (deterministic: no RANSAC in Table I) are reused instead of recomputed.
    """
    cpu_start = time.process_time()
    setup = task.setup
    n_trials = int(task.n_trials)
    rng = np.random.default_rng(task.seed_sequence)
    est_seed = int(task.seed_sequence.generate_state(1)[0])
    estimators = {spec.name: make_estimator(setup, spec, est_seed) for spec in ESTIMATORS}
    base_vy = SLIPS[0]
    schedules = {vy: loop_schedule(vy, cycle_rate=setup.cycle_rate) for vy in SLIPS}
    n_cycles = schedules[base_vy].shape[0]
    truth_end = {vy: integrate_end_pose_iso(s, setup.dt)[:2] for vy, s in schedules.items()}
    sums = np.zeros((len(ROW_KEYS), n_trials, len(SUM_COLUMNS)))
    ends = np.zeros((len(ROW_KEYS), n_trials, 2))
    shared = list(estimators.values())
    first = shared[0]
    for start in range(0, n_trials, BLOCK_TRIALS):
        n_block = min(BLOCK_TRIALS, n_trials - start)
        trials = slice(start, start + n_block)
        batch = setup.draw(n_block * n_cycles, N_STATIONARY, rng)
        states = {vy: np.tile(schedules[vy], (n_block, 1)) for vy in SLIPS}
        # the detections at both slips in one pass, with the cosines and sines of the
        # measured azimuths that every estimator and both slips share (same azimuths)
        measured = batch.measure(np.stack([states[vy] for vy in SLIPS]))
        usable = np.ones(batch.sensor.shape, dtype=bool)
        base_estimates: dict[str, tuple[FloatArray, NDArray[np.bool_]]] = {}
        for k, vy in enumerate(SLIPS):
            # the slip variant: only its turns (the straights are the base's cycles)
            rows = slice(None) if vy == base_vy else np.any(states[vy] != states[base_vy], 1)
            cycles = PreparedCycles(
                first.mount_array,
                batch.sensor[rows],
                measured.azimuth[rows],
                measured.radial_velocity[k][rows],
                usable[rows],
                measured.cos[rows],
                measured.sin[rows],
                N_STATIONARY,
            )
            # the six estimators in one compiled pass a cycle (LSQ starts shared, no labels)
            for name, result in zip(estimators, estimate_states(shared, cycles), strict=True):
                if vy == base_vy:
                    estimate = np.asarray(result.state, dtype=float)
                    valid = np.asarray(result.valid, dtype=bool)
                    base_estimates[name] = (estimate, valid)
                else:
                    estimate, valid = (x.copy() for x in base_estimates[name])
                    estimate[rows] = result.state
                    valid[rows] = result.valid
                r = ROW_KEYS.index((vy, name))
                _record(
                    sums[r], ends[r], trials, estimate, valid, states[vy], truth_end[vy], setup.dt
                )
    return Table1Chunk(sums, ends, time.process_time() - cpu_start)


def summarise_table(samples: TrialSamples) -> list[Table1Row]:
    """Table I rows from all trials (see the module docstring for the definitions).

    Raises:
        RuntimeError: a row without a single valid estimate.
    """
    out = []
    totals = samples.sums.sum(axis=1)
    for r, (vy, name) in enumerate(samples.keys):
        count, _, yaw_sum, yaw_sq, speed_sum, speed_sq = totals[r]
        if count == 0:
            raise RuntimeError(f"{name} at vy={vy}: every estimate was invalid")
        ends = samples.ends[r]
        ends = ends[np.all(np.isfinite(ends), axis=1)]
        mean_end = ends.mean(axis=0) if len(ends) else np.full(2, np.nan)
        yaw_mean, speed_mean = yaw_sum / count, speed_sum / count
        out.append(
            Table1Row(
                estimator=name,
                vy=vy,
                d_std=float(np.sqrt(np.mean(np.sum((ends - mean_end) ** 2, axis=1))))
                if len(ends)
                else float("nan"),
                d_bias=float(np.hypot(*mean_end)),
                yaw_rate_std=float(np.sqrt(max(yaw_sq / count - yaw_mean**2, 0.0))),
                yaw_rate_bias=float(yaw_mean),
                speed_std=float(np.sqrt(max(speed_sq / count - speed_mean**2, 0.0))),
                speed_bias=float(speed_mean),
            )
        )
    return out


def crlb_per_cycle(batch: StationaryBatch, state: FloatArray, dof: int) -> FloatArray:
    """``(B, 3, 3)`` per-cycle :func:`~radar_ego_env.estimation.model.cramer_rao_bound`."""
    mount = batch.mounts[batch.sensor]
    theta = batch.vehicle_azimuth
    return np.stack(
        [
            cramer_rao_bound(
                state,
                theta[b],
                mount[b, :, 0],
                mount[b, :, 1],
                batch.sigma_azimuth,
                batch.sigma_velocity,
                dof,
            )
            for b in range(theta.shape[0])
        ]
    )


def table_crlb(setup: PaperSetup, rng: np.random.Generator) -> dict[str, dict[str, float]]:
    """Cramér-Rao bound on the per-cycle yaw-rate and speed std over the loop.

    Mean of the per-cycle bounds (variances) over :data:`CRLB_GEOMETRIES` sampled target
    geometries, for the straight and the turn state with equal weight (the loop is half
    each), then the square root. Keys ``"2_0.0"`` etc. (dof_vy); values in deg/s and m/s.
    """
    out: dict[str, dict[str, float]] = {}
    batch = setup.draw(CRLB_GEOMETRIES, N_STATIONARY, rng)
    for vy in SLIPS:
        states = [
            np.array([0.0, LOOP_SPEED_MPS, 0.0]),
            np.array([TURN_RATE_RADPS, LOOP_SPEED_MPS, vy]),
        ]
        for dof in (2, 3):
            yaw_var, speed_var = [], []
            for state in states:
                bounds = crlb_per_cycle(batch, state, dof)
                grad = np.array([0.0, state[1], state[2]]) / np.hypot(state[1], state[2])
                yaw_var.append(bounds[:, 0, 0])
                speed_var.append(np.einsum("i,bij,j->b", grad, bounds, grad))
            out[f"{dof}_{vy}"] = {
                "yaw_rate_std": float(np.rad2deg(np.sqrt(np.mean(yaw_var)))),
                "speed_std": float(np.sqrt(np.mean(speed_var))),
            }
    return out
