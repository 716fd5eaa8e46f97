"""Tests of the search clock (core/clock.py): chart compilation does not use up time limits."""

import time

import pytest

from trailer_planner_ros.core import Pattern, UnreachableError, chart_functions, plan
from trailer_planner_ros.core import chart as chart_module
from trailer_planner_ros.core.clock import compile_seconds, compiling, search_clock


def test_search_clock_stands_still_while_compiling():
    wall, searched, compiled = time.perf_counter(), search_clock(), compile_seconds()
    with compiling():
        with compiling():  # nested: counted once
            time.sleep(0.05)
        time.sleep(0.05)
    wall = time.perf_counter() - wall
    assert compile_seconds() - compiled >= 0.1
    assert compile_seconds() - compiled <= wall
    assert search_clock() - searched <= wall - 0.1 + 1e-6
    assert search_clock() >= searched  # monotonic


def test_search_clock_keeps_time_after_an_error_while_compiling():
    compiled = compile_seconds()
    with pytest.raises(RuntimeError, match='boom'):
        with compiling():
            time.sleep(0.02)
            raise RuntimeError('boom')
    assert compile_seconds() - compiled >= 0.02
    searched = search_clock()
    time.sleep(0.02)
    assert search_clock() - searched >= 0.02  # running again


def test_a_new_pattern_counts_as_compile_time():
    chart_functions.cache_clear()
    compiled = compile_seconds()
    functions = chart_functions(Pattern.parse('tan,S,R'))
    functions.psi_levels()
    functions.theta_derivatives()
    assert compile_seconds() - compiled >= functions.construction_time
    again = compile_seconds()
    chart_functions(Pattern.parse('tan,S,R')).theta_derivatives()  # cached: nothing new
    assert compile_seconds() - again < 1e-3


def test_time_limit_does_not_count_chart_compilation(monkeypatch):
    # Every new pattern takes 0.6 s to compile here; the search itself (the abnormal
    # case b0 = 0 of one trailer: a via point, two closed-form segments, tens of
    # milliseconds) fits the 0.5 s limit, the compilations do not. Counted, they stop
    # the search before its via point (measured: UnreachableError, time limit).
    build = chart_module._build_chart_functions

    def slow_build(pattern):
        time.sleep(0.6)
        return build(pattern)

    monkeypatch.setattr(chart_module, '_build_chart_functions', slow_build)
    chart_functions.cache_clear()
    try:
        began = time.perf_counter()
        result = plan([0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], mode='minimal',
                      duration=1.0, time_limit=0.5)
        assert time.perf_counter() - began > 0.6  # it did compile at least one pattern
        assert len(result.segments) == 2
        assert all(seg.reason.startswith('via point') for seg in result.segments)
        assert result.predicted_final_error <= 1e-9
        assert result.planning_time > 0.6  # the reported time is wall time
    finally:
        chart_functions.cache_clear()


def test_a_search_that_overruns_is_still_refused():
    with pytest.raises(UnreachableError, match='time limit'):
        plan([0.0, 0.0, 0.0, 0.3, 0.1, -1.2, 2.0], [0.5, 0.5, 1.0, -0.5, 1.6, 1.2, 3.0],
             mode='gentle', duration=1.0, time_limit=1e-3)
