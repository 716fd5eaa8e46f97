"""Tests of the closed-loop gain (core/sensitivity.py) and of its use by the planner."""

from dataclasses import replace
import json
import math

import numpy as np
import pytest

from trailer_planner_ros import conversions
from trailer_planner_ros.core import (MAX_CLOSED_LOOP_GAIN, ChartDomainError,
                                      ConfigurationError, UnreachableError, closed_loop_gain,
                                      execute, plan, segment_sensitivity)
from trailer_planner_ros.core.settings import SETTINGS

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
ONE_TRAILER = ([0.0, 0.0, 0.1, 0.4], [0.8, -0.3, -0.2, 0.5])


@pytest.mark.parametrize('case, mode', [(FIGURE_1, 'gentle'), (FIGURE_1, 'minimal'),
                                        (ONE_TRAILER, 'gentle')])
def test_start_map_predicts_a_perturbed_closed_loop(case, mode):
    """M(0) of the plan maps a small start perturbation to the closed loop's final miss."""
    start, goal = (np.array(v) for v in case)
    result = plan(start, goal, mode=mode, duration=1.0)
    assert len(result.segments) == 1
    segment = result.segments[0]
    _, maps = segment_sensitivity(segment.chart, segment.trajectory)
    rng = np.random.default_rng(3)
    direction = rng.normal(size=start.size)
    delta = 1e-7 * direction / np.max(np.abs(direction))
    final = execute(result, start=start + delta, rtol=1e-13, atol=1e-13, max_step=1e-3,
                    reanchor=False).final
    predicted = maps[0] @ delta
    assert np.allclose(final - goal, predicted, rtol=0.05, atol=1e-3 * np.max(np.abs(predicted)))
    # Re-anchored (the default), the same perturbation is corrected at the start.
    corrected = execute(result, start=start + delta, rtol=1e-13, atol=1e-13).final
    assert np.max(np.abs(corrected - goal)) <= 1e-9 < 0.1 * np.max(np.abs(predicted))


def test_reanchored_segment_starts_at_the_state_and_keeps_its_end():
    """The corrected controls start at φ(ζ'), end at the planned x(1), and move by O(δ)."""
    result = plan(*FIGURE_1, duration=1.0)
    segment = result.segments[0]
    assert segment.reanchored(result.start) is segment
    delta = 1e-6 * np.array([1.0, -1.0, 0.5, -0.5, 1.0])
    moved = segment.reanchored(result.start + delta)
    trajectory = moved.trajectory
    assert np.allclose(trajectory.start, segment.chart.phi(result.start + delta), rtol=0,
                       atol=1e-15)
    assert np.allclose(trajectory.end, segment.trajectory.end, rtol=0, atol=1e-11)
    change = np.max(np.abs(trajectory.controls.vector - segment.trajectory.controls.vector))
    assert 0.0 < change <= 1e4 * 1e-6
    assert moved.chart is segment.chart
    assert (moved.t_start, moved.duration) == (segment.t_start, segment.duration)


def test_reanchoring_rejects_a_state_outside_the_chart_and_bad_flags():
    result = plan(*FIGURE_1, duration=1.0)
    outside = result.start.copy()
    outside[3] = outside[2] + math.pi  # joint 1 folded: outside every chart's sheet
    with pytest.raises(ChartDomainError, match='outside'):
        result.segments[0].reanchored(outside)
    with pytest.raises(ConfigurationError, match='reanchor must be True or False'):
        execute(result, reanchor='yes')


# A three-trailer pair of the 500-pair benchmark (index 457): no chart holds start and
# goal, and the chain found has segments with gains below the bound whose product is
# above it.
CHAIN = ([0.2726649563906647, 0.46560908290914305, -0.9698687907468702, 0.3361052581652606,
          -0.48488631186206854, -1.981216239064718],
         [0.9643462045004505, -0.22053907697658248, -0.7436596416641141, -2.7034704624447112,
          -3.787424807887162, -3.881683139651363])


def test_chain_whose_gains_multiply_reaches_its_goal_once_reanchored():
    start, goal = (np.array(v) for v in CHAIN)
    result = plan(start, goal, duration=1.0)
    assert len(result.segments) >= 2
    assert result.closed_loop_gain <= MAX_CLOSED_LOOP_GAIN
    product = closed_loop_gain([(s.chart, s.trajectory) for s in result.segments])
    assert product > 10 * MAX_CLOSED_LOOP_GAIN
    reanchored = execute(result).final
    assert np.max(np.abs(reanchored - goal)) <= 1e-7
    # Without re-anchoring the error of the first junction is multiplied on.
    carried = execute(result, reanchor=False).final
    assert np.max(np.abs(carried - goal)) > 1e-7


def test_map_at_the_end_is_the_identity_and_gain_is_its_maximum():
    result = plan(*FIGURE_1, duration=1.0)
    segment = result.segments[0]
    _, maps = segment_sensitivity(segment.chart, segment.trajectory)
    assert np.allclose(maps[-1], np.eye(maps.shape[1]), atol=1e-6)
    norms = np.max(np.sum(np.abs(maps), axis=2), axis=1)
    gain = closed_loop_gain([(segment.chart, segment.trajectory)])
    assert gain == pytest.approx(float(np.max(norms)))
    assert result.closed_loop_gain == pytest.approx(gain)
    assert 1.0 <= gain <= MAX_CLOSED_LOOP_GAIN


def test_plan_response_reports_the_gain():
    result = plan(*FIGURE_1, duration=1.0)
    doc = json.loads(conversions.plan_response_json(result))
    assert doc['closed_loop_gain'] == pytest.approx(result.closed_loop_gain)


def test_plans_above_the_gain_bound_are_refused():
    with pytest.raises(UnreachableError, match=r'amplifies a perturbation by .*at most 1 is '
                                               r'accepted.* by more than 1e-12\)'):
        plan(*FIGURE_1, duration=1.0, settings=replace(SETTINGS, max_closed_loop_gain=1.0))


# Pair 112 of the 500-pair benchmark (three trailers, a chain of three segments, effort
# about 1.3e5): some of DOP853's trial stages land far outside the configurations' range.
FAR_TRIAL_STAGES = ([-0.693611589795986, -0.7314551074342457, -0.8585959268363412,
                     -2.036773414071858, -0.9600487486429046, -2.1265659034848867],
                    [-0.059855079103256825, -0.8981260237938833, -0.9675866674847893,
                     0.8199339854449639, -0.48231908384193534, -1.0827713917314103])


def test_trial_stages_outside_the_configuration_range_are_rejected_not_fatal():
    start, goal = (np.array(v) for v in FAR_TRIAL_STAGES)
    result = plan(start, goal, duration=1.0)
    final = execute(result).final
    assert np.max(np.abs(final - goal)) <= 1e-7


# Case n2-00 of bench/compare.py (two trailers, minimal mode): the rounding of its
# violent segment's end-point map sits just above 1e-12 relative.
ROUNDING_ABOVE_TOLERANCE = ([-0.14587143928898572, 0.12015729603729786, -0.7231406457595249,
                             -1.6851983853055614, -0.11440205851066487],
                            [-0.3916643427090365, -0.09416977993451314, 0.8274054816602314,
                             1.629454739778227, 1.143307186213245])


def test_reanchoring_accepts_the_fallback_tolerance_where_rounding_needs_it():
    from trailer_planner_ros.core.segment import REANCHOR_FALLBACK_TOLERANCE
    from trailer_planner_ros.core.solver import endpoint_residual
    start, goal = (np.array(v) for v in ROUNDING_ABOVE_TOLERANCE)
    result = plan(start, goal, mode="minimal", duration=1.0)
    trajectory = execute(result)
    assert np.max(np.abs(trajectory.final - goal)) <= 1e-6
    # Every segment re-anchored at the state its predecessor reached ends where planned.
    state = result.start
    for segment in result.segments:
        moved = segment.reanchored(state)
        residual = endpoint_residual(segment.chart.pattern.singular, moved.trajectory.start,
                                     segment.trajectory.end, moved.trajectory.controls)
        assert residual <= REANCHOR_FALLBACK_TOLERANCE
        state = trajectory.zeta[np.searchsorted(trajectory.t, segment.t_end)]


def test_reanchoring_tries_plain_gauss_newton_steps_where_the_damped_ones_stall(monkeypatch):
    """The order of the attempts: damped (1e-12, fallback), then plain-then-damped."""
    from trailer_planner_ros.core import PlanningError
    from trailer_planner_ros.core import segment as segment_module
    from trailer_planner_ros.core.solver import TOLERANCE, endpoint_residual
    result = plan(*FIGURE_1, duration=1.0)
    segment = result.segments[0]
    real = segment_module.project_to_endpoint
    attempts = []

    def damped_steps_stall(*args, **kwargs):
        attempts.append((kwargs['tolerance'], kwargs['undamped_steps']))
        if kwargs['undamped_steps'] == 0:
            raise PlanningError('end-point projection did not converge (simulated stall)')
        return real(*args, **kwargs)

    monkeypatch.setattr(segment_module, 'project_to_endpoint', damped_steps_stall)
    moved = segment.reanchored(result.start + 1e-7)
    assert attempts == [(TOLERANCE, 0), (segment_module.REANCHOR_FALLBACK_TOLERANCE, 0),
                        (TOLERANCE, segment_module.REANCHOR_UNDAMPED_STEPS)]
    residual = endpoint_residual(segment.chart.pattern.singular, moved.trajectory.start,
                                 segment.trajectory.end, moved.trajectory.controls)
    assert residual <= TOLERANCE

    # When every attempt fails, the last one's error comes through.
    def every_attempt_stalls(*args, **kwargs):
        attempts.append((kwargs['tolerance'], kwargs['undamped_steps']))
        raise PlanningError('end-point projection did not converge')

    monkeypatch.setattr(segment_module, 'project_to_endpoint', every_attempt_stalls)
    attempts.clear()
    with pytest.raises(PlanningError, match='did not converge'):
        segment.reanchored(result.start + 1e-7)
    assert len(attempts) == 4
    assert attempts[-1] == (segment_module.REANCHOR_FALLBACK_TOLERANCE,
                            segment_module.REANCHOR_UNDAMPED_STEPS)
