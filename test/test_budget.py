"""The search budget (core/budget.py): counted work bounds every search of the planner."""

from __future__ import annotations

import dataclasses
import math

import pytest

from plan_signature import plan_signature
from trailer_planner_ros.core import (BUDGETS, DEFAULT_BUDGET, ConfigurationError, SearchBudget,
                                      UnreachableError, plan)
from trailer_planner_ros.core.budget import WorkExhausted, allowance, resolve_budget, spend

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])


@pytest.mark.parametrize('field, value', [
    ('minimal_seeds', 0), ('via_points', -1), ('steps', 2.5), ('route_gains', True),
    ('chain_spans', ()), ('gentle_seeds', (4, 0)), ('chain_share', (0.5, 1.5)),
    ('middle_share', 0.0), ('chain_share', 0.5)])
def test_a_bad_count_or_share_is_refused(field, value):
    with pytest.raises(ConfigurationError, match='budget'):
        dataclasses.replace(DEFAULT_BUDGET, **{field: value})


def test_budgets_resolve_by_name_or_value():
    assert resolve_budget(None) is DEFAULT_BUDGET is BUDGETS['default']
    assert resolve_budget('quick') is BUDGETS['quick']
    custom = SearchBudget(steps=123)
    assert resolve_budget(custom) is custom
    for bad in ('fast', 3, ['default']):
        with pytest.raises(ConfigurationError, match="budget must be a SearchBudget or one of"):
            resolve_budget(bad)
    with pytest.raises(ConfigurationError, match='budget must be'):
        plan(*FIGURE_1, duration=1.0, budget='fast')


def test_counts_by_number_of_trailers_use_the_last_entry_beyond_the_table():
    budget = SearchBudget(chain_spans=(8, 4), gentle_seeds=(6, 2), chain_share=(0.5, 0.1),
                          steps=1000)
    assert [budget.spans(n) for n in (0, 1, 7)] == [8, 4, 4]
    assert [budget.seeds(n) for n in (0, 1, 7)] == [6, 2, 2]
    assert [budget.chain_steps(n) for n in (0, 1, 7)] == [500, 100, 100]


def test_shares_are_charged_inside_out_and_name_the_one_used_up():
    with allowance(10, 'the call'):
        with allowance(3, 'a stage'):
            spend(3)
            with pytest.raises(WorkExhausted, match='a stage used up its budget of 3 steps'):
                spend()
        spend(7)  # 10 of the call's 10 (the refused step is not counted)
        with pytest.raises(WorkExhausted, match='the call used up its budget of 10 steps'):
            spend()
    spend(10**9)  # outside every share nothing is counted


THREE = ([0.0, 0.0, 0.0, 0.3, 0.1, -1.2], [0.5, 0.5, 1.0, -0.5, 1.6, 1.2])


def _outcome(*args, **kwargs):
    try:
        result = plan(*args, **kwargs)
    except UnreachableError as error:
        return str(error)
    assert result.search_steps <= kwargs['budget'].steps
    return plan_signature(result)


@pytest.mark.parametrize('steps', [30, 300])
def test_a_used_up_share_is_a_failed_search_and_always_the_same(steps):
    tiny = SearchBudget(steps=steps)
    for case, mode in ((FIGURE_1, 'gentle'), (THREE, 'minimal')):
        first = _outcome(*case, mode=mode, duration=1.0, budget=tiny)
        assert _outcome(*case, mode=mode, duration=1.0, budget=tiny) == first


def test_too_small_a_budget_names_the_share_that_ran_out():
    with pytest.raises(UnreachableError, match='used up its budget of'):
        plan(*THREE, mode='minimal', duration=1.0, route=False,
             budget=SearchBudget(steps=30))


@pytest.mark.parametrize('name', sorted(BUDGETS))
def test_every_preset_plans_the_figure_and_reports_its_steps(name):
    first = plan(*FIGURE_1, duration=1.0, mode='minimal', budget=name)
    again = plan(*FIGURE_1, duration=1.0, mode='minimal', budget=BUDGETS[name])
    assert plan_signature(first) == plan_signature(again)
    assert first.search_steps == again.search_steps <= BUDGETS[name].steps
