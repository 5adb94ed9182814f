"""Reproduce the simulation study of Kellner et al. (Section IV, Table I, Figs. 6 and 7).

Monte-Carlo over the paper's closed 480 m route with four corner radars (sigma_theta = 1
deg, sigma_vD = 0.1 m/s, 100 stationary targets a cycle); writes Table I as markdown,
the sweeps against clutter and the verdicts on the paper's five findings to the output
directory. The exit status is that of ``radar-ego paper``: 1 if a finding is violated,
0 otherwise (a finding the trials cannot decide yet is "undecided", not a failure).

Run: ``python examples/reproduce_paper.py [OUT_DIR]`` (10 000 trials as in the paper;
``radar-ego paper --workers 2`` is the same). ``RADAR_EGO_EXAMPLE_SMALL=1`` runs 20 trials
without the sweeps (a smoke run: most findings stay undecided with so few trials).
"""

from __future__ import annotations

import os
import sys

from radar_ego_env.evaluation.paper import run_paper_study

SMALL = os.environ.get("RADAR_EGO_EXAMPLE_SMALL", "") not in ("", "0")


def main(out: str = "radar-ego-paper") -> int:
    result = run_paper_study(
        trials=20 if SMALL else 10_000,
        seed=0,
        out=out,
        workers=1 if SMALL else 2,
        progress=not SMALL,
        sweeps=not SMALL,
    )
    print(result.files["table1.md"].read_text(encoding="utf-8"))
    for finding in result.findings:
        print(f"{finding.verdict}: {finding.name}: {finding.reason}")
    return result.exit_code


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:2]))
