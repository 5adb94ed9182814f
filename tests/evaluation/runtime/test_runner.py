"""The shared process runner: order, exceptions, progress, Ctrl-C."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from radar_ego_env.evaluation.runtime import runner
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.runner import iter_tasks, run_tasks

REPO = Path(__file__).resolve().parents[3]


def square_after(task: tuple[int, float]) -> int:
    """Worker function: ``task[0] ** 2`` after sleeping ``task[1]`` seconds."""
    value, delay = task
    time.sleep(delay)
    return value * value


def fail_on_three(value: int) -> int:
    if value == 3:
        raise ValueError(f"task value {value} is bad")
    return value


def sigint_ignored(_: object) -> bool:
    return signal.getsignal(signal.SIGINT) is signal.SIG_IGN


def worker_pid(_: object) -> int:
    time.sleep(0.05)
    return os.getpid()


def interrupt_on_two(value: int) -> int:
    if value == 2:
        raise KeyboardInterrupt
    return value


@pytest.mark.parametrize("workers", [1, 2])
def test_results_in_task_order(workers: int) -> None:
    # later tasks finish first on two workers; run_tasks still returns them in task order
    tasks = [(k, 0.3 if k == 0 else 0.0) for k in range(6)]
    assert run_tasks(square_after, tasks, workers=workers, progress=False) == [
        k * k for k in range(6)
    ]


def square_after_others(task: tuple[int, str]) -> int:
    """Worker function: ``task[0] ** 2``; task 0 returns only once tasks 1 and 2 have
    left their marks in the folder ``task[1]`` (so it finishes last however slowly the
    workers start; a minute at most, never a hang)."""
    value, folder = task
    if value == 0:
        deadline = time.monotonic() + 60.0
        while not all((Path(folder) / str(k)).exists() for k in (1, 2)):
            if time.monotonic() > deadline:
                raise TimeoutError("tasks 1 and 2 never ran beside task 0")
            time.sleep(0.01)
    else:
        (Path(folder) / str(value)).touch()
    return value * value


def test_iter_tasks_streams_completion_order_with_indices(tmp_path: Path) -> None:
    tasks = [(k, str(tmp_path)) for k in range(3)]
    seen = list(iter_tasks(square_after_others, tasks, workers=2, progress=False))
    assert sorted(seen) == [(0, 0), (1, 1), (2, 4)]
    assert seen[-1] == (0, 0)  # the first task, waiting for the others, arrives last


def test_empty_and_single_task() -> None:
    assert run_tasks(abs, [], workers=2, progress=False) == []
    assert run_tasks(abs, [-4], workers=2, progress=False) == [4]


@pytest.mark.parametrize("workers", [1, 2])
def test_exception_propagates_with_message_and_task(workers: int) -> None:
    with pytest.raises(ValueError, match="task value 3 is bad") as info:
        run_tasks(fail_on_three, range(6), workers=workers, progress=False)
    assert "(in task 3)" in info.value.__notes__
    if workers > 1:  # the worker's traceback travels as the cause
        assert "fail_on_three" in str(info.value.__cause__)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_bad_workers_rejected_before_work(workers: object) -> None:
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        iter_tasks(fail_on_three, [3], workers=workers)  # type: ignore[arg-type]


def test_unknown_backend_lists_valid_ones() -> None:
    with pytest.raises(ValueError, match=r"unknown backend 'dask'; valid: process, ray"):
        run_tasks(abs, [1], backend="dask")
    assert runner._backend("process") is runner.BACKENDS["process"]


def test_in_process_interrupt_keeps_finished_results() -> None:
    with pytest.raises(RunInterrupted) as info:
        run_tasks(interrupt_on_two, range(5), workers=1, progress=False)
    assert isinstance(info.value, KeyboardInterrupt)
    assert info.value.results == {0: 0, 1: 1}
    assert info.value.total == 5


def test_progress_bar_counts_weights(capsys: pytest.CaptureFixture[str]) -> None:
    run_tasks(abs, [1, 2, 3], desc="weighted", weight=lambda t: 10 * t, progress=True)
    err = capsys.readouterr().err
    assert "weighted" in err and "60/60" in err


def test_workers_ignore_sigint_parent_keeps_it() -> None:
    # Ctrl-C is the parent's to handle: a worker that caught it would print a traceback
    assert run_tasks(sigint_ignored, range(2), workers=2, progress=False) == [True, True]
    assert signal.getsignal(signal.SIGINT) is not signal.SIG_IGN


def test_task_runner_reuses_its_workers_and_cleans_up_on_error() -> None:
    with runner.TaskRunner(workers=2) as reusable:
        first = set(reusable.run(worker_pid, range(6), progress=False))
        second = set(reusable.run(worker_pid, range(6), progress=False))
        # a new pool would bring new processes: at most the two workers, all runs
        assert len(first | second) <= 2 and os.getpid() not in first | second
        with pytest.raises(ValueError, match="task value 3"):
            reusable.run(fail_on_three, range(6), progress=False)
    with runner.TaskRunner(workers=1) as in_process:
        assert in_process.run(worker_pid, range(2), progress=False) == [os.getpid()] * 2


CTRL_C_SCRIPT = textwrap.dedent(
    """
    import sys, time
    from radar_ego_env.evaluation.runtime.runner import iter_tasks

    def work(k):
        time.sleep(0.0 if k == 0 else 60.0)
        return k

    if __name__ == "__main__":
        done = []
        try:
            for index, result in iter_tasks(work, range(4), workers=2, progress=False):
                done.append(index)
                print("finished", index, flush=True)
        except KeyboardInterrupt:
            print("saved", done, flush=True)
            sys.exit(130)
        sys.exit(0)
    """
)


@pytest.mark.skipif(sys.platform == "win32", reason="process groups and SIGINT are POSIX")
def test_ctrl_c_terminates_workers_without_tracebacks(tmp_path: Path) -> None:
    """SIGINT to the whole process group (what a terminal's Ctrl-C does)."""
    script = tmp_path / "ctrl_c.py"
    script.write_text(CTRL_C_SCRIPT, encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONDONTWRITEBYTECODE": "1"}
    proc = subprocess.Popen(
        [sys.executable, str(script)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=tmp_path,
        start_new_session=True,
    )
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()  # task 0 done: the workers are up and busy
        assert first.strip() == "finished 0"
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)  # a hang guard, not a timing assertion
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, err
    assert "saved [0]" in out
    assert "Traceback" not in err
    assert "SpawnPoolWorker" not in err
