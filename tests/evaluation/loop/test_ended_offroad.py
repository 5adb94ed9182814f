"""An episode the env ends off the road is catastrophic, however short its off-road time.

racetrack-v1 terminates an episode the step the ego leaves the road
(``terminate_off_road``): the off-road time recorded is then one step (0.2 s), below the
1 s of a catastrophic excursion, yet the car has left the track for good.
"""

from __future__ import annotations

from dataclasses import replace

from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy
from radar_ego_env.evaluation.loop.arms import CATASTROPHIC_OFFROAD, episode_values
from radar_ego_env.evaluation.loop.rollout import RunSettings, run_episode

# 20 % understeer in racetrack's tight curves: the pilot at 10 m/s leaves the road
TRACK = configure_for_policy(
    RunSettings(
        "RadarEgo/racetrack-v1",
        policy="pilot",
        config={"duration": 30},
        conditions=("curves",),
        target_speed=10.0,
    )
)


def test_an_episode_ended_off_the_road_is_catastrophic() -> None:
    ended = run_episode(TRACK, seed=3, mode="truth")
    assert ended.steps < 30 * 5  # terminated before the 30 s were up
    assert ended.ended_offroad and not ended.collided
    assert ended.control["offroad_longest"] < CATASTROPHIC_OFFROAD  # what hid it before
    for metric in ("offroad_rate", "catastrophic_rate"):
        assert episode_values([ended], metric) == [1.0]
    # the same episode driven on without the termination: off the road for longer than 1 s
    config = {**TRACK.config, "terminate_off_road": False}
    longer = run_episode(replace(TRACK, config=config), seed=3, mode="truth")
    assert not longer.ended_offroad
    assert longer.control["offroad_longest"] > CATASTROPHIC_OFFROAD
    assert episode_values([longer], "catastrophic_rate") == [1.0]


def test_an_episode_that_runs_its_time_is_not_ended_off_the_road() -> None:
    short = replace(TRACK, config={**TRACK.config, "duration": 2})
    record = run_episode(short, seed=3, mode="truth")
    assert record.steps >= 2 * 5 and not record.ended_offroad  # truncated: time >= 2 s
    assert episode_values([record], "offroad_rate") == [0.0]
