"""No run can hang on a worker that is gone (issue 22.1).

Workers are spawned, so each imports the user's script again. A script that starts a run at
module level, without the ``if __name__ == "__main__":`` guard, used to make every worker
fail in its start-up and the pool start a new one, forever. Each case runs in a subprocess
under a timeout (a hang guard, not a timing assertion): the run must end by itself, with a
non-zero status and one line that names the guard.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]
GUARD = 'if __name__ == "__main__":'
HANG_GUARD_S = 120


def _run(tmp_path: Path, source: str) -> subprocess.CompletedProcess[str]:
    script = tmp_path / "user_script.py"
    script.write_text(textwrap.dedent(source), encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": str(REPO), "PYTHONDONTWRITEBYTECODE": "1"}
    env["MPLBACKEND"] = "Agg"
    proc = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True, env=env, cwd=tmp_path, start_new_session=True,
    )  # fmt: skip
    try:
        out, err = proc.communicate(timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:  # the old pool restarted its workers forever
        os.killpg(proc.pid, signal.SIGKILL)  # the script and every worker it started
        _, err = proc.communicate()
        pytest.fail(f"the run did not end within {HANG_GUARD_S} s: it hangs\n{err[-2000:]}")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _last_line(run: subprocess.CompletedProcess[str]) -> str:
    return run.stderr.strip().splitlines()[-1]


def test_unguarded_script_ends_with_one_line_naming_the_guard(tmp_path: Path) -> None:
    run = _run(
        tmp_path,
        """
        from radar_ego_env.evaluation.runtime.runner import run_tasks
        print("result", run_tasks(abs, [-1, -2, -3], workers=2, progress=False))
        """,
    )
    assert run.returncode != 0
    assert "result" not in run.stdout
    last = _last_line(run)
    assert last.startswith("radar_ego_env.evaluation.runtime.runner.WorkerFailed:")
    assert GUARD in last
    # each worker says it once and exits: at most one line per worker, none restarted
    worker_lines = [line for line in run.stderr.splitlines() if line.startswith("radar-ego-env:")]
    assert 1 <= len(worker_lines) <= 2
    assert all(GUARD in line for line in worker_lines)
    assert "bootstrapping phase" not in run.stderr  # the stdlib's long message never shows


def test_unguarded_paper_study_as_in_the_docs_ends(tmp_path: Path) -> None:
    # docs/paper.md's example, pasted into a script as it is
    run = _run(
        tmp_path,
        """
        from radar_ego_env.evaluation.paper import run_paper_study
        result = run_paper_study(trials=100, seed=0, out="radar-ego-paper", workers=2, sweeps=False)
        print("finished")
        """,
    )
    assert run.returncode != 0
    assert "finished" not in run.stdout
    assert GUARD in _last_line(run)


def test_the_same_script_with_the_guard_runs(tmp_path: Path) -> None:
    run = _run(
        tmp_path,
        """
        from radar_ego_env.evaluation.runtime.runner import run_tasks
        if __name__ == "__main__":
            print("result", run_tasks(abs, [-1, -2, -3], workers=2, progress=False))
        """,
    )
    assert run.returncode == 0, run.stderr
    assert "result [1, 2, 3]" in run.stdout


def test_worker_that_cannot_import_its_task_ends_the_run(tmp_path: Path) -> None:
    # the task unpickles to an ImportError in the worker (a module only the parent has)
    run = _run(
        tmp_path,
        """
        from radar_ego_env.evaluation.runtime.runner import WorkerFailed, run_tasks

        def lost_module():
            raise ImportError("No module named 'only_in_the_parent'")

        class Task:
            def __reduce__(self):
                return (lost_module, ())

        if __name__ == "__main__":
            try:
                run_tasks(abs, [Task(), Task()], workers=2, progress=False)
            except WorkerFailed as err:
                print("failed:", err)
        """,
    )
    assert run.returncode == 0, run.stderr
    assert "failed: a worker process exited with exit code 1" in run.stdout
    assert "only_in_the_parent" in run.stderr  # the worker's own reason, above


@pytest.mark.skipif(sys.platform == "win32", reason="SIGKILL is POSIX")
def test_worker_killed_in_a_task_ends_the_run(tmp_path: Path) -> None:
    run = _run(
        tmp_path,
        """
        import os, signal
        from radar_ego_env.evaluation.runtime.runner import WorkerFailed, run_tasks

        def killed(value):
            if value == 1:
                os.kill(os.getpid(), signal.SIGKILL)  # what the out-of-memory killer does
            return value

        if __name__ == "__main__":
            try:
                run_tasks(killed, [0, 1, 2, 3], workers=2, progress=False)
            except WorkerFailed as err:
                print("failed:", err)
        """,
    )
    assert run.returncode == 0, run.stderr
    assert "failed: a worker process was killed by signal 9 SIGKILL" in run.stdout


def test_a_main_module_replaced_after_import_is_not_a_starting_worker(monkeypatch) -> None:
    # a notebook kernel swaps __main__ after multiprocessing aliased it as __mp_main__
    import types

    from radar_ego_env.evaluation.runtime import runner

    assert not runner.starting_worker()
    monkeypatch.setitem(sys.modules, "__main__", types.ModuleType("__main__"))
    assert not runner.starting_worker()
    assert runner.run_tasks(abs, [-1, -2], workers=1, progress=False) == [1, 2]
