"""``--target-speed``: the speed the pilot or the meta-action controller holds."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from radar_ego_env.cli import main
from radar_ego_env.evaluation.agents.blind import blind_policy
from radar_ego_env.evaluation.agents.policies import check_target_speed, make_policy
from radar_ego_env.evaluation.loop.rollout import RunSettings, run_episode
from radar_ego_env.evaluation.runtime.setup import RunRequest, prepare_run


def test_the_policies_hold_the_speed_given_and_keep_their_defaults() -> None:
    assert make_policy("pilot").target_speed == 20.0
    assert make_policy("controller").target_speed == 25.0
    assert make_policy("pilot", target_speed=10.0).target_speed == 10.0
    assert make_policy("controller", target_speed=12.5).target_speed == 12.5
    assert blind_policy("pilot", target_speed=10.0).target_speed == 10.0


@pytest.mark.parametrize(
    ("policy", "speed", "message"),
    [
        ("lane-keeping", 10.0, "--policy lane-keeping has no target speed"),
        ("idle", 10.0, "--policy idle has no target speed"),
        ("model.zip", 10.0, "--policy model.zip has no target speed"),
        ("pilot", -1.0, "must be a positive number of m/s, got -1.0"),
        ("pilot", 0.0, "must be a positive number of m/s"),
        ("pilot", math.nan, "must be a positive number of m/s"),
        ("pilot", math.inf, "must be a positive number of m/s"),
    ],
)
def test_a_bad_target_speed_is_one_line(policy: str, speed: float, message: str) -> None:
    with pytest.raises(ValueError) as err:
        check_target_speed(policy, speed)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_cli_refuses_it_before_any_work(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "never"
    for argv in (
        ["evaluate", "--policy", "idle", "--target-speed", "10", "--out", str(out)],
        ["sweep", "--policy", "lane-keeping", "--env", "lane-keeping-v0", "--target-speed",
         "8", "--vary", "radar.sigma_velocity=0.1,1", "--out", str(out)],
        ["evaluate", "--policy", "pilot", "--target-speed", "fast", "--out", str(out)],
    ):  # fmt: skip
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and "target-speed" in err, err
        assert not out.exists()


def test_the_run_records_it_and_the_pilot_drives_it() -> None:
    setup = prepare_run(
        RunRequest("evaluate", "highway-fast-v0", policy="pilot", target_speed=15.0)
    )
    assert setup.settings.target_speed == 15.0
    config = {"duration": 8, "vehicles_count": 1}
    slow = RunSettings(setup.settings.env_id, "pilot", config, target_speed=15.0)
    default = RunSettings(setup.settings.env_id, "pilot", config)
    from radar_ego_env.evaluation.agents.policy_setup import configure_for_policy

    speeds = [run_episode(configure_for_policy(s), 3, "truth").mean_speed for s in (slow, default)]
    # the speed loop's time constant is 2 s: over 8 s the means lie near the targets
    assert speeds[0] < 17.5 < speeds[1], speeds
