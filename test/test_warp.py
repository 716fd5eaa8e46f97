"""Tests of the time warps (core.warp) and of warped plans (plan(..., time_warp=...))."""

import math

import numpy as np
import pytest

from trailer_planner_ros.core import (ConfigurationError, Segment, UnreachableError, execute,
                                      plan)
from trailer_planner_ros.core.timing import WARP_LIMIT_MARGIN
from trailer_planner_ros.core.warp import (WARP_TOLERANCE, TimeWarp, euclidean_weight,
                                           fit_warps, limit_weight)

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
FIGURE_2 = ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], FIGURE_1[1])


def _random_warp(seed, knots=12):
    rng = np.random.default_rng(seed)
    s = np.concatenate([[0.0], np.sort(rng.uniform(0.0, 1.0, knots - 2)), [1.0]])
    return TimeWarp.from_weight(s, rng.uniform(0.05, 5.0, knots))


@pytest.mark.parametrize('seed', [0, 1, 2, 3])
def test_warp_is_increasing_onto_unit_interval_with_consistent_rate(seed):
    warp = _random_warp(seed)
    tau = np.linspace(0.0, 1.0, 200001)
    s = warp(tau)
    assert s[0] == 0.0 and s[-1] == pytest.approx(1.0, abs=1e-15)
    assert np.all(np.diff(s) > 0.0)
    # w' is the derivative of w: on each knot interval w' is quadratic, so three-point
    # Gauss–Legendre integrates it exactly, to the increment of w.
    nodes, weights = np.polynomial.legendre.leggauss(3)
    left, width = warp.tau[:-1, None], np.diff(warp.tau)[:, None]
    inner = left + 0.5 * width * (nodes + 1.0)
    integral = np.sum(0.5 * width * weights * warp.rate(inner), axis=1)
    assert integral == pytest.approx(np.diff(warp.s), rel=1e-12, abs=1e-15)
    # Away from the knots, central differences (step 5e-6) agree.
    away = np.min(np.abs(tau[:, None] - warp.tau[None, :]), axis=1) > 1e-5
    central = np.gradient(s, tau)
    assert np.max(np.abs(central - warp.rate(tau))[away]) < 1e-6 * np.max(warp.rate(tau))
    # The one-point path and the inverse agree with the vectorized map.
    for value in np.linspace(0.0, 1.0, 37):
        point, rate = warp.at(value)
        assert point == pytest.approx(float(warp(np.array(value))), abs=1e-15)
        assert rate == pytest.approx(float(warp.rate(np.array(value))), rel=1e-13)
        assert warp.inverse(point) == pytest.approx(value, abs=1e-13)
    for knot, value in zip(warp.tau, warp.s):
        assert warp.inverse(value) == pytest.approx(knot, abs=1e-14)
    assert warp.inverse(0.0) == 0.0 and warp.inverse(1.0) == pytest.approx(1.0, abs=1e-15)


def test_warp_from_weight_paces_inversely_to_the_weight():
    s = np.linspace(0.0, 1.0, 5)
    g = np.array([1.0, 2.0, 4.0, 2.0, 1.0])
    warp = TimeWarp.from_weight(s, g)
    total = float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(s)))
    assert warp.slope == pytest.approx(total / g)
    assert warp.tau[2] == pytest.approx(0.5)  # symmetric weight: halfway in both


@pytest.mark.parametrize('tau, s, slope, match', [
    ([0.0, 1.0], [0.0, 1.0, 2.0], [1.0, 1.0], 'at least two knots'),
    ([0.0, 0.6, 0.5, 1.0], [0.0, 0.2, 0.4, 1.0], [1.0] * 4, 'tau must increase strictly'),
    ([0.1, 1.0], [0.0, 1.0], [1.0, 1.0], 'tau must increase strictly from 0 to 1'),
    ([0.0, 1.0], [0.0, 1.0], [3.0, 3.0], r"keep w' > 0 inside every interval"),
    ([0.0, 1.0], [0.0, 0.9], [1.0, 1.0], 's must increase strictly from 0 to 1'),
    ([0.0, 1.0], [0.0, 1.0], [1.0, -1.0], r'slopes must be > 0'),
    ([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], [1.0, 0.0, 1.0], r'slopes must be > 0 \(or 0 at the'),
    ([0.0, 1.0], [0.0, 1.0], [5.0, 1.0], r"keep w' > 0 inside every interval"),
    ([0.0, 1.0], [0.0, float('nan')], [1.0, 1.0], 's must be finite'),
    ([[0.0, 1.0]], [0.0, 1.0], [1.0, 1.0], 'tau must be one-dimensional'),
])
def test_warp_rejects_bad_knots(tau, s, slope, match):
    with pytest.raises(ConfigurationError, match=match):
        TimeWarp(tau, s, slope)


def _peaked(indices, grids):
    """Return unit commands with a peak of width 0.01 at s = 0.3 (ṽ2 changes sign)."""
    return [(1.0 + 40.0 * np.exp(-((s - 0.3) / 0.01) ** 2) + 3.0 * s, np.cos(7.0 * s))
            for _, s in zip(indices, grids)]


def test_fit_warps_gives_constant_speed_and_the_least_effort_of_the_path():
    fit, = fit_warps(_peaked, 1, euclidean_weight)
    tau = np.linspace(0.0, 1.0, 400001)
    v1, v2 = _peaked([0], [fit.warp(tau)])[0]
    rate = fit.warp.rate(tau)
    speed = np.hypot(v1, v2) * rate
    # Constant speed to the fit's tolerance (within ± WARP_TOLERANCE of the knots' value,
    # of which the level is the largest found), and above the level by less than the
    # planner's margin for the limits (between the fit's points).
    assert np.max(speed) <= fit.level * (1.0 + WARP_LIMIT_MARGIN)
    assert np.min(speed) >= fit.level * (1.0 - 2.0 * WARP_TOLERANCE)
    # Effort (∫|ṽ| ds)² by Cauchy–Schwarz, against ∫|ṽ|² ds without the warp.
    s = np.linspace(0.0, 1.0, 400001)
    u1, u2 = _peaked([0], [s])[0]
    least = np.trapezoid(np.hypot(u1, u2), s) ** 2
    assert fit.effort == pytest.approx(np.trapezoid(speed ** 2, tau), rel=2e-4)
    assert least <= fit.effort <= least * (1.0 + 2e-4)
    assert fit.effort < 0.5 * np.trapezoid(u1 ** 2 + u2 ** 2, s)
    assert fit.seen_v1 == pytest.approx(np.max(np.abs(u1)), rel=1e-3)


def test_fit_warps_with_limits_reaches_one_limit_everywhere():
    speed, yaw = 0.5, 2.0
    fit, = fit_warps(_peaked, 1, limit_weight(speed, yaw))
    tau = np.linspace(0.0, 1.0, 400001)
    v1, v2 = _peaked([0], [fit.warp(tau)])[0]
    rate = fit.warp.rate(tau) / fit.level  # timed to the duration fit.level
    usage = np.maximum(np.abs(v1) * rate / yaw, np.abs(v2) * rate / speed)
    assert np.max(usage) <= 1.0 + WARP_LIMIT_MARGIN
    assert np.min(usage) > 1.0 - 2.0 * WARP_TOLERANCE


@pytest.mark.parametrize('commands, match', [
    ((np.nan, 1.0), 'not finite'),
    ((0.0, 0.0), 'zero wherever evaluated'),
])
def test_fit_warps_rejects_commands_it_cannot_time(commands, match):
    def evaluate(indices, grids):
        return [(np.full(s.shape, commands[0]), np.full(s.shape, commands[1])) for s in grids]

    with pytest.raises(ConfigurationError, match=match):
        fit_warps(evaluate, 1, euclidean_weight)


@pytest.fixture(scope='module')
def figure_plans():
    """Figure 1 and 2 in the gentle mode at T = 1 s, with and without the warp."""
    return {name: (plan(*case, duration=1.0), plan(*case, duration=1.0, time_warp=False))
            for name, case in (('figure1', FIGURE_1), ('figure2', FIGURE_2))}


@pytest.mark.parametrize('name', ['figure1', 'figure2'])
def test_warped_gentle_plan_drives_the_same_path_at_constant_speed(figure_plans, name):
    warped, plain = figure_plans[name]
    assert all(seg.warp is not None for seg in warped.segments)
    assert all(seg.warp is None for seg in plain.segments)
    # The same path: the configuration at the same path parameter s.
    for a, b in zip(warped.segments, plain.segments):
        tau = np.linspace(0.0, 1.0, 101)
        s = a.warp(tau)
        assert np.max(np.abs(a.configuration(a.t_start + tau * a.duration)
                             - b.configuration(b.t_start + s * b.duration))) < 1e-12
    samples = warped.sample(2000)
    speed = np.hypot(samples.v1, samples.v2)
    # Constant speed but where the path nearly stops (the floor of the warp's weight,
    # WARP_FLOOR of its mean, slows the pace there).
    constant = np.abs(speed / np.median(speed) - 1.0) < 1.2 * WARP_TOLERANCE
    assert np.mean(constant) > 0.85
    assert np.max(speed) < (1.0 + 1.2 * WARP_TOLERANCE) * np.median(speed)
    # Less effort, close to the least effort of the path, (∫|v| dt)² / T: above it by
    # what the floor of the weight costs where the path nearly stops (about 1 %).
    assert warped.effort < 0.8 * plain.effort
    reference = plain.sample(20000)
    least = np.trapezoid(np.hypot(reference.v1, reference.v2), reference.t) ** 2
    assert least <= warped.effort * (1 + 1e-6) and warped.effort <= least * (1 + 2e-2)
    assert warped.effort == pytest.approx(np.trapezoid(speed ** 2, samples.t), rel=1e-4)
    assert warped.effort == pytest.approx(sum(seg.effort() for seg in warped.segments),
                                          rel=1e-12)


@pytest.mark.parametrize('name', ['figure1', 'figure2'])
def test_warped_plan_reaches_the_goal_in_closed_loop(figure_plans, name):
    warped, _ = figure_plans[name]
    result = execute(warped, rtol=1e-12, atol=1e-12)
    error = np.abs(result.zeta[-1] - np.asarray(FIGURE_1[1]))
    assert np.max(error) <= 1e-8


def test_warped_crossings_are_on_the_locus():
    result = plan(*FIGURE_2, duration=1.0)
    assert result.singular_crossings
    for crossing in result.singular_crossings:
        zeta = result.configuration(crossing.t)
        joint = crossing.joint
        assert abs(math.cos(zeta[2 + joint] - zeta[1 + joint])) < 1e-10


def _peaks(result, points=20001):
    """Largest |v1| and |v2| on a fine grid of the plan's time."""
    v1, v2 = result.commands(np.linspace(0.0, result.duration, points))
    return float(np.max(np.abs(v1))), float(np.max(np.abs(v2)))


def test_warp_with_limits_is_shorter_and_within_them():
    warped = plan(*FIGURE_1, max_speed=1.0, max_yaw_rate=1.0)
    plain = plan(*FIGURE_1, max_speed=1.0, max_yaw_rate=1.0, time_warp=False)
    assert warped.duration < 0.9 * plain.duration
    assert max(_peaks(warped)) <= 1.0 + 1e-9
    samples = warped.sample(200)
    # One limit or the other is reached nearly everywhere.
    usage = np.maximum(np.abs(samples.v1), np.abs(samples.v2))
    assert np.median(usage) > 0.97


def test_warp_with_duration_and_limits():
    # Loose limits: the least-effort pace (constant speed), within them.
    loose = plan(*FIGURE_1, duration=30.0, max_speed=1.0, max_yaw_rate=1.0)
    least = plan(*FIGURE_1, duration=30.0)
    assert loose.duration == pytest.approx(30.0)
    assert loose.effort == pytest.approx(least.effort, rel=1e-12)
    assert max(_peaks(loose)) <= 1.0
    # Just above the shortest duration the least-effort pace breaks a limit: the fastest
    # pace, stretched to the duration.
    shortest = plan(*FIGURE_1, max_speed=1.0, max_yaw_rate=1.0).duration
    tight = plan(*FIGURE_1, duration=1.05 * shortest, max_speed=1.0, max_yaw_rate=1.0)
    assert tight.duration == pytest.approx(1.05 * shortest, rel=1e-12)
    assert max(_peaks(tight)) <= 1.0 / 1.05 + 1e-9
    assert tight.effort > plan(*FIGURE_1, duration=1.05 * shortest).effort
    with pytest.raises(UnreachableError, match=r'too short for the velocity limits; it needs '
                                               rf'at least {shortest:.6g} s'):
        plan(*FIGURE_1, duration=0.9 * shortest, max_speed=1.0, max_yaw_rate=1.0)


@pytest.mark.parametrize('limit', ['max_speed', 'max_yaw_rate'])
def test_warp_with_duration_and_one_limit(limit):
    # One limit of 0.3: the other is not limited (no stand-in value for it).
    result = plan(*FIGURE_1, duration=40.0, **{limit: 0.3})
    v1_peak, v2_peak = _peaks(result)
    assert (v2_peak if limit == 'max_speed' else v1_peak) <= 0.3 + 1e-9
    assert result.duration == pytest.approx(40.0)


def test_a_fit_that_missed_a_peak_leaves_the_segment_unwarped(monkeypatch):
    # Stand-in: fits that never came near the summary's peaks.
    import dataclasses
    import trailer_planner_ros.core.timing as timing_module
    fit_warps_real = timing_module.fit_warps

    def blind(evaluate, count, weight):
        return [dataclasses.replace(fit, seen_v1=0.0) for fit in
                fit_warps_real(evaluate, count, weight)]

    monkeypatch.setattr(timing_module, 'fit_warps', blind)
    result = plan(*FIGURE_1, duration=1.0)
    assert all(seg.warp is None for seg in result.segments)
    assert result.effort == pytest.approx(plan(*FIGURE_1, duration=1.0,
                                               time_warp=False).effort, rel=1e-9)


def test_warped_feedback_at_the_planned_configuration_is_the_open_loop_command(figure_plans):
    warped, _ = figure_plans['figure2']
    for t in np.linspace(0.01, 0.99, 7) * warped.duration:
        v1, v2 = warped.feedback_commands(float(t), warped.configuration(float(t)))
        w1, w2 = warped.commands(np.array([t]))
        assert v1 == pytest.approx(float(w1[0]), rel=1e-8, abs=1e-10)
        assert v2 == pytest.approx(float(w2[0]), rel=1e-8, abs=1e-10)


def test_minimal_mode_keeps_the_paper_pace_unless_asked():
    assert all(seg.warp is None for seg in plan(*FIGURE_1, mode='minimal',
                                                duration=1.0).segments)
    warped = plan(*FIGURE_1, mode='minimal', duration=1.0, time_warp=True)
    plain = plan(*FIGURE_1, mode='minimal', duration=1.0)
    assert warped.effort < 0.2 * plain.effort
    with pytest.raises(ConfigurationError, match='time_warp must be True, False or None'):
        plan(*FIGURE_1, duration=1.0, time_warp='yes')


def test_segment_rejects_a_warp_of_the_wrong_type(figure_plans):
    seg = figure_plans['figure1'][0].segments[0]
    with pytest.raises(ConfigurationError, match="warp must be a TimeWarp or None, got list"):
        Segment(seg.chart, seg.trajectory, 0.0, 1.0, 1.0, 'r', 'm', (0.0, 0.0), [0.0, 1.0])


def test_plan_summary_carries_the_warp(figure_plans):
    summary = figure_plans['figure1'][0].to_dict()
    warp = summary['segments'][0]['time_warp']
    assert warp['tau'][0] == 0.0 and warp['tau'][-1] == 1.0
    assert len(warp['tau']) == len(warp['s']) == len(warp['slope']) >= 2
    assert figure_plans['figure1'][1].to_dict()['segments'][0]['time_warp'] is None


def test_warped_effort_times_duration_does_not_depend_on_the_duration():
    # (Σ_i √E_i)² / T for least-effort warps: effort × T is the same at any T.
    short, long_ = (plan(*FIGURE_1, duration=d) for d in (0.25, 4.0))
    assert short.effort * 0.25 == pytest.approx(long_.effort * 4.0, rel=1e-9)


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('fraction', [0.005, 0.02, 0.2])
def test_ramped_warp_starts_and_ends_at_rest_on_the_same_path(seed, fraction):
    warp = _random_warp(seed)
    ramped, factor = warp.ramped(fraction)
    assert ramped.slope[0] == 0.0 and ramped.slope[-1] == 0.0
    assert ramped.rate(np.array([0.0, 1.0])) == pytest.approx([0.0, 0.0], abs=1e-14)
    tau = np.linspace(0.0, 1.0, 20001)
    s = ramped(tau)
    assert np.all(np.diff(s) > 0.0) and s[0] == 0.0
    assert s[-1] == pytest.approx(1.0, abs=1e-15)
    assert factor > 1.0
    # Each ramp replaces the stretch of path the original warp covers in
    # fraction / (2 (1 - fraction)) of its time (about ``fraction`` of the new time at a
    # constant pace), at each end.
    cut = fraction / (2.0 * (1.0 - fraction))
    assert warp.inverse(float(ramped.s[1])) == pytest.approx(cut, rel=1e-12)
    assert warp.inverse(float(ramped.s[-2])) == pytest.approx(1.0 - cut, rel=1e-12)
    # Between the ramps it is the original warp, shifted in time, at D times the pace.
    inner = tau[(tau > ramped.tau[1]) & (tau < ramped.tau[-2])]
    original = warp.inverse(float(ramped(np.array(inner[0]))))
    shifted = original + (inner - inner[0]) * factor
    assert ramped(inner) == pytest.approx(warp(shifted), abs=1e-12)
    assert ramped.rate(inner) == pytest.approx(factor * warp.rate(shifted), rel=1e-9)
    # On the ramps the pace rises linearly, below D times the original pace at the cut.
    first = tau[tau <= ramped.tau[1]]
    assert np.all(np.diff(ramped.rate(first)) > 0.0)
    assert ramped.rate(first) == pytest.approx(ramped.slope[1] * first / ramped.tau[1],
                                               rel=1e-9, abs=1e-12)
    # The inverse works where the pace is zero.
    assert ramped.inverse(1e-6) == pytest.approx(math.sqrt(2e-6 * ramped.tau[1]
                                                           / ramped.slope[1]), rel=1e-6)


def test_ramp_fraction_is_validated():
    with pytest.raises(ConfigurationError, match=r'ramp fraction must be in \(0, 0.25\)'):
        _random_warp(0).ramped(0.3)


def test_ramp_raises_the_effort_of_a_constant_pace_as_its_formula_says():
    identity = TimeWarp([0.0, 1.0], [0.0, 1.0], [1.0, 1.0])
    for r in (0.01, 0.02, 0.1):
        ramped, factor = identity.ramped(r)
        share = ramped.tau[1]
        nodes, weights = np.polynomial.legendre.leggauss(4)
        left, width = ramped.tau[:-1, None], np.diff(ramped.tau)[:, None]
        effort = float(np.sum(0.5 * width * weights * ramped.rate(
            left + 0.5 * width * (nodes + 1.0)) ** 2))
        assert effort == pytest.approx((1 - 4 * share / 3) / (1 - share) ** 2, rel=1e-12)
        assert factor == pytest.approx(1.0 / (1.0 - share), rel=1e-12)
