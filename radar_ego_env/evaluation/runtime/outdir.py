"""One output-directory policy for the commands that write a run's files, and their names.

What every command writes into its ``--out`` is named here and nowhere else
(:data:`OUTPUTS`, by command; :data:`PROGRESS_DIR` / :data:`SETTINGS_FILE` are the run's
store, :mod:`~radar_ego_env.evaluation.runtime.progress_store`).

:func:`prepare_out_dir` is called before any work is done, so a bad ``--out`` costs the
user nothing:

* a path that exists and is not a directory -> ``ValueError`` (one line, exit 2 in the CLI);
* a missing directory is created (a parent that is a file, or no permission, is reported
  the same way);
* an empty directory is used as it is;
* a non-empty directory is refused unless ``overwrite`` (or ``resume``, for a command that
  can resume) is given. With ``overwrite`` the outputs a previous run of the same command
  wrote (the names in ``outputs``) are removed first, so the directory then holds the
  outputs of one run only (no old PNGs beside new metrics after ``--no-figures``). Files
  the command does not write are never deleted.

Example:
    >>> import tempfile, pathlib
    >>> root = pathlib.Path(tempfile.mkdtemp())
    >>> out = prepare_out_dir(root / "run", overwrite=False, outputs=EVALUATE_OUTPUTS)
    >>> _ = (out / "errors.png").write_text("old")
    >>> prepare_out_dir(out, overwrite=False, outputs=EVALUATE_OUTPUTS)
    Traceback (most recent call last):
    ...
    ValueError: output directory ... is not empty (errors.png); pass --overwrite to replace ...
    >>> sorted(p.name for p in prepare_out_dir(out, True, outputs=EVALUATE_OUTPUTS).iterdir())
    []
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "DEMO_OUTPUTS",
    "EVALUATE_OUTPUTS",
    "OUTPUTS",
    "PAPER_OUTPUTS",
    "PROGRESS_DIR",
    "REPLAY_OUTPUTS",
    "SETTINGS_FILE",
    "SWEEP_OUTPUTS",
    "TRAIN_OUTPUTS",
    "existing_outputs",
    "only_outputs",
    "prepare_out_dir",
]

PROGRESS_DIR = "progress"
"""The run's store inside ``--out`` (settings and finished work of an interrupted run)."""

SETTINGS_FILE = "settings.json"
"""The store's record of the command and settings of the run (inside :data:`PROGRESS_DIR`)."""

DEMO_OUTPUTS: tuple[str, ...] = ("radar_view.*", "estimate_vs_truth.png", "metrics.json")
"""Glob patterns of the files ``radar-ego demo`` writes."""

EVALUATE_OUTPUTS: tuple[str, ...] = (
    "metrics.json",
    "run.json",
    "cycles.csv",
    "cycles_vehicle*.csv",
    "*.png",
    PROGRESS_DIR,
)
"""Glob patterns of what ``radar-ego evaluate`` writes (extend it when it writes more)."""

TRAIN_OUTPUTS: tuple[str, ...] = (
    "model.zip",
    "best_model.zip",
    "training.json",
    "eval",
    "checkpoints",
    "replay_buffer.pkl",
    PROGRESS_DIR,
)
"""Names of what ``radar-ego train`` writes (a ``--tensorboard`` directory is left alone:
TensorBoard keeps one sub-directory per run for comparison)."""

PAPER_OUTPUTS: tuple[str, ...] = (
    "table1.json",
    "table1.md",
    "study.json",
    "sweeps.json",
    "fig6.png",
    "fig7.png",
)
"""Names of what ``radar-ego paper`` writes (it replaces them on every run, so that a run
with ``--no-sweeps`` leaves no figures of an earlier run)."""

SWEEP_OUTPUTS: tuple[str, ...] = ("sweep.json", "sweep.csv", "sweep.png", "points", PROGRESS_DIR)
"""What ``radar-ego sweep`` writes (removed first by ``--overwrite``)."""

REPLAY_OUTPUTS: tuple[str, ...] = ("metrics.json", "cycles.csv", "replay_*.png")
"""Glob patterns of what ``radar-ego replay`` writes."""

OUTPUTS: dict[str, tuple[str, ...]] = {
    "demo": DEMO_OUTPUTS,
    "evaluate": EVALUATE_OUTPUTS,
    "sweep": SWEEP_OUTPUTS,
    "train": TRAIN_OUTPUTS,
    "paper": PAPER_OUTPUTS,
    "replay": REPLAY_OUTPUTS,
}
"""What each command writes into its ``--out``, by command."""

_SHOWN = 4  # entries named in the "not empty" message


def _stale(out: Path, outputs: Sequence[str]) -> list[Path]:
    found: dict[Path, None] = {}
    for pattern in outputs:
        for path in sorted(out.glob(pattern)):
            if path.parent == out:
                found[path] = None
    return list(found)


def existing_outputs(path: str | Path, outputs: Sequence[str]) -> list[str]:
    """Names of the entries of directory ``path`` matching ``outputs`` (sorted)."""
    out = Path(path)
    return sorted(p.name for p in _stale(out, outputs)) if out.is_dir() else []


def only_outputs(path: str | Path, outputs: Sequence[str]) -> list[str]:
    """The entries of directory ``path`` if it is non-empty and holds nothing but files
    matching ``outputs`` (a previous run of the same command); else ``[]``.

    ``radar-ego demo`` uses it to replace its own previous outputs without ``--overwrite``.
    """
    out = Path(path)
    if not out.is_dir():
        return []
    entries = sorted(out.iterdir())
    own = set(_stale(out, outputs))
    if not entries or any(p not in own or not p.is_file() for p in entries):
        return []
    return [p.name for p in entries]


def prepare_out_dir(
    path: str | Path,
    overwrite: bool,
    resume: bool = False,
    *,
    outputs: Sequence[str] = (),
    keep: Sequence[str | Path] = (),
) -> Path:
    """Check and prepare the output directory of a run, before any work is done.

    Args:
        path: the ``--out`` directory.
        overwrite: replace a previous run's outputs (``--overwrite``).
        resume: accept a non-empty directory as it is (a command that resumes from it).
        outputs: glob patterns (relative to ``path``, one level) of what the command
            writes; with ``overwrite`` these are removed first.
        keep: paths never removed (e.g. the ``model.zip`` the run reads as its input).

    Returns:
        ``path`` as a :class:`~pathlib.Path`, existing and ready for the run's files.

    Raises:
        ValueError: ``path`` is a file, cannot be created, or is a non-empty directory
            without ``overwrite`` or ``resume`` (the message says which option to pass).
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a directory; choose a directory path")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"cannot create output directory {out}: {err.strerror or err}") from None
    entries = sorted(p.name for p in out.iterdir())
    if not entries or resume:
        return out
    if not overwrite:
        shown = ", ".join(entries[:_SHOWN]) + (", ..." if len(entries) > _SHOWN else "")
        raise ValueError(
            f"output directory {out} is not empty ({shown}); pass --overwrite to replace "
            "a previous run's outputs or choose another --out"
        )
    protected = {Path(p).resolve() for p in keep}
    for stale in _stale(out, outputs):
        resolved = stale.resolve()
        if resolved in protected or any(resolved in q.parents for q in protected):
            continue
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale)
        else:
            stale.unlink()
    return out
