"""Users' habits (issue 14): bad input fails before any work, the --out policy.

Every test runs the real ``radar-ego`` command in a subprocess with the user's environment.
Runs that must fail early ask for an absurd amount of work (100 000 episodes), so a check
done after the work had started would never return.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

SMALL = ["--duration", "2", "--config", '{"vehicles_count": 5}']
HUGE = ["--episodes", "100000"]


def radar_ego(*args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    script = Path(sys.executable).with_name("radar-ego")
    command = [str(script)] if script.exists() else [sys.executable, "-m", "radar_ego_env"]
    return subprocess.run(
        [*command, *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=dict(os.environ),
    )


def one_line_error(run: subprocess.CompletedProcess[str]) -> str:
    assert run.returncode == 2, (run.returncode, run.stderr)
    err = run.stderr.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("radar-ego")
    return err


@pytest.mark.parametrize("command", ["evaluate", "demo", "train"])
def test_out_that_is_a_file_fails_before_any_work(tmp_path: Path, command: str) -> None:
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    extra = HUGE if command == "evaluate" else ["--timesteps", "10000000"] * (command == "train")
    err = one_line_error(radar_ego(command, "--out", str(afile), *SMALL, *extra, cwd=tmp_path))
    assert "not a directory" in err and "afile" in err
    assert afile.read_text() == "keep me"


@pytest.mark.parametrize(
    ("option", "value", "fragment"),
    [
        ("--config", '{"duration": "ten"}', "'duration'"),
        ("--config", '{"vehicle_count": 3}', "'vehicles_count'"),
        ("--config", '{"duration": -3}', "positive"),
        ("--radar", '{"clutter_per_scan": [1]}', "clutter_per_scan"),
        ("--radar", '{"no_such_key": 1}', "no_such_key"),
        ("--estimator", '{"dof": 7}', "dof"),
        ("--faults", '{"dropout_sensors": 1.5}', "dropout_sensors"),
    ],
)
def test_bad_config_and_settings_fail_before_any_episode(
    tmp_path: Path, option: str, value: str, fragment: str
) -> None:
    run = radar_ego("evaluate", *HUGE, option, value, "--out", str(tmp_path / "o"), cwd=tmp_path)
    assert fragment in one_line_error(run)
    assert not (tmp_path / "o").exists()  # checked even before the output directory


def test_demo_checks_config_before_rendering(tmp_path: Path) -> None:
    run = radar_ego("demo", "--config", '{"duration": "ten"}', cwd=tmp_path)
    assert "'duration'" in one_line_error(run)


@pytest.mark.slow
def test_non_empty_out_needs_overwrite_which_removes_stale_outputs(tmp_path: Path) -> None:
    out = tmp_path / "eval"
    args = ["evaluate", "--episodes", "1", "--policy", "idle", "--no-progress", *SMALL]
    first = radar_ego(*args, "--out", str(out), cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert (out / "errors.png").is_file() and (out / "metrics.json").is_file()
    (out / "notes.txt").write_text("mine")  # not an output of evaluate: never deleted
    before = (out / "metrics.json").read_text()

    refused = radar_ego(*args, "--no-figures", "--out", str(out), cwd=tmp_path)
    err = one_line_error(refused)
    assert "not empty" in err and "--overwrite" in err
    assert (out / "metrics.json").read_text() == before and (out / "errors.png").is_file()

    again = radar_ego(*args, "--no-figures", "--overwrite", "--out", str(out), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert sorted(p.name for p in out.iterdir()) == [
        "cycles.csv", "metrics.json", "notes.txt", "run.json",
    ]  # fmt: skip


def test_overwrite_keeps_the_policy_being_evaluated(tmp_path: Path) -> None:
    from radar_ego_env.evaluation.runtime.outdir import EVALUATE_OUTPUTS, prepare_out_dir

    out = tmp_path / "run"
    out.mkdir()
    (out / "model.zip").write_text("model")
    (out / "old.png").write_text("png")
    prepare_out_dir(out, overwrite=True, outputs=(*EVALUATE_OUTPUTS, "*.zip"),
                    keep=[out / "model.zip"])  # fmt: skip
    assert sorted(p.name for p in out.iterdir()) == ["model.zip"]


def test_out_policy_unit(tmp_path: Path) -> None:
    import doctest

    from radar_ego_env.evaluation.runtime import outdir, preflight
    from radar_ego_env.evaluation.runtime.outdir import TRAIN_OUTPUTS, prepare_out_dir

    for module in (outdir, preflight):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0
    created = prepare_out_dir(tmp_path / "a" / "b", overwrite=False)
    assert created.is_dir()
    (created / "eval").mkdir()
    (created / "eval" / "evaluations.npz").write_text("x")
    (created / "model.zip").write_text("x")
    assert prepare_out_dir(created, overwrite=False, resume=True) == created
    assert (created / "model.zip").exists()  # resume leaves everything
    prepare_out_dir(created, overwrite=True, outputs=TRAIN_OUTPUTS)
    assert list(created.iterdir()) == []
    (tmp_path / "f").write_text("")
    with pytest.raises(ValueError, match="cannot create"):
        prepare_out_dir(tmp_path / "f" / "sub", overwrite=False)


def test_plot_episodes_out_of_range_fails_before_any_episode(tmp_path: Path) -> None:
    run = radar_ego("evaluate", *HUGE, "--plot-episodes", "100000", cwd=tmp_path)
    assert "--plot-episodes" in one_line_error(run)
    run = radar_ego("evaluate", "--plot-episodes", "-1", cwd=tmp_path)
    assert ">= 0" in one_line_error(run)


def test_every_env_accepts_its_own_default_config() -> None:
    import gymnasium as gym

    import radar_ego_env  # noqa: F401
    from radar_ego_env.evaluation.runtime.preflight import base_default_config, validate_config

    ids = sorted(k for k in gym.registry if k.startswith("RadarEgo/"))
    assert ids
    for env_id in ids:
        defaults = base_default_config(env_id)
        assert "duration" in defaults or "observation" in defaults, env_id
        validate_config(env_id, defaults)  # no false alarm on any documented key
        with pytest.raises(ValueError, match="'observation' must be a JSON object"):
            validate_config(env_id, {"observation": "Kinematics"})


@pytest.mark.slow
def test_demo_rerun_replaces_its_own_files_but_refuses_other_files(tmp_path: Path) -> None:
    """The Quickstart's `radar-ego demo` stays re-runnable in its default directory."""
    out = tmp_path / "radar-ego-demo"
    first = radar_ego("demo", "--duration", "2", cwd=tmp_path)
    assert first.returncode == 0, first.stderr
    assert (out / "radar_view.gif").is_file()
    again = radar_ego("demo", "--duration", "2", "--no-animation", cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    assert f"replacing the previous demo in {out.name} (" in again.stdout
    assert "radar_view.gif" in again.stdout
    assert sorted(p.name for p in out.iterdir()) == ["estimate_vs_truth.png", "metrics.json"]
    (out / "notes.txt").write_text("mine")
    refused = radar_ego("demo", "--duration", "2", cwd=tmp_path)
    err = one_line_error(refused)
    assert "not empty" in err and "--overwrite" in err
    assert (out / "notes.txt").read_text() == "mine" and (out / "metrics.json").is_file()


def test_paper_rerun_leaves_no_stale_figures(tmp_path: Path) -> None:
    """`radar-ego paper --no-sweeps` after a run with sweeps: no old figures beside it."""
    out = tmp_path / "paper"
    out.mkdir()
    for name in ("fig6.png", "fig7.png", "sweeps.json", "table1.md"):
        (out / name).write_text("old")
    (out / "notes.txt").write_text("mine")  # not written by paper: never deleted
    run = radar_ego("paper", "--trials", "4", "--no-sweeps", "--no-progress",
                    "--out", str(out), cwd=tmp_path)  # fmt: skip
    assert run.returncode in (0, 1), run.stderr  # the verdicts are tests/evaluation's business
    assert "replacing the previous study in" in run.stdout and "fig6.png" in run.stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "notes.txt", "study.json", "table1.json", "table1.md",
    ]  # fmt: skip
    assert (out / "table1.md").read_text() != "old"
