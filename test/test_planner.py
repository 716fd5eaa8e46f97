"""Tests of the exact planner (paper §4–5): figures, chains, limits, errors."""

import math
import re

import numpy as np
import pytest

from trailer_planner_ros.core import (Chart, ChartDomainError, ConfigurationError,
                                      PlanningTimeout, UnreachableError, execute, plan)
from trailer_planner_ros.core import one_chart
from trailer_planner_ros.core.budget import DEFAULT_BUDGET
from trailer_planner_ros.core.checks import check_margin
from trailer_planner_ros.core.planner import configuration_error, select_chart
from trailer_planner_ros.core.plan import Plan
from trailer_planner_ros.core.quadrature import kr_trajectory
from trailer_planner_ros.core.search import SearchContext
from trailer_planner_ros.core.segment import Segment
from trailer_planner_ros.core.settings import SETTINGS
from trailer_planner_ros.core.solver import solve_minimal

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
FIGURE_2 = ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
FIGURES = {'figure1': FIGURE_1, 'figure2': FIGURE_2}
_MINIMAL = SearchContext('minimal', 1.0, DEFAULT_BUDGET)


def closed_loop_error(result: Plan, goal) -> float:
    """Return the closed-loop final error on the original equations (rtol = atol = 1e-12)."""
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    return configuration_error(trajectory.final, np.asarray(goal, dtype=float))


def single_segment_plan(chart, p, controls, goal):
    """Build a one-segment Plan around given KR controls (to execute a chosen root)."""
    trajectory = kr_trajectory(chart.pattern.singular, p, controls)
    segment = Segment(chart, trajectory, 0.0, 1.0, 1.0, 'test', 'root')
    start = chart.psi(p)
    return Plan(2, 'minimal', 1.0, start, np.asarray(goal, float), (segment,), (), 0.0, 0.0,
                0.0, 0.0, 0.0, 'test')


@pytest.mark.parametrize('name', sorted(FIGURES))
def test_paper_figures_minimal_both_roots_reach_goal_in_closed_loop(name):
    start, goal = (np.array(v) for v in FIGURES[name])
    chart = select_chart(start, goal)
    assert str(chart.pattern) == 'tan,R,S'
    p, q = chart.phi(start), chart.phi(goal)
    solutions = solve_minimal(chart.pattern.singular, p, q)
    assert [s.method for s in solutions] == ['quadratic-root-0', 'quadratic-root-1']
    for solution in solutions:
        result = single_segment_plan(chart, p, solution.controls, goal)
        assert closed_loop_error(result, goal) <= 1e-8
        # Every root's path crosses the singular locus θ2 − θ1 = ±π/2.
        assert any(joint == 2 for joint, _ in result.segments[0].singular_crossings())


@pytest.mark.parametrize('mode', ['minimal', 'gentle'])
@pytest.mark.parametrize('name', sorted(FIGURES))
def test_paper_figures_plan_and_closed_loop(name, mode):
    start, goal = FIGURES[name]
    result = plan(start, goal, mode=mode, duration=1.0)
    assert result.predicted_final_error <= 1e-12
    assert closed_loop_error(result, goal) <= 1e-8
    assert all(c.joint == 2 for c in result.singular_crossings)
    if mode == 'minimal':
        assert result.singular_crossings
    # Either way the plan reaches the singular locus θ2 − θ1 = π/2: the goal lies on it.
    end = result.configuration(result.duration)
    assert abs(math.cos(end[4] - end[3])) < 1e-9
    assert 0.0 < result.min_chart_margin <= 1.0
    assert len(result.segments) == 1 and result.segments[0].pattern == 'tan,R,S'


@pytest.mark.parametrize('name', sorted(FIGURES))
def test_crossing_times_lie_on_the_locus_and_converge_fast(name, monkeypatch):
    """Each crossing time puts θ2 − θ1 on ±π/2 to rounding; the refinement is superlinear.

    The grid plus at most 10 one-point iterations a crossing: bisection from the grid's
    brackets to 1e-13 would take more than 30 (the guard of the Illinois step once made
    it fall back to bisection).
    """
    start, goal = FIGURES[name]
    segment = plan(start, goal, mode='minimal', duration=1.0).segments[0]
    passes, points = [], []
    kind = type(segment.trajectory)
    evaluate, evaluate_at = kind.__call__, kind.at

    def counted(self, t):
        passes.append(np.size(t))
        return evaluate(self, t)

    def counted_at(self, t):
        points.append(t)
        return evaluate_at(self, t)

    monkeypatch.setattr(kind, '__call__', counted)
    monkeypatch.setattr(kind, 'at', counted_at)
    crossings = segment.singular_crossings()
    # one grid pass, then at most 10 one-point iterations a crossing
    assert len(crossings) == 2 and len(passes) == 1 and 2 <= len(points) <= 2 * 10
    for joint, t in crossings:
        zeta = segment.configuration(np.array(t))
        assert joint == 2 and abs(math.cos(zeta[4] - zeta[3])) <= 1e-12


@pytest.mark.parametrize('name', sorted(FIGURES))
def test_gentle_is_gentler_than_minimal(name):
    start, goal = FIGURES[name]
    minimal = plan(start, goal, mode='minimal', duration=1.0)
    gentle = plan(start, goal, mode='gentle', duration=1.0)
    assert gentle.effort < minimal.effort
    v1_g, _ = gentle.commands(np.linspace(0, 1, 2001))
    v1_m, _ = minimal.commands(np.linspace(0, 1, 2001))
    assert np.max(np.abs(v1_g)) < np.max(np.abs(v1_m))


CHAIN_CASES = {
    'theta0-0-to-pi-n1': ([0.0, 0.0, 0.0, 0.3], [1.0, 0.5, math.pi, math.pi + 0.2]),
    'theta0-0-to-pi-n2': ([0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.pi, math.pi, math.pi]),
    'hitch-minus2-to-2.5-n1': ([0.0, 0.0, 0.0, -2.0], [0.5, 0.0, 0.0, 2.5]),
}


@pytest.mark.parametrize('mode', ['minimal', 'gentle'])
@pytest.mark.parametrize('name', sorted(CHAIN_CASES))
def test_chains_of_charts(name, mode):
    start, goal = (np.array(v) for v in CHAIN_CASES[name])
    assert select_chart(start, goal) is None or 'hitch' in name
    # The gentle mode without the route: a gentle chain may give way to a cheaper route
    # (and then has the whole time limit); the minimal mode tries the route only after.
    result = plan(start, goal, mode=mode, duration=1.0,
                  route=mode == 'minimal')
    assert result.reason.startswith('chain of')
    assert len(result.segments) >= 2
    assert len({seg.pattern for seg in result.segments}) >= 2
    # Consecutive segments join continuously.
    for a, b in zip(result.segments[:-1], result.segments[1:]):
        assert a.t_end == pytest.approx(b.t_start)
        assert configuration_error(a.configuration(a.t_end), b.configuration(b.t_start)) < 1e-9
    assert closed_loop_error(result, goal) <= 1e-7
    # The hitch never folds on the way (the chain goes through 0, not through ±π).
    assert result.max_hitch_angle < math.pi


def test_velocity_limits_choose_the_duration():
    start, goal = FIGURE_2
    result = plan(start, goal, mode='minimal', max_speed=1.0, max_yaw_rate=1.0)
    t = np.linspace(0.0, result.duration, 20001)
    v1, v2 = result.commands(t)
    assert np.max(np.abs(v1)) <= 1.0 + 1e-6 and np.max(np.abs(v2)) <= 1.0 + 1e-6
    # The smallest duration: one of the limits is reached.
    assert max(np.max(np.abs(v1)), np.max(np.abs(v2))) >= 0.99
    unit = plan(start, goal, mode='minimal', duration=1.0)
    # Driftless: the same path, commands divided by T, effort divided by T.
    assert result.effort == pytest.approx(unit.effort / result.duration, rel=1e-6)
    assert np.allclose(result.configuration(0.5 * result.duration), unit.configuration(0.5),
                       atol=1e-9)


def test_duration_too_short_for_the_limits():
    start, goal = FIGURE_2
    with pytest.raises(UnreachableError, match=r'duration 1 s is too short for the velocity '
                                               r'limits; it needs at least'):
        plan(start, goal, mode='minimal', duration=1.0, max_speed=1.0, max_yaw_rate=1.0)


def test_hitch_length_scales_positions_and_speed():
    start, goal = np.array(FIGURE_2[0]), np.array(FIGURE_2[1])
    scaled_start, scaled_goal = start.copy(), goal.copy()
    scaled_start[:2] *= 2.0
    scaled_goal[:2] *= 2.0
    unit = plan(start, goal, mode='minimal', duration=1.0)
    result = plan(scaled_start, scaled_goal, mode='minimal', duration=1.0, hitch_length=2.0)
    z_unit, z = unit.configuration(0.3), result.configuration(0.3)
    assert np.allclose(z[:2], 2.0 * z_unit[:2], atol=1e-9)
    assert np.allclose(z[2:], z_unit[2:], atol=1e-9)
    assert result.commands(0.3)[1] == pytest.approx(2.0 * unit.commands(0.3)[1])
    assert closed_loop_error(result, scaled_goal) <= 1e-8


def test_plan_object_api():
    start, goal = FIGURE_1
    result = plan(start, goal, mode='minimal', duration=2.0)
    samples = result.sample(10.0)
    assert samples.t[0] == 0.0 and samples.t[-1] == pytest.approx(2.0)
    assert np.allclose(np.diff(samples.t), 0.1)
    assert configuration_error(samples.configuration[0], np.array(start)) < 1e-12
    assert configuration_error(samples.configuration[-1], np.array(goal)) < 1e-9
    # Closed-loop commands at the planned configuration equal the open-loop ones.
    for t in (0.1, 0.7, 1.9):
        v_open = result.commands(t)
        v_closed = result.feedback_commands(t, result.configuration(t))
        assert np.allclose(v_open, v_closed, rtol=1e-9, atol=1e-9)
    assert result.feedback_commands(2.5, result.configuration(2.0)) == (0.0, 0.0)
    summary = result.to_dict()
    for key in ('mode', 'duration', 'segments', 'singular_crossings', 'effort',
                'min_chart_margin', 'predicted_final_error', 'planning_time_s'):
        assert key in summary
    assert summary['segments'][0]['pattern'] == 'tan,R,S'
    assert isinstance(result.segments[0].chart, Chart)
    with pytest.raises(ConfigurationError, match='sample rate must be a positive number'):
        result.sample(0.0)


def test_one_point_evaluations_equal_the_array_paths():
    """Segment.feedback_commands and Plan.configuration at one time = the array paths."""
    start, goal = FIGURE_1
    result = plan([3.0, -2.0] + start[2:], [3.0, -1.0] + goal[2:], mode='minimal',
                  duration=2.0, hitch_length=1.7)
    rng = np.random.default_rng(8)
    segment = result.segments[0]
    for t in rng.uniform(0.0, 2.0, 12):
        planned = result.configuration(t)
        along = result.configuration(np.array([t]))[0]
        np.testing.assert_allclose(planned, along, rtol=1e-13, atol=1e-13)
        zeta = planned + rng.normal(scale=1e-3, size=planned.size)
        u1, u2 = segment.trajectory.controls.evaluate(np.array([segment.local_time(t)]))
        w1, w2 = segment.chart.commands(segment.to_unit(zeta), float(u1[0]), float(u2[0]))
        expected = (float(w1) / segment.duration,
                    float(w2) * segment.hitch_length / segment.duration)
        got = segment.feedback_commands(t, zeta)
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
    with pytest.raises(ChartDomainError, match='outside chart'):
        segment.feedback_commands(1.0, np.array([3.0, -2.0, 0.0, 2.0, 2.0]))


@pytest.mark.parametrize('kwargs, error, match', [
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0, 0], duration=1.0), ConfigurationError,
     'goal configuration must have 4 entries'),
    (dict(start=[0, 0, math.nan, 0], goal=[0, 1, 0, 0], duration=1.0), ConfigurationError,
     r'start configuration has non-finite entries at indices \[2\]'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, math.inf], duration=1.0), ConfigurationError,
     'goal configuration has non-finite entries'),
    (dict(start=[0, 0], goal=[0, 1], duration=1.0), ConfigurationError,
     'at least 3 entries'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], trailers=-1, duration=1.0),
     ConfigurationError, 'number of trailers must be >= 0'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], trailers=2, duration=1.0),
     ConfigurationError, 'must have 5 entries'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], duration=0.0), ConfigurationError,
     'duration must be positive and finite'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], duration=-1.0), ConfigurationError,
     'duration must be positive and finite'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0]), ConfigurationError,
     'give a duration, or both max_speed and max_yaw_rate'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], duration=1.0, mode='fast'),
     ConfigurationError, "mode must be 'gentle' or 'minimal'"),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], duration=1.0, hitch_length=0.0),
     ConfigurationError, 'hitch_length must be positive'),
    (dict(start=[0, 0, 0, 0], goal=[0, 0, 0, 0], duration=1.0), UnreachableError,
     'start and goal are the same configuration'),
    (dict(start=[0, 0, 0, 0], goal=[0, 1, 0, 0], duration=1.0, time_limit=0.0),
     ConfigurationError, 'time_limit must be positive'),
])
def test_bad_inputs(kwargs, error, match):
    args = dict(kwargs)
    start, goal = args.pop('start'), args.pop('goal')
    with pytest.raises(error, match=match):
        plan(start, goal, **args)


def test_the_safety_net_aborts_the_search_with_a_clear_error():
    # A hard case with a tiny time limit fails with the stage named instead of hanging.
    start = [0.0, 0.0, 0.0, -2.0, -2.0]
    goal = [0.5, 0.0, 0.0, 2.5, 2.5]
    with pytest.raises(PlanningTimeout, match='time limit of 0.001 s .* ran out during'):
        plan(start, goal, mode='gentle', duration=1.0, time_limit=1e-3)


@pytest.mark.parametrize('name', sorted(FIGURES))
def test_paths_grazing_the_chart_boundary_are_refused(name):
    """A path is refused below the acceptance margin, and accepted at or under its own."""
    start, goal = (np.array(v) for v in FIGURES[name])
    chart = select_chart(start, goal)
    p = chart.phi(start)
    solution = solve_minimal(chart.pattern.singular, p, chart.phi(goal))[0]
    trajectory = kr_trajectory(chart.pattern.singular, p, solution.controls)
    margin = Segment(chart, trajectory, 0.0, 1.0, 1.0, '', '').min_margin()[0]
    assert 0.0 < margin < 1.0
    assert check_margin(chart, trajectory, margin) == margin
    with pytest.raises(UnreachableError, match='comes within margin .* of the chart boundary'):
        check_margin(chart, trajectory, 1.01 * margin)


@pytest.mark.parametrize('n', [1, 2, 3])
def test_accepted_plans_keep_the_acceptance_margin(n):
    """Seeded random pairs: every plan keeps min(accept_margin, half its end margins)."""
    rng = np.random.default_rng(40 + n)
    planned = 0
    for _ in range(3):
        start = np.concatenate([rng.uniform(-1, 1, 2), [rng.uniform(-1, 1)]])
        start = np.concatenate([start, start[2] + np.cumsum(rng.uniform(-1.2, 1.2, n))])
        goal = np.concatenate([rng.uniform(-1, 1, 2), [rng.uniform(-1, 1)]])
        goal = np.concatenate([goal, goal[2] + np.cumsum(rng.uniform(-1.2, 1.2, n))])
        try:
            result = plan(start, goal, mode='minimal', duration=1.0)
        except UnreachableError as exc:  # refused for its closed loop, not its margin
            assert 'amplifies a perturbation' in str(exc)
            continue
        planned += 1
        for segment in result.segments:
            ends = segment.chart.margins(np.stack([
                segment.configuration(np.array(segment.t_start)),
                segment.configuration(np.array(segment.t_end))]))
            floor = min(SETTINGS.accept_margin, 0.5 * float(np.min(ends)))
            assert segment.min_margin()[0] >= floor * (1 - 1e-9)
    assert planned >= 1


# Pair 135 of bench/bench_random_pairs.py (one trailer): its start lies 0.035 from the
# boundary of the first segment's chart, where the inverse feedback is ill-conditioned.
NEAR_BOUNDARY_PAIR = ([-0.7218085714701388, -0.299083199388986, -0.17396979202271035,
                       1.3620565869583954],
                      [0.4377671615874692, -0.6252141731346192, 0.07098819895914277,
                       -1.641134891356307])


def test_near_boundary_pair_is_planned_as_a_reanchored_chain():
    """Its chain's two segments each pass the gain bound; their product does not."""
    from trailer_planner_ros.core import MAX_CLOSED_LOOP_GAIN, closed_loop_gain
    start, goal = NEAR_BOUNDARY_PAIR
    result = plan(start, goal, duration=1.0)
    assert len(result.segments) == 2
    assert result.closed_loop_gain <= MAX_CLOSED_LOOP_GAIN
    product = closed_loop_gain([(s.chart, s.trajectory) for s in result.segments])
    assert MAX_CLOSED_LOOP_GAIN < product <= 10 * MAX_CLOSED_LOOP_GAIN
    assert configuration_error(execute(result).final, np.asarray(goal)) <= 1e-9


def test_bounded_step_reference_integration_of_a_near_boundary_plan():
    start, goal = NEAR_BOUNDARY_PAIR
    result = plan(start, goal, duration=1.0)
    # Without re-anchoring, the closed loop carries every error to the goal. With a
    # bounded step it ends on the goal; the unbounded DOP853 run may end farther (its
    # error estimate misses the loop's sensitivity), never closer than the reference
    # by more than rounding.
    reference = execute(result, rtol=1e-13, atol=1e-13, max_step=1e-3, reanchor=False).final
    default = execute(result, reanchor=False).final
    assert configuration_error(reference, np.asarray(goal)) <= 1e-9
    assert configuration_error(default, np.asarray(goal)) >= \
        configuration_error(reference, np.asarray(goal)) - 1e-12


@pytest.mark.parametrize('max_step', [0.0, -1.0, float('nan'), 'x', True])
def test_execute_refuses_bad_max_step(max_step):
    result = plan(*FIGURE_1, mode='minimal', duration=1.0)
    with pytest.raises(ConfigurationError, match='max_step must be a positive number'):
        execute(result, max_step=max_step)


class _Checks:
    """Stand-ins for the candidate checks of ``one_chart.accepted_segment``: a verdict per path."""

    def __init__(self, verdicts):
        self.verdicts = verdicts  # trajectory -> None (passes) or the reason it fails
        self.checked = []

    def margin(self, chart, trajectory, floor, samples=None):
        self.checked.append(trajectory)
        if self.verdicts[trajectory] is not None:
            raise UnreachableError(self.verdicts[trajectory])
        return 0.5


@pytest.mark.parametrize('efforts, verdicts, picked, checked', [
    # The least-effort candidate fails a check: the next one by effort is taken and
    # the third is never checked.
    ((5.0, 2.0, 9.0), (None, 'too close', None), 'a', ['b', 'a']),
    # Candidates whose effort overflows come last, in their original order.
    ((math.inf, 3.0, math.inf), ('no', 'no', None), 'c', ['b', 'a', 'c']),
    # Only one candidate: no ranking, its effort is left for the summary.
    ((7.0,), (None,), 'a', ['a']),
])
def test_candidates_are_checked_in_order_of_effort(monkeypatch, efforts, verdicts, picked,
                                                   checked):
    names = 'abc'[:len(efforts)]
    checks = _Checks(dict(zip(names, verdicts)))
    monkeypatch.setattr(one_chart, 'single_segment',
                        lambda *args: [(name, f'root-{name}') for name in names])
    monkeypatch.setattr(one_chart, 'candidate_summaries', lambda chart, items, length: [
        (1.0, 1.0, dict(zip(names, efforts))[trajectory]) for trajectory, _ in items])
    monkeypatch.setattr(one_chart, 'check_margin', checks.margin)
    monkeypatch.setattr(one_chart, 'check_gain', lambda *args, **kwargs: 2.0)
    monkeypatch.setattr(one_chart, 'check_no_fold', lambda *args: None)
    chart = Chart(np.zeros(5))
    piece = one_chart.accepted_segment(_MINIMAL, chart, None, None, np.zeros(5), 1e-3)
    assert piece.trajectory == picked and piece.method == f'root-{picked}'
    assert checks.checked == checked
    expected = dict(zip(names, efforts))[picked] if len(efforts) > 1 else math.nan
    if math.isfinite(expected):
        assert piece.summary == (1.0, 1.0, expected)
    else:
        assert piece.summary is None


def test_when_no_candidate_passes_the_first_ones_reason_is_given(monkeypatch):
    checks = _Checks({'a': 'first reason', 'b': 'second reason'})
    monkeypatch.setattr(one_chart, 'single_segment', lambda *args: [('a', 'x'), ('b', 'y')])
    monkeypatch.setattr(one_chart, 'candidate_summaries', lambda chart, items, length: [
        (1.0, 1.0, {'a': 4.0, 'b': 1.0}[trajectory]) for trajectory, _ in items])
    monkeypatch.setattr(one_chart, 'check_margin', checks.margin)
    monkeypatch.setattr(one_chart, 'check_no_fold', lambda *args: None)
    with pytest.raises(UnreachableError, match='^first reason$'):
        one_chart.accepted_segment(_MINIMAL, Chart(np.zeros(5)), None, None, np.zeros(5),
                                   1e-3)
    assert checks.checked == ['b', 'a']


@pytest.mark.parametrize('joint', [1, 2])
def test_minimal_mode_splits_at_a_meeting_point(joint):
    """Split at a meeting point when one hitch crosses ±π/2 alone (ξ and θ0 fixed).

    b0 = 0, so one minimal segment cannot do it; the minimal planner splits it at a
    meeting point (two exact halves) and the closed loop reaches the goal. Without
    meeting points this pair fails (the fixed via points' halves have no real
    solutions).
    """
    hitch_start, hitch_goal = np.zeros(3), np.zeros(3)
    hitch_start[joint], hitch_goal[joint] = -1.3, -1.8
    start = np.concatenate([[0.0, 0.0, 0.0], np.cumsum(hitch_start)])
    goal = np.concatenate([[0.0, 0.0, 0.0], np.cumsum(hitch_goal)])
    result = plan(start, goal, mode='minimal', duration=1.0)
    assert any('meeting point' in seg.reason for seg in result.segments)
    assert any(c.joint == joint + 1 for c in result.singular_crossings)
    assert result.predicted_final_error <= 1e-9
    assert closed_loop_error(result, goal) <= 1e-7


def test_a_failed_chain_says_which_limit_stopped_it_and_why_its_spans_failed():
    """The error names the limit that stopped the search and groups the span failures."""
    start = [0.0, 0.0, 0.0, 1.7, 3.58, 3.07]
    goal = [0.5, -0.3, 0.2, -1.05, 0.63, 1.76]
    with pytest.raises(UnreachableError) as caught:
        plan(start, goal, mode='minimal', duration=1.0, max_charts=2, route=False)
    text = str(caught.value)
    assert text.startswith('goal not reached within the chain limit (the most spans of a '
                           'chain); 2 spans failed, the first because no single chart '
                           'contains both start and goal; most often: 1 x ')
    # The span planned in a chart reports what its single segment and its splits did.
    assert re.search(r'\((\d+ via points|no via points \(numerical minimal solve\)) and '
                     r'\d+ meeting points tried, the first failing because [a-z]', text)
    with pytest.raises(PlanningTimeout, match=r'ran out during'):
        plan(start, goal, mode='minimal', duration=1.0, time_limit=1e-3, route=False)
