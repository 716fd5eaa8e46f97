"""Tests of the tracking law (core.tracking): re-anchoring the running segment."""

import functools
import math

import numpy as np
import pytest

from trailer_planner_ros import integration
from trailer_planner_ros.core import (Chart, ChartDomainError, ConfigurationError, Plan,
                                      PlanningError, Segment, plan, tracking)
from trailer_planner_ros.core.quadrature import PolynomialControls, kr_trajectory
from trailer_planner_ros.core.tracking import (Tracker, TrackingLaw, _restricted,
                                               period_command, rk4, simulate_tracking)

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])


@functools.lru_cache(maxsize=None)
def _made_plan(n):
    """Return an 8 s plan of n trailers from polynomial controls, without the planner.

    One segment in the regular chart at the origin: u2 nearly constant (about 2 m
    ahead), u1 a small cubic (a gentle S-bend), spare coefficients for the anchoring.
    """
    chart = Chart(np.zeros(n + 3), 'tan,' + ','.join('R' * n))
    controls = PolynomialControls(np.concatenate([[0.0, 0.2, -0.1, 0.05], np.zeros(n + 6)]),
                                  [2.0, 0.2, 0.0, 0.0])
    trajectory = kr_trajectory(chart.pattern.singular, chart.phi(np.zeros(n + 3)), controls)
    segment = Segment(chart, trajectory, 0.0, 8.0, 1.0, 'test segment', 'test')
    return Plan(n, 'minimal', 1.0, segment.configuration(np.array(0.0)),
                segment.configuration(np.array(8.0)), (segment,), (), segment.effort(),
                segment.min_margin()[0], 0.0, 0.0, 0.5, 'test plan')


@functools.lru_cache(maxsize=None)
def _figure_1_at_the_limits():
    return plan(*FIGURE_1, mode='gentle', max_speed=1.0, max_yaw_rate=1.0)


@functools.lru_cache(maxsize=None)
def _chain():
    """Plan a sideways step of one trailer, minimally: two segments (a via point)."""
    result = plan([0.0, 0.0, 0.0, 0.0], [0.0, 0.5, 0.0, 0.0], mode='minimal', duration=10.0)
    assert len(result.segments) == 2
    return result


def _perturbation(kind, n, seed):
    """Return simulate_tracking's start or kicks for one kind of perturbation.

    1e-3 for up to three trailers, ten times less for each one more: along nearly
    straight motion the correction of a given error grows fast with n (the end point's
    dependence on the controls in the directions of the higher brackets vanishes).
    """
    rng = np.random.default_rng(seed)
    size = 1e-3 * 10.0 ** -max(0, n - 3)
    if kind == 'start':
        return {'start': _made_plan(n).start + size * rng.standard_normal(n + 3)}
    if kind == 'kick':
        return {'kicks': [(3.2, size * rng.standard_normal(n + 3))]}
    # several pushes over the first half of the plan
    times = np.sort(rng.uniform(0.0, 4.0, 5))
    return {'kicks': [(t, 0.3 * size * rng.standard_normal(n + 3)) for t in times]}


@pytest.mark.parametrize('n, kind', [(n, 'start') for n in range(1, 6)]
                         + [(n, kind) for n in (1, 2) for kind in ('kick', 'kicks')])
def test_reanchoring_removes_perturbations_the_paper_loop_carries(n, kind):
    made = _made_plan(n)
    perturbation = _perturbation(kind, n, seed=n)
    try:
        paper = simulate_tracking(made, 50.0, anchored=False, **perturbation).final_error
    except ChartDomainError:  # carried far enough to leave the chart
        paper = math.inf
    anchored = simulate_tracking(made, 50.0, **perturbation)
    assert anchored.anchorings >= 0.5 * made.duration / TrackingLaw().interval
    assert anchored.final_error <= 1e-4
    assert anchored.final_error <= 0.1 * paper
    # (each anchoring restarts the error: the end misses by what the last interval adds)


def test_figure_1_at_100_hz_reaches_the_goal_in_one_pass():
    figure = _figure_1_at_the_limits()
    assert figure.segments[0].warp is not None
    paper = simulate_tracking(figure, 100.0, anchored=False, max_speed=1.0, max_yaw_rate=1.0)
    anchored = simulate_tracking(figure, 100.0, max_speed=1.0, max_yaw_rate=1.0)
    assert paper.final_error > 1e-3
    assert anchored.final_error <= 1e-3
    assert anchored.refusals == 0


def test_a_chain_is_anchored_segment_by_segment():
    chain = _chain()
    run = simulate_tracking(chain, 200.0)
    paper = simulate_tracking(chain, 200.0, anchored=False)
    assert run.final_error <= 0.3 * paper.final_error
    tracker = Tracker(chain)
    t = chain.segments[1].t_start + 0.5
    zeta = chain.configuration(t) + 1e-4
    tracker = tracker.update(t, zeta)
    assert tracker.anchor is not None and tracker.anchor.index == 1
    assert tracker.reference(t) == pytest.approx(zeta, abs=1e-12)
    # an anchor of the second segment does not speak for the first
    early = chain.segments[0].t_end - 1.0
    assert tracker.reference(early) == pytest.approx(chain.configuration(early), abs=1e-12)


@pytest.mark.parametrize('start', [0.0, 0.3, 0.77])
def test_restricted_controls_continue_the_same_trajectory(start):
    segment = _made_plan(2).segments[0]
    trajectory = segment.trajectory
    restricted = _restricted(trajectory.controls, start)
    assert restricted.degrees == trajectory.controls.degrees
    rest = kr_trajectory(trajectory.singular, trajectory(np.array(start)), restricted)
    sigma = np.linspace(0.0, 1.0, 11)
    assert rest(sigma) == pytest.approx(trajectory(start + (1.0 - start) * sigma), abs=1e-12)


@pytest.mark.parametrize('n', [1, 3, 5])
def test_an_anchoring_is_exact_and_on_the_plan_changes_nothing(n):
    made = _made_plan(n)
    segment = made.segments[0]
    t = 0.37 * made.duration
    on_plan = Tracker(made).update(t, made.configuration(t))
    assert on_plan.anchor is not None and on_plan.anchor.correction < 1e-9
    for later in (t, t + 0.5, made.duration - 0.1):
        z = made.configuration(later)
        assert on_plan.reference(later) == pytest.approx(z, abs=1e-9)
        assert on_plan.commands(later, z) == pytest.approx(made.feedback_commands(later, z),
                                                           rel=1e-7, abs=1e-9)
    rng = np.random.default_rng(n)
    zeta = made.configuration(t) + 1e-3 * 10.0 ** -max(0, n - 3) * rng.standard_normal(n + 3)
    moved = Tracker(made, TrackingLaw(max_correction=1e9)).update(t, zeta)
    assert moved.anchor is not None and moved.anchor.exact and moved.anchor.correction > 0.0
    anchored = moved.anchor.trajectory
    assert anchored.start == pytest.approx(segment.chart.phi(segment.to_unit(zeta)), abs=1e-12)
    assert anchored.end == pytest.approx(segment.trajectory.end, abs=1e-9)
    assert moved.reference(t) == pytest.approx(zeta, abs=1e-12)
    assert moved.reference(made.duration) == pytest.approx(made.goal, abs=1e-9)


def test_the_law_anchors_on_its_interval_and_when_the_deviation_grows():
    made = _made_plan(2)
    law = TrackingLaw(interval=0.5, deviation=1e-3)
    tracker = Tracker(made, law).update(1.0, made.configuration(1.0))
    assert tracker.anchorings == 1
    assert not tracker.due(1.2, made.configuration(1.2))
    assert tracker.due(1.5, made.configuration(1.5))
    pushed = made.configuration(1.2) + np.array([0.0, 2e-3, 0.0, 0.0, 0.0])
    assert tracker.due(1.2, pushed)
    assert tracker.update(1.2, pushed).anchorings == 2
    # not in the segment's final window
    end = made.duration - 0.5 * law.final_window
    assert not tracker.due(end, made.configuration(end) + 0.01)
    # no law: never
    assert not Tracker(made, None).due(1.0, pushed)


def test_a_large_correction_is_applied_in_part():
    made = _made_plan(2)
    segment = made.segments[0]
    t = 2.0
    rng = np.random.default_rng(7)
    zeta = made.configuration(t) + 1e-3 * rng.standard_normal(5)
    exact = Tracker(made, TrackingLaw(max_correction=1.0)).update(t, zeta).anchor
    cut = Tracker(made, TrackingLaw(max_correction=0.2 * exact.correction)).update(t, zeta)
    assert exact.exact and not cut.anchor.exact
    assert cut.anchor.correction == pytest.approx(0.2 * exact.correction)
    # on the way from where the planned controls lead to the planned end
    carried = kr_trajectory(segment.chart.pattern.singular, cut.anchor.trajectory.start,
                            _restricted(segment.trajectory.controls, cut.anchor.s)).end
    planned = segment.trajectory.end
    left = np.max(np.abs(cut.anchor.trajectory.end - planned))
    assert left < 0.95 * np.max(np.abs(carried - planned))


@pytest.mark.parametrize('where, error', [('project_to_endpoint', PlanningError),
                                          ('kr_trajectory', ConfigurationError)])
def test_a_correction_that_does_not_converge_keeps_the_previous_anchor(monkeypatch, where,
                                                                       error):
    made = _made_plan(2)
    tracker = Tracker(made).update(1.0, made.configuration(1.0))
    first = tracker.anchor

    def fails(*args, **kwargs):
        raise error('not converged, or an overflow')

    monkeypatch.setattr(tracking, where, fails)
    pushed = made.configuration(1.2) + 2e-3
    refused = tracker.update(1.2, pushed)
    assert refused.refusals == 1 and refused.anchor is first and refused.anchorings == 1
    # the next try waits for the interval, however far off the configuration is
    assert not refused.due(1.25, pushed)
    assert refused.due(1.2 + TrackingLaw().interval, pushed)


def test_period_commands_stay_within_the_limits():
    figure = _figure_1_at_the_limits()
    tracker = Tracker(figure)
    previous = (0.0, 0.0)
    t, z = 0.0, np.array(figure.start)
    worst = 0.0
    for _ in range(300):
        tracker = tracker.update(t, z)
        step = period_command(tracker, t, z, previous, 0.01, 1.0, 0.5, 0.5)
        assert step.t_end > t
        worst = max(worst, abs(step.v1), abs(step.v2))
        z = rk4(z, step.v1, step.v2, 0.01, 1.0)
        previous, t = (step.v1, step.v2), step.t_end
    assert 0.45 < worst <= 0.5 + 1e-12


def test_validation():
    made = _made_plan(1)
    for bad in (0.0, -1.0, math.inf, math.nan, 'x', True):
        with pytest.raises(ConfigurationError):
            TrackingLaw(interval=bad)
    with pytest.raises(ConfigurationError):
        Tracker('not a plan')
    with pytest.raises(ConfigurationError):
        Tracker(made, law='often')
    with pytest.raises(ConfigurationError):
        simulate_tracking(made, 0.0)
    with pytest.raises(ConfigurationError):
        simulate_tracking(made, 50.0, kicks=[(1.0, [0.0, 1.0])])
    with pytest.raises(ConfigurationError):
        simulate_tracking(made, 50.0, max_periods=10)


def test_the_nodes_integration_is_the_cores():
    assert integration.rk4 is rk4
    z = integration.integrate_commands([0.0, 0.0, 0.0, 0.0], 0, 1_000_000_000,
                                       [(0, 0.0, 1.0)], 1.0)
    assert z == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-12)
