"""``examples/reproduce_paper.py`` gives the same verdict and exit status as ``radar-ego
paper`` when a finding fails (issue 14: it used to print ``FAILS`` and exit 0).

A deliberately broken estimator (yaw rate off by 0.05 deg/s for ODR) violates finding 5;
the example's ``main`` is run on the same small study as the CLI test of that case.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.evaluation import paper
from radar_ego_env.evaluation.paper import table1

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "reproduce_paper.py"


class _YawBiased:
    def __init__(self, estimator: object, bias: float) -> None:
        self._estimator, self._bias = estimator, bias

    def prepare(self, *args: object) -> object:
        return self._estimator.prepare(*args)  # type: ignore[attr-defined]

    def estimate_prepared(self, prepared: object) -> object:
        result = self._estimator.estimate_prepared(prepared)  # type: ignore[attr-defined]
        state = np.asarray(result.state) + np.array([self._bias, 0.0, 0.0])
        return type("Result", (), {"state": state, "valid": result.valid})()


@pytest.mark.slow
def test_example_exit_status_and_verdicts_match_the_cli(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    make = table1.make_estimator

    def broken(setup: object, spec: paper.EstimatorSpec, seed: int) -> object:
        estimator = make(setup, spec, seed)  # type: ignore[arg-type]
        return _YawBiased(estimator, np.deg2rad(0.05)) if spec.solver == "odr" else estimator

    monkeypatch.setattr(table1, "make_estimator", broken)
    spec = importlib.util.spec_from_file_location("reproduce_paper", EXAMPLE)
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    study = example.run_paper_study

    def small(**options: object) -> object:  # the CLI's `--trials 40 --seed 3 --no-sweeps`
        small = {"trials": 40, "seed": 3, "sweeps": False, "progress": False, "workers": 1}
        return study(**{**options, **small})  # workers=1: the monkeypatch reaches it

    monkeypatch.setattr(example, "run_paper_study", small)
    status = example.main(str(tmp_path / "example"))
    out = capsys.readouterr().out
    # the same study as tests/evaluation/test_paper_findings.py's CLI case, which exits 1
    # with "violated: 5: ..." on stdout: the example prints that verdict and returns 1
    assert status == 1
    assert "violated: 5: ODR is the most accurate and bias-free" in out
    assert "FAILS" not in out
