"""Ctrl-C during ``radar-ego evaluate`` keeps the finished episodes; a re-run resumes.

The interrupt test sends SIGINT to the process group of a running ``radar-ego evaluate
--workers 2`` (what a terminal's Ctrl-C does) once some episodes are stored, then checks
what is on disk and re-runs the same command. The resume unit test checks that a resumed
run gives the same numbers as an uninterrupted one.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.evaluation.loop.closed_loop import evaluate
from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore

SMALL = ["--duration", "2", "--config", '{"vehicles_count": 5}']
SETTINGS = RunSettings(
    "RadarEgo/highway-fast-v0", policy="idle", config={"duration": 2, "vehicles_count": 5}
)


def command(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("radar-ego")
    base = [str(script)] if script.exists() else [sys.executable, "-m", "radar_ego_env"]
    return [*base, *args]


def finished_pairs(out: Path) -> int:
    radar = {p.name.split("-")[0] for p in (out / "progress").glob("*-radar.npz")}
    truth = {p.name.split("-")[0] for p in (out / "progress").glob("*-truth.npz")}
    return len(radar & truth)


@pytest.mark.slow
@pytest.mark.skipif(sys.platform == "win32", reason="process groups and SIGINT are POSIX")
def test_ctrl_c_writes_finished_episodes_and_a_rerun_resumes(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = ["evaluate", "--episodes", "40", "--workers", "2", "--policy", "idle", *SMALL,
            "--out", str(out)]  # fmt: skip
    process = subprocess.Popen(
        command(*args),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=dict(os.environ),
        start_new_session=True,  # its own process group, like a terminal's foreground job
        # a shell's background job ignores SIGINT; a user's terminal does not
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        deadline = time.monotonic() + 240  # a hang guard, not a timing assertion
        while finished_pairs(out) < 2:
            assert process.poll() is None, process.communicate()
            assert time.monotonic() < deadline, "no episode finished"
            time.sleep(0.05)
        os.killpg(process.pid, signal.SIGINT)
        _, err = process.communicate(timeout=120)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
    assert process.returncode == 130, err
    assert "Traceback" not in err and "SpawnPoolWorker" not in err, err
    assert "interrupted after" in err and "resume" in err
    metrics = json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    finished = metrics["partial"]["episodes_finished"]
    assert 2 <= finished < 40 and metrics["partial"]["episodes_requested"] == 40
    assert run["partial"] is True and len(run["seeds"]) == finished
    assert metrics["truth"]["episodes"] == metrics["radar"]["episodes"] == finished
    lines = (out / "cycles.csv").read_text().splitlines()
    assert len(lines) - 1 == metrics["radar"]["cycles"] > 0
    assert not list(out.glob("*.png"))  # a partial run writes no figures
    stored = len(list((out / "progress").glob("*.npz")))
    assert stored >= 2 * finished

    again = subprocess.run(command(*args, "--no-progress", "--no-figures"), capture_output=True,
                           text=True, cwd=tmp_path, timeout=600)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert f"resuming the interrupted run in {out}: {stored} of 80 runs" in again.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    run = json.loads((out / "run.json").read_text())
    assert "partial" not in metrics and "partial" not in run
    assert metrics["radar"]["episodes"] == 40 and run["resumed_runs"] == stored
    assert not (out / "progress").exists()  # complete: the store is removed


@pytest.mark.slow
def test_other_settings_refused_overwrite_says_so(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    ProgressStore(out, SETTINGS).save(EpisodeRecord(seed=1, mode="truth"))
    other = ["evaluate", "--episodes", "1", "--policy", "random", "--no-progress", *SMALL,
             "--no-figures", "--out", str(out)]  # fmt: skip
    refused = subprocess.run(command(*other), capture_output=True, text=True, timeout=240)
    assert refused.returncode == 2 and len(refused.stderr.strip().splitlines()) == 1
    assert "interrupted run with other settings" in refused.stderr
    assert "--overwrite" in refused.stderr
    again = subprocess.run(command(*other, "--overwrite"), capture_output=True, text=True,
                           timeout=240)  # fmt: skip
    assert again.returncode == 0, again.stderr
    assert "--overwrite: replacing the previous run's outputs" in again.stdout
    assert "resuming" not in again.stdout and not (out / "progress").exists()
    assert "resumed_runs" not in json.loads((out / "run.json").read_text())


def test_resumed_run_equals_an_uninterrupted_one(tmp_path: Path) -> None:
    store = ProgressStore(tmp_path, SETTINGS)
    full = evaluate(SETTINGS, episodes=3, seed=5, progress=False, store=store)
    assert full.resumed == 0 and len(list(store.root.glob("*.npz"))) == 6
    for name in ("truth", "radar"):  # as if interrupted before the last episode's runs
        (store.root / f"{full.seeds[2]}-{name}.npz").unlink()
    resumed = evaluate(SETTINGS, episodes=3, seed=5, progress=False, store=store)
    assert resumed.resumed == 4 and not resumed.partial
    for run in ("truth", "radar"):
        a, b = full.metrics[run], resumed.metrics[run]
        assert a.keys() == b.keys()
        for key in a:
            if key != "seconds_per_cycle":  # wall time of the estimator
                assert a[key] == b[key] or (a[key] != a[key] and b[key] != b[key]), key
    for old, new in zip(full.radar, resumed.radar, strict=True):
        np.testing.assert_array_equal(old.estimate, new.estimate)
        np.testing.assert_array_equal(old.confusion, new.confusion)
    # another setting: the store does not match, nothing is reused
    other = ProgressStore(tmp_path, replace(SETTINGS, policy="random"))
    assert other.exists() and not other.matches() and other.load() == {}


def test_interrupt_in_process_summarises_complete_pairs(tmp_path: Path, monkeypatch) -> None:
    from radar_ego_env.evaluation.loop import closed_loop

    calls = {"n": 0}
    real = closed_loop._task

    def task(args):  # the 4th run (episode 1, radar) is interrupted
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real(args)

    monkeypatch.setattr(closed_loop, "_task", task)
    store = ProgressStore(tmp_path, SETTINGS)
    with pytest.raises(RunInterrupted) as caught:
        evaluate(SETTINGS, episodes=3, seed=5, progress=False, store=store)
    result = caught.value.result
    assert result.partial and result.requested == 3 and len(result.seeds) == 1
    assert result.metrics["radar"]["episodes"] == 1
    assert len(list(store.root.glob("*.npz"))) == 3  # the unpaired truth run is kept too
