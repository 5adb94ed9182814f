"""``radar-ego sweep``: grid, common random numbers, files, resume after Ctrl-C, bad input."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any

import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.loop.rollout import RunSettings, episode_seeds
from radar_ego_env.evaluation.sweep.run import parse_vary, plan_sweep, sweep_points

ENV = "highway-fast-v0"
ARGS = [
    "sweep", "--env", ENV, "--policy", "controller", "--duration", "3", "--episodes", "2",
    "--vary", "faults.mount_yaw_error=0,0.1", "--seed", "5", "--no-progress",
]  # fmt: skip
BASE = RunSettings(f"RadarEgo/{ENV}", policy="controller", config={"duration": 3})


def _without_timing(sweep: dict[str, Any]) -> dict[str, Any]:
    """``sweep.json`` without wall-clock numbers (they differ between any two runs)."""
    data = json.loads(json.dumps(sweep))
    for point in data["points"]:
        for run in ("truth", "radar"):
            point[run].pop("seconds_per_cycle", None)
    return data


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory, counted_sweep) -> dict[str, Any]:
    """One complete 2-point sweep, in this process, counting the episodes it runs."""
    return counted_sweep(ARGS, tmp_path_factory.mktemp("sweep") / "full")


def test_parse_vary_values_are_json_else_strings() -> None:
    assert parse_vary("radar.sigma_velocity=0.1,1").values == (0.1, 1)
    assert parse_vary("estimator.solver=lsq,odr").values == ("lsq", "odr")
    assert parse_vary("radar.occlusion=true,false").values == (True, False)
    assert parse_vary("faults.dropout_sensors=[],[0, 1]").values == ([], [0, 1])
    for bad in ("radar.sigma_velocity", "=1,2", "radar.fov=", "radar.fov=1,,2", "radar.fov=1,1"):
        with pytest.raises(ValueError, match="--vary"):
            parse_vary(bad)


def test_grid_is_the_cartesian_product_with_the_same_seeds_everywhere() -> None:
    varies = [parse_vary("radar.sigma_velocity=0.1,1"), parse_vary("estimator.solver=lsq,odr")]
    points = sweep_points(BASE, varies)
    assert [p.values for p in points] == [
        {"radar.sigma_velocity": a, "estimator.solver": b} for a in (0.1, 1) for b in ("lsq", "odr")
    ]
    assert points[3].settings.radar == {"sigma_velocity": 1}
    assert points[3].settings.estimator == {"solver": "odr"}
    assert points[0].settings.config == BASE.config  # untouched base


def test_truth_runs_once_unless_config_varies(tmp_path: Path) -> None:
    seeds = episode_seeds(5, 3)
    radar_only = [parse_vary("radar.sigma_velocity=0.1,0.5,1")]
    plan = plan_sweep(sweep_points(BASE, radar_only), radar_only, 3, 5, tmp_path)
    truth = [t for t in plan.tasks if t[2] == "truth"]
    radar = [t for t in plan.tasks if t[2] == "radar"]
    assert plan.truth_shared and [t[1] for t in truth] == seeds
    assert [t[1] for t in radar] == seeds * 3  # common random numbers
    with_config = [parse_vary("config.vehicles_count=5,10"), *radar_only]
    plan = plan_sweep(sweep_points(BASE, with_config), with_config, 3, 5, tmp_path)
    truth = [t for t in plan.tasks if t[2] == "truth"]
    assert not plan.truth_shared
    assert sorted(t[0].config["vehicles_count"] for t in truth) == [5] * 3 + [10] * 3
    assert len(plan.tasks) == 6 + 6 * 3


def test_sweep_files_and_common_random_numbers(uninterrupted: dict[str, Any]) -> None:
    out, data = uninterrupted["out"], uninterrupted["json"]
    seeds = episode_seeds(5, 2)
    # the truth ran once (2 episodes) for both points, the radar once per point and seed
    modes = [(mode, seed) for mode, seed, _ in uninterrupted["calls"]]
    assert sorted(m for m in modes if m[0] == "truth") == sorted(("truth", s) for s in seeds)
    assert len([m for m in modes if m[0] == "radar"]) == 4
    assert data["status"] == "complete" and data["partial"] is False
    assert data["truth_shared"] is True and data["seeds"] == seeds
    first, second = data["points"]
    assert first["values"] == {"faults.mount_yaw_error": 0}
    assert second["settings"]["faults"] == {"mount_yaw_error": 0.1}
    assert first["truth"] == second["truth"]
    # generic metrics: the driving ones get a paired delta, the radar ones a CI
    for name in ("episode_return", "collision_rate", "mean_speed"):
        delta = first["delta"][name]
        assert set(delta) >= {"mean", "ci95", "significant", "relative"}
    ci = second["ci95"]["radar"]["vy_rmse"]
    assert ci["ci95"][0] <= ci["mean"] <= ci["ci95"][1] and ci["n"] == 2
    # a 0.1 rad mounting error rotates the estimated velocity: the lateral error grows
    assert second["radar"]["vy_rmse"] > 5 * first["radar"]["vy_rmse"]
    assert len(list((out / "points").glob("p*.json"))) == 2
    with (out / "sweep.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert {r["faults.mount_yaw_error"] for r in rows} == {"0", "0.1"}
    vy = [r for r in rows if r["metric"] == "vy_rmse" and r["point"] == "1"]
    assert float(vy[0]["radar_mean"]) == pytest.approx(ci["mean"])
    assert (out / "sweep.png").stat().st_size > 10_000


_INTERRUPT_AFTER_FIRST_POINT = textwrap.dedent(
    """
    import os, signal, sys
    from radar_ego_env.evaluation.sweep import run as sweep

    signal.signal(signal.SIGINT, signal.default_int_handler)  # even if started ignoring it

    original = sweep._write_json

    def write_then_interrupt(path, data):
        original(path, data)
        if path.name == "sweep.json" and data["status"] == "running":
            os.kill(os.getpid(), signal.SIGINT)  # a real Ctrl-C after the first point

    sweep._write_json = write_then_interrupt
    from radar_ego_env.cli import main
    sys.exit(main(sys.argv[1:]))
    """
)


@pytest.mark.slow
def test_ctrl_c_leaves_a_partial_sweep_and_a_rerun_resumes(
    uninterrupted: dict[str, Any], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "resumed"
    proc = subprocess.run(
        [sys.executable, "-c", _INTERRUPT_AFTER_FIRST_POINT, *ARGS, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 130, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "interrupted after 1 of 2 points" in proc.stderr
    partial = json.loads((out / "sweep.json").read_text())
    assert partial["status"] == "partial" and partial["partial"] is True
    assert [p["index"] for p in partial["points"]] == [0]
    # re-run the same command (with a pool of 2 workers): the finished point is skipped
    assert main([*ARGS, "--out", str(out), "--workers", "2"]) == 0
    printed = capsys.readouterr().out
    assert "resuming: 1 of 2 points" in printed
    resumed = json.loads((out / "sweep.json").read_text())
    assert _without_timing(resumed) == _without_timing(uninterrupted["json"])
    # a complete sweep re-run does nothing new; --overwrite starts afresh
    assert main([*ARGS, "--out", str(out)]) == 0
    assert "resuming: 2 of 2 points" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("vary", "message"),
    [
        ("radio.sigma_velocity=1,2", "must start with one of config., radar., faults."),
        ("radar.sigma_vel=1,2", "valid radar keys: mounts, fov,"),
        ("faults.mount_yaw=0,1", "valid faults keys:"),
        ("config.vehicle_count=1,2", "valid config keys:"),
        ("radar.detection_probability=0.5,2", "radar.detection_probability=2: radar config"),
        ("estimator.solver=lsq,newton", 'estimator.solver="newton": estimator'),
    ],
)
def test_bad_input_is_one_line_exit_2_before_any_work(
    vary: str, message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "never"
    args = ["sweep", "--env", ENV, "--duration", "3", "--vary", vary, "--out", str(out)]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and message in err, err
    assert not out.exists()


def test_non_empty_out_without_a_sweep_is_refused(tmp_path: Path, capsys: Any) -> None:
    (tmp_path / "other.txt").write_text("not a sweep")
    assert main([*ARGS, "--out", str(tmp_path)]) == 2
    assert "pass --overwrite" in capsys.readouterr().err
