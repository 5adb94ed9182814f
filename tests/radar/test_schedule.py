"""The radar schedule against each radar's clock written out (phase + n / rate)."""

from __future__ import annotations

import numpy as np
import pytest

from radar_ego_env.radar import RadarConfig, RadarSchedule

RATES = (10.0, 12.5, 20.0, 5.0)  # Hz
PHASES = (0.03, 0.0, 0.01, 0.0)  # s


def _async(**extra) -> RadarSchedule:
    config = RadarConfig.from_dict(
        {"timing": "async", "cycle_rates_hz": RATES, "cycle_phases_s": PHASES, **extra}
    )
    return RadarSchedule.of(config, substep_s=1.0 / 15.0)


def test_consecutive_substeps_partition_each_radars_clock() -> None:
    schedule = _async()
    dt = schedule.substep_s
    events = [e for k in range(45) for e in schedule.between(k * dt, (k + 1) * dt)]
    times = [t for t, _ in events]
    assert times == sorted(times) and len(set(times)) == len(times)  # ties share a cycle
    end = 45 * dt
    for j, (rate, phase) in enumerate(zip(RATES, PHASES, strict=True)):
        n = np.arange(0, int(rate * end) + 2)
        expected = phase + n / rate
        expected = expected[(expected > 1e-9) & (expected <= end + 1e-9)]  # t = 0: reset
        mine = [t for t, radars in events if j in radars]
        np.testing.assert_array_equal(mine, expected)
    # radars 1 (12.5 Hz) and 3 (5 Hz) both fire at 0.4 s: one cycle of both
    assert (0.4, (1, 3)) in events


def test_synchronous_schedule_is_one_cycle_of_all_radars_at_each_substep_end() -> None:
    schedule = RadarSchedule.of(RadarConfig.from_dict({"timing": "substep"}), 0.2)
    assert schedule.synchronous and schedule.timing == "substep"
    assert schedule.between(0.4, 0.6) == [(0.6, (0, 1, 2, 3))]
    np.testing.assert_array_equal(schedule.periods, np.full(4, 0.2))
    assert schedule.slowest_period == pytest.approx(0.2)


def test_async_periods_and_immutability() -> None:
    schedule = _async()
    assert not schedule.synchronous and schedule.timing == "async"
    np.testing.assert_allclose(schedule.periods, 1.0 / np.array(RATES))
    assert schedule.slowest_period == pytest.approx(0.2)
    with pytest.raises(AttributeError):
        schedule.synchronous = True  # frozen: safe to publish in every info
    assert schedule == _async()
