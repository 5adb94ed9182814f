"""The paper's five findings, each judged against its Monte-Carlo uncertainty.

Every finding is a claim about expected values (what infinitely many trials would show),
made of a few comparisons. Each comparison gets a confidence interval from the jackknife
over trials (:mod:`.statistics`); the intervals of one finding hold simultaneously with
probability at least :data:`CONFIDENCE` (Bonferroni over the finding's intervals,
Student t with trials - 1 degrees of freedom). A comparison *holds* when its whole
interval is on the claimed side of the threshold, is *violated* when its whole interval
is on the other side, and is *undecided* otherwise. A finding is violated when one of its
comparisons is, holds when all hold, and is undecided at this sample size otherwise; only
a violation is a failure (``radar-ego paper`` exits 1).

So a finding that holds in expectation is (with probability >= 99.9 %) never reported
violated, whatever the number of trials; with few trials it is undecided, with many it
holds. The thresholds are the paper's statements made precise (see each function).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from radar_ego_env.evaluation.paper.setup import SLIP_VY_MPS, SLIPS
from radar_ego_env.evaluation.paper.statistics import (
    Estimate,
    Jackknife,
    Moments,
    critical_value,
)
from radar_ego_env.evaluation.paper.table1 import TrialSamples

__all__ = [
    "CONFIDENCE",
    "FINDINGS",
    "HOLDS",
    "UNDECIDED",
    "VIOLATED",
    "Claim",
    "Finding",
    "check_findings",
    "combine_verdicts",
]

HOLDS = "holds"
VIOLATED = "violated"
UNDECIDED = "undecided"

CONFIDENCE = 0.999
"""Simultaneous confidence of the intervals of one finding."""

D_STD_LIMIT_M = 2.5  # finding 1: 3-DOF end-position std below this
UNBIASED_RATIO = 0.25  # finding 1: "unbiased" = d_bias below this fraction of d_std
SLIP_BIAS_FACTOR = 10.0  # finding 2: 2-DOF slip biases at least this many times 3-DOF's
STD_CHANGE_LIMIT = 0.05  # finding 3: relative change of a 3-DOF std by the slip
BIAS_CHANGE_LIMIT = 0.1  # finding 3: yaw-bias change by the slip, in yaw-rate stds
ODR_STD_MARGIN = 0.005  # finding 5: ODR's std at most 1.005 x LSQ's and wLSQ's

THREE_DOF = ("LSQ3", "wLSQ3", "ODR3")
TWO_DOF = ("LSQ2", "wLSQ2", "ODR2")


@dataclass(frozen=True)
class Claim:
    """One comparison of a finding: a quantity, its interval and the verdict.

    Attributes:
        text: what is claimed, e.g. ``"vy=0.0 ODR3: d_std < 2.5 m"``.
        value: point estimate of the compared quantity.
        lower: lower end of its simultaneous confidence interval.
        upper: upper end.
        verdict: ``"holds"``, ``"violated"`` or ``"undecided"``.
    """

    text: str
    value: float
    lower: float
    upper: float
    verdict: str

    def to_dict(self) -> dict[str, Any]:
        return {
            "text": self.text,
            "value": self.value,
            "lower": self.lower,
            "upper": self.upper,
            "verdict": self.verdict,
        }


@dataclass(frozen=True)
class Finding:
    """The verdict on one of the paper's findings.

    Attributes:
        number: 1 to 5.
        name: short statement.
        verdict: ``"holds"``, ``"violated"`` or ``"undecided"`` (at this sample size).
        reason: the numbers behind the verdict.
        confidence: simultaneous confidence of its intervals.
        intervals: number of intervals (the Bonferroni factor).
        critical: the t critical value used (``inf`` with fewer than two trials).
        claims: the comparisons.
    """

    number: int
    name: str
    verdict: str
    reason: str
    confidence: float
    intervals: int
    critical: float
    claims: tuple[Claim, ...] = field(default=())

    @property
    def holds(self) -> bool:
        """Decided in favour."""
        return self.verdict == HOLDS

    @property
    def violated(self) -> bool:
        """Decided against (the only failure)."""
        return self.verdict == VIOLATED

    def to_dict(self) -> dict[str, Any]:
        return {
            "number": self.number,
            "name": self.name,
            "verdict": self.verdict,
            "holds": self.holds,
            "reason": self.reason,
            "confidence": self.confidence,
            "intervals": self.intervals,
            "critical_value": self.critical,
            "claims": [c.to_dict() for c in self.claims],
        }


def combine_verdicts(verdicts: Sequence[str]) -> str:
    """Violated if one is, holds if all do, undecided otherwise."""
    if VIOLATED in verdicts:
        return VIOLATED
    return HOLDS if verdicts and all(v == HOLDS for v in verdicts) else UNDECIDED


# --------------------------------------------------------------------------------------
# Comparisons


@dataclass
class _Context:
    samples: TrialSamples
    jackknife: Jackknife
    confidence: float

    def row(self, vy: float, name: str) -> int:
        return self.samples.index(vy, name)

    def estimate(self, statistic: Callable[[Moments], Any]) -> Estimate:
        return self.jackknife.estimate(statistic)

    def critical(self, n_intervals: int) -> float:
        return critical_value(self.confidence, n_intervals, self.jackknife.n_trials - 1)


def _below(text: str, value: float, lower: float, upper: float, limit: float) -> Claim:
    """Claim ``quantity < limit``."""
    verdict = HOLDS if upper < limit else VIOLATED if lower > limit else UNDECIDED
    return Claim(text, float(value), float(lower), float(upper), verdict)


def _above(text: str, value: float, lower: float, upper: float, limit: float) -> Claim:
    """Claim ``quantity > limit``."""
    verdict = HOLDS if lower > limit else VIOLATED if upper < limit else UNDECIDED
    return Claim(text, float(value), float(lower), float(upper), verdict)


def _within(text: str, estimate: Estimate, critical: float, limit: float) -> Claim:
    """Claim ``-limit < quantity < limit``."""
    lower, upper = estimate.bounds(critical)
    if -limit < lower and upper < limit:
        verdict = HOLDS
    elif upper < -limit or lower > limit:
        verdict = VIOLATED
    else:
        verdict = UNDECIDED
    return Claim(text, float(estimate.value), lower, upper, verdict)


def _ratio_bounds(numerator: tuple[float, float], denominator: tuple[float, float]) -> tuple:
    """Bounds of ``a / b`` for non-negative ``a`` in ``numerator``, ``b`` in ``denominator``."""
    low = numerator[0] / denominator[1] if denominator[1] > 0 else 0.0
    high = numerator[1] / denominator[0] if denominator[0] > 0 else float("inf")
    return low, high


def _smaller_magnitude(
    ctx: _Context, text: str, mean: Callable[[Moments, int], Any], a: int, b: int, c: float
) -> Claim:
    """Claim ``|mu_a| < |mu_b|`` (scalars or 2-vectors), paired over trials.

    ``|mu_b|^2 - |mu_a|^2 = (mu_b - mu_a) . (mu_b + mu_a)``: the difference is sharp
    (common random numbers), the sum is not; the product's interval follows from the two
    intervals (disks) of radius ``r_d`` and ``r_s``:
    ``d.s +- (r_d |s| + r_s |d| + r_d r_s)``. Uses two intervals.
    """
    diff = ctx.estimate(lambda m: mean(m, b) - mean(m, a))
    total = ctx.estimate(lambda m: mean(m, b) + mean(m, a))
    d, s = np.atleast_1d(diff.value), np.atleast_1d(total.value)
    r_d, r_s = diff.radius(c), total.radius(c)
    dot = float(np.dot(d, s))
    with np.errstate(invalid="ignore"):
        slack = r_d * float(np.linalg.norm(s)) + r_s * float(np.linalg.norm(d)) + r_d * r_s
    if not np.isfinite(slack):
        slack = float("inf")
    return _above(text, dot, dot - slack, dot + slack, 0.0)


def _yaw_mean(m: Moments, row: int) -> Any:
    return m.yaw_mean(row)


def _end_mean(m: Moments, row: int) -> Any:
    return m.end_mean(row)


def _finish(
    ctx: _Context, number: int, name: str, claims: list[Claim], n: int, c: float, detail: str
) -> Finding:
    verdict = combine_verdicts([cl.verdict for cl in claims])
    return Finding(number, name, verdict, detail, ctx.confidence, n, c, tuple(claims))


# --------------------------------------------------------------------------------------
# The five findings


def finding_three_dof_accurate(ctx: _Context) -> Finding:
    """1. 3-DOF: ``d_std < 2.5 m`` and unbiased (``d_bias < 0.25 d_std``) at both slips."""
    n_intervals = 12  # 6 rows x (d_std, mean end error)
    c = ctx.critical(n_intervals)
    claims, worst, worst_ratio = [], 0.0, 0.0
    for vy in SLIPS:
        for name in THREE_DOF:
            r = ctx.row(vy, name)
            spread = ctx.estimate(lambda m, r=r: m.d_std(r))
            bias = ctx.estimate(lambda m, r=r: m.end_mean(r))
            s_bounds = spread.bounds(c)
            claims.append(
                _below(
                    f"vy={vy} {name}: d_std < {D_STD_LIMIT_M} m",
                    spread.value,
                    *s_bounds,
                    D_STD_LIMIT_M,
                )
            )
            d_bias = float(np.hypot(*bias.value))
            ratio = d_bias / float(spread.value) if spread.value > 0 else float("inf")
            low, high = _ratio_bounds(bias.magnitude_bounds(c), s_bounds)
            text = f"vy={vy} {name}: d_bias < {UNBIASED_RATIO} d_std"
            claims.append(_below(text, ratio, low, high, UNBIASED_RATIO))
            worst, worst_ratio = max(worst, float(spread.value)), max(worst_ratio, ratio)
    detail = f"largest 3-DOF d_std {worst:.2f} m, largest d_bias/d_std {worst_ratio:.3f}"
    name = "1: 3-DOF end-position std < 2.5 m and unbiased"
    return _finish(ctx, 1, name, claims, n_intervals, c, detail)


def finding_slip_biases_two_dof(ctx: _Context) -> Finding:
    """2. At vy = 0.1 each 2-DOF |d bias| and |yaw-rate bias| > 10x the largest 3-DOF one."""
    n_intervals = 12  # 6 rows x (mean end error, mean yaw error)
    c = ctx.critical(n_intervals)
    claims, notes = [], []
    for label, mean, unit in (("d_bias", _end_mean, "m"), ("|yaw bias|", _yaw_mean, "deg/s")):
        two, three = [], []
        for names, into in ((TWO_DOF, two), (THREE_DOF, three)):
            for name in names:
                r = ctx.row(SLIP_VY_MPS, name)
                est = ctx.estimate(lambda m, r=r, mean=mean: mean(m, r))
                size = float(np.sqrt(np.sum(np.square(est.value))))
                into.append((size, *est.magnitude_bounds(c)))
        small_two = min(t[0] for t in two)
        large_three = max(t[0] for t in three)
        value = small_two / large_three if large_three > 0 else float("inf")
        low, high = _ratio_bounds(
            (min(t[1] for t in two), min(t[2] for t in two)),
            (max(t[1] for t in three), max(t[2] for t in three)),
        )
        text = f"vy={SLIP_VY_MPS}: smallest 2-DOF {label} > {SLIP_BIAS_FACTOR:g}x largest 3-DOF"
        claims.append(_above(text, value, low, high, SLIP_BIAS_FACTOR))
        notes.append(f"{label} {small_two:.3g} vs {large_three:.3g} {unit}")
    detail = f"vy={SLIP_VY_MPS}: smallest 2-DOF vs largest 3-DOF " + "; ".join(notes)
    name = "2: slip biases the 2-DOF position (>10x 3-DOF) and yaw rate"
    return _finish(ctx, 2, name, claims, n_intervals, c, detail)


def finding_slip_keeps_three_dof(ctx: _Context) -> Finding:
    """3. Slip leaves 3-DOF accuracy alone: stds within 5 %, yaw bias within 0.1 std."""
    n_intervals = 12  # 3 estimators x (3 std ratios, 1 bias change)
    c = ctx.critical(n_intervals)
    claims, std_change, bias_change = [], 0.0, 0.0
    for name in THREE_DOF:
        a, b = ctx.row(0.0, name), ctx.row(SLIP_VY_MPS, name)
        for key in ("d_std", "yaw_std", "speed_std"):

            def change(m: Moments, key: str = key, a: int = a, b: int = b) -> Any:
                return getattr(m, key)(b) / getattr(m, key)(a) - 1.0

            est = ctx.estimate(change)
            claims.append(_within(f"{name}: {key} change by slip", est, c, STD_CHANGE_LIMIT))
            std_change = max(std_change, abs(float(est.value)))
        est = ctx.estimate(lambda m, a=a, b=b: (m.yaw_mean(b) - m.yaw_mean(a)) / m.yaw_std(a))
        claims.append(_within(f"{name}: yaw-bias change / std", est, c, BIAS_CHANGE_LIMIT))
        bias_change = max(bias_change, abs(float(est.value)))
    detail = (
        f"largest relative std change {std_change:.3%}, "
        f"largest yaw-bias change / std {bias_change:.3%}"
    )
    return _finish(ctx, 3, "3: slip does not change 3-DOF accuracy", claims, n_intervals, c, detail)


def finding_wlsq_beats_lsq(ctx: _Context) -> Finding:
    """4. wLSQ's speed std is below LSQ's, for each DOF and slip."""
    n_intervals = 4
    c = ctx.critical(n_intervals)
    claims, ratios = [], []
    for vy in SLIPS:
        for dof in (2, 3):
            w, lsq = ctx.row(vy, f"wLSQ{dof}"), ctx.row(vy, f"LSQ{dof}")
            est = ctx.estimate(lambda m, w=w, lsq=lsq: m.speed_std(w) / m.speed_std(lsq))
            text = f"vy={vy}: speed_std wLSQ{dof}/LSQ{dof} < 1"
            claims.append(_below(text, est.value, *est.bounds(c), 1.0))
            ratios.append(float(est.value))
    detail = "speed_std wLSQ/LSQ: " + ", ".join(f"{r:.3f}" for r in ratios)
    return _finish(ctx, 4, "4: wLSQ beats LSQ in velocity", claims, n_intervals, c, detail)


def finding_odr_best(ctx: _Context) -> Finding:
    """5. ODR is the most accurate and bias-free (3 DOF at both slips, 2 DOF without slip).

    ODR's yaw-rate, speed and end-position std at most 1.005 x those of LSQ and wLSQ of
    the same DOF (ODR and wLSQ both reach the Cramér-Rao bound, so "at most" needs a
    margin), and its |yaw-rate bias| and end-position bias smaller than theirs. (The speed
    bias is not part of it: in the paper, too, ODR's speed bias is not the smallest.)
    """
    n_intervals = 42  # 6 pairs x (3 std ratios + 2 x 2 for the two magnitude comparisons)
    c = ctx.critical(n_intervals)
    claims, notes = [], []
    for vy, dof in ((0.0, 2), (0.0, 3), (SLIP_VY_MPS, 3)):
        odr = ctx.row(vy, f"ODR{dof}")
        for other in (f"LSQ{dof}", f"wLSQ{dof}"):
            o = ctx.row(vy, other)
            for key in ("yaw_std", "speed_std", "d_std"):

                def ratio(m: Moments, key: str = key, o: int = o, odr: int = odr) -> Any:
                    return getattr(m, key)(odr) / getattr(m, key)(o) - 1.0

                est = ctx.estimate(ratio)
                text = f"vy={vy}: {key} ODR{dof} <= {1 + ODR_STD_MARGIN:g} x {other}"
                claims.append(_below(text, est.value, *est.bounds(c), ODR_STD_MARGIN))
            for label, mean in (("|yaw bias|", _yaw_mean), ("d_bias", _end_mean)):
                text = f"vy={vy}: {label} ODR{dof} < {other} (value: |other|^2 - |ODR|^2)"
                claims.append(_smaller_magnitude(ctx, text, mean, odr, o, c))
        table = ctx.jackknife
        m = Moments(table.total, table.offset)
        others = [ctx.row(vy, f"{p}{dof}") for p in ("LSQ", "wLSQ")]
        notes.append(
            f"vy={vy} ODR{dof}: yaw std {m.yaw_std(odr):.3f} (others >= "
            f"{min(m.yaw_std(o) for o in others):.3f}), d bias "
            f"{np.hypot(*m.end_mean(odr)):.2f} m (others >= "
            f"{min(np.hypot(*m.end_mean(o)) for o in others):.2f}), |yaw bias| "
            f"{abs(m.yaw_mean(odr)):.1e} (others >= "
            f"{min(abs(m.yaw_mean(o)) for o in others):.1e})"
        )
    name = "5: ODR is the most accurate and bias-free"
    return _finish(ctx, 5, name, claims, n_intervals, c, "; ".join(notes))


#: The five findings, in the paper's order.
FINDINGS: tuple[Callable[[_Context], Finding], ...] = (
    finding_three_dof_accurate,
    finding_slip_biases_two_dof,
    finding_slip_keeps_three_dof,
    finding_wlsq_beats_lsq,
    finding_odr_best,
)


def check_findings(samples: TrialSamples, confidence: float = CONFIDENCE) -> list[Finding]:
    """Judge the paper's five findings on the per-trial results of Table I.

    Args:
        samples: per-trial sums of all trials (:func:`.table1.simulate_chunk` merged).
        confidence: simultaneous confidence of each finding's intervals (0 < c < 1).

    Returns:
        The five :class:`Finding` objects, in order.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    ctx = _Context(samples, Jackknife(samples), confidence)
    return [finding(ctx) for finding in FINDINGS]
