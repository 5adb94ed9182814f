"""Tests of the paper reproduction (``radar-ego paper``, Kellner et al. Section IV)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.estimation.model import stationary_radial_velocity, system_matrix
from radar_ego_env.evaluation import paper

TABLE_KEYS = {
    "estimator",
    "vy",
    "d_std",
    "d_bias",
    "yaw_rate_std",
    "yaw_rate_bias",
    "speed_std",
    "speed_bias",
}


# ----------------------------------------------------------------------- route, integration


def test_loop_is_the_papers_480_m_loop_and_the_truth_closes() -> None:
    schedule = paper.loop_schedule()
    assert schedule.shape == (960, 3)  # 8 segments x 6 s x 20 Hz
    assert np.sum(schedule[:, 1]) * 0.05 == pytest.approx(480.0)
    assert np.rad2deg(np.sum(schedule[:, 0]) * 0.05) == pytest.approx(360.0)
    end = paper.integrate_end_pose(schedule, 0.05)
    np.testing.assert_allclose(end[:2], 0.0, atol=1e-9)
    assert end[2] == pytest.approx(2 * np.pi)


def test_integrator_matches_the_closed_form_arc() -> None:
    # constant (omega, vx, vy) for T: the body velocity rotates with the heading, so the
    # end point is int_0^T R(omega t) v dt in closed form
    omega, vx, vy, n, dt = 0.3, 8.0, 0.5, 40, 0.05
    t_end = n * dt
    end = paper.integrate_end_pose(np.tile([omega, vx, vy], (n, 1)), dt)
    a, b = np.sin(omega * t_end) / omega, (1 - np.cos(omega * t_end)) / omega
    np.testing.assert_allclose(end, [vx * a - vy * b, vx * b + vy * a, omega * t_end], atol=1e-12)
    straight = paper.integrate_end_pose(np.tile([0.0, 10.0, 0.2], (20, 1)), 0.05)
    np.testing.assert_allclose(straight, [10.0, 0.2, 0.0], atol=1e-12)


def test_integrator_matches_fine_euler_on_the_slip_loop() -> None:
    schedule = paper.loop_schedule(0.1)
    dt, sub = 0.05, 200
    fine = np.repeat(schedule, sub, axis=0)
    heading = np.cumsum(fine[:, 0]) * (dt / sub) - fine[:, 0] * (dt / sub) / 2  # midpoint
    c, s = np.cos(heading), np.sin(heading)
    x = np.sum(c * fine[:, 1] - s * fine[:, 2]) * dt / sub
    y = np.sum(s * fine[:, 1] + c * fine[:, 2]) * dt / sub
    end = paper.integrate_end_pose(schedule, dt)
    np.testing.assert_allclose(end[:2], [x, y], atol=1e-3)
    # the slip rotates each turn's chord by the same slip angle: by symmetry the loop
    # still closes, though each turn ends elsewhere than without slip
    np.testing.assert_allclose(end[:2], 0.0, atol=1e-9)
    turn = slice(120, 240)
    shift = paper.integrate_end_pose(schedule[turn], dt) - paper.integrate_end_pose(
        paper.loop_schedule(0.0)[turn], dt
    )
    assert np.hypot(*shift[:2]) > 0.3


def test_integrator_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="shape"):
        paper.integrate_end_pose(np.zeros((10, 2)), 0.05)


# ----------------------------------------------------------------------- detections


def test_batched_detections_match_the_radar_sensor_model() -> None:
    """Noise-free: the study's batched Doppler path reproduces RadarSensorModel exactly."""
    model = paper.paper_radar_model({"sigma_azimuth": 0.0, "sigma_velocity": 0.0})
    setup = paper.paper_setup()
    np.testing.assert_allclose(setup.mounts, model.mounts)
    rng = np.random.default_rng(3)
    state = np.array([0.26, 10.0, 0.1])
    points = model.random_points_in_view(100, rng)
    cycle = model.sample_cycle(points, np.zeros_like(points), np.zeros(100, int), state, rng)
    assert len(cycle) == 100  # all in view, no clutter, no occlusion: the paper's scene
    geometry = paper.Geometry(
        cycle.sensor[None],
        np.asarray(cycle.azimuth)[None],
        np.zeros((1, 100)),
        np.zeros((1, 100)),
    )
    ours = paper.true_radial_velocity(geometry, state, setup)
    np.testing.assert_allclose(ours[0], cycle.radial_velocity, atol=1e-12)


def test_drawn_geometry_covers_every_field_of_view_and_noise_is_scaled() -> None:
    setup = paper.paper_setup()
    rng = np.random.default_rng(0)
    geometry = paper.draw_geometry(2000, 100, setup, rng)
    counts = np.bincount(geometry.sensor.ravel(), minlength=4) / geometry.sensor.size
    np.testing.assert_allclose(counts, 0.25, atol=0.01)
    assert np.abs(geometry.azimuth).max() <= setup.half_fov
    assert np.abs(geometry.azimuth).max() > 0.99 * setup.half_fov
    state = np.array([0.1, 10.0, 0.0])
    sensor, azimuth, velocity = paper.sample_detections(geometry, state, setup)
    mount = setup.mounts[sensor]
    v_ref = stationary_radial_velocity(
        state, mount[..., 2] + geometry.azimuth, mount[..., 0], mount[..., 1]
    )
    assert np.std(velocity - v_ref) == pytest.approx(setup.sigma_velocity, rel=0.01)
    assert np.std(azimuth - geometry.azimuth) == pytest.approx(setup.sigma_azimuth, rel=0.01)
    with pytest.raises(ValueError, match="n_cycles"):
        paper.draw_geometry(0, 100, setup, rng)


# ----------------------------------------------------------------------- small end-to-end run


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("paper_small")
    result = paper.run_paper_study(trials=10, seed=5, out=out, progress=False, sweep_cycles=100)
    return out, result


def test_small_run_writes_all_files_with_the_schema(small_run: tuple[Path, dict]) -> None:
    out, result = small_run
    rows = json.loads((out / "table1.json").read_text())
    assert isinstance(rows, list) and len(rows) == 12
    assert {(r["estimator"], r["vy"]) for r in rows} == {
        (name, vy)
        for name in ("LSQ2", "wLSQ2", "ODR2", "LSQ3", "wLSQ3", "ODR3")
        for vy in (0.0, 0.1)
    }
    for row in rows:
        assert set(row) == TABLE_KEYS
        assert all(np.isfinite(row[k]) for k in TABLE_KEYS - {"estimator"})
        assert row["d_std"] > 0 and row["d_bias"] >= 0
    md = (out / "table1.md").read_text()
    assert "1.97 (1.59)" in md and "47.70" in md  # the paper's values beside ours
    assert "Mounts" in md and "CRLB" in md
    for name in ("fig6.png", "fig7.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    study = json.loads((out / "study.json").read_text())
    assert study["meta"]["trials"] == 10
    assert len(study["meta"]["setup"]["mounts"]) == 4
    assert len(study["findings"]) == 5
    assert set(study["robustness"]["std_ratio"]) == {str(n) for n in paper.SWEEP_CLUTTER if n}
    assert "clutter robustness" in md
    sweeps = json.loads((out / "sweeps.json").read_text())
    assert {p["kind"] for p in sweeps} == {"speed", "drift", "targets", "clutter"}
    assert all(p["crlb"] for p in sweeps)
    assert result["table1"] == rows


def test_results_do_not_depend_on_workers(tmp_path: Path) -> None:
    kwargs = {"trials": 5, "seed": 11, "progress": False, "sweeps": False, "chunk_trials": 2}
    one = paper.run_paper_study(out=tmp_path / "one", workers=1, **kwargs)
    two = paper.run_paper_study(out=tmp_path / "two", workers=2, **kwargs)
    assert one["table1"] == two["table1"]
    other_seed = paper.run_paper_study(out=tmp_path / "s", workers=1, **{**kwargs, "seed": 12})
    assert other_seed["table1"] != one["table1"]


def test_a_single_trial_runs(tmp_path: Path) -> None:
    result = paper.run_paper_study(trials=1, out=tmp_path, progress=False, sweeps=False)
    assert all(r["d_std"] == 0.0 and r["d_bias"] > 0 for r in result["table1"])
    assert not result["findings"][0]["holds"]  # one trial cannot show an unbiased 3 DOF


def test_bad_arguments_raise() -> None:
    with pytest.raises(ValueError, match="trials"):
        paper.run_paper_study(trials=0, progress=False)
    with pytest.raises(ValueError, match="workers"):
        paper.run_paper_study(trials=1, workers=0, progress=False)


def test_cli_arguments(tmp_path: Path) -> None:
    parser = argparse.ArgumentParser()
    paper.add_paper_arguments(parser)
    defaults = parser.parse_args([])
    assert (defaults.trials, defaults.seed, defaults.workers) == (10_000, 0, 1)
    args = parser.parse_args(["--trials", "0", "--out", str(tmp_path), "--no-progress"])
    assert paper.run_paper_from_args(args) == 2


# ----------------------------------------------------------------------- the paper's findings


#: A Table I that satisfies the five findings (rounded from a 10 000-trial run); the
#: checker must reject it once one number is changed.
PASSING_TABLE = {
    # name: (d_std, d_bias, yaw_std, yaw_bias, speed_std, speed_bias) at vy = 0, then 0.1
    "LSQ2": (
        (1.20, 0.25, 0.473, -4.4e-3, 0.0195, -1.4e-3),
        (1.05, 40.0, 0.86, 0.716, 0.0198, -1.6e-3),
    ),
    "wLSQ2": (
        (1.16, 0.24, 0.453, -3.5e-3, 0.0182, -1.8e-3),
        (1.00, 41.3, 0.873, 0.744, 0.0184, -1.8e-3),
    ),
    "ODR2": (
        (1.16, 0.03, 0.453, -5.0e-4, 0.0182, 1.2e-3),
        (1.00, 41.4, 0.875, 0.746, 0.0184, 1.3e-3),
    ),
    "LSQ3": (
        (2.10, 0.30, 0.793, -7.7e-3, 0.0196, -1.3e-3),
        (2.10, 0.30, 0.793, -7.7e-3, 0.0196, -1.3e-3),
    ),
    "wLSQ3": (
        (2.10, 0.30, 0.767, -8.0e-3, 0.0183, -1.7e-3),
        (2.10, 0.30, 0.767, -8.0e-3, 0.0183, -1.7e-3),
    ),
    "ODR3": (
        (2.10, 0.02, 0.767, -1.4e-3, 0.0183, 1.3e-3),
        (2.10, 0.02, 0.767, -1.4e-3, 0.0183, 1.3e-3),
    ),
}


def _passing_rows() -> list[dict]:
    keys = ("d_std", "d_bias", "yaw_rate_std", "yaw_rate_bias", "speed_std", "speed_bias")
    return [
        {"estimator": name, "vy": vy, **dict(zip(keys, values[k], strict=True))}
        for name, values in PASSING_TABLE.items()
        for k, vy in enumerate((0.0, 0.1))
    ]


def test_findings_checker_accepts_a_passing_table_and_can_fail() -> None:
    assert [f["holds"] for f in paper.check_findings(_passing_rows(), 10_000)] == [True] * 5
    both = (0.0, 0.1)
    three = ("LSQ3", "wLSQ3", "ODR3")
    perturbations = [
        ([((vy, n), "d_std", 2.6) for vy in both for n in three], {0}),  # std above 2.5 m
        ([((vy, "LSQ3"), "d_bias", 0.7) for vy in both], {0}),  # biased 3-DOF end position
        ([((0.1, "ODR2"), "d_bias", 2.0)], {1}),  # slip no longer biases the 2-DOF position
        ([((0.1, "wLSQ2"), "yaw_rate_bias", 0.05)], {1}),  # ... nor its yaw rate
        ([((0.1, "LSQ3"), "yaw_rate_std", 0.85)], {2}),  # slip changes 3-DOF accuracy
        ([((0.1, "LSQ3"), "yaw_rate_bias", 0.1)], {1, 2}),  # a 3-DOF slip bias: both
        ([((0.0, "wLSQ2"), "speed_std", 0.0196)], {3}),  # wLSQ no better than LSQ
        ([((vy, "ODR3"), "yaw_rate_std", 0.78) for vy in both], {4}),  # ODR less accurate
        ([((0.0, "ODR2"), "yaw_rate_bias", 5e-3)], {4}),  # ODR biased
    ]
    for changes, failing in perturbations:
        rows = _passing_rows()
        for key, field, value in changes:
            next(r for r in rows if (r["vy"], r["estimator"]) == key)[field] = value
        holds = [f["holds"] for f in paper.check_findings(rows, 10_000)]
        assert {i for i, h in enumerate(holds) if not h} == failing, (changes, holds)


def test_the_five_findings_hold_and_odr_reaches_the_bound(tmp_path: Path) -> None:
    result = paper.run_paper_study(trials=100, seed=1, out=tmp_path, progress=False, sweeps=False)
    rows = result["table1"]
    findings = paper.check_findings(rows, 100)
    assert [f["holds"] for f in findings] == [True] * 5, findings
    table = {(r["vy"], r["estimator"]): r for r in rows}
    # the numbers behind them: 3-DOF end std < 2.5 m; slip: tens of metres in 2 DOF, and a
    # 2-DOF yaw-rate bias of about half the turn-state bias (half the loop is turns)
    assert max(table[(vy, "ODR3")]["d_std"] for vy in (0.0, 0.1)) < 2.5
    assert min(table[(0.1, n)]["d_bias"] for n in ("LSQ2", "wLSQ2", "ODR2")) > 10.0
    assert table[(0.1, "ODR2")]["yaw_rate_bias"] > 0.5
    # Cramér-Rao bound (independent: the model's information matrix over the geometry)
    crlb = paper.table_crlb(paper.paper_setup(), np.random.default_rng(0))
    for dof in (2, 3):
        odr, bound = table[(0.0, f"ODR{dof}")], crlb[f"{dof}_0.0"]
        assert odr["yaw_rate_std"] == pytest.approx(bound["yaw_rate_std"], rel=0.05)
        assert odr["speed_std"] == pytest.approx(bound["speed_std"], rel=0.05)
        assert table[(0.0, f"LSQ{dof}")]["yaw_rate_std"] >= 0.98 * bound["yaw_rate_std"]


# ----------------------------------------------------------------------- sweeps


def _sweep(kind: str, value: float, n_cycles: int) -> dict:
    point = next(p for p in paper.sweep_definitions() if p["kind"] == kind and p["value"] == value)
    task = {
        "setup": paper.paper_setup(),
        "point": point,
        "n_cycles": n_cycles,
        "seed_sequence": np.random.SeedSequence(7),
    }
    return paper._sweep_point(task)


def test_clutter_sweep_shows_robustness() -> None:
    clean = _sweep("clutter", 0, 2000)
    heavy = _sweep("clutter", 330, 2000)
    bound = clean["crlb"]["3"]
    assert clean["estimators"]["ODR3"]["yaw_rate_std"] == pytest.approx(bound, rel=0.1)
    ratio = (
        heavy["estimators"]["ODR3"]["yaw_rate_std"] / clean["estimators"]["ODR3"]["yaw_rate_std"]
    )
    assert ratio < 1.5
    # without outlier rejection the clutter ruins the fit
    assert heavy["estimators"]["ODR3 no rejection"]["yaw_rate_std"] > 10 * bound


def test_drift_sweep_biases_odr2_as_the_model_error_predicts_but_not_odr3() -> None:
    point = _sweep("drift", 0.1, 3000)
    odr2, odr3 = point["estimators"]["ODR2"], point["estimators"]["ODR3"]
    # reference: the unmodelled term vy sin(theta), projected by least squares onto the
    # 2-DOF columns of noise-free cycles, gives the yaw-rate error it causes
    setup = paper.paper_setup()
    geometry = paper.draw_geometry(2000, 100, setup, np.random.default_rng(1))
    mount = setup.mounts[geometry.sensor]
    theta = mount[..., 2] + geometry.azimuth
    rows = system_matrix(theta, mount[..., 0], mount[..., 1], 2)
    rhs = np.einsum("bni,bn->bi", rows, 0.1 * np.sin(theta))[..., None]
    projected = np.linalg.solve(rows.transpose(0, 2, 1) @ rows, rhs)[..., 0]
    assert odr2["yaw_rate_bias"] == pytest.approx(np.rad2deg(projected[:, 0].mean()), rel=0.1)
    assert abs(odr3["yaw_rate_bias"]) < 4 * odr3["yaw_rate_std"] / np.sqrt(3000)
