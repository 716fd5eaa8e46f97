"""Tests of the batched segment summaries (segment.unit_summaries, chart.psi_feedback_many)."""

import math

import numpy as np
import pytest

from trailer_planner_ros.core import (Chart, ConfigurationError, Pattern, PatternError, Segment,
                                      plan)
from trailer_planner_ros.core.chart import psi_feedback_many
from trailer_planner_ros.core.quadrature import PolynomialControls, kr_trajectory
from trailer_planner_ros.core.segment import (EFFORT_NODES, EFFORT_PANELS, adaptive_rule,
                                              adaptive_rules, first_round_points,
                                              unit_commands, unit_effort, unit_summaries)


def _segments(n, count, seed):
    """Charts of one pattern at base points on different sheets, short random KR paths."""
    rng = np.random.default_rng(seed)
    pattern = Pattern('tan', tuple(bool(k % 2) for k in range(n)))
    items = []
    for k in range(count):
        theta0 = rng.uniform(-0.5, 0.5) + math.pi * (k % 3)  # sheets of θ0: 0, 1, 2
        hitch = rng.uniform(-0.4, 0.4, n) + np.where(pattern.singular, math.pi / 2, 0.0)
        base = np.concatenate([rng.uniform(-1, 1, 2), [theta0], theta0 + np.cumsum(hitch)])
        chart = Chart(base, pattern)
        controls = PolynomialControls(0.3 * rng.normal(size=4), [0.5 + rng.uniform()])
        items.append((chart, kr_trajectory(pattern.singular, chart.phi(base), controls)))
    return items


@pytest.mark.parametrize('n', [1, 2, 4])
def test_psi_feedback_many_equals_each_chart_on_its_own_sheets(n):
    items = _segments(n, 5, seed=10 + n)
    assert len({chart.sheets for chart, _ in items}) >= 3
    xs = [trajectory(np.linspace(0.0, 1.0, 7 + k)) for k, (_, trajectory) in enumerate(items)]
    together = psi_feedback_many([chart for chart, _ in items], xs)
    for (chart, _), x, values in zip(items, xs, together):
        alone = chart.psi_feedback(x, margins=False)[:4]
        for a, b in zip(values, alone):
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


def test_psi_feedback_many_in_chunks_equals_one_pass(monkeypatch):
    import trailer_planner_ros.core.chart as chart_module
    items = _segments(3, 3, seed=5)
    charts = [chart for chart, _ in items]
    xs = [trajectory(np.linspace(0.0, 1.0, 150)) for _, trajectory in items]
    whole = psi_feedback_many(charts, xs)
    monkeypatch.setattr(chart_module, '_BATCH_VALUES', 1)  # chunks of 64 points
    for a, b in zip(psi_feedback_many(charts, xs), whole):
        for u, v in zip(a, b):
            np.testing.assert_array_equal(u, v)


def test_psi_feedback_many_refuses_mixed_patterns():
    one, other = _segments(2, 1, seed=1)[0][0], Chart([0.0, 0.0, 0.1, 0.2, 0.3], 'tan,R,R')
    with pytest.raises(PatternError, match='one pattern, got tan,R,R, tan,R,S'):
        psi_feedback_many([one, other], [np.zeros((1, 5)), np.zeros((1, 5))])
    assert psi_feedback_many([], []) == []
    with pytest.raises(ConfigurationError, match='one array of KR points per chart, got 1 '
                       'for 2 charts'):
        psi_feedback_many([one, one], [np.zeros((1, 5))])
    with pytest.raises(ConfigurationError,
                       match='one effort and one summary per segment, got 2 and 1 for 1'):
        unit_summaries(_segments(2, 1, seed=6), 1.0, [1.0, 2.0])


def test_an_overflowing_segment_raises_as_on_its_own(monkeypatch):
    # ψ is hard to overflow (its angles come from arctan): count values beyond 1e299 as
    # an overflow here, to follow that path of the batch.
    import trailer_planner_ros.core.chart as chart_module
    finite = chart_module.all_finite
    monkeypatch.setattr(chart_module, 'all_finite',
                        lambda a: finite(a) and not np.any(np.abs(a) > 1e299))
    items = _segments(2, 2, seed=4)
    chart = items[0][0]
    fine, overflow = psi_feedback_many([chart, chart], [np.zeros((2, 5)),
                                                        np.full((2, 5), 1e300)])
    assert fine is not None and overflow is None
    far = (chart, kr_trajectory(chart.pattern.singular, np.full(5, 1e300),
                                PolynomialControls([0.0], [0.0])))
    with pytest.raises(ConfigurationError, match='psi overflows'):
        unit_summaries([items[1], far], 1.0)


@pytest.mark.parametrize('n', [0, 2, 3])
def test_unit_summaries_match_the_effort_and_bound_a_dense_grid(n):
    items = _segments(n, 4, seed=20 + n)
    for length in (1.0, 2.5):
        summaries = unit_summaries(items, length)
        dense = np.linspace(0.0, 1.0, 20001)
        for (chart, trajectory), (peak1, peak2, effort) in zip(items, summaries):
            assert effort == pytest.approx(unit_effort(chart, trajectory, length), rel=1e-12)
            _, v1, v2 = unit_commands(chart, trajectory, dense)
            # The refined peaks are the maxima: no dense sample above them, and within
            # 1e-9 of the dense grid's (which may miss the exact peak by a little).
            assert np.max(np.abs(v1)) <= peak1 * (1 + 1e-12)
            assert np.max(np.abs(length * v2)) <= peak2 * (1 + 1e-12)
            assert peak1 == pytest.approx(np.max(np.abs(v1)), rel=1e-6)
            assert peak2 == pytest.approx(np.max(np.abs(length * v2)), rel=1e-6)
            segment = Segment(chart, trajectory, 0.0, 1.0, length, '', '')
            assert segment.peak_unit_commands() == pytest.approx((peak1, peak2), rel=1e-15)


def test_unit_summaries_keep_known_efforts():
    items = _segments(2, 3, seed=3)
    summaries = unit_summaries(items, 1.0, [math.nan, 123.0, math.nan])
    assert summaries[1][2] == 123.0
    assert summaries[0][2] == pytest.approx(unit_effort(*items[0]), rel=1e-12)


def test_adaptive_rule_with_first_values_calls_nothing_in_the_first_round():
    points = first_round_points(EFFORT_PANELS, EFFORT_NODES)
    calls = []

    def integrand(s):
        calls.append(s.size)
        return np.cos(3.0 * s)

    value = adaptive_rule(integrand, panels=EFFORT_PANELS, nodes=EFFORT_NODES,
                          first_values=np.cos(3.0 * points))[0]
    assert calls == []
    assert value == pytest.approx(math.sin(3.0) / 3.0, rel=1e-13)
    with pytest.raises(ConfigurationError, match=r'first_values must have shape \(768,\)'):
        adaptive_rule(integrand, panels=EFFORT_PANELS, nodes=EFFORT_NODES,
                      first_values=np.zeros(10))


def test_adaptive_rules_in_lockstep_equal_each_rule_alone():
    # Peaks of different sharpness: the integrals need different numbers of rounds.
    widths = [0.3, 1e-2, 1e-3, 1e-4]
    rounds = []

    def peak(width, s):
        return 1.0 / (width ** 2 + (s - 0.37) ** 2)

    def integrands(indices, grids):
        rounds.append(list(indices))
        return [peak(widths[k], grid) for k, grid in zip(indices, grids)]

    together = adaptive_rules(integrands, len(widths), panels=EFFORT_PANELS,
                              nodes=EFFORT_NODES)
    for width, (value, s, w) in zip(widths, together):
        alone = adaptive_rule(lambda x: peak(width, x), panels=EFFORT_PANELS,
                              nodes=EFFORT_NODES)
        assert value == alone[0]
        np.testing.assert_array_equal(s, alone[1])
        exact = (math.atan(0.63 / width) + math.atan(0.37 / width)) / width
        assert value == pytest.approx(exact, rel=1e-8)
    # one call a round for all the integrals still open; the sharpest needs the most
    assert rounds[0] == [0, 1, 2, 3] and rounds[-1] == [3]
    assert len(rounds) == max(sum(k in r for r in rounds) for k in range(4))


def test_candidate_summaries_are_the_summaries_and_isolate_an_overflow(monkeypatch):
    from trailer_planner_ros.core.one_chart import candidate_summaries
    items = _segments(2, 3, seed=4)
    chart = items[0][0]
    # (the ranking evaluates candidates of one chart; these share its pattern)
    candidates = [(trajectory, 'x') for _, trajectory in items]
    alone = [unit_summaries([(chart, trajectory)], 1.3)[0] for trajectory, _ in candidates]
    together = candidate_summaries(chart, candidates, 1.3)
    for got, want in zip(together, alone):
        assert got == pytest.approx(want, rel=1e-13)
    # A path whose psi overflows (stand-in: its evaluation raises as psi would): inf
    # for it, the others unchanged.
    import trailer_planner_ros.core.segment as segment_module
    commands_many = segment_module.unit_commands_many

    def overflowing(members, grids):
        if any(trajectory is candidates[1][0] for _, trajectory in members):
            raise ConfigurationError('KR coordinates too large: psi overflows')
        return commands_many(members, grids)

    monkeypatch.setattr(segment_module, 'unit_commands_many', overflowing)
    mixed = candidate_summaries(chart, candidates, 1.3)
    assert mixed[1] == (math.inf, math.inf, math.inf)
    assert mixed[0] == pytest.approx(alone[0], rel=1e-13)
    assert mixed[2] == pytest.approx(alone[2], rel=1e-13)
    with pytest.raises(ConfigurationError, match='psi overflows'):
        unit_summaries([(chart, trajectory) for trajectory, _ in candidates], 1.3)


def test_unit_summaries_skip_known_summaries_and_refuse_bad_lengths(monkeypatch):
    items = _segments(2, 3, seed=6)
    full = unit_summaries(items, 1.0)
    calls = []
    import trailer_planner_ros.core.segment as segment_module
    commands_many = segment_module.unit_commands_many

    def counted(members, grids):
        calls.append(len(members))
        return commands_many(members, grids)

    monkeypatch.setattr(segment_module, 'unit_commands_many', counted)
    partial = unit_summaries(items, 1.0, known=[(1.0, 2.0, 3.0), None, None])
    monkeypatch.undo()
    assert partial[0] == (1.0, 2.0, 3.0) and partial[1:] == full[1:]
    assert calls and max(calls) <= 2  # the known one is not evaluated
    with pytest.raises(ConfigurationError, match='one effort and one summary per segment'):
        unit_summaries(items, 1.0, known=[None])


def test_a_plans_effort_is_the_sum_of_its_segments():
    result = plan([0.0, 0.0, 0.0, 0.0, 0.0], [0.5, 0.4, 0.3, 0.2, 0.1], mode='minimal',
                  duration=2.0)
    total = sum(unit_effort(seg.chart, seg.trajectory, seg.hitch_length) / seg.duration
                for seg in result.segments)
    assert result.effort == pytest.approx(total, rel=1e-12)
