"""The ``"ray"`` backend of the runner: tasks as Ray remote tasks, on a cluster or locally.

Registered in :data:`radar_ego_env.evaluation.runtime.runner.BACKENDS` by name; this module (and
``ray``) is imported only when the backend is asked for. Ray is the optional ``ray`` extra
(``pip install -e ".[ray]"`` in a checkout).

* **Where**: ``address`` (or the ``RAY_ADDRESS`` environment variable) names a running
  cluster (``ray.init(address=...)``, e.g. ``"auto"`` or ``"ray://head:10001"``); without
  one, a local instance with ``num_cpus=workers`` is started. If Ray is already initialised
  in this process (e.g. by the caller), that instance is used as it is.
* **Results** are those of the process backend: each task runs ``function(task)`` in a
  fresh worker process that imports the package (so on a cluster the package must be
  installed on every node), and every task carries its own seed. Each task asks for one
  CPU; results stream back in completion order with their task index.
* **Errors**: the first exception of a task is re-raised in this process with its original
  type and message, the note ``(in task i)`` and the worker's traceback as ``__cause__``;
  the other tasks are cancelled.
* **Ctrl-C** (or any early exit) cancels the submitted tasks (``ray.cancel``); the runner
  raises :class:`~radar_ego_env.evaluation.runtime.interruption.RunInterrupted` with the finished
  results.
* :meth:`RayBackend.close` shuts Ray down only if this backend called ``ray.init`` (for a
  cluster that disconnects this driver; the cluster keeps running).

Usage statistics are off unless ``RAY_USAGE_STATS_ENABLED`` is set, the dashboard is not
started, and workers' output is not forwarded to this terminal (``log_to_driver=False``).
"""

from __future__ import annotations

import importlib.util
import logging
import os
import re
from collections.abc import Callable, Iterator, Sequence
from typing import Any

__all__ = ["OBJECT_STORE_BYTES", "RayBackend", "check_ray", "import_ray"]

INSTALL_HINT = 'pip install -e ".[ray]" (in a checkout of radar-ego-env)'

#: Object store of a local instance: Ray's minimum (75 MiB); results are small arrays.
OBJECT_STORE_BYTES = 75 * 2**20


def check_ray(address: str | None = None) -> None:
    """Raise ``ValueError`` (one line) if Ray cannot run here, before any work.

    Ray not installed (the message has the install command), or ``address`` (else
    ``$RAY_ADDRESS``) naming no reachable cluster: ``"auto"`` without a running Ray
    instance on this machine, or a ``host:port`` nothing listens on (checked with a
    2-second connection). ``ray://`` client addresses are left to ``ray.init``.
    """
    try:
        found = importlib.util.find_spec("ray") is not None
    except ValueError:  # sys.modules["ray"] is None: import blocked
        found = False
    if not found:
        raise ValueError(f"--backend ray needs Ray, which is not installed: {INSTALL_HINT}")
    address = address or os.environ.get("RAY_ADDRESS") or None
    if address is None or address.startswith("ray://"):
        return
    if address == "auto":
        from ray._private.services import canonicalize_bootstrap_address_or_die

        try:
            canonicalize_bootstrap_address_or_die("auto")
        except ConnectionError:
            raise ValueError(
                "--ray-address auto: no running Ray cluster found on this machine; start one "
                "(ray start --head) or leave --ray-address out for a local instance"
            ) from None
        return
    host, _, port = address.rpartition(":")
    if not host or not port.isdigit():
        raise ValueError(f"--ray-address {address!r}: expected auto, HOST:PORT or ray://HOST:PORT")
    import socket

    try:
        socket.create_connection((host, int(port)), timeout=2.0).close()
    except OSError as err:
        raise ValueError(
            f"--ray-address {address}: no Ray cluster reachable there ({err.strerror or err})"
        ) from None


def import_ray() -> Any:
    """The ``ray`` module; ``ValueError`` with the install command if it is missing."""
    check_ray()
    try:
        import ray
    except ImportError as err:
        raise ValueError(
            f"--backend ray needs Ray, which failed to import ({err}): {INSTALL_HINT}"
        ) from err
    return ray


class _RemoteTraceback(Exception):
    """The worker's traceback, shown as the ``__cause__`` of a re-raised task exception."""

    def __init__(self, text: str) -> None:
        text = re.sub(r"\x1b\[[0-9;]*m", "", text)  # Ray colours the task name
        super().__init__(text)
        self.text = text

    def __str__(self) -> str:
        return self.text


def _run_indexed(function: Callable[[Any], Any], index: int, task: Any) -> tuple[int, Any]:
    """The remote body: ``(index, function(task))``; a failure gets the note of its task."""
    try:
        return index, function(task)
    except Exception as err:
        err.add_note(f"(in task {index})")
        raise


def _cancel(ray: Any, refs: list[Any], attempts: int = 40, wait_s: float = 0.25) -> None:
    """Cancel the tasks (killing their workers) and make sure they stopped.

    A task caught while being handed to a worker can escape one ``ray.cancel`` (seen with
    Ray 2.61 under load: it then ran to its end); cancel again until every task is done
    (cancelled, finished or failed), for at most ``attempts * wait_s`` seconds.
    """
    for _ in range(attempts):
        for ref in refs:
            ray.cancel(ref, force=True)
        _, refs = ray.wait(refs, num_returns=len(refs), timeout=wait_s, fetch_local=False)
        if not refs:
            return


class RayBackend:
    """Tasks as Ray remote tasks (``num_cpus=1`` each); Ray is initialised lazily.

    Args:
        workers: CPUs of a local instance (an existing cluster brings its own).
        address: cluster address for ``ray.init``; default ``$RAY_ADDRESS``, else a local
            instance.
    """

    def __init__(self, workers: int, address: str | None = None) -> None:
        check_ray()  # before any work: a one-line error with the install command
        self.workers = workers
        self.address = address or os.environ.get("RAY_ADDRESS") or None
        self._started = False  # this backend called ray.init (so close() shuts it down)
        self._remote: Any = None

    def _ray(self) -> Any:
        ray = import_ray()
        if not ray.is_initialized():
            os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
            options: dict[str, Any] = {
                "include_dashboard": False,
                "log_to_driver": False,
                "logging_level": logging.WARNING,
                "ignore_reinit_error": True,
            }
            if self.address is None:
                options.update(num_cpus=self.workers, object_store_memory=OBJECT_STORE_BYTES)
            ray.init(address=self.address, **options)
            self._started = True
        if self._remote is None:
            # Ray's default retries re-run a task whose worker or node died (same seed, same
            # result); an exception raised by the task itself is not retried
            self._remote = ray.remote(num_cpus=1)(_run_indexed)
        return ray

    def imap_unordered(
        self, function: Callable[[Any], Any], tasks: Sequence[tuple[int, Any]]
    ) -> Iterator[tuple[int, Any]]:
        """``(index, function(task))`` in completion order."""
        if not tasks:
            return
        ray = self._ray()
        function_ref = ray.put(function)
        pending = [self._remote.remote(function_ref, index, task) for index, task in tasks]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                try:
                    index, result = ray.get(done[0])
                except ray.exceptions.RayTaskError as err:
                    cause = getattr(err, "cause", None)
                    if not isinstance(cause, Exception):
                        raise
                    raise cause from _RemoteTraceback(str(err))
                yield index, result
        finally:
            if pending:  # an exception, Ctrl-C, or the caller stopped iterating
                _cancel(ray, pending)

    def close(self) -> None:
        """Shut Ray down if this backend started it (a cluster keeps running)."""
        if self._started:
            import ray

            ray.shutdown()
            self._started = False
            self._remote = None

    def terminate(self) -> None:
        """As :meth:`close`: the tasks were already cancelled."""
        self.close()
