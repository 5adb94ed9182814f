"""Unsynchronised radars (``radar={"timing": "async"}``) against one cycle per sub-step.

Accuracy: episodes of highway-fast-v0 (seeds 0..E-1), up to 30 random meta-actions each
(seeded), cycles until the first crash, 2-DOF ODR; RMSE and median absolute error of the
held estimate against the truth, the mean and median NEES of the valid cycles (2 DOF),
the valid fraction and the estimator's CPU time per cycle, for ``substep``, ``async``
with the asynchronous filter (the default ``async_estimator``) and ``async`` with the
sliding groups (with and without their innovation gate). Speed: steps per CPU-second of
``RadarEgo/highway-fast-v0`` under each and of ``highway-fast-v0``, interleaved blocks of
15 random steps, medians.

Usage::

    python benchmarks/async_radars.py [--episodes 6] [--no-speed]
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import highway_env  # noqa: F401
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)
from radar_ego_env.wrappers import EgoMotionObservation, RadarSensor


def accuracy(timing: str, ego_motion: dict, episodes: int) -> str:
    errors, nees, valid, seconds = [], [], [], 0.0
    for episode in range(episodes):
        base = gym.make("highway-fast-v0").unwrapped
        env = EgoMotionObservation(
            RadarSensor(base, radar={"timing": timing}),
            estimator={"dof": 2},
            ego_motion=ego_motion,
        )
        env.reset(seed=episode)
        rng = np.random.default_rng(episode)
        for _ in range(30):
            *_, terminated, truncated, info = env.step(int(rng.integers(5)))
            if base.vehicle.crashed:
                break
            cycles = info["ego_motion"]["cycles"]
            errors.append(cycles.held_estimate - cycles.truth)
            valid.append(cycles.valid)
            seconds += cycles.estimator_seconds
            for b in np.flatnonzero(cycles.valid):
                e = (cycles.estimate[b] - cycles.truth[b])[:2]
                nees.append(e @ np.linalg.solve(cycles.covariance[b][:2, :2], e))
            if terminated or truncated:
                break
    e = np.abs(np.concatenate(errors))
    rmse = np.sqrt(np.mean(e**2, axis=0))
    median = np.median(e, axis=0)
    return (
        f"{timing:8s} {ego_motion!s:40s} cycles {len(e):5d}  RMSE yaw_rate {rmse[0]:.4f} rad/s "
        f"vx {rmse[1]:.4f} m/s  median |err| {median[0]:.4f}, {median[1]:.4f}  "
        f"NEES mean {np.mean(nees):.2f} median {np.median(nees):.2f}  "
        f"valid {np.mean(np.concatenate(valid)):.3f}  {1e6 * seconds / len(e):.0f} us/cycle"
    )


def speed(blocks: int = 6, steps: int = 15) -> str:
    envs = {
        "substep": gym.make("RadarEgo/highway-fast-v0", radar={"timing": "substep"}),
        "async (filter)": gym.make("RadarEgo/highway-fast-v0", radar={"timing": "async"}),
        "async (groups)": gym.make(
            "RadarEgo/highway-fast-v0",
            radar={"timing": "async"},
            ego_motion={"async_estimator": "groups"},
        ),
        "highway-fast-v0": gym.make("highway-fast-v0"),
    }
    rates: dict[str, list[float]] = {name: [] for name in envs}
    for block in range(blocks):
        for name, env in envs.items():
            env.reset(seed=block)
            env.action_space.seed(block)
            tic = time.process_time()
            for _ in range(steps):
                *_, terminated, truncated, _ = env.step(env.action_space.sample())
                if terminated or truncated:
                    env.reset()
            rates[name].append(steps / (time.process_time() - tic))
    base = np.array(rates["highway-fast-v0"])
    lines = [
        f"{k}: {np.median(v):.1f} steps per CPU-second ({np.median(np.array(v) / base):.3f}x "
        "highway-fast-v0)"
        for k, v in rates.items()
    ]
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--no-speed", action="store_true")
    args = parser.parse_args()
    print(accuracy("substep", {}, args.episodes))
    print(accuracy("async", {}, args.episodes))
    print(accuracy("async", {"async_estimator": "groups"}, args.episodes))
    print(accuracy("async", {"async_estimator": "groups", "innovation_gate": None}, args.episodes))
    if not args.no_speed:
        print(speed())


if __name__ == "__main__":
    main()
