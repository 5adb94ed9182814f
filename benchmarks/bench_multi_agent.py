"""Cost per controlled vehicle: the radar overhead of N vehicles against N times one's.

For N = 1..4 controlled vehicles of ``highway-fast-v0`` (configured as highway-env's
multi-agent docs do: ``controlled_vehicles: N``, ``MultiAgentObservation`` of
``Kinematics``, ``MultiAgentAction`` of ``DiscreteMetaAction``, 10 other vehicles), the
``RadarEgo/`` env and its base env step the same seeded random actions from the same seed
(the radars do not change the traffic), in interleaved blocks; the radar overhead is the
CPU time of the RadarEgo step minus the base step's, per block. Prints, for each N, the
median overhead per step, the ratio to the N = 1 overhead (the goal: at most N) and the
median per block of that ratio with its spread; and the single-agent
``RadarEgo/highway-fast-v0`` overhead of the same scene for reference.

Usage::

    python benchmarks/bench_multi_agent.py [--blocks 6] [--steps 10] [--max-vehicles 4]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)


def config(n: int) -> dict:
    multi = {
        "observation": {
            "type": "MultiAgentObservation",
            "observation_config": {"type": "Kinematics"},
        },
        "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
    }
    return {"controlled_vehicles": max(n, 1), "vehicles_count": 10, **(multi if n else {})}


def block_seconds(env: gym.Env, seed: int, steps: int) -> float:
    """CPU seconds of ``steps`` seeded random steps from ``reset(seed)`` (a reset on the
    way, with the same seed, when the episode ends)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    total = 0.0
    for _ in range(steps):
        action = env.action_space.sample()
        tic = time.process_time()
        *_, terminated, truncated, _ = env.step(action)
        total += time.process_time() - tic
        if np.any(terminated) or truncated:
            env.reset(seed=seed)
    return total / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=6)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--max-vehicles", type=int, default=4)
    args = parser.parse_args()
    print(
        f"[bench_multi_agent] {args.blocks} blocks x {args.steps} steps, N = 1..{args.max_vehicles}"
    )
    counts = list(range(1, args.max_vehicles + 1))
    pairs = {
        n: (
            gym.make("RadarEgo/highway-fast-v0", config=config(n)),
            gym.make("highway-fast-v0", config=config(n)),
        )
        for n in counts
    }
    pairs[0] = (  # the single-agent env, one vehicle, for reference
        gym.make("RadarEgo/highway-fast-v0", config=config(0)),
        gym.make("highway-fast-v0", config=config(0)),
    )
    for radar, _ in pairs.values():  # compile the numba kernels outside the timing
        block_seconds(radar, 99, 2)
    overhead: dict[int, list[float]] = {n: [] for n in pairs}
    base_cost: dict[int, list[float]] = {n: [] for n in pairs}
    for block in range(args.blocks):
        for n, (radar, base) in pairs.items():
            with_radars = block_seconds(radar, block, args.steps)
            without = block_seconds(base, block, args.steps)
            overhead[n].append(with_radars - without)
            base_cost[n].append(without)
        print(f"  block {block + 1}/{args.blocks} done", flush=True)
    one = np.array(overhead[1])
    print(
        "single-agent RadarEgo/highway-fast-v0: overhead "
        f"{1e3 * np.median(overhead[0]):.1f} ms/step "
        f"(base {1e3 * np.median(base_cost[0]):.1f} ms/step)"
    )
    print("N  overhead ms/step  base ms/step  overhead/N=1 (median of blocks, min-max)  goal <= N")
    for n in counts:
        ratios = np.array(overhead[n]) / one
        print(
            f"{n}  {1e3 * np.median(overhead[n]):8.1f}         {1e3 * np.median(base_cost[n]):7.1f}"
            f"       {np.median(overhead[n]) / np.median(one):.2f} ({np.median(ratios):.2f}, "
            f"{ratios.min():.2f}-{ratios.max():.2f})"
            f"{'' if np.median(overhead[n]) / np.median(one) <= n else '  ABOVE GOAL'}"
        )


if __name__ == "__main__":
    main()
