"""Tests of the search's strategies, its failure records and its settings (no ROS)."""

from dataclasses import replace
import math
import pickle

import numpy as np
import pytest

from trailer_planner_ros.core import (ConfigurationError, PlannerSettings, SETTINGS,
                                      UnreachableError, error_name, plan)
from trailer_planner_ros.core import strategies
from trailer_planner_ros.core.budget import DEFAULT_BUDGET, WorkExhausted
from trailer_planner_ros.core.failures import (Failure, SearchFailure, chain_failure,
                                               failure_of)
from trailer_planner_ros.core.search import SearchContext
from trailer_planner_ros.core.strategies import Move, Outcome

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])


class _Stub:
    """A strategy that returns ``result`` (None: does not apply) or raises it."""

    def __init__(self, name, result, calls):
        self.name = name
        self.result = result
        self.calls = calls

    def plan(self, ctx, move, failed):
        self.calls.append((self.name, [f.text for f in failed]))
        if isinstance(self.result, Exception):
            raise self.result
        return self.result


def _move(route=True):
    za = np.zeros(5)
    return Move(za, za + 0.1, 8, route)


def _ctx():
    return SearchContext('gentle', 1.0, DEFAULT_BUDGET)


def test_the_first_strategy_that_plans_wins(monkeypatch):
    calls = []
    first = Outcome([], 'planned by b', False)
    monkeypatch.setattr(strategies, 'STRATEGIES', (
        _Stub('a', None, calls), _Stub('b', first, calls),
        _Stub('c', Outcome([], 'never asked', True), calls)))
    assert strategies.search(_ctx(), _move()) is first
    assert [name for name, _ in calls] == ['a', 'b']


def test_a_single_failure_is_raised_as_it_is(monkeypatch):
    error = WorkExhausted('the chain of charts', 10)
    monkeypatch.setattr(strategies, 'STRATEGIES', (
        _Stub('a', None, []), _Stub('b', error, []), _Stub('c', None, [])))
    with pytest.raises(WorkExhausted) as info:
        strategies.search(_ctx(), _move())
    assert info.value is error


def test_every_failure_is_listed_in_order_and_passed_on(monkeypatch):
    calls = []
    monkeypatch.setattr(strategies, 'STRATEGIES', (
        _Stub('a', UnreachableError('first'), calls),
        _Stub('b', SearchFailure(Failure('x', 'second', where='in b: ')), calls)))
    with pytest.raises(SearchFailure, match=r'^first; then in b: second$') as info:
        strategies.search(_ctx(), _move())
    assert [cause.kind for cause in info.value.failure.causes] == ['UnreachableError', 'x']
    # Each strategy sees the failures of those before it.
    assert calls == [('a', []), ('b', ['first'])]


def test_the_route_strategy_does_not_apply_without_the_route_or_a_trailer():
    route = strategies.StraighteningRoute()
    assert route.plan(_ctx(), _move(route=False), []) is None
    za = np.zeros(3)
    assert route.plan(_ctx(), Move(za, za + 0.1, 8, True), []) is None


def test_a_chain_failure_of_one_span_is_that_span():
    span = Failure('margin', 'the path comes within margin 1e-4', chart='tan,R')
    failure = chain_failure([span])
    assert failure.text == ('goal not reached within the chain limit (the most spans of a '
                            'chain): the path comes within margin 1e-4')
    assert failure.causes == (span,)


def test_a_chain_failure_groups_its_spans_by_kind_not_by_numbers():
    def margin(value, chart):
        return Failure('margin', f'comes within margin {value}', chart=chart)

    spans = [Failure('no-common-chart', 'no single chart contains both start and goal'),
             margin(1e-4, 'tan,R'), margin(3e-5, 'cot,S'), margin(2e-6, 'tan,S'),
             Failure('in-chart', 'no real root', where='in chart tan,R: ')]
    text = chain_failure(spans).text
    assert text.startswith('goal not reached within the chain limit (the most spans of a '
                           'chain); 5 spans failed, the first because no single chart')
    # The three margin failures are one group, quoted by its first member; the other
    # groups follow, each once; a detail is quoted without its where-prefix.
    assert text.endswith('most often: 3 x comes within margin 0.0001; 1 x no single chart '
                         'contains both start and goal; 1 x no real root')
    with pytest.raises(ValueError):
        chain_failure([])


def test_failure_records_travel_with_their_errors():
    record = Failure('gain', 'amplifies a perturbation by 3e5', chart='tan,R,S',
                     params=('x',), causes=(Failure('margin', 'm'),))
    error = pickle.loads(pickle.dumps(SearchFailure(record)))
    assert isinstance(error, UnreachableError)
    assert error.failure == record and str(error) == record.text
    assert failure_of(WorkExhausted('the search', 5)).kind == 'budget'
    assert failure_of(UnreachableError('plain')) == Failure('UnreachableError', 'plain')


def test_errors_are_named_by_their_public_class():
    assert error_name(SearchFailure(Failure('x', 'y'))) == 'UnreachableError'
    assert error_name(WorkExhausted('the search', 5)) == 'UnreachableError'
    assert error_name(ConfigurationError('bad')) == 'ConfigurationError'
    assert error_name(KeyError('k')) == 'KeyError'


@pytest.mark.parametrize('field, value', [('grid_samples', 1), ('accept_margin', 0.0),
                                          ('route_gains', ()), ('motion_undamped_steps', -1),
                                          ('max_closed_loop_gain', math.nan)])
def test_settings_refuse_bad_values(field, value):
    with pytest.raises(ConfigurationError, match=f'PlannerSettings.{field} must be'):
        replace(SETTINGS, **{field: value})


def test_plan_takes_settings_and_refuses_other_objects():
    default = plan(*FIGURE_1, mode='minimal', duration=1.0)
    same = plan(*FIGURE_1, mode='minimal', duration=1.0, settings=PlannerSettings())
    assert same.digest() == default.digest()
    with pytest.raises(ConfigurationError, match='settings must be a PlannerSettings'):
        plan(*FIGURE_1, mode='minimal', duration=1.0, settings={'accept_margin': 1e-3})


def test_the_settings_thresholds_are_dimensionless_per_trailer_count():
    assert SETTINGS.route_comparison(1) == SETTINGS.route_comparison_effort_one_trailer
    assert SETTINGS.route_comparison(3) == SETTINGS.route_comparison_effort
