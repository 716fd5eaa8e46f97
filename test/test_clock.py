"""The safety net (core/clock.py): it aborts a search with PlanningTimeout, never steers it."""

import math

import pytest

from trailer_planner_ros.core import ConfigurationError, PlanningTimeout, plan
from trailer_planner_ros.core import clock

FOUR_TRAILERS = ([0.0, 0.0, 0.0, 0.3, 0.1, -1.2, 2.0], [0.5, 0.5, 1.0, -0.5, 1.6, 1.2, 3.0])


def test_check_passes_without_a_net_and_inside_a_generous_one():
    clock.check('nothing')  # no net: nothing is checked
    with clock.safety_net(60.0):
        clock.check('a stage')
        assert 0.0 < clock.time_left() <= 60.0
    assert clock.time_left() == math.inf


def test_check_raises_naming_the_stage_once_the_net_has_run_out(monkeypatch):
    now = [100.0]
    monkeypatch.setattr(clock, 'wall_time', lambda: now[0])
    with clock.safety_net(2.0):
        clock.check('the first stage')
        now[0] += 2.5
        with pytest.raises(PlanningTimeout, match='2 s .* during the second stage') as info:
            clock.check('the second stage')
    assert info.value.stage == 'the second stage' and info.value.limit == 2.0
    assert isinstance(info.value, ValueError)


def test_a_nested_net_keeps_the_earlier_deadline(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(clock, 'wall_time', lambda: now[0])
    with clock.safety_net(1.0):
        with clock.safety_net(100.0):  # cannot extend the outer limit
            now[0] = 1.5
            with pytest.raises(PlanningTimeout, match='1 s'):
                clock.check('inner')
        now[0] = 0.0
        with clock.safety_net(0.5):  # but can shorten it
            now[0] = 0.7
            with pytest.raises(PlanningTimeout, match='0.5 s'):
                clock.check('inner')
            now[0] = 0.0
        clock.check('outer again')


@pytest.mark.parametrize('bad', [0.0, -1.0, math.nan, 'soon', [1.0]])
def test_a_bad_limit_is_a_configuration_error(bad):
    with pytest.raises(ConfigurationError, match='time_limit must be a positive number'):
        with clock.safety_net(bad):
            pass


def test_an_overrunning_plan_raises_planning_timeout_naming_the_stage():
    with pytest.raises(PlanningTimeout, match='ran out during') as info:
        plan(*FOUR_TRAILERS, mode='gentle', duration=1.0, time_limit=1e-3)
    assert info.value.stage  # e.g. 'the gentle optimiser (Levenberg-Marquardt steps)'


def test_the_timeout_survives_pickling():
    import pickle
    error = pickle.loads(pickle.dumps(PlanningTimeout('a stage', 3.0)))
    assert (error.stage, error.limit, str(error)) == (
        'a stage', 3.0, str(PlanningTimeout('a stage', 3.0)))


def test_reported_planning_time_is_wall_time_from_the_clock(monkeypatch):
    ticks = iter(range(0, 10**6, 7))
    monkeypatch.setattr(clock, 'wall_time', lambda: float(next(ticks)))
    result = plan([0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], mode='minimal', duration=1.0,
                  time_limit=math.inf)
    assert result.planning_time > 0.0 and result.planning_time % 7 == 0
