"""Can the continuous-action controllers tell a good radar from a broken one? (issue 13)

Drives the pilot (highway-fast-v0) or the lane-keeping controller (lane-keeping-v0)
through :func:`radar_ego_env.evaluation.evaluate` (the same code as ``radar-ego evaluate
--policy pilot``: truth and radar runs under the same seeds, the truth run observing the
same features computed from the truth) for a set of radar cases, and prints one Markdown
table per case: truth and radar means, the paired difference radar - truth with its 95 %
bootstrap CI and the verdict of ``stats.judge`` (the ``"delta"`` block of metrics.json).

Run: ``python benchmarks/controller_sensitivity.py --policy pilot --episodes 20``
(``--policy lane-keeping``; ``--cases default,mount_0.08``; ``--duration 15``).
"""

from __future__ import annotations

import argparse
import time

from radar_ego_env.evaluation import RunSettings, evaluate
from radar_ego_env.evaluation.loop.closed_loop import DELTA_METRICS
from radar_ego_env.evaluation.report.tables import format_number, markdown_table

CASES = {
    "default": {},
    "mount_0.05": {"faults": {"mount_yaw_error": 0.05}},
    "mount_0.08": {"faults": {"mount_yaw_error": 0.08}},
    "mount_0.1": {"faults": {"mount_yaw_error": 0.1}},
    "sigma_v_x10": {"radar": {"sigma_velocity": 1.0}},
    "two_down": {"faults": {"dropout_sensors": [0, 1]}},
}
ENVS = {"pilot": "RadarEgo/highway-fast-v0", "lane-keeping": "RadarEgo/lane-keeping-v0"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", choices=sorted(ENVS), default="pilot")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--duration", type=float, default=None, help="config duration, s")
    parser.add_argument("--cases", default=",".join(CASES))
    args = parser.parse_args()
    config = None if args.duration is None else {"duration": args.duration}
    for case in args.cases.split(","):
        start = time.perf_counter()
        settings = RunSettings(ENVS[args.policy], policy=args.policy, config=config, **CASES[case])
        metrics = evaluate(
            settings, episodes=args.episodes, seed=args.seed, workers=args.workers, progress=False
        ).metrics
        print(
            f"\n{args.policy}, {case}: {args.episodes} episodes, seed {args.seed} "
            f"({time.perf_counter() - start:.0f} s)\n"
        )
        rows = []
        for key in DELTA_METRICS:
            d = metrics["delta"][key]
            rows.append(
                [
                    key,
                    format_number(metrics["truth"][key], ".4f"),
                    format_number(metrics["radar"][key], ".4f"),
                    f"{format_number(d['mean'], '+.4f')} [{format_number(d['ci95'][0], '+.4f')},"
                    f" {format_number(d['ci95'][1], '+.4f')}]",
                    format_number(
                        100 * d["relative"] if d["relative"] is not None else None, "+.0f"
                    ),
                    d["verdict"],
                ]
            )
        header = ["metric", "truth", "radar", "radar - truth [95 % CI]", "rel. %", "verdict"]
        print("\n".join(markdown_table(header, rows)))


if __name__ == "__main__":
    main()
