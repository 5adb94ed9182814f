"""The ``radar-ego`` command line: parsing, one-line errors, and the commands end to end."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import highway_env  # noqa: F401  (registers the base ids)
import numpy as np
import pytest

from radar_ego_env.cli import build_parser, main
from radar_ego_env.radar import RadarConfig

REPO = Path(__file__).resolve().parents[2]
SMALL = ["--duration", "3", "--config", '{"vehicles_count": 5}']


def _one_line_error(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    assert err.startswith("radar-ego")
    return err


def test_help_and_version_exit_zero(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for command in ("demo", "evaluate", "train", "paper"):
        assert command in out
    assert main(["--version"]) == 0
    assert main(["evaluate", "--help"]) == 0


def test_parser_defaults() -> None:
    args = build_parser().parse_args(["evaluate"])
    assert args.env == "RadarEgo/highway-fast-v0"
    assert args.policy == "controller"
    assert args.episodes == 10 and args.workers == 1 and args.seed == 0
    args = build_parser().parse_args(["train", "--algo", "dqn", "--timesteps", "7"])
    assert args.algo == "dqn" and args.timesteps == 7


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["evaluate", "--env", "no-such-env-v0", "--episodes", "1"], "unknown environment id"),
        (["evaluate", "--policy", "/no/such/model.zip", "--episodes", "1"], "model file not found"),
        (["evaluate", "--policy", "kamikaze", "--episodes", "1"], "unknown policy"),
        (["evaluate", "--episodes", "0"], "positive"),
        (["evaluate", "--workers", "-2"], "positive"),
        (["evaluate", "--episodes", "two"], "positive integer"),
        (["evaluate", "--config", "{not json"], "invalid JSON"),
        (["evaluate", "--config", "[1, 2]"], "JSON object"),
        (["evaluate", "--duration", "-1"], "positive"),
        (["train", "--timesteps", "0"], "positive"),
        (["train", "--algo", "a2c"], "invalid choice"),
        (["train", "--env", "RadarEgo/nope-v0", "--timesteps", "5"], "unknown environment id"),
        (["demo", "--env", "nope-v0"], "unknown environment id"),
        (["fly"], "invalid choice"),
        ([], "required"),
    ],
)
def test_bad_input_gives_one_line_and_status_2(
    argv: list[str], fragment: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert fragment in _one_line_error(capsys)


def test_bad_estimator_setting_is_one_line(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    argv = ["evaluate", "--episodes", "1", "--estimator", '{"dof": 7}', "--out", str(tmp_path)]
    assert main([*argv, *SMALL, "--no-progress"]) == 2
    _one_line_error(capsys)


def test_module_entry_point_error_has_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "radar_ego_env", "evaluate", "--episodes", "-3"],
        capture_output=True, text=True, cwd=REPO, timeout=120,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "PYTHONDONTWRITEBYTECODE": "1"},
    )  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1


def test_paper_subcommand_is_wired(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--help"]) == 0
    assert "--trials" in capsys.readouterr().out
    assert main(["paper", "--bogus"]) == 2
    _one_line_error(capsys)


def test_paper_options_are_declared_in_the_parser() -> None:
    args = build_parser().parse_args(["paper"])
    assert (args.trials, args.seed, args.workers, args.out) == (
        10_000,
        0,
        1,
        Path("radar-ego-paper"),
    )
    assert (args.no_sweeps, args.sweep_cycles, args.confidence) == (False, None, None)
    args = build_parser().parse_args(["paper", "--trials", "40", "--no-sweeps", "--workers", "2"])
    assert (args.trials, args.no_sweeps, args.workers) == (40, True, 2)


@pytest.mark.parametrize(
    "argv",
    [
        ["--trials", "0"],
        ["--trials", "ten"],
        ["--workers", "0"],
        ["--sweep-cycles", "-5"],
        ["--confidence", "1"],
        ["--out", "FILE"],
    ],
)
def test_paper_bad_input_exits_2_before_any_work(
    argv: list[str], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("")
    argv = [str(a_file) if a == "FILE" else a for a in argv]
    assert main(["paper", *argv, "--no-progress"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""  # errors go to stderr, nothing ran
    assert captured.err.startswith("radar-ego paper: error: ")
    assert len(captured.err.strip().splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_paper_module_entry_point_is_the_same_program(tmp_path: Path) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "radar_ego_env", "paper", "--trials", "0"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "PYTHONDONTWRITEBYTECODE": "1"},
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip() == (
        "radar-ego paper: error: argument --trials: must be a positive integer, got 0"
    )


def _idle_return_on_base_env(seed: int, config: dict) -> tuple[float, int]:
    """Reference: the base highway-env env driven with IDLE, summed reward and steps."""
    env = gym.make("highway-fast-v0", config=config)
    env.reset(seed=seed)
    idle = env.unwrapped.action_type.actions_indexes["IDLE"]
    total, steps, done = 0.0, 0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(idle)
        total += float(reward)
        steps += 1
        done = terminated or truncated
    env.close()
    return total, steps


def test_evaluate_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval"
    argv = ["evaluate", "--policy", "idle", "--episodes", "2", "--seed", "3", "--out", str(out)]
    assert main([*argv, *SMALL, "--no-progress"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    # issue 19: one overall verdict and the per-episode outcomes beside the arms
    assert set(metrics) == {"truth", "radar", "delta", "verdict", "episodes"}
    for key in ("episode_return", "collision_rate", "mean_speed"):
        assert key in metrics["truth"] and key in metrics["radar"]
    for key in ("yaw_rate_rmse", "vx_rmse", "vy_rmse", "nees", "stationary_precision",
                "stationary_recall", "drift_percent"):  # fmt: skip
        assert isinstance(metrics["radar"][key], float), key
    for name in ("trajectory.png", "errors.png", "label_confusion.png", "cycles.csv"):
        assert (out / name).stat().st_size > 0

    # The truth run is the base env under the same seed: compare with a direct rollout.
    seeds = json.loads((out / "run.json").read_text())["seeds"]
    config = {"duration": 3.0, "vehicles_count": 5}
    reference = [_idle_return_on_base_env(s, config) for s in seeds]
    assert metrics["truth"]["episode_return"] == pytest.approx(np.mean([r for r, _ in reference]))
    # IDLE ignores the observation and the radar has its own generator: same traffic, same return.
    assert metrics["radar"]["episode_return"] == pytest.approx(metrics["truth"]["episode_return"])

    # Every radar cycle is a row: 1 at reset (all radars) + every tick of the radars' own
    # clocks (the default timing "async": radar j at phase_j + n / rate_j > 0, n >= 0,
    # radars due at the same instant in one cycle), written out here; highway-fast-v0's
    # step is 1 s.
    clock = RadarConfig()

    def cycles_in(seconds: float) -> int:
        ticks = set()
        for rate, phase in zip(clock.cycle_rates, clock.cycle_phases, strict=True):
            n = 0 if phase > 0 else 1
            while phase + n / rate <= seconds + 1e-9:
                ticks.add(round(phase + n / rate, 9))
                n += 1
        return 1 + len(ticks)

    rows = list(csv.DictReader((out / "cycles.csv").open()))
    assert len(rows) == sum(cycles_in(steps * 1.0) for _, steps in reference)
    assert metrics["radar"]["cycles"] == len(rows)

    # Pooled metrics recomputed by hand from the per-cycle CSV.
    valid = np.array([r["valid"] == "1" for r in rows])
    for name in ("yaw_rate", "vx", "vy"):
        est = np.array([float(r[f"estimate_{name}"]) for r in rows])[valid]
        tru = np.array([float(r[f"truth_{name}"]) for r in rows])[valid]
        expected = np.sqrt(np.mean((est - tru) ** 2))
        assert metrics["radar"][f"{name}_rmse"] == pytest.approx(expected, rel=1e-5)
    tp, fp, fn = (sum(int(r[k]) for r in rows) for k in ("true_positive", "false_positive",
                                                           "false_negative"))  # fmt: skip
    assert metrics["radar"]["stationary_precision"] == pytest.approx(tp / (tp + fp))
    assert metrics["radar"]["stationary_recall"] == pytest.approx(tp / (tp + fn))
    nees_values = np.array([float(r["nees"]) for r in rows])[valid]
    assert metrics["radar"]["nees"] == pytest.approx(np.nanmean(nees_values), rel=1e-4)
    assert "episode_return" in capsys.readouterr().out


@pytest.mark.slow
def test_demo_with_no_arguments(tmp_path: Path) -> None:
    """The Quickstart command: a fresh process, headless, defaults for everything."""
    proc = subprocess.run(
        [sys.executable, "-m", "radar_ego_env", "demo"],
        capture_output=True, text=True, cwd=tmp_path, timeout=300,
        env={"PYTHONPATH": str(REPO), "PATH": "/usr/bin:/bin", "HOME": str(tmp_path),
             "PYTHONDONTWRITEBYTECODE": "1"},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = tmp_path / "radar-ego-demo"
    metrics = json.loads((out / "metrics.json").read_text())
    for word in ("yaw_rate", "vx", "vy", "NEES", "precision", "recall", "time per cycle"):
        assert word in proc.stdout
    import imageio.v2 as imageio

    frames = imageio.mimread(out / "radar_view.gif")
    # One frame after reset and after every step (the demo runs one sub-step per policy
    # step), each showing several unsynchronised radar cycles ...
    assert len(frames) == metrics["mean_steps"] + 1 > 10
    assert metrics["cycles"] > 3 * len(frames)
    # ... and they show a scene, not a blank (all-black) surface.
    assert all(np.asarray(frame, float).std() > 5.0 for frame in frames)
    assert (out / "estimate_vs_truth.png").stat().st_size > 10_000
    assert 0.9 < metrics["stationary_precision"] <= 1.0


def test_demo_mp4_without_ffmpeg_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        argv = ["demo", "--format", "mp4", "--duration", "1", "--out", str(tmp_path)]
        assert main(argv) == 2
        assert "mp4" in _one_line_error(capsys).lower()
    else:
        pytest.skip("imageio-ffmpeg is installed: MP4 works")
