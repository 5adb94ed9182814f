"""One run setup: prepare_run checks a run once, before --out; the library does not repeat it."""

from __future__ import annotations

import doctest
import json
from pathlib import Path

import pytest

from radar_ego_env.evaluation.agents.policies import BUILTIN_POLICIES
from radar_ego_env.evaluation.loop.closed_loop import evaluate
from radar_ego_env.evaluation.loop.rollout import RunSettings
from radar_ego_env.evaluation.runtime import setup as run_setup
from radar_ego_env.evaluation.runtime.interruption import RunInterrupted
from radar_ego_env.evaluation.runtime.progress_store import ProgressStore, RunStore
from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run
from radar_ego_env.evaluation.sweep.grid import parse_vary
from radar_ego_env.evaluation.sweep.run import plan_sweep, run_sweep

TINY = {"duration": 2, "vehicles_count": 3}
SCENARIO = {"lane-keeping": "RadarEgo/lane-keeping-v0"}


def test_doctests() -> None:
    from radar_ego_env.evaluation.runtime import interruption

    for module in (run_setup, interruption):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.failed == 0 and result.attempted > 0


def test_pilot_gets_its_action_and_features_once(monkeypatch: pytest.MonkeyPatch) -> None:
    """The policy is built once and the env checked once; evaluate(setup) checks nothing."""
    from radar_ego_env.evaluation.agents import policies, policy_setup
    from radar_ego_env.evaluation.runtime import preflight

    made: list[str] = []
    real_make = policies.make_policy
    monkeypatch.setattr(
        policies, "make_policy", lambda spec, **k: made.append(spec) or real_make(spec, **k)
    )
    checked: list[str] = []
    real_check = preflight.check_env
    monkeypatch.setattr(
        preflight, "check_env", lambda *a, **k: checked.append(a[0]) or real_check(*a, **k)
    )
    setup = prepare_run(RunRequest("evaluate", "highway-fast-v0", policy="pilot", config=TINY))
    assert made == ["pilot"] and checked == ["highway-fast-v0"]
    assert setup.settings.config["action"]["type"] == "ContinuousAction"
    assert "yaw_rate" in setup.settings.ego_motion["extra_features"]
    assert setup.out is None and setup.store is None

    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("evaluate repeated a check of the run setup")

    monkeypatch.setattr(policy_setup, "check_policy_supports", refuse)
    monkeypatch.setattr(policy_setup, "configure_for_policy", refuse)
    monkeypatch.setattr(preflight, "check_env", refuse)
    monkeypatch.setattr(run_setup, "prepare_run", refuse)
    result = evaluate(setup, episodes=1, progress=False)
    assert result.settings == setup.settings


@pytest.mark.parametrize(
    ("request_", "fragment"),
    [
        (RunRequest("evaluate", "nope-v0"), "unknown environment id"),
        (RunRequest("evaluate", policy="kamikaze"), "unknown policy"),
        (RunRequest("evaluate", policy="/no/such/model.zip"), "model file not found"),
        (RunRequest("evaluate", "two-way-v0", policy="pilot"), "cannot drive two-way-v0"),
        (RunRequest("sweep", policy="pilot"), "at least one --vary"),
        (RunRequest("evaluate", workers=0), "workers must be a positive integer"),
        (RunRequest("evaluate", address="auto"), "--ray-address needs --backend ray"),
        (RunRequest("evaluate", backend="ray", address="auto"), "no running Ray cluster"),
        (RunRequest("evaluate", backend="ray", address="127.0.0.1:9"), "no Ray cluster"),
        (RunRequest("demo", animation="webm"), "animation must be"),
    ],
)
def test_bad_runs_fail_before_out_is_touched(
    request_: RunRequest, fragment: str, tmp_path: Path
) -> None:
    from dataclasses import replace

    pytest.importorskip("ray") if request_.backend == "ray" else None
    out = tmp_path / "never"
    with pytest.raises(ValueError, match=fragment):
        prepare_run(replace(request_, out=out))
    assert not out.exists()


def test_a_different_run_in_out_is_refused_the_same_resumes(tmp_path: Path) -> None:
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config=TINY)
    ProgressStore(tmp_path, settings).start()
    request = RunRequest.for_settings("evaluate", settings, out=tmp_path)
    assert prepare_run(request).resume
    other = RunRequest.for_settings("evaluate", settings, out=tmp_path, policy="random")
    with pytest.raises(ValueError, match=r"interrupted run with other settings \(policy\)"):
        prepare_run(other)
    replaced: list[str] = []
    fresh = prepare_run(
        RunRequest.for_settings("evaluate", settings, out=tmp_path, policy="random",
                                overwrite=True), announce=replaced.append,
    )  # fmt: skip
    assert not fresh.resume and not (tmp_path / "progress").exists()
    assert replaced and "--overwrite: replacing" in replaced[0]


def test_sweep_into_a_folder_of_another_sweep_is_refused(tmp_path: Path) -> None:
    vary = [parse_vary("faults.mount_yaw_error=0,0.1")]
    first = RunRequest("sweep", policy="idle", config=TINY, vary=vary, out=tmp_path,
                       identity={"episodes": 1, "seed": 0})  # fmt: skip
    setup = prepare_run(first)
    assert isinstance(setup.store, RunStore) and setup.store.exists() and not setup.resume
    assert prepare_run(first).resume  # the same sweep again: resumed
    from dataclasses import replace

    with pytest.raises(ValueError, match=r"holds a sweep with other settings \(episodes\)"):
        prepare_run(replace(first, identity={"episodes": 2, "seed": 0}))
    with pytest.raises(ValueError, match=r"other settings \(vary"):
        prepare_run(replace(first, vary=[parse_vary("faults.mount_yaw_error=0,0.2")]))


def test_train_refuses_a_saved_model_without_resume(tmp_path: Path) -> None:
    pytest.importorskip("stable_baselines3")
    (tmp_path / "model.zip").write_text("a model")
    meta = {"timesteps_trained": 512, "interrupted": True}
    (tmp_path / "training.json").write_text(json.dumps(meta))
    request = RunRequest("train", config=TINY, algo="dqn", out=tmp_path)
    with pytest.raises(ValueError, match=r"model\.zip, 512 steps, interrupted\); pass --resume"):
        prepare_run(request)
    from dataclasses import replace

    assert prepare_run(replace(request, resume=True)).resume
    with pytest.raises(ValueError, match="holds no run to continue"):
        prepare_run(replace(request, resume=True, out=tmp_path / "empty"))


def test_interrupted_evaluate_raises_the_one_interruption_type(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from radar_ego_env.evaluation.loop import closed_loop

    def interrupt(args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(closed_loop, "_task", interrupt)
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="idle", config=TINY)
    with pytest.raises(RunInterrupted, match="interrupted after 0 of 2 episodes") as caught:
        evaluate(settings, episodes=2, progress=False)
    assert caught.value.unit == "episodes" and caught.value.result.partial


@pytest.mark.slow
@pytest.mark.parametrize("policy", BUILTIN_POLICIES)
def test_every_builtin_policy_runs_through_evaluate_and_sweep(policy: str, tmp_path: Path) -> None:
    env_id = SCENARIO.get(policy, "RadarEgo/highway-fast-v0")
    config = None if policy == "lane-keeping" else TINY  # lane-keeping-v0 has no duration
    request = RunRequest("evaluate", env_id, policy=policy, config=config, max_steps=2)
    result = evaluate(prepare_run(request), episodes=1, progress=False)
    assert result.metrics["truth"]["episodes"] == result.metrics["radar"]["episodes"] == 1
    assert result.radar[0].cycles > 0 and 0 < result.radar[0].steps <= 2
    vary = [parse_vary("faults.mount_yaw_error=0,0.05")]
    sweep = prepare_run(
        RunRequest("sweep", env_id, policy=policy, config=config, max_steps=2, vary=vary,
                   out=tmp_path, identity={"episodes": 1, "seed": 0}),
    )  # fmt: skip
    assert all(p.settings.config == sweep.settings.config for p in sweep.points)
    data = run_sweep(plan_sweep(sweep.points, vary, 1, 0, tmp_path), progress=False, figure=False)
    assert data["status"] == "complete" and data["points_done"] == 2
