"""Multi-agent episodes: a built-in policy per vehicle, metrics per vehicle and pooled; the demo."""

from __future__ import annotations

import json

import numpy as np
import pytest

from radar_ego_env.evaluation.demo import run_demo
from radar_ego_env.evaluation.loop.multi_agent import (
    is_multi_agent_run,
    multi_agent_metrics,
    run_multi_agent_episode,
)
from radar_ego_env.evaluation.loop.rollout import RunSettings

THREE = {
    "controlled_vehicles": 3,
    "vehicles_count": 3,
    "observation": {"type": "MultiAgentObservation", "observation_config": {"type": "Kinematics"}},
    "action": {"type": "MultiAgentAction", "action_config": {"type": "DiscreteMetaAction"}},
}


def test_what_is_a_multi_agent_run() -> None:
    assert is_multi_agent_run(RunSettings("RadarEgo/intersection-multi-agent-v2"))
    assert is_multi_agent_run(RunSettings("highway-fast-v0", config=THREE))
    assert not is_multi_agent_run(RunSettings("highway-fast-v0"))
    assert not is_multi_agent_run(RunSettings("highway-fast-v0", config={"vehicles_count": 3}))


def test_one_record_per_vehicle_of_its_own_cycles_and_pooled_metrics() -> None:
    settings = RunSettings("RadarEgo/highway-fast-v0", policy="random", config=THREE, max_steps=3)
    records = run_multi_agent_episode(settings, seed=2)
    assert len(records) == 3 and all(r.cycles > 0 and r.steps == 3 for r in records)
    # each vehicle's truth is its own motion: the vehicles drive at different speeds
    assert len({round(float(np.mean(r.truth[:, 1])), 2) for r in records}) > 1
    again = run_multi_agent_episode(settings, seed=2)
    for a, b in zip(records, again, strict=True):
        np.testing.assert_array_equal(a.estimate, b.estimate)
    metrics = multi_agent_metrics(records)
    assert len(metrics["vehicles"]) == 3
    # pooled RMSE over all cycles of all vehicles, computed from the records directly
    errors = np.concatenate([(r.estimate - r.truth)[r.valid] for r in records])
    np.testing.assert_allclose(metrics["pooled"]["vx_rmse"], np.sqrt(np.mean(errors[:, 1] ** 2)))
    for record, vehicle in zip(records, metrics["vehicles"], strict=True):
        own = (record.estimate - record.truth)[record.valid]
        np.testing.assert_allclose(vehicle["vx_rmse"], np.sqrt(np.mean(own[:, 1] ** 2)))


def test_a_policy_that_cannot_drive_each_vehicle_is_refused() -> None:
    settings = RunSettings("RadarEgo/intersection-multi-agent-v2", policy="pilot")
    with pytest.raises(ValueError, match="cannot drive a multi-agent scenario"):
        run_multi_agent_episode(settings, seed=0)


def test_the_demo_of_a_multi_agent_scenario(tmp_path) -> None:
    summary = run_demo(
        "RadarEgo/intersection-multi-agent-v2",
        policy="controller",
        out=tmp_path,
        config={"duration": 2, "initial_vehicle_count": 2},
        animation=None,
    )
    stored = json.loads((tmp_path / "metrics.json").read_text())
    assert len(stored["vehicles"]) == 2 and "vx_rmse" in stored["pooled"]
    assert (tmp_path / "estimate_vs_truth_vehicle1.png").exists()
    assert "vehicle 1" in summary.table and "pooled over 2 vehicles" in summary.table


def test_the_demo_animation_shows_every_controlled_vehicles_detections(
    tmp_path, monkeypatch
) -> None:
    """Every frame of the demo's animation draws each controlled vehicle's own detections."""
    import radar_ego_env.highway.overlays as overlays

    drawn: list[tuple[int, int]] = []  # (frame, vehicle id) of every draw_detections call
    frames: list[int] = [0]
    draw, render_frame = overlays.draw_detections, overlays.refresh_frame

    def recording(env, cycle, *args, **kwargs):
        drawn.append((frames[0], id(env.unwrapped.vehicle)))
        return draw(env, cycle, *args, **kwargs)

    def counting(env):
        frames[0] += 1
        return render_frame(env)

    monkeypatch.setattr(overlays, "draw_detections", recording)
    monkeypatch.setattr(overlays, "refresh_frame", counting)
    summary = run_demo(
        "RadarEgo/intersection-multi-agent-v2",
        policy="idle",
        out=tmp_path,
        config={"duration": 1, "initial_vehicle_count": 2},
        animation="gif",
    )
    assert summary.paths["animation"].stat().st_size > 0
    per_frame: dict[int, set[int]] = {}
    for frame, vehicle in drawn:
        per_frame.setdefault(frame, set()).add(vehicle)
    assert frames[0] > 2 and set(per_frame) == set(range(frames[0]))
    assert all(len(vehicles) == 2 for vehicles in per_frame.values())
