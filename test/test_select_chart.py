"""Tests of the chart selection (:func:`select_chart`): backtracking, charts that hold a path."""

import itertools

import numpy as np
import pytest

from trailer_planner_ros.core import ChartDomainError, Pattern
from trailer_planner_ros.core.chart_choice import joint_score as _joint_score, select_chart
from trailer_planner_ros.core.settings import SETTINGS
from trailer_planner_ros.core.straightening import motion_piece
from trailer_planner_ros.core.route import MeanHeading, drive_forward, forward_motion

#: A five-trailer pair (unit model) where the best-scoring kind of some joint leaves no
#: kind for a later one: the chart needs a choice that is not the best at its joint.
_START_HITCHES = [0.23, -0.75, 1.36, -0.13, -1.35]
_GOAL_HITCHES = [-0.15, -0.94, 1.27, -0.51, -1.64]
BACKTRACK_START = np.concatenate([[0.0, 0.0, -0.82], -0.82 + np.cumsum(_START_HITCHES)])
BACKTRACK_GOAL = np.concatenate([[0.75, -0.15, -0.82], -0.82 + np.cumsum(_GOAL_HITCHES)])


def contains(za, zb, branch, flags) -> bool:
    """Tell whether the chart of (branch, flags) at za holds zb (select_chart's criterion)."""
    return all(_joint_score(za[:i + 3], zb[:i + 3], Pattern(branch, flags[:i]), i) > 0.0
               for i in range(len(flags) + 1))


def greedy(za, zb):
    """Choose the best-scoring option at every joint, never backtracking (None at a dead end)."""
    n = za.size - 3
    scores = {b: _joint_score(za[:3], zb[:3], Pattern(b, ()), 0) for b in ('tan', 'cot')}
    branch = max(scores, key=scores.get)
    if scores[branch] <= 0.0:
        return None
    flags: tuple = ()
    for i in range(1, n + 1):
        options = {f: _joint_score(za[:i + 3], zb[:i + 3], Pattern(branch, flags + (f,)), i)
                   for f in (False, True)}
        best = max(options, key=options.get)
        if options[best] <= 0.0:
            return None
        flags += (best,)
    return branch, flags


def test_backtracking_finds_a_chart_the_greedy_choice_misses():
    assert greedy(BACKTRACK_START, BACKTRACK_GOAL) is None
    chart = select_chart(BACKTRACK_START, BACKTRACK_GOAL)
    assert chart is not None
    assert contains(BACKTRACK_START, BACKTRACK_GOAL, chart.pattern.branch,
                    chart.pattern.singular)
    assert np.all(chart.margins(np.stack([BACKTRACK_START, BACKTRACK_GOAL])) > 0.0)


@pytest.mark.parametrize('n', [3, 4, 5])
def test_selection_is_complete_and_greedy_where_greedy_succeeds(n):
    # Seeded pairs a short hitch change apart, as the spans of a chain or a route: a
    # chart is returned exactly when some pattern contains both ends, and it is the
    # greedy one whenever the greedy choice gets through.
    rng = np.random.default_rng(40 + n)
    found = backtracked = 0
    for _ in range(30):
        hitch = rng.uniform(-2.0, 2.0, n)
        theta0 = rng.uniform(-1.0, 1.0)
        za = np.concatenate([[0.0, 0.0, theta0], theta0 + np.cumsum(hitch)])
        zb = np.concatenate([rng.uniform(-1.0, 1.0, 2), [theta0],
                             theta0 + np.cumsum(hitch + rng.uniform(-0.8, 0.8, n))])
        exists = any(contains(za, zb, branch, flags) for branch in ('tan', 'cot')
                     for flags in itertools.product((False, True), repeat=n))
        chart = select_chart(za, zb)
        assert (chart is not None) == exists
        if chart is None:
            continue
        found += 1
        pattern = (chart.pattern.branch, chart.pattern.singular)
        assert contains(za, zb, *pattern)
        choice = greedy(za, zb)
        if choice is not None:
            assert pattern == choice
        else:
            backtracked += 1
    assert found >= 20
    if n >= 4:
        assert backtracked >= 1  # (seeded: one pair each for four and five trailers)


def _train(xy, theta0, hitches):
    return np.concatenate([xy, [theta0], theta0 + np.cumsum(hitches)])


def test_through_selects_a_chart_that_holds_the_configurations_between():
    # A three-trailer span whose middle configuration lies outside the ends' chart.
    hitch = np.array([1.75, 1.92, -1.73])
    za = _train([0.0, 0.0], 0.47, hitch)
    zb = _train([0.5, 0.0], 0.47, hitch + [-0.12, 0.45, 0.01])
    zm = _train([0.25, 0.0], 0.47, hitch + [-0.15, 0.4, 0.23])
    ends = select_chart(za, zb)
    assert ends is not None and np.min(ends.margins(zm)) <= 0.0
    chart = select_chart(za, zb, through=zm[None])
    assert chart is not None and chart.pattern != ends.pattern
    assert np.min(chart.margins(np.stack([za, zb, zm]))) > 0.05
    # θ0 = π/2 + 0.1 is outside this sheet's tan charts, θ0 = 0 outside every cot chart.
    blocked = np.stack([_train([0.0, 0.0], np.pi / 2 + 0.1, hitch),
                        _train([0.0, 0.0], 0.0, hitch)])
    assert select_chart(za, zb, through=blocked) is None


def test_motion_piece_takes_a_chart_that_holds_the_motion():
    # A five-trailer route piece (1/32 hitch length under the straightening law) whose
    # motion leaves the chart of its two ends: the piece is planned in one that holds
    # the motion's nodes too.
    a = np.array([0.0, 0.0, -0.689, -2.342, -3.209, -2.212, -2.466, -4.351])
    b = drive_forward(a, 0.03125, MeanHeading())
    count = SETTINGS.motion_nodes
    nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(count) + 0.5) / count)
    motion = forward_motion(a, 0.03125, nodes, False, MeanHeading())
    ends = select_chart(a, b)
    with pytest.raises(ChartDomainError, match='outside chart'):
        ends.feedback(motion)
    piece = motion_piece(SETTINGS, a, b, 0.03125, False, MeanHeading(), False)
    assert piece.chart.pattern != ends.pattern
    assert np.min(piece.chart.margins(motion)) > 0.0
    assert piece.margin >= 1e-3
    end = piece.chart.psi(piece.trajectory(np.array([1.0])))[0]
    assert np.max(np.abs(end - b)) < 1e-9
