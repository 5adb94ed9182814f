"""Speed of RadarEgo/highway-fast-v0 against highway-fast-v0, measured interleaved.

RadarEgo runs its default radars (four, each on its own clock, ``timing="async"``, with the
asynchronous filter; ``timing="substep"`` would scan all four at every simulation sub-step)
and estimator. Both envs get
random actions and the same seeds; they alternate in blocks of steps so that machine
load drifts hit both alike, and each block is timed in CPU time of this process
(``time.process_time``), which other processes on a shared machine barely disturb.
Prints the steps per CPU-second of each, the median over block pairs of the speed ratio
(and, less sensitive to one disturbed block, the ratio of the two medians and of the
totals), and a line to paste into the README.

``--breakdown`` also times the wrappers' own parts of the RadarEgo env (CPU ms per step:
the sub-step hook's captures, the step's batched radar cycles, the scene's reset and
reset scan, the infos, the estimator's update, the observation writer) and reports what
remains, highway-env's own work, next to the base env's time per step.

Usage::

    PYTHONPATH=. python benchmarks/bench_env_speed.py [--blocks 20] [--steps 40] [--breakdown]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)
from radar_ego_env.highway import HighwayRadarScene
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor

#: (class, method, part) timed by --breakdown; patched before the envs are built (the
#: sub-step hook holds the bound method).
PARTS = (
    (RadarSensor, "_on_substep", "radar: capture at each sub-step"),
    (RadarSensor, "_flush", "radar: the step's cycles, one pass"),
    (HighwayRadarScene, "reset", "radar: scene reset (road edges)"),
    (RadarSensor, "_scan", "radar: reset scan"),
    (RadarSensor, "_add_info", "radar: info"),
    (EgoMotionObservation, "_update", "estimator + hold + dead reckoning"),
    (EgoMotionObservation, "_observation", "observation writer"),
    (EgoMotionObservation, "_add_info", "ego-motion info"),
)


def instrument() -> dict[str, float]:
    """Patch :data:`PARTS` to accumulate their CPU seconds into the returned dict."""
    totals: dict[str, float] = {}

    def timed(method, part):
        def wrapper(*args, **kwargs):
            start = time.process_time()
            try:
                return method(*args, **kwargs)
            finally:
                totals[part] = totals.get(part, 0.0) + time.process_time() - start

        return wrapper

    for cls, name, part in PARTS:
        setattr(cls, name, timed(getattr(cls, name), part))
    return totals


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
    parser.add_argument("--breakdown", action="store_true", help="time the wrappers' parts")
    args = parser.parse_args()
    parts = instrument() if args.breakdown else None

    base = gym.make(args.base_id)
    radar = gym.make(f"RadarEgo/{args.base_id}")
    run_block(base, 5, 0)  # warm-up (imports, caches)
    run_block(radar, 5, 0)
    if parts is not None:
        parts.clear()
    times = {"base": [], "radar": []}
    seconds_total = {"base": 0.0, "radar": 0.0}
    for block in range(args.blocks):
        order = (("base", base), ("radar", radar))
        if block % 2:
            order = order[::-1]
        for name, env in order:
            seconds, steps = run_block(env, args.steps, seed=1000 + block)
            times[name].append(steps / seconds)
            seconds_total[name] += seconds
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
    totals = seconds_total["base"] / seconds_total["radar"]
    print(f"ratio of the medians {radar_sps / base_sps:.3f}, of the totals {totals:.3f}")
    if parts is not None:
        n = args.blocks * args.steps
        for part, seconds in parts.items():
            print(f"  {part:36s} {1e3 * seconds / n:6.3f} ms per step")
        rest = seconds_total["radar"] - sum(parts.values())
        print(
            f"  {'the rest (highway-env, gym wrappers)':36s} {1e3 * rest / n:6.3f} ms per step; "
            f"{args.base_id} alone {1e3 * seconds_total['base'] / n:.3f} ms per step"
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
