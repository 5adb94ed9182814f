"""The Python examples of docs/datasets.md run as shown (those that need no data set).

Each block runs on its own in a fresh interpreter in an empty directory; a block that
loads a recording of the user's (RadarScenes, a bag, nuScenes: not on the test machines)
is skipped; the loaders themselves are tested on files the tests write.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "datasets.md"
BLOCKS = [
    b
    for b in re.findall(r"^```python\n(.*?)^```", DOC.read_text(), flags=re.S | re.M)
    if not re.search(r"load_(radarscenes|rosbag|nuscenes|recording)\(", b)
]


def test_the_calibration_and_covariance_examples_are_there() -> None:
    text = "\n".join(BLOCKS)
    assert "calibrate_mounts" in text and "fit_covariance_model" in text


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_datasets_doc_block_runs(index: int, tmp_path: Path) -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "SDL_VIDEODRIVER")}
    env["MPLBACKEND"] = "Agg"
    run = subprocess.run([sys.executable, "-c", BLOCKS[index]], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=300)  # fmt: skip
    assert run.returncode == 0, f"docs/datasets.md python block {index} failed:\n{run.stderr}"
