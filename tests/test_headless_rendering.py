"""Rendering on a headless machine (issue 14): no alarming SDL line, blank frames reported.

Subprocesses with the user's environment minus ``XDG_RUNTIME_DIR`` (as on a server), and
with ``SDL_VIDEODRIVER=dummy`` (which makes highway-env skip drawing the scene).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

RENDER = """
import os, stat, gymnasium as gym, radar_ego_env
env = gym.make("RadarEgo/highway-fast-v0", render_mode="rgb_array",
               config={"duration": 2, "vehicles_count": 5})
env.reset(seed=0)
frame = env.render()
env.step(env.action_space.sample())
frame = env.render()
runtime = os.environ["XDG_RUNTIME_DIR"]
print(frame.shape, oct(stat.S_IMODE(os.stat(runtime).st_mode)))
"""


def _env(**changes: str | None) -> dict[str, str]:
    env = dict(os.environ)
    for key, value in changes.items():
        env.pop(key, None)
        if value is not None:
            env[key] = value
    return env


def _command(*args: str) -> list[str]:
    script = Path(sys.executable).with_name("radar-ego")
    prefix = [str(script)] if script.exists() else [sys.executable, "-m", "radar_ego_env"]
    return [*prefix, *args]


def test_env_render_without_xdg_runtime_dir_is_quiet(tmp_path: Path) -> None:
    env = _env(XDG_RUNTIME_DIR=None, SDL_VIDEODRIVER=None)
    run = subprocess.run([sys.executable, "-c", RENDER], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=120)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "XDG_RUNTIME_DIR" not in run.stderr
    assert run.stdout.split() == ["(150,", "600,", "3)", "0o700"]


@pytest.mark.slow
def test_demo_headless_is_quiet_and_dummy_driver_warns_once(tmp_path: Path) -> None:
    args = ["demo", "--duration", "1", "--config", '{"vehicles_count": 5}']
    plain = subprocess.run(_command(*args, "--out", "plain"), capture_output=True, text=True,
                           cwd=tmp_path, env=_env(XDG_RUNTIME_DIR=None, SDL_VIDEODRIVER=None),
                           timeout=180)  # fmt: skip
    assert plain.returncode == 0, plain.stderr
    assert "XDG_RUNTIME_DIR" not in plain.stderr and "blank" not in plain.stderr
    dummy = subprocess.run(_command(*args, "--out", "dummy"), capture_output=True, text=True,
                           cwd=tmp_path, env=_env(XDG_RUNTIME_DIR=None, SDL_VIDEODRIVER="dummy"),
                           timeout=180)  # fmt: skip
    assert dummy.returncode == 0, dummy.stderr
    warnings = [line for line in dummy.stderr.splitlines() if "blank" in line]
    assert len(warnings) == 1, dummy.stderr
    assert warnings[0].startswith("radar-ego: warning:")
    assert "unset it" in warnings[0] and "SDL_VIDEODRIVER" in warnings[0]
    assert (tmp_path / "dummy" / "radar_view.gif").is_file()  # still written, but reported


def test_is_blank_frame() -> None:
    import gymnasium as gym

    import radar_ego_env  # noqa: F401
    from radar_ego_env.evaluation.demo import is_blank_frame

    env = gym.make("RadarEgo/highway-fast-v0", render_mode="rgb_array",
                   config={"duration": 2, "vehicles_count": 5})  # fmt: skip
    env.reset(seed=0)
    frame = env.render()
    env.close()
    if os.environ.get("SDL_VIDEODRIVER") != "dummy":
        assert not is_blank_frame(frame)
    assert is_blank_frame(np.full((20, 30, 3), 100, np.uint8))  # one colour
    black = np.zeros((100, 100, 3), np.uint8)
    black[::20, :] = (80, 140, 230)  # the overlays drawn on an undrawn scene
    assert is_blank_frame(black)
    half = black.copy()
    half[:50] = 100
    assert not is_blank_frame(half)
