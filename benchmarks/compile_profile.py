"""Which numba functions a command compiles, and how long each takes (CPU seconds).

Runs a ``radar-ego`` command in this process with a listener on numba's compile events
and prints, for every compiled specialisation, its own compile time (nested compiles of
the functions it calls subtracted) and its total, by kernel family; then the command's
CPU time outside compilation. Run it with an empty cache to see a first run::

    NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/compile_profile.py demo --no-animation

Arguments after the script name are the command's (default ``demo --no-animation``).
Everything compiles in this process (no second process,
:mod:`radar_ego_env.evaluation.runtime.warmup`), so that every compilation is seen.
"""

from __future__ import annotations

import contextlib
import io
import sys
import time
from collections import defaultdict

from numba.core import event


class _CompileListener(event.Listener):
    """Self and total CPU time of each compiled specialisation (a stack of open events)."""

    def __init__(self) -> None:
        self.stack: list[list] = []  # [key, start, child seconds]
        self.rows: list[tuple[str, str, float, float]] = []
        self.parents: list[str] = []  # the nearest package function that caused each compile
        self.row_parents: list[str] = []

    @staticmethod
    def _key(ev: event.Event) -> tuple[str, str]:
        dispatcher = ev.data["dispatcher"]
        py_func = getattr(dispatcher, "py_func", None)
        module = getattr(py_func, "__module__", "") or ""
        name = getattr(py_func, "__qualname__", None) or str(dispatcher)
        args = ", ".join(str(a) for a in ev.data["args"])
        return f"{module}.{name}", args

    def on_start(self, ev: event.Event) -> None:
        self.stack.append([self._key(ev), time.process_time(), 0.0])
        package = (k[0][0] for k in reversed(self.stack[:-1]) if k[0][0].startswith("radar_"))
        self.parents.append(next(package, ""))

    def on_end(self, ev: event.Event) -> None:
        key, start, child = self.stack.pop()
        total = time.process_time() - start
        if self.stack:
            self.stack[-1][2] += total
        self.rows.append((key[0], key[1], total - child, total))
        self.row_parents.append(self.parents.pop())


def _family(name: str) -> str:
    if "estimation._async" in name:
        return "filter"
    if "estimation._compiled_multi" in name:
        return "multi-estimator"
    if "estimation._compiled" in name or "estimation.ransac" in name or "estimation.model" in name:
        return "estimator"
    if "radar_ego_env.radar" in name:
        return "radar"
    if name.startswith("radar_ego_env"):
        return "other package"
    return "numba/numpy overloads"


def main(argv: list[str]) -> int:
    from radar_ego_env.cli import main as cli_main
    from radar_ego_env.evaluation.runtime import warmup

    warmup.warm_up_kernels = lambda: False  # all in this process: every compile listened to

    listener = _CompileListener()
    event.register("numba:compile", listener)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    with contextlib.redirect_stdout(io.StringIO()):
        status = cli_main(argv or ["demo", "--no-animation"])
    cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    event.unregister("numba:compile", listener)

    families: dict[str, float] = defaultdict(float)
    counts: dict[tuple[str, str], int] = defaultdict(int)
    for name, _args, own, _total in listener.rows:
        families[_family(name)] += own
        counts[(name, _args)] += 1
    compile_cpu = sum(own for *_, own, _ in listener.rows)
    print(f"command: {' '.join(argv) or 'demo --no-animation'} (exit {status})")
    print(f"CPU {cpu:.1f} s, wall {wall:.1f} s; compiling {compile_cpu:.1f} s CPU, the rest "
          f"{cpu - compile_cpu:.1f} s")  # fmt: skip
    for family, seconds in sorted(families.items(), key=lambda kv: -kv[1]):
        print(f"  {family:24s} {seconds:6.2f} s")
    print("specialisations by own compile time (s own / s total):")
    rows = sorted(listener.rows, key=lambda r: -r[2])
    for name, args, own, total in rows:
        if own < 0.05:
            continue
        print(f"  {own:6.2f} {total:6.2f}  {name}({args[:100]})")
    by_function: dict[str, int] = defaultdict(int)
    for name, _args in counts:
        by_function[name] += 1
    caused: dict[str, float] = defaultdict(float)
    for (name, _args, own, _total), parent in zip(listener.rows, listener.row_parents, strict=True):
        caused[name if name.startswith("radar_ego_env") else parent or name] += own
    print("own compile time with the numba/NumPy overloads each package function needed:")
    for name, seconds in sorted(caused.items(), key=lambda kv: -kv[1]):
        if seconds >= 0.05:
            print(f"  {seconds:6.2f}  {name}")
    repeated = {n: k for n, k in by_function.items() if k > 1 and n.startswith("radar_ego_env")}
    if repeated:
        print("package functions compiled for more than one signature:")
        for name, k in sorted(repeated.items()):
            print(f"  {k} x {name}")
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
