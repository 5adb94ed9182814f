"""The evaluation tells a good radar from a broken one, both ways (issue 13).

Each case runs the continuous-action controllers through :func:`evaluate` (truth and radar
runs under the same seeds) and reads the verdicts of its ``"delta"`` block: with the
default radar the driving is *equivalent* to the truth (two one-sided tests within the
margins of ``stats.DEFAULT_CRITERIA``: return within 2 %, lateral error within 0.05 m...),
with a broken radar at least one driving metric is *degraded* (significant and material:
lateral error +25 %, ...). The pilot's broken cases are a mounting-yaw error and
sigma_velocity x 10; with two synchronous radars down its plausibility gates keep it on
the road (a test below; with the default asynchronous filter two radars down cost little:
README, "Driving on radar odometry"). Shorter episodes than the README's 20 x 30 s tables (the same
verdicts, measured there with the CLI) keep CI time small.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from radar_ego_env.evaluation import RunSettings, evaluate

# issue 19: the reward is descriptive (no physical unit) and zero collisions in 8 episodes
# are inconclusive under exact binomial bounds, so equivalence is asserted on these
DRIVING = ("lateral_error_rms", "steering_rms")
BROKEN = {
    "mount_yaw_error_0.08": {"faults": {"mount_yaw_error": 0.08}},
    "two_radars_down": {"faults": {"dropout_sensors": [0, 1]}},
}
# lane-keeping-v0: 14 s (the metrics skip the first 6 s: start transient); pilot: 12 s
LANE_KEEPING = RunSettings("RadarEgo/lane-keeping-v0", policy="lane-keeping", max_steps=140)
PILOT = RunSettings("RadarEgo/highway-fast-v0", policy="pilot", config={"duration": 12})
EPISODES = 8


def verdicts(settings: RunSettings, **changes) -> dict[str, dict]:
    result = evaluate(replace(settings, **changes), episodes=EPISODES, seed=3, progress=False)
    return result.metrics["delta"]


def assert_equivalent(delta: dict[str, dict], metrics: tuple[str, ...]) -> None:
    for metric in metrics:
        assert delta[metric]["verdict"] == "equivalent", (metric, delta[metric])
    degraded = [m for m, d in delta.items() if d["verdict"] == "degraded"]
    assert not degraded, {m: delta[m] for m in degraded}


@pytest.mark.slow
def test_lane_keeping_on_the_default_radar_is_equivalent_to_the_truth() -> None:
    assert_equivalent(verdicts(LANE_KEEPING), DRIVING)


@pytest.mark.slow
def test_lane_keeping_sees_a_mounting_yaw_error() -> None:
    delta = verdicts(LANE_KEEPING, **BROKEN["mount_yaw_error_0.08"])
    lateral = delta["lateral_error_rms"]
    # issue 19: with margins in metres (0.10 m / 0.20 m) a few centimetres of standing
    # offset are measured (significant) but not material: not "degraded" any more
    assert lateral["significant"] and lateral["verdict"] != "degraded", lateral
    # docs/controllers.md: K_v / K_e * u * eps = 0.16 m/(m/s) * 0.66 m/s of standing offset
    # on top of ~0.11 m RMS tracking: the RMS grows by a few centimetres, not by metres
    assert 0.03 < lateral["mean"] < 0.2


@pytest.mark.slow
def test_pilot_on_the_default_radar_is_equivalent_to_the_truth() -> None:
    assert_equivalent(verdicts(PILOT), (*DRIVING, "speed_error_rms", "lane_departures"))


PILOT_BROKEN = {
    "mount_yaw_error_0.08": BROKEN["mount_yaw_error_0.08"],
    "sigma_velocity_x10": {"radar": {"sigma_velocity": 1.0}},
}


@pytest.mark.slow
@pytest.mark.parametrize("case", sorted(PILOT_BROKEN))
def test_pilot_sees_a_broken_radar(case: str) -> None:
    delta = verdicts(PILOT, **PILOT_BROKEN[case])
    degraded = {m for m, d in delta.items() if d["verdict"] == "degraded"}
    # issue 19: the paired t interval and a 0.20 m materiality decide; on these 8 short
    # episodes sigma_velocity x 10 shows in the lane-centring part of the lateral error
    # (centring_error_rms) while the overall RMS's interval still crosses zero
    lateral = {"lateral_error_rms", "centring_error_rms"}
    assert degraded & lateral, {m: delta[m] for m in lateral}


@pytest.mark.slow
def test_pilot_does_not_steer_on_the_wild_estimates_of_two_radars() -> None:
    """Two synchronous radars down: 3-DOF solutions of two radars' detections in one cycle
    can be off by rad/s; the pilot's plausibility gates reject them and it stays in its
    lanes (it left the road in some episodes before it had them). The radar's own metrics
    still show the fault. Pinned to ``timing="substep"``: the default asynchronous filter
    combines the two rear radars' cycles over time and gives no wild estimates to reject
    (yaw-rate RMSE 0.04 rad/s on these seeds), so it could not test the gates."""
    result = evaluate(
        replace(PILOT, radar={"timing": "substep"}, **BROKEN["two_radars_down"]),
        episodes=EPISODES,
        seed=3,
        progress=False,
    )
    delta = result.metrics["delta"]
    for metric in ("offroad_fraction", "collision_rate", "episode_return"):
        assert delta[metric]["verdict"] != "degraded", (metric, delta[metric])
    assert result.metrics["radar"]["yaw_rate_rmse"] > 0.3  # rad/s: a broken estimate
