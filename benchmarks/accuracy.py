"""Estimator accuracy against the Cramér-Rao bound (the README's accuracy table).

The paper's setup: four corner radars (+-40 deg), 100 stationary targets a cycle,
sigma 1 deg and 0.1 m/s, the 15 deg/s turn at 10 m/s; clutter targets with random azimuth
and a radial velocity uniform within the stationary targets' range. Reports, per solver
(3 DOF, RANSAC on), the per-cycle std over the CRLB for (yaw_rate, vx, vy), the bias in
units of the std, the mean NEES and the stationary-label precision / recall.

Run: ``python benchmarks/accuracy.py [--cycles 4000]``.
"""

from __future__ import annotations

import argparse

import numpy as np

from radar_ego_env.estimation import EgoMotionEstimator, cramer_rao_bound
from radar_ego_env.estimation.model import stationary_radial_velocity

MOUNTS = np.array(
    [
        [5.0, 1.0, np.deg2rad(45)],
        [5.0, -1.0, np.deg2rad(-45)],
        [0.0, 1.0, np.deg2rad(135)],
        [0.0, -1.0, np.deg2rad(-135)],
    ]
)
SA, SV, FOV = np.deg2rad(1.0), 0.1, np.deg2rad(40.0)
TURN = np.array([np.deg2rad(15.0), 10.0, 0.0])


def simulate(rng, cycles, n_clutter):
    s = rng.integers(0, 4, (cycles, 100))
    az = rng.uniform(-FOV, FOV, (cycles, 100))
    vr = stationary_radial_velocity(TURN, MOUNTS[s, 2] + az, MOUNTS[s, 0], MOUNTS[s, 1])
    x, y, yaw = MOUNTS[s, 0], MOUNTS[s, 1], MOUNTS[s, 2]
    bound = np.mean(
        [cramer_rao_bound(TURN, yaw[b] + az[b], x[b], y[b], SA, SV) for b in range(cycles)],
        axis=0,
    )
    vr_m = vr + SV * rng.standard_normal(vr.shape)
    az_m = az + SA * rng.standard_normal(az.shape)
    label = np.ones(vr.shape, bool)
    if n_clutter:
        cs = rng.integers(0, 4, (cycles, n_clutter))
        ca = rng.uniform(-FOV, FOV, (cycles, n_clutter))
        cv = rng.uniform(vr.min(1, keepdims=True), vr.max(1, keepdims=True), (cycles, n_clutter))
        s, az_m = np.hstack([s, cs]), np.hstack([az_m, ca])
        vr_m = np.hstack([vr_m, cv])
        label = np.hstack([label, np.zeros((cycles, n_clutter), bool)])
    return s, az_m, vr_m, label, bound


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=4000)
    args = parser.parse_args()
    rng = np.random.default_rng(2026)
    print(
        "| clutter | solver | std / CRLB (yaw_rate, vx, vy) | bias / std | NEES | precision "
        "| recall |"
    )
    print("|---|---|---|---|---|---|---|")
    for n_clutter in (0, 100, 330):
        s, a, v, label, bound = simulate(rng, args.cycles, n_clutter)
        for solver in ("lsq", "wlsq", "odr"):
            r = EgoMotionEstimator(MOUNTS, dof=3, solver=solver, seed=1).estimate_batch(s, a, v)
            e = r.state[r.valid] - TURN
            ratio = e.std(0) / np.sqrt(np.diag(bound))
            bias = e.mean(0) / e.std(0)
            nees = np.einsum("bi,bij,bj->b", e, np.linalg.inv(r.covariance[r.valid]), e).mean()
            tp = np.count_nonzero(r.stationary & label)
            prec, rec = tp / np.count_nonzero(r.stationary), tp / np.count_nonzero(label)
            fmt = ", ".join(f"{x:.3f}" for x in ratio)
            fb = ", ".join(f"{x:+.3f}" for x in bias)
            row = [str(n_clutter), solver, fmt, fb, f"{nees:.2f}", f"{prec:.3f}", f"{rec:.3f}"]
            print("| " + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
