"""Paired statistics of radar-minus-truth differences over episodes that share seeds.

The truth and radar runs of an evaluation drive the same episodes (same seeds, same
traffic), so each episode gives one paired difference ``d_i = radar_i - truth_i`` of a
metric. Three questions are asked of these differences:

* :func:`paired_delta` -- how large is the mean difference, with a 95 % bootstrap
  confidence interval over episodes (``scipy.stats.bootstrap``, seeded Generator), and
  does the interval exclude zero (``significant``)?
* :func:`tost` -- is the difference *practically* zero: two one-sided t-tests on the
  paired differences against an equivalence margin ``+-margin`` (Schuirmann 1987). Both
  nulls ``mean <= -margin`` and ``mean >= +margin`` are rejected at level ``alpha``
  (default 0.05), which is the same as the ``1 - 2 alpha`` (90 %) t-interval of the mean
  lying inside the margin. Its size is at most ``alpha``.
* :func:`judge` -- a verdict for one metric: ``"degraded"`` (significant *and* material
  change in the worse direction), ``"improved"`` (significant and material in the better
  direction), ``"equivalent"`` (TOST within the margin), else ``"inconclusive"``.

Paired runs are nearly identical trajectories, so a bootstrap flags sub-millimetre
differences as significant: significance alone never decides, materiality and
equivalence are judged with margins in the metric's units (``0.05``) or relative to the
truth mean (``"2%"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import stats as _stats

__all__ = [
    "DEFAULT_CRITERIA",
    "HIGHER_IS_BETTER",
    "VERDICTS",
    "PairedDelta",
    "TostResult",
    "judge",
    "paired_delta",
    "resolve_margin",
    "tost",
]

FloatArray = NDArray[np.float64]

VERDICTS: tuple[str, ...] = ("equivalent", "degraded", "improved", "inconclusive")
"""What :func:`judge` returns."""

HIGHER_IS_BETTER: dict[str, bool] = {
    "episode_return": True,
    "collision_rate": False,
    "lateral_error_rms": False,
    "lane_departures": False,
    "offroad_fraction": False,
    "speed_error_rms": False,
    "steering_rms": False,
    "acceleration_rms": False,
    "time_gap_violations": False,
}
"""Which direction is better for the metrics the evaluation reports."""

DEFAULT_CRITERIA: dict[str, tuple[float | str, float | str]] = {
    "episode_return": ("2%", "5%"),
    "collision_rate": (0.05, 0.0),
    "lateral_error_rms": (0.05, "25%"),
    "lane_departures": (0.25, 0.5),
    "offroad_fraction": (0.01, 0.02),
    "speed_error_rms": (0.1, "25%"),
    "steering_rms": (0.005, 0.01),
    "acceleration_rms": (0.05, "25%"),
    "time_gap_violations": (1.0, 2.0),
}
"""``metric -> (margin_equiv, material_change)`` suggested by issue 13: return within
+-2 % is equivalent and -5 % is material; lateral error within +-0.05 m is equivalent and
+25 % is material; any significant increase of collisions is material. Absolute numbers
are in the metric's units (m, m/s, rad, collisions or counts per episode); strings ending
in ``%`` are relative to the magnitude of the truth mean."""


def resolve_margin(margin: float | str, reference: float) -> float:
    """An absolute, non-negative margin from ``0.05`` (absolute) or ``"2%"`` (relative).

    Args:
        margin: a number in the metric's units, or a string ``"<p>%"`` meaning ``p / 100``
            times ``abs(reference)``.
        reference: the truth mean the relative margin refers to.

    Returns:
        The margin in the metric's units (NaN for a relative margin of a NaN reference).

    Raises:
        ValueError: a negative, non-finite or malformed margin.
    """
    if isinstance(margin, str):
        text = margin.strip()
        if not text.endswith("%"):
            raise ValueError(f"a relative margin is written like '2%', got {margin!r}")
        try:
            percent = float(text[:-1].lstrip("+-"))
        except ValueError:
            raise ValueError(f"a relative margin is written like '2%', got {margin!r}") from None
        if not math.isfinite(percent):
            raise ValueError(f"margin must be finite, got {margin!r}")
        return percent / 100.0 * abs(float(reference))
    value = float(margin)
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"margin must be a finite non-negative number, got {margin!r}")
    return value


def _paired_differences(radar: ArrayLike, truth: ArrayLike) -> tuple[FloatArray, FloatArray]:
    r = np.asarray(radar, dtype=float).ravel()
    t = np.asarray(truth, dtype=float).ravel()
    if r.shape != t.shape:
        raise ValueError(
            f"radar and truth need one value per episode each; got {r.size} and {t.size}"
        )
    if r.size == 0:
        raise ValueError("need at least one episode")
    keep = np.isfinite(r) & np.isfinite(t)
    return r[keep] - t[keep], t[keep]


@dataclass(frozen=True)
class PairedDelta:
    """The paired difference radar - truth of one metric over episodes.

    Attributes:
        mean: mean of the per-episode differences (metric units).
        ci95: 95 % bootstrap confidence interval ``(lo, hi)`` of ``mean``.
        significant: the interval excludes zero.
        relative: ``mean / truth_mean`` (NaN if the truth mean is zero or NaN).
        truth_mean: mean of the truth values of the kept episodes.
        n: number of episodes kept (pairs with a non-finite value are dropped).
        method: bootstrap method (``"BCa"``, ``"percentile"``; ``"degenerate"`` when all
            differences are equal and the interval collapses to that value).
        differences: the per-episode differences, for :func:`tost` and :func:`judge`.
    """

    mean: float
    ci95: tuple[float, float]
    significant: bool
    relative: float
    truth_mean: float
    n: int
    method: str
    differences: FloatArray = field(repr=False, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """The ``"delta"`` entry of ``metrics.json``: JSON types only."""
        return {
            "mean": self.mean,
            "ci95": [self.ci95[0], self.ci95[1]],
            "significant": self.significant,
            "relative": self.relative,
            "n": self.n,
        }


def paired_delta(
    radar: ArrayLike,
    truth: ArrayLike,
    n_boot: int = 2000,
    rng: int | np.random.Generator | None = 0,
    method: str = "BCa",
) -> PairedDelta:
    """Mean paired difference radar - truth with a bootstrap 95 % CI over episodes.

    Episode ``i`` of ``radar`` and ``truth`` must come from the same seed. The episodes are
    resampled with replacement (the pairs stay together: one resampled difference per
    episode) by ``scipy.stats.bootstrap``.

    Args:
        radar: one metric value per episode of the radar run.
        truth: the same metric of the truth run, same episode order.
        n_boot: bootstrap resamples.
        rng: seed or Generator of the resampling (default 0: reproducible).
        method: ``"BCa"`` (default, bias-corrected and accelerated) or ``"percentile"``.

    Returns:
        A :class:`PairedDelta`. With one episode, or when every difference is equal, the
        interval is the single value (``method="degenerate"``); with no finite pair every
        number is NaN.

    Raises:
        ValueError: arrays of different lengths, no episodes, a bad ``n_boot`` or method.

    Examples:
        >>> d = paired_delta([1.1, 2.1, 3.2, 4.1], [1.0, 2.0, 3.0, 4.0], rng=0)
        >>> round(d.mean, 3), d.significant
        (0.125, True)
    """
    if int(n_boot) < 1:
        raise ValueError(f"n_boot must be positive, got {n_boot}")
    if method not in ("BCa", "percentile", "basic"):
        raise ValueError(f"method must be 'BCa', 'percentile' or 'basic', got {method!r}")
    d, t = _paired_differences(radar, truth)
    nan = float("nan")
    if d.size == 0:
        return PairedDelta(nan, (nan, nan), False, nan, nan, 0, "none", d)
    mean = float(np.mean(d))
    truth_mean = float(np.mean(t))
    relative = mean / truth_mean if truth_mean != 0 else nan
    if d.size == 1 or np.ptp(d) == 0.0:
        ci = (mean, mean)
        used = "degenerate"
    else:
        generator = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        with np.errstate(invalid="ignore", divide="ignore"):
            result = _bootstrap_mean(d, int(n_boot), generator, method)
        ci = (float(result.confidence_interval.low), float(result.confidence_interval.high))
        used = method
        if not all(math.isfinite(v) for v in ci) and method == "BCa":
            # BCa needs a finite acceleration; fall back when the jackknife degenerates.
            result = _bootstrap_mean(d, int(n_boot), generator, "percentile")
            ci = (float(result.confidence_interval.low), float(result.confidence_interval.high))
            used = "percentile"
    significant = bool(ci[0] > 0.0 or ci[1] < 0.0)
    return PairedDelta(mean, ci, significant, relative, truth_mean, int(d.size), used, d)


def _bootstrap_mean(d: FloatArray, n_boot: int, rng: np.random.Generator, method: str) -> Any:
    import warnings

    kwargs = {
        "n_resamples": n_boot,
        "confidence_level": 0.95,
        "method": method,
        "vectorized": True,
        "axis": -1,
    }
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # DegenerateDataWarning: handled by the caller
        try:
            return _stats.bootstrap((d,), np.mean, rng=rng, **kwargs)
        except TypeError:  # SciPy < 1.15 calls it random_state
            return _stats.bootstrap((d,), np.mean, random_state=rng, **kwargs)


@dataclass(frozen=True)
class TostResult:
    """Two one-sided t-tests of paired differences against ``+-margin``.

    Attributes:
        equivalent: both one-sided nulls rejected at ``alpha`` (``pvalue < alpha``).
        pvalue: the larger of the two one-sided p-values.
        margin: the absolute margin used (metric units).
        mean: mean difference.
        se: its standard error ``s / sqrt(n)`` (``ddof=1``).
        ci90: the ``1 - 2 alpha`` t-interval of the mean; equivalence iff it lies inside
            ``(-margin, margin)``.
        alpha: the level of each one-sided test.
        n: number of differences.
    """

    equivalent: bool
    pvalue: float
    margin: float
    mean: float
    se: float
    ci90: tuple[float, float]
    alpha: float
    n: int


def tost(differences: ArrayLike, margin: float, alpha: float = 0.05) -> TostResult:
    """Equivalence of the mean of paired ``differences`` to zero within ``+-margin``.

    Schuirmann's two one-sided tests with the t-distribution (``n - 1`` degrees of
    freedom) and the standard error ``s / sqrt(n)``: ``t_lo = (mean + margin) / se`` tests
    ``mean <= -margin``, ``t_hi = (mean - margin) / se`` tests ``mean >= margin``;
    ``pvalue = max(sf(t_lo), cdf(t_hi))``. If every difference is equal (``se = 0``) the
    test is decided by the value itself (``|mean| < margin``). With fewer than two
    differences nothing can be concluded (``pvalue = 1``).

    Args:
        differences: per-episode paired differences (NaNs are dropped).
        margin: the equivalence margin (absolute, metric units; see :func:`resolve_margin`).
        alpha: level of each one-sided test (the TOST's size is at most ``alpha``).

    Raises:
        ValueError: a negative margin or ``alpha`` outside (0, 0.5).

    Examples:
        >>> tost([0.01, -0.02, 0.0, 0.015, -0.005], margin=0.05).equivalent
        True
    """
    if not 0.0 < float(alpha) < 0.5:
        raise ValueError(f"alpha must be in (0, 0.5), got {alpha}")
    margin = float(margin)
    if math.isnan(margin) or margin < 0:
        raise ValueError(f"margin must be non-negative, got {margin}")
    d = np.asarray(differences, dtype=float).ravel()
    d = d[np.isfinite(d)]
    n = int(d.size)
    nan = float("nan")
    if n < 2:
        mean = float(d[0]) if n else nan
        return TostResult(False, 1.0, margin, mean, nan, (nan, nan), float(alpha), n)
    mean = float(np.mean(d))
    se = float(np.std(d, ddof=1) / math.sqrt(n))
    df = n - 1
    if se == 0.0:
        inside = abs(mean) < margin
        return TostResult(inside, 0.0 if inside else 1.0, margin, mean, 0.0, (mean, mean), alpha, n)
    p_lower = float(_stats.t.sf((mean + margin) / se, df))  # H0: mean <= -margin
    p_upper = float(_stats.t.cdf((mean - margin) / se, df))  # H0: mean >= +margin
    pvalue = max(p_lower, p_upper)
    q = float(_stats.t.ppf(1.0 - alpha, df))
    ci = (mean - q * se, mean + q * se)
    return TostResult(bool(pvalue < alpha), pvalue, margin, mean, se, ci, float(alpha), n)


def judge(
    metric: str,
    delta: PairedDelta,
    margin_equiv: float | str | None = None,
    material_change: float | str | None = None,
    *,
    higher_is_better: bool | None = None,
    alpha: float = 0.05,
) -> str:
    """Verdict on one metric's paired difference: degraded, improved, equivalent, inconclusive.

    * ``"degraded"``: ``delta`` is significant (its CI excludes zero) *and* the mean change
      is in the worse direction by more than ``material_change`` (at least it, for a zero
      material change: "more collisions").
    * ``"improved"``: the same in the better direction.
    * ``"equivalent"``: :func:`tost` at ``alpha`` within ``+-margin_equiv``.
    * ``"inconclusive"``: none of these (too few episodes or too much spread).

    Args:
        metric: metric name; its direction comes from :data:`HIGHER_IS_BETTER` unless
            ``higher_is_better`` is given.
        delta: from :func:`paired_delta`.
        margin_equiv: equivalence margin, absolute (``0.05``) or relative to the truth
            mean (``"2%"``); default from :data:`DEFAULT_CRITERIA`.
        material_change: smallest change that matters, same forms; default from
            :data:`DEFAULT_CRITERIA`.
        higher_is_better: direction of a metric not in :data:`HIGHER_IS_BETTER`.
        alpha: level of each one-sided test of the TOST.

    Raises:
        ValueError: an unknown metric without ``higher_is_better``, or no default criteria
            for it and no margins given.

    Examples:
        >>> radar = [0.31, 0.42, 0.28, 0.35, 0.40, 0.33]
        >>> truth = [0.20, 0.30, 0.21, 0.25, 0.31, 0.24]
        >>> judge("lateral_error_rms", paired_delta(radar, truth))
        'degraded'
    """
    if higher_is_better is None:
        if metric not in HIGHER_IS_BETTER:
            raise ValueError(
                f"unknown metric {metric!r}: pass higher_is_better "
                f"(known: {', '.join(HIGHER_IS_BETTER)})"
            )
        higher_is_better = HIGHER_IS_BETTER[metric]
    if margin_equiv is None or material_change is None:
        if metric not in DEFAULT_CRITERIA:
            raise ValueError(f"no default criteria for {metric!r}: give both margins")
        default_equiv, default_material = DEFAULT_CRITERIA[metric]
        margin_equiv = default_equiv if margin_equiv is None else margin_equiv
        material_change = default_material if material_change is None else material_change
    equiv = resolve_margin(margin_equiv, delta.truth_mean)
    material = resolve_margin(material_change, delta.truth_mean)
    if not math.isfinite(delta.mean):
        return "inconclusive"
    worse = -delta.mean if higher_is_better else delta.mean  # > 0: the radar is worse
    is_material = abs(worse) > material if material > 0 else abs(worse) > 0
    if delta.significant and is_material and not math.isnan(material):
        return "degraded" if worse > 0 else "improved"
    if not math.isnan(equiv) and tost(delta.differences, equiv, alpha).equivalent:
        return "equivalent"
    return "inconclusive"
