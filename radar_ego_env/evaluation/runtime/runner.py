"""The one process runner of the evaluation: a function over tasks, in worker processes.

Used by :func:`~radar_ego_env.evaluation.evaluate` and the paper study. A task is any
picklable object; the function must be importable at module level (workers are *spawned*,
so they import the package afresh and do not inherit the parent's state). Each task should
carry its own seed, so that results do not depend on the number of workers.

* :func:`iter_tasks` yields ``(task_index, result)`` in completion order, so that a caller
  can write results as they arrive;
* :func:`run_tasks` returns the results in task order.

Both show a tqdm progress bar and handle Ctrl-C cleanly: pending tasks are cancelled, the
workers are terminated (they ignore SIGINT themselves, so no worker prints a traceback),
and :class:`~radar_ego_env.evaluation.runtime.interruption.RunInterrupted` (a
:class:`KeyboardInterrupt`) is raised with the results that had finished. An exception in a
task propagates with its original type and message, a note naming the task, and the
worker's traceback as ``__cause__``.

Nothing waits for a worker that is gone: a worker that dies at start-up or in a task ends
the run within seconds with :class:`WorkerFailed`, one line naming the likely fix. The
common case is a script that starts a run at module level without the
``if __name__ == "__main__":`` guard: every spawned worker imports the script again; there
:func:`refuse_in_worker_startup` makes the worker exit with one line saying so, instead of
starting the run a second time.

:class:`TaskRunner` keeps its workers for several runs (the workers import the package
once). Backends are chosen by name behind :func:`_backend`: ``"process"``
(:class:`ProcessBackend`: ``concurrent.futures.ProcessPoolExecutor``, spawn context;
``workers=1`` runs in this process) and ``"ray"``
(:class:`~radar_ego_env.evaluation.runtime.ray_backend.RayBackend`: Ray remote tasks on a
cluster at ``address`` or on a local instance of ``workers`` CPUs; the optional ``ray``
extra, imported only when asked for). A backend is one class with ``imap_unordered``,
``close`` and ``terminate``; results do not depend on it.

Example:
    >>> from radar_ego_env.evaluation.runtime.runner import run_tasks
    >>> run_tasks(abs, [-3, 1, -2], workers=1, progress=False)
    [3, 1, 2]
"""

from __future__ import annotations

import concurrent.futures
import concurrent.futures.process
import contextlib
import functools
import multiprocessing
import signal
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any, TypeVar

from radar_ego_env.evaluation.runtime.interruption import RunInterrupted

__all__ = [
    "BACKENDS",
    "GUARD_HINT",
    "ProcessBackend",
    "TaskRunner",
    "WorkerFailed",
    "check_backend",
    "iter_tasks",
    "refuse_in_worker_startup",
    "run_tasks",
    "starting_worker",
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


class WorkerFailed(RuntimeError):
    """A worker process died (at start-up or in a task): the run stops at once.

    The message is one line naming the likely cause; above it the worker printed its own
    reason (e.g. the ``if __name__ == "__main__":`` line of :func:`refuse_in_worker_startup`,
    or the traceback of an import that failed in the worker).
    """


#: What a script must do so that spawned workers can import it without starting the run again.
GUARD_HINT = (
    'put the code that starts the run under `if __name__ == "__main__":` '
    "(worker processes are spawned: each imports the script again, which must not start "
    "the run itself)"
)


def starting_worker() -> bool:
    """True while this process is a spawned worker importing the parent's main script.

    ``multiprocessing``'s spawn start names the process (not ``MainProcess``), then
    re-runs the parent's script as a module called ``__mp_main__`` before the worker takes
    any task, and only afterwards makes it ``__main__``; so during that import
    ``sys.modules["__mp_main__"]`` is a module of that name other than ``__main__``. (In
    the main process ``__mp_main__`` is an alias of ``__main__``, even after a notebook
    kernel replaces ``__main__``.) A run started there is a script without the
    ``if __name__ == "__main__":`` guard.
    """
    mp_main = sys.modules.get("__mp_main__")
    return (
        multiprocessing.current_process().name != "MainProcess"
        and mp_main is not None
        and mp_main is not sys.modules.get("__main__")
        and getattr(mp_main, "__name__", None) == "__mp_main__"
    )


def refuse_in_worker_startup() -> None:
    """In a starting worker (see :func:`starting_worker`), exit with one line naming the fix.

    Called before any work by every entry point that can start workers, so an unguarded
    script ends with this line from each worker and :class:`WorkerFailed` in the parent,
    instead of spawning workers that each start the run again.

    Raises:
        SystemExit: in a starting worker (the worker exits with status 1).
    """
    if starting_worker():
        raise SystemExit(f"radar-ego-env: a worker process cannot start a run: {GUARD_HINT}")


def _worker_failed(processes: Sequence[Any]) -> WorkerFailed:
    """The one-line error for a pool whose worker died, from the workers' exit codes."""
    codes = [p.exitcode for p in processes if p.exitcode not in (None, 0)]
    exited = [code for code in codes if code > 0]
    # the executor terminates (SIGTERM) the other workers once one is gone: not a cause
    killed = [-code for code in codes if code < 0 and -code != signal.SIGTERM]
    if killed and not exited:
        name = signal.Signals(killed[0]).name if killed[0] in signal.valid_signals() else ""
        return WorkerFailed(
            f"a worker process was killed by signal {killed[0]} {name} (e.g. out of memory) "
            "while running a task; the run was stopped"
        )
    code = f" with exit code {exited[0]}" if exited else ""
    return WorkerFailed(
        f"a worker process exited{code} while starting or running a task (its own message is "
        f"above); if a script starts this run: {GUARD_HINT}"
    )


class ProcessBackend:
    """``concurrent.futures.ProcessPoolExecutor`` (spawn) of ``workers`` processes.

    The workers start with the first call and are reused by successive
    :meth:`imap_unordered` calls (e.g. a table, then sweeps: the workers import the
    package once). A worker that dies, at start-up (a script without the
    ``if __name__ == "__main__":`` guard, an import error) or in a task (killed), ends the
    call at once with :class:`WorkerFailed`; the executor never replaces workers, so
    nothing can loop. When a call does not run to its end (an exception, Ctrl-C, or the
    caller stopped iterating) the workers are terminated. One worker, or a single task
    before the workers exist, runs in this process.
    """

    def __init__(self, workers: int, address: str | None = None) -> None:
        if address is not None:
            raise ValueError(f"a backend address ({address!r}) needs the ray backend")
        self.workers = workers
        self._executor: concurrent.futures.ProcessPoolExecutor | None = None
        self._processes: list[Any] = []

    def imap_unordered(
        self, function: Callable[[Any], Any], tasks: IndexedTasks
    ) -> Iterator[tuple[int, Any]]:
        """``(index, function(task))`` in completion order."""
        if self.workers == 1 or (self._executor is None and len(tasks) <= 1):
            yield from _in_process(function, tasks)
            return
        futures = self._submit(function, tasks)
        finished = False
        try:
            for future in concurrent.futures.as_completed(futures):
                try:
                    result = future.result()
                except concurrent.futures.process.BrokenProcessPool:
                    self._wait_for_exit_codes()
                    raise _worker_failed(self._processes) from None
                yield result
            finished = True
        finally:
            if not finished:  # cancel everything: pending tasks and running workers
                self.terminate()

    def _submit(
        self, function: Callable[[Any], Any], tasks: IndexedTasks
    ) -> list[concurrent.futures.Future[Any]]:
        """Submit every task; the first call starts the workers (SIGINT ignored meanwhile)."""
        with _sigint_ignored():
            before = set(multiprocessing.active_children())
            if self._executor is None:
                self._executor = concurrent.futures.ProcessPoolExecutor(
                    max_workers=self.workers,
                    mp_context=multiprocessing.get_context("spawn"),
                    initializer=_ignore_sigint,
                )
            call = functools.partial(_call_indexed, function)
            futures = [self._executor.submit(call, item) for item in tasks]
            # the executor starts its (spawned) workers while tasks are submitted: they are
            # the children that appeared meanwhile (the executor has no public handle on them)
            self._processes += [p for p in multiprocessing.active_children() if p not in before]
        return futures

    def _wait_for_exit_codes(self) -> None:
        for process in self._processes:
            process.join(timeout=5.0)

    def close(self) -> None:
        """Let the workers exit (after their tasks) and wait for them."""
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor, self._processes = None, []

    def terminate(self) -> None:
        """Stop the workers now."""
        if self._executor is None:
            return
        self._executor.shutdown(wait=False, cancel_futures=True)
        for process in self._processes:
            if process.is_alive():
                process.terminate()
        for process in self._processes:
            process.join(timeout=10.0)
        self._executor.shutdown(wait=True)  # the executor's thread sees its workers gone
        self._executor, self._processes = None, []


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
    installed (the message says ``pip install -e ".[ray]"``), or an ``address``
    with no Ray cluster behind it (``"auto"`` without a running instance). In a starting
    worker (a script without the ``if __name__ == "__main__":`` guard) it exits with one
    line naming the guard (:func:`refuse_in_worker_startup`).
    """
    refuse_in_worker_startup()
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

    Examples:
        >>> with TaskRunner(workers=1) as runner:
        ...     first = runner.run(abs, [-1, -2], progress=False)
        ...     second = runner.run(abs, [-3], progress=False)
        >>> first, second
        ([1, 2], [3])
    """

    def __init__(
        self, workers: int = 1, backend: str = "process", address: str | None = None
    ) -> None:
        refuse_in_worker_startup()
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
