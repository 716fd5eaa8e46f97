"""Tests of the closed-loop gain (core/sensitivity.py) and of its use by the planner."""

import json
import math

import numpy as np
import pytest

from trailer_planner_ros import conversions
from trailer_planner_ros.core import (MAX_CLOSED_LOOP_GAIN, UnreachableError, closed_loop_gain,
                                      execute, plan, segment_sensitivity)
from trailer_planner_ros.core import planner as planner_module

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
    final = execute(result, start=start + delta, rtol=1e-13, atol=1e-13, max_step=1e-3).final
    predicted = maps[0] @ delta
    assert np.allclose(final - goal, predicted, rtol=0.05, atol=1e-3 * np.max(np.abs(predicted)))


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


def test_plans_above_the_gain_bound_are_refused(monkeypatch):
    monkeypatch.setattr(planner_module, 'MAX_CLOSED_LOOP_GAIN', 1.0)
    with pytest.raises(UnreachableError, match=r'amplifies a perturbation by .*at most 1 is '
                                               r'accepted.* by more than 1e-12\)'):
        plan(*FIGURE_1, duration=1.0, time_limit=5.0)
