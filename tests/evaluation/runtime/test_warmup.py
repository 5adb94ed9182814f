"""The first run's kernels on two cores: a second process only when numba's cache lacks
them, compiling the radar's and the filter's, this process the estimator's meanwhile."""

from __future__ import annotations

import os
import site
import sys
from pathlib import Path

import pytest

from radar_ego_env import compilation
from radar_ego_env.evaluation.runtime import warmup

pytest.importorskip("numba")


@pytest.fixture
def started(monkeypatch):
    calls = []
    monkeypatch.setattr(compilation, "compile_in_second_process", lambda *args: calls.append(args))
    monkeypatch.delenv("RADAR_EGO_KERNEL", raising=False)
    return calls


@pytest.mark.parametrize("cached", [True, None])
def test_a_warm_cache_or_none_starts_nothing(monkeypatch, started, cached) -> None:
    monkeypatch.setattr(compilation, "is_cached", lambda kernel: cached)
    assert warmup.warm_up_kernels() is False
    assert started == []


def test_the_numpy_reference_starts_nothing(monkeypatch, started) -> None:
    monkeypatch.setattr(compilation, "is_cached", lambda kernel: False)
    monkeypatch.setenv("RADAR_EGO_KERNEL", "numpy")
    assert warmup.warm_up_kernels() is False
    assert started == []


def test_a_cold_cache_compiles_radar_and_filter_elsewhere_the_estimator_here(
    monkeypatch, started
) -> None:
    from radar_ego_env.estimation import _async_kernels, _compiled

    probed = []
    monkeypatch.setattr(compilation, "is_cached", lambda k: probed.append(k) or len(probed) > 1)
    assert warmup.warm_up_kernels() is True  # the estimator's kernels missing: cold
    assert probed == [_compiled.run_cycles, _async_kernels.run_filter_compiled]
    ((families, command, env, meanwhile),) = started
    assert families == ["the radar kernels", "the filter kernels"]
    assert command == [sys.executable, "-m", "radar_ego_env.evaluation.runtime.warmup",
                       "radar", "filter"]  # fmt: skip
    root = str(Path(warmup.__file__).resolve().parents[3])  # this copy of the package
    installed = root in {str(Path(p).resolve()) for p in site.getsitepackages()}
    assert installed or root in env["PYTHONPATH"].split(os.pathsep)
    assert len(meanwhile) == 1 and callable(meanwhile[0])


def test_the_second_process_reports_each_family_as_it_is_done(monkeypatch, capsys) -> None:
    prepared = []
    monkeypatch.setattr(warmup, "_prepare", prepared.append)
    assert warmup.main(["radar", "filter"]) == 0
    assert prepared == ["radar", "filter"]
    assert capsys.readouterr().out == "the radar kernels\t0.000\nthe filter kernels\t0.000\n"
    assert warmup.main(["radar", "nonsense"]) == 2  # before any work
    assert prepared == ["radar", "filter"]
    assert capsys.readouterr().err.startswith("unknown kernel family 'nonsense'")
