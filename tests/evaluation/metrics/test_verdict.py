"""The verdict statistics against closed forms and SciPy: one interval per decision."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from radar_ego_env.evaluation.metrics.verdict import (
    CRITERIA,
    RARE_EVENTS,
    Criterion,
    compare,
    exact_rate_interval,
    holm,
    overall_verdict,
    paired_t_interval,
    rate_difference_interval,
)


def test_clopper_pearson_closed_forms() -> None:
    # zero events: upper bound 1 - (alpha / 2)^(1/n); all events: lower bound (alpha / 2)^(1/n)
    for n in (5, 10, 86):
        lo, hi = exact_rate_interval(0, n, 0.95)
        assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-9)
        lo, hi = exact_rate_interval(n, n, 0.95)
        assert hi == 1.0 and lo == pytest.approx(0.025 ** (1 / n), rel=1e-9)
    # general k: the beta quantiles
    k, n = 3, 17
    lo, hi = exact_rate_interval(k, n, 0.975)
    assert lo == pytest.approx(stats.beta.ppf(0.0125, k, n - k + 1), rel=1e-9)
    assert hi == pytest.approx(stats.beta.ppf(1 - 0.0125, k + 1, n - k), rel=1e-9)
    # zero events in ten episodes still allow a 31 % rate (at 97.5 %)
    assert exact_rate_interval(0, 10)[1] == pytest.approx(1 - 0.0125**0.1)
    assert exact_rate_interval(0, 10)[1] > 0.3


def test_rate_difference_interval_is_the_two_exact_intervals() -> None:
    lo, hi = rate_difference_interval(4, 1, 20)
    a, b = exact_rate_interval(4, 20), exact_rate_interval(1, 20)
    assert (lo, hi) == pytest.approx((a[0] - b[1], a[1] - b[0]))


def test_paired_t_interval_matches_scipy() -> None:
    d = np.array([0.11, 0.12, 0.07, 0.10, 0.09, 0.09, -0.02])
    ci = stats.ttest_1samp(d, 0.0).confidence_interval(0.95)
    assert paired_t_interval(d) == pytest.approx((ci.low, ci.high), rel=1e-12)
    # by hand: mean +- t(0.975, n-1) s / sqrt(n)
    half = stats.t.ppf(0.975, d.size - 1) * d.std(ddof=1) / math.sqrt(d.size)
    assert paired_t_interval(d)[1] == pytest.approx(d.mean() + half)
    assert paired_t_interval([0.3]) == (-math.inf, math.inf)
    assert paired_t_interval([0.2, 0.2, 0.2]) == (0.2, 0.2)


def test_holm_by_hand() -> None:
    # sorted 0.005 x4 = 0.02, 0.01 x3 = 0.03, 0.03 x2 = 0.06, 0.04 x1 -> max(0.06, 0.04)
    assert holm([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0]) or holm([0.5, 0.9])[0] == 1.0
    out = holm([0.2, float("nan")])
    assert out[0] == pytest.approx(0.2) and math.isnan(out[1])


def test_margins_are_physical_and_materiality_never_below_the_margin() -> None:
    for name, criterion in CRITERIA.items():
        assert 0 < criterion.margin <= criterion.materiality, name
        assert criterion.unit and criterion.anchor, name
    with pytest.raises(ValueError, match="materiality"):
        Criterion(0.2, 0.1, False, "m", "bad")
    assert set(RARE_EVENTS) <= set(CRITERIA)


def test_compare_reads_its_verdict_off_the_interval_it_shows() -> None:
    rng = np.random.default_rng(0)
    truth = rng.uniform(0.2, 0.4, 12)
    small = compare("lateral_error_rms", truth + rng.normal(0.0, 0.01, 12), truth)
    lo, hi = small["ci95"]
    assert small["verdict"] == "equivalent" and -0.10 < lo and hi < 0.10
    assert small["margin"] == 0.10 and small["materiality"] == 0.20 and small["unit"] == "m"
    large = compare("lateral_error_rms", truth + 0.5 + rng.normal(0.0, 0.05, 12), truth)
    assert large["verdict"] == "degraded" and large["ci95"][0] > 0
    assert compare("lateral_error_rms", truth - 0.5, truth)["verdict"] == "improved"
    # between margin and materiality: no number of episodes decides it
    middle = compare("lateral_error_rms", truth + 0.15 + rng.normal(0.0, 0.01, 12), truth)
    assert middle["verdict"] == "inconclusive" and middle["episodes_needed"] is None
    # higher is better flips the direction
    better = Criterion(1.0, 2.0, True, "points", "test")
    assert compare("x", truth - 5, truth, criterion=better)["verdict"] == "degraded"


def test_episodes_needed_is_the_smallest_decisive_run() -> None:
    d = np.array([0.15, -0.14, 0.19, -0.08, 0.12, 0.1, -0.2, 0.0])
    entry = compare("lateral_error_rms", d, np.zeros(d.size))
    assert entry["verdict"] == "inconclusive"
    n, sd, target = entry["episodes_needed"], d.std(ddof=1), 0.10 - abs(d.mean())
    assert stats.t.ppf(0.975, n - 1) * sd / math.sqrt(n) < target
    assert stats.t.ppf(0.975, n - 2) * sd / math.sqrt(n - 1) >= target


def test_zero_events_in_few_episodes_is_inconclusive_with_the_episodes_needed() -> None:
    zeros = np.zeros(10)
    entry = compare("collision_rate", zeros, zeros)
    assert entry["verdict"] == "inconclusive"
    # both upper bounds (97.5 %) below the 0.05 margin: 1 - 0.0125^(1/n) < 0.05
    expected = math.ceil(math.log(0.0125) / math.log(0.95) + 1e-12)
    assert entry["episodes_needed"] == expected  # 86
    assert compare("collision_rate", np.zeros(90), np.zeros(90))["verdict"] == "equivalent"
    crashes = np.r_[np.ones(12), np.zeros(8)]
    assert compare("collision_rate", crashes, np.zeros(20))["verdict"] == "degraded"


def _block(**verdicts: tuple[str, float]) -> dict:
    return {m: {"verdict": v, "p_worse": p} for m, (v, p) in verdicts.items()}


def test_overall_verdict_rule_with_holm() -> None:
    # two metrics: the smallest p is doubled (0.01 -> 0.02 < 0.025)
    one = _block(lateral_error_rms=("degraded", 0.01), steering_rms=("equivalent", 0.9))
    assert overall_verdict(one)["verdict"] == "degraded"
    assert overall_verdict(one)["holm_p_worse"]["delta"]["lateral_error_rms"] == 0.02
    # two findings at 0.02 each: Holm gives 0.04 for both, above 0.025
    two = _block(lateral_error_rms=("degraded", 0.02), steering_rms=("degraded", 0.02))
    assert overall_verdict(two)["verdict"] == "inconclusive"
    equivalent = _block(lateral_error_rms=("equivalent", 0.5), steering_rms=("equivalent", 0.6))
    assert overall_verdict(equivalent)["verdict"] == "equivalent"
    value = _block(lateral_error_rms=("radar_worse", 0.001))
    assert overall_verdict(one, value)["verdict"] == "worse_than_blind"
    assert overall_verdict(equivalent, _block(x=("radar_better", 1.0)))["verdict"] == "equivalent"
    undecided = overall_verdict(
        {
            "a": {"verdict": "inconclusive", "p_worse": 0.3, "episodes_needed": 40},
            "b": {"verdict": "equivalent", "p_worse": 0.9},
        }
    )
    assert undecided["verdict"] == "inconclusive" and undecided["episodes_needed"] == 40
