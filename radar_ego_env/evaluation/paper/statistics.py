"""Monte-Carlo standard errors of Table I statistics: the jackknife over trials.

Trials are independent and identically distributed (each has its own geometry and noise);
cycles within a trial are independent too, but the end position is one number a trial.
Every statistic of the findings is therefore a smooth function of per-trial sums
(:class:`~radar_ego_env.evaluation.paper.table1.TrialSamples`), and its standard error is
the delete-one-trial jackknife:

    se^2 = (n - 1) / n * sum_i (theta_(i) - mean(theta_(.)))^2

with ``theta_(i)`` the statistic without trial ``i``. Because all estimators and both slip
variants share each trial's detections (common random numbers), a comparison of two rows
is computed trial by trial (paired), which is much sharper than comparing two independent
standard errors. Intervals are two-sided Student-t with ``n - 1`` degrees of freedom; the
radius of a 2-D mean is ``t * sqrt(se_x^2 + se_y^2)``, conservative for any covariance.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.evaluation.paper.table1 import SUM_COLUMNS, TrialSamples

__all__ = ["Estimate", "Jackknife", "Moments", "critical_value", "row_standard_errors"]

FloatArray = NDArray[np.float64]

_CYCLES, _INVALID, _YAW_SUM, _YAW_SQ, _SPEED_SUM, _SPEED_SQ = range(len(SUM_COLUMNS))
_END_OK, _END_X, _END_Y, _END_SQ = range(len(SUM_COLUMNS), len(SUM_COLUMNS) + 4)


class Moments:
    """Statistics of the rows from (leave-one-out) totals of additive per-trial columns.

    ``totals`` has shape ``(..., rows, columns)``; every method returns an array over the
    leading axes (``(...,)`` or ``(..., 2)``). End errors are centred on each row's mean
    over all trials (``end_offset``) so that ``d_std`` has no cancellation when the bias
    is large (the 2-DOF slip rows: 40 m of bias, 1 m of spread).
    """

    def __init__(self, totals: FloatArray, end_offset: FloatArray) -> None:
        self.totals = totals
        self.end_offset = end_offset

    def _col(self, row: int, column: int) -> FloatArray:
        return self.totals[..., row, column]

    def yaw_mean(self, row: int) -> FloatArray:
        """Signed mean yaw-rate error, deg/s."""
        return self._col(row, _YAW_SUM) / self._col(row, _CYCLES)

    def yaw_std(self, row: int) -> FloatArray:
        """Yaw-rate error std, deg/s."""
        var = self._col(row, _YAW_SQ) / self._col(row, _CYCLES) - self.yaw_mean(row) ** 2
        return np.sqrt(np.maximum(var, 0.0))

    def speed_mean(self, row: int) -> FloatArray:
        """Signed mean speed error, m/s."""
        return self._col(row, _SPEED_SUM) / self._col(row, _CYCLES)

    def speed_std(self, row: int) -> FloatArray:
        """Speed error std, m/s."""
        var = self._col(row, _SPEED_SQ) / self._col(row, _CYCLES) - self.speed_mean(row) ** 2
        return np.sqrt(np.maximum(var, 0.0))

    def _end_centred_mean(self, row: int) -> FloatArray:
        n = self._col(row, _END_OK)[..., None]
        return np.stack([self._col(row, _END_X), self._col(row, _END_Y)], axis=-1) / n

    def end_mean(self, row: int) -> FloatArray:
        """``(..., 2)`` mean end-position error, m."""
        return self.end_offset[row] + self._end_centred_mean(row)

    def d_std(self, row: int) -> FloatArray:
        """RMS radius of the end points about their mean, m."""
        centred = self._end_centred_mean(row)
        var = self._col(row, _END_SQ) / self._col(row, _END_OK) - np.sum(centred**2, axis=-1)
        return np.sqrt(np.maximum(var, 0.0))


@dataclass(frozen=True)
class Estimate:
    """A statistic (scalar or 2-vector), its jackknife standard error and dof.

    Attributes:
        value: the statistic on all trials.
        se: its standard error (same shape; ``inf`` when it cannot be estimated).
        dof: degrees of freedom of the t interval (trials - 1).
    """

    value: FloatArray
    se: FloatArray
    dof: int

    def radius(self, critical: float) -> float:
        """Half-width of the interval (scalar) or radius of the disk (2-vector)."""
        r = critical * float(np.sqrt(np.sum(np.square(self.se))))
        return r if np.isfinite(r) else float("inf")

    def bounds(self, critical: float) -> tuple[float, float]:
        """``(lower, upper)`` of a scalar statistic."""
        v, r = float(self.value), self.radius(critical)
        return v - r, v + r

    def magnitude_bounds(self, critical: float) -> tuple[float, float]:
        """``(lower, upper)`` of ``|value|`` (a scalar or the norm of a 2-vector)."""
        size, r = float(np.sqrt(np.sum(np.square(self.value)))), self.radius(critical)
        return max(size - r, 0.0), size + r


def critical_value(confidence: float, n_intervals: int, dof: int) -> float:
    """Two-sided Student-t critical value, Bonferroni-corrected over ``n_intervals``.

    With this value, ``n_intervals`` intervals cover their true values simultaneously with
    probability at least ``confidence``; ``inf`` below two trials.
    """
    from scipy import stats  # lazily: the workers do not need it

    if dof < 1:
        return float("inf")
    alpha = (1.0 - confidence) / n_intervals
    return float(stats.t.ppf(1.0 - alpha / 2.0, dof))


def _additive_columns(samples: TrialSamples) -> tuple[FloatArray, FloatArray]:
    """``(rows, trials, columns)`` additive per-trial columns and the per-row end offsets."""
    ends = samples.ends
    ok = np.all(np.isfinite(ends), axis=-1)
    with np.errstate(invalid="ignore"):
        offset = np.array(
            [ends[r][ok[r]].mean(axis=0) if ok[r].any() else np.zeros(2) for r in range(len(ok))]
        )
    centred = np.where(ok[..., None], ends - offset[:, None, :], 0.0)
    extra = np.stack(
        [ok.astype(float), centred[..., 0], centred[..., 1], np.sum(centred**2, axis=-1)],
        axis=-1,
    )
    return np.concatenate([samples.sums, extra], axis=-1), offset


class Jackknife:
    """Jackknife standard errors of statistics of one set of trials.

    Examples:
        ``Jackknife(samples).estimate(lambda m: m.yaw_std(a) / m.yaw_std(b) - 1.0)``
        gives the paired ratio of two rows' yaw-rate std, minus one, with its error.
    """

    def __init__(self, samples: TrialSamples) -> None:
        self.columns, self.offset = _additive_columns(samples)
        self.total = self.columns.sum(axis=1)  # (rows, columns)
        self.n_trials = samples.n_trials
        self._leave_out: FloatArray | None = None

    def estimate(self, statistic: Callable[[Moments], FloatArray]) -> Estimate:
        """The statistic on all trials and its delete-one-trial jackknife standard error.

        Args:
            statistic: a function of :class:`Moments` (vectorised over leading axes).
        """
        n = self.n_trials
        with np.errstate(divide="ignore", invalid="ignore"):
            value = np.asarray(statistic(Moments(self.total, self.offset)), dtype=float)
            if n < 2:
                return Estimate(value, np.full(value.shape, np.inf), 0)
            if self._leave_out is None:  # (trials, rows, columns)
                self._leave_out = self.total[None] - np.moveaxis(self.columns, 1, 0)
            replicates = np.asarray(statistic(Moments(self._leave_out, self.offset)), float)
        if not np.all(np.isfinite(replicates)):
            return Estimate(value, np.full(value.shape, np.inf), n - 1)
        deviation = replicates - replicates.mean(axis=0)
        se = np.sqrt((n - 1) / n * np.sum(deviation**2, axis=0))
        return Estimate(value, se, n - 1)


def row_standard_errors(samples: TrialSamples) -> list[dict[str, float | str | None]]:
    """Jackknife standard error of every Table I number (``None`` below two trials).

    ``d_bias`` gets the standard error of the mean end error as a radius,
    ``sqrt(se_x^2 + se_y^2)``.
    """
    jack = Jackknife(samples)
    out: list[dict[str, float | str | None]] = []

    def se(statistic: Callable[[Moments], FloatArray]) -> float | None:
        value = float(np.sqrt(np.sum(np.square(jack.estimate(statistic).se))))
        return value if np.isfinite(value) else None

    for r, (vy, name) in enumerate(samples.keys):
        out.append(
            {
                "estimator": name,
                "vy": vy,
                "d_std": se(lambda m, r=r: m.d_std(r)),
                "d_bias": se(lambda m, r=r: m.end_mean(r)),
                "yaw_rate_std": se(lambda m, r=r: m.yaw_std(r)),
                "yaw_rate_bias": se(lambda m, r=r: m.yaw_mean(r)),
                "speed_std": se(lambda m, r=r: m.speed_std(r)),
                "speed_bias": se(lambda m, r=r: m.speed_mean(r)),
            }
        )
    return out
