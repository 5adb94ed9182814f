"""Evaluate the built-in controller on the truth and on the radar estimate.

Each episode runs twice under the same seed: the speed-and-lane-keeping controller
observing the simulator's truth, then observing the radar estimate. Prints the
comparison and writes metrics.json, cycles.csv and figures.

Run: ``python examples/evaluate_controller.py [OUT_DIR]``
(``RADAR_EGO_EXAMPLE_SMALL=1`` for a 2-episode, 3 s smoke run).
The same from the shell: ``radar-ego evaluate --policy controller --episodes 20``.
"""

from __future__ import annotations

import os
import sys

from radar_ego_env.cli import format_comparison
from radar_ego_env.evaluation import RunSettings, evaluate, write_outputs

SMALL = os.environ.get("RADAR_EGO_EXAMPLE_SMALL", "") not in ("", "0")


def main(out: str = "runs/evaluate-controller") -> int:
    settings = RunSettings(
        env_id="RadarEgo/highway-fast-v0",
        policy="controller",
        config={"duration": 3, "vehicles_count": 5} if SMALL else {"duration": 30},
        estimator={"dof": 3, "solver": "odr"},
    )
    result = evaluate(settings, episodes=2 if SMALL else 20, seed=0, workers=1 if SMALL else 2,
                      progress=not SMALL)  # fmt: skip
    paths = write_outputs(result, out)
    print(format_comparison(result.metrics))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
