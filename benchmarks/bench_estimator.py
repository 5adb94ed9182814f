"""Estimator speed, as ratios against baselines measured in the same run.

1. One typical cycle (4 corner radars, 150 stationary detections and 50 of clutter): the
   whole RANSAC + ODR-3DOF ``estimate`` against ``odrpack`` (ODRPACK95) doing the ODR
   refinement alone on the same inliers. Goal: ratio <= 0.06 (compiled kernel).
2. ``estimate_batch`` (compiled kernel, one thread, CPU time) on 200 cycles of 100 detections
   (75 stationary, 25 clutter)
   against a loop over ``estimate`` of the NumPy reference (goal >= 10x) and against a
   loop over the compiled ``estimate`` (goal >= 1.5x), same results; and the wall time
   with the adaptive threads (``threads=None``: two on an idle 2-core machine).
3. Start-up: a new process's import, construction and first ``estimate``, with a cold
   numba cache (a fresh ``NUMBA_CACHE_DIR``) and then warm (goal <= 1 s).

Run: ``python benchmarks/bench_estimator.py [--repeats 30] [--no-startup]``. Timings
interleave the contenders and report medians; single-threaded contenders are timed in
CPU time of this process (``time.process_time``, which other processes on a shared
machine barely disturb), the batch with adaptive threads and start-up in wall time too.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import odrpack

from radar_ego_env.estimation import EgoMotionEstimator, numba_available, stack_cycles
from radar_ego_env.estimation.model import stationary_radial_velocity

MOUNTS = np.array(
    [
        [5.0, 1.0, np.deg2rad(45)],
        [5.0, -1.0, np.deg2rad(-45)],
        [0.0, 1.0, np.deg2rad(135)],
        [0.0, -1.0, np.deg2rad(-135)],
    ]
)
SIGMA_AZ, SIGMA_V = np.deg2rad(1.0), 0.1


def make_cycle(rng: np.random.Generator, n_stationary: int, n_clutter: int, state: np.ndarray):
    """One cycle of the 4 corner radars: ``n_stationary`` stationary targets (noisy
    Doppler and azimuth) and ``n_clutter`` detections with radial velocities uniform over
    the stationary ones' span (clutter, moving targets), in random order."""
    n = n_stationary + n_clutter
    sensor = rng.integers(0, 4, n)
    az = rng.uniform(-np.deg2rad(40), np.deg2rad(40), n)
    theta = MOUNTS[sensor, 2] + az
    vr = stationary_radial_velocity(state, theta, MOUNTS[sensor, 0], MOUNTS[sensor, 1])
    vr = vr + SIGMA_V * rng.standard_normal(n)
    az = az + SIGMA_AZ * rng.standard_normal(n)
    clutter = rng.permutation(n)[:n_clutter]
    vr[clutter] = rng.uniform(vr.min(), vr.max(), n_clutter)
    return sensor, az, vr


def odrpack_refinement(sensor, az, vr, inliers, start):
    x, y = MOUNTS[sensor[inliers], 0], MOUNTS[sensor[inliers], 1]
    theta = MOUNTS[sensor[inliers], 2] + az[inliers]

    def f(th, b):
        return -(b[0] * (x * np.sin(th) - y * np.cos(th)) + b[1] * np.cos(th) + b[2] * np.sin(th))

    return odrpack.odr_fit(
        f, theta, vr[inliers], start, weight_x=1 / SIGMA_AZ**2, weight_y=1 / SIGMA_V**2
    )


def timed(fn, inner: int, clock=time.process_time) -> float:
    t0 = clock()
    for _ in range(inner):
        fn()
    return (clock() - t0) / inner


def bench_single(repeats: int, inner: int = 20) -> dict[str, float]:
    rng = np.random.default_rng(0)
    state = np.array([0.2, 15.0, 0.3])
    cycles = [make_cycle(rng, 150, 50, state) for _ in range(8)]
    fast = EgoMotionEstimator(MOUNTS, dof=3, solver="odr", seed=0)
    ref = EgoMotionEstimator(MOUNTS, dof=3, solver="odr", seed=0, kernel="numpy")
    results = [fast.estimate(*c) for c in cycles]
    ours, numpy_ref, theirs = [], [], []
    start = np.array([0.0, 14.0, 0.0])
    for rep in range(repeats):
        c, r = cycles[rep % len(cycles)], results[rep % len(cycles)]
        ours.append(timed(lambda c=c: fast.estimate(*c), inner))
        theirs.append(timed(lambda c=c, r=r: odrpack_refinement(*c, r.stationary, start), inner))
        numpy_ref.append(timed(lambda c=c: ref.estimate(*c), max(1, inner // 4)))
    t_ours, t_theirs, t_ref = (statistics.median(x) for x in (ours, theirs, numpy_ref))
    return {
        "kernel": fast.kernel,
        "estimate_ms": t_ours * 1e3,
        "numpy_ms": t_ref * 1e3,
        "odrpack_ms": t_theirs * 1e3,
        "ratio": t_ours / t_theirs,
        "numpy_ratio": t_ref / t_theirs,
    }


def bench_batch(repeats: int, cycles: int = 200) -> dict[str, float]:
    rng = np.random.default_rng(1)
    state = np.array([np.deg2rad(15), 10.0, 0.0])
    data = [make_cycle(rng, 75, 25, state) for _ in range(cycles)]
    S, A, V, M = stack_cycles(data)
    times: dict[str, list[float]] = {"numpy loop": [], "loop": [], "batch": [], "batch1": []}
    for _ in range(repeats):
        for name in times:
            kernel = "numpy" if name == "numpy loop" else "auto"
            est = EgoMotionEstimator(
                MOUNTS, seed=3, kernel=kernel, threads=1 if name == "batch1" else None
            )
            # wall time for the batch that may use threads, CPU time for the others
            clock = time.perf_counter if name == "batch" else time.process_time
            t0 = clock()
            if name.endswith("loop"):
                out = [est.estimate(*c) for c in data]
            else:
                out = est.estimate_batch(S, A, V, mask=M)
            times[name].append(clock() - t0)
            if name == "numpy loop":
                ref = out
            elif name == "batch":
                batch = out
    same = all(np.allclose(batch.state[i], r.state, rtol=1e-9) for i, r in enumerate(ref))
    same &= all(
        np.array_equal(batch.stationary[i, : len(r.stationary)], r.stationary)
        for i, r in enumerate(ref)
    )
    t = {k: statistics.median(v) / cycles * 1e6 for k, v in times.items()}
    return {
        "kernel": batch.kernel,
        **{f"{k}_us": v for k, v in t.items()},
        "vs_numpy_loop": t["numpy loop"] / t["batch1"],
        "vs_loop": t["loop"] / t["batch1"],
        "threads_gain": t["batch1"] / t["batch"],
        "same_results": float(same),
    }


STARTUP = """
import time
t0 = time.perf_counter()
import numpy as np
from radar_ego_env.estimation import EgoMotionEstimator
m = np.array([[5.0, 1.0, 0.785], [5.0, -1.0, -0.785], [0.0, 1.0, 2.36], [0.0, -1.0, -2.36]])
rng = np.random.default_rng(0)
s, a, v = rng.integers(0, 4, 200), rng.uniform(-0.7, 0.7, 200), rng.uniform(-9.0, 9.0, 200)
r = EgoMotionEstimator(m).estimate(s, a, v)
print(time.perf_counter() - t0, time.process_time(), r.kernel)
"""


def bench_startup() -> dict[str, float]:
    """Seconds from a new interpreter's first statement to its first estimate's result
    (wall and CPU time of that process), and the whole process's wall time."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        for name in ("cold", "warm", "warm again"):
            t0 = time.perf_counter()
            line = subprocess.run(
                [sys.executable, "-c", STARTUP], env=env, check=True, capture_output=True, text=True
            ).stdout.split()
            out[f"{name}_s"] = float(line[0])
            out[f"{name}_cpu_s"] = float(line[1])
            out[f"{name}_process_s"] = time.perf_counter() - t0
            out["kernel"] = line[2]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--no-startup", action="store_true", help="skip the start-up runs")
    args = parser.parse_args()
    print(f"numba available: {numba_available()}; load average {os.getloadavg()[0]:.1f}")
    single = bench_single(args.repeats)
    print(
        f"single cycle (4 radars, 150 stationary + 50 clutter detections), "
        f"kernel={single['kernel']}: estimate {single['estimate_ms'] * 1e3:.0f} us, odrpack ODR "
        f"alone {single['odrpack_ms']:.3f} ms: ratio {single['ratio']:.3f} (goal <= 0.06); "
        f"NumPy reference {single['numpy_ms']:.3f} ms "
        f"({single['numpy_ratio']:.2f}x odrpack)"
    )
    batch = bench_batch(max(3, args.repeats // 6))
    print(
        f"batch (200 cycles x 100 detections), kernel={batch['kernel']}: estimate_batch with "
        f"one thread {batch['batch1_us']:.1f} us/cycle (CPU); loop of NumPy-reference estimate "
        f"{batch['numpy loop_us']:.0f} us/cycle: {batch['vs_numpy_loop']:.1f}x (goal >= 10x); "
        f"loop of compiled estimate {batch['loop_us']:.1f} us/cycle: {batch['vs_loop']:.2f}x "
        f"(goal >= 1.5x); adaptive threads {batch['batch_us']:.1f} us/cycle wall "
        f"({batch['threads_gain']:.2f}x one thread's CPU time); same results: "
        f"{bool(batch['same_results'])}"
    )
    if not args.no_startup:
        st = bench_startup()
        print(
            f"start-up to the first estimate (kernel={st['kernel']}), wall (CPU): cold cache "
            f"{st['cold_s']:.1f} s ({st['cold_cpu_s']:.1f} s), warm {st['warm_s']:.2f} s "
            f"({st['warm_cpu_s']:.2f} s), again {st['warm again_s']:.2f} s "
            f"({st['warm again_cpu_s']:.2f} s) (goal <= 1 s); whole processes "
            f"{st['cold_process_s']:.1f}, {st['warm_process_s']:.2f} s"
        )


if __name__ == "__main__":
    main()
