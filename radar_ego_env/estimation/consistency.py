"""A covariance that includes cycle-level correlated error, fitted truth-free.

The estimator's covariance describes white, independent noise of the detections. Real
radars also have errors shared by all detections of one radar in one cycle: a Doppler
offset (multipath, range-rate calibration, time skew against a changing motion), a yaw
jitter of the mount (vehicle flex, vibration). They do not average out over the
detections, so the white covariance is too small, the more detections the worse. The
model here adds, per radar ``j`` and cycle, a Doppler bias ``b_j ~ N(0, sigma_b^2)`` (m/s)
and an azimuth bias ``beta_j ~ N(0, sigma_beta^2)`` (rad), independent across radars and
cycles. Linearised about the fit (weights ``w_i = 1/(sigma_v^2 + g_i^2 sigma_theta^2)`` of
the stationary detections, ``H = sum_i w_i a_i a_i^T``), they move the estimate by

    ds = -H^-1 sum_j (G_b,j b_j + G_beta,j beta_j),
    G_b,j = sum_{i in j} w_i a_i,      G_beta,j = sum_{i in j} w_i g_i a_i,

so the model's covariance of a cycle's estimate is

    P + Q,   Q = sum_j H^-1 (sigma_b^2 G_b,j G_b,j^T + sigma_beta^2 G_beta,j G_beta,j^T) H^-1.

Fit without a reference (:func:`fit_covariance_model`): split the radars into two
disjoint sets A and B that each determine the motion, estimate every cycle from each set,
and choose ``(sigma_b, sigma_beta)`` by maximum likelihood of the differences

    d = s_A - s_B ~ N(0, P_A + Q_A + P_B + Q_B)

(the two estimates share the truth but no detection and no radar, so their difference is
truth-free and its covariance is the sum). The fitted model is consistent when the mean
of ``d^T C^-1 d`` is within the chi-square interval of the DOF.

Unsynchronised radars: when the cycles carry each detection's time (``times=`` or a
``CycleGroup``'s ``detection_time``), the two sets see the motion at different mean times
``t_A``, ``t_B``; that difference is no error of either estimate, so it is removed to
first order, ``d = s_A - s_B - sdot (t_A - t_B)``, with ``sdot`` the central difference of
the neighbouring cycles' full estimates (its noise added to the difference's covariance).

What the fit cannot see: errors shared by *both* sets (a bias common to all radars in
the same direction of the state, a reference-point or time-base error of the whole car),
which move ``s_A`` and ``s_B`` alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from radar_ego_env.estimation.estimator import EgoMotionEstimator, stack_cycles
from radar_ego_env.estimation.model import as_mount_array, azimuth_gradient, system_matrix

__all__ = [
    "ConsistencyFit",
    "CovarianceModel",
    "correlated_covariance",
    "fit_covariance_model",
    "mean_nees_interval",
    "split_radars",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CovarianceModel:
    """Per-radar, per-cycle correlated errors added to the white covariance.

    Attributes:
        doppler_bias_std: m/s, a Doppler offset shared by one radar's detections of a cycle.
        azimuth_bias_std: rad, an azimuth (mount yaw) offset shared the same way.
    """

    doppler_bias_std: float = 0.0
    azimuth_bias_std: float = 0.0

    def as_dict(self) -> dict[str, float]:
        """Plain floats (for JSON)."""
        return {
            "doppler_bias_std": float(self.doppler_bias_std),
            "azimuth_bias_std": float(self.azimuth_bias_std),
        }


@dataclass(frozen=True, repr=False)
class ConsistencyFit:
    """Result of :func:`fit_covariance_model`.

    Attributes:
        model: the fitted :class:`CovarianceModel`.
        doppler_bias_std_se, azimuth_bias_std_se: standard errors (from the likelihood's
            curvature; inf where not determined).
        split: the two radar sets ``(A, B)`` (indices into the mounts).
        dof: motion model of the fits.
        n_cycles: cycles with a valid estimate from both sets (after trimming).
        n_trimmed: cycles left out as outliers (difference beyond the 0.1 % chi-square
            quantile under the fitted model).
        nees_white: mean ``d^T (P_A + P_B)^-1 d``: the difference's NEES with the white
            covariance (``dof`` if it were honest).
        nees_model: the same with the model's covariance.
        interval: 95 % interval of a consistent mean NEES over ``n_cycles`` (chi-square).
        consistent: ``nees_model`` lies within ``interval``.
        success: the optimiser converged. message: what happened.
    """

    model: CovarianceModel
    doppler_bias_std_se: float
    azimuth_bias_std_se: float
    split: tuple[tuple[int, ...], tuple[int, ...]]
    dof: int
    n_cycles: int
    n_trimmed: int
    nees_white: float
    nees_model: float
    interval: tuple[float, float]
    consistent: bool
    success: bool
    message: str

    def __repr__(self) -> str:
        m = self.model
        return (
            f"ConsistencyFit(doppler_bias_std={m.doppler_bias_std:.4f}"
            f"±{self.doppler_bias_std_se:.4f} m/s, azimuth_bias_std="
            f"{np.rad2deg(m.azimuth_bias_std):.3f}±{np.rad2deg(self.azimuth_bias_std_se):.3f}°,"
            f" split={self.split}, nees_white={self.nees_white:.2f}, nees_model="
            f"{self.nees_model:.2f} in [{self.interval[0]:.2f}, {self.interval[1]:.2f}], "
            f"n={self.n_cycles})"
        )

    def as_dict(self) -> dict[str, Any]:
        """Plain values (for JSON)."""
        return {
            **self.model.as_dict(),
            "doppler_bias_std_se": self.doppler_bias_std_se,
            "azimuth_bias_std_se": self.azimuth_bias_std_se,
            "split": [list(s) for s in self.split],
            "dof": self.dof,
            "n_cycles": self.n_cycles,
            "n_trimmed": self.n_trimmed,
            "nees_white": self.nees_white,
            "nees_model": self.nees_model,
            "interval": list(self.interval),
            "consistent": self.consistent,
            "success": self.success,
            "message": self.message,
        }


def mean_nees_interval(n: int, dof: int, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided interval of the mean of ``n`` independent chi-square(``dof``) values."""
    from scipy.stats import chi2  # here: keeps `import radar_ego_env` light

    k = n * dof
    lo, hi = chi2.ppf([0.5 - 0.5 * confidence, 0.5 + 0.5 * confidence], k)
    return float(lo / n), float(hi / n)


def _rank_ok(mounts: FloatArray, radars: Sequence[int], dof: int) -> bool:
    rows = mounts[list(radars)]
    if dof == 3:
        return np.unique(rows[:, :2], axis=0).shape[0] >= 2
    return bool(np.any(np.abs(rows[:, 0]) > 1e-6)) or len(rows) >= 2


def split_radars(mounts: ArrayLike, dof: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """Two disjoint radar sets that each determine a ``dof`` motion: left (``y >= 0``)
    against right, else front against rear (split at the median ``x``).

    Raises:
        ValueError: no such split of these mounts (give ``split=`` yourself).
    """
    m = as_mount_array(mounts)
    index = np.arange(m.shape[0])
    candidates = [m[:, 1] >= 0, m[:, 0] >= np.median(m[:, 0])]
    for side in candidates:
        a, b = tuple(index[side].tolist()), tuple(index[~side].tolist())
        if a and b and _rank_ok(m, a, dof) and _rank_ok(m, b, dof):
            return a, b
    raise ValueError(
        f"no left/right or front/rear split of these {m.shape[0]} radars gives two sets that "
        f"each determine a {dof}-DOF motion; pass split=((...), (...))"
    )


def correlated_covariance(
    model: CovarianceModel,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    stationary: NDArray[np.bool_],
    state: FloatArray,
    mounts: ArrayLike,
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
) -> FloatArray:
    """``(B, 3, 3)`` the model's extra covariance ``Q`` of ``B`` cycles' estimates.

    Args:
        sensor, azimuth, stationary: ``(B, N)`` padded cycles (``stack_cycles``) and the
            estimator's stationary masks.
        state: ``(B, 3)`` the estimates (NaN rows give NaN).
        mounts, dof, sigma_azimuth (rad), sigma_velocity (m/s): the estimator's.
    """
    g_b, g_beta, h_inv = _sensitivities(
        sensor, azimuth, stationary, state, as_mount_array(mounts), dof, sigma_azimuth,
        sigma_velocity,
    )  # fmt: skip
    q = _bias_covariance(g_b, g_beta, model.doppler_bias_std**2, model.azimuth_bias_std**2)
    q = np.einsum("bij,bjk,blk->bil", h_inv, q, h_inv)
    out = np.zeros((state.shape[0], 3, 3))
    out[:, :dof, :dof] = q
    out[~np.all(np.isfinite(state), axis=1)] = np.nan
    return out


def _sensitivities(
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    stationary: NDArray[np.bool_],
    state: FloatArray,
    mounts: FloatArray,
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``G_b (B, M, p)``, ``G_beta (B, M, p)`` and ``H^-1 (B, p, p)`` (see module doc)."""
    m = mounts.shape[0]
    x, y = mounts[sensor, 0], mounts[sensor, 1]
    theta = mounts[sensor, 2] + azimuth
    s = np.where(np.isfinite(state), state, 0.0)
    if dof == 2:
        s = s.copy()
        s[:, 2] = 0.0
    a = system_matrix(theta, x, y, dof)
    g = azimuth_gradient(s[:, None, :], theta, x, y)
    w = np.where(stationary, 1.0 / (sigma_velocity**2 + g * g * sigma_azimuth**2), 0.0)
    h = np.einsum("bn,bni,bnj->bij", w, a, a)
    h += 1e-12 * np.trace(h, axis1=1, axis2=2)[:, None, None] * np.eye(dof) + 1e-300
    h_inv = np.linalg.inv(h)
    onehot = (sensor[..., None] == np.arange(m)) & stationary[..., None]  # (B, N, M)
    g_b = np.einsum("bnm,bn,bni->bmi", onehot, w, a)
    g_beta = np.einsum("bnm,bn,bni->bmi", onehot, w * g, a)
    return g_b, g_beta, h_inv


def _bias_covariance(g_b: FloatArray, g_beta: FloatArray, var_b: float, var_beta: float):
    """``sum_j var_b G_b,j G_b,j^T + var_beta G_beta,j G_beta,j^T`` (before ``H^-1 . H^-1``)."""
    return var_b * np.einsum("bmi,bmj->bij", g_b, g_b) + var_beta * np.einsum(
        "bmi,bmj->bij", g_beta, g_beta
    )


def _set_terms(
    estimator: EgoMotionEstimator,
    radars: Sequence[int],
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    mounts: FloatArray,
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, NDArray[np.bool_]]:
    """One set's estimates, white covariance and the two bias terms (after ``H^-1``)."""
    own = mask & np.isin(sensor, list(radars))
    batch = estimator.estimate_batch(sensor, azimuth, vr, own)
    state = np.where(batch.valid[:, None], batch.state, np.nan)
    g_b, g_beta, h_inv = _sensitivities(
        sensor, azimuth, batch.stationary, state, mounts, dof, sigma_azimuth, sigma_velocity
    )
    sandwich = "bij,bmj,bmk,blk->bil"  # H^-1 (sum_j G_j G_j^T) H^-1
    t_b = np.einsum(sandwich, h_inv, g_b, g_b, h_inv)
    t_beta = np.einsum(sandwich, h_inv, g_beta, g_beta, h_inv)
    cov = batch.covariance[:, :dof, :dof]
    return state[:, :dof], cov, t_b, t_beta, batch.valid


def _detection_times(
    cycles: list[Any], times: Iterable[ArrayLike] | None, mask: NDArray[np.bool_]
) -> FloatArray | None:
    """``(B, N)`` detection times (s), NaN where padded; None when not known."""
    if times is None:
        found = [getattr(c, "detection_time", None) for c in cycles]
        if not found or any(t is None for t in found):
            return None
        times = found
    rows = [np.asarray(t, dtype=float).reshape(-1) for t in times]
    if len(rows) != mask.shape[0]:
        raise ValueError(f"times must have one array per cycle ({mask.shape[0]}), got {len(rows)}")
    out = np.full(mask.shape, np.nan)
    for i, t in enumerate(rows):
        n = int(mask[i].sum())
        if t.shape[0] != n or not np.all(np.isfinite(t)):
            raise ValueError(f"times[{i}] must hold {n} finite detection times")
        out[i, :n] = t
    return out


def _remove_motion_change(
    est: EgoMotionEstimator,
    set_a: tuple[int, ...],
    set_b: tuple[int, ...],
    det_time: FloatArray,
    diff: FloatArray,
    w: FloatArray,
    sensor: NDArray[np.int64],
    azimuth: FloatArray,
    vr: FloatArray,
    mask: NDArray[np.bool_],
    *_: Any,
) -> tuple[FloatArray, FloatArray]:
    """``d - sdot (t_A - t_B)`` and its covariance (module doc); NaN where no rate."""
    full = est.estimate_batch(sensor, azimuth, vr, mask)
    p = full.covariance[:, : diff.shape[1], : diff.shape[1]]
    state = np.where(full.valid[:, None], full.state[:, : diff.shape[1]], np.nan)
    t_cycle = np.nanmean(np.where(mask, det_time, np.nan), axis=1)

    def set_time(radars: tuple[int, ...]) -> FloatArray:
        own = mask & np.isin(sensor, list(radars))
        with np.errstate(invalid="ignore"):
            return np.nansum(np.where(own, det_time, 0.0), axis=1) / own.sum(axis=1)

    skew = set_time(set_a) - set_time(set_b)  # s
    out, cov = np.full_like(diff, np.nan), w.copy()
    span = t_cycle[2:] - t_cycle[:-2]
    good = np.isfinite(span) & (span > 0)
    rate = np.where(
        good[:, None], (state[2:] - state[:-2]) / np.where(good, span, 1.0)[:, None], np.nan
    )
    factor = np.where(good, skew[1:-1] / np.where(good, span, 1.0), np.nan)
    out[1:-1] = diff[1:-1] - rate * skew[1:-1, None]
    cov[1:-1] += factor[:, None, None] ** 2 * (p[2:] + p[:-2])
    return out, np.where(np.isfinite(cov), cov, 0.0)


def _nll(var: FloatArray, d: FloatArray, w: FloatArray, t_b: FloatArray, t_beta: FloatArray):
    c = w + var[0] * t_b + var[1] * t_beta
    sign, logdet = np.linalg.slogdet(c)
    if np.any(sign <= 0):
        return np.inf
    quad = np.einsum("bi,bi->b", d, np.linalg.solve(c, d[..., None])[..., 0])
    return float(0.5 * np.sum(logdet + quad))


def fit_covariance_model(
    cycles: Iterable[Any],
    mounts: ArrayLike,
    dof: int = 2,
    sigma_azimuth: float = float(np.deg2rad(1.0)),
    sigma_velocity: float = 0.1,
    *,
    split: tuple[Sequence[int], Sequence[int]] | None = None,
    min_speed: float = 1.0,
    times: Iterable[ArrayLike] | None = None,
    seed: int | np.random.Generator | None = 0,
) -> ConsistencyFit:
    """Fit the per-radar correlated errors from two independent half-estimates (no truth).

    Args:
        cycles: radar cycles with detections of radars from both sets (e.g. disjoint
            :class:`~radar_ego_env.datasets.CycleGroup` s), as accepted by
            :func:`stack_cycles`.
        mounts: ``(M, 3)`` mounts ``(x [m], y [m], yaw [rad])``.
        dof: 2 or 3, the estimator's motion model.
        sigma_azimuth, sigma_velocity: rad, m/s: the white noise (fit it first with
            :func:`~radar_ego_env.estimation.fit_noise`).
        split: the two radar sets; default :func:`split_radars`.
        min_speed: m/s, cycles slower than this (from both sets) are not used (at rest an
            azimuth bias has no effect and the difference says nothing about it).
        times: optional per-cycle arrays of each detection's time (s); default a cycle's
            ``detection_time`` if it has one. With times, the motion change between the
            two sets' mean times is removed from the difference (see module doc); the
            cycles must then be in time order.
        seed: RANSAC seed.

    Returns:
        A :class:`ConsistencyFit`; ``fit.model`` goes to :func:`correlated_covariance`.

    Raises:
        ValueError: bad dof, sigmas or split.
    """
    from scipy.optimize import minimize  # here: keeps `import radar_ego_env` light
    from scipy.stats import chi2

    m = as_mount_array(mounts)
    if dof not in (2, 3) or isinstance(dof, bool):
        raise ValueError(f"dof must be 2 or 3, got {dof!r}")
    if not (np.isfinite(sigma_velocity) and sigma_velocity > 0):
        raise ValueError(f"sigma_velocity must be finite and > 0, got {sigma_velocity!r}")
    if not (np.isfinite(sigma_azimuth) and sigma_azimuth >= 0):
        raise ValueError(f"sigma_azimuth must be finite and >= 0, got {sigma_azimuth!r}")
    if split is None:
        split = split_radars(m, dof)
    set_a, set_b = (tuple(int(j) for j in s) for s in split)
    if not set_a or not set_b or set(set_a) & set(set_b):
        raise ValueError(f"split must be two non-empty disjoint radar sets, got {split!r}")
    if max(set_a + set_b) >= m.shape[0] or min(set_a + set_b) < 0:
        raise ValueError(f"split {split!r} names radars outside 0..{m.shape[0] - 1}")
    for s in (set_a, set_b):
        if not _rank_ok(m, s, dof):
            raise ValueError(f"radar set {s} cannot determine a {dof}-DOF motion")
    cycles = list(cycles)
    sensor, azimuth, vr, mask = stack_cycles(cycles)
    det_time = _detection_times(cycles, times, mask)
    est = EgoMotionEstimator(
        m, dof=dof, sigma_azimuth=sigma_azimuth, sigma_velocity=sigma_velocity, seed=seed
    )
    args = (sensor, azimuth, vr, mask, m, dof, sigma_azimuth, sigma_velocity)
    s_a, p_a, tb_a, tbeta_a, ok_a = _set_terms(est, set_a, *args)
    s_b, p_b, tb_b, tbeta_b, ok_b = _set_terms(est, set_b, *args)
    diff, w_all = s_a - s_b, p_a + p_b
    if det_time is not None:
        diff, w_all = _remove_motion_change(est, set_a, set_b, det_time, diff, w_all, *args)
    speed = np.fmin(np.abs(s_a[:, 1]), np.abs(s_b[:, 1]))
    use = ok_a & ok_b & (np.nan_to_num(speed) >= min_speed) & np.all(np.isfinite(diff), axis=1)
    d, w = diff[use], w_all[use]
    t_b, t_beta = (tb_a + tb_b)[use], (tbeta_a + tbeta_b)[use]
    # variances in units of the white noise's (keeps the optimiser well scaled)
    unit = np.array([sigma_velocity**2, max(sigma_azimuth, 1e-4) ** 2])
    n_trimmed = 0
    keep = np.ones(d.shape[0], dtype=bool)
    if d.shape[0] < 10:
        nan = float("nan")
        return ConsistencyFit(
            CovarianceModel(), np.inf, np.inf, (set_a, set_b), dof, int(d.shape[0]), 0, nan,
            nan, (nan, nan), False, False,
            f"only {d.shape[0]} moving cycles with a valid estimate from both radar sets "
            f"{set_a} and {set_b}; nothing fitted",
        )  # fmt: skip
    opt = None
    for _ in range(5):  # fit, trim the 0.1 % tail of the fitted model, refit until stable

        def f(x: FloatArray, k: NDArray[np.bool_] = keep) -> float:
            return _nll(x * unit, d[k], w[k], t_b[k], t_beta[k])

        opt = minimize(f, np.array([0.1, 0.1]), method="L-BFGS-B", bounds=[(0.0, 1e4)] * 2)
        var = opt.x * unit
        c = w + var[0] * t_b + var[1] * t_beta
        quad = np.einsum("bi,bi->b", d, np.linalg.solve(c, d[..., None])[..., 0])
        new_keep = quad <= chi2.ppf(0.999, dof)
        if np.array_equal(new_keep, keep):
            break
        keep = new_keep
    assert opt is not None
    n_trimmed = int((~keep).sum())
    var = opt.x * unit
    se = _standard_errors(lambda v: _nll(v, d[keep], w[keep], t_b[keep], t_beta[keep]), var, unit)
    c = w + var[0] * t_b + var[1] * t_beta
    quad_model = np.einsum("bi,bi->b", d, np.linalg.solve(c, d[..., None])[..., 0])[keep]
    quad_white = np.einsum("bi,bi->b", d, np.linalg.solve(w, d[..., None])[..., 0])[keep]
    n = int(keep.sum())
    interval = mean_nees_interval(n, dof)
    nees_model, nees_white = float(quad_model.mean()), float(quad_white.mean())
    consistent = interval[0] <= nees_model <= interval[1]
    model = CovarianceModel(float(np.sqrt(var[0])), float(np.sqrt(var[1])))
    message = (
        f"{'converged' if opt.success else 'optimiser: ' + str(opt.message)}; difference of "
        f"radars {set_a} and {set_b}: NEES {nees_white:.2f} white, {nees_model:.2f} with the "
        f"model (consistent: [{interval[0]:.2f}, {interval[1]:.2f}] for {dof} DOF, {n} "
        f"cycles){'' if consistent else ' - not consistent: the model misses an error'}"
    )
    return ConsistencyFit(
        model, se[0], se[1], (set_a, set_b), dof, n, n_trimmed, nees_white, nees_model,
        interval, bool(consistent), bool(opt.success), message,
    )  # fmt: skip


def _standard_errors(nll: Any, var: FloatArray, unit: FloatArray) -> tuple[float, float]:
    """Standard errors of the two standard deviations from the curvature (2 x 2 Hessian,
    central differences) of ``nll`` in the variances; delta method, and at a variance near
    zero the one-sided ``sqrt(se_var)``."""
    h = 1e-3 * np.maximum(var, 1e-2 * unit)
    centre = np.maximum(var, h)
    hess = np.zeros((2, 2))
    for i in range(2):
        for j in range(2):
            ei, ej = np.eye(2)[i] * h[i], np.eye(2)[j] * h[j]
            hess[i, j] = (
                nll(centre + ei + ej) - nll(centre + ei - ej) - nll(centre - ei + ej)
                + nll(centre - ei - ej)
            ) / (4 * h[i] * h[j])  # fmt: skip
    try:
        cov = np.linalg.inv(0.5 * (hess + hess.T))
    except np.linalg.LinAlgError:
        return float("inf"), float("inf")
    out = []
    for k in range(2):
        if not np.isfinite(cov[k, k]) or cov[k, k] <= 0:
            out.append(float("inf"))
            continue
        se_var, sigma = float(np.sqrt(cov[k, k])), float(np.sqrt(var[k]))
        out.append(se_var / (2 * sigma) if sigma > np.sqrt(se_var) else float(np.sqrt(se_var)))
    return out[0], out[1]
