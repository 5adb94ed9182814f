"""Finished episodes of ``radar-ego evaluate`` on disk, so that an interrupted run resumes.

While :func:`~radar_ego_env.evaluation.evaluate` runs with a store, every run (one episode,
truth or radar) is saved the moment it finishes, as ``OUT/progress/<seed>-<mode>.npz``
(written to a temporary name, then renamed, so a Ctrl-C never leaves half a file), beside
``OUT/progress/settings.json`` (the :class:`~radar_ego_env.evaluation.loop.rollout.RunSettings`
of the run). A re-run with the same settings loads the finished runs and skips them; the
results are the same as an uninterrupted run, because each episode carries its own seed
(the first ``k`` per-episode seeds of a master seed do not depend on ``--episodes``). The
command removes the directory once the run is complete.

Example:
    >>> import tempfile
    >>> from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings
    >>> settings = RunSettings("RadarEgo/highway-fast-v0", policy="idle")
    >>> store = ProgressStore(tempfile.mkdtemp(), settings)
    >>> store.save(EpisodeRecord(seed=7, mode="truth", episode_return=1.5))
    >>> store.load()[(7, "truth")].episode_return
    1.5
    >>> ProgressStore(store.root.parent, RunSettings("RadarEgo/highway-v0")).matches()
    False
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings
from radar_ego_env.evaluation.runtime.runner import iter_tasks

__all__ = ["PROGRESS_DIR", "ProgressStore", "RunsInterrupted", "run_resumable"]

PROGRESS_DIR = "progress"
"""Name of the store's directory inside ``--out``."""

_SETTINGS = "settings.json"


def _canonical(settings: RunSettings) -> Any:
    """The settings as plain JSON (tuples -> lists), for comparison with a stored run."""
    return json.loads(json.dumps(asdict(settings), sort_keys=True))


class ProgressStore:
    """The finished runs of one evaluation in ``out/progress/``.

    Args:
        out: the ``--out`` directory.
        settings: the run's settings; a store holding other settings does not match.
    """

    def __init__(self, out: str | Path, settings: RunSettings) -> None:
        self.root = Path(out) / PROGRESS_DIR
        self.settings = settings

    def exists(self) -> bool:
        """Whether ``out`` holds a store (of any settings)."""
        return (self.root / _SETTINGS).is_file()

    def matches(self) -> bool:
        """Whether ``out`` holds a store of exactly these settings."""
        try:
            stored = json.loads((self.root / _SETTINGS).read_text())
        except (OSError, ValueError):
            return False
        return stored == _canonical(self.settings)

    def start(self) -> None:
        """Create the store (keeping the runs of a matching one)."""
        self.root.mkdir(parents=True, exist_ok=True)
        text = json.dumps(_canonical(self.settings), indent=2, sort_keys=True) + "\n"
        self._write(self.root / _SETTINGS, lambda path: path.write_text(text))

    def save(self, record: EpisodeRecord) -> None:
        """Save one finished run (atomically)."""
        if not self.exists():
            self.start()
        arrays = {}
        for f in fields(record):
            value = getattr(record, f.name)
            if isinstance(value, dict):  # e.g. the control metrics: JSON, no pickles
                arrays[f.name + JSON_SUFFIX] = np.asarray(json.dumps(value))
            else:
                arrays[f.name] = np.asarray(value)
        target = self.root / f"{record.seed}-{record.mode}.npz"

        def write(path: Path) -> None:
            with path.open("wb") as handle:
                np.savez(handle, **arrays)

        self._write(target, write)

    def load(self) -> dict[tuple[int, str], EpisodeRecord]:
        """The finished runs by ``(seed, mode)`` (empty if the settings do not match)."""
        if not self.matches():
            return {}
        records: dict[tuple[int, str], EpisodeRecord] = {}
        for path in sorted(self.root.glob("*.npz")):
            try:
                with np.load(path, allow_pickle=False) as data:
                    values = {
                        f.name: json.loads(str(data[f.name + JSON_SUFFIX]))
                        if f.name + JSON_SUFFIX in data
                        else _value(data[f.name])
                        for f in fields(EpisodeRecord)
                    }
                record = EpisodeRecord(**values)
            except (OSError, ValueError, KeyError, TypeError):
                continue  # unreadable or from another version: that run is simply redone
            records[(record.seed, record.mode)] = record
        return records

    def clear(self) -> None:
        """Remove the store (the run is complete)."""
        shutil.rmtree(self.root, ignore_errors=True)

    @staticmethod
    def _write(target: Path, write: Callable[[Path], None]) -> None:
        temporary = target.with_name(target.name + ".tmp")
        try:
            write(temporary)
            os.replace(temporary, target)
        finally:
            with contextlib.suppress(FileNotFoundError):
                temporary.unlink()


#: suffix of the ``.npz`` entries that hold a dict field as JSON text
JSON_SUFFIX = ".json"


def _value(array: np.ndarray) -> Any:
    """A stored field back as the dataclass holds it (0-d arrays as Python scalars)."""
    return array.item() if array.ndim == 0 else array


class RunsInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_resumable`; ``results`` maps run index -> finished record
    (loaded from the store or finished in this call); ``resumed`` of them were loaded."""

    def __init__(self, results: dict[int, EpisodeRecord], n_runs: int, resumed: int) -> None:
        super().__init__(f"interrupted after {len(results)} of {n_runs} runs")
        self.results = results
        self.n_runs = n_runs
        self.resumed = resumed


def run_resumable(
    function: Callable[[Any], EpisodeRecord],
    runs: Sequence[tuple[RunSettings, int, str]],
    store: ProgressStore | None,
    **runner_options: Any,
) -> tuple[list[EpisodeRecord], int]:
    """Run ``function`` over ``runs`` ``(settings, seed, mode)``, skipping those in ``store``.

    Every finished run is saved to ``store`` as it arrives.

    Returns:
        The records in run order and how many were loaded from the store.

    Raises:
        RunsInterrupted: on Ctrl-C, with every finished record (the store holds them too).
    """
    stored = store.load() if store is not None else {}
    results: dict[int, EpisodeRecord] = {}
    pending: list[int] = []
    for index, (_, seed, mode) in enumerate(runs):
        if (int(seed), mode) in stored:
            results[index] = stored[(int(seed), mode)]
        else:
            pending.append(index)
    resumed = len(results)
    if store is not None:
        store.start()
    finished = iter_tasks(function, [runs[i] for i in pending], **runner_options)
    try:
        for position, record in finished:
            results[pending[position]] = record
            if store is not None:
                store.save(record)
    except KeyboardInterrupt as interrupt:
        raise RunsInterrupted(results, len(runs), resumed) from interrupt
    finally:  # Ctrl-C while saving: stop the workers and close the bar now, not at exit
        finished.close()
    return [results[i] for i in range(len(runs))], resumed
