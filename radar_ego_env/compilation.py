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
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO

__all__ = [
    "ANNOUNCE_AFTER_S",
    "CompileTimer",
    "announce_compilation",
    "announce_compilations",
    "compile_seconds",
    "compile_summary",
]

#: seconds after which a load-or-compile is announced as compiling: loading from the cache
#: takes 0.1-0.5 s (up to about 1 s on a very busy machine), compiling 10 s or more
ANNOUNCE_AFTER_S = 2.0

_stream: TextIO | None = None
_seconds: dict[str, float] = {}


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
    parts = [f"{what} ({seconds:.1f} s)" for what, seconds in spent.items()]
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
    block ends say how long it took (recorded in :func:`compile_seconds`)."""
    stream = _stream
    start = time.perf_counter()
    timer = threading.Timer(
        after_s,
        lambda: (
            stream is not None
            and print(f"compiling {what} (first run on this machine) ...", file=stream, flush=True)
        ),
    )
    timer.daemon = True
    timer.start()
    handle = CompileTimer()
    try:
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
