"""The CLI package: exact options, "did you mean", the run setup before --out, the demo's files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import COMMANDS, build_parser, main


def _one_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1, err
    return err


def test_one_module_per_command() -> None:
    commands = {"demo", "evaluate", "sweep", "train", "paper", "replay", "sample-recording"}
    assert set(COMMANDS) == commands
    for name, module in COMMANDS.items():
        assert module.__name__ == f"radar_ego_env.cli.{name.replace('-', '_')}"
        assert callable(module.add_parser) and callable(module.run)


@pytest.mark.parametrize(
    "argv",
    [
        ["evaluate", "--episode", "1"],
        ["sweep", "--vary", "radar.sigma_velocity=1,2", "--work", "2"],
        ["train", "--timestep", "5"],
    ],
)
def test_options_are_not_matched_by_prefix(
    argv: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert "unrecognized arguments" in _one_line(capsys)


def test_a_mistyped_command_gets_did_you_mean(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evalute", "--episodes", "1"]) == 2
    assert "did you mean 'evaluate'?" in _one_line(capsys)
    assert main(["xyzzy"]) == 2
    assert "did you mean" not in _one_line(capsys)


def test_parser_takes_the_new_options() -> None:
    args = build_parser().parse_args(["train", "--resume", "--out", "o"])
    assert args.resume and args.out == Path("o")


def test_ray_address_auto_without_a_cluster_fails_before_out(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    pytest.importorskip("ray")
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    out = tmp_path / "o"
    for command in (["evaluate"], ["sweep", "--vary", "radar.sigma_velocity=1,2"]):
        argv = [*command, "--backend", "ray", "--ray-address", "auto", "--out", str(out)]
        assert main(argv) == 2
        assert "no running Ray cluster" in _one_line(capsys)
        assert not out.exists()


def test_sweep_with_the_pilot_runs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The pilot needs ContinuousAction: the sweep configures the env for it, as evaluate."""
    out = tmp_path / "s"
    argv = ["sweep", "--env", "RadarEgo/highway-fast-v0", "--policy", "pilot",
            "--vary", "faults.mount_yaw_error=0,0.08", "--episodes", "2", "--out", str(out),
            "--duration", "2", "--max-steps", "2", "--no-progress", "--no-figures"]  # fmt: skip
    assert main(argv) == 0, capsys.readouterr().err
    data = json.loads((out / "sweep.json").read_text())
    assert data["status"] == "complete" and data["points_done"] == 2
    for point in data["points"]:
        assert point["settings"]["config"]["action"]["type"] == "ContinuousAction"
    # the same folder, another sweep: refused before any work, nothing changed
    before = (out / "sweep.json").read_text()
    assert main([*argv, "--episodes", "3"]) == 2  # the last --episodes counts
    err = _one_line(capsys)
    assert "holds a sweep with other settings (episodes)" in err and "--overwrite" in err
    assert (out / "sweep.json").read_text() == before


def test_demo_animation_is_never_left_partial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import imageio.v2 as imageio

    from radar_ego_env.evaluation import demo

    frames = [np.full((8, 8, 3), 80 * k, dtype=np.uint8) for k in range(3)]

    def interrupted(path: Path, *args: object, **kwargs: object) -> None:
        Path(path).write_bytes(b"GIF89a half")  # what an encoder leaves when stopped
        raise KeyboardInterrupt

    target = tmp_path / "radar_view.gif"
    target.write_bytes(b"the previous demo")
    monkeypatch.setattr(imageio, "mimsave", interrupted)
    with pytest.raises(KeyboardInterrupt):
        demo._write_animation(frames, target, fps=5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["radar_view.gif"]
    assert target.read_bytes() == b"the previous demo"  # untouched, no partial file
    monkeypatch.undo()
    demo._write_animation(frames, target, fps=5)
    assert len(imageio.mimread(target)) == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == ["radar_view.gif"]
