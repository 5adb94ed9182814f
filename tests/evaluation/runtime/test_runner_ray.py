"""The Ray backend of the runner: same results as the process backend, errors, Ctrl-C.

One local Ray instance with 2 CPUs serves the module (started once, shut down at the end);
the backend uses an instance that is already running and leaves it running.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.runner import iter_tasks, run_tasks

pytestmark = pytest.mark.slow  # Ray starts a local instance: tens of seconds

REPO = Path(__file__).resolve().parents[3]


def square_after(task: tuple[int, float]) -> int:
    """Task function: ``task[0] ** 2`` after sleeping ``task[1]`` seconds."""
    value, delay = task
    time.sleep(delay)
    return value * value


def seeded_statistics(seed: np.random.SeedSequence) -> np.ndarray:
    """A seeded numpy task: least squares on random data, as the evaluation's tasks do."""
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((200, 3))
    b = a @ np.array([1.0, -2.0, 0.5]) + rng.normal(0.0, 0.1, 200)
    fit = np.linalg.lstsq(a, b, rcond=None)[0]
    return np.concatenate([fit, [b.mean(), b.std()]])


def fail_on_three(value: int) -> int:
    if value == 3:
        raise KeyError(f"task value {value} is bad")
    return value


def test_results_match_the_process_backend(ray_local) -> None:
    tasks = [(k, 0.3 if k == 0 else 0.0) for k in range(6)]
    assert run_tasks(square_after, tasks, workers=2, backend="ray", progress=False) == [
        k * k for k in range(6)
    ]
    seeds = np.random.SeedSequence(7).spawn(8)
    on_ray = run_tasks(seeded_statistics, seeds, workers=2, backend="ray", progress=False)
    processes = run_tasks(seeded_statistics, seeds, workers=2, progress=False)
    assert len(on_ray) == len(processes) == 8
    for a, b in zip(on_ray, processes, strict=True):
        np.testing.assert_array_equal(a, b)  # bit for bit, in task order
    assert ray_local.is_initialized()  # the caller's instance is left running


def test_results_stream_in_completion_order_with_indices(ray_local) -> None:
    tasks = [(0, 1.0), (1, 0.0), (2, 0.0)]
    seen = list(iter_tasks(square_after, tasks, workers=2, backend="ray", progress=False))
    assert sorted(seen) == [(0, 0), (1, 1), (2, 4)]
    assert seen[-1] == (0, 0)  # the slow first task finishes last on 2 CPUs


def test_a_task_exception_propagates_with_type_message_and_task(ray_local) -> None:
    with pytest.raises(KeyError, match="task value 3 is bad") as info:
        run_tasks(fail_on_three, range(5), workers=2, backend="ray", progress=False)
    assert type(info.value) is KeyError  # the original type, not a Ray wrapper
    assert "(in task 3)" in info.value.__notes__
    assert "fail_on_three" in str(info.value.__cause__)  # the worker's traceback


def test_ctrl_c_cancels_the_tasks_and_keeps_the_finished(ray_local, monkeypatch) -> None:
    get = ray_local.get
    calls = []

    def get_then_interrupt(*args, **kwargs):
        calls.append(1)
        if len(calls) > 1:  # Ctrl-C while fetching the second result
            raise KeyboardInterrupt
        return get(*args, **kwargs)

    monkeypatch.setattr(ray_local, "get", get_then_interrupt)
    tasks = [(5, 0.0), (6, 0.0), (1, 600.0), (2, 600.0), (3, 600.0)]
    with pytest.raises(RunInterrupted) as info:
        run_tasks(square_after, tasks, workers=2, backend="ray", progress=False)
    monkeypatch.undo()
    assert len(info.value.results) == 1 and set(info.value.results.values()) <= {25, 36}
    assert info.value.total == 5
    # the long tasks were cancelled (when run_tasks returns): both CPUs are free again
    # (the cluster's view of free CPUs lags a little, hence the polling)
    for _ in range(300):
        if ray_local.available_resources().get("CPU") == 2.0:
            break
        time.sleep(0.1)
    assert ray_local.available_resources().get("CPU") == 2.0
    assert run_tasks(abs, [-1, -2], workers=2, backend="ray", progress=False) == [1, 2]


def test_paper_on_ray_writes_the_same_table(ray_local, tmp_path: Path) -> None:
    common = ["paper", "--trials", "10", "--no-sweeps", "--no-progress", "--workers", "2"]
    assert main([*common, "--out", str(tmp_path / "p")]) == 0
    assert main([*common, "--backend", "ray", "--out", str(tmp_path / "r")]) == 0
    on_ray = json.loads((tmp_path / "r" / "table1.json").read_text())
    processes = json.loads((tmp_path / "p" / "table1.json").read_text())
    assert on_ray == processes  # every number exactly
    assert json.loads((tmp_path / "r" / "study.json").read_text())["meta"]["backend"] == "ray"


def test_a_local_instance_the_backend_started_is_shut_down() -> None:
    pytest.importorskip("ray", reason="Ray is not installed (the ray extra)")
    code = (
        "import ray\n"
        "from radar_ego_env.evaluation.runtime.runner import run_tasks\n"
        "print(run_tasks(abs, [-3, 1, -2], workers=2, backend='ray', progress=False))\n"
        "print(ray.is_initialized())\n"
    )
    env = {**os.environ, "RAY_USAGE_STATS_ENABLED": "0"}
    env.pop("RAY_ADDRESS", None)
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split("\n")[:2] == ["[3, 1, 2]", "False"]
    assert "Traceback" not in run.stderr


def test_without_ray_the_cli_says_how_to_install_it(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails
    argv = ["paper", "--trials", "2", "--backend", "ray", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert 'pip install -e ".[ray]"' in err and "Traceback" not in err
    assert not (tmp_path / "x").exists()  # before any work


def test_an_address_needs_the_ray_backend(tmp_path, capsys) -> None:
    argv = ["paper", "--trials", "2", "--ray-address", "auto", "--out", str(tmp_path / "x")]
    assert main(argv) == 2
    assert "needs the ray backend" in capsys.readouterr().err
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        run_tasks(abs, [1], backend="dask")
