"""The verdicts on the paper's five findings: standard errors, can fail, never fail by chance."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.estimation import BatchEgoMotionResult, EgoMotionEstimator, PreparedCycles
from radar_ego_env.evaluation import paper
from radar_ego_env.evaluation.paper import findings as findings_module
from radar_ego_env.evaluation.paper import table1
from radar_ego_env.evaluation.paper.statistics import Jackknife, critical_value

#: A Table I that satisfies the five findings in expectation (rounded from a 10 000-trial
#: run); the checker must find a violation once one number is changed.
PASSING_TABLE = {
    # name: (d_std, d_bias, yaw_std, yaw_bias, speed_std, speed_bias) at vy = 0, then 0.1
    "LSQ2": (
        (1.20, 0.25, 0.473, -4.4e-3, 0.0195, -1.4e-3),
        (1.05, 40.0, 0.86, 0.716, 0.0198, -1.6e-3),
    ),
    "wLSQ2": (
        (1.16, 0.24, 0.453, -3.5e-3, 0.0182, -1.8e-3),
        (1.00, 41.3, 0.873, 0.744, 0.0184, -1.8e-3),
    ),
    "ODR2": (
        (1.16, 0.03, 0.453, -5.0e-4, 0.0182, 1.2e-3),
        (1.00, 41.4, 0.875, 0.746, 0.0184, 1.3e-3),
    ),
    "LSQ3": (
        (2.10, 0.30, 0.793, -7.7e-3, 0.0196, -1.3e-3),
        (2.10, 0.30, 0.793, -7.7e-3, 0.0196, -1.3e-3),
    ),
    "wLSQ3": (
        (2.10, 0.30, 0.767, -8.0e-3, 0.0183, -1.7e-3),
        (2.10, 0.30, 0.767, -8.0e-3, 0.0183, -1.7e-3),
    ),
    "ODR3": (
        (2.10, 0.02, 0.767, -1.4e-3, 0.0183, 1.3e-3),
        (2.10, 0.02, 0.767, -1.4e-3, 0.0183, 1.3e-3),
    ),
}
FIELDS = ("d_std", "d_bias", "yaw_rate_std", "yaw_rate_bias", "speed_std", "speed_bias")


def _passing_table() -> dict[tuple[float, str], dict[str, float]]:
    return {
        (vy, name): dict(zip(FIELDS, values[k], strict=True))
        for name, values in PASSING_TABLE.items()
        for k, vy in enumerate((0.0, 0.1))
    }


def _standardised_sums(rng: np.random.Generator, n: int, k: int) -> tuple:
    """Per-trial sum and sum of squares of k standard-normal draws, n trials.

    Exact sampling distribution (sum ~ N(0, k); the centred sum of squares is chi^2(k-1),
    independent of it), then standardised over all trials (mean 0, variance 1 exactly)
    so that a row's statistics are exactly its table values.
    """
    s = np.sqrt(k) * rng.standard_normal(n)
    ss = s**2 / k + rng.chisquare(k - 1, n)
    mean = s.sum() / (n * k)
    ss, s = ss - 2 * mean * s + k * mean**2, s - k * mean
    scale = np.sqrt(ss.sum() / (n * k))
    return s / scale, ss / scale**2


def synthetic_samples(
    table: dict[tuple[float, str], dict[str, float]], n_trials: int = 10_000, seed: int = 0
) -> table1.TrialSamples:
    """Per-trial sums of a Monte-Carlo run whose statistics are exactly ``table``.

    Every cycle error is ``bias + std * z`` with one standard-normal ``z`` a cycle shared by
    all rows (common random numbers, as in the study), 960 cycles a trial; the end error of
    a trial is ``(d_bias, 0) + d_std * u`` with a shared 2-D ``u`` (mean 0, E|u|^2 = 1).
    """
    rng = np.random.default_rng(seed)
    k = 960
    yaw_s, yaw_ss = _standardised_sums(rng, n_trials, k)
    speed_s, speed_ss = _standardised_sums(rng, n_trials, k)
    u = rng.standard_normal((n_trials, 2)) / np.sqrt(2)
    u -= u.mean(axis=0)
    u /= np.sqrt(np.mean(np.sum(u**2, axis=1)))
    sums = np.zeros((len(table1.ROW_KEYS), n_trials, len(table1.SUM_COLUMNS)))
    ends = np.zeros((len(table1.ROW_KEYS), n_trials, 2))
    for r, key in enumerate(table1.ROW_KEYS):
        row = table[key]
        sums[r, :, 0] = k
        for column, (mean, std, s, ss) in enumerate(
            (
                (row["yaw_rate_bias"], row["yaw_rate_std"], yaw_s, yaw_ss),
                (row["speed_bias"], row["speed_std"], speed_s, speed_ss),
            )
        ):
            sums[r, :, 2 + 2 * column] = k * mean + std * s
            sums[r, :, 3 + 2 * column] = k * mean**2 + 2 * mean * std * s + std**2 * ss
        ends[r] = np.array([row["d_bias"], 0.0]) + row["d_std"] * u
    return table1.TrialSamples(sums, ends)


def _verdicts(samples: table1.TrialSamples) -> list[str]:
    return [f.verdict for f in paper.check_findings(samples)]


def test_synthetic_samples_reproduce_the_table() -> None:
    samples = synthetic_samples(_passing_table(), n_trials=200)
    rows = {(r.vy, r.estimator): r for r in table1.summarise_table(samples)}
    for key, expected in _passing_table().items():
        for name in FIELDS:
            assert getattr(rows[key], name) == pytest.approx(expected[name], rel=1e-9, abs=1e-12)


def test_a_passing_table_holds_at_the_papers_sample_size() -> None:
    assert _verdicts(synthetic_samples(_passing_table())) == ["holds"] * 5


def test_a_passing_table_is_never_violated_with_few_trials() -> None:
    for n_trials, seed in ((2, 0), (10, 1), (40, 2), (100, 3)):
        verdicts = _verdicts(synthetic_samples(_passing_table(), n_trials, seed))
        assert "violated" not in verdicts, (n_trials, verdicts)
    assert "undecided" in _verdicts(synthetic_samples(_passing_table(), 10, 1))


BOTH = (0.0, 0.1)
THREE = ("LSQ3", "wLSQ3", "ODR3")
PERTURBATIONS = [
    ([((vy, n), "d_std", 2.6) for vy in BOTH for n in THREE], {1}),  # std above 2.5 m
    ([((vy, "LSQ3"), "d_bias", 0.7) for vy in BOTH], {1}),  # biased 3-DOF end position
    ([((0.1, "ODR2"), "d_bias", 1.0)], {2}),  # slip no longer biases the 2-DOF position
    ([((0.1, "wLSQ2"), "yaw_rate_bias", 0.05)], {2}),  # ... nor its yaw rate
    ([((0.1, "LSQ3"), "yaw_rate_std", 0.85)], {3}),  # slip changes 3-DOF accuracy
    ([((0.1, "wLSQ3"), "d_std", 2.3)], {3}),  # ... in the end position
    ([((0.1, "LSQ3"), "yaw_rate_bias", 0.1)], {2, 3}),  # a 3-DOF slip bias: both
    ([((0.0, "wLSQ2"), "speed_std", 0.0196)], {4}),  # wLSQ no better than LSQ
    ([((vy, "ODR3"), "yaw_rate_std", 0.78) for vy in BOTH], {5}),  # ODR less accurate
    ([((0.0, "ODR2"), "yaw_rate_bias", 8e-3)], {5}),  # ODR biased in yaw rate
    ([((0.0, "ODR3"), "d_bias", 0.35)], {5}),  # ODR more biased in end position than LSQ
    ([((0.0, "ODR2"), "speed_std", 0.0185)], {5}),  # ODR 1.6 % worse than wLSQ in speed
]


@pytest.mark.parametrize(("changes", "violated"), PERTURBATIONS)
def test_a_perturbed_table_violates_exactly_its_finding(changes: list, violated: set) -> None:
    table = _passing_table()
    for key, field, value in changes:
        table[key][field] = value
    verdicts = _verdicts(synthetic_samples(table))
    expected = ["violated" if i + 1 in violated else "holds" for i in range(5)]
    assert verdicts == expected, changes


def test_jackknife_errors_match_the_closed_forms() -> None:
    """Independent check: iid Gaussian cycles and end points, no common random numbers."""
    rng = np.random.default_rng(4)
    n, k, sigma, sigma_d = 400, 50, 0.8, 2.0
    errors = 0.01 + sigma * rng.standard_normal((n, k))
    sums = np.zeros((1, n, len(table1.SUM_COLUMNS)))
    sums[0, :, 0] = k
    sums[0, :, 2], sums[0, :, 3] = errors.sum(axis=1), (errors**2).sum(axis=1)
    sums[0, :, 4], sums[0, :, 5] = sums[0, :, 2], sums[0, :, 3]
    ends = sigma_d / np.sqrt(2) * rng.standard_normal((1, n, 2))
    samples = table1.TrialSamples(sums, ends, keys=((0.0, "X"),))
    jack = Jackknife(samples)
    # mean of n k iid values: sigma / sqrt(n k); std: sigma / sqrt(2 n k)
    assert float(jack.estimate(lambda m: m.yaw_mean(0)).se) == pytest.approx(
        errors.std() / np.sqrt(n * k), rel=0.05
    )
    assert float(jack.estimate(lambda m: m.yaw_std(0)).se) == pytest.approx(
        sigma / np.sqrt(2 * n * k), rel=0.1
    )
    # the RMS radius of isotropic 2-D Gaussian points: |e|^2 has variance sigma_d^4, so
    # se(d_std) = sigma_d / (2 sqrt(n))
    assert float(jack.estimate(lambda m: m.d_std(0)).se) == pytest.approx(
        sigma_d / (2 * np.sqrt(n)), rel=0.12
    )


def test_critical_value_is_bonferroni_student_t() -> None:
    from scipy import stats

    assert critical_value(0.999, 1, 10**6) == pytest.approx(stats.norm.ppf(0.9995), rel=1e-4)
    assert critical_value(0.999, 10, 9) == pytest.approx(stats.t.ppf(1 - 0.0001 / 2, 9))
    assert critical_value(0.999, 10, 0) == np.inf


def test_combine_verdicts() -> None:
    combine = findings_module.combine_verdicts
    assert combine(["holds", "holds"]) == "holds"
    assert combine(["holds", "undecided"]) == "undecided"
    assert combine(["undecided", "violated", "holds"]) == "violated"
    assert combine([]) == "undecided"


# ----------------------------------------------------------------------- the command


@pytest.mark.parametrize(
    ("seed", "trials"), [(seed, trials) for seed in range(5) for trials in (10, 40)]
)
def test_paper_command_passes_where_the_findings_hold(
    seed: int, trials: int, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # ``radar-ego paper --trials 40 --seed 3`` used to exit 1: finding 5 compared biases of
    # 1e-3 deg/s inside their own noise
    argv = ["paper", "--trials", str(trials), "--seed", str(seed), "--no-sweeps"]
    assert main([*argv, "--no-progress", "--out", str(tmp_path)]) == 0
    verdicts = [line.split(":")[0] for line in capsys.readouterr().out.splitlines()[-5:]]
    assert len(verdicts) == 5 and set(verdicts) <= {"holds", "undecided"}, verdicts
    if trials == 40:  # paired comparisons with large margins are decided already
        assert verdicts[2:4] == ["holds", "holds"]


class _YawBiased(EgoMotionEstimator):
    """An estimator whose yaw rate is off by ``bias`` rad/s (a deliberately broken one)."""

    bias = float(np.deg2rad(0.05))

    def estimate_prepared(self, prepared: PreparedCycles) -> BatchEgoMotionResult:
        result = super().estimate_prepared(prepared)
        return dataclasses.replace(result, state=result.state + np.array([self.bias, 0.0, 0.0]))


def test_paper_command_fails_on_a_broken_estimator(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    make = table1.make_estimator

    def broken(setup: paper.PaperSetup, spec: paper.EstimatorSpec, seed: int) -> object:
        if spec.solver != "odr":
            return make(setup, spec, seed)
        return _YawBiased(  # make_estimator's ODR with a 0.05 deg/s yaw-rate bias
            setup.mounts,
            dof=spec.dof,
            solver=spec.solver,
            sigma_azimuth=setup.sigma_azimuth,
            sigma_velocity=setup.sigma_velocity,
            outlier_rejection=spec.outlier_rejection,
            seed=seed,
        )

    monkeypatch.setattr(table1, "make_estimator", broken)
    argv = ["paper", "--trials", "40", "--seed", "3", "--no-sweeps", "--no-progress"]
    assert main([*argv, "--out", str(tmp_path)]) == 1
    captured = capsys.readouterr()
    assert "violated: 5: ODR is the most accurate and bias-free" in captured.out
    assert "finding violated" in captured.err
