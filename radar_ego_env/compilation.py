"""Saying so while numba compiles: the first run on a machine waits for its kernels.

numba compiles a kernel the first time a process needs it and keeps the result in its
cache (``NUMBA_CACHE_DIR``, or ``__pycache__`` beside the package); every later process
loads it in a fraction of a second. On a machine whose cache is empty (a new virtual
environment, CI, a container, a fresh worker node) the first run therefore spends some
seconds compiling. Code that triggers a compilation wraps it in
:func:`announce_compilation`, so that the wait is explained and timed apart from the
work: the estimator does it when it is constructed (``kernels.prepare_compiled``), so
no timing of its estimates includes compilation.

Announcements are off by default (a library does not print); the command line turns
them on for a terminal with :func:`announce_compilations`. A block that takes less than
:data:`ANNOUNCE_AFTER_S` (a cache load) prints nothing; a longer one prints
``compiling the estimator kernels (first run on this machine) ...`` while it runs and
``compiled ... in 14.2 s`` when it is done. Each kernel family is announced by its own
name when it is first needed: "the estimator kernels" (an estimator is constructed), "the
filter kernels" (an asynchronous filter), "the radar kernels" (a radar model that runs the
compiled sampling pass). Commands time their work after these, and say what was compiled
in their summary (:func:`compile_summary`).

A command can have some families compiled in a second process meanwhile (a machine's
second core; :func:`compile_in_second_process`, where the run's kernels are known:
:mod:`radar_ego_env.evaluation.runtime.warmup`): that process fills numba's on-disk cache,
and the announced block of such a family first waits for it, then loads the kernels from
the cache. :func:`is_cached` tells, without compiling, whether the cache holds a kernel.
"""

from __future__ import annotations

import atexit
import hashlib
import inspect
import os
import pickle
import queue
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, TextIO

__all__ = [
    "ANNOUNCE_AFTER_S",
    "CompileTimer",
    "announce_compilation",
    "announce_compilations",
    "compile_in_second_process",
    "compile_seconds",
    "compile_summary",
    "is_cached",
]

#: seconds after which a load-or-compile is announced as compiling: loading from the cache
#: takes 0.1-0.5 s (up to about 1 s on a very busy machine), compiling 10 s or more
ANNOUNCE_AFTER_S = 2.0
#: longest wait for one family from the second process (its compiling took 50 s on a
#: machine shared 3-fold); then it is ended and this process compiles what is left
SECOND_PROCESS_WAIT_S = 900.0

_stream: TextIO | None = None
_seconds: dict[str, float] = {}
_elsewhere: set[str] = set()  # families compiled in the second process (the summary says so)
_second: subprocess.Popen[str] | None = None  # compile_in_second_process's child
_second_parent = 0  # the pid that started it (a forked worker neither reads nor ends it)
_pending: list[str] = []  # the families it compiles that it has not reported yet
_lines: queue.Queue[str | None] = queue.Queue()  # its stdout's lines (None: it ended)
_meanwhile: list[Callable[[], object]] = []  # this process's own compiling, done while waiting


def announce_compilations(stream: TextIO | None = None, *, terminal_only: bool = True) -> None:
    """Print compilation announcements to ``stream`` (default ``sys.stderr``) from now on;
    with ``terminal_only``, only when that stream is a terminal (not into logs or pipes).
    ``announce_compilations(None, terminal_only=False)`` with ``sys.stderr`` not a terminal,
    or any call with a non-terminal and ``terminal_only``, turns them off."""
    global _stream
    stream = sys.stderr if stream is None else stream
    is_terminal = bool(getattr(stream, "isatty", lambda: False)())
    _stream = stream if (is_terminal or not terminal_only) else None


def compile_seconds() -> dict[str, float]:
    """Seconds this process spent in announced blocks that took longer than
    :data:`ANNOUNCE_AFTER_S` (compiling, not loading from the cache), by what they
    compiled: for reporting compilation apart from the work."""
    return dict(_seconds)


def compile_summary(before: dict[str, float] | None = None) -> str | None:
    """One line on what this process compiled (since ``before``, a
    :func:`compile_seconds` taken earlier), for a command's summary: ``"compiled the
    estimator kernels (14.2 s) and the radar kernels (9.8 s): first run on this machine
    only, not in the times above"``; None when nothing was compiled (a warm cache)."""
    before = before or {}
    spent = {w: s - before.get(w, 0.0) for w, s in _seconds.items() if s > before.get(w, 0.0)}
    if not spent:
        return None
    parts = [
        f"{what} ({seconds:.1f} s{' in a second process' if what in _elsewhere else ''})"
        for what, seconds in spent.items()
    ]
    listed = parts[0] if len(parts) == 1 else f"{', '.join(parts[:-1])} and {parts[-1]}"
    return f"compiled {listed}: first run on this machine only, not in the times above"


class CompileTimer:
    """What :func:`announce_compilation` yields: set ``compiled`` in the block when the
    caller knows whether it compiled (e.g. from the numba dispatcher's ``stats``); left
    None, a block slower than the announcement delay counts as compiling."""

    compiled: bool | None = None


@contextmanager
def announce_compilation(what: str, after_s: float = ANNOUNCE_AFTER_S) -> Iterator[CompileTimer]:
    """Run the block; if it is still running after ``after_s`` seconds (numba compiles
    rather than loads ``what``), say so on the announcement stream, and when a compiling
    block ends say how long it took (recorded in :func:`compile_seconds`). A family the
    second process compiles (:func:`compile_in_second_process`) is waited for first."""
    elsewhere = what in _pending and os.getpid() == _second_parent
    if elsewhere:  # this process's own compiling first, while the other one works
        while _meanwhile:
            _meanwhile.pop(0)()
    stream = _stream
    start = time.perf_counter()
    doing = f"waiting for {what} from the second process" if elsewhere else f"compiling {what}"
    timer = threading.Timer(
        after_s,
        lambda: (
            stream is not None
            and print(f"{doing} (first run on this machine) ...", file=stream, flush=True)
        ),
    )
    timer.daemon = True
    timer.start()
    handle = CompileTimer()
    try:
        if _wait_for_second_process(what):  # compiled there: now a load from the cache
            handle.compiled = False
        yield handle
    finally:
        timer.cancel()
        seconds = time.perf_counter() - start
        compiled = seconds > after_s if handle.compiled is None else handle.compiled
        if compiled:
            _seconds[what] = _seconds.get(what, 0.0) + seconds
            if stream is not None:
                print(
                    f"compiled {what} in {seconds:.1f} s (numba caches them for later runs)",
                    file=stream,
                    flush=True,
                )


def is_cached(dispatcher: Any) -> bool | None:
    """Whether numba's on-disk cache holds ``dispatcher`` (a ``numba.njit(cache=True)``
    function) compiled from its source as it is now, found without compiling or loading
    it: its index file there, written for this source file (numba's stamp of it: the
    SHA-256 of its bytes, or in older numba its modification time and size). None
    when numba caches nothing here or the cache cannot be read."""
    cache_dir = getattr(getattr(dispatcher, "stats", None), "cache_path", None)
    func = getattr(dispatcher, "py_func", None)
    if cache_dir is None or func is None:
        return None
    source = Path(inspect.getfile(func))
    version = f"py{sys.version_info[0]}{sys.version_info[1]}{getattr(sys, 'abiflags', '')}"
    name = f"{source.stem}.{func.__qualname__}-{func.__code__.co_firstlineno}.{version}.nbi"
    index = Path(cache_dir) / name.replace("<", "").replace(">", "")
    if not index.exists():
        return False
    try:
        with index.open("rb") as file:
            pickle.load(file)  # numba's version
            stamp, overloads = pickle.loads(file.read())
        state = source.stat()
        digest = hashlib.sha256(source.read_bytes()).digest()
    except Exception:  # another numba's format: unknown
        return None
    fresh = stamp == digest or stamp == (state.st_mtime, state.st_size)
    return fresh and bool(overloads)


def compile_in_second_process(
    families: Sequence[str],
    command: Sequence[str],
    env: Mapping[str, str] | None = None,
    meanwhile: Sequence[Callable[[], object]] = (),
) -> None:
    """Start ``command``: a child process that compiles ``families`` (names as announced,
    "the radar kernels") into numba's on-disk cache, in that order, and prints one line
    ``<family>\t<seconds compiling, 0 if loaded>`` on its stdout as each is done. From
    now on :func:`announce_compilation` of one of them waits for that line instead of
    compiling it here (then loads it from the cache); a child that fails leaves the
    compiling to this process. ``meanwhile``: this process's own compiling (calls that
    load or compile other families), run when it would first wait for the child, so
    that both work at once. Announced at once (on a terminal). The child is ended when
    this process exits."""
    global _second, _second_parent, _lines
    if _second is not None:
        return
    _second_parent = os.getpid()
    _second = subprocess.Popen(
        list(command), stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
        env=None if env is None else dict(env), text=True,
    )  # fmt: skip
    _pending[:] = list(families)
    _meanwhile[:] = list(meanwhile)
    _lines = queue.Queue()
    threading.Thread(target=_read_lines, args=(_second.stdout, _lines), daemon=True).start()
    atexit.register(_end_second_process)
    if _stream is not None:
        listed = " and ".join(families)
        print(
            f"compiling {listed} in a second process (first run on this machine) ...",
            file=_stream,
            flush=True,
        )


def _wait_for_second_process(what: str) -> bool:
    """Wait for the second process to report ``what`` if it compiles it; True when it
    compiled it (rather than loaded it), its seconds then recorded."""
    if what not in _pending or _second is None:
        return False
    if os.getpid() != _second_parent:  # a forked worker: the child is its parent's
        return False
    compiled = False
    while what in _pending:
        try:
            line = _lines.get(timeout=SECOND_PROCESS_WAIT_S)
        except queue.Empty:  # stuck: end it (no hang), what is left is compiled here
            line = None
            _end_second_process()
        if line is None:  # it ended (or failed): what is left is compiled here
            _pending.clear()
            break
        family, _, seconds = line.rstrip("\n").partition("\t")
        if family not in _pending:
            continue
        _pending.remove(family)
        try:
            spent = float(seconds)
        except ValueError:
            spent = 0.0
        if spent > 0.0:
            _seconds[family] = _seconds.get(family, 0.0) + spent
            _elsewhere.add(family)
            compiled = compiled or family == what
            if _stream is not None:
                print(
                    f"compiled {family} in {spent:.1f} s in a second process "
                    "(numba caches them for later runs)",
                    file=_stream,
                    flush=True,
                )
    return compiled


def _read_lines(stream: Any, lines: queue.Queue[str | None]) -> None:
    """The second process's stdout, line by line, into ``lines``; None when it ends."""
    for line in stream:
        lines.put(line)
    lines.put(None)


def _end_second_process() -> None:
    """At exit: end the second process if it is still compiling."""
    if _second is not None and os.getpid() == _second_parent and _second.poll() is None:
        _second.terminate()
        try:
            _second.wait(timeout=10)
        except subprocess.TimeoutExpired:
            _second.kill()
