"""The compilation announcements: a block that outlasts the delay (numba compiling) is
announced while it runs and timed when done; a quick one (a cache load) says nothing; a
library that was not asked to print prints nothing."""

from __future__ import annotations

import contextlib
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


def test_the_summary_line_lists_what_this_process_compiled() -> None:
    before = compilation.compile_seconds()
    assert compilation.compile_summary(before) is None  # nothing since: a warm run says nothing
    with compilation.announce_compilation("the first kernels", after_s=60.0) as timer:
        timer.compiled = True
    with compilation.announce_compilation("the second kernels", after_s=60.0) as timer:
        timer.compiled = True
    with compilation.announce_compilation("the loaded kernels", after_s=60.0) as timer:
        timer.compiled = False
    line = compilation.compile_summary(before)
    assert line.startswith("compiled the first kernels (")
    assert " s) and the second kernels (" in line
    assert "loaded" not in line
    assert line.endswith("first run on this machine only, not in the times above")


def test_each_kernel_family_is_announced_by_its_own_name_when_first_needed(monkeypatch) -> None:
    """The estimator, the asynchronous filter and the compiled radar model each load (or
    compile) their kernels in their constructor, inside an announcement of their own: so
    no timed step compiles, and a first run says what it is waiting for."""
    import numpy as np

    from radar_ego_env.estimation import EgoMotionEstimator, _async_kernels
    from radar_ego_env.estimation import kernels as estimator_kernels
    from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
    from radar_ego_env.radar import RadarSensorModel
    from radar_ego_env.radar import kernels as radar_kernels

    if not estimator_kernels.numba_available():
        pytest.skip("numba not installed")
    announced = []

    @contextlib.contextmanager
    def recording(what, after_s=compilation.ANNOUNCE_AFTER_S):
        announced.append(what)
        yield compilation.CompileTimer()

    for module in (estimator_kernels, _async_kernels, radar_kernels):
        monkeypatch.setattr(module, "announce_compilation", recording)
    monkeypatch.setattr(estimator_kernels, "_prepared", False)
    monkeypatch.setattr(_async_kernels, "_prepared", False)
    monkeypatch.setattr(radar_kernels, "_COMPILED", None)
    mounts = np.array([[3.5, 0.8, 0.7], [3.5, -0.8, -0.7]])
    EgoMotionEstimator(mounts)
    assert announced == ["the estimator kernels"]
    AsyncEgoMotionFilter(mounts)
    assert announced == ["the estimator kernels", "the filter kernels"]
    RadarSensorModel()
    assert announced[-1] == "the radar kernels"
    RadarSensorModel(kernel="numpy")  # the reference needs no kernels
    EgoMotionEstimator(mounts)  # once a process
    assert len(announced) == 3


@pytest.mark.slow
def test_a_first_demo_announces_each_family_and_reports_compilation_apart(tmp_path) -> None:
    """On a terminal and an empty numba cache, ``radar-ego demo`` prints a first line at
    once, a "compiling ..." line for each kernel family while it compiles, then the
    summary with the estimator time per cycle free of compilation and a line saying what
    was compiled; the same command with the cache warm says nothing of compiling."""
    import os
    import pty
    import re
    import subprocess
    import sys

    def demo() -> tuple[str, str]:
        primary, secondary = pty.openpty()  # stderr a terminal: announcements on
        env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
        try:
            run = subprocess.run(
                [sys.executable, "-m", "radar_ego_env", "demo", "--duration", "2",
                 "--no-animation", "--out", str(tmp_path / "demo")],
                stdout=subprocess.PIPE, stderr=secondary, env=env, text=True, timeout=900,
            )  # fmt: skip
            os.close(secondary)
            err = b""
            while True:
                try:
                    chunk = os.read(primary, 65536)
                except OSError:  # the terminal closed
                    break
                if not chunk:
                    break
                err += chunk
        finally:
            os.close(primary)
        assert run.returncode == 0, err
        return run.stdout, err.decode().replace("\r\n", "\n")

    out, err = demo()
    assert out.startswith("running one RadarEgo/highway-fast-v0 episode")
    compiling = [line for line in err.splitlines() if line.startswith("compiling ")]
    for family in ("the estimator kernels", "the filter kernels", "the radar kernels"):
        # the radar's and the filter's in a second process, announced together at once
        assert any(family in line and "(first run on this machine) ..." in line
                   for line in compiling), err  # fmt: skip
        assert re.search(f"compiled {family} in [0-9.]+ s", err)
    assert re.search(r"\ncompiled the .* kernels \([0-9.]+ s\).*not in the times above\n", out)
    warm_out, warm_err = demo()
    assert "compil" not in warm_err and "compiled" not in warm_out

    # the same episode and table (the time per cycle aside) whether its kernels were
    # compiled in the process or loaded from the cache
    def table(text: str) -> str:
        body = text[text.index("RadarEgo demo:") :].split("\nwrote")[0].split("\ncompiled ")[0]
        return re.sub(r"estimator time per cycle.*\n", "", body)

    assert table(out) == table(warm_out)
    assert re.search(r"estimator time per cycle +[0-9.]+ ms", out)


def test_is_cached_says_whether_the_cache_holds_the_kernel_for_its_source_now(tmp_path) -> None:
    """Without compiling: False before the first call, True once compiled and cached,
    False again when the source changes (numba would recompile)."""
    import importlib.util

    pytest.importorskip("numba")
    source = tmp_path / "cached_probe_kernels.py"
    code = "import numba\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n"
    source.write_text(code)

    loads = iter(range(100))

    def load():
        spec = importlib.util.spec_from_file_location(f"cached_probe_{next(loads)}", source)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        return module.twice

    twice = load()
    if twice.stats.cache_path is None:
        pytest.skip("numba caches nothing here")
    assert compilation.is_cached(twice) is False
    assert twice(2.0) == 4.0
    assert compilation.is_cached(twice) is True
    assert compilation.is_cached(load()) is True  # a new process's view: loaded, not compiled
    source.write_text(code.replace("2 * x", "3 * x"))
    assert compilation.is_cached(load()) is False


@pytest.fixture
def _no_second_process(monkeypatch):
    monkeypatch.setattr(compilation, "_second", None)
    monkeypatch.setattr(compilation, "_pending", [])
    monkeypatch.setattr(compilation, "_meanwhile", [])
    monkeypatch.setattr(compilation, "_elsewhere", set())
    monkeypatch.setattr(compilation, "_lines", None)  # each second process gets its own


@pytest.mark.usefixtures("_no_second_process")
def test_a_family_compiled_in_a_second_process_is_waited_for_and_reported_apart() -> None:
    """The block of a family the second process compiles does this process's own
    compiling first, then waits for the child's line, and counts the child's seconds as
    compiled "in a second process"; a family the child only loaded is not reported."""
    import sys

    stream = _Terminal()
    compilation.announce_compilations(stream)
    child = (
        "import sys, time; time.sleep(0.2); print('the far kernels\\t1.5', flush=True); "
        "print('the loaded far kernels\\t0.000', flush=True)"
    )
    order = []
    before = compilation.compile_seconds()
    compilation.compile_in_second_process(
        ["the far kernels", "the loaded far kernels"], [sys.executable, "-c", child],
        meanwhile=[lambda: order.append("meanwhile")],
    )  # fmt: skip
    assert stream.getvalue().startswith(
        "compiling the far kernels and the loaded far kernels in a second process "
        "(first run on this machine) ..."
    )
    with compilation.announce_compilation("the far kernels", after_s=60.0) as timer:
        order.append("block")
        assert timer.compiled is False  # a load from the cache here
    with compilation.announce_compilation("the loaded far kernels", after_s=60.0) as timer:
        timer.compiled = False
    assert order == ["meanwhile", "block"]
    assert "compiled the far kernels in 1.5 s in a second process" in stream.getvalue()
    line = compilation.compile_summary(before)
    assert line.startswith("compiled the far kernels (1.5 s in a second process)")
    assert "loaded" not in line


@pytest.mark.usefixtures("_no_second_process")
def test_a_second_process_that_fails_leaves_the_compiling_here() -> None:
    import sys

    compilation.compile_in_second_process(
        ["the lost kernels"], [sys.executable, "-c", "raise SystemExit(3)"]
    )
    with compilation.announce_compilation("the lost kernels", after_s=60.0) as timer:
        assert timer.compiled is None  # not waited for: compiled (or loaded) here
        timer.compiled = True
    assert "the lost kernels" in compilation.compile_seconds()


@pytest.mark.usefixtures("_no_second_process")
def test_a_stuck_second_process_is_ended_and_its_families_compiled_here(monkeypatch) -> None:
    import sys

    monkeypatch.setattr(compilation, "SECOND_PROCESS_WAIT_S", 0.5)
    compilation.compile_in_second_process(
        ["the stuck kernels"], [sys.executable, "-c", "import time; time.sleep(60)"]
    )
    child = compilation._second
    start = time.perf_counter()
    with compilation.announce_compilation("the stuck kernels", after_s=60.0) as timer:
        assert timer.compiled is None  # not waited for any longer: compiled here
    assert time.perf_counter() - start < 30.0
    assert child.wait(timeout=30) != 0  # ended, not left running
