"""Training speed on the radar estimate against training on the base env, measured interleaved.

Runs ``radar-ego train``'s function (:func:`radar_ego_env.evaluation.training.train`) with
the same algorithm, seed, settings and step budget twice per round: ``observation="radar"``
(``RadarEgo/<id>`` with its default radars: four, each on its own clock, and the
estimator) and ``observation="truth"`` (the base env with the same features from the true
motion, no radar). The two alternate in order round by round so that machine load drifts
hit both alike; each run is timed in CPU time of this process (``time.process_time``:
env steps, the policy's forward passes and the PPO updates, model and env set-up), which
other processes on a shared machine barely disturb. Evaluation during training is off.
Prints the steps per CPU-second of each, the median over rounds of the ratio radar/base,
and a line to paste into the README.

Usage::

    python benchmarks/bench_train_speed.py [--env lane-keeping-v0] [--algo ppo]
        [--timesteps 2048] [--rounds 3] [--n-envs 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from radar_ego_env.evaluation.training.train import train


def timed_run(args: argparse.Namespace, observation: str, seed: int) -> tuple[float, int]:
    """CPU seconds and steps trained of one training run."""
    with tempfile.TemporaryDirectory() as out:
        start = time.process_time()
        result = train(
            args.algo,
            args.env,
            args.timesteps,
            seed,
            out,
            n_envs=args.n_envs,
            eval_freq=10**9,  # no evaluation during the run: env steps and updates only
            observation=observation,
        )
        seconds = time.process_time() - start
    return seconds, int(result.timesteps_trained)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="lane-keeping-v0", help="base env id")
    parser.add_argument("--algo", default="ppo", choices=("ppo", "sac", "dqn"))
    parser.add_argument("--timesteps", type=int, default=2048, help="steps per run")
    parser.add_argument("--rounds", type=int, default=3, help="run pairs")
    parser.add_argument("--n-envs", type=int, default=2)
    args = parser.parse_args()
    if args.timesteps < 1 or args.rounds < 1 or args.n_envs < 1:
        raise SystemExit("--timesteps, --rounds and --n-envs must be positive")
    print(
        f"training {args.algo} on {args.env}: {args.rounds} rounds of {args.timesteps} steps, "
        f"radar estimate (RadarEgo, default radars) against the base env (truth features)",
        flush=True,
    )
    speeds: dict[str, list[float]] = {"radar": [], "truth": []}
    for round_ in range(args.rounds):
        order = ("radar", "truth") if round_ % 2 == 0 else ("truth", "radar")
        for observation in order:
            seconds, steps = timed_run(args, observation, seed=round_)
            speeds[observation].append(steps / seconds)
            print(
                f"  round {round_ + 1}: {observation:5s} {steps} steps in {seconds:.1f} CPU-s "
                f"({steps / seconds:.0f} steps per CPU-second)",
                flush=True,
            )
    ratios = np.array(speeds["radar"]) / np.array(speeds["truth"])
    radar_sps, base_sps = float(np.median(speeds["radar"])), float(np.median(speeds["truth"]))
    ratio = float(np.median(ratios))
    print(f"base env: {base_sps:.0f} steps per CPU-second (median of {args.rounds} runs)")
    print(f"RadarEgo: {radar_sps:.0f} steps per CPU-second")
    print(f"ratio: {ratio:.3f} (median of run pairs; range {ratios.min():.3f}..{ratios.max():.3f})")
    print(
        f"README: `radar-ego train {args.algo}` on RadarEgo/{args.env} (default radars) trains "
        f"at {100 * ratio:.0f}% of the speed of training on the base env ({radar_sps:.0f} vs "
        f"{base_sps:.0f} steps per CPU-second, {args.n_envs} envs, {args.timesteps}-step runs, "
        f"median of {args.rounds} interleaved pairs)."
    )


if __name__ == "__main__":
    main()
