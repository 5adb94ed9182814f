"""Quick start: drive RadarEgo/highway-fast-v0 with the radar estimator in the loop.

The observation is highway-env's own, with the ego's kinematic features replaced by the
radar estimate; ``info["ego_motion"]`` holds the estimate, the truth and the covariance of
the latest radar cycle (yaw_rate rad/s, vx m/s, vy m/s at the rear axle, ISO 8855).
Then the ``radar-ego demo`` episode writes an animation and a figure.

Run: ``python examples/quickstart.py [OUT_DIR]``
(``RADAR_EGO_EXAMPLE_SMALL=1`` for a 2 s smoke run).
"""

from __future__ import annotations

import os
import sys
import tempfile

import gymnasium as gym
import numpy as np

import radar_ego_env  # noqa: F401  (registers RadarEgo/<id>)
from radar_ego_env.evaluation import SpeedLaneKeepingController, run_demo

SMALL = os.environ.get("RADAR_EGO_EXAMPLE_SMALL", "") not in ("", "0")


def main(out: str | None = None) -> int:
    duration = 2 if SMALL else 10
    env = gym.make("RadarEgo/highway-fast-v0", config={"duration": duration})
    obs, info = env.reset(seed=0)
    # The built-in controller drives from the observation, i.e. from the radar estimate.
    controller = SpeedLaneKeepingController(target_speed=25.0)
    controller.reset(env, seed=0)
    print(f"{'step':>4} {'vx est':>8} {'vx true':>8} {'yaw est':>9} {'std vx':>7} {'valid':>5}")
    done = False
    step = 0
    while not done:
        obs, _, terminated, truncated, info = env.step(controller.act(obs))
        motion = info["ego_motion"]
        std = np.sqrt(np.diag(motion["covariance"]))
        print(
            f"{step:>4} {motion['estimate'][1]:8.3f} {motion['truth'][1]:8.3f} "
            f"{motion['estimate'][0]:9.4f} {std[1]:7.3f} {motion['valid']!s:>5}"
        )
        step += 1
        done = terminated or truncated
    env.close()

    if out is None:
        out = (
            os.path.join(tempfile.gettempdir(), "radar-ego-quickstart")
            if SMALL
            else "radar-ego-demo"
        )
    summary = run_demo(out=out, config={"duration": duration}, animation=None if SMALL else "gif")
    print(summary.table)
    for path in summary.paths.values():
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
