"""Truth-free validation of a mount calibration on held-out cycles of the same recording.

The cycles are cut into ``2 K`` contiguous blocks; the even blocks fit the offsets, the
odd (held-out) blocks judge them. On every held-out cycle the motion is estimated twice,
with the nominal and with the corrected mounts, and the robust cost of its detections is
compared,

    cost(mounts) = sum_i min(z_i^2, gate^2),     z_i = e_i / sqrt(sigma_v^2 + g_i^2 sigma_theta^2),

(``e_i = v_D,i + R(theta_i) s``, the truncated quadratic of MSAC: a moving target or clutter
costs ``gate^2`` under both mounts and does not decide). The motion is fitted in 3 DOF
whenever the radars sit at two or more positions: there a common rotation of all radars is
(on straight driving exactly) a rotation of the estimated velocity, so the held-out cost
measures the radars' *relative* consistency only and rests on no side-slip assumption.
A calibration that also applies a common rotation (``relative=False``) is checked with
its own motion model instead: in 2 DOF the held-out cost then judges the common rotation
too, under the same no-side-slip assumption the fit made.

"Improves" is a statement with an interval: the per-cycle cost reductions are averaged per
held-out block (neighbouring cycles of a recording see the same targets, blocks are the
independent unit) and the calibration is accepted when the lower end of the two-sided
``confidence`` Student-t interval of the mean over blocks is above zero.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from radar_ego_env.estimation.estimator import EgoMotionEstimator
from radar_ego_env.estimation.noise import residual_terms

__all__ = ["CalibrationValidation", "split_blocks", "validate_offsets"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CalibrationValidation:
    """Held-out comparison of the corrected mounts against the nominal ones.

    Attributes:
        improved: the lower end of the interval of ``cost_reduction`` is above zero.
        cost_reduction: mean per held-out cycle of nominal minus corrected robust cost
            (chi-square units; > 0 means the corrected mounts explain the data better).
        interval: ``(low, high)`` two-sided ``confidence`` Student-t interval of it, over
            blocks.
        confidence: of the interval (0.95).
        cost_per_detection_nominal, cost_per_detection_corrected: mean robust cost per
            usable detection of the held-out cycles (1 for consistent Gaussian residuals
            of stationary targets, ``gate^2`` for outliers).
        n_cycles: held-out cycles compared (moving, valid under both mounts).
        n_blocks: held-out blocks with at least one such cycle.
        dof: motion model of the held-out fits (3 when the radars sit at >= 2 positions).
        message: the decision in words.
    """

    improved: bool
    cost_reduction: float
    interval: tuple[float, float]
    confidence: float
    cost_per_detection_nominal: float
    cost_per_detection_corrected: float
    n_cycles: int
    n_blocks: int
    dof: int
    message: str

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        return {
            "improved": self.improved,
            "cost_reduction": self.cost_reduction,
            "interval": list(self.interval),
            "confidence": self.confidence,
            "cost_per_detection_nominal": self.cost_per_detection_nominal,
            "cost_per_detection_corrected": self.cost_per_detection_corrected,
            "n_cycles": self.n_cycles,
            "n_blocks": self.n_blocks,
            "dof": self.dof,
            "message": self.message,
        }


def split_blocks(n_cycles: int, n_blocks: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """``(fit_block, held_block)``: block index of each cycle (-1 where not in that part)
    for ``2 n_blocks`` contiguous blocks, even ones fitting, odd ones held out."""
    block = np.zeros(n_cycles, dtype=np.int64)
    for k, rows in enumerate(np.array_split(np.arange(n_cycles), 2 * n_blocks)):
        block[rows] = k
    fit = np.where(block % 2 == 0, block // 2, -1)
    held = np.where(block % 2 == 1, block // 2, -1)
    return fit, held


def _robust_cost(
    mounts: FloatArray,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
    gate: float,
    seed: int,
) -> tuple[FloatArray, NDArray[np.bool_], FloatArray, NDArray[np.int64]]:
    est = EgoMotionEstimator(
        mounts, dof=dof, sigma_azimuth=sigma_azimuth, sigma_velocity=sigma_velocity, seed=seed
    )
    batch = est.estimate_batch(sensor, azimuth, vr, mask)
    states = np.where(batch.valid[:, None], batch.state, np.nan)
    usable = mask & np.isfinite(azimuth) & np.isfinite(vr)
    e, g = residual_terms(sensor, azimuth, vr, usable, states, mounts, dof)
    z2 = e * e / (sigma_velocity**2 + g * g * sigma_azimuth**2)
    cost = np.where(np.isfinite(z2), np.minimum(z2, gate**2), 0.0).sum(axis=1)
    return cost, batch.valid, states, usable.sum(axis=1)


def validate_offsets(
    nominal: FloatArray,
    corrected: FloatArray,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    block: NDArray[np.int64],
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
    *,
    min_speed: float,
    gate: float,
    confidence: float = 0.95,
    relative: bool = True,
    seed: int = 0,
) -> CalibrationValidation:
    """Compare ``corrected`` with ``nominal`` mounts on the held-out cycles (see module doc).

    ``block`` is each held-out cycle's block index (cycles given here are all held out).
    With ``relative`` the held-out fits are 3-DOF (when the radars sit at two or more
    positions), blind to a common rotation; without, they use ``dof``: a 2-DOF check then
    also judges a common rotation, under the same no-side-slip assumption as the fit.
    """
    from scipy.stats import t as student_t  # here: keeps `import radar_ego_env` light

    positions = np.unique(nominal[:, :2], axis=0).shape[0]
    vdof = 3 if relative and positions >= 2 else dof
    args = (sensor, azimuth, vr, mask, vdof, sigma_azimuth, sigma_velocity, gate, seed)
    cost_n, ok_n, states_n, n_usable = _robust_cost(nominal, *args)
    cost_c, ok_c, states_c, _ = _robust_cost(corrected, *args)
    speed = np.fmin(np.abs(states_n[:, 1]), np.abs(states_c[:, 1]))
    use = ok_n & ok_c & (np.nan_to_num(speed) >= min_speed) & (n_usable > 0)
    diff = (cost_n - cost_c)[use]
    blocks = block[use]
    labels = np.unique(blocks)
    per_block = np.array([diff[blocks == b].mean() for b in labels])
    n_det = float(n_usable[use].sum())
    per_det_n = float(cost_n[use].sum() / n_det) if n_det else float("nan")
    per_det_c = float(cost_c[use].sum() / n_det) if n_det else float("nan")
    if per_block.size < 2:
        return CalibrationValidation(
            False,
            float(diff.mean()) if diff.size else float("nan"),
            (float("nan"), float("nan")),
            confidence,
            per_det_n,
            per_det_c,
            int(diff.size),
            int(per_block.size),
            vdof,
            f"cannot validate: {per_block.size} held-out block(s) with moving, valid cycles "
            "(need 2)",
        )
    mean = float(per_block.mean())
    half = float(
        student_t.ppf(0.5 + 0.5 * confidence, per_block.size - 1)
        * per_block.std(ddof=1)
        / np.sqrt(per_block.size)
    )
    low, high = mean - half, mean + half
    improved = bool(low > 0)
    verdict = "improves" if improved else "does not improve"
    message = (
        f"held-out robust cost per cycle reduced by {mean:+.3g} "
        f"[{low:+.3g}, {high:+.3g}] ({100 * confidence:.0f} % interval over {per_block.size} "
        f"blocks, {diff.size} cycles, {vdof}-DOF fits): the correction {verdict} the "
        "radars' consistency"
    )
    return CalibrationValidation(
        improved,
        mean,
        (low, high),
        confidence,
        per_det_n,
        per_det_c,
        int(diff.size),
        int(per_block.size),
        vdof,
        message,
    )
