"""The one store of a run in its ``--out``: what ran, with which settings, what finished.

Every command that can be interrupted keeps ``OUT/progress/settings.json`` (the command
and its settings, as plain JSON) while it runs; :class:`RunStore` reads and writes it, and
:func:`~radar_ego_env.evaluation.runtime.setup.prepare_run` compares it with the new run's
settings before any output is touched: the same settings resume, other settings are
refused (``--overwrite`` replaces them). Files are written atomically (a temporary name,
then ``os.replace``), so a Ctrl-C never leaves half a file.

What finished is kept by each command in the store's own layout:

* ``evaluate`` (:class:`ProgressStore`): every run (one episode, truth or radar) as
  ``OUT/progress/<seed>-<mode>.npz`` the moment it finishes; a re-run with the same
  settings loads the finished runs and skips them, with the same results as an
  uninterrupted run, because each episode carries its own seed (the first ``k``
  per-episode seeds of a master seed do not depend on ``--episodes``). The command removes
  the store once the run is complete.
* ``sweep``: every finished point as ``OUT/points/p<hash>.json`` (its settings and seeds);
  the store stays after a complete sweep, so that the same command finds it done.
* ``train``: ``OUT/model.zip``, its replay buffer and ``OUT/training.json``
  (``radar-ego train --resume``).
* ``paper``: every finished chunk of Table I trials as ``OUT/progress/table1-<i>.npz``
  (:meth:`RunStore.save_arrays`); removed once the study is complete.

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
import dataclasses
import json
import os
import shutil
from collections.abc import Callable, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.evaluation.loop.rollout import EpisodeRecord, RunSettings
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.outdir import PROGRESS_DIR, SETTINGS_FILE
from radar_ego_env.evaluation.runtime.runner import iter_tasks

__all__ = ["PROGRESS_DIR", "ProgressStore", "RunStore", "canonical", "run_resumable"]


def canonical(settings: Any) -> Any:
    """``settings`` (a dataclass or a mapping) as plain JSON, for comparison with a store."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return dataclasses.asdict(value)
        return str(value)

    return json.loads(json.dumps(plain(settings) if dataclasses.is_dataclass(settings)
                                 else settings, sort_keys=True, default=plain))  # fmt: skip


def write_atomic(target: Path, write: Callable[[Path], None]) -> None:
    """``write(temporary)``, then rename it to ``target`` (never half a file)."""
    temporary = target.with_name(f".{target.name}.tmp{os.getpid()}")
    try:
        write(temporary)
        os.replace(temporary, target)
    finally:
        with contextlib.suppress(FileNotFoundError):
            temporary.unlink()


class RunStore:
    """``out/progress/settings.json``: the command and the settings of the run in ``out``.

    Args:
        out: the ``--out`` directory.
        command: ``"evaluate"``, ``"sweep"``, ``"train"``, ...
        settings: the run's settings (a dataclass or a JSON-able mapping); what makes two
            runs the same run (not the worker count, the progress bar, ...).
    """

    def __init__(self, out: str | Path, command: str, settings: Any) -> None:
        self.root = Path(out) / PROGRESS_DIR
        self.command = command
        self.settings = settings

    def _record(self) -> dict[str, Any]:
        return {"command": self.command, "settings": canonical(self.settings)}

    def stored(self) -> dict[str, Any] | None:
        """The stored ``{"command", "settings"}`` (None: no store, or unreadable)."""
        try:
            data = json.loads((self.root / SETTINGS_FILE).read_text())
        except (OSError, ValueError):
            return None
        return data if isinstance(data, dict) else None

    def exists(self) -> bool:
        """Whether ``out`` holds a store (of any command and settings)."""
        return (self.root / SETTINGS_FILE).is_file()

    def matches(self) -> bool:
        """Whether ``out`` holds a store of exactly this command and these settings."""
        return self.stored() == self._record()

    def start(self) -> None:
        """Create the store (keeping what a matching one holds)."""
        self.root.mkdir(parents=True, exist_ok=True)
        text = json.dumps(self._record(), indent=2, sort_keys=True) + "\n"
        write_atomic(self.root / SETTINGS_FILE, lambda path: path.write_text(text))

    def clear(self) -> None:
        """Remove the store (the run is complete)."""
        shutil.rmtree(self.root, ignore_errors=True)

    def save_arrays(self, name: str, **arrays: Any) -> None:
        """Save one finished piece of work as ``<name>.npz`` (atomically; no pickles)."""
        if not self.exists():
            self.start()
        values = {key: np.asarray(value) for key, value in arrays.items()}

        def write(path: Path) -> None:
            with path.open("wb") as handle:
                np.savez(handle, **values)

        write_atomic(self.root / f"{name}.npz", write)

    def load_arrays(self, name: str) -> dict[str, np.ndarray] | None:
        """The arrays of ``<name>.npz`` (None: not stored, unreadable, or other settings)."""
        if not self.matches():
            return None
        try:
            with np.load(self.root / f"{name}.npz", allow_pickle=False) as data:
                return {key: data[key] for key in data.files}
        except (OSError, ValueError):
            return None


class ProgressStore(RunStore):
    """The finished runs of one evaluation in ``out/progress/`` (``<seed>-<mode>.npz``).

    Args:
        out: the ``--out`` directory.
        settings: the run's settings; a store holding other settings does not match.
    """

    def __init__(self, out: str | Path, settings: RunSettings) -> None:
        super().__init__(out, "evaluate", settings)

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

        write_atomic(target, write)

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


#: suffix of the ``.npz`` entries that hold a dict field as JSON text
JSON_SUFFIX = ".json"


def _value(array: np.ndarray) -> Any:
    """A stored field back as the dataclass holds it (0-d arrays as Python scalars)."""
    return array.item() if array.ndim == 0 else array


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
        RunInterrupted: on Ctrl-C, with every finished record in ``results`` (the
            store holds them too) and ``resumed`` of them loaded from the store.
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
        raise RunInterrupted(
            len(results), len(runs), "runs", results=results, resumed=resumed
        ) from interrupt
    finally:  # Ctrl-C while saving: stop the workers and close the bar now, not at exit
        finished.close()
    return [results[i] for i in range(len(runs))], resumed
