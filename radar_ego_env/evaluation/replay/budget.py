"""``radar-ego replay``: the covariance model of correlated error and the error budget.

:func:`covariance_model_metrics` fits :func:`~radar_ego_env.estimation.fit_covariance_model`
on the disjoint groups (truth-free: two radar sets against each other) and scores the
group estimates' NEES against the reference with the white covariance ("before") and
with the model ("after"). :func:`error_budget` says which part of the error against the
reference is the reference's (its clock offset, its speed scale: estimated by replay and
removed) and which the radar's (what is left, and how much of it the white covariance and
the correlated-error model explain).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from radar_ego_env.datasets import ReferenceOdometry
from radar_ego_env.estimation import (
    EgoMotionEstimator,
    correlated_covariance,
    fit_covariance_model,
    stack_cycles,
)
from radar_ego_env.estimation.consistency import mean_nees_interval
from radar_ego_env.evaluation.metrics.estimation import nees

__all__ = ["budget_lines", "covariance_model_metrics", "error_budget"]


def _nees(error: np.ndarray, cov: np.ndarray, dims: np.ndarray) -> tuple[float, float]:
    values = nees(error, cov, dims)
    values = values[np.isfinite(values)]
    if not values.size:
        return float("nan"), float("nan")
    return float(np.mean(values)), float(np.median(values))


def covariance_model_metrics(
    groups: list[Any],
    mounts: np.ndarray,
    dof: int,
    sigma_azimuth: float,
    sigma_velocity: float,
    reference: ReferenceOdometry | None,
    clock_offset_s: float,
    speed_scale: float,
    seed: int | np.random.Generator = 0,
) -> dict[str, Any]:
    """The fitted model (no reference used) and, with a reference, the group estimates'
    NEES and error shares before and after it (see the module doc)."""
    try:
        fit = fit_covariance_model(groups, mounts, dof, sigma_azimuth, sigma_velocity, seed=seed)
    except ValueError as exc:  # e.g. one radar: no two independent sets
        return {"success": False, "message": str(exc)}
    out: dict[str, Any] = fit.as_dict()
    if reference is None or not fit.success:
        return out
    est = EgoMotionEstimator(
        mounts, dof=dof, sigma_azimuth=sigma_azimuth, sigma_velocity=sigma_velocity, seed=seed
    )
    sensor, azimuth, vr, mask = stack_cycles(groups)
    b = est.estimate_batch(sensor, azimuth, vr, mask)
    q = correlated_covariance(
        fit.model, sensor, azimuth, b.stationary, b.state, mounts, dof, sigma_azimuth,
        sigma_velocity,
    )  # fmt: skip
    ref = reference.at(np.array([g.time for g in groups]) + clock_offset_s).state()
    ref[:, 1:] /= speed_scale
    dims = np.array([True, True, dof == 3 and reference.has_vy])
    ok = b.valid & np.all(np.isfinite(ref[:, dims]), axis=1)
    if ok.sum() < 2:
        return out
    error = np.nan_to_num(b.state - ref)[ok]
    p, pq = b.covariance[ok], (b.covariance + q)[ok]
    mse = np.mean(error * error, axis=0)
    white = np.mean(np.diagonal(p, axis1=1, axis2=2), axis=0)
    correlated = np.mean(np.diagonal(q[ok], axis1=1, axis2=2), axis=0)
    k = int(dims.sum())
    out["reference_nees"] = {
        "dof": k,
        "groups": int(ok.sum()),
        "before": _nees(error, p, dims)[0],
        "median_before": _nees(error, p, dims)[1],
        "after": _nees(error, pq, dims)[0],
        "median_after": _nees(error, pq, dims)[1],
        "interval": list(mean_nees_interval(int(ok.sum()), k)),
    }
    with np.errstate(divide="ignore", invalid="ignore"):
        out["group_error_shares"] = {  # per (yaw_rate, vx[, vy]): of the radar's MSE
            "rmse": np.sqrt(mse[dims]).tolist(),
            "white": (white / mse)[dims].tolist(),
            "correlated": (correlated / mse)[dims].tolist(),
            "unexplained": (1.0 - (white + correlated) / mse)[dims].tolist(),
        }
    return out


def error_budget(metrics: dict[str, Any]) -> dict[str, Any]:
    """Split the error against the reference into the reference's and the radar's parts.

    Shares are of the mean squared error at offset 0 with the reference speed as read
    (what a naive comparison would charge to the radar).
    """

    def share(full: float | None, part: float | None) -> float | None:
        if full is None or part is None or not full:
            return None
        return float((full * full - part * part) / (full * full))

    w_raw, w = metrics.get("yaw_rate_rmse_unaligned"), metrics.get("yaw_rate_rmse")
    v_raw, v, v_scaled = (
        metrics.get("vx_rmse_unaligned"),
        metrics.get("vx_rmse"),
        metrics.get("vx_rmse_speed_scaled"),
    )
    speed_share = None
    if None not in (v_raw, v, v_scaled) and v_raw:
        speed_share = float((v * v - v_scaled * v_scaled) / (v_raw * v_raw))
    model = metrics.get("covariance_model", {})
    return {
        "reference": {
            "clock_offset_s": metrics.get("clock_offset_s"),
            "speed_scale": metrics.get("reference_speed_scale"),
            "yaw_rate_mse_share_clock_offset": share(w_raw, w),
            "vx_mse_share_clock_offset": share(v_raw, v),
            "vx_mse_share_speed_scale": speed_share,
        },
        "radar": {
            "yaw_rate_rmse": w,
            "vx_rmse": v_scaled,
            "group_error_shares": model.get("group_error_shares"),
            "covariance_model": {
                k: model.get(k) for k in ("doppler_bias_std", "azimuth_bias_std", "consistent")
            },
        },
    }


def budget_lines(metrics: dict[str, Any]) -> list[str]:
    """Terminal lines of the covariance model and the error budget (replay's summary)."""
    lines: list[str] = []
    model = metrics.get("covariance_model", {})
    if model.get("success"):
        lines.append(
            f"{'correlated error':<26}Doppler {model['doppler_bias_std']:.4f} m/s, azimuth "
            f"{np.rad2deg(model['azimuth_bias_std']):.3f} deg per radar and cycle"
        )
        ref_nees = model.get("reference_nees")
        if ref_nees:
            lines.append(
                f"{'group NEES white/model':<26}{ref_nees['before']:.2f} / {ref_nees['after']:.2f}"
                f" (consistent {ref_nees['interval'][0]:.2f}-{ref_nees['interval'][1]:.2f})"
            )
    budget = metrics.get("error_budget")
    if budget:
        ref = budget["reference"]

        def pct(value: float | None) -> str:
            return "n/a" if value is None else f"{100 * value:.0f} %"

        lines.append(
            f"{'reference share of MSE':<26}yaw rate {pct(ref['yaw_rate_mse_share_clock_offset'])}"
            f" (clock offset), vx {pct(ref['vx_mse_share_clock_offset'])} (clock offset) + "
            f"{pct(ref['vx_mse_share_speed_scale'])} (speed scale)"
        )
        radar = budget["radar"].get("group_error_shares")
        if radar:
            parts = ", ".join(
                f"{name} {100 * radar[name][0]:.0f} %" for name in ("white", "correlated")
            )
            lines.append(f"{'radar yaw-rate MSE':<26}{parts} explained by the covariance")
    return lines
