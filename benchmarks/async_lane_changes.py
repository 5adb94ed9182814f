"""The asynchronous filter in lane changes: the default radars and tracker against the truth.

Episodes of ``RadarEgo/highway-fast-v0`` (seeds 0..E-1) with lane changes forced
(idle, left, faster, right, idle, repeated; 3 vehicles) and with random meta-actions
(seeded), until the first crash, and of ``RadarEgo/lane-keeping-v0`` with seeded random
steering: the valid fraction, RMSE and largest error of the held estimate against the
truth, the NEES per degree of freedom of the valid cycles (mean, median, 99 %) and, at
each step's end, the published vx error in published stds (largest; share beyond 6).

Usage::

    python benchmarks/async_lane_changes.py ['{"filter_process": "random_walk"}']
"""

from __future__ import annotations

import json
import sys

import gymnasium as gym
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/*)

LANE_CHANGES = (1, 0, 3, 2, 1)  # idle, lane left, faster, lane right, idle


def run(env_id: str, episodes: int, steps: int, actions: str, ego_motion: dict | None) -> str:
    kwargs: dict = {"ego_motion": ego_motion} if ego_motion else {}
    if actions == "lanes":
        kwargs["config"] = {"vehicles_count": 3}
    env = gym.make(env_id, **kwargs)
    errors, valid, nees, end = [], [], [], []
    for episode in range(episodes):
        env.reset(seed=episode)
        env.action_space.seed(episode)
        rng = np.random.default_rng(episode)
        for k in range(steps):
            if actions == "lanes":
                action = LANE_CHANGES[k % len(LANE_CHANGES)]
            elif actions == "meta":
                action = int(rng.integers(5))
            else:
                action = env.action_space.sample()
            *_, terminated, truncated, info = env.step(action)
            cycles, em = info["ego_motion"]["cycles"], info["ego_motion"]
            errors.append(cycles.held_estimate - cycles.truth)
            valid.append(cycles.valid)
            std_vx = np.sqrt(em["covariance"][1, 1]) + 1e-3
            end.append(abs(em["estimate"][1] - em["truth"][1]) / std_vx)
            for b in np.flatnonzero(cycles.valid):
                p = cycles.covariance[b]
                used = [i for i in range(3) if p[i, i] > 0]
                e = (cycles.estimate[b] - cycles.truth[b])[used]
                nees.append(e @ np.linalg.solve(p[np.ix_(used, used)], e) / len(used))
            if terminated or truncated or env.unwrapped.vehicle.crashed:
                break
    e, v, n, end = np.concatenate(errors), np.concatenate(valid), np.array(nees), np.array(end)
    rmse, worst = np.sqrt(np.mean(e**2, axis=0)), np.abs(e).max(axis=0)
    return (
        f"{env_id} {actions}: cycles {len(e)} valid {v.mean():.3f} RMSE yaw_rate {rmse[0]:.3f} "
        f"rad/s vx {rmse[1]:.3f} vy {rmse[2]:.3f} m/s, max {worst[0]:.2f}, {worst[1]:.2f}; "
        f"NEES/dof mean {n.mean():.2f} median {np.median(n):.2f} p99 {np.quantile(n, 0.99):.1f}; "
        f"step-end vx error max {end.max():.1f} stds, beyond 6: {np.mean(end > 6):.3f}"
    )


def main() -> None:
    ego_motion = json.loads(sys.argv[1]) if len(sys.argv) > 1 else None
    print(run("RadarEgo/highway-fast-v0", 6, 20, "lanes", ego_motion))
    print(run("RadarEgo/highway-fast-v0", 6, 30, "meta", ego_motion))
    print(run("RadarEgo/lane-keeping-v0", 2, 100, "steer", ego_motion))


if __name__ == "__main__":
    main()
