"""Every example runs as a script (in its small mode) and writes what it promises."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
EXAMPLES = REPO / "examples"


def _run(name: str, out: Path) -> subprocess.CompletedProcess[str]:
    env = {
        **os.environ,
        "RADAR_EGO_EXAMPLE_SMALL": "1",
        "PYTHONPATH": str(REPO),
        "PYTHONDONTWRITEBYTECODE": "1",  # nothing written into the checkout
    }
    return subprocess.run(
        [sys.executable, str(EXAMPLES / name), str(out)],
        capture_output=True,
        text=True,
        cwd=out.parent,
        env=env,
        timeout=300,
    )


def test_every_example_is_tested() -> None:
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(EXPECTED)


EXPECTED = {
    "quickstart.py": ["metrics.json", "estimate_vs_truth.png"],
    "evaluate_controller.py": ["metrics.json", "cycles.csv", "trajectory.png", "errors.png"],
    "train_ppo.py": ["model.zip", "training.json", "evaluation/metrics.json"],
    "reproduce_paper.py": ["table1.md"],
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_example_runs(name: str, tmp_path: Path) -> None:
    out = tmp_path / "out"
    proc = _run(name, out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr
    for relative in EXPECTED[name]:
        assert (out / relative).is_file(), relative
    metrics = out / "metrics.json"
    if name == "evaluate_controller.py":
        keys = {"truth", "radar", "delta", "verdict", "episodes"}  # issue 19: verdict, episodes
        assert set(json.loads(metrics.read_text())) == keys
