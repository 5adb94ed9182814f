"""``radar-ego replay``: the estimator over a recorded sequence, scored against its reference.

Pipeline (:func:`replay`):

1. the recording's cycles (those of one time stamp merged) -> the env's tracker,
   :class:`~radar_ego_env.estimation.tracker.EgoMotionTracker`, with
   :class:`~radar_ego_env.estimation.tracker_settings.TrackerSettings`: the env's defaults
   with :data:`~radar_ego_env.estimation.tracker_settings.RECORDING_OVERRIDES` (2 DOF, the
   ``"car"`` process noise), each overridable. One-radar cycles go through the
   asynchronous filter (``async_estimator="filter"``, default: one estimate per radar
   cycle at its time) or sliding groups of the latest cycle of each radar (``"groups"``,
   ``window_s``; stamped with the group's detection-weighted mean time), gated and held
   as in the env; cycles of every radar at once (synchronised radars) through the
   multi-radar estimator;
2. optionally ``calibrate``: :func:`~radar_ego_env.estimation.calibrate_mounts` on
   disjoint groups (no reference used), then the corrected mounts;
3. the estimator with the given sigmas ("before"), then the noise fitted to the residuals
   (:func:`~radar_ego_env.estimation.fit_noise` on disjoint groups) and the estimator
   again ("after": the reported estimate);
4. the clock offset (reference time minus radar time) by least squares of the estimate
   against the reference over ``+-search_s`` (speed scale fitted at each candidate,
   weights from the reported variances, errors clipped at 5 sigma), a parabola through the
   best grid point and its neighbours for the sub-sample optimum; then RMSE, NEES (before
   and after the noise fit), labels' precision/recall, dead reckoning;
5. the covariance model of per-radar, per-cycle correlated error fitted truth-free on the
   disjoint groups (:func:`~radar_ego_env.estimation.fit_covariance_model`), the groups'
   NEES against the reference before/after it, and the error budget (what is the
   reference's: clock offset, speed scale; what is the radar's: the rest).
"""

from __future__ import annotations

import json
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.datasets import (
    Recording,
    ReferenceOdometry,
    group_latest_per_sensor,
)
from radar_ego_env.datasets.formats import (  # the replay command's inputs
    FORMATS,
    LOADER_OPTIONS,
    check_inputs,
    detect_format,
    load_recording,
)
from radar_ego_env.estimation import (
    CalibrationResult,
    NoiseFit,
    calibrate_mounts,
    fit_noise,
)
from radar_ego_env.estimation.tracker import TrackerResult
from radar_ego_env.estimation.tracker_settings import ASYNC_ESTIMATORS, TrackerSettings
from radar_ego_env.evaluation.metrics.estimation import nees
from radar_ego_env.evaluation.replay.budget import (
    budget_lines,
    covariance_model_metrics,
    error_budget,
)
from radar_ego_env.evaluation.replay.estimation import (
    radar_cycles,
    recording_timing,
    track_recording,
)
from radar_ego_env.evaluation.runtime.outdir import REPLAY_OUTPUTS
from radar_ego_env.radar import LABEL_STATIONARY

__all__ = [
    "FORMATS",
    "LOADER_OPTIONS",
    "REPLAY_OUTPUTS",
    "ClockAlignment",
    "ReplayResult",
    "check_inputs",
    "detect_format",
    "estimate_clock_offset",
    "load_recording",
    "replay",
    "write_replay_outputs",
]


@dataclass(frozen=True)
class ClockAlignment:
    """Result of :func:`estimate_clock_offset`.

    Attributes:
        offset_s: reference time minus radar time, s.
        speed_scale: reference speed / estimated speed at that offset (LS through 0).
        cost: normalised cost at the optimum (mean clipped squared error per sample).
        at_bound: the optimum lies at the edge of the search window (not trustworthy).
        n_samples: estimates used.
        grid_s, grid_cost: the searched offsets and their costs (for a figure).
    """

    offset_s: float
    speed_scale: float
    cost: float
    at_bound: bool
    n_samples: int
    grid_s: np.ndarray = field(repr=False)
    grid_cost: np.ndarray = field(repr=False)


def _aligned_cost(
    t: np.ndarray,
    est: np.ndarray,
    var: np.ndarray,
    reference: ReferenceOdometry,
    offset: float,
    clip: float = 5.0,
) -> tuple[float, float, int]:
    ref = reference.at(t + offset)
    ok = np.isfinite(ref.vx) & np.isfinite(ref.yaw_rate)
    if ok.sum() < 10:
        return np.inf, np.nan, int(ok.sum())
    r_vx, r_w = ref.vx[ok], ref.yaw_rate[ok]
    e_w, e_vx = est[ok, 0], est[ok, 1]
    v_w, v_vx = var[ok, 0], var[ok, 1]
    denom = float(np.sum(r_vx * r_vx / v_vx))
    scale = float(np.sum(r_vx * e_vx / v_vx) / denom) if denom > 0 else 1.0
    z_vx = np.clip((e_vx - scale * r_vx) / np.sqrt(v_vx), -clip, clip)
    z_w = np.clip((e_w - r_w) / np.sqrt(v_w), -clip, clip)
    cost = float(np.mean(z_vx**2 + z_w**2))
    return cost, (1.0 / scale if scale != 0 else np.nan), int(ok.sum())


def estimate_clock_offset(
    time: np.ndarray,
    state: np.ndarray,
    covariance: np.ndarray,
    valid: np.ndarray,
    reference: ReferenceOdometry,
    search_s: float = 0.5,
    step_s: float = 0.002,
) -> ClockAlignment:
    """Reference time minus radar time that best aligns the estimate with the reference.

    Least squares of the estimated (yaw_rate, vx) against the reference interpolated at
    ``time + offset`` (reference speed scaled by a factor fitted at each candidate), each
    error divided by its reported standard deviation and clipped at 5 (robust to outlier
    cycles); grid over ``[-search_s, search_s]`` in ``step_s`` steps, then the vertex of the
    parabola through the best point and its neighbours.
    """
    ok = np.asarray(valid, bool) & np.all(np.isfinite(state[:, :2]), axis=1)
    t = np.asarray(time, float)[ok]
    est = np.asarray(state, float)[ok]
    var = np.diagonal(np.asarray(covariance, float)[ok], axis1=1, axis2=2)[:, :2]
    var = np.maximum(var, 1e-12)
    grid = np.arange(-search_s, search_s + 0.5 * step_s, step_s)
    costs = np.array([_aligned_cost(t, est, var, reference, c)[0] for c in grid])
    if not np.isfinite(costs).any():
        return ClockAlignment(np.nan, np.nan, np.nan, True, 0, grid, costs)
    k = int(np.nanargmin(costs))
    best = grid[k]
    if 0 < k < grid.size - 1 and np.all(np.isfinite(costs[k - 1 : k + 2])):
        lo, mid, hi = costs[k - 1 : k + 2]
        denom = lo - 2 * mid + hi
        if denom > 0:
            best += 0.5 * step_s * (lo - hi) / denom
    cost, scale, n = _aligned_cost(t, est, var, reference, best)
    at_bound = k in (0, grid.size - 1)
    return ClockAlignment(float(best), float(scale), cost, at_bound, n, grid, costs)


@dataclass(frozen=True)
class ReplayResult:
    """Everything :func:`write_replay_outputs` writes.

    ``time`` (G,) s radar clock of each estimate (``TrackerResult.estimate_time``);
    ``state``/``covariance`` the reported estimate (after the noise fit; NaN where not
    valid); ``track`` the tracker's whole output of that pass and ``settings`` its
    settings; ``state_before``/``covariance_before`` with the given
    sigmas; ``reference_state`` (G, 3) the reference at ``time + clock_offset`` (NaN
    without one); ``metrics`` the metrics.json dict.
    """

    name: str
    time: np.ndarray
    state: np.ndarray
    covariance: np.ndarray
    valid: np.ndarray
    n_detections: np.ndarray
    n_inliers: np.ndarray
    state_before: np.ndarray
    covariance_before: np.ndarray
    reference_state: np.ndarray
    reference_pose: np.ndarray
    metrics: dict[str, Any]
    reference_speed_scale: float
    alignment: ClockAlignment | None
    calibration: CalibrationResult | None
    noise: NoiseFit | None
    track: TrackerResult | None = None
    settings: TrackerSettings | None = None


def _nees_stats(error: np.ndarray, cov: np.ndarray, valid: np.ndarray, dims: np.ndarray):
    ok = valid & np.all(np.isfinite(error[:, dims]), axis=1)
    if not ok.any():
        return None, None
    values = nees(np.where(np.isfinite(error), error, 0.0)[ok], cov[ok], dims)
    values = values[np.isfinite(values)]
    if not values.size:
        return None, None
    return float(np.mean(values)), float(np.median(values))


def _rmse(a: np.ndarray, b: np.ndarray, ok: np.ndarray) -> float | None:
    d = (a - b)[ok]
    d = d[np.isfinite(d)]
    return float(np.sqrt(np.mean(d * d))) if d.size else None


def replay(
    recording: Recording,
    dof: int | None = None,
    calibrate: bool = False,
    *,
    settings: TrackerSettings | dict[str, Any] | None = None,
    window_s: float = 0.1,
    async_estimator: str | None = None,
    process_model: str | None = None,
    process_noise: tuple[float, float, float] | None = None,
    solver: str | None = None,
    sigma_azimuth: float = float(np.deg2rad(1.0)),
    sigma_velocity: float = 0.1,
    fit_noise_parameters: bool = True,
    fit_covariance: bool = True,
    clock_offset_s: float | None = None,
    search_s: float = 0.5,
    seed: int | np.random.SeedSequence = 0,
    progress: bool = True,
) -> ReplayResult:
    """Run the env's tracker over ``recording`` and score it (see the module docstring).

    Args:
        recording: from :func:`load_recording` (or the loaders).
        dof, solver, async_estimator, process_model (``filter_process``), process_noise
            (``filter_noise``): set over ``settings`` when given (``None``: the settings').
        calibrate: estimate the mounting yaws first (truth-free) and use them.
        settings: the tracker's settings; default
            :meth:`TrackerSettings.for_recordings() <radar_ego_env.estimation.
            tracker_settings.TrackerSettings.for_recordings>` (the env's defaults with 2
            DOF and the ``"car"`` process noise).
        window_s: s, oldest member of a group relative to its newest cycle (the groups
            of ``async_estimator="groups"``, and of the calibration and noise fits).
        sigma_azimuth (rad), sigma_velocity (m/s): the radar noise the estimator assumes
            where the settings leave it ``None`` (the "before" pass).
        fit_noise_parameters: refit the sigmas on the residuals and re-estimate.
        fit_covariance: fit the correlated-error covariance model (truth-free) and
            report it, with the NEES before/after it and the error budget.
        clock_offset_s: fixed reference-minus-radar offset (s); ``None`` estimates it.
        search_s: s, half-width of the offset search.
        seed: RANSAC seed (a ``SeedSequence`` reproduces an env's stream exactly).
        progress: show a tqdm progress bar.

    Raises:
        ValueError: no radar cycles, bad settings.
    """
    if dof is not None and dof not in (2, 3):
        raise ValueError(f"dof must be 2 or 3, got {dof!r}")
    if async_estimator is not None and async_estimator not in ASYNC_ESTIMATORS:
        raise ValueError(
            f"async_estimator must be one of {ASYNC_ESTIMATORS}, got {async_estimator!r}"
        )
    if settings is None:
        settings = TrackerSettings.for_recordings()
    settings = TrackerSettings.from_dict(settings)
    estimator_changes = {k: v for k, v in (("dof", dof), ("solver", solver)) if v is not None}
    changes = {
        k: v
        for k, v in (
            ("async_estimator", async_estimator),
            ("filter_process", process_model),
            ("filter_noise", process_noise),
        )
        if v is not None
    }
    settings = settings.replace(
        **changes,
        group_window_s=window_s,
        estimator=settings.estimator.replace(**estimator_changes),
    )
    dof = settings.estimator.dof
    cycles = radar_cycles(recording.cycles)
    if not cycles:
        raise ValueError(f"{recording.source}: no radar detections to replay")
    disjoint = group_latest_per_sensor(recording.cycles, window_s, mode="disjoint")
    mounts = np.array(recording.mounts, dtype=float)
    timing = recording_timing(cycles, len(mounts))
    fit_seed = np.random.default_rng(seed) if isinstance(seed, np.random.SeedSequence) else seed
    calibration = None
    if calibrate:
        calibration = calibrate_mounts(
            disjoint, mounts, dof, sigma_azimuth, sigma_velocity, seed=fit_seed
        )
        mounts = calibration.mounts
    from tqdm.auto import tqdm

    passes = 2 if fit_noise_parameters else 1
    bar = tqdm(
        total=passes * len(cycles), desc="replay", unit="cycle", disable=not progress, leave=False
    )

    def run(sigma_az: float, sigma_v: float) -> tuple[Any, TrackerResult]:
        return track_recording(
            cycles, mounts, settings, sigma_azimuth=sigma_az, sigma_velocity=sigma_v,
            timing=timing, seed=seed, progress=bar,
        )  # fmt: skip

    started = _time.perf_counter()
    tracker, track_before = run(sigma_azimuth, sigma_velocity)
    seconds_per_cycle = (_time.perf_counter() - started) / len(cycles)
    noise = None
    track = track_before
    if fit_noise_parameters:
        noise = fit_noise(
            disjoint,
            mounts,
            dof,
            sigma_azimuth=sigma_azimuth,
            sigma_velocity=sigma_velocity,
            seed=fit_seed,
        )
        if noise.n_detections >= 20:
            tracker, track = run(noise.sigma_azimuth, noise.sigma_velocity)
        else:
            bar.update(len(cycles))
    bar.close()
    before = _reported(track_before)
    state, cov, valid, n_det, n_in, stationary = _reported(track)
    est = tracker.estimator_settings
    times = track.estimate_time

    metrics: dict[str, Any] = {
        "recording": recording.name,
        "format": recording.metadata.get("format"),
        "dof": dof,
        "solver": est.solver,
        "async_estimator": settings.async_estimator,
        "timing": timing,
        "group_window_s": window_s,
        "tracker_settings": settings.to_dict(),
        "cycles": len(recording.cycles),
        "groups": len(cycles),
        "valid_fraction": float(np.mean(valid)),
        "seconds_per_cycle": seconds_per_cycle,
        "sigma_azimuth_rad": float(est.sigma_azimuth),
        "sigma_velocity_mps": float(est.sigma_velocity),
    }
    if noise is not None:
        metrics["noise_fit"] = noise.as_dict()
    if calibration is not None:
        metrics["calibration"] = calibration.as_dict()
    if recording.has_labels:
        tp = fp = fn = 0
        for c, mask, ok in zip(cycles, stationary, valid, strict=True):
            if ok and c.label is not None:
                truth = c.label == LABEL_STATIONARY
                tp += int(np.sum(mask & truth))
                fp += int(np.sum(mask & ~truth))
                fn += int(np.sum(~mask & truth))
        metrics["stationary_precision"] = tp / (tp + fp) if tp + fp else None
        metrics["stationary_recall"] = tp / (tp + fn) if tp + fn else None

    ref_state = np.full((len(cycles), 3), np.nan)
    ref_pose = np.full((len(cycles), 3), np.nan)
    alignment = None
    ref = recording.reference
    if ref is not None:
        if clock_offset_s is None:
            alignment = estimate_clock_offset(times, state, cov, valid, ref, search_s)
            offset = alignment.offset_s if np.isfinite(alignment.offset_s) else 0.0
            metrics["clock_offset_s"] = alignment.offset_s
            metrics["clock_offset_at_search_bound"] = alignment.at_bound
            metrics["reference_speed_scale"] = alignment.speed_scale
        else:
            offset = float(clock_offset_s)
            metrics["clock_offset_s"] = offset
            metrics["clock_offset_given"] = True
        sample = ref.at(times + offset)
        ref_state = sample.state()
        ref_pose = np.stack([sample.x, sample.y, sample.yaw], axis=1)
        ok = valid & np.isfinite(ref_state[:, 1])
        metrics["yaw_rate_rmse"] = _rmse(state[:, 0], ref_state[:, 0], ok)
        metrics["vx_rmse"] = _rmse(state[:, 1], ref_state[:, 1], ok)
        metrics["vy_rmse"] = _rmse(state[:, 2], ref_state[:, 2], ok) if ref.has_vy else None
        raw = ref.at(times).state()
        ok0 = valid & np.isfinite(raw[:, 1])
        metrics["yaw_rate_rmse_unaligned"] = _rmse(state[:, 0], raw[:, 0], ok0)
        metrics["vx_rmse_unaligned"] = _rmse(state[:, 1], raw[:, 1], ok0)
        # consistency of the estimator, not of the reference's speed scale: NEES against
        # the reference with its fitted speed scale removed
        scale = metrics.get("reference_speed_scale") or 1.0
        scaled = ref_state.copy()
        scaled[:, 1:] /= scale
        metrics["vx_rmse_speed_scaled"] = _rmse(state[:, 1], scaled[:, 1], ok)
        dims = np.array([True, True, dof == 3 and ref.has_vy])
        mean_b, median_b = _nees_stats(before[0] - scaled, before[1], before[2], dims)
        mean_a, median_a = _nees_stats(state - scaled, cov, valid, dims)
        metrics["nees_dof"] = int(dims.sum())
        metrics["nees"] = mean_a
        metrics["nees_median"] = median_a
        metrics["nees_before_noise_fit"] = mean_b
        metrics["nees_median_before_noise_fit"] = median_b
        metrics["reference_time_coverage"] = float(np.mean(np.isfinite(ref_state[:, 1])))
    if fit_covariance:
        metrics["covariance_model"] = covariance_model_metrics(
            disjoint, mounts, dof, float(est.sigma_azimuth), float(est.sigma_velocity), ref,
            metrics.get("clock_offset_s") or 0.0, metrics.get("reference_speed_scale") or 1.0,
            fit_seed,
        )  # fmt: skip
    if ref is not None:
        metrics["error_budget"] = error_budget(metrics)
    return ReplayResult(
        name=recording.name,
        time=times,
        state=state,
        covariance=cov,
        valid=valid,
        n_detections=n_det,
        n_inliers=n_in,
        state_before=before[0],
        covariance_before=before[1],
        reference_state=ref_state,
        reference_pose=ref_pose,
        metrics=metrics,
        reference_speed_scale=float(metrics.get("reference_speed_scale") or 1.0),
        alignment=alignment,
        calibration=calibration,
        noise=noise,
        track=track,
        settings=settings,
    )


def _reported(track: TrackerResult) -> tuple[Any, ...]:
    """``(state, covariance, valid, n_detections, n_inliers, stationary)``: each cycle's
    own estimate, NaN where not valid (a held value is not a measurement to score)."""
    valid = track.valid
    return (
        np.where(valid[:, None], track.measurement, np.nan),
        np.where(valid[:, None, None], track.measurement_covariance, np.nan),
        valid,
        track.n_detections,
        track.n_inliers,
        track.stationary,
    )


def _json_safe(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, float | np.floating):
        return float(value) if np.isfinite(value) else None
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def write_replay_outputs(result: ReplayResult, out: str | Path, figures: bool = True) -> dict:
    """Write ``metrics.json``, ``cycles.csv`` and the PNG figures into ``out``."""
    from radar_ego_env.evaluation.replay.figures import (
        plot_replay_errors,
        plot_replay_estimate,
        plot_replay_trajectory,
    )

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": out / "metrics.json", "cycles": out / "cycles.csv"}
    paths["metrics"].write_text(json.dumps(_json_safe(result.metrics), indent=2) + "\n")
    std = np.sqrt(np.clip(np.diagonal(result.covariance, axis1=1, axis2=2), 0, None))
    offset = result.metrics.get("clock_offset_s") or 0.0
    dims = np.isfinite(result.reference_state[:, :2]).all(axis=1)
    err = result.state - result.reference_state
    per_cycle = np.full(len(result.time), np.nan)
    if dims.any():
        use = np.array([True, True, result.metrics.get("nees_dof", 2) == 3])
        ok = result.valid & dims
        if ok.any():
            per_cycle[ok] = nees(np.nan_to_num(err[ok]), result.covariance[ok], use)
    columns = {
        "time": result.time,
        "time_reference": result.time + offset,
        "valid": result.valid.astype(int),
        "n_detections": result.n_detections,
        "n_inliers": result.n_inliers,
        "yaw_rate": result.state[:, 0],
        "vx": result.state[:, 1],
        "vy": result.state[:, 2],
        "std_yaw_rate": std[:, 0],
        "std_vx": std[:, 1],
        "std_vy": std[:, 2],
        "ref_yaw_rate": result.reference_state[:, 0],
        "ref_vx": result.reference_state[:, 1],
        "ref_vy": result.reference_state[:, 2],
        "nees": per_cycle,
    }
    header = ",".join(columns)
    table = np.column_stack([np.asarray(v, dtype=float) for v in columns.values()])
    np.savetxt(paths["cycles"], table, delimiter=",", header=header, comments="", fmt="%.9g")
    if figures:
        paths["estimate_figure"] = plot_replay_estimate(result, out / "replay_estimate.png")
        paths["error_figure"] = plot_replay_errors(result, out / "replay_errors.png")
        paths["trajectory_figure"] = plot_replay_trajectory(result, out / "replay_trajectory.png")
    return paths


def format_summary(metrics: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    keys = (
        ("groups", "d"),
        ("valid_fraction", ".4f"),
        ("clock_offset_s", "+.4f"),
        ("reference_speed_scale", ".4f"),
        ("yaw_rate_rmse", ".5f"),
        ("vx_rmse", ".4f"),
        ("vx_rmse_unaligned", ".4f"),
        ("vx_rmse_speed_scaled", ".4f"),
        ("vy_rmse", ".4f"),
        ("nees_before_noise_fit", ".2f"),
        ("nees", ".2f"),
        ("nees_median", ".2f"),
        ("stationary_precision", ".4f"),
        ("stationary_recall", ".4f"),
        ("seconds_per_cycle", ".2e"),
    )
    lines = []
    for key, spec in keys:
        value = metrics.get(key)
        text = (
            "n/a"
            if value is None or (isinstance(value, float) and value != value)
            else format(value, spec)
        )
        lines.append(f"{key:<26}{text:>14}")
    if "calibration" in metrics:
        cal = metrics["calibration"]
        deg = ", ".join(f"{np.rad2deg(v):+.3f}" for v in cal["yaw_offset_rad"])
        lines.append(f"{'mount yaw offsets [deg]':<26}{deg:>14}  ({cal['status']})")
    lines.extend(budget_lines(metrics))
    return "\n".join(lines)
