"""The package builds as an sdist and a wheel (``python -m build``) that pass ``twine check``.

Built from a copy of the project files in a temporary directory, so the checkout is not
touched. With setuptools >= 77 installed the build runs without isolation (no download).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tarfile
import zipfile
from importlib import metadata
from pathlib import Path

import pytest

pytest.importorskip("build")
pytest.importorskip("twine")

ROOT = Path(__file__).resolve().parents[1]


def _setuptools_major() -> int:
    try:
        return int(metadata.version("setuptools").split(".")[0])
    except (metadata.PackageNotFoundError, ValueError):
        return 0


@pytest.mark.slow
def test_sdist_and_wheel_build_and_pass_twine_check(tmp_path: Path) -> None:
    project = tmp_path / "project"
    project.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, project / name)
    shutil.copytree(ROOT / "radar_ego_env", project / "radar_ego_env",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))  # fmt: skip
    isolation = ["--no-isolation"] if _setuptools_major() >= 77 else []
    dist = tmp_path / "dist"
    build = subprocess.run(
        [sys.executable, "-m", "build", *isolation, "--outdir", str(dist), str(project)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    (wheel,) = dist.glob("*.whl")
    (sdist,) = dist.glob("*.tar.gz")
    check = subprocess.run(
        [sys.executable, "-m", "twine", "check", "--strict", str(wheel), str(sdist)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert check.returncode == 0, check.stdout + check.stderr
    assert check.stdout.count("PASSED") == 2

    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        info = next(n for n in names if n.endswith(".dist-info/METADATA"))
        meta = archive.read(info).decode()
        entry_points = archive.read(info.replace("METADATA", "entry_points.txt")).decode()
    assert "radar_ego_env/py.typed" in names
    assert "radar_ego_env/evaluation/runtime/outdir.py" in names
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    assert "License-Expression: MIT" in meta and "Requires-Dist: highway-env" in meta
    assert "radar-ego = radar_ego_env.cli:main" in entry_points
    with tarfile.open(sdist) as archive:
        members = {Path(*Path(m).parts[1:]).as_posix() for m in archive.getnames()}
    assert {"LICENSE", "README.md", "pyproject.toml", "radar_ego_env/py.typed"} <= members
