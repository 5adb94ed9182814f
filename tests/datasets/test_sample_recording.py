"""``radar-ego sample-recording`` writes a recording that ``replay`` reads in both layouts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.cli import main
from radar_ego_env.datasets import load_radarscenes, load_table
from radar_ego_env.datasets.sample import RADARSCENES_MOUNTS, write_sample_recording


def test_both_layouts_hold_the_same_drive(tmp_path: Path) -> None:
    paths = write_sample_recording(tmp_path, duration=3.0)
    scenes = load_radarscenes(paths["radarscenes"])
    table = load_table(paths["detections"], paths["mounts"], paths["reference"])
    assert len(scenes.cycles) == len(table.cycles) > 3 * 4 * 13 - 8  # four radars, 13-14 Hz
    expected = np.array([RADARSCENES_MOUNTS[s] for s in sorted(RADARSCENES_MOUNTS)])
    np.testing.assert_allclose(scenes.mounts, expected, atol=1e-6)
    np.testing.assert_allclose(table.mounts, expected, atol=1e-6)
    first_scene, first_table = scenes.cycles[0], table.cycles[0]
    np.testing.assert_allclose(first_scene.azimuth, first_table.azimuth, atol=1e-6)


def test_cli_writes_the_sample_and_prints_the_replay_command(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "sample"
    assert main(["sample-recording", "--out", str(out), "--duration", "4"]) == 0
    printed = capsys.readouterr().out
    commands = [line.split()[1:] for line in printed.splitlines() if "--calibrate" in line]
    assert len(commands) == 1 and commands[0][0] == "replay"
    command = commands[0]
    assert main([*command, "--no-progress", "--no-figures"]) == 0
    assert (out / "replay-radarscenes" / "metrics.json").is_file()
    # a second run refuses to replace the sample unless told to
    assert main(["sample-recording", "--out", str(out)]) == 2
    assert "--overwrite" in capsys.readouterr().err
