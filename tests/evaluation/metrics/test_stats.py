"""Paired statistics checked against closed forms and known distributions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from radar_ego_env.evaluation.metrics.stats import (
    DEFAULT_CRITERIA,
    HIGHER_IS_BETTER,
    judge,
    paired_delta,
    resolve_margin,
    tost,
)


def _normal_interval_coverage(n: int, z: float = 1.959964) -> float:
    """Coverage of mean +- z * s0 / sqrt(n) (s0 with ddof=0) for normal data: closed form.

    The percentile bootstrap of the mean is this interval up to resampling noise: it
    covers the mean iff |T_{n-1}| <= z * sqrt((n - 1) / n).
    """
    return float(2 * stats.t.cdf(z * math.sqrt((n - 1) / n), n - 1) - 1)


@pytest.mark.parametrize("method", ["percentile", "BCa"])
def test_bootstrap_ci_coverage_matches_closed_form(method: str) -> None:
    rng = np.random.default_rng(20261215)
    n, replications = 30, 600
    covered = 0
    for r in range(replications):
        truth = rng.normal(10.0, 1.0, n)
        radar = truth + rng.normal(0.3, 0.5, n)  # true mean difference 0.3
        lo, hi = paired_delta(radar, truth, n_boot=999, rng=r, method=method).ci95
        covered += lo <= 0.3 <= hi
    coverage = covered / replications
    expected = _normal_interval_coverage(n)
    se = math.sqrt(expected * (1 - expected) / replications)
    # 4 standard errors: the resampling noise of 999 resamples and BCa's small-sample
    # correction move the coverage by well under one.
    assert abs(coverage - expected) < 4 * se, (coverage, expected, se)


def test_paired_delta_fields_by_hand() -> None:
    d = paired_delta([1.5, 2.5, 2.0], [1.0, 2.0, 2.0], rng=0)
    assert d.mean == pytest.approx(1.0 / 3.0)
    assert d.truth_mean == pytest.approx(5.0 / 3.0)
    assert d.relative == pytest.approx((1.0 / 3.0) / (5.0 / 3.0))
    assert d.n == 3
    # every bootstrap mean of {0.5, 0.5, 0} lies in [0, 0.5]
    assert 0.0 <= d.ci95[0] <= d.mean <= d.ci95[1] <= 0.5
    out = d.to_dict()
    assert set(out) == {"mean", "ci95", "significant", "relative", "n"}
    assert isinstance(out["ci95"], list)


def test_paired_delta_is_reproducible_and_seeded() -> None:
    rng = np.random.default_rng(3)
    radar, truth = rng.normal(size=12), rng.normal(size=12)
    a = paired_delta(radar, truth, rng=5)
    b = paired_delta(radar, truth, rng=np.random.default_rng(5))
    assert a.ci95 == b.ci95


def test_paired_delta_degenerate_and_nan_cases() -> None:
    same = paired_delta([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert same.ci95 == (0.0, 0.0) and not same.significant and same.method == "degenerate"
    shifted = paired_delta([1.1, 2.1, 3.1], [1.0, 2.0, 3.0])
    assert shifted.significant and shifted.ci95[0] == pytest.approx(0.1)
    zero_truth = paired_delta([1.0, 2.0], [0.0, 0.0])
    assert math.isnan(zero_truth.relative)
    dropped = paired_delta([1.0, np.nan, 3.0], [0.0, 1.0, 1.0])
    assert dropped.n == 2 and dropped.mean == pytest.approx(1.5)
    empty = paired_delta([np.nan], [1.0])
    assert empty.n == 0 and math.isnan(empty.mean) and not empty.significant
    with pytest.raises(ValueError, match="one value per episode"):
        paired_delta([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="method"):
        paired_delta([1.0, 2.0], [1.0, 2.0], method="normal")


def test_tost_size_at_the_margin_is_alpha() -> None:
    # At the boundary (true mean = +margin) the TOST rejects with probability ~alpha.
    rng = np.random.default_rng(7)
    n, replications, margin, alpha = 20, 3000, 0.1, 0.05
    samples = rng.normal(margin, 0.2, size=(replications, n))
    rate = np.mean([tost(s, margin, alpha).equivalent for s in samples])
    # Exact size: P(T_{n-1} < -t_{1-alpha}) for the upper test, minus the negligible
    # chance that the lower test fails at the same time.
    se = math.sqrt(alpha * (1 - alpha) / replications)
    assert abs(rate - alpha) < 3.5 * se, (rate, se)


def test_tost_power_inside_the_margin() -> None:
    rng = np.random.default_rng(8)
    samples = rng.normal(0.0, 0.2, size=(500, 20))
    # sd 0.2, n 20: se 0.045; margin 0.2 is 4.5 se: power = 2 F_t(4.5 - t_.95) - 1 > 0.99
    power = np.mean([tost(s, 0.2).equivalent for s in samples])
    t95 = stats.t.ppf(0.95, 19)
    expected = 2 * stats.t.cdf(0.2 / (0.2 / math.sqrt(20)) - t95, 19) - 1
    assert power > expected - 3 * math.sqrt(expected * (1 - expected) / 500) - 0.01


def test_tost_matches_the_90_percent_interval_rule() -> None:
    rng = np.random.default_rng(9)
    for _ in range(50):
        d = rng.normal(rng.uniform(-0.2, 0.2), 0.1, 10)
        result = tost(d, 0.1)
        inside = -0.1 < result.ci90[0] and result.ci90[1] < 0.1
        assert result.equivalent == inside
        # closed-form standard error
        assert result.se == pytest.approx(np.std(d, ddof=1) / math.sqrt(10))


def test_tost_edge_cases() -> None:
    assert tost([0.01, 0.01, 0.01], 0.05).equivalent
    assert not tost([0.1, 0.1], 0.05).equivalent
    assert not tost([0.0], 0.05).equivalent
    with pytest.raises(ValueError, match="alpha"):
        tost([0.0, 1.0], 0.1, alpha=0.6)
    with pytest.raises(ValueError, match="margin"):
        tost([0.0, 1.0], -0.1)


def test_resolve_margin_forms() -> None:
    assert resolve_margin(0.05, 123.0) == 0.05
    assert resolve_margin("2%", -20.0) == pytest.approx(0.4)
    assert resolve_margin("+25%", 0.2) == pytest.approx(0.05)
    for bad in ("2", "x%", -1.0, float("inf")):
        with pytest.raises(ValueError):
            resolve_margin(bad, 1.0)


def test_judge_verdicts() -> None:
    truth = np.array([20.0, 21.0, 19.5, 20.5, 20.2, 19.8, 20.1, 20.4])
    rng = np.random.default_rng(11)
    tiny = truth + rng.normal(1e-4, 1e-5, truth.size)  # significant, immaterial
    delta = paired_delta(tiny, truth)
    assert delta.significant
    assert judge("episode_return", delta) == "equivalent"
    worse = truth * 0.9 + rng.normal(0, 0.05, truth.size)  # -10 % return
    assert judge("episode_return", paired_delta(worse, truth)) == "degraded"
    better = truth * 1.1 + rng.normal(0, 0.05, truth.size)
    assert judge("episode_return", paired_delta(better, truth)) == "improved"
    # mean change 0.1 (0.5 %), spread +-3: neither significant nor equivalent within 2 %
    noisy = truth + 0.1 + 3.0 * np.array([1, -1, 1, -1, -1, 1, -1, 1])
    assert judge("episode_return", paired_delta(noisy, truth)) == "inconclusive"
    # lateral error: lower is better, so +25 % is degraded
    lat = np.array([0.20, 0.22, 0.19, 0.21, 0.20, 0.23])
    assert judge("lateral_error_rms", paired_delta(lat * 1.4, lat)) == "degraded"
    assert judge("lateral_error_rms", paired_delta(lat * 0.6, lat)) == "improved"
    # more collisions with a zero material change: any significant increase degrades
    crashes_truth = np.zeros(10)
    crashes_radar = np.ones(10)
    assert judge("collision_rate", paired_delta(crashes_radar, crashes_truth)) == "degraded"
    assert judge("collision_rate", paired_delta(crashes_truth, crashes_truth)) == "equivalent"


def test_judge_explicit_margins_and_unknown_metric() -> None:
    truth = np.arange(10.0)
    delta = paired_delta(truth + 0.5, truth)
    assert judge("my_cost", delta, 1.0, 0.2, higher_is_better=False) == "degraded"
    assert judge("my_cost", delta, 1.0, 0.6, higher_is_better=False) == "equivalent"
    with pytest.raises(ValueError, match="unknown metric"):
        judge("my_cost", delta, 1.0, 0.2)


def test_default_criteria_cover_every_metric() -> None:
    assert set(DEFAULT_CRITERIA) == set(HIGHER_IS_BETTER)
