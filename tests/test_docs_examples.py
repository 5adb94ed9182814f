"""Every ```python block of README.md and docs/*.md runs as shown (issues 14 and 22).

Each block is written to a script and run on its own in a fresh interpreter, in an empty
temporary directory, headless (no display, matplotlib's Agg backend), so a block that uses a
name it does not define, a file of the checkout, or starts worker processes without the
``if __name__ == "__main__":`` guard fails here. Bash blocks are not executed.

A block can be marked by an HTML comment on the line right above its fence (invisible in
the rendered page)::

    <!-- test: slow -->                  a long block: pytest -m slow (CI runs it)
    <!-- test: needs h5py pyarrow -->    skipped unless these modules import (an extra)
    <!-- test: slow, needs stable_baselines3 -->
    <!-- test: recording -->              loads a recording of the user's (a ROS bag, a
                                         nuScenes download): shown, not run; the loaders
                                         are tested on files the tests write in the layout
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
BLOCK = re.compile(r"^(?:<!--\s*test:\s*(?P<marks>[^>]*?)\s*-->\n)?```python\n(?P<code>.*?)^```",
                   flags=re.S | re.M)  # fmt: skip


def _blocks() -> list:
    params = []
    for page in PAGES:
        text = page.read_text(encoding="utf-8")
        for match in BLOCK.finditer(text):
            line = text[: match.start("code")].count("\n") + 1
            marks, needs = [], []
            for item in (match.group("marks") or "").split(","):
                words = item.split()
                if words[:1] == ["slow"]:
                    marks.append(pytest.mark.slow)
                elif words[:1] == ["needs"]:
                    needs += words[1:]
                elif words == ["recording"]:
                    marks.append(pytest.mark.skip(reason="needs a recording of the user's"))
                elif words:
                    raise ValueError(f"{page.name}:{line}: unknown test mark {item!r}")
            name = f"{page.relative_to(ROOT).as_posix()}:{line}"
            params.append(pytest.param(match.group("code"), needs, id=name, marks=marks))
    return params


BLOCKS = _blocks()


def test_readme_and_docs_have_python_blocks() -> None:
    readme = [p for p in BLOCKS if p.id.startswith("README.md")]
    assert len(readme) >= 2 and len(BLOCKS) > len(readme)


@pytest.mark.parametrize(("code", "needs"), BLOCKS)
def test_python_block_runs(code: str, needs: list[str], tmp_path: Path) -> None:
    missing = [name for name in needs if importlib.util.find_spec(name) is None]
    if missing:
        pytest.skip(f"needs {', '.join(missing)} (an optional extra)")
    script = tmp_path / "block.py"
    script.write_text(code, encoding="utf-8")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "SDL_VIDEODRIVER")}
    env["MPLBACKEND"] = "Agg"
    run = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=900)  # fmt: skip
    assert run.returncode == 0, f"block failed:\n{run.stderr[-4000:]}"
