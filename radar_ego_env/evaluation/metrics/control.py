"""Control-quality metrics of one episode: pure functions on per-step arrays.

Each function takes the per-policy-step quantities of one episode (the ego's lane-relative
lateral offset, its speed, the applied action, the gap to the lead vehicle...; see
:func:`radar_ego_env.highway.probe.probe_step`, published as ``info["control"]``)
and returns one number, so the definitions can be checked by hand:

* :func:`lateral_error_rms` -- RMS of the lateral offset from the lane centre, m;
* :func:`lane_departures` -- excursions of the offset beyond a threshold, count per episode;
* :func:`offroad_fraction` -- fraction of steps off the road;
* :func:`speed_error_rms` -- RMS of speed minus the policy's target speed, m/s;
* :func:`steering_rms` -- RMS of the applied front-wheel steering angle, rad;
* :func:`acceleration_rms` -- RMS of the applied longitudinal acceleration, m/s^2;
* :func:`time_gap_violations` -- steps (or events) with a time gap to the lead vehicle
  below a threshold, count per episode.

Non-finite samples are ignored (a step with no lead vehicle has a NaN gap); an episode
with no usable sample gives NaN for an RMS and 0 for a count.
:func:`control_metrics` computes all of them from one dict of arrays.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "CONTROL_METRICS",
    "acceleration_rms",
    "control_metrics",
    "lane_departures",
    "lateral_error_rms",
    "metric_options",
    "offroad_fraction",
    "speed_error_rms",
    "steering_rms",
    "time_gap_violations",
]

FloatArray = NDArray[np.float64]

CONTROL_METRICS: tuple[str, ...] = (
    "lateral_error_rms",
    "lane_departures",
    "offroad_fraction",
    "speed_error_rms",
    "steering_rms",
    "acceleration_rms",
    "time_gap_violations",
    "centring_error_rms",
    "tracking_error_rms",
    "lane_change_overshoot",
    "lateral_acceleration_rms",
    "lateral_jerk_rms",
    "time_gap_error_rms",
    "offroad_longest",
)
"""Names of the metrics :func:`control_metrics` returns (the last seven from
:mod:`~radar_ego_env.evaluation.metrics.adas`)."""

#: Offset (m) at which a 2 m wide car's edge reaches the marking of highway-env's 4 m lane.
DEFAULT_DEPARTURE_THRESHOLD = 1.0
#: Time gap (s) below which following counts as too close (the "two-second rule" halved,
#: close to the 0.9 s minimum of ISO 15622 adaptive cruise control).
DEFAULT_MIN_TIME_GAP = 1.0


def _finite(values: ArrayLike) -> FloatArray:
    array = np.asarray(values, dtype=float).ravel()
    return array[np.isfinite(array)]


def _rms(values: ArrayLike) -> float:
    array = _finite(values)
    return float(np.sqrt(np.mean(array**2))) if array.size else float("nan")


def lateral_error_rms(lateral_offset: ArrayLike, ignore: ArrayLike | None = None) -> float:
    """RMS lateral offset of the ego from its lane centre, m.

    Args:
        lateral_offset: per step, the signed lateral coordinate of the ego's body centre in
            its lane (m; highway-env's ``lane.local_coordinates(position)[1]``).
        ignore: optional per-step boolean mask of steps left out (e.g. a start transient).

    Raises:
        ValueError: a mask of another length.
    """
    offset = np.asarray(lateral_offset, dtype=float).ravel()
    if ignore is not None:
        mask = np.asarray(ignore, dtype=bool).ravel()
        if mask.shape != offset.shape:
            raise ValueError(f"ignore has {mask.size} steps, lateral_offset {offset.size}")
        offset = offset[~mask]
    return _rms(offset)


def lane_departures(
    lateral_offset: ArrayLike,
    threshold: float = DEFAULT_DEPARTURE_THRESHOLD,
    ignore: ArrayLike | None = None,
) -> int:
    """Number of excursions of ``|lateral_offset|`` beyond ``threshold`` in one episode.

    An excursion is a maximal run of consecutive steps with ``|offset| > threshold``; a
    long excursion counts once. Steps where ``ignore`` is True (e.g. an intended lane
    change) and non-finite offsets end a run without starting one.

    Args:
        lateral_offset: per step, m from the lane centre.
        threshold: m (default 1.0: a 2 m wide car touches the marking of a 4 m lane).
        ignore: optional per-step boolean mask of steps not to judge.

    Raises:
        ValueError: a negative threshold or a mask of another length.
    """
    if not np.isfinite(threshold) or threshold < 0:
        raise ValueError(f"threshold must be a non-negative number of metres, got {threshold}")
    offset = np.asarray(lateral_offset, dtype=float).ravel()
    outside = np.abs(np.nan_to_num(offset, nan=0.0)) > threshold
    if ignore is not None:
        mask = np.asarray(ignore, dtype=bool).ravel()
        if mask.shape != offset.shape:
            raise ValueError(f"ignore has {mask.size} steps, lateral_offset {offset.size}")
        outside &= ~mask
    starts = outside & ~np.concatenate(([False], outside[:-1]))
    return int(np.count_nonzero(starts))


def offroad_fraction(on_road: ArrayLike) -> float:
    """Fraction of steps (0..1) with the ego off the road (``on_road`` False).

    Args:
        on_road: per step, whether the ego's centre lies on a lane (highway-env's
            ``vehicle.on_road``).
    """
    flags = np.asarray(on_road, dtype=bool).ravel()
    return float(np.mean(~flags)) if flags.size else float("nan")


def speed_error_rms(speed: ArrayLike, target_speed: ArrayLike) -> float:
    """RMS of ``speed - target_speed``, m/s.

    Args:
        speed: per step, the true ego speed (m/s).
        target_speed: the policy's target speed, m/s (a number or one per step).
    """
    speed = np.asarray(speed, dtype=float).ravel()
    target = np.broadcast_to(np.asarray(target_speed, dtype=float), speed.shape)
    return _rms(speed - target)


def steering_rms(steering: ArrayLike) -> float:
    """RMS of the applied front-wheel steering angle, rad."""
    return _rms(steering)


def acceleration_rms(acceleration: ArrayLike) -> float:
    """RMS of the applied longitudinal acceleration command, m/s^2."""
    return _rms(acceleration)


def time_gap_violations(
    gap: ArrayLike,
    speed: ArrayLike,
    min_time_gap: float = DEFAULT_MIN_TIME_GAP,
    count: str = "steps",
) -> int:
    """Steps (or events) whose time gap ``gap / speed`` is below ``min_time_gap``.

    Args:
        gap: per step, bumper-to-bumper distance to the lead vehicle in the ego's lane, m
            (NaN or inf when there is none).
        speed: per step, the ego speed, m/s; steps at standstill (speed <= 0) never violate.
        min_time_gap: s.
        count: ``"steps"`` counts violating steps, ``"events"`` counts runs of them.

    Raises:
        ValueError: arrays of different lengths, a bad threshold or ``count``.
    """
    if not np.isfinite(min_time_gap) or min_time_gap <= 0:
        raise ValueError(f"min_time_gap must be a positive number of seconds, got {min_time_gap}")
    if count not in ("steps", "events"):
        raise ValueError(f"count must be 'steps' or 'events', got {count!r}")
    gap = np.asarray(gap, dtype=float).ravel()
    speed = np.asarray(speed, dtype=float).ravel()
    if gap.shape != speed.shape:
        raise ValueError(f"gap has {gap.size} steps, speed {speed.size}")
    moving = np.isfinite(gap) & np.isfinite(speed) & (speed > 0)
    violating = np.zeros(gap.shape, dtype=bool)
    violating[moving] = gap[moving] < min_time_gap * speed[moving]
    if count == "steps":
        return int(np.count_nonzero(violating))
    starts = violating & ~np.concatenate(([False], violating[:-1]))
    return int(np.count_nonzero(starts))


def control_metrics(
    steps: Mapping[str, ArrayLike],
    target_speed: ArrayLike | None = None,
    departure_threshold: float = DEFAULT_DEPARTURE_THRESHOLD,
    min_time_gap: float = DEFAULT_MIN_TIME_GAP,
    skip_steps: int = 0,
    dt: float | None = None,
    time_gap: float | None = None,
    standstill_gap: float = 0.0,
) -> dict[str, float]:
    """Every metric of :data:`CONTROL_METRICS` for one episode.

    Args:
        steps: per-step arrays, keys as :func:`~radar_ego_env.highway.probe.probe_step`
            returns them: ``lateral_offset`` (m), ``on_road`` (bool), ``speed`` (m/s),
            ``steering`` (rad), ``acceleration`` (m/s^2), ``lead_gap`` (m); a missing key
            gives NaN for the metrics that need it.
        target_speed: the policy's target (m/s); without it ``speed_error_rms`` is NaN.
        departure_threshold: see :func:`lane_departures`.
        min_time_gap: see :func:`time_gap_violations`.
        skip_steps: leave out the first steps of the episode (a start transient, e.g.
            lane-keeping-v0's 4 m initial offset and its reference-lane switch).
        dt: the policy step, s (for jerk, overshoot window, time off road; None: the
            metrics that need it are NaN).
        time_gap, standstill_gap: the policy's time-gap setpoint ``g0 + T v`` (s, m;
            None: ``time_gap_error_rms`` is NaN). The time gap is judged after
            :data:`~radar_ego_env.evaluation.metrics.adas.TIME_GAP_SETTLE`.

    Returns:
        ``{name: value}`` with counts as floats (so episodes average in one array).
    """
    nan = float("nan")
    if int(skip_steps) < 0:
        raise ValueError(f"skip_steps must be >= 0, got {skip_steps}")

    def get(key: str) -> FloatArray | None:
        if key not in steps:
            return None
        return np.asarray(steps[key], dtype=float).ravel()[int(skip_steps) :]

    target = None
    if target_speed is not None:
        target = np.asarray(target_speed, dtype=float)
        target = target.ravel()[int(skip_steps) :] if target.ndim else target
    lateral, on_road, speed = get("lateral_offset"), get("on_road"), get("speed")
    steering, acceleration, gap = get("steering"), get("acceleration"), get("lead_gap")
    out = {
        "lateral_error_rms": lateral_error_rms(lateral) if lateral is not None else nan,
        "lane_departures": (
            float(lane_departures(lateral, departure_threshold)) if lateral is not None else nan
        ),
        "offroad_fraction": offroad_fraction(on_road) if on_road is not None else nan,
        "speed_error_rms": (
            speed_error_rms(speed, target) if speed is not None and target is not None else nan
        ),
        "steering_rms": steering_rms(steering) if steering is not None else nan,
        "acceleration_rms": acceleration_rms(acceleration) if acceleration is not None else nan,
        "time_gap_violations": (
            float(time_gap_violations(gap, speed, min_time_gap))
            if gap is not None and speed is not None
            else nan
        ),
    }
    out.update(_adas_metrics(get, dt, time_gap, standstill_gap))
    return out


def _adas_metrics(
    get: Any, dt: float | None, time_gap: float | None, standstill_gap: float
) -> dict[str, float]:
    from radar_ego_env.evaluation.metrics import adas

    nan = float("nan")
    lateral, reference, active = (
        get("lateral_offset"),
        get("lateral_reference"),
        get("lane_change_active"),
    )
    speed, steering, on_road, gap = get("speed"), get("steering"), get("on_road"), get("lead_gap")
    out = dict.fromkeys(CONTROL_METRICS[7:], nan)
    if lateral is not None and lateral.size:
        centring, tracking = adas.centring_tracking_errors(lateral, reference, active)
        out.update(centring_error_rms=centring, tracking_error_rms=tracking)
        if reference is not None and active is not None and dt:
            out["lane_change_overshoot"] = adas.lane_change_overshoot(
                lateral, reference, active, dt
            )
    if speed is not None and steering is not None and dt:
        accel, jerk = adas.comfort(speed, steering, dt)
        out.update(lateral_acceleration_rms=accel, lateral_jerk_rms=jerk)
    if gap is not None and speed is not None and time_gap is not None and dt:
        settle = round(adas.TIME_GAP_SETTLE / dt)
        out["time_gap_error_rms"] = adas.time_gap_error_rms(
            gap, speed, time_gap, standstill_gap, skip_steps=settle
        )
    if on_road is not None and dt:
        out["offroad_longest"] = adas.longest_offroad(on_road, dt)
    return out


def metric_options(policy: Any, policy_frequency: float) -> dict[str, Any]:
    """``target_speed``, ``skip_steps``, ``dt`` and the time-gap setpoint of the control
    metrics for ``policy``.

    ``target_speed``: the policy's ``target_speed`` attribute (m/s), else ``None``;
    ``skip_steps``: its ``SETTLE_TIME`` (s, a start transient such as lane-keeping-v0's
    4 m initial offset) in policy steps, else 0.
    """
    target = getattr(policy, "target_speed", None)
    settle = float(getattr(policy, "SETTLE_TIME", 0.0))
    time_gap = getattr(policy, "time_gap", None)
    return {
        "target_speed": None if target is None else float(target),
        "skip_steps": round(settle * float(policy_frequency)),
        "dt": 1.0 / float(policy_frequency),
        "time_gap": None if time_gap is None else float(time_gap),
        "standstill_gap": float(getattr(policy, "standstill_gap", 0.0)),
    }
