"""Cost per controlled vehicle: the radar overhead of N vehicles against N times one's.

For N = 1..4 controlled vehicles of ``highway-fast-v0`` (configured as highway-env's
multi-agent docs do: ``controlled_vehicles: N``, ``MultiAgentObservation`` of
``Kinematics``, ``MultiAgentAction`` of ``DiscreteMetaAction``) in the same traffic
(``--vehicles`` vehicles on the road in all, the controlled ones included, so every
radar sees as many targets whatever N), the ``RadarEgo/`` env and its base env step the
same seeded random actions from the same seed (the radars do not change the traffic).

Design:

* the radar overhead of one step is the CPU time (``time.process_time``) of the RadarEgo
  step minus that of the base step of the same step, the two stepped back to back, so
  that a change of machine load between them is as short as one step;
* a block is ``--steps`` such steps of every N, the N taken step by step in a shuffled
  order (seeded), so every N sees the same load; its overhead is the mean over the steps;
* the statistic is the ratio ``R_N`` of the mean overhead over the blocks of N vehicles to
  that of one vehicle, with its 95 % percentile bootstrap interval over the blocks
  (``--resamples`` resamples, the blocks resampled together for every N: they are paired);
* the goal "N vehicles cost at most N times one's overhead" is *met* when the whole
  interval lies at or below N, *missed* when it lies above N, *undecided* otherwise.

The single-agent ``RadarEgo/highway-fast-v0`` overhead of the same traffic is printed for
reference. ``--markdown`` prints the result table for benchmarks/results/multi_agent.md.

Usage::

    python benchmarks/bench_multi_agent.py [--blocks 20] [--steps 15] [--max-vehicles 4]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)


def config(n: int, vehicles: int) -> dict:
    """highway-fast with ``n`` controlled vehicles (0: the single-agent env, one vehicle)
    among ``vehicles`` vehicles in all."""
    multi = {
        "observation": {
            "type": "MultiAgentObservation",
            "observation_config": {"type": "Kinematics"},
        },
        "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
    }
    controlled = max(n, 1)
    return {
        "controlled_vehicles": controlled,
        "vehicles_count": vehicles - controlled,
        **(multi if n else {}),
    }


class Pair:
    """A RadarEgo env and its base env, stepped together through the same actions."""

    def __init__(self, n: int, vehicles: int) -> None:
        self.radar = gym.make("RadarEgo/highway-fast-v0", config=config(n, vehicles))
        self.base = gym.make("highway-fast-v0", config=config(n, vehicles))
        self.seed = 0

    def reset(self, seed: int) -> None:
        self.seed = seed
        for env in (self.radar, self.base):
            env.reset(seed=seed)
        self.base.action_space.seed(seed)

    def step_overhead(self) -> float:
        """CPU s of one RadarEgo step minus the base env's same step (reset, untimed, when
        an episode ends)."""
        action = self.base.action_space.sample()
        tic = time.process_time()
        self.radar.step(action)
        middle = time.process_time()
        *_, terminated, truncated, _ = self.base.step(action)
        toc = time.process_time()
        if np.any(terminated) or truncated:
            self.reset(self.seed)
        return (middle - tic) - (toc - middle)


def bootstrap_ratio(
    overhead: np.ndarray, one: np.ndarray, resamples: int, rng: np.random.Generator
) -> tuple[float, float, float]:
    """``mean(overhead) / mean(one)`` and its 95 % percentile bootstrap interval over
    the blocks (paired: the same resampled blocks in both)."""
    blocks = len(one)
    index = rng.integers(0, blocks, size=(resamples, blocks))
    ratios = overhead[index].mean(axis=1) / one[index].mean(axis=1)
    low, high = np.percentile(ratios, [2.5, 97.5])
    return float(overhead.mean() / one.mean()), float(low), float(high)


def verdict(low: float, high: float, n: int) -> str:
    if n == 1:
        return "reference"
    if high <= n:
        return "met"
    if low > n:
        return "missed"
    return "undecided"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=20)
    parser.add_argument("--steps", type=int, default=15)
    parser.add_argument("--max-vehicles", type=int, default=4)
    parser.add_argument("--vehicles", type=int, default=14, help="vehicles on the road in all")
    parser.add_argument("--resamples", type=int, default=10_000)
    parser.add_argument("--markdown", action="store_true")
    args = parser.parse_args()
    counts = list(range(1, args.max_vehicles + 1))
    print(
        f"[bench_multi_agent] {args.blocks} blocks x {args.steps} steps of every N = "
        f"1..{args.max_vehicles} and the single-agent env, {args.vehicles} vehicles",
        flush=True,
    )
    pairs = {n: Pair(n, args.vehicles) for n in [0, *counts]}
    for pair in pairs.values():  # compile the numba kernels outside the timing
        pair.reset(99)
        pair.step_overhead()
    order_rng = np.random.default_rng(0)
    overhead = {n: np.zeros(args.blocks) for n in pairs}
    for block in range(args.blocks):
        for pair in pairs.values():
            pair.reset(block)
        totals = dict.fromkeys(pairs, 0.0)
        for _ in range(args.steps):
            for n in order_rng.permutation(list(pairs)):
                totals[int(n)] += pairs[int(n)].step_overhead()
        for n in pairs:
            overhead[n][block] = totals[n] / args.steps
        print(f"  block {block + 1}/{args.blocks} done", flush=True)
    rng = np.random.default_rng(1)
    rows = []
    for n in counts:
        ratio, low, high = bootstrap_ratio(overhead[n], overhead[1], args.resamples, rng)
        rows.append((n, 1e3 * overhead[n].mean(), ratio, low, high, verdict(low, high, n)))
    single = 1e3 * overhead[0].mean()
    print(f"single-agent RadarEgo/highway-fast-v0: overhead {single:.2f} ms/step")
    header = ["N", "overhead ms/step (mean)", "R_N = overhead / overhead(N=1)", "95 % CI", "goal"]
    print("  ".join(header))
    for n, mean, ratio, low, high, decided in rows:
        print(f"{n}  {mean:8.2f}  {ratio:6.2f}  [{low:.2f}, {high:.2f}]  {decided}")
    if args.markdown:
        print()
        print("| " + " | ".join(header) + " |")
        print("|---:|---:|---:|---:|:---|")
        for n, mean, ratio, low, high, decided in rows:
            print(f"| {n} | {mean:.2f} | {ratio:.2f} | {low:.2f}-{high:.2f} | {decided} |")


if __name__ == "__main__":
    main()
