"""Speed of RadarEgo/highway-fast-v0 against highway-fast-v0, measured interleaved.

RadarEgo runs its default radars (four, each on its own clock, ``timing="async"``, with the
asynchronous filter) and estimator, or with ``--timing substep`` all four radars at every
simulation sub-step. Both envs get the same seeded random actions, also after the resets
inside a block (highway-env makes a new, unseeded action space at every reset: the action
space is re-seeded from the block's generator after each), so both drive exactly the same
episodes (the radar never changes the traffic); they alternate in blocks of steps so that
machine load drifts hit both alike, and each block is timed in CPU time of this process
(``time.process_time``), which other processes on a shared machine barely disturb.
Prints the steps per CPU-second of each, the median over block pairs of the speed ratio
(and, less sensitive to one disturbed block, the ratio of the two medians and of the
totals), and a line to paste into the README.

``--breakdown`` also times the wrappers' own parts of the RadarEgo env (CPU ms per step:
the sub-step hook's captures, the step's batched radar cycles, the scene's reset, the
infos, the estimator's update, the observation writer) and reports what remains,
highway-env's own work, next to the base env's time per step; under
``--timing async`` also the sub-step snapshots, the captures between them and the
asynchronous filter.

Usage::

    python benchmarks/bench_env_speed.py [--blocks 20] [--steps 40] [--breakdown]
        [--timing substep|async] [--radar '{"clutter_per_scan": 4}'] [--lockstep]

``--lockstep`` alternates the two envs step by step within each block (each env's steps
timed on their own), so that a burst of load on a shared machine hits both alike.
"""

from __future__ import annotations

import argparse
import json
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)
from radar_ego_env.estimation.async_filter import AsyncEgoMotionFilter
from radar_ego_env.highway import HighwayRadarScene
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor
from radar_ego_env.wrappers.vehicle_ego_motion import VehicleEgoMotion
from radar_ego_env.wrappers.vehicle_radars import VehicleRadars

#: (class, method, part) timed by --breakdown; patched before the envs are built (the
#: sub-step hook holds the bound method).
PARTS = (
    (RadarSensor, "_on_substep", "radar: capture at each sub-step"),
    (VehicleRadars, "flush", "radar: the step's cycles, one pass (and the reset's)"),
    (HighwayRadarScene, "reset", "radar: scene reset (road edges)"),
    (RadarSensor, "_add_info", "radar: info"),
    (VehicleEgoMotion, "update", "estimator + hold + dead reckoning"),
    (VehicleEgoMotion, "observation", "observation writer"),
    (EgoMotionObservation, "_add_info", "ego-motion info"),
    (HighwayRadarScene, "snapshot", "radar async: sub-step snapshots"),
    (HighwayRadarScene, "capture_between", "radar async: captures between"),
    (AsyncEgoMotionFilter, "push_batch", "async filter (within the estimator)"),
)
#: parts timed inside another part (not subtracted again from the rest)
NESTED = {"radar async: sub-step snapshots", "radar async: captures between"}
NESTED.add("async filter (within the estimator)")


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


def run_block(env: gym.Env, steps: int, seed: int) -> tuple[float, int, int]:
    """Run ``steps`` random-action steps from a seeded reset; return (seconds, steps, resets).

    Resets (at the start and after episode ends) are included in the time, as in training.
    The action space (a new one after every reset) is seeded from ``seed``'s generator, so
    two envs on the same traffic take the same actions.
    """
    seeds = np.random.default_rng(seed)
    resets = 0
    start = time.process_time()
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
            env.action_space.seed(int(seeds.integers(2**31)))
            resets += 1
    return time.process_time() - start, steps, resets


def run_lockstep(
    envs: dict[str, gym.Env], steps: int, seed: int
) -> dict[str, tuple[float, int, int]]:
    """:func:`run_block` of every env at once, alternating them step by step.

    Each env's resets and steps are timed on their own (CPU time), so a burst of load on
    the machine falls on both envs' steps of that moment alike.
    """
    names = list(envs)
    seeds = {name: np.random.default_rng(seed) for name in names}
    seconds = dict.fromkeys(names, 0.0)
    resets = dict.fromkeys(names, 0)
    for name in names:
        start = time.process_time()
        envs[name].reset(seed=seed)
        envs[name].action_space.seed(seed)
        seconds[name] += time.process_time() - start
    for step in range(steps):
        for name in names if step % 2 else names[::-1]:
            env = envs[name]
            start = time.process_time()
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
                env.action_space.seed(int(seeds[name].integers(2**31)))
                resets[name] += 1
            seconds[name] += time.process_time() - start
    return {name: (seconds[name], steps, resets[name]) for name in names}


def radar_settings(args: argparse.Namespace) -> dict:
    """The ``radar=`` dict of the RadarEgo env: ``--radar`` JSON, ``--timing`` on top."""
    try:
        radar = json.loads(args.radar) if args.radar else {}
    except json.JSONDecodeError as error:
        raise SystemExit(f"--radar: not a JSON object ({error})") from None
    if not isinstance(radar, dict):
        raise SystemExit(f"--radar: expected a JSON object, got {args.radar!r}")
    if args.timing is not None:
        radar["timing"] = args.timing
    return radar


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=20, help="blocks per env")
    parser.add_argument("--steps", type=int, default=40, help="env steps per block")
    parser.add_argument("--base-id", default="highway-fast-v0")
    parser.add_argument("--breakdown", action="store_true", help="time the wrappers' parts")
    parser.add_argument(
        "--timing", choices=("substep", "async"), help="radar timing (default: the config's)"
    )
    parser.add_argument("--radar", help='radar settings as JSON, e.g. \'{"timing": "async"}\'')
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="alternate the envs step by step within each block (less sensitive to load bursts)",
    )
    args = parser.parse_args()
    radar_config = radar_settings(args)
    parts = instrument() if args.breakdown else None

    base = gym.make(args.base_id)
    radar = gym.make(f"RadarEgo/{args.base_id}", radar=radar_config)
    timing = _timing(radar)
    print(f"radar timing: {timing}; radar settings {json.dumps(radar_config)}")
    run_block(base, 5, 0)  # warm-up (imports, caches)
    run_block(radar, 5, 0)
    if parts is not None:
        parts.clear()
    times = {"base": [], "radar": []}
    seconds_total = {"base": 0.0, "radar": 0.0}
    resets = {"base": 0, "radar": 0}
    for block in range(args.blocks):
        if args.lockstep:
            runs = run_lockstep({"base": base, "radar": radar}, args.steps, seed=1000 + block)
        else:
            order = (("base", base), ("radar", radar))
            if block % 2:
                order = order[::-1]
            runs = {name: run_block(env, args.steps, seed=1000 + block) for name, env in order}
        for name, (seconds, steps, n_resets) in runs.items():
            times[name].append(steps / seconds)
            seconds_total[name] += seconds
            resets[name] += n_resets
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
    print(
        f"resets in {args.blocks * args.steps} steps: {resets['base']} ({args.base_id}), "
        f"{resets['radar']} (RadarEgo; the same episodes when equal)"
    )
    if parts is not None:
        n = args.blocks * args.steps
        for part, seconds in parts.items():
            print(f"  {part:36s} {1e3 * seconds / n:6.3f} ms per step")
        rest = seconds_total["radar"] - sum(v for k, v in parts.items() if k not in NESTED)
        print(
            f"  {'the rest (highway-env, gym wrappers)':36s} {1e3 * rest / n:6.3f} ms per step; "
            f"{args.base_id} alone {1e3 * seconds_total['base'] / n:.3f} ms per step"
        )
    where = (
        f"at every one of the {sim_f} Hz sub-steps"
        if timing == "substep"
        else "each radar on its own clock"
    )
    print(
        f"README: RadarEgo/{args.base_id} (timing {timing!r}: 4 radars + estimator "
        f"{where}) runs at {100 * ratio:.0f}% of {args.base_id}'s speed "
        f"({radar_sps:.0f} vs {base_sps:.0f} steps per CPU-second, random actions, "
        f"{'steps alternated in' if args.lockstep else 'interleaved'} blocks, median of "
        f"{args.blocks} block pairs)."
    )
    base.close()
    radar.close()


def _timing(env: gym.Env) -> str:
    """The radar timing the RadarEgo env really runs (its RadarSensor's)."""
    inner = env
    while not isinstance(inner, RadarSensor):
        inner = inner.env
    return inner.schedule.timing


if __name__ == "__main__":
    main()
