"""Estimator speed, as ratios against baselines measured in the same run.

1. One typical cycle (4 corner radars, 200 detections, a quarter of them moving): the
   whole RANSAC + ODR-3DOF ``estimate`` against ``odrpack`` (ODRPACK95) doing the ODR
   refinement alone on the same inliers. Goal: ratio <= 0.5.
2. ``estimate_batch`` against a loop over ``estimate`` on 100-detection cycles, same
   results. Goal: >= 5x the throughput.

Run: ``python benchmarks/bench_estimator.py [--repeats 30]``. Timings interleave the
contenders and report medians, so load on the machine affects both alike.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import odrpack

from radar_ego_env.estimation import EgoMotionEstimator, stack_cycles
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


def make_cycle(rng: np.random.Generator, n: int, moving_fraction: float, state: np.ndarray):
    sensor = rng.integers(0, 4, n)
    az = rng.uniform(-np.deg2rad(40), np.deg2rad(40), n)
    theta = MOUNTS[sensor, 2] + az
    vr = stationary_radial_velocity(state, theta, MOUNTS[sensor, 0], MOUNTS[sensor, 1])
    vr = vr + SIGMA_V * rng.standard_normal(n)
    az = az + SIGMA_AZ * rng.standard_normal(n)
    k = int(moving_fraction * n)
    vr[:k] = rng.uniform(vr.min(), vr.max(), k)  # moving targets: other radial velocities
    return sensor, az, vr


def odrpack_refinement(sensor, az, vr, inliers, start):
    x, y = MOUNTS[sensor[inliers], 0], MOUNTS[sensor[inliers], 1]
    theta = MOUNTS[sensor[inliers], 2] + az[inliers]

    def f(th, b):
        return -(b[0] * (x * np.sin(th) - y * np.cos(th)) + b[1] * np.cos(th) + b[2] * np.sin(th))

    return odrpack.odr_fit(
        f, theta, vr[inliers], start, weight_x=1 / SIGMA_AZ**2, weight_y=1 / SIGMA_V**2
    )


def timed(fn, inner: int) -> float:
    t0 = time.perf_counter()
    for _ in range(inner):
        fn()
    return (time.perf_counter() - t0) / inner


def bench_single(repeats: int, inner: int = 20) -> dict[str, float]:
    rng = np.random.default_rng(0)
    state = np.array([0.2, 15.0, 0.3])
    cycles = [make_cycle(rng, 200, 0.25, state) for _ in range(8)]
    est = EgoMotionEstimator(MOUNTS, dof=3, solver="odr", seed=0)
    results = [est.estimate(*c) for c in cycles]
    ours, theirs = [], []
    start = np.array([0.0, 14.0, 0.0])
    for rep in range(repeats):
        c, r = cycles[rep % len(cycles)], results[rep % len(cycles)]
        ours.append(timed(lambda c=c: est.estimate(*c), inner))
        theirs.append(timed(lambda c=c, r=r: odrpack_refinement(*c, r.stationary, start), inner))
    t_ours, t_theirs = statistics.median(ours), statistics.median(theirs)
    return {"estimate_ms": t_ours * 1e3, "odrpack_ms": t_theirs * 1e3, "ratio": t_ours / t_theirs}


def bench_batch(repeats: int, cycles: int = 200) -> dict[str, float]:
    rng = np.random.default_rng(1)
    state = np.array([np.deg2rad(15), 10.0, 0.0])
    data = [make_cycle(rng, 100, 0.25, state) for _ in range(cycles)]
    S, A, V, M = stack_cycles(data)
    loop_t, batch_t = [], []
    for _ in range(repeats):
        est = EgoMotionEstimator(MOUNTS, seed=3)
        t0 = time.perf_counter()
        loop = [est.estimate(*c) for c in data]
        loop_t.append(time.perf_counter() - t0)
        est = EgoMotionEstimator(MOUNTS, seed=3)
        t0 = time.perf_counter()
        batch = est.estimate_batch(S, A, V, mask=M)
        batch_t.append(time.perf_counter() - t0)
    same = all(np.allclose(batch.state[i], r.state, rtol=1e-9) for i, r in enumerate(loop))
    tl, tb = statistics.median(loop_t), statistics.median(batch_t)
    return {
        "loop_us_per_cycle": tl / cycles * 1e6,
        "batch_us_per_cycle": tb / cycles * 1e6,
        "speedup": tl / tb,
        "same_results": float(same),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    single = bench_single(args.repeats)
    print(
        f"single cycle (200 detections, 25% moving): estimate {single['estimate_ms']:.3f} ms, "
        f"odrpack ODR alone {single['odrpack_ms']:.3f} ms, ratio {single['ratio']:.2f} "
        f"(goal <= 0.5)"
    )
    batch = bench_batch(max(3, args.repeats // 6))
    print(
        f"batch (200 cycles x 100 detections): loop {batch['loop_us_per_cycle']:.0f} us/cycle, "
        f"estimate_batch {batch['batch_us_per_cycle']:.0f} us/cycle, speedup "
        f"{batch['speedup']:.1f}x (goal >= 5x), same results: {bool(batch['same_results'])}"
    )


if __name__ == "__main__":
    main()
