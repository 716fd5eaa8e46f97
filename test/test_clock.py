"""Tests of the search clock (core/clock.py): chart compilation does not use up time limits."""

import time

import pytest

from trailer_planner_ros.core import (Pattern, PatternError, UnreachableError, chart_functions,
                                      compile_charts, plan)
from trailer_planner_ros.core import chart as chart_module
from trailer_planner_ros.core import planner as planner_module
from trailer_planner_ros.core.clock import (compile_allowance, compile_seconds, compiling,
                                            search_clock)


def test_search_clock_stands_still_while_compiling():
    wall, searched, compiled = time.perf_counter(), search_clock(), compile_seconds()
    with compiling():
        with compiling():  # nested: counted once
            time.sleep(0.05)
        time.sleep(0.05)
    wall = time.perf_counter() - wall
    assert compile_seconds() - compiled >= 0.1
    assert compile_seconds() - compiled <= wall
    assert search_clock() - searched <= wall - 0.1 + 0.01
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


def test_compile_allowance_caps_what_is_left_out():
    with compile_allowance(0.05):
        searched = search_clock()
        with compiling():
            time.sleep(0.15)
        advanced = search_clock() - searched
        with compile_allowance(10.0):  # nested: its own allowance, then the outer one
            inner = search_clock()
            with compiling():
                time.sleep(0.05)
            assert search_clock() - inner < 0.04
        assert search_clock() - searched >= advanced + 0.05  # outer allowance used up
    assert 0.09 <= advanced <= 0.15 + 0.05  # 0.15 s compiled, 0.05 s of it left out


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


def _slow_compilation(monkeypatch, seconds):
    build = chart_module._build_chart_functions

    def slow_build(pattern):
        time.sleep(seconds)
        return build(pattern)

    monkeypatch.setattr(chart_module, '_build_chart_functions', slow_build)
    chart_functions.cache_clear()


def test_time_limit_does_not_count_chart_compilation(monkeypatch):
    # Every new pattern takes 0.6 s to compile here; the search itself (the abnormal
    # case b0 = 0 of one trailer: a via point, two closed-form segments, tens of
    # milliseconds) fits the 0.5 s limit, the compilations do not. Counted, they stop
    # the search before its via point (measured: UnreachableError, time limit).
    _slow_compilation(monkeypatch, 0.6)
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


def test_compilation_beyond_the_allowance_counts(monkeypatch):
    # The same case with no compilation allowance: the compilations use up the limit.
    _slow_compilation(monkeypatch, 0.6)
    monkeypatch.setattr(planner_module, 'COMPILE_ALLOWANCE', 0.0)
    try:
        with pytest.raises(UnreachableError, match='the time limit stopped the search'):
            plan([0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], mode='minimal', duration=1.0,
                 time_limit=0.5)
    finally:
        chart_functions.cache_clear()


def test_a_search_that_overruns_is_still_refused():
    with pytest.raises(UnreachableError, match='time limit'):
        plan([0.0, 0.0, 0.0, 0.3, 0.1, -1.2, 2.0], [0.5, 0.5, 1.0, -0.5, 1.6, 1.2, 3.0],
             mode='gentle', duration=1.0, time_limit=1e-3)


def test_compile_charts_builds_every_pattern_once():
    chart_functions.cache_clear()
    try:
        spent = compile_charts(2)
        assert spent > 0.0
        # 2 + 4 + 8 patterns of 0, 1 and 2 joints, all cached now.
        assert chart_functions.cache_info().currsize == 14
        assert compile_charts(2) < 1e-3
        assert chart_functions.cache_info().currsize == 14
    finally:
        chart_functions.cache_clear()
    for bad in (-1, 9, True, 2.0, '2'):
        with pytest.raises(PatternError, match='trailers must be an integer from 0 to 8'):
            compile_charts(bad)
