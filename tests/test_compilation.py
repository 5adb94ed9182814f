"""The compilation announcements: a block that outlasts the delay (numba compiling) is
announced while it runs and timed when done; a quick one (a cache load) says nothing; a
library that was not asked to print prints nothing."""

from __future__ import annotations

import io
import time

import pytest

from radar_ego_env import compilation


@pytest.fixture(autouse=True)
def _restore_announcements():
    yield
    compilation.announce_compilations(io.StringIO())  # not a terminal: off again


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_slow_block_is_announced_while_it_runs_and_timed() -> None:
    stream = _Terminal()
    compilation.announce_compilations(stream)
    seen_while_running = []
    before = compilation.compile_seconds().get("the test kernels", 0.0)
    with compilation.announce_compilation("the test kernels", after_s=0.01):
        for _ in range(500):  # wait (at most 5 s) for the announcement, then look
            if "compiling" in stream.getvalue():
                break
            time.sleep(0.01)
        seen_while_running.append(stream.getvalue())
    lines = stream.getvalue().splitlines()
    assert seen_while_running[0].startswith("compiling the test kernels (first run")
    assert lines[0] == "compiling the test kernels (first run on this machine) ..."
    assert lines[1].startswith("compiled the test kernels in ")
    assert compilation.compile_seconds()["the test kernels"] > before


def test_a_quick_block_or_a_cache_load_says_nothing() -> None:
    stream = _Terminal()
    compilation.announce_compilations(stream)
    with compilation.announce_compilation("the quick kernels", after_s=60.0):
        pass
    with compilation.announce_compilation("the cached kernels", after_s=60.0) as timer:
        timer.compiled = False  # the caller knows it was loaded from the cache, however slow
    assert stream.getvalue() == ""
    assert "the quick kernels" not in compilation.compile_seconds()
    assert "the cached kernels" not in compilation.compile_seconds()


def test_announcements_only_on_a_terminal_unless_asked() -> None:
    log = io.StringIO()  # a pipe or a log file: no announcements by default
    compilation.announce_compilations(log)
    with compilation.announce_compilation("the piped kernels", after_s=60.0) as timer:
        timer.compiled = True
    assert log.getvalue() == ""
    assert "the piped kernels" in compilation.compile_seconds()  # still recorded
    compilation.announce_compilations(log, terminal_only=False)
    with compilation.announce_compilation("the logged kernels", after_s=60.0) as timer:
        timer.compiled = True
    assert log.getvalue().startswith("compiled the logged kernels in ")
