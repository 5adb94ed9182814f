"""``run_paper_study``: Table I, the sweeps, the verdicts on the findings, the files.

Randomness: one ``np.random.SeedSequence(seed)`` is spawned into fixed chunks of trials and
one child per sweep point, so the results do not depend on ``workers``. The work runs on
the evaluation's process runner (:mod:`radar_ego_env.evaluation.runtime.runner`); on Ctrl-C the
trials that finished are summarised and written before
:class:`~radar_ego_env.evaluation.runtime.interruption.RunInterrupted` is raised.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from radar_ego_env.estimation.kernels import resolve_kernel
from radar_ego_env.evaluation.paper.figures import plot_figures
from radar_ego_env.evaluation.paper.findings import CONFIDENCE, Finding, check_findings
from radar_ego_env.evaluation.paper.report import write_json, write_table1_md
from radar_ego_env.evaluation.paper.setup import (
    ESTIMATORS,
    N_STATIONARY,
    SLIPS,
    loop_schedule,
    paper_setup,
)
from radar_ego_env.evaluation.paper.statistics import row_standard_errors
from radar_ego_env.evaluation.paper.sweeps import (
    ClutterRobustness,
    SweepResult,
    SweepTask,
    clutter_robustness,
    run_sweep_point,
    sweep_definitions,
)
from radar_ego_env.evaluation.paper.table1 import (
    Table1Chunk,
    Table1Row,
    Table1Task,
    TrialSamples,
    simulate_chunk,
    summarise_table,
    table_crlb,
)
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.runner import TaskRunner, check_backend

__all__ = [
    "CHUNK_TRIALS",
    "PaperStudyResult",
    "check_study_arguments",
    "default_sweep_cycles",
    "run_paper_study",
]

CHUNK_TRIALS = 25  # trials per task: fixed, so results do not depend on the worker count
#: what Table I runs: each EgoMotionEstimator's estimate_prepared fields, the six in one pass
ESTIMATOR_SOURCE = "radar_ego_env.estimation.estimate_states (EgoMotionEstimator)"


@dataclass(frozen=True)
class PaperStudyResult:
    """Everything the study computed and wrote.

    Attributes:
        table1: the 12 rows of our Table I.
        findings: verdicts on the paper's five findings.
        crlb: Cramér-Rao bounds of Table I (``"2_0.0"`` etc.; deg/s, m/s).
        sweeps: the Fig. 6 / Fig. 7 points (empty without sweeps).
        robustness: the clutter robustness beyond the paper (``None`` without sweeps).
        files: written files by name.
        timing: wall and CPU seconds.
        meta: run description (trials, seed, setup, ...), as in ``study.json``.
        samples: the per-trial sums behind the table and the verdicts.
    """

    table1: list[Table1Row]
    findings: list[Finding]
    crlb: dict[str, dict[str, float]]
    sweeps: list[SweepResult]
    robustness: ClutterRobustness | None
    files: dict[str, Path]
    timing: dict[str, float]
    meta: dict[str, Any]
    samples: TrialSamples = field(repr=False)

    @property
    def violated(self) -> list[Finding]:
        """The findings decided against."""
        return [f for f in self.findings if f.violated]

    def summary(self) -> str:
        """What ``radar-ego paper`` prints: ``table1.md``, timing, files, one verdict a line."""
        timing = self.timing
        return "\n".join(
            [
                self.files["table1.md"].read_text(encoding="utf-8"),
                f"table I: {timing['table1_s']:.1f} s wall ({timing['table1_cpu_s']:.1f} s "
                f"CPU), sweeps: {timing['sweeps_s']:.1f} s",
                "wrote: " + ", ".join(str(p) for p in self.files.values()),
                *(f"{f.verdict}: {f.name}" for f in self.findings),
            ]
        )

    @property
    def exit_code(self) -> int:
        """1 if a finding is violated, else 0 (undecided is not a failure)."""
        return 1 if self.violated else 0


def default_sweep_cycles(trials: int) -> int:
    """Cycles per sweep point by default: ``clip(trials // 2, 500, 5000)``."""
    return int(np.clip(int(trials) // 2, 500, 5_000))


def _positive(name: str, value: Any) -> int:
    if isinstance(value, bool) or int(value) != value or int(value) < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_study_arguments(
    trials: int,
    workers: int = 1,
    out: str | Path = "radar-ego-paper",
    sweep_cycles: int | None = None,
    chunk_trials: int = CHUNK_TRIALS,
    confidence: float = CONFIDENCE,
    backend: str = "process",
    address: str | None = None,
) -> None:
    """Raise ``ValueError`` for arguments the study cannot run with (before any work).

    Non-positive ``trials``, ``workers``, ``sweep_cycles`` or ``chunk_trials``, a
    ``confidence`` outside (0, 1), an ``out`` that exists and is not a directory, or a
    ``backend`` that cannot run (unknown; ``"ray"`` without Ray installed; an ``address``
    without ``"ray"``).
    """
    _positive("trials", trials)
    _positive("workers", workers)
    _positive("chunk_trials", chunk_trials)
    if sweep_cycles is not None:
        _positive("sweep_cycles", sweep_cycles)
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    check_backend(backend, address)
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"output path {str(path)!r} exists and is not a directory")


def _table_tasks(setup: Any, trials: int, chunk_trials: int, seed: Any) -> list[Table1Task]:
    n_chunks = -(-trials // chunk_trials)
    seeds = seed.spawn(n_chunks)
    return [
        Table1Task(setup, min(chunk_trials, trials - i * chunk_trials), seeds[i])
        for i in range(n_chunks)
    ]


def _summarise(
    chunks: list[Table1Chunk], confidence: float
) -> tuple[TrialSamples, list[Table1Row], list[Finding]]:
    samples = TrialSamples.from_chunks(chunks)
    return samples, summarise_table(samples), check_findings(samples, confidence)


def run_paper_study(
    trials: int = 10_000,
    seed: int = 0,
    out: str | Path = "radar-ego-paper",
    workers: int = 1,
    progress: bool = True,
    sweeps: bool = True,
    sweep_cycles: int | None = None,
    chunk_trials: int = CHUNK_TRIALS,
    confidence: float = CONFIDENCE,
    backend: str = "process",
    address: str | None = None,
    setup: Any = None,
    store: Any = None,
) -> PaperStudyResult:
    """Run the paper's simulation study and write Table I, the figures and metadata to ``out``.

    Args:
        trials: Monte-Carlo trials of the loop (the paper: 10 000).
        seed: root seed; results depend on it but not on ``workers``.
        out: output directory (created).
        workers: processes (spawned; 1 runs in this process).
        progress: show tqdm progress bars.
        sweeps: also run the Fig. 6 / Fig. 7 sweeps and plot them.
        sweep_cycles: cycles per sweep point (default :func:`default_sweep_cycles`).
        chunk_trials: trials per task; each chunk has its own spawned seed, so results
            depend on it (and on ``seed``) but not on ``workers``.
        confidence: simultaneous confidence of each finding's intervals.
        backend: ``"process"`` or ``"ray"`` (Ray tasks; a local instance of ``workers``
            CPUs unless ``address``/``$RAY_ADDRESS`` names a cluster); same results.
        address: Ray cluster address (``"ray"`` only).
        setup: the :class:`~radar_ego_env.evaluation.runtime.setup.RunSetup` of
            ``radar-ego paper`` (the arguments and ``out`` were checked already: not again).
        store: a :class:`~radar_ego_env.evaluation.runtime.progress_store.RunStore` of
            this study's ``trials``, ``seed`` and ``chunk_trials``: the chunks of Table I
            trials it holds are not run again, and the finished ones are saved to it on
            Ctrl-C and when the table is done (the results are those of an uninterrupted
            study: every chunk has its own seed).

    Returns:
        The :class:`PaperStudyResult`.

    Raises:
        ValueError: bad arguments (see :func:`check_study_arguments`), before any work.
        RunInterrupted: Ctrl-C; the finished trials were summarised and written (its
            ``paths``).
    """
    if setup is None:
        check_study_arguments(
            trials, workers, out, sweep_cycles, chunk_trials, confidence, backend, address
        )
    trials, workers, chunk_trials = int(trials), int(workers), int(chunk_trials)
    sweep_cycles = default_sweep_cycles(trials) if sweep_cycles is None else int(sweep_cycles)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    setup = paper_setup()
    table_seed, sweep_seed, crlb_seed = np.random.SeedSequence(seed).spawn(3)
    table_tasks = _table_tasks(setup, trials, chunk_trials, table_seed)
    points = sweep_definitions() if sweeps else []
    sweep_tasks = [
        SweepTask(setup, p, sweep_cycles, s)
        for p, s in zip(points, sweep_seed.spawn(len(points)), strict=True)
    ]
    meta: dict[str, Any] = {
        "trials": trials,
        "seed": seed,
        "workers": workers,
        "backend": backend,
        "cycles_per_trial": loop_schedule().shape[0],
        "stationary_targets": N_STATIONARY,
        "estimator_source": ESTIMATOR_SOURCE,
        "kernel": resolve_kernel("auto"),
        "outlier_rejection_table1": False,
        "sweep_cycles_per_point": sweep_cycles,
        "chunk_trials": chunk_trials,
        "confidence": confidence,
        "setup": setup.to_dict(),
        "crlb_definition": "sqrt of the mean of per-cycle CRLB variances over sampled geometries",
    }
    crlb = table_crlb(setup, np.random.default_rng(crlb_seed))
    # one set of workers for the table and the sweeps (they import the package once)
    n_workers = min(workers, max(len(table_tasks), len(sweep_tasks)))
    with TaskRunner(n_workers, backend, address) as runner:
        rows, findings, samples, timing = _run_table(
            runner, table_tasks, meta, crlb, out, progress, store
        )
        t0 = time.perf_counter()
        sweep_results: list[SweepResult] = []
        if sweep_tasks:
            try:
                sweep_results = runner.run(
                    run_sweep_point, sweep_tasks, desc="sweeps", progress=progress
                )
            except RunInterrupted as interrupt:
                files = _write(out, rows, findings, crlb, meta, timing, samples, [], None)
                raise RunInterrupted(trials, trials, "trials", paths=files) from interrupt
        timing["sweeps_s"] = time.perf_counter() - t0
    robustness = clutter_robustness(sweep_results)
    files = _write(out, rows, findings, crlb, meta, timing, samples, sweep_results, robustness)
    return PaperStudyResult(
        rows, findings, crlb, sweep_results, robustness, files, timing, meta, samples
    )


def _chunk_name(index: int) -> str:
    return f"table1-{index}"


def _load_chunks(store: Any, n_tasks: int) -> dict[int, Table1Chunk]:
    """The chunks a store holds from an interrupted run of the same study."""
    chunks: dict[int, Table1Chunk] = {}
    for i in range(n_tasks if store is not None else 0):
        arrays = store.load_arrays(_chunk_name(i))
        if arrays is not None and {"sums", "ends", "cpu_seconds"} <= set(arrays):
            chunks[i] = Table1Chunk(arrays["sums"], arrays["ends"], float(arrays["cpu_seconds"]))
    return chunks


def _save_chunks(store: Any, chunks: dict[int, Table1Chunk]) -> None:
    for i, chunk in chunks.items():
        store.save_arrays(_chunk_name(i), sums=chunk.sums, ends=chunk.ends,
                          cpu_seconds=chunk.cpu_seconds)  # fmt: skip


def _run_table(
    runner: TaskRunner,
    tasks: list[Table1Task],
    meta: dict[str, Any],
    crlb: dict[str, dict[str, float]],
    out: Path,
    progress: bool,
    store: Any = None,
) -> tuple[list[Table1Row], list[Finding], TrialSamples, dict[str, float]]:
    """Table I on the runner; on Ctrl-C write what finished and raise RunInterrupted."""
    trials, confidence = int(meta["trials"]), float(meta["confidence"])
    t0 = time.perf_counter()
    finished = _load_chunks(store, len(tasks))
    pending = [i for i in range(len(tasks)) if i not in finished]
    if finished:
        meta["resumed_trials"] = sum(tasks[i].n_trials for i in finished)
    try:
        new = runner.run(
            simulate_chunk,
            [tasks[i] for i in pending],
            desc="Table I trials",
            progress=progress,
            weight=lambda t: t.n_trials,
            unit="trial",
        )
    except RunInterrupted as interrupt:
        fresh = {pending[k]: chunk for k, chunk in interrupt.results.items()}
        if store is not None:
            _save_chunks(store, fresh)
        finished.update(fresh)
        done = [finished[i] for i in sorted(finished)]
        n_done = sum(tasks[i].n_trials for i in finished)
        files: dict[str, Path] = {}
        if done:
            samples, rows, findings = _summarise(done, confidence)
            partial = {**meta, "trials": n_done, "trials_requested": trials, "interrupted": True}
            files = _write(out, rows, findings, crlb, partial, {}, samples, [], None)
        raise RunInterrupted(n_done, trials, "trials", paths=files) from interrupt
    fresh = dict(zip(pending, new, strict=True))
    if store is not None:  # the table is done: a Ctrl-C in the sweeps keeps it
        _save_chunks(store, fresh)
    finished.update(fresh)
    chunks = [finished[i] for i in range(len(tasks))]
    timing = {
        "table1_s": time.perf_counter() - t0,
        "table1_cpu_s": float(sum(c.cpu_seconds for c in chunks)),
    }
    samples, rows, findings = _summarise(chunks, confidence)
    meta["invalid_estimates"] = samples.invalid()
    cycle_estimates = trials * meta["cycles_per_trial"] * len(ESTIMATORS) * len(SLIPS)
    timing["table1_us_per_cycle_estimate"] = timing["table1_s"] / cycle_estimates * 1e6
    timing["table1_cpu_us_per_cycle_estimate"] = timing["table1_cpu_s"] / cycle_estimates * 1e6
    return rows, findings, samples, timing


def _write(
    out: Path,
    rows: list[Table1Row],
    findings: list[Finding],
    crlb: dict[str, dict[str, float]],
    meta: dict[str, Any],
    timing: dict[str, float],
    samples: TrialSamples,
    sweeps: list[SweepResult],
    robustness: ClutterRobustness | None,
) -> dict[str, Path]:
    """Write the study's files; return them by name."""
    files = {"table1.json": write_json(out / "table1.json", [r.to_dict() for r in rows])}
    files["table1.md"] = write_table1_md(out / "table1.md", rows, findings, crlb, meta, robustness)
    if sweeps:
        files["sweeps.json"] = write_json(out / "sweeps.json", [p.to_dict() for p in sweeps])
        for path in plot_figures(out, sweeps):
            files[path.name] = path
    study = {
        "meta": meta,
        "findings": [f.to_dict() for f in findings],
        "table1_standard_errors": row_standard_errors(samples),
        "robustness": robustness.to_dict() if robustness is not None else {},
        "crlb": crlb,
        "timing": timing,
    }
    files["study.json"] = write_json(out / "study.json", study)
    return files
