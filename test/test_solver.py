"""Tests of the minimal-plan solver and of the end-point projection (paper §4, §5)."""

from __future__ import annotations

import itertools
import re

import numpy as np
import pytest

from trailer_planner_ros.core.errors import (ConfigurationError, PatternError, PlanningError,
                                             PlanningTimeout, UnreachableError)
from trailer_planner_ros.core.kumpera_ruiz import u2_coordinate
from trailer_planner_ros.core.pattern import Pattern
from trailer_planner_ros.core.quadrature import PolynomialControls, endpoint, kr_trajectory
from trailer_planner_ros.core import solver as solver_module
from trailer_planner_ros.core.solver import (KRSolution, endpoint_residual, iter_meeting_points,
                                             meeting_points, minimal_structure,
                                             project_to_endpoint, residual_scale,
                                             reversed_controls, solve_minimal)

RS = (False, True)


def name(flags):
    """Return the pattern as a string of R and S (test ids)."""
    return ''.join('S' if s else 'R' for s in flags) or 'none'


PATTERNS = [f for n in range(6) for f in itertools.product([False, True], repeat=n)]


def parabola_rhs(q):
    """Right-hand side of the reachability parabola (paper §5, parabola)."""
    q1, _, q3, q4, q5 = q
    return (5 / 63 * q4 * q1 ** 2 + (-3 / 14 * q3 + q4 ** 2 * q5 / 252) * q1
            + 5 / 7 * q3 ** 2 / q4 - q3 * q4 * q5 / 84 + q4 ** 3 * q5 ** 2 / 4032)


def paper_quadratic(q, a2):
    """Left-hand side minus q2 of the paper's quadratic in a2 (p = 0)."""
    q1, q2, q3, q4, q5 = q
    return (q4 ** 3 / 55440 * a2 ** 2
            + (q3 * q4 / 462 - 2 / 693 * q1 * q4 ** 2 + q5 * q4 ** 3 / 11088) * a2
            - 179 / 462 * q1 * q3 + 60 / 77 * q3 ** 2 / q4 + 15 / 77 * q1 ** 2 * q4
            - q3 * q4 * q5 / 154 - q1 * q4 ** 2 * q5 / 308 + q4 ** 3 * q5 ** 2 / 2772 - q2)


def reachable_goal(flags, p, rng, spread=0.5):
    """Return a goal reached from p by random minimal controls (|b0| ≥ 0.5)."""
    n = len(flags)
    b0 = rng.choice([-1.0, 1.0]) * rng.uniform(0.5, 1.5)
    controls = PolynomialControls(spread * rng.normal(size=n + 2), [b0])
    return endpoint(flags, p, controls), controls


# ---------------------------------------------------------------------------
# Paper §5: two trailers from p = 0
# ---------------------------------------------------------------------------

def test_paper_two_trailer_formulas_from_zero():
    """Both roots reproduce the paper's a3, a4, a5 and satisfy its quadratic in a2."""
    rng = np.random.default_rng(11)
    checked = 0
    while checked < 6:
        q = rng.normal(size=5)
        try:
            sols = solve_minimal(RS, np.zeros(5), q)
        except UnreachableError:
            continue
        assert [s.method for s in sols] == ['quadratic-root-0', 'quadratic-root-1']
        q1, q2, q3, q4, q5 = q
        for sol in sols:
            (a2, a3, a4, a5), (a1,) = sol.controls.to_monomial()
            assert a1 == pytest.approx(q4, rel=1e-15)
            k = 1e-9 * max(1.0, abs(a2), abs(a3), abs(a4), abs(a5))
            assert a3 == pytest.approx(-12 * a2 - 360 / q4 ** 2 * q3 + 240 / q4 * q1 + 12 * q5,
                                       abs=k)
            assert a4 == pytest.approx(30 * a2 + 1440 / q4 ** 2 * q3 - 900 / q4 * q1 - 60 * q5,
                                       abs=k)
            assert a5 == pytest.approx(-20 * a2 - 1200 / q4 ** 2 * q3 + 720 / q4 * q1 + 60 * q5,
                                       abs=k)
            # Both roots satisfy the paper's quadratic in a2.
            size = abs(q4) ** 3 * a2 ** 2 / 55440 + abs(q2) + 1.0
            assert abs(paper_quadratic(q, a2)) <= 1e-10 * size
            assert sol.residual <= 1e-12
            np.testing.assert_allclose(endpoint(RS, np.zeros(5), sol.controls), q,
                                       rtol=0, atol=1e-12 * residual_scale(np.zeros(5), q))
        checked += 1


@pytest.mark.parametrize('q4', [0.8, -0.8, 2.0, -1.3])
def test_reachability_parabola(q4):
    """Reachable from 0 iff q2 ≥ RHS for q4 > 0; reversed for q4 < 0 (NOTES.md item 3)."""
    rng = np.random.default_rng(int(abs(q4) * 10))
    for _ in range(4):
        q = rng.normal(size=5)
        q[3] = q4
        rhs = parabola_rhs(q)
        delta = 1e-6 * max(1.0, abs(rhs))
        inside = np.sign(q4)
        q[1] = rhs + inside * delta
        sols = solve_minimal(RS, np.zeros(5), q)
        assert len(sols) == 2 and all(s.residual <= 1e-12 for s in sols)
        q[1] = rhs - inside * delta
        with pytest.raises(UnreachableError, match='discriminant'):
            solve_minimal(RS, np.zeros(5), q)


# ---------------------------------------------------------------------------
# All patterns, n = 0..5
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('flags', PATTERNS, ids=name)
def test_random_goals_every_solution_is_exact(flags):
    """Random p, q: solutions have residual ≤ 1e-12, failures are the documented ones."""
    rng = np.random.default_rng(1000 + 7 * len(flags) + sum(2 ** i for i, s in
                                                            enumerate(flags) if s))
    dim = len(flags) + 3
    for _ in range(2):
        p, q = rng.normal(size=dim), rng.normal(size=dim)
        try:
            sols = solve_minimal(flags, p, q)
        except UnreachableError as exc:
            text = str(exc)
            if text.startswith(('precision', 'the linear end-point equations')):
                # Double-precision floor of violent controls (|u1| ≳ 1e4 |q|).
                assert 'precision' in text or 'rank-deficient' in text
            elif minimal_structure(flags).method == 'quadratic':
                assert 'discriminant' in text
            else:
                assert minimal_structure(flags).method == 'newton'
                assert 'numerical solve failed' in text
            continue
        assert sols
        for sol in sols:
            assert isinstance(sol, KRSolution)
            assert sol.residual <= 1e-12
            assert endpoint_residual(flags, p, q, sol.controls) <= 1e-12
            assert sol.controls.degrees == (len(flags) + 1, 0)
            assert sol.controls.u2[0] == q[u2_coordinate(flags)] - p[u2_coordinate(flags)]


@pytest.mark.parametrize('flags', PATTERNS, ids=name)
def test_reachable_goals_are_solved(flags):
    """Goals reached by random minimal controls are found again."""
    rng = np.random.default_rng(2000 + 7 * len(flags) + sum(2 ** i for i, s in
                                                            enumerate(flags) if s))
    structure = minimal_structure(flags)
    p = rng.normal(size=len(flags) + 3)
    q, truth = reachable_goal(flags, p, rng)
    if structure.method == 'newton':
        # Newton from 16 seeds solves ~98 % of such goals; 64 make this set certain,
        # except at the rounding floor: with numpy 2.4 the n = 5 goal of (R, S, R, S, S)
        # stalls at a relative residual of 4e-10. The solver must then refuse (never
        # return a plan above the 1e-12 tolerance), and only as such a near miss.
        try:
            sols = solve_minimal(flags, p, q, seeds=64, max_solutions=1)
        except UnreachableError as exc:
            best = re.search(r'best relative residual ([0-9.e+-]+) >', str(exc))
            assert flags == (False, True, False, True, True), str(exc)
            assert best and float(best.group(1)) <= 1e-8, str(exc)
            return
    else:
        sols = solve_minimal(flags, p, q)
    assert all(s.residual <= 1e-12 for s in sols)
    traj = kr_trajectory(flags, p, sols[0].controls)
    np.testing.assert_allclose(traj.end, q, rtol=0, atol=2e-12 * residual_scale(p, q))
    found = [np.allclose(s.controls.u1, truth.u1, rtol=1e-6, atol=1e-6) for s in sols]
    if structure.method == 'linear':
        assert [s.method for s in sols] == ['linear'] and found == [True]
    elif structure.method == 'quadratic':
        assert any(found) and len(sols) in (1, 2)
        assert {s.method for s in sols} <= {'quadratic-root-0', 'quadratic-root-1'}
    else:
        assert len(sols) == 1 and sols[0].method.startswith('newton-seed-')
    norms = [np.linalg.norm(s.controls.u1) for s in sols]
    assert norms == sorted(norms)


@pytest.mark.parametrize('flags', [f for f in PATTERNS if len(f) <= 3], ids=name)
def test_abnormal_b0_zero(flags):
    """Raise the abnormal case b0 = 0 when q = p on the u2-coordinate."""
    rng = np.random.default_rng(3)
    dim = len(flags) + 3
    p, q = rng.normal(size=dim), rng.normal(size=dim)
    j = u2_coordinate(flags)
    q[j] = p[j]
    with pytest.raises(UnreachableError, match=rf'abnormal .*b0 = 0.*u2-coordinate x_{j + 1}'):
        solve_minimal(flags, p, q)


def test_method_classification():
    """NOTES.md item 9: one quadratic for two trailers, and for three with a regular car joint."""
    methods = {name(f): minimal_structure(f).method for f in PATTERNS if 2 <= len(f) <= 3}
    assert methods == {
        'RR': 'linear', 'RS': 'quadratic', 'SR': 'linear', 'SS': 'quadratic',
        'RRR': 'linear', 'RSR': 'quadratic', 'SRR': 'linear', 'SSR': 'quadratic',
        'RRS': 'newton', 'RSS': 'newton', 'SRS': 'newton', 'SSS': 'newton'}
    assert all(minimal_structure(f).method == 'linear' for f in PATTERNS if not any(f))


def test_iteration_limits_bound_the_solve_and_the_time_limit_only_aborts_it():
    """max_iterations and seeds bound the numerical solve; time_limit is a safety net."""
    rng = np.random.default_rng(5)
    flags = (True, True, True)
    p = rng.normal(size=6)
    q, _ = reachable_goal(flags, p, rng)
    assert solve_minimal(flags, p, q)              # solvable with the defaults ...
    with pytest.raises(UnreachableError, match='numerical solve failed.*within 1 iterations'):
        solve_minimal(flags, p, q, max_iterations=1)
    with pytest.raises(UnreachableError, match=r'no Newton start of 2/2'):
        solve_minimal(flags, p, q, max_iterations=1, seeds=2)
    # A hopeless goal (no real solution) with a huge budget: the safety net aborts it.
    hopeless = np.random.default_rng(1)
    p5, q5 = hopeless.normal(size=8), hopeless.normal(size=8)
    with pytest.raises(PlanningTimeout, match='minimal solve'):
        solve_minimal((True,) * 5, p5, q5, time_limit=0.05, seeds=10**6, max_iterations=1000)
    with pytest.raises(PlanningTimeout):
        meeting_points((True,) * 5, p5, q5, time_limit=1e-6, attempts=10**6)


def test_bad_inputs():
    """Malformed inputs raise PatternError / ConfigurationError."""
    p, q = np.zeros(5), np.ones(5)
    with pytest.raises(PatternError, match='q has 6 KR coordinates but the pattern has 2 joints'):
        solve_minimal(RS, p, np.ones(6))
    with pytest.raises(ConfigurationError, match=r'p has non-finite entries at indices \[1\]'):
        solve_minimal(RS, [0, np.nan, 0, 0, 0], q)
    with pytest.raises(ConfigurationError, match='one-dimensional'):
        solve_minimal(RS, p, np.ones((5, 1)))
    with pytest.raises(PatternError, match='joint 1 must be a bool'):
        solve_minimal(['S', 'R'], p, q)
    with pytest.raises(ConfigurationError, match='max_iterations must be an integer >= 1'):
        solve_minimal(RS, p, q, max_iterations=0)
    with pytest.raises(ConfigurationError, match='time_limit must be a positive number'):
        solve_minimal(RS, p, q, time_limit=-1.0)
    with pytest.raises(ConfigurationError, match='seeds must be an integer'):
        solve_minimal(RS, p, q, seeds=2.5)
    # Pattern objects are accepted.
    assert solve_minimal(Pattern('tan', (False, False)), p, q)[0].method == 'linear'


# ---------------------------------------------------------------------------
# Projection onto x(1) = q
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('flags', [(), (False, True), (True, True), (True, False, True),
                                   (False, True, True, False), (False,) * 5], ids=name)
def test_project_to_endpoint(flags):
    """Over-parametrised controls are corrected to x(1) = q, minimally."""
    rng = np.random.default_rng(9)
    dim = len(flags) + 3
    p = rng.normal(size=dim)
    truth = PolynomialControls(0.5 * rng.normal(size=dim + 3), [1.0, 0.2, -0.1])
    q = endpoint(flags, p, truth)
    guess = PolynomialControls(truth.u1 + 0.01 * rng.normal(size=truth.u1.size),
                               truth.u2 + 0.01 * rng.normal(size=3))
    fixed = project_to_endpoint(flags, p, q, guess)
    assert fixed.degrees == guess.degrees
    assert endpoint_residual(flags, p, q, fixed) <= 1e-12
    # Minimum-norm correction: close to the guess, and a no-op on a solution.
    assert np.linalg.norm(fixed.vector - guess.vector) <= np.linalg.norm(truth.vector
                                                                         - guess.vector)
    again = project_to_endpoint(flags, p, q, fixed)
    np.testing.assert_array_equal(again.vector, fixed.vector)
    weighted = project_to_endpoint(flags, p, q, guess, weights=np.arange(1.0, guess.size + 1))
    assert endpoint_residual(flags, p, q, weighted) <= 1e-12


@pytest.mark.parametrize('flags', [(False, True), (True, False, True), (False,) * 5], ids=name)
def test_project_to_endpoint_undamped_steps(flags):
    """Plain Gauss–Newton steps first: a close guess converges in a few of them."""
    rng = np.random.default_rng(19)
    dim = len(flags) + 3
    p = rng.normal(size=dim)
    truth = PolynomialControls(0.5 * rng.normal(size=dim + 3), [1.0, 0.2, -0.1])
    q = endpoint(flags, p, truth)
    guess = PolynomialControls(truth.u1 + 1e-4 * rng.normal(size=truth.u1.size),
                               truth.u2 + 1e-4 * rng.normal(size=3))
    # One damped step alone does not get there; six plain ones do, with no damped step.
    with pytest.raises(PlanningError, match='did not converge'):
        project_to_endpoint(flags, p, q, guess, max_iterations=1)
    fixed = project_to_endpoint(flags, p, q, guess, max_iterations=1, undamped_steps=6)
    assert endpoint_residual(flags, p, q, fixed) <= 1e-12
    assert np.linalg.norm(fixed.vector - guess.vector) <= 10.0 * np.linalg.norm(
        truth.vector - guess.vector)
    for bad in (-1, 1.5, True):
        with pytest.raises(ConfigurationError, match='undamped_steps must be an integer'):
            project_to_endpoint(flags, p, q, guess, undamped_steps=bad)


def test_project_to_endpoint_errors():
    """Projection failures and bad arguments are reported."""
    p, q = np.zeros(5), np.array([0.3, 0.2, -0.1, 1.0, 0.4])
    short = PolynomialControls([0.0, 0.0, 0.0], [1.0])
    with pytest.raises(ConfigurationError, match='fewer than the 5 end-point equations'):
        project_to_endpoint(RS, p, q, short)
    guess = PolynomialControls(np.zeros(6), [0.5, 0.1])
    with pytest.raises(ConfigurationError, match='weights must be 8 positive'):
        project_to_endpoint(RS, p, q, guess, weights=np.ones(3))
    with pytest.raises(PlanningError, match='did not converge: relative residual'):
        project_to_endpoint(RS, p, q, guess, max_iterations=1)
    with pytest.raises(ConfigurationError, match='must be a PolynomialControls'):
        project_to_endpoint(RS, p, q, [0.0])
    assert endpoint_residual(RS, p, q, project_to_endpoint(RS, p, q, guess)) <= 1e-12


# ---------------------------------------------------------------------------
# Meeting points: two exact minimal segments
# ---------------------------------------------------------------------------

@pytest.mark.parametrize('flags', [(), (False,), (True,), (False, True), (True, True),
                                   (True, False, True), (False, False, True)], ids=name)
def test_reversed_controls_run_the_path_backwards(flags):
    """u(t) ↦ −u(1 − t) steers x(1) back to x(0) along the same path."""
    rng = np.random.default_rng(40 + len(flags))
    p = rng.normal(size=len(flags) + 3)
    controls = PolynomialControls(rng.normal(size=len(flags) + 2), rng.normal(size=2))
    forward = kr_trajectory(flags, p, controls)
    backward = kr_trajectory(flags, forward.end, reversed_controls(controls))
    np.testing.assert_allclose(backward.end, p, rtol=0, atol=1e-12 * residual_scale(p, p))
    s = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(backward(s), forward(1.0 - s), rtol=0,
                               atol=1e-11 * residual_scale(p, forward.end))


@pytest.mark.parametrize('flags', [(False, True), (True, True), (True, False, True),
                                   (False, False, True), (True, True, True)], ids=name)
def test_meeting_points_reach_what_one_segment_cannot(flags):
    """Beyond the parabola, in the abnormal case, or without real solutions: two exact halves.

    Goals that the one-segment minimal plan refuses are split at a meeting point w;
    both halves are exact minimal controls (residual ≤ 1e-12 from the plain end-point
    map, constant u2 ≠ 0), and the minimal solver finds a solution of the first half
    again. The search is local (Gauss–Newton from a dozen seeds), so it is asked to
    split most refused goals, not all.
    """
    rng = np.random.default_rng(50 + len(flags))
    dim = len(flags) + 3
    refused = split = 0
    for case in range(8):
        p, q = rng.normal(size=dim), rng.normal(size=dim)
        if case == 0:
            q[u2_coordinate(flags)] = p[u2_coordinate(flags)]   # abnormal: b0 = 0
        try:
            solve_minimal(flags, p, q)
            continue
        except UnreachableError as exc:
            assert re.search('abnormal|discriminant|numerical solve failed', str(exc))
        refused += 1
        meetings = meeting_points(flags, p, q, count=2)
        split += bool(meetings)
        for meeting in meetings:
            w = meeting.point
            for a, b, controls in ((p, w, meeting.first), (w, q, meeting.second)):
                assert controls.degrees == (len(flags) + 1, 0) and controls.u2[0] != 0.0
                assert endpoint_residual(flags, a, b, controls) <= 1e-12
            assert meeting.residual <= 1e-12
            half = solve_minimal(flags, p, w, seeds=64, max_solutions=1)
            assert half[0].residual <= 1e-12
    assert refused >= 2 and split >= 0.5 * refused, (split, refused)


def test_meeting_points_errors_and_limits():
    """Bad arguments are named; a tiny iteration budget finds nothing instead of a guess."""
    p, q = np.zeros(5), np.array([0.3, 0.2, -0.1, 1.0, 0.4])
    with pytest.raises(ConfigurationError, match='count'):
        meeting_points(RS, p, q, count=0)
    with pytest.raises(ConfigurationError, match='time_limit'):
        meeting_points(RS, p, q, time_limit=float('nan'))
    with pytest.raises(PatternError, match='q has 4 KR coordinates'):
        meeting_points(RS, p, q[:4])
    assert meeting_points(RS, p, q, max_iterations=1, attempts=2) == []
    distinct = meeting_points(RS, p, q, count=3)
    assert 1 <= len(distinct) <= 3
    for a, b in itertools.combinations(distinct, 2):
        assert np.max(np.abs(a.point - b.point)) > 1e-9


def test_iter_meeting_points_searches_only_as_far_as_it_is_asked(monkeypatch):
    """The lazy search: its arguments checked on the call, each point found when asked for.

    The first point is the list's first point, found with fewer end-point evaluations
    than the whole list; the floating-point error state is the caller's between points.
    """
    p, q = np.zeros(5), np.array([0.3, 0.2, -0.1, 1.0, 0.4])
    with pytest.raises(ConfigurationError, match='count'):
        iter_meeting_points(RS, p, q, count=0)   # raised before any iteration
    with pytest.raises(ConfigurationError, match='time_limit'):
        iter_meeting_points(RS, p, q, time_limit=-1.0)
    calls = [0]
    original = solver_module._levenberg_marquardt

    def counted(*args, **kwargs):
        calls[0] += 1
        return original(*args, **kwargs)

    monkeypatch.setattr(solver_module, '_levenberg_marquardt', counted)
    every = meeting_points(RS, p, q, count=3)
    whole = calls[0]
    assert len(every) >= 2
    calls[0] = 0
    before = np.geterr()
    search = iter_meeting_points(RS, p, q, count=3)
    assert calls[0] == 0
    first = next(search)
    assert np.geterr() == before
    assert 1 <= calls[0] < whole
    np.testing.assert_array_equal(first.point, every[0].point)
    np.testing.assert_array_equal(first.first.vector, every[0].first.vector)
    rest = list(search)
    assert [m.residual for m in rest] == [m.residual for m in every[1:]]
