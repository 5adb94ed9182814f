"""Verdicts on paired arms with one interval per decision: what is shown is what decides.

An evaluation drives the same episodes (same seeds) in up to three arms: ``truth``,
``radar`` and ``blind`` (the same controller without ego-motion feedback). Two paired
comparisons are judged per metric:

* ``delta`` = radar - truth: what the estimate costs;
* ``value`` = blind - radar: what the radar buys over driving blind.

**One method.** Each entry carries one 95 % confidence interval (``ci95``) and its verdict
is read off that interval and nothing else:

* continuous metrics (RMS errors, counts per episode): the paired *t* interval
  ``mean +- t(0.975, n-1) s / sqrt(n)`` of the per-episode differences;
* rare events (an episode with a collision, off road for more than a second, either):
  per arm the exact Clopper-Pearson 97.5 % interval of the event rate
  (``scipy.stats.binomtest``), and for the difference of two arms the interval
  ``[lo_a - hi_b, hi_a - lo_b]`` of the two (Bonferroni: at least 95 %). Zero events in
  ten episodes still allow a 31 % rate, so it is ``inconclusive``, never ``equivalent``.

With ``margin`` (the equivalence margin) and ``materiality`` (the smallest change that
matters, never below the margin), both in the metric's units
(:data:`CRITERIA`, justified in docs/controllers.md):

* ``equivalent``: the interval lies inside ``(-margin, +margin)`` (two one-sided tests at
  2.5 % each);
* ``degraded`` (``value``: ``radar_worse``): the interval excludes zero on the worse side
  and the mean is worse by more than ``materiality``;
* ``improved`` (``value``: ``radar_better``): the same on the better side;
* ``inconclusive``: none of these; ``episodes_needed`` says how many episodes, at the
  observed mean and spread, would decide it (``None``: none would, the mean lies between
  the margin and the materiality).

**The overall verdict** of a run (:func:`overall_verdict`), in this order:

1. ``worse_than_blind``: with a blind arm, some metric's radar is materially worse than
   blind, its one-sided p-value (H0: not worse) below 0.025 after Holm's step-down
   correction over the metrics;
2. ``degraded``: the same for radar against truth;
3. ``equivalent``: every metric's ``delta`` is ``equivalent`` (an intersection-union
   test: each at its own level, no correction needed; Berger 1982);
4. ``inconclusive``: otherwise, with the episodes a decisive run would need.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats as _stats

__all__ = [
    "ALPHA",
    "CRITERIA",
    "OVERALL_VERDICTS",
    "RARE_EVENTS",
    "Criterion",
    "compare",
    "exact_rate_interval",
    "holm",
    "overall_verdict",
    "paired_t_interval",
    "rate_difference_interval",
]

ALPHA = 0.025
"""One-sided level of every decision (the two-sided 95 % interval)."""

OVERALL_VERDICTS = ("equivalent", "degraded", "worse_than_blind", "inconclusive")
"""What :func:`overall_verdict` returns."""

UNJUDGED = ("n/a", "descriptive")
"""Verdicts of entries the overall verdict leaves out (no data; no physical unit)."""

MAX_EPISODES = 100_000
"""``episodes_needed`` above this is reported as ``None`` (no practical run decides)."""


@dataclass(frozen=True)
class Criterion:
    """Equivalence margin and materiality of one metric, in its units.

    Attributes:
        margin: half-width of the equivalence region (metric units).
        materiality: smallest change that matters (>= ``margin``).
        higher_is_better: the metric's direction.
        unit: the unit the two numbers are in.
        anchor: what the numbers come from (a standard, a driver's perception).
    """

    margin: float
    materiality: float
    higher_is_better: bool
    unit: str
    anchor: str

    def __post_init__(self) -> None:
        if not (0 < self.margin <= self.materiality):
            raise ValueError(
                f"need 0 < margin <= materiality, got {self.margin}, {self.materiality}"
            )


CRITERIA: dict[str, Criterion] = {
    "collision_rate": Criterion(
        0.05, 0.05, False, "per episode", "one more crash in 20 episodes; any increase matters"
    ),
    "offroad_rate": Criterion(
        0.05, 0.05, False, "per episode", "episodes off the road for more than 1 s, as collisions"
    ),
    "catastrophic_rate": Criterion(
        0.05, 0.05, False, "per episode", "collision or off road > 1 s, as collisions"
    ),
    "lateral_error_rms": Criterion(
        0.10,
        0.20,
        False,
        "m",
        "0.10 m: a lane marking's width; 0.20 m: a fifth of the 1 m "
        "a 2 m car has to the marking of a 4 m lane",
    ),
    "centring_error_rms": Criterion(0.10, 0.20, False, "m", "as lateral_error_rms"),
    "tracking_error_rms": Criterion(0.10, 0.20, False, "m", "as lateral_error_rms"),
    "lane_change_overshoot": Criterion(0.10, 0.20, False, "m", "as lateral_error_rms"),
    "lane_departures": Criterion(
        0.25, 0.50, False, "per episode", "one extra marking crossing in four / two episodes"
    ),
    "offroad_fraction": Criterion(0.01, 0.02, False, "of the time", "0.3 / 0.6 s of 30 s"),
    "lateral_acceleration_rms": Criterion(
        0.10, 0.30, False, "m/s^2", "0.30 m/s^2: 10 % of ISO 11270's 3 m/s^2 lane-keeping limit"
    ),
    "lateral_jerk_rms": Criterion(
        0.25, 0.50, False, "m/s^3", "0.50 m/s^3: 10 % of ISO 11270's 5 m/s^3 limit"
    ),
    "steering_rms": Criterion(
        0.005, 0.01, False, "rad", "0.01 rad road-wheel angle = 9 deg at a 15:1 steering wheel"
    ),
    "speed_error_rms": Criterion(
        0.25, 0.50, False, "m/s", "0.5 m/s = 1.8 km/h, below a speedometer's tolerance"
    ),
    "acceleration_rms": Criterion(
        0.10, 0.20, False, "m/s^2", "0.20 m/s^2: 10 % of ISO 15622's 2 m/s^2 ACC acceleration"
    ),
    "time_gap_error_rms": Criterion(
        0.10, 0.20, False, "s", "0.20 s: a quarter of ISO 15622's 0.8 s minimum time gap"
    ),
    "time_gap_violations": Criterion(
        5.0, 10.0, False, "steps", "1 s / 2 s below a 1 s gap at 5 Hz"
    ),
}
"""Margins and materialities per metric (docs/controllers.md explains each). Never tuned to
a controller: the same numbers for every policy and scenario."""

RARE_EVENTS: tuple[str, ...] = ("collision_rate", "offroad_rate", "catastrophic_rate")
"""Per-episode binary outcomes judged with exact binomial intervals."""


# --------------------------------------------------------------------------- intervals


def paired_t_interval(differences: ArrayLike, confidence: float = 0.95) -> tuple[float, float]:
    """Two-sided t interval of the mean of ``differences`` (NaNs dropped).

    One difference, or all equal, give no spread estimate: the interval is ``(-inf, inf)``
    for ``n < 2`` and the value itself when every difference is equal and ``n >= 2``
    (nothing varies between episodes, e.g. an unused feature).
    """
    d = np.asarray(differences, dtype=float).ravel()
    d = d[np.isfinite(d)]
    if d.size < 2:
        return (-math.inf, math.inf)
    if np.ptp(d) == 0.0:  # all equal (the mean of equal floats may round off them)
        return (float(d[0]), float(d[0]))
    mean = float(np.mean(d))
    sd = float(np.std(d, ddof=1))
    half = float(_stats.t.ppf(0.5 + confidence / 2, d.size - 1)) * sd / math.sqrt(d.size)
    return (mean - half, mean + half)


def exact_rate_interval(events: int, n: int, confidence: float = 0.975) -> tuple[float, float]:
    """Clopper-Pearson interval of a binomial rate: ``events`` of ``n`` episodes."""
    if n <= 0:
        return (0.0, 1.0)
    ci = _stats.binomtest(int(events), int(n)).proportion_ci(confidence, method="exact")
    return (float(ci.low), float(ci.high))


def rate_difference_interval(k_a: int, k_b: int, n: int) -> tuple[float, float]:
    """At-least-95 % interval of ``rate_a - rate_b`` from two 97.5 % exact intervals."""
    lo_a, hi_a = exact_rate_interval(k_a, n)
    lo_b, hi_b = exact_rate_interval(k_b, n)
    return (lo_a - hi_b, hi_a - lo_b)


def holm(pvalues: Sequence[float]) -> list[float]:
    """Holm's step-down adjusted p-values (same order as ``pvalues``; NaN stays NaN)."""
    p = np.asarray(pvalues, dtype=float)
    keep = np.flatnonzero(np.isfinite(p))
    adjusted = np.full(p.shape, np.nan)
    order = keep[np.argsort(p[keep], kind="stable")]
    m = len(order)
    running = 0.0
    for rank, index in enumerate(order):
        running = max(running, min(1.0, (m - rank) * p[index]))
        adjusted[index] = running
    return adjusted.tolist()


# --------------------------------------------------------------------------- one entry


def _one_sided_worse_p(d: np.ndarray) -> float:
    """p of H0 "mean <= 0" (not worse) for differences oriented so that > 0 is worse."""
    if d.size < 2:
        return 1.0
    mean = float(np.mean(d))
    if np.ptp(d) == 0.0:
        return 0.0 if mean > 0 else 1.0
    sd = float(np.std(d, ddof=1))
    return float(_stats.t.sf(mean / (sd / math.sqrt(d.size)), d.size - 1))


def _rate_worse_p(k_worse: int, k_ref: int, n: int) -> float:
    """Smallest one-sided level at which the exact rate interval excludes zero (worse side).

    Found on a grid of levels (exact intervals are monotone in the level): the p-value of
    the same rule the interval applies.
    """
    if k_worse <= k_ref:
        return 1.0
    for p in (1e-6, 1e-5, 1e-4, 1e-3, 0.005, 0.01, 0.025, 0.05, 0.1, 0.2, 0.5):
        lo_a, _ = exact_rate_interval(k_worse, n, 1 - p)
        _, hi_b = exact_rate_interval(k_ref, n, 1 - p)
        if lo_a - hi_b > 0:
            return 2 * p  # two intervals at level 1 - p each: Bonferroni
    return 1.0


def _decide(lo: float, hi: float, worse_mean: float, criterion: Criterion, orient: float) -> str:
    """``equivalent`` / ``worse`` / ``better`` / ``inconclusive`` from one interval.

    ``lo, hi`` of the raw difference; ``orient`` = +1 when a positive raw difference is
    worse, -1 otherwise; ``worse_mean`` = orient * mean.
    """
    if -criterion.margin < lo and hi < criterion.margin:
        return "equivalent"
    worse_lo = min(orient * lo, orient * hi)
    worse_hi = max(orient * lo, orient * hi)
    if worse_lo > 0 and worse_mean > criterion.materiality:
        return "worse"
    if worse_hi < 0 and -worse_mean > criterion.materiality:
        return "better"
    return "inconclusive"


def _smallest(decides: Any, start: int) -> int | None:
    """The smallest ``n >= start`` with ``decides(n)`` (monotone), or ``None`` beyond
    :data:`MAX_EPISODES`: doubling, then bisection."""
    high = max(int(start), 2)
    while not decides(high):
        if high >= MAX_EPISODES:
            return None
        high = min(2 * high, MAX_EPISODES)
    low = max(int(start), 2) - 1  # decides(low) is false or below the start
    while high - low > 1:
        mid = (low + high) // 2
        if decides(mid):
            high = mid
        else:
            low = mid
    return high


def _episodes_needed_t(d: np.ndarray, criterion: Criterion) -> int | None:
    """Episodes at which the observed mean and spread would give a decisive interval."""
    mean = abs(float(np.mean(d)))
    sd = float(np.std(d, ddof=1)) if d.size >= 2 else math.nan
    if not math.isfinite(sd):
        return None
    if mean < criterion.margin:
        target = criterion.margin - mean  # the interval inside the margin
    elif mean > criterion.materiality:
        target = mean  # the interval excluding zero
    else:
        return None  # between margin and materiality: no number of episodes decides
    if np.ptp(d) == 0.0:
        return 2

    def decides(n: int) -> bool:
        return float(_stats.t.ppf(1 - ALPHA, n - 1)) * sd / math.sqrt(n) < target

    return _smallest(decides, 2)


def _episodes_needed_rate(k_a: int, k_b: int, n: int, criterion: Criterion) -> int | None:
    """Episodes at which the observed rates would give a decisive exact interval."""
    p_a, p_b = k_a / n, k_b / n
    diff = abs(p_a - p_b)
    if criterion.margin <= diff <= criterion.materiality:
        return None
    material = diff > criterion.materiality

    def decides(m: int) -> bool:
        lo, hi = rate_difference_interval(round(p_a * m), round(p_b * m), m)
        inside = -criterion.margin < lo and hi < criterion.margin
        return inside or (material and (lo > 0 or hi < 0))

    return _smallest(decides, n)


def compare(
    metric: str,
    first: ArrayLike,
    second: ArrayLike,
    *,
    labels: tuple[str, str] = ("degraded", "improved"),
    criterion: Criterion | None = None,
) -> dict[str, Any]:
    """One ``delta`` / ``value`` entry: ``first - second`` per episode, judged.

    Args:
        metric: a name of :data:`CRITERIA` (or pass ``criterion``).
        first, second: one value per episode of each arm, the same seeds in the same order.
        labels: the words for "``first`` materially worse" and "materially better"
            (``delta``: radar - truth, ``("degraded", "improved")``; ``value`` judges the
            radar against blind).
        criterion: overrides :data:`CRITERIA`.

    Returns:
        ``{"mean", "ci95", "n", "margin", "materiality", "unit", "method", "verdict",
        "p_worse", "episodes_needed"}``; ``verdict`` ``"n/a"`` when no episode has the
        metric. ``p_worse`` is the one-sided p-value of "``first`` is not worse", the
        input of Holm's correction in :func:`overall_verdict`.
    """
    crit = criterion or CRITERIA[metric]
    a = np.asarray(first, dtype=float).ravel()
    b = np.asarray(second, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"{metric}: {a.size} and {b.size} episodes are not paired")
    keep = np.isfinite(a) & np.isfinite(b)
    a, b = a[keep], b[keep]
    d = a - b
    orient = -1.0 if crit.higher_is_better else 1.0
    entry: dict[str, Any] = {
        "mean": float(np.mean(d)) if d.size else math.nan,
        "n": int(d.size),
        "margin": crit.margin,
        "materiality": crit.materiality,
        "unit": crit.unit,
    }
    if d.size == 0:
        entry.update(ci95=[math.nan, math.nan], method="none", verdict="n/a", p_worse=math.nan)
        entry["episodes_needed"] = None
        return entry
    if metric in RARE_EVENTS:
        k_a, k_b, n = int(np.sum(a > 0.5)), int(np.sum(b > 0.5)), int(d.size)
        lo, hi = rate_difference_interval(k_a, k_b, n)
        method = "exact binomial (Clopper-Pearson 97.5 % per arm)"
        worse, ref = (k_a, k_b) if orient > 0 else (k_b, k_a)
        p_worse = _rate_worse_p(worse, ref, n)
        needed = _episodes_needed_rate(k_a, k_b, n, crit)
        entry.update(events=[k_a, k_b])
    else:
        lo, hi = paired_t_interval(d)
        method = "paired t"
        p_worse = _one_sided_worse_p(orient * d)
        needed = _episodes_needed_t(d, crit) if d.size >= 2 else None
    decision = _decide(lo, hi, orient * entry["mean"], crit, orient)
    verdict = {"worse": labels[0], "better": labels[1]}.get(decision, decision)
    entry.update(ci95=[lo, hi], method=method, verdict=verdict, p_worse=p_worse)
    entry["episodes_needed"] = needed if verdict == "inconclusive" else None
    return entry


# --------------------------------------------------------------------------- overall


def _holm_hits(block: Mapping[str, Mapping[str, Any]], worse_label: str) -> list[str]:
    """Metrics whose materially-worse finding survives Holm's correction over ``block``."""
    names = [m for m, e in block.items() if e.get("verdict") not in UNJUDGED]
    adjusted = holm([float(block[m].get("p_worse", math.nan)) for m in names])
    return [
        name
        for name, p in zip(names, adjusted, strict=True)
        if block[name].get("verdict") == worse_label and math.isfinite(p) and p < ALPHA
    ]


def overall_verdict(
    delta: Mapping[str, Mapping[str, Any]], value: Mapping[str, Mapping[str, Any]] | None = None
) -> dict[str, Any]:
    """The run's one verdict from its ``delta`` (and ``value``) blocks (module docstring).

    Returns:
        ``{"verdict", "rule", "because": [metric, ...], "holm_p_worse": {"delta": {...},
        "value": {...}}, "episodes_needed"}``; ``episodes_needed`` (inconclusive only) is
        the largest over the undecided metrics (``None`` if some cannot be decided).
    """
    out: dict[str, Any] = {"holm_p_worse": {}}
    blocks = {"delta": delta, **({"value": value} if value else {})}
    for name, block in blocks.items():
        names = [m for m, e in block.items() if e.get("verdict") not in UNJUDGED]
        adjusted = holm([float(block[m].get("p_worse", math.nan)) for m in names])
        out["holm_p_worse"][name] = dict(zip(names, adjusted, strict=True))
    if value:
        hits = _holm_hits(value, "radar_worse")
        if hits:
            out.update(verdict="worse_than_blind", because=hits, episodes_needed=None)
            return _with_rule(out)
    hits = _holm_hits(delta, "degraded")
    if hits:
        out.update(verdict="degraded", because=hits, episodes_needed=None)
        return _with_rule(out)
    judged = {m: e for m, e in delta.items() if e.get("verdict") not in UNJUDGED}
    if judged and all(e["verdict"] == "equivalent" for e in judged.values()):
        out.update(verdict="equivalent", because=sorted(judged), episodes_needed=None)
        return _with_rule(out)
    undecided = [m for m, e in judged.items() if e["verdict"] != "equivalent"]
    needs = [judged[m].get("episodes_needed") for m in undecided]
    needed = None if (not needs or any(n is None for n in needs)) else max(needs)
    out.update(verdict="inconclusive", because=undecided, episodes_needed=needed)
    return _with_rule(out)


def _with_rule(out: dict[str, Any]) -> dict[str, Any]:
    out["rule"] = (
        "worse_than_blind: some value entry radar_worse with Holm-adjusted p < 0.025; "
        "degraded: some delta entry degraded with Holm-adjusted p < 0.025; "
        "equivalent: every delta entry equivalent; else inconclusive"
    )
    return out
