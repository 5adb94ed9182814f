"""The sweep tests' shared helper: a sweep run in this process, counting its episodes."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.loop.rollout import RunSettings
from radar_ego_env.evaluation.sweep import run as sweep_module


def _counted_sweep(args: list[str], out: Path) -> dict[str, Any]:
    """Run ``radar-ego sweep ARGS --out OUT`` here; returns ``out``, the episode runs as
    ``(mode, seed, faults)`` in their order, and ``sweep.json``."""
    calls: list[tuple[str, int, Any]] = []
    original = sweep_module.run_episode

    def counting(settings: RunSettings, seed: int, mode: str) -> Any:
        calls.append((mode, seed, settings.faults))
        return original(settings, seed, mode)

    sweep_module.run_episode = counting
    try:
        assert main([*args, "--out", str(out)]) == 0
    finally:
        sweep_module.run_episode = original
    return {"out": out, "calls": calls, "json": json.loads((out / "sweep.json").read_text())}


@pytest.fixture(scope="session")
def counted_sweep() -> Callable[[list[str], Path], dict[str, Any]]:
    """:func:`_counted_sweep`, for module-scoped fixtures."""
    return _counted_sweep
