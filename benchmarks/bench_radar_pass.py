"""What the compiled radar pass buys: one step's cycles sampled by the numba kernels and by
the NumPy reference, interleaved.

Drives ``RadarEgo/<id>`` (default radars: four, each on its own clock) with seeded random
actions, keeps the cycle requests of every step (the captures between the sub-steps), and
then samples the same requests with ``kernel="numba"`` and ``kernel="numpy"``
(:func:`radar_ego_env.radar.multi_cycle.sample_flat`, the same draws from the same seeded
generator, bit-identical results), alternating the two request by request. Also times the
capture glue that builds the pass's input (:func:`~radar_ego_env.highway.batched_scans.
cycle_inputs`). CPU time of this process; prints medians in microseconds per step.

Usage::

    python benchmarks/bench_radar_pass.py [--base-id lane-keeping-v0] [--steps 30] [--repeat 20]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)
from radar_ego_env.highway import batched_scans, scene
from radar_ego_env.radar.multi_cycle import sample_flat
from radar_ego_env.wrappers import RadarSensor


def captured_steps(base_id: str, steps: int) -> tuple[RadarSensor, list]:
    """The RadarSensor of ``RadarEgo/<base_id>`` and the (static scene, requests) of each
    of ``steps`` random-action steps."""
    captured = []
    build = batched_scans.cycle_inputs

    def keep(static, requests):
        captured.append((static, list(requests)))
        return build(static, requests)

    scene.cycle_inputs = keep
    try:
        env = gym.make(f"RadarEgo/{base_id}")
        env.reset(seed=0)
        env.action_space.seed(0)
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
    finally:
        scene.cycle_inputs = build
    radar = env
    while not isinstance(radar, RadarSensor):
        radar = radar.env
    return radar, captured[1:]  # the reset's cycle aside


def cpu_us(call, repeat: int) -> float:
    """Median CPU time of ``call`` over ``repeat`` calls, microseconds."""
    times = []
    for _ in range(repeat):
        start = time.process_time()
        call()
        times.append(time.process_time() - start)
    return 1e6 * float(np.median(times))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base-id", default="lane-keeping-v0")
    parser.add_argument("--steps", type=int, default=30, help="env steps whose cycles are timed")
    parser.add_argument("--repeat", type=int, default=20, help="timings per step and kernel")
    args = parser.parse_args()
    print(f"capturing {args.steps} steps of RadarEgo/{args.base_id} ...", flush=True)
    radar, steps = captured_steps(args.base_id, args.steps)
    geometry = radar.scene.model.geometry
    parts = {"capture glue (cycle_inputs)": [], "numba": [], "numpy": []}
    cycles = []
    for static, requests in steps:
        inputs = batched_scans.cycle_inputs(static, requests)
        cycles.append(inputs.n_cycles)
        parts["capture glue (cycle_inputs)"].append(
            cpu_us(lambda s=static, r=requests: batched_scans.cycle_inputs(s, r), args.repeat)
        )
        for kernel in ("numba", "numpy"):  # alternated step by step

            def run(i=inputs, k=kernel):
                sample_flat(geometry, i, np.random.default_rng(0), radar.faults, kernel=k)

            run()  # first call: the kernels are compiled or loaded before timing
            parts[kernel].append(cpu_us(run, args.repeat))
    numba_us, numpy_us = np.median(parts["numba"]), np.median(parts["numpy"])
    print(f"{np.median(cycles):.0f} cycles a step (median)")
    for name, values in parts.items():
        print(f"  {name:28s} {np.median(values):8.1f} us per step (median of {len(values)} steps)")
    ratio = np.median(np.array(parts["numba"]) / np.array(parts["numpy"]))
    print(
        f"README: the compiled radar pass samples a step of RadarEgo/{args.base_id} in "
        f"{numba_us:.0f} us against {numpy_us:.0f} us for the NumPy reference "
        f"({ratio:.2f}x, median of {len(cycles)} steps, bit-identical cycles)."
    )


if __name__ == "__main__":
    main()
