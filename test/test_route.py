"""Tests of the straightening route's way points (core/route.py) and its use by the planner."""

from dataclasses import replace
import math
import os
import re
import sys
import time

import numpy as np
import pytest

from trailer_planner_ros.core import (ConfigurationError, PlanningError, PlanningTimeout,
                                      UnreachableError, execute, plan)
from trailer_planner_ros.core import straightening
from trailer_planner_ros.core.budget import DEFAULT_BUDGET
from trailer_planner_ros.core.planner import configuration_error
from trailer_planner_ros.core.search import SearchContext
from trailer_planner_ros.core.segment import unit_summaries
from trailer_planner_ros.core.settings import SETTINGS
from trailer_planner_ros.core.strategies import ChainOfCharts, Move
from trailer_planner_ros.core.route import (STEERING_GAIN, LineTracking, MeanHeading,
                                            car_position, drive_forward, forward_curvature,
                                            forward_motion, forward_way_points, track_line)


def _configuration(theta0, hitch):
    return np.concatenate([[0.3, -0.2, theta0], theta0 + np.cumsum(hitch)])


@pytest.mark.parametrize('n', [1, 2, 3, 4, 5])
def test_forward_way_points_follow_the_motion_and_end_straight(n):
    rng = np.random.default_rng(40 + n)
    zeta = _configuration(rng.uniform(-1, 1), rng.uniform(-1.4, 1.4, n))
    path = forward_way_points(zeta, step=0.5, straight=0.05)
    points = path.points
    assert np.array_equal(points[0], zeta)
    assert path.straightness <= 0.05
    assert path.distance == pytest.approx(0.5 * (len(points) - 1))
    assert path.fold_joint is None
    # The car follows the steering law: on a fine sampling of each step, its heading
    # turns at κ(ζ) per unit travel and its axle (ξ plus one hitch length along each
    # trailer's heading) moves at unit speed.
    s = np.linspace(0.0, 1.0, 2001)
    for a in points[:-1]:
        motion = forward_motion(a, 0.5, s)
        travel = 0.5 * s
        turn = np.gradient(motion[:, -1], travel)
        assert np.allclose(turn[5:-5], forward_curvature(motion)[5:-5], atol=1e-4)
        bodies = motion[:, 2:-1]
        car = motion[:, :2] + np.stack([np.sum(np.cos(bodies), axis=1),
                                        np.sum(np.sin(bodies), axis=1)], axis=1)
        speed = np.linalg.norm(np.gradient(car, travel, axis=0), axis=1)
        assert np.allclose(speed[5:-5], 1.0, atol=1e-4)
    # Every way point is the motion from the one before (the same integration, restarted).
    for a, b in zip(points[:-1], points[1:]):
        assert np.allclose(drive_forward(a, 0.5), b, atol=1e-7)


def test_forward_curvature_steers_towards_the_mean_heading():
    zeta = _configuration(0.2, [0.4, -0.1, 0.9])
    mean = np.mean(zeta[2:-1])
    assert forward_curvature(zeta) == pytest.approx(-STEERING_GAIN * (zeta[-1] - mean))
    # Continuous angles: a car wound once more around than its trailers is unwound.
    wound = zeta.copy()
    wound[-1] += 2.0 * math.pi
    assert forward_curvature(wound) == pytest.approx(forward_curvature(zeta)
                                                     - 2.0 * math.pi * STEERING_GAIN)


def test_forward_way_points_report_a_fold():
    # Three trailers, the last hitch nearly folded and the others bent the same way: the
    # steering law cannot save it, and joint 1 swings through pi (the law folds none of
    # the benchmark's configurations, whose hitch angles stay within 2 rad).
    path = forward_way_points(_configuration(0.0, [-2.9, -1.4, -0.7]), max_distance=12.0)
    assert path.fold_joint == 1
    # The same train with its last hitch bent less does not fold.
    assert forward_way_points(_configuration(0.0, [-1.5, -1.4, -0.7])).fold_joint is None
    # One trailer cannot fold forward: its hitch angle decays from 3 rad to straight.
    single = forward_way_points(_configuration(0.0, [3.0]))
    assert single.fold_joint is None and single.straightness <= 0.05


def test_forward_way_points_stop_at_the_travel_limit():
    path = forward_way_points(_configuration(0.0, [1.5, -1.5, 1.5]), max_distance=1.0)
    assert path.distance == pytest.approx(1.0)
    assert path.straightness > 0.05


@pytest.mark.parametrize('kwargs, match', [
    ({'step': 0.0}, 'step must be a positive'),
    ({'step': math.nan}, 'step must be a positive'),
    ({'straight': -1.0}, 'straight must be a positive angle'),
    ({'max_distance': math.inf}, 'max_distance must be positive and finite'),
])
def test_forward_way_points_refuse_bad_parameters(kwargs, match):
    with pytest.raises(ConfigurationError, match=match):
        forward_way_points(_configuration(0.0, [0.5, 0.5]), **kwargs)


def test_forward_way_points_refuse_a_bad_configuration():
    with pytest.raises(ConfigurationError, match='configuration'):
        forward_way_points(np.array([0.0, math.nan, 0.0, 0.5]))
    with pytest.raises(ConfigurationError, match='distance must be positive'):
        drive_forward(_configuration(0.0, [0.5]), 0.0)


def test_car_position_is_one_hitch_length_along_every_trailer():
    zeta = _configuration(0.4, [0.3, -0.5])
    bodies = zeta[2:-1]
    expected = zeta[:2] + [np.sum(np.cos(bodies)), np.sum(np.sin(bodies))]
    np.testing.assert_allclose(car_position(zeta), expected, atol=1e-15)
    np.testing.assert_allclose(car_position(np.stack([zeta, zeta])), [expected] * 2,
                               atol=1e-15)


def test_line_tracking_steers_towards_the_line():
    law = LineTracking((0.0, 0.0), 0.0, look_ahead=2.0, gain=3.0, max_curvature=5.0)
    # A straight train heading along the line, its car 1 m to the left: it turns right
    # (negative curvature), and the same train on the right turns left.
    left = np.array([-3.0, 1.0, 0.0, 0.0, 0.0])
    right = np.array([-3.0, -1.0, 0.0, 0.0, 0.0])
    offset, along = law.offset_and_along(left)
    assert offset == pytest.approx(1.0) and along == pytest.approx(-1.0)
    assert law.curvature(left) == pytest.approx(-3.0 * math.atan(0.5))
    assert law.curvature(right) == pytest.approx(3.0 * math.atan(0.5))
    # Facing the other way, it turns as hard as allowed; the error is the larger of the
    # offset and the worst heading difference.
    back = np.array([-3.0, 1.0, math.pi - 0.1, math.pi - 0.1, math.pi - 0.1])
    gentle = LineTracking((0.0, 0.0), 0.0, max_curvature=0.5)
    assert abs(float(gentle.curvature(back))) == pytest.approx(0.5)
    assert abs(float(gentle.curvature(left))) == pytest.approx(0.5)
    assert law.error(left) == pytest.approx(1.0)
    assert law.error(back) == pytest.approx(math.pi - 0.1)


@pytest.mark.parametrize('n', [1, 3, 5])
def test_track_line_ends_on_the_line(n):
    rng = np.random.default_rng(70 + n)
    # A straight train somewhere, facing anywhere; the line through the origin.
    heading = rng.uniform(-math.pi, math.pi)
    zeta = np.concatenate([rng.uniform(-5, 5, 2), np.full(n + 1, heading)])
    law = LineTracking((0.0, 0.0), 0.3, max_curvature=1.0 / math.sqrt(n + 1))
    path = track_line(zeta, law, step=2.0, tolerance=1e-2, behind=4.0)
    end = path.points[-1]
    assert path.fold_joint is None
    assert law.error(end) <= 1e-2
    assert law.offset_and_along(end)[1] >= -4.0
    assert path.distance == pytest.approx(2.0 * (len(path.points) - 1))
    # Every way point is the motion under the law from the one before.
    for a, b in zip(path.points[:-1], path.points[1:]):
        assert np.allclose(drive_forward(a, 2.0, law), b, atol=1e-7)


@pytest.mark.parametrize('kwargs, match', [
    ({'step': -1.0}, 'step must be a positive'),
    ({'tolerance': 0.0}, 'tolerance must be a positive'),
    ({'behind': -1.0}, 'behind must be a number >= 0'),
    ({'max_distance': 0.0}, 'max_distance must be positive and finite'),
])
def test_track_line_refuses_bad_parameters(kwargs, match):
    law = LineTracking((0.0, 0.0), 0.0)
    with pytest.raises(ConfigurationError, match=match):
        track_line(_configuration(0.0, [0.0, 0.0]), law, **kwargs)
    with pytest.raises(ConfigurationError, match='law must be a LineTracking'):
        track_line(_configuration(0.0, [0.0, 0.0]), MeanHeading())


def _benchmark_pair(n, index):
    """Return pair ``index`` of n trailers of the 500-pair benchmark (bench_random_pairs)."""
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), '..', 'bench'))
    from bench_random_pairs import pairs
    case = [c for c in pairs(5 * (index + 1)) if c[1] == n][index]
    return np.array(case[3]), np.array(case[4])


# Pairs that no chain of charts along the straight line reaches within two charts: three
# trailers folded past 90 degrees, the fourth four-trailer pair of the benchmark and its
# third five-trailer pair (planned in gentle mode: the route plans in minimal mode). A
# generous time limit: the chain stops at its chart limit, and the route is not raced.
_THREE = ([0.0, 0.0, 0.0, 1.7, 3.58, 3.07], [0.5, -0.3, 0.2, -1.05, 0.63, 1.76])


@pytest.mark.timeout(300)
@pytest.mark.parametrize('trailers, mode, index', [(3, 'minimal', None), (4, 'minimal', 3),
                                                   (5, 'gentle', 2)])
def test_the_planner_reaches_the_goal_through_the_straightening_route(trailers, mode, index):
    start, goal = (np.array(v) for v in _THREE) if trailers == 3 else _benchmark_pair(
        trailers, index)
    with pytest.raises(UnreachableError, match='goal not reached within the chain limit'):
        plan(start, goal, mode=mode, duration=1.0, max_charts=2, route=False)
    result = plan(start, goal, mode=mode, duration=1.0, max_charts=2)
    assert result.reason.startswith('straightening route of ')
    assert len(result.segments) >= 10
    assert all(segment.reason for segment in result.segments)
    assert any(segment.method == 'motion' and 'forward motion' in segment.reason
               for segment in result.segments)
    # The middle: the start's train driven onto the goal train's line (exact motion
    # pieces) and joined to it.
    assert any(segment.method == 'motion' and 'onto the line' in segment.reason
               for segment in result.segments)
    assert configuration_error(result.segments[-1].configuration(
        np.array(result.duration)), goal) <= 1e-9
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


@pytest.mark.parametrize('allow_fold', [False, True])
def test_the_route_refuses_a_motion_that_folds(allow_fold):
    # Driving forward from this three-trailer start folds joint 1 at the default gain
    # (see above); the route is tried at that gain only.
    start = _configuration(0.0, [-2.9, -1.4, -0.7])
    goal = _configuration(0.5, [2.0, 1.5, -0.5])
    settings = replace(SETTINGS, route_gains=(STEERING_GAIN,))
    with pytest.raises(UnreachableError, match='then the straightening route failed with '
                       'steering gain 5: driving forward from the start folds joint 1 .*no '
                       'chart holds a fold'):
        plan(start, goal, mode='minimal', duration=1.0, max_charts=2, allow_fold=allow_fold,
             settings=settings)


def test_the_route_is_tried_with_the_next_steering_gain_where_one_fails():
    # The start above folds at the default gain; under the next gains of the list it
    # does not, and the route reaches the goal.
    start = _configuration(0.0, [-2.9, -1.4, -0.7])
    goal = _configuration(0.5, [2.0, 1.5, -0.5])
    assert forward_way_points(start, step=0.5, straight=0.05).fold_joint == 1
    later = SETTINGS.route_gains[1:]
    folds = [forward_way_points(start, step=0.5, straight=0.05,
                                law=MeanHeading(gain)).fold_joint for gain in later]
    assert None in folds
    result = plan(start, goal, mode='minimal', duration=1.0, max_charts=2)
    gain = later[folds.index(None)]
    assert 'straightening route of ' in result.reason
    assert f'steering gain {gain:g}' in result.reason
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


# A three-trailer pair (case 7 of bench_gentle's three-trailer cases) whose gentle plan
# in one chart has effort 8365 at T = 1 s: far above the route's.
_COSTLY_GENTLE = ([0.3533404455328846, 0.4675226424158081, 0.6593222285600888,
                   2.2000461063529, 3.9192992110518983, 2.44058163820024],
                  [-0.4799243905288355, -0.43258014037839443, -0.07669057401447188,
                   1.3503049034131827, 3.273213970679227, 2.605252444232412])
_NUMBER = r'([0-9.e+]+)'


# Case 6 of compare.py's three-trailer cases: its gentle plan from a chain of charts costs
# a few hundred at T = 1 s, below the threshold of 1000 that held before the route's
# gentle middle, and above the route's.
_MODERATE_GENTLE = ([0.10296288898730954, 0.13477710079250715, 0.8021339258644451,
                     1.9464038240355461, 2.092869329118415, 1.9763363123145794],
                    [-0.9245750165259534, -0.37860058621988113, -0.05922002929717474,
                     0.35366820255594744, 2.350108738035063, 2.752659898990314])


@pytest.mark.timeout(120)
def test_a_gentle_plan_of_a_few_hundred_gives_way_to_a_cheaper_route():
    start, goal = (np.array(v) for v in _MODERATE_GENTLE)
    first = plan(start, goal, mode='gentle', duration=1.0, route=False)
    assert SETTINGS.route_comparison_effort < first.effort < 1000.0
    result = plan(start, goal, mode='gentle', duration=1.0)
    assert 'one gentle span of ' in result.reason
    assert result.reason.endswith(f'; the route has effort {result.effort:.4g}')
    assert result.effort < 0.8 * first.effort
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


@pytest.mark.timeout(120)
def test_a_costly_gentle_plan_gives_way_to_a_cheaper_route():
    start, goal = (np.array(v) for v in _COSTLY_GENTLE)
    first = plan(start, goal, mode='gentle', duration=1.0, route=False)
    assert first.effort > SETTINGS.route_comparison_effort
    result = plan(start, goal, mode='gentle', duration=1.0)
    assert result.reason.startswith('straightening route of ')
    threshold = f'{SETTINGS.route_comparison_effort:g}'
    match = re.search(rf'because the gentle plan \((.*)\) has effort {_NUMBER} \({_NUMBER} '
                      rf'on the unit model at 1 s, more than {threshold}\); the route has '
                      rf'effort {_NUMBER}$', result.reason)
    assert match is not None, result.reason
    assert match.group(1) == first.reason
    assert float(match.group(2)) == pytest.approx(first.effort, rel=1e-3)
    assert float(match.group(3)) == pytest.approx(first.effort, rel=1e-3)
    assert float(match.group(4)) == pytest.approx(result.effort, rel=1e-3)
    assert result.effort < 0.5 * first.effort
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


# Pair 285 of the 500-pair benchmark (one trailer): its one-segment gentle plan costs
# 141 at T = 1 s, between the one-trailer threshold and the general one; the route 27.
_ONE_TRAILER_GENTLE = ([-0.9086495983018745, -0.16649188589768826, 0.6093067255382969,
                        -0.2682114062155081],
                       [0.48912088939586784, 0.7231998003763183, 0.6769130162069743,
                        2.2453371469086103])


@pytest.mark.timeout(120)
def test_one_trailer_compares_with_the_route_from_a_lower_effort():
    start, goal = (np.array(v) for v in _ONE_TRAILER_GENTLE)
    first = plan(start, goal, mode='gentle', duration=1.0, route=False)
    assert (SETTINGS.route_comparison_effort_one_trailer < first.effort
            < SETTINGS.route_comparison_effort)
    result = plan(start, goal, mode='gentle', duration=1.0)
    threshold = f'{SETTINGS.route_comparison_effort_one_trailer:g}'
    assert (f'on the unit model at 1 s, more than {threshold}); the route has effort'
            in result.reason)
    assert result.effort < 0.5 * first.effort
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


_FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])


def _stand_in_route(monkeypatch, factor, asked):
    """Replace the route by the plan in the charts with its efforts times ``factor``.

    ``factor`` None: the route fails; 'overflow': its path overflows. ``asked`` collects
    the reasons the route is asked with.
    """
    def route(ctx, za, zb, because):
        asked.append(because)
        if factor is None:
            raise UnreachableError('the straightening route failed with steering gain 5: x')
        if factor == 'overflow':
            raise ConfigurationError('configuration has non-finite entries')
        pieces = ChainOfCharts().plan(ctx.fresh(), Move(za, zb, 8, True), []).pieces
        for piece in pieces:
            peak_v1, peak_v2, effort = unit_summaries(
                [(piece.chart, piece.trajectory)], ctx.hitch_length)[0]
            piece.summary = (peak_v1, peak_v2, effort * factor)
        return pieces, 'straightening route of 1 spans (stand-in)'

    monkeypatch.setattr(straightening, 'route_with_gains', route)


def test_a_gentle_plan_below_the_comparison_effort_is_not_compared(monkeypatch):
    asked = []
    _stand_in_route(monkeypatch, 0.5, asked)
    result = plan(*_FIGURE_1, mode='gentle', duration=1.0)
    assert result.effort * result.duration < SETTINGS.route_comparison_effort
    assert result.reason == '1 segment in one chart tan,R,S'
    assert asked == []


@pytest.mark.parametrize('factor, kept', [(None, 'first'), ('overflow', 'first'),
                                          (math.inf, 'first'), (0.5, 'route')])
def test_the_gentle_comparison_keeps_the_plan_of_less_effort(monkeypatch, factor, kept):
    # The comparison on a plan below the threshold (threshold lowered to 0), against a
    # route that fails (None), overflows, costs more (inf) or costs less: the plan's own
    # pieces stand in for the route's, their efforts scaled.
    # Not warped: the stand-in scales the efforts of the summaries.
    first = plan(*_FIGURE_1, mode='gentle', duration=1.0, time_warp=False)
    settings = replace(SETTINGS, route_comparison_effort=0.0)
    asked = []
    _stand_in_route(monkeypatch, factor, asked)
    result = plan(*_FIGURE_1, mode='gentle', duration=1.0, time_warp=False,
                  settings=settings)
    assert asked == [f'the gentle plan ({first.reason}) has effort {first.effort:.4g} '
                     f'({first.effort:.4g} on the unit model at 1 s, more than 0)']
    if kept == 'first':
        assert result.reason == first.reason
        assert result.effort == first.effort
    else:
        assert result.reason == ('straightening route of 1 spans (stand-in); the route has '
                                 f'effort {0.5 * first.effort:.4g}')
        assert result.effort == pytest.approx(0.5 * first.effort, rel=1e-12)


@pytest.mark.parametrize('duration', [0.25, 4.0])
def test_the_comparison_threshold_is_on_the_effort_at_one_second(monkeypatch, duration):
    # Effort times duration does not depend on the duration: with the threshold at half
    # of it, the plan is compared at any duration (at 4 s its effort alone is below).
    first = plan(*_FIGURE_1, mode='gentle', duration=duration, time_warp=False)
    at_one_second = first.effort * duration
    settings = replace(SETTINGS, route_comparison_effort=0.5 * at_one_second)
    asked = []
    _stand_in_route(monkeypatch, 0.5, asked)
    result = plan(*_FIGURE_1, mode='gentle', duration=duration, time_warp=False,
                  settings=settings)
    assert asked == [f'the gentle plan ({first.reason}) has effort {first.effort:.4g} '
                     f'({at_one_second:.4g} on the unit model at 1 s, more than '
                     f'{0.5 * at_one_second:g})']
    assert result.effort == pytest.approx(0.5 * first.effort, rel=1e-12)
    assert result.duration == pytest.approx(duration, rel=1e-12)


def test_forward_way_points_take_a_steering_law():
    zeta = _configuration(0.2, [1.1, -0.9, 0.6])
    default = forward_way_points(zeta)
    assert np.array_equal(forward_way_points(zeta, law=MeanHeading()).points, default.points)
    gentler = forward_way_points(zeta, law=MeanHeading(2.0))
    assert gentler.straightness <= 0.05
    # Another path: after the first step the car has turned less towards its trailers.
    assert abs(gentler.points[1][-1] - zeta[-1]) < abs(default.points[1][-1] - zeta[-1]) - 0.01
    with pytest.raises(ConfigurationError, match='law must be a SteeringLaw, got str'):
        forward_way_points(zeta, law='mean heading')


def test_plan_refuses_a_route_flag_that_is_not_a_bool():
    with pytest.raises(ConfigurationError, match='route must be True or False'):
        plan([0, 0, 0, 0], [1, 0, 0, 0], duration=1.0, route='yes')


def test_the_route_stops_at_its_safety_net():
    start, goal = (np.array(v) for v in _THREE)
    began = time.perf_counter()
    with pytest.raises(PlanningTimeout, match='ran out during'):
        plan(start, goal, mode='minimal', duration=1.0, max_charts=2, time_limit=1e-3)
    assert time.perf_counter() - began < 5.0


@pytest.mark.timeout(300)
def test_the_route_ends_at_a_goal_where_psi_is_steep():
    """Five-trailer pair 429 of the benchmark: its last piece's KR end, mapped back, is checked.

    Without that check and the correcting span (tolerances raised to infinity) the
    route's last motion piece meets φ(goal) to 1e-12 relative yet ends micrometres from
    the goal, and the planner refuses its own plan; with them, the end is exact.
    """
    start, goal = _benchmark_pair(5, 85)
    unchecked = replace(SETTINGS, piece_end_tolerance=math.inf,
                        route_end_tolerance=math.inf)
    with pytest.raises(PlanningError, match='planned end configuration misses the goal by'):
        plan(start, goal, mode='minimal', duration=1.0, max_charts=2, settings=unchecked)
    result = plan(start, goal, mode='minimal', duration=1.0, max_charts=2)
    assert result.reason.startswith('straightening route of ')
    assert configuration_error(result.segments[-1].configuration(
        np.array(result.duration)), goal) <= 1e-9
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7


def test_a_motion_piece_whose_path_overflows_is_unreachable_not_a_bad_input(monkeypatch):
    """ψ overflowing inside a piece's checks is that piece's failure (five-trailer pair 399)."""
    a = _configuration(0.1, [0.2, -0.1])
    b = drive_forward(a, 0.5, MeanHeading())
    piece = straightening.motion_piece(SETTINGS, a, b, 0.5, False, MeanHeading(), True)
    assert configuration_error(piece.chart.psi(piece.trajectory.end), b) <= 1e-9

    def overflow(*args, **kwargs):
        raise ConfigurationError('KR coordinates too large: psi overflows to a non-finite '
                                 'configuration')

    monkeypatch.setattr(straightening, 'check_margin', overflow)
    with pytest.raises(UnreachableError, match='leaves the chart numerically: KR coordinates '
                       'too large'):
        straightening.motion_piece(SETTINGS, a, b, 0.5, False, MeanHeading(), True)


# Case 24 of compare.py's three-trailer cases: no chain of charts plans it, and the
# route's tracked middle drives tens of hitch lengths between straightened trains that are
# a few hitch lengths apart.
_LONG_MIDDLE = ([-0.10320228222094086, -0.0491407160839501, 0.8180655314529968,
                 0.2807648013175441, -1.549456233212924, 0.02134009358197253],
                [-0.11925662393651848, 0.011353635902818793, -0.6285093149613863,
                 1.2090935885282128, -0.21435705379260273, -1.5772489317324279])
# Case 12 of compare.py's four-trailer cases: the gentle middle needs more than a quarter
# of the default budget's steps.
_FOUR_TRAILER_MIDDLE = ([0.252277481931215, -0.6921295078644156, -0.46670922816009,
                         -0.35577197324558596, -1.7997982688925263, -0.2290019420976297,
                         -0.04618918549249851],
                        [-0.3006818088105161, 0.2589610566137506, 0.605993203353328,
                         -0.30330412742160795, 1.6289297391011355, 1.061750509822778,
                         0.41690556158513714])
_GENTLE_MIDDLE_REASON = 'straightening route: a gentle span between the straightened trains'


def _context():
    """Return a gentle-mode search context of the default budget, folds refused."""
    return SearchContext('gentle', 1.0, DEFAULT_BUDGET, allow_fold=False)


def _tracked(result):
    """Whether a route plan's middle is the tracked one (pieces driven onto the line)."""
    return any('onto the line' in segment.reason for segment in result.segments)


@pytest.mark.timeout(300)
@pytest.mark.parametrize('case', [_LONG_MIDDLE, _FOUR_TRAILER_MIDDLE],
                         ids=['three trailers', 'four trailers'])
def test_the_gentle_route_plans_its_middle_as_one_gentle_span(case):
    start, goal = (np.array(v) for v in case)
    result = plan(start, goal, mode='gentle', duration=1.0)
    match = re.search(r'minimal mode but the middle \(forward [0-9.]+ hitch lengths from the '
                      r'start, one gentle span of (\d+) segments? in the middle instead of '
                      r'([0-9.]+) hitch lengths, ', result.reason)
    assert match is not None, result.reason
    middle = [s for s in result.segments if s.reason == _GENTLE_MIDDLE_REASON]
    assert len(middle) == int(match.group(1))
    assert not _tracked(result)
    trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12)
    assert configuration_error(trajectory.final, goal) <= 1e-7
    # Without the gentle middle: the tracked one, of the travel the reason gave, and of
    # more effort.
    tracked = plan(start, goal, mode='gentle', duration=1.0,
                   settings=replace(SETTINGS, gentle_middle_trailers=0))
    assert _tracked(tracked)
    assert f', {match.group(2)} in the middle, ' in tracked.reason
    assert result.effort < 0.5 * tracked.effort


@pytest.mark.timeout(300)
def test_the_gentle_middle_is_kept_only_where_it_costs_less(monkeypatch):
    start, goal = (np.array(v) for v in _LONG_MIDDLE)
    original = straightening.effort_at_one_second

    def gentle_middle_costs_more(pieces, hitch_length, warp=True):
        if any(piece.reason == _GENTLE_MIDDLE_REASON for piece in pieces):
            return math.inf
        return original(pieces, hitch_length, warp)

    monkeypatch.setattr(straightening, 'effort_at_one_second', gentle_middle_costs_more)
    result = plan(start, goal, mode='gentle', duration=1.0)
    assert _tracked(result)
    assert 'gentle span' not in result.reason
    assert not any(s.reason == _GENTLE_MIDDLE_REASON for s in result.segments)


def test_the_minimal_route_never_plans_a_gentle_middle(monkeypatch):
    start, goal = (np.array(v) for v in _LONG_MIDDLE)

    def refuse(*_args):
        raise AssertionError('the gentle middle was planned in minimal mode')

    monkeypatch.setattr(straightening, 'gentle_middle', refuse)
    result = plan(start, goal, mode='minimal', duration=1.0)
    assert result.reason.startswith('straightening route of ')
    assert _tracked(result)


def _failing_tracked_middle(monkeypatch):
    """Make every span of the route's tracked middle (line tracking, the join) fail."""
    original = straightening.route_span_pieces

    def pieces(ctx, span, *args, **kwargs):
        if span[2] is None or isinstance(span[2], LineTracking):
            raise UnreachableError('stand-in failure of the tracked middle')
        return original(ctx, span, *args, **kwargs)

    monkeypatch.setattr(straightening, 'route_span_pieces', pieces)


@pytest.mark.timeout(300)
def test_the_gentle_middle_replaces_a_tracked_middle_that_fails(monkeypatch):
    start, goal = (np.array(v) for v in _LONG_MIDDLE)
    _failing_tracked_middle(monkeypatch)
    result = plan(start, goal, mode='gentle', duration=1.0)
    assert 'one gentle span of ' in result.reason
    assert not _tracked(result)
    assert configuration_error(result.segments[-1].configuration(
        np.array(result.duration)), goal) <= 1e-9


def test_a_route_whose_two_middles_fail_names_both(monkeypatch):
    # The route alone: planned in full, the pair falls back to its chain of charts.
    start, goal = (np.array(v) for v in _LONG_MIDDLE)
    _failing_tracked_middle(monkeypatch)

    def no_gentle_middle(ctx, a, b):
        ctx.failed(UnreachableError('stand-in failure of the gentle middle'))
        return None

    monkeypatch.setattr(straightening, 'gentle_middle', no_gentle_middle)
    with pytest.raises(UnreachableError, match=r'^span \d+ of \d+ \(forward from the start; '
                       r'forward [0-9.]+ from the start, [0-9.]+ in the middle, [0-9.]+ from '
                       r'the goal\): stand-in failure of the tracked middle; the gentle middle '
                       r'failed too: stand-in failure of the gentle middle$'):
        straightening.plan_route(_context(), start, goal, 'a test')


@pytest.mark.parametrize('error', [np.linalg.LinAlgError('singular matrix'),
                                   ConfigurationError('the velocity overflows')])
def test_a_gentle_middle_that_raises_leaves_the_tracked_middle(monkeypatch, error):
    # The route alone, its gentle solves replaced by a failure other than UnreachableError.
    start, goal = (np.array(v) for v in _LONG_MIDDLE)
    original = straightening.plan_span

    def span(ctx, *args):
        if ctx.mode == 'gentle':
            raise error
        return original(ctx, *args)

    monkeypatch.setattr(straightening, 'plan_span', span)
    pieces, reason = straightening.plan_route(_context(), start, goal, 'a test')
    assert re.search(r', [0-9.]+ in the middle, ', reason), reason
    assert 'gentle span' not in reason
    assert any('onto the line' in piece.reason for piece in pieces)
