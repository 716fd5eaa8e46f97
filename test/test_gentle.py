"""Tests of gentle plans: exactness, effort, fallbacks and bounded loops."""

import math

import numpy as np
import pytest

from trailer_planner_ros.core import PlanningTimeout, clock, plan
from trailer_planner_ros.core.gentle import (GentleProblem, gentle_controls, minimise_effort,
                                             neutral_seeds)
from trailer_planner_ros.core.planner import select_chart
from trailer_planner_ros.core.quadrature import endpoint_map, kr_trajectory
from trailer_planner_ros.core.segment import unit_effort
from trailer_planner_ros.core.solver import residual_scale, solve_minimal

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])
FIGURE_2 = ([0.0, 0.0, 0.0, -math.pi / 4, 0.0], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])

#: Effort targets at T = 1: three times an unconstrained optimiser's (unit effort: L = 1, T = 1).
TARGETS = {'figure1': (FIGURE_1, 285.0), 'figure2': (FIGURE_2, 276.0)}


def segment_problem(start, goal):
    """Chart, KR start and goal, and the minimal solutions of a one-chart case."""
    za, zb = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    chart = select_chart(za, zb)
    assert chart is not None
    p, q = chart.phi(za), chart.phi(zb)
    minimal = [s.controls for s in solve_minimal(chart.pattern.singular, p, q)]
    return chart, p, q, minimal


def endpoint_error(chart, p, q, controls) -> float:
    """Return max |x(1) − q| / max(1, |p|, |q|) of controls (exact quadratures)."""
    emap = endpoint_map(chart.pattern.singular, *controls.degrees)
    return float(np.max(np.abs(emap.endpoint(p, controls.u1, controls.u2) - q))
                 / residual_scale(p, q))


def minimal_effort(chart, p, controls) -> float:
    """Adaptive unit effort of minimal controls, as the planner measures segments."""
    return unit_effort(chart, kr_trajectory(chart.pattern.singular, p, controls))


def random_configuration(rng, n, on_locus=None):
    """ξ in [−1, 1]², θ0 in [−1, 1], hitches in [−2, 2] (one at ±π/2 if asked)."""
    hitch = rng.uniform(-2.0, 2.0, n)
    if on_locus is not None:
        hitch[on_locus] = rng.choice([-1.0, 1.0]) * math.pi / 2
    theta0 = rng.uniform(-1.0, 1.0)
    return np.concatenate([rng.uniform(-1.0, 1.0, 2), [theta0], theta0 + np.cumsum(hitch)])


@pytest.fixture(scope='module', params=sorted(TARGETS))
def figure(request):
    (start, goal), target = TARGETS[request.param]
    chart, p, q, minimal = segment_problem(start, goal)
    result = gentle_controls(chart, p, q, minimal)
    return request.param, chart, p, q, minimal, target, result


def test_figure_gentle_is_exact(figure):
    _, chart, p, q, _, _, result = figure
    assert result is not None
    assert endpoint_error(chart, p, q, result.controls) <= 1e-12


def test_figure_gentle_meets_effort_target(figure):
    name, chart, p, _, minimal, target, result = figure
    assert result.effort <= target, name
    # Far below the paper's minimal plan, and the reported effort is the planner's.
    assert result.effort < 0.5 * min(minimal_effort(chart, p, m) for m in minimal)
    trajectory = kr_trajectory(chart.pattern.singular, p, result.controls)
    assert unit_effort(chart, trajectory) == pytest.approx(result.effort, rel=1e-4)


def test_figure_gentle_keeps_a_margin(figure):
    _, _, _, _, _, _, result = figure
    assert result.min_margin >= 0.03


@pytest.mark.parametrize('name', sorted(TARGETS))
def test_plan_in_gentle_mode_meets_target_exactly(name):
    (start, goal), target = TARGETS[name]
    # A generous time limit: the result must not depend on the machine's load.
    result = plan(start, goal, mode='gentle', duration=1.0, time_limit=30.0)
    assert result.effort <= target
    assert result.predicted_final_error <= 1e-9
    assert len(result.segments) == 1


def test_random_cases_exact_and_never_worse_than_minimal():
    rng = np.random.default_rng(20260)
    checked = 0
    for k in range(12):
        n = 1 + k % 3
        locus = int(rng.integers(n)) if k % 4 == 0 else None
        za = random_configuration(rng, n, locus)
        zb = random_configuration(rng, n)
        chart = select_chart(za, zb)
        if chart is None:
            continue
        p, q = chart.phi(za), chart.phi(zb)
        try:
            minimal = [s.controls for s in solve_minimal(chart.pattern.singular, p, q)]
        except Exception:     # abnormal or unreachable: gentle runs without fallbacks
            minimal = []
        result = gentle_controls(chart, p, q, minimal)
        if result is None:
            assert not minimal
            continue
        checked += 1
        assert endpoint_error(chart, p, q, result.controls) <= 1e-12
        for controls in minimal:
            assert result.effort <= minimal_effort(chart, p, controls) * (1 + 1e-6)
    assert checked >= 6


def test_max_iterations_bounds_the_search():
    chart, p, q, minimal = segment_problem(*FIGURE_1)
    result = gentle_controls(chart, p, q, minimal, max_iterations=1)
    assert result is not None and result.iterations <= 1
    assert endpoint_error(chart, p, q, result.controls) <= 1e-12
    assert result.effort <= min(minimal_effort(chart, p, m) for m in minimal) * (1 + 1e-6)


def test_minimise_effort_honours_max_iterations():
    chart, p, q, minimal = segment_problem(*FIGURE_2)
    result = minimise_effort(chart, p, q, minimal[0], u1_degree=9, u2_degree=4,
                             max_iterations=1)
    assert result is not None and result.iterations <= 1
    assert endpoint_error(chart, p, q, result.controls) <= 1e-12


def test_without_steps_or_seeds_the_best_minimal_solution_is_kept():
    chart, p, q, minimal = segment_problem(*FIGURE_1)
    result = gentle_controls(chart, p, q, minimal, max_iterations=0, generic_seeds=0)
    assert result is not None and result.iterations == 0
    best = min(minimal_effort(chart, p, m) for m in minimal)
    assert result.effort == pytest.approx(best, rel=1e-5)
    assert endpoint_error(chart, p, q, result.controls) <= 1e-12


def test_without_steps_seeds_or_minimal_solutions_there_is_no_plan():
    chart, p, q, _ = segment_problem(*FIGURE_2)
    assert gentle_controls(chart, p, q, [], max_iterations=0, generic_seeds=0) is None


def test_an_exhausted_safety_net_stops_the_search(monkeypatch):
    chart, p, q, minimal = segment_problem(*FIGURE_1)
    now = [0.0]
    monkeypatch.setattr(clock, 'wall_time', lambda: now[0])
    with clock.safety_net(1.0):
        now[0] = 2.0
        with pytest.raises(PlanningTimeout, match='gentle optimiser'):
            gentle_controls(chart, p, q, minimal)


def test_without_minimal_solutions_gentle_still_exact():
    chart, p, q, _ = segment_problem(*FIGURE_2)
    result = gentle_controls(chart, p, q, [])
    assert result is not None
    assert endpoint_error(chart, p, q, result.controls) <= 1e-12
    assert result.effort < 995.0      # the paper's minimal plan of Figure 2


def test_seeds_are_deterministic_and_match_the_driven_coordinates():
    chart, p, q, _ = segment_problem(*FIGURE_1)
    flags = chart.pattern.singular
    first = neutral_seeds(flags, p, q, 9, 4)
    second = neutral_seeds(flags, p, q, 9, 4)
    assert all(np.array_equal(a, b) for a, b in zip(first, second))
    problem = GentleProblem(chart, p, q, 9, 4)
    for vector in first:
        residual, _ = problem.endpoint(vector)
        # ∫ u1 and ∫ u2 already reach x_N and the u2-coordinate (x4 in this chart).
        assert abs(residual[-1]) < 1e-12 and abs(residual[3]) < 1e-12


def test_complex_step_derivatives_match_finite_differences():
    chart, p, q, _ = segment_problem(*FIGURE_2)
    problem = GentleProblem(chart, p, q, 9, 4)
    rng = np.random.default_rng(3)
    x = p + 0.3 * rng.normal(size=(5, p.size))
    fb, _, _, limits, dfb, dlimits = problem.chart_values(x, True)
    h = 1e-6
    for j in range(2, p.size):
        shifted = x.copy()
        shifted[:, j] += h
        fb_h, _, _, limits_h = problem.chart_values(shifted)
        assert np.allclose((fb_h - fb) / h, dfb[:, :, j - 2], rtol=1e-4, atol=1e-4)
        assert np.allclose((limits_h - limits) / h, dlimits[:, :, j - 2], rtol=1e-4,
                           atol=1e-4)
