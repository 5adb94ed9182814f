"""The one process runner of the evaluation: a function over tasks, in worker processes.

Used by :func:`~radar_ego_env.evaluation.evaluate` and the paper study. A task is any
picklable object; the function must be importable at module level (workers are *spawned*,
so they import the package afresh and do not inherit the parent's state). Each task should
carry its own seed, so that results do not depend on the number of workers.

* :func:`iter_tasks` yields ``(task_index, result)`` in completion order, so that a caller
  can write results as they arrive;
* :func:`run_tasks` returns the results in task order.

Both show a tqdm progress bar and handle Ctrl-C cleanly: pending tasks are cancelled, the
workers are terminated (they ignore SIGINT themselves, so no worker prints a
``Process SpawnPoolWorker-1:`` traceback), and
:class:`~radar_ego_env.evaluation.runtime.interruption.RunInterrupted` (a
:class:`KeyboardInterrupt`) is raised with the results that had finished. An exception in a
task propagates with its original type and message, a note naming the task, and the
worker's traceback as ``__cause__``.

:class:`TaskRunner` keeps its workers for several runs (the workers import the package
once). Backends are chosen by name behind :func:`_backend`: ``"process"``
(:class:`ProcessBackend`: ``multiprocessing``, spawn context; ``workers=1`` runs in this
process) and ``"ray"`` (:class:`~radar_ego_env.evaluation.runtime.ray_backend.RayBackend`: Ray
remote tasks on a cluster at ``address`` or on a local instance of ``workers`` CPUs; the
optional ``ray`` extra, imported only when asked for). A backend is one class with
``imap_unordered``, ``close`` and ``terminate``; results do not depend on it.

Example:
    >>> from radar_ego_env.evaluation.runtime.runner import run_tasks
    >>> run_tasks(abs, [-3, 1, -2], workers=1, progress=False)
    [3, 1, 2]
"""

from __future__ import annotations

import contextlib
import functools
import multiprocessing
import signal
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

from radar_ego_env.evaluation.runtime.interruption import RunInterrupted

__all__ = [
    "BACKENDS",
    "ProcessBackend",
    "TaskRunner",
    "check_backend",
    "iter_tasks",
    "run_tasks",
]

T = TypeVar("T")
R = TypeVar("R")

IndexedTasks = Sequence[tuple[int, Any]]


# --------------------------------------------------------------------------------------
# Backends


def _in_process(function: Callable[[Any], Any], tasks: IndexedTasks) -> Iterator[tuple[int, Any]]:
    """Run the tasks one after the other in this process (``workers == 1``)."""
    for index, task in tasks:
        try:
            result = function(task)
        except Exception as err:
            err.add_note(f"(in task {index})")
            raise
        yield index, result


def _ignore_sigint() -> None:
    """Worker initializer: Ctrl-C is the parent's business (it terminates the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _call_indexed(function: Callable[[Any], Any], item: tuple[int, Any]) -> tuple[int, Any]:
    index, task = item
    try:
        return index, function(task)
    except Exception as err:
        err.add_note(f"(in task {index})")
        raise


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT while workers start, so they inherit it from their first instruction.

    (A spawned Python keeps an inherited SIG_IGN for SIGINT; the initializer alone would
    leave a short window in which Ctrl-C prints a traceback from a starting worker.)
    Only possible in the main thread; elsewhere the initializer has to do.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class ProcessBackend:
    """``multiprocessing.Pool`` (spawn context) of ``workers`` processes, started lazily.

    The pool is reused by successive :meth:`imap_unordered` calls (e.g. a table, then
    sweeps: the workers import the package once) and terminated when a call does not run
    to its end (an exception, Ctrl-C, or the caller stopped iterating). One worker, or a
    single task before the pool exists, runs in this process.
    """

    def __init__(self, workers: int, address: str | None = None) -> None:
        if address is not None:
            raise ValueError(f"a backend address ({address!r}) needs the ray backend")
        self.workers = workers
        self._pool: Any = None

    def imap_unordered(
        self, function: Callable[[Any], Any], tasks: IndexedTasks
    ) -> Iterator[tuple[int, Any]]:
        """``(index, function(task))`` in completion order."""
        if self.workers == 1 or (self._pool is None and len(tasks) <= 1):
            yield from _in_process(function, tasks)
            return
        if self._pool is None:
            context = multiprocessing.get_context("spawn")
            with _sigint_ignored():
                self._pool = context.Pool(processes=self.workers, initializer=_ignore_sigint)
        finished = False
        try:
            yield from self._pool.imap_unordered(functools.partial(_call_indexed, function), tasks)
            finished = True
        finally:
            if not finished:  # cancel everything: pending tasks and running workers
                self.terminate()

    def close(self) -> None:
        """Let the workers exit (after their tasks) and wait for them."""
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def terminate(self) -> None:
        """Stop the workers now."""
        if self._pool is not None:
            self._pool.terminate()
            self._pool.join()
            self._pool = None


def _ray_backend(workers: int, address: str | None = None) -> Any:
    """The Ray backend, imported only now (Ray is an optional extra)."""
    from radar_ego_env.evaluation.runtime.ray_backend import RayBackend

    return RayBackend(workers, address)


#: Backend name -> class ``(workers, address=None)`` with
#: ``imap_unordered(function, [(index, task)])``, ``close()`` and ``terminate()``.
BACKENDS: dict[str, Callable[..., Any]] = {"process": ProcessBackend, "ray": _ray_backend}


def check_backend(name: str, address: str | None = None) -> None:
    """Raise ``ValueError`` before any work if ``name`` cannot run here.

    An unknown name, an ``address`` without the ray backend, or ``"ray"`` without Ray
    installed (the message says ``pip install "radar-ego-env[ray]"``), or an ``address``
    with no Ray cluster behind it (``"auto"`` without a running instance).
    """
    _backend(name)
    if address is not None and name != "ray":
        raise ValueError(f"a backend address ({address!r}) needs the ray backend")
    if name == "ray":
        from radar_ego_env.evaluation.runtime.ray_backend import check_ray

        check_ray(address)


def _backend(name: str) -> Callable[..., Any]:
    """The backend called ``name``; ValueError listing the valid names otherwise."""
    try:
        return BACKENDS[name]
    except KeyError:
        raise ValueError(
            f"unknown backend {name!r}; valid: {', '.join(sorted(BACKENDS))}"
        ) from None


def _check_workers(workers: int) -> int:
    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    return int(workers)


# --------------------------------------------------------------------------------------
# Public API


class TaskRunner:
    """Workers for one or several runs of tasks; a context manager.

    Args:
        workers: processes (1: in this process, in task order); for ``"ray"``, the CPUs
            of a local instance.
        backend: ``"process"`` or ``"ray"`` (see :data:`BACKENDS`).
        address: Ray cluster address (``"ray"`` only; default ``$RAY_ADDRESS``, else a
            local instance).

    Example:
        >>> with TaskRunner(workers=1) as runner:
        ...     first = runner.run(abs, [-1, -2], progress=False)
        ...     second = runner.run(abs, [-3], progress=False)
        >>> first, second
        ([1, 2], [3])
    """

    def __init__(
        self, workers: int = 1, backend: str = "process", address: str | None = None
    ) -> None:
        self.workers = _check_workers(workers)
        self._backend = _backend(backend)(self.workers, address)

    def __enter__(self) -> TaskRunner:
        return self

    def __exit__(self, exc_type: Any, exc: Any, traceback: Any) -> None:
        if exc_type is None:
            self._backend.close()
        else:
            self._backend.terminate()

    def iter(
        self,
        function: Callable[[T], R],
        tasks: Iterable[T],
        *,
        desc: str | None = None,
        progress: bool = True,
        weight: Callable[[T], float] | None = None,
        unit: str = "task",
    ) -> Iterator[tuple[int, R]]:
        """Yield ``(task_index, function(task))`` in completion order (see :func:`iter_tasks`)."""
        from tqdm.auto import tqdm

        items = list(enumerate(tasks))
        weights = [1 if weight is None else weight(task) for _, task in items]
        bar = tqdm(total=sum(weights), desc=desc, unit=unit, disable=not progress)
        results = self._backend.imap_unordered(function, items)
        try:
            for index, result in results:
                bar.update(weights[index])
                yield index, result
        finally:
            results.close()  # terminates the workers unless the run finished
            bar.close()

    def run(
        self,
        function: Callable[[T], R],
        tasks: Iterable[T],
        *,
        desc: str | None = None,
        progress: bool = True,
        weight: Callable[[T], float] | None = None,
        unit: str = "task",
    ) -> list[R]:
        """``[function(task) for task in tasks]`` in task order (see :func:`run_tasks`)."""
        items = list(tasks)
        results: dict[int, R] = {}
        try:
            for index, result in self.iter(
                function, items, desc=desc, progress=progress, weight=weight, unit=unit
            ):
                results[index] = result
        except KeyboardInterrupt as interrupt:
            raise RunInterrupted(len(results), len(items), "tasks", results=results) from interrupt
        return [results[i] for i in range(len(items))]


def iter_tasks(
    function: Callable[[T], R],
    tasks: Iterable[T],
    *,
    workers: int = 1,
    desc: str | None = None,
    progress: bool = True,
    weight: Callable[[T], float] | None = None,
    unit: str = "task",
    backend: str = "process",
    address: str | None = None,
) -> Iterator[tuple[int, R]]:
    """Yield ``(task_index, function(task))`` in completion order.

    Args:
        function: picklable, importable function of one task.
        tasks: picklable tasks (materialised into a list first).
        workers: processes (1: in this process, in task order); never more than tasks.
        desc: progress-bar label.
        progress: show the tqdm progress bar.
        weight: progress units a task is worth (default 1), e.g. its number of trials.
        unit: progress-bar unit.
        backend: ``"process"`` or ``"ray"`` (see :data:`BACKENDS`); same results.
        address: Ray cluster address (``"ray"`` only; see :class:`TaskRunner`).

    Raises:
        ValueError: bad ``workers`` or ``backend`` (before any task runs).
        Exception: the first exception of a task (other tasks are cancelled).
        KeyboardInterrupt: on Ctrl-C, after the workers were terminated.
    """
    items = list(tasks)
    runner = TaskRunner(max(1, min(_check_workers(workers), len(items))), backend, address)
    return _iterate_and_close(runner, function, items, desc, progress, weight, unit)


def _iterate_and_close(
    runner: TaskRunner,
    function: Callable[[Any], Any],
    items: list[Any],
    desc: str | None,
    progress: bool,
    weight: Callable[[Any], float] | None,
    unit: str,
) -> Iterator[tuple[int, Any]]:
    with runner:
        yield from runner.iter(
            function, items, desc=desc, progress=progress, weight=weight, unit=unit
        )


def run_tasks(
    function: Callable[[T], R],
    tasks: Iterable[T],
    *,
    workers: int = 1,
    desc: str | None = None,
    progress: bool = True,
    weight: Callable[[T], float] | None = None,
    unit: str = "task",
    backend: str = "process",
    address: str | None = None,
) -> list[R]:
    """``[function(task) for task in tasks]``, in task order, on ``workers`` processes.

    Arguments as for :func:`iter_tasks`.

    Raises:
        RunInterrupted: on Ctrl-C; its ``results`` hold the tasks that had finished.
    """
    items = list(tasks)
    runner = TaskRunner(max(1, min(_check_workers(workers), len(items))), backend, address)
    with runner:
        return runner.run(function, items, desc=desc, progress=progress, weight=weight, unit=unit)
