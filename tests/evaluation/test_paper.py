"""Tests of the paper reproduction (``radar-ego paper``, Kellner et al. Section IV)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from radar_ego_env.estimation.model import stationary_radial_velocity, system_matrix
from radar_ego_env.evaluation import paper
from radar_ego_env.kinematics import integrate_end_pose_iso
from radar_ego_env.radar import StationaryBatch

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
    end = integrate_end_pose_iso(schedule, 0.05)
    np.testing.assert_allclose(end[:2], 0.0, atol=1e-9)
    assert end[2] == pytest.approx(2 * np.pi)


def test_integrator_matches_the_closed_form_arc() -> None:
    # constant (omega, vx, vy) for T: the body velocity rotates with the heading, so the
    # end point is int_0^T R(omega t) v dt in closed form
    omega, vx, vy, n, dt = 0.3, 8.0, 0.5, 40, 0.05
    t_end = n * dt
    end = integrate_end_pose_iso(np.tile([omega, vx, vy], (n, 1)), dt)
    a, b = np.sin(omega * t_end) / omega, (1 - np.cos(omega * t_end)) / omega
    np.testing.assert_allclose(end, [vx * a - vy * b, vx * b + vy * a, omega * t_end], atol=1e-12)
    straight = integrate_end_pose_iso(np.tile([0.0, 10.0, 0.2], (20, 1)), 0.05)
    np.testing.assert_allclose(straight, [10.0, 0.2, 0.0], atol=1e-12)


def test_integrator_matches_fine_euler_on_the_slip_loop() -> None:
    schedule = paper.loop_schedule(0.1)
    dt, sub = 0.05, 200
    fine = np.repeat(schedule, sub, axis=0)
    heading = np.cumsum(fine[:, 0]) * (dt / sub) - fine[:, 0] * (dt / sub) / 2  # midpoint
    c, s = np.cos(heading), np.sin(heading)
    x = np.sum(c * fine[:, 1] - s * fine[:, 2]) * dt / sub
    y = np.sum(s * fine[:, 1] + c * fine[:, 2]) * dt / sub
    end = integrate_end_pose_iso(schedule, dt)
    np.testing.assert_allclose(end[:2], [x, y], atol=1e-3)
    # the slip rotates each turn's chord by the same slip angle: by symmetry the loop
    # still closes, though each turn ends elsewhere than without slip
    np.testing.assert_allclose(end[:2], 0.0, atol=1e-9)
    turn = slice(120, 240)
    shift = integrate_end_pose_iso(schedule[turn], dt) - integrate_end_pose_iso(
        paper.loop_schedule(0.0)[turn], dt
    )
    assert np.hypot(*shift[:2]) > 0.3


def test_integrator_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match="shape"):
        integrate_end_pose_iso(np.zeros((10, 2)), 0.05)


# ----------------------------------------------------------------------- detections


def test_batched_detections_match_the_radar_sensor_model() -> None:
    """Noise-free: the study's batched Doppler path reproduces RadarSensorModel exactly."""
    model = paper.paper_radar_model({"sigma_azimuth": 0.0, "sigma_velocity": 0.0})
    setup = paper.paper_setup()
    np.testing.assert_allclose(setup.mounts, model.mounts)
    rng = np.random.default_rng(3)
    state = np.array([0.26, 10.0, 0.1])
    points = model.random_points_in_view(100, rng)
    cycle, _ = model.sample_cycle(points, np.zeros_like(points), np.zeros(100, int), state, rng)
    assert len(cycle) == 100  # all in view, no clutter, no occlusion: the paper's scene
    batch = StationaryBatch(
        cycle.sensor[None],
        np.asarray(cycle.azimuth)[None],
        np.zeros((1, 100)),
        np.zeros((1, 100)),
        setup.mounts,
        setup.sigma_azimuth,
        setup.sigma_velocity,
        setup.half_fov,
    )
    ours = batch.true_radial_velocity(state)
    np.testing.assert_allclose(ours[0], cycle.radial_velocity, atol=1e-12)
    # and the noisy detections of a zero-noise model are the truth
    zero_noise = paper.PaperSetup(model=model)
    drawn = zero_noise.draw(3, 100, np.random.default_rng(0))
    detections = drawn.detections(state)
    np.testing.assert_array_equal(detections.azimuth, drawn.azimuth)
    np.testing.assert_array_equal(detections.radial_velocity, drawn.true_radial_velocity(state))


@pytest.mark.parametrize("kernel", ["numpy", "numba"])
def test_study_measurements_equal_the_batch_detections(kernel: str) -> None:
    """Table I's detections (StationaryBatch.measure: both slips in one pass, with the
    measured azimuths' cos/sin) are StationaryBatch.detections at every cycle's state,
    to rounding, with either kernel."""
    setup = paper.paper_setup()
    batch = setup.draw(50, 100, np.random.default_rng(11))
    rng = np.random.default_rng(12)
    states = rng.normal([0.2, 10.0, 0.1], [0.1, 3.0, 0.2], (2, 50, 3))
    measured = batch.measure(states, kernel=kernel)
    assert measured.kernel == kernel and measured.radial_velocity.shape == (2, 50, 100)
    for k in range(2):
        expected = batch.detections(states[k])
        np.testing.assert_array_equal(measured.azimuth, expected.azimuth)
        np.testing.assert_allclose(
            measured.radial_velocity[k], expected.radial_velocity, rtol=0, atol=1e-12
        )
    theta = setup.mounts[batch.sensor, 2] + expected.azimuth
    np.testing.assert_allclose(measured.cos, np.cos(theta), rtol=0, atol=1e-15)
    np.testing.assert_allclose(measured.sin, np.sin(theta), rtol=0, atol=1e-15)
    one = batch.measure(states[0, 0], kernel=kernel)  # one state for every cycle
    np.testing.assert_allclose(
        one.radial_velocity, batch.detections(states[0, 0]).radial_velocity, atol=1e-12
    )


def test_a_trial_with_the_numpy_reference_equals_the_compiled_one(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The whole Table I chain (measure, the six estimators in one compiled pass) against
    the NumPy reference (``RADAR_EGO_KERNEL=numpy``: NumPy measurements, each estimator's
    own reference path): the same per-trial sums and end errors to rounding."""
    from radar_ego_env.estimation.kernels import numba_available
    from radar_ego_env.evaluation.paper.table1 import Table1Task, simulate_chunk

    if not numba_available():
        pytest.skip("numba not installed")
    task = Table1Task(paper.paper_setup(), 1, np.random.SeedSequence(21))
    fast = simulate_chunk(task)
    monkeypatch.setenv("RADAR_EGO_KERNEL", "numpy")
    ref = simulate_chunk(task)
    scale = np.abs(ref.sums).max(axis=-1, keepdims=True)
    np.testing.assert_allclose(fast.sums / scale, ref.sums / scale, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.ends, ref.ends, rtol=0, atol=1e-9)


def test_drawn_geometry_covers_every_field_of_view_and_noise_is_scaled() -> None:
    setup = paper.paper_setup()
    rng = np.random.default_rng(0)
    geometry = setup.draw(2000, 100, rng)
    counts = np.bincount(geometry.sensor.ravel(), minlength=4) / geometry.sensor.size
    np.testing.assert_allclose(counts, 0.25, atol=0.01)
    assert np.abs(geometry.azimuth).max() <= setup.half_fov
    assert np.abs(geometry.azimuth).max() > 0.99 * setup.half_fov
    state = np.array([0.1, 10.0, 0.0])
    detections = geometry.detections(state)
    mount = setup.mounts[detections.sensor]
    v_ref = stationary_radial_velocity(
        state, mount[..., 2] + geometry.azimuth, mount[..., 0], mount[..., 1]
    )
    velocity, azimuth = detections.radial_velocity, detections.azimuth
    assert np.std(velocity - v_ref) == pytest.approx(setup.sigma_velocity, rel=0.01)
    assert np.std(azimuth - geometry.azimuth) == pytest.approx(setup.sigma_azimuth, rel=0.01)
    with pytest.raises(ValueError, match="n_cycles"):
        setup.draw(0, 100, rng)


# ----------------------------------------------------------------------- small end-to-end run


@pytest.fixture(scope="module")
def small_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, paper.PaperStudyResult]:
    out = tmp_path_factory.mktemp("paper_small")
    result = paper.run_paper_study(trials=10, seed=5, out=out, progress=False, sweep_cycles=100)
    return out, result


def test_small_run_writes_all_files_with_the_schema(
    small_run: tuple[Path, paper.PaperStudyResult],
) -> None:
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
    assert "99.9%" in md and "undecided at this sample size" in md  # 10 trials decide little
    for name in ("fig6.png", "fig7.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    study = json.loads((out / "study.json").read_text())
    assert study["meta"]["trials"] == 10
    assert len(study["meta"]["setup"]["mounts"]) == 4
    assert [f["number"] for f in study["findings"]] == [1, 2, 3, 4, 5]
    assert {f["verdict"] for f in study["findings"]} <= {"holds", "undecided"}
    assert len(study["table1_standard_errors"]) == 12
    assert set(study["robustness"]["std_ratio"]) == {str(n) for n in paper.SWEEP_CLUTTER if n}
    assert "clutter robustness" in md
    sweeps = json.loads((out / "sweeps.json").read_text())
    assert {p["kind"] for p in sweeps} == {"speed", "drift", "targets", "clutter"}
    assert all(p["crlb"] for p in sweeps)
    assert [r.to_dict() for r in result.table1] == rows
    assert result.exit_code == 0
    assert set(result.files) == {
        "table1.json", "table1.md", "sweeps.json", "fig6.png", "fig7.png", "study.json"
    }  # fmt: skip


def test_results_do_not_depend_on_workers(tmp_path: Path) -> None:
    kwargs = {"trials": 5, "seed": 11, "progress": False, "sweeps": False, "chunk_trials": 2}
    one = paper.run_paper_study(out=tmp_path / "one", workers=1, **kwargs)
    two = paper.run_paper_study(out=tmp_path / "two", workers=2, **kwargs)
    assert one.table1 == two.table1
    np.testing.assert_array_equal(one.samples.sums, two.samples.sums)
    other_seed = paper.run_paper_study(out=tmp_path / "s", workers=1, **{**kwargs, "seed": 12})
    assert other_seed.table1 != one.table1


def test_a_single_trial_runs_and_decides_nothing_it_cannot(tmp_path: Path) -> None:
    result = paper.run_paper_study(trials=1, out=tmp_path, progress=False, sweeps=False)
    assert all(r.d_std == 0.0 and r.d_bias > 0 for r in result.table1)
    # one trial gives no standard error: every finding is undecided, none fails
    assert [f.verdict for f in result.findings] == ["undecided"] * 5
    assert result.exit_code == 0
    study = json.loads((tmp_path / "study.json").read_text())  # strict JSON: inf -> null
    assert study["findings"][0]["critical_value"] is None
    assert study["table1_standard_errors"][0]["d_std"] is None


def test_bad_arguments_raise_before_any_work(tmp_path: Path) -> None:
    for kwargs, match in (
        ({"trials": 0}, "trials"),
        ({"trials": 1, "workers": 0}, "workers"),
        ({"trials": 1, "sweep_cycles": 0}, "sweep_cycles"),
        ({"trials": 1, "confidence": 1.0}, "confidence"),
    ):
        with pytest.raises(ValueError, match=match):
            paper.run_paper_study(out=tmp_path / "never", progress=False, **kwargs)
    assert not (tmp_path / "never").exists()
    a_file = tmp_path / "file"
    a_file.write_text("")
    with pytest.raises(ValueError, match="not a directory"):
        paper.run_paper_study(trials=1, out=a_file, progress=False)


def test_the_findings_hold_or_are_undecided_and_odr_reaches_the_bound(tmp_path: Path) -> None:
    result = paper.run_paper_study(trials=100, seed=1, out=tmp_path, progress=False, sweeps=False)
    verdicts = [f.verdict for f in result.findings]
    # 100 trials decide findings 2-4 (paired comparisons, large margins); 1 and 5 need more
    assert verdicts[1:4] == ["holds"] * 3, result.findings
    assert "violated" not in verdicts
    table = {(r.vy, r.estimator): r for r in result.table1}
    # the numbers behind them: 3-DOF end std < 2.5 m; slip: tens of metres in 2 DOF, and a
    # 2-DOF yaw-rate bias of about half the turn-state bias (half the loop is turns)
    assert max(table[(vy, "ODR3")].d_std for vy in (0.0, 0.1)) < 2.5
    assert min(table[(0.1, n)].d_bias for n in ("LSQ2", "wLSQ2", "ODR2")) > 10.0
    assert table[(0.1, "ODR2")].yaw_rate_bias > 0.5
    # Cramér-Rao bound (independent: the model's information matrix over the geometry)
    crlb = paper.table_crlb(paper.paper_setup(), np.random.default_rng(0))
    for dof in (2, 3):
        odr, bound = table[(0.0, f"ODR{dof}")], crlb[f"{dof}_0.0"]
        assert odr.yaw_rate_std == pytest.approx(bound["yaw_rate_std"], rel=0.05)
        assert odr.speed_std == pytest.approx(bound["speed_std"], rel=0.05)
        assert table[(0.0, f"LSQ{dof}")].yaw_rate_std >= 0.98 * bound["yaw_rate_std"]


# ----------------------------------------------------------------------- sweeps


def _sweep(kind: str, value: float, n_cycles: int) -> paper.SweepResult:
    point = next(p for p in paper.sweep_definitions() if p.kind == kind and p.value == value)
    task = paper.SweepTask(paper.paper_setup(), point, n_cycles, np.random.SeedSequence(7))
    return paper.run_sweep_point(task)


def test_clutter_sweep_shows_robustness() -> None:
    clean = _sweep("clutter", 0, 2000)
    heavy = _sweep("clutter", 330, 2000)
    bound = clean.crlb["3"]
    assert clean.estimators["ODR3"].yaw_rate_std == pytest.approx(bound, rel=0.1)
    ratio = heavy.estimators["ODR3"].yaw_rate_std / clean.estimators["ODR3"].yaw_rate_std
    assert ratio < 1.5
    # without outlier rejection the clutter ruins the fit
    assert heavy.estimators["ODR3 no rejection"].yaw_rate_std > 10 * bound


def test_drift_sweep_biases_odr2_as_the_model_error_predicts_but_not_odr3() -> None:
    point = _sweep("drift", 0.1, 3000)
    odr2, odr3 = point.estimators["ODR2"], point.estimators["ODR3"]
    # reference: the unmodelled term vy sin(theta), projected by least squares onto the
    # 2-DOF columns of noise-free cycles, gives the yaw-rate error it causes
    setup = paper.paper_setup()
    geometry = setup.draw(2000, 100, np.random.default_rng(1))
    mount = setup.mounts[geometry.sensor]
    theta = mount[..., 2] + geometry.azimuth
    rows = system_matrix(theta, mount[..., 0], mount[..., 1], 2)
    rhs = np.einsum("bni,bn->bi", rows, 0.1 * np.sin(theta))[..., None]
    projected = np.linalg.solve(rows.transpose(0, 2, 1) @ rows, rhs)[..., 0]
    assert odr2.yaw_rate_bias == pytest.approx(np.rad2deg(projected[:, 0].mean()), rel=0.1)
    assert abs(odr3.yaw_rate_bias) < 4 * odr3.yaw_rate_std / np.sqrt(3000)


# ----------------------------------------------------------------------- interrupt


def test_ctrl_c_writes_the_finished_trials(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from radar_ego_env.cli import main
    from radar_ego_env.evaluation.paper import study
    from radar_ego_env.evaluation.runner import TasksInterrupted

    def interrupted_after_one(self, function, tasks, **kwargs):
        raise TasksInterrupted({0: function(tasks[0])}, len(tasks))

    monkeypatch.setattr(study.TaskRunner, "run", interrupted_after_one)
    with pytest.raises(paper.StudyInterrupted) as info:
        paper.run_paper_study(trials=3, chunk_trials=2, out=tmp_path, progress=False)
    assert (info.value.trials_done, info.value.trials) == (2, 3)
    assert isinstance(info.value, KeyboardInterrupt)
    study_json = json.loads((tmp_path / "study.json").read_text())
    assert study_json["meta"]["interrupted"] and study_json["meta"]["trials"] == 2
    assert "Interrupted**: 2 of 3 trials" in (tmp_path / "table1.md").read_text()
    assert len(json.loads((tmp_path / "table1.json").read_text())) == 12
    argv = ["paper", "--trials", "26", "--no-sweeps", "--no-progress", "--out", str(tmp_path)]
    assert main(argv) == 130  # the first chunk (25 trials) finished
    err = capsys.readouterr().err
    assert "radar-ego paper: interrupted after 25 of 26 trials; wrote" in err
    assert "table1.md" in err
