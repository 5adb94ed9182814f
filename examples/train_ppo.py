"""Train PPO on the radar estimate, then compare the agent on truth vs radar.

Uses highway-env's PPO hyperparameters (two 256-unit layers, lr 5e-4, gamma 0.8,
batch 64, 10 epochs) on ``RadarEgo/highway-fast-v0``: the agent learns from the observation
with the radar ego-motion estimate in it. Needs stable-baselines3 (``pip install
radar-ego-env[train]``).

Run: ``python examples/train_ppo.py [OUT_DIR]`` (20 000 steps, highway-env's budget; about
an hour on 2 CPU cores). ``RADAR_EGO_EXAMPLE_SMALL=1`` trains 64 steps as a smoke run.
The same from the shell::

    radar-ego train --algo ppo --timesteps 20000 --out runs/ppo
    radar-ego evaluate --policy runs/ppo/model.zip --episodes 20 --out runs/ppo-eval
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from radar_ego_env.cli import format_comparison
from radar_ego_env.evaluation import RunSettings, evaluate, train, write_outputs

SMALL = os.environ.get("RADAR_EGO_EXAMPLE_SMALL", "") not in ("", "0")


def main(out: str = "runs/ppo") -> int:
    config = {"duration": 3, "vehicles_count": 5} if SMALL else None
    result = train(
        "ppo",
        "RadarEgo/highway-fast-v0",
        timesteps=64 if SMALL else 20_000,
        seed=0,
        out=out,
        n_envs=2,
        config=config,
        eval_episodes=1 if SMALL else 5,
    )
    print(f"trained in {result.seconds:.1f} s, last evaluation reward {result.eval_mean_reward}")
    settings = RunSettings("RadarEgo/highway-fast-v0", policy=str(result.model_path), config=config)
    comparison = evaluate(settings, episodes=1 if SMALL else 20, seed=100, progress=not SMALL)
    write_outputs(comparison, Path(out) / "evaluation", figures=not SMALL)
    print(format_comparison(comparison.metrics))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
