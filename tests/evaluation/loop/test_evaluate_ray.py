"""``radar-ego evaluate --backend ray``: the same episodes as ``--workers``, resume, Ctrl-C.

One local Ray instance with 2 CPUs serves the module (as in ``test_runner_ray.py``); the
backend uses it and leaves it running. Skipped without Ray (the ``ray`` extra), except the
one-line error of a missing Ray.
"""

from __future__ import annotations

import json
import sys
from dataclasses import fields
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.loop.closed_loop import evaluate, to_jsonable
from radar_ego_env.evaluation.loop.rollout import RunSettings
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore

pytestmark = pytest.mark.slow  # Ray starts a local instance: tens of seconds

SETTINGS = RunSettings(
    "RadarEgo/highway-fast-v0", policy="controller", config={"duration": 2, "vehicles_count": 5}
)
SMALL = ["--duration", "2", "--config", '{"vehicles_count": 5}', "--no-progress"]
WALL_TIME = {"cycle_seconds", "seconds"}  # the estimator's own wall time differs from run to run


def assert_same_records(a, b) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        for f in fields(x):
            if f.name not in WALL_TIME:
                left, right = getattr(x, f.name), getattr(y, f.name)
                if isinstance(left, np.ndarray):
                    np.testing.assert_array_equal(left, right, err_msg=f.name)
                else:  # dicts of floats: NaN (a metric an episode cannot have) equals NaN
                    np.testing.assert_equal(left, right, err_msg=f.name)


@pytest.fixture(scope="module")
def on_processes():
    return evaluate(SETTINGS, episodes=3, seed=4, workers=1, progress=False)


def test_ray_runs_the_same_episodes_as_the_process_backend(ray_local, on_processes) -> None:
    on_ray = evaluate(SETTINGS, episodes=3, seed=4, workers=2, progress=False, backend="ray")
    assert on_ray.seeds == on_processes.seeds
    assert_same_records(on_ray.truth, on_processes.truth)
    assert_same_records(on_ray.radar, on_processes.radar)
    for run in ("truth", "radar"):
        expected = dict(on_processes.metrics[run])
        got = dict(on_ray.metrics[run])
        expected.pop("seconds_per_cycle", None), got.pop("seconds_per_cycle", None)
        assert to_jsonable(got) == to_jsonable(expected)  # NaN as None: comparable
    assert to_jsonable(on_ray.metrics["delta"]) == to_jsonable(on_processes.metrics["delta"])
    assert ray_local.is_initialized()  # the caller's instance is left running


def test_ray_resumes_a_store_and_keeps_finished_runs_on_ctrl_c(
    ray_local, on_processes, tmp_path: Path, monkeypatch
) -> None:
    store = ProgressStore(tmp_path, SETTINGS)
    store.save(on_processes.truth[0])  # as if an earlier run had finished this one
    get, calls = ray_local.get, []

    def get_then_interrupt(*args, **kwargs):
        calls.append(1)
        if len(calls) > 2:  # Ctrl-C while fetching the third result
            raise KeyboardInterrupt
        return get(*args, **kwargs)

    monkeypatch.setattr(ray_local, "get", get_then_interrupt)
    with pytest.raises(RunInterrupted) as info:
        evaluate(SETTINGS, 3, seed=4, workers=2, progress=False, store=store, backend="ray")
    monkeypatch.undo()
    assert info.value.result.partial and info.value.result.resumed == 1
    assert len(store.load()) == 3  # the stored run and the two that finished on Ray
    resumed = evaluate(SETTINGS, 3, seed=4, workers=2, progress=False, store=store, backend="ray")
    assert resumed.resumed == 3
    assert_same_records(resumed.truth, on_processes.truth)
    assert_same_records(resumed.radar, on_processes.radar)


def test_cli_evaluate_on_ray_writes_what_workers_write(ray_local, tmp_path: Path) -> None:
    common = ["evaluate", "--episodes", "2", "--seed", "4", "--no-figures", *SMALL]
    assert main([*common, "--workers", "2", "--out", str(tmp_path / "p")]) == 0
    assert main([*common, "--backend", "ray", "--out", str(tmp_path / "r")]) == 0
    metrics = [json.loads((tmp_path / d / "metrics.json").read_text()) for d in ("p", "r")]
    for m in metrics:
        m["radar"].pop("seconds_per_cycle")
    assert metrics[0] == metrics[1]
    assert not (tmp_path / "r" / "progress").exists()  # complete: the store is removed


def test_evaluate_without_ray_says_how_to_install_it(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails
    argv = ["evaluate", "--backend", "ray", *SMALL, "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "x").exists()  # before any work
    argv = ["evaluate", "--ray-address", "auto", *SMALL, "--out", str(tmp_path / "y")]
    assert main(argv) == 2
    assert "--ray-address needs --backend ray" in capsys.readouterr().err
    assert not (tmp_path / "y").exists()


def test_cli_sweep_on_ray_writes_what_workers_write(ray_local, tmp_path: Path) -> None:
    common = ["sweep", "--vary", "faults.mount_yaw_error=0,0.1", "--episodes", "2", "--seed", "3"]
    common += [*SMALL, "--no-figures"]
    assert main([*common, "--workers", "2", "--out", str(tmp_path / "p")]) == 0
    assert main([*common, "--backend", "ray", "--out", str(tmp_path / "r")]) == 0
    sweeps = [json.loads((tmp_path / d / "sweep.json").read_text()) for d in ("p", "r")]
    for sweep in sweeps:
        for point in sweep["points"]:
            for run in ("truth", "radar"):
                point[run].pop("seconds_per_cycle", None)
    assert [sweep.pop("backend") for sweep in sweeps] == ["process", "ray"]
    assert sweeps[0] == sweeps[1] and len(sweeps[0]["points"]) == 2
