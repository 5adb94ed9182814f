"""Throughput of the paper study (``radar-ego paper``): where the CPU time of one trial goes.

On one core and the study's own batch (8 trials x 960 cycles = 7680 cycles of 100
detections), in CPU time (``time.process_time``, best of ``--repeats``: the machine may be
shared), as ratios in one run:

* the sampler: the detections at both slips through the ``(B, N, 3)`` design matrix
  (``StationaryBatch.detections`` twice, then ``prepare``) against
  ``StationaryBatch.measure`` (one compiled pass, the measured azimuths' cos/sin included);
* the estimators: the six of Table I one by one (``estimate_prepared``) against
  ``estimate_states`` (one shared compiled pass, no labels);
* ``simulate_chunk``, the worker entry of Table I, per trial, and the CPU it projects
  for 10 000 trials.

Optionally (``--run-trials``) an end-to-end ``run_paper_study`` with its wall and CPU
time. Says which kernel ran.

Usage::

    PYTHONPATH=. python benchmarks/bench_paper.py [--repeats 3] [--run-trials 100 --workers 2]
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time

import numpy as np

from radar_ego_env.estimation import estimate_states
from radar_ego_env.evaluation import paper
from radar_ego_env.evaluation.paper.setup import N_STATIONARY
from radar_ego_env.evaluation.paper.table1 import BLOCK_TRIALS, Table1Task, simulate_chunk


def _best_cpu(function, repeats: int) -> float:
    """Smallest CPU time (s) of ``repeats`` calls (the least disturbed by machine load)."""
    best = np.inf
    for _ in range(repeats):
        start = time.process_time()
        function()
        best = min(best, time.process_time() - start)
    return float(best)


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="timing repeats (best kept)")
    parser.add_argument("--trials", type=int, default=16, help="trials of simulate_chunk")
    parser.add_argument("--run-trials", type=int, default=0, help="also time a full run")
    parser.add_argument("--workers", type=int, default=2, help="workers of that run")
    args = parser.parse_args()

    setup = paper.paper_setup()
    rng = np.random.default_rng(0)
    n_cycles = BLOCK_TRIALS * paper.loop_schedule().shape[0]
    states = np.stack([np.tile(paper.loop_schedule(vy), (BLOCK_TRIALS, 1)) for vy in paper.SLIPS])
    estimators = [paper.make_estimator(setup, spec, 0) for spec in paper.ESTIMATORS]
    for estimator in estimators:
        estimator.threads = 1
    first = estimators[0]
    batch = setup.draw(n_cycles, N_STATIONARY, rng)

    def detections_old():
        design = batch.design_matrix()
        out = [batch.detections(s, design) for s in states]
        return first.prepare(out[0].sensor, out[0].azimuth, out[0].radial_velocity)

    def detections_new():
        return batch.measure(states)

    measured = detections_new()
    draw_us = _best_cpu(lambda: setup.draw(n_cycles, N_STATIONARY, rng), args.repeats)
    old_us = _best_cpu(detections_old, args.repeats)
    new_us = _best_cpu(detections_new, args.repeats)
    per = 1e6 / n_cycles
    print(f"kernel: {measured.kernel}; CPU time per cycle (B={n_cycles}, N={N_STATIONARY})")
    print(f"draw (geometry and noise)                 : {draw_us * per:6.2f} us")
    print(f"detections, design matrix + prepare (old) : {old_us * per:6.2f} us")
    print(
        f"StationaryBatch.measure, both slips (new)  : {new_us * per:6.2f} us "
        f"({new_us / old_us:.2f}x)"
    )

    prepared = first.prepare(batch.sensor, measured.azimuth, measured.radial_velocity[0])
    for estimator in estimators:
        estimator.estimate_prepared(prepared)  # warm-up
    estimate_states(estimators, prepared, threads=1)
    one_by_one = _best_cpu(
        lambda: [e.estimate_prepared(prepared) for e in estimators], args.repeats
    )
    shared = _best_cpu(lambda: estimate_states(estimators, prepared, threads=1), args.repeats)
    print(f"six estimators, estimate_prepared each     : {one_by_one * per:6.2f} us")
    print(
        f"six estimators, estimate_states (shared)   : {shared * per:6.2f} us "
        f"({shared / one_by_one:.2f}x)"
    )

    task = Table1Task(setup, args.trials, np.random.SeedSequence(1))
    simulate_chunk(Table1Task(setup, 1, np.random.SeedSequence(0)))  # warm-up
    chunk = _best_cpu(lambda: simulate_chunk(task), args.repeats) / args.trials
    print(f"simulate_chunk: {chunk * 1e3:.1f} ms of CPU a trial (12 combinations)")
    print(f"projected Table I of 10 000 trials: {10_000 * chunk:.0f} s of CPU")

    if args.run_trials:
        with tempfile.TemporaryDirectory() as out:
            start, cpu0, child0 = time.perf_counter(), time.process_time(), _children_cpu()
            result = paper.run_paper_study(
                trials=args.run_trials, out=out, workers=args.workers, progress=False
            )
            wall = time.perf_counter() - start
            cpu = time.process_time() - cpu0 + _children_cpu() - child0
        timing = result.timing
        print(
            f"run_paper_study(trials={args.run_trials}, workers={args.workers}): {wall:.1f} s "
            f"wall, {cpu:.1f} s CPU in all processes (table I {timing['table1_s']:.1f} s, "
            f"sweeps {timing['sweeps_s']:.1f} s)"
        )


if __name__ == "__main__":
    main()
