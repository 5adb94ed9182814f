"""Speed of RadarEgo/highway-fast-v0 against highway-fast-v0, measured interleaved.

Four radars and the estimator run at every simulation sub-step of RadarEgo. Both envs get
random actions and the same seeds; they alternate in blocks of steps so that machine
load drifts hit both alike, and each block is timed in CPU time of this process
(``time.process_time``), which other processes on a shared machine barely disturb.
Prints the steps per CPU-second of each, the median over block pairs of the speed ratio,
and a line to paste into the README.

Usage::

    PYTHONPATH=. python benchmarks/bench_env_speed.py [--blocks 20] [--steps 40]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)


def run_block(env: gym.Env, steps: int, seed: int) -> tuple[float, int]:
    """Run ``steps`` random-action steps from a seeded reset; return (seconds, steps run).

    Resets (at the start and after episode ends) are included in the time, as in training.
    """
    start = time.process_time()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    return time.process_time() - start, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=20, help="blocks per env")
    parser.add_argument("--steps", type=int, default=40, help="env steps per block")
    parser.add_argument("--base-id", default="highway-fast-v0")
    args = parser.parse_args()

    base = gym.make(args.base_id)
    radar = gym.make(f"RadarEgo/{args.base_id}")
    run_block(base, 5, 0)  # warm-up (imports, caches)
    run_block(radar, 5, 0)
    times = {"base": [], "radar": []}
    for block in range(args.blocks):
        order = (("base", base), ("radar", radar))
        if block % 2:
            order = order[::-1]
        for name, env in order:
            seconds, steps = run_block(env, args.steps, seed=1000 + block)
            times[name].append(steps / seconds)
    base_sps = float(np.median(times["base"]))
    radar_sps = float(np.median(times["radar"]))
    ratios = np.array(times["radar"]) / np.array(times["base"])  # per block pair
    ratio = float(np.median(ratios))
    sim_f = base.unwrapped.config["simulation_frequency"]
    print(f"{args.base_id}: {base_sps:.1f} steps per CPU-second (median of {args.blocks} blocks)")
    print(f"RadarEgo/{args.base_id}: {radar_sps:.1f} steps per CPU-second")
    print(
        f"ratio: {ratio:.3f} (median of block pairs; quartiles "
        f"{np.quantile(ratios, 0.25):.3f}..{np.quantile(ratios, 0.75):.3f})"
    )
    print(
        f"README: RadarEgo/{args.base_id} (4 radars + estimator at every one of the "
        f"{sim_f} Hz sub-steps) runs at {100 * ratio:.0f}% of {args.base_id}'s speed "
        f"({radar_sps:.0f} vs {base_sps:.0f} steps per CPU-second, random actions, "
        f"interleaved blocks, median of {args.blocks} block pairs)."
    )
    base.close()
    radar.close()


if __name__ == "__main__":
    main()
