"""The one interruption type of every run: :class:`RunInterrupted`.

Ctrl-C during ``evaluate``, ``sweep``, the paper study, the runner's tasks or the store's
runs raises :class:`RunInterrupted`, a :class:`KeyboardInterrupt` (so ``except
KeyboardInterrupt`` still catches it) that says what finished and where it is:

* ``done`` / ``total`` in ``unit`` (``"episodes"``, ``"points"``, ``"trials"``, ``"runs"``,
  ``"tasks"``, ``"steps"``);
* ``results``: the finished results by task index (the runner and the store);
* ``result``: the summary of what finished (``evaluate``: an
  :class:`~radar_ego_env.evaluation.loop.closed_loop.EvaluationResult`, marked partial);
* ``paths``: the files written before raising, by name;
* ``resumed``: how many of ``results`` were loaded from the run's store.

The message is ``"interrupted after {done} of {total} {unit}"``; every command resumes an
interrupted run from its ``--out`` (:mod:`~radar_ego_env.evaluation.runtime.progress_store`).

Example:
    >>> err = RunInterrupted(done=3, total=10, unit="episodes")
    >>> str(err), isinstance(err, KeyboardInterrupt)
    ('interrupted after 3 of 10 episodes', True)
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

__all__ = ["RunInterrupted"]


class RunInterrupted(KeyboardInterrupt):
    """Ctrl-C during a run, after what finished was kept (see the module docstring)."""

    def __init__(
        self,
        done: int,
        total: int,
        unit: str,
        *,
        results: Mapping[int, Any] | None = None,
        result: Any = None,
        paths: Mapping[str, Path] | None = None,
        resumed: int = 0,
    ) -> None:
        super().__init__(f"interrupted after {done} of {total} {unit}")
        self.done = int(done)
        self.total = int(total)
        self.unit = unit
        self.results: dict[int, Any] = dict(results or {})
        self.result = result
        self.paths: dict[str, Path] = dict(paths or {})
        self.resumed = int(resumed)
