"""Hostile input for the ROS-free core: every entry point, seeded property tests.

Every call below gets arbitrary floats (NaN, ±inf, 1e308, denormals), wrong shapes and
types (0-d, 2-d, empty, strings, None, ragged lists), absurd trailer counts, bad
durations, rates, hitch lengths, patterns and modes. The contract checked is the same
everywhere:

* the call returns a valid result, or raises a :class:`TrailerPlannerError` subclass
  (the ``ValueError`` family) with a message — never ``TypeError``,
  ``ZeroDivisionError``, ``LinAlgError``, ``FloatingPointError``, ``RecursionError``,
  ``OverflowError``, ``MemoryError`` or a floating-point warning (warnings are errors
  in this module, see ``pytestmark``);
* it returns quickly: absurd sizes are rejected up front (``MAX_TRAILERS``,
  ``MAX_DEGREE``, ``MAX_SAMPLES``), every solver loop is bounded by iterations and
  wall time, every integration by ``MAX_EVALUATIONS`` right-hand-side evaluations.

Valid but extreme inputs (positions 1e6 m, angles 1e6 rad) must plan exactly — the end
configuration is checked against the goal mod 2π — or raise a documented error.

Hypothesis is derandomized and has no example database, so CI runs the same examples
every time.
"""

from __future__ import annotations

import math
import time
from unittest import mock

from hypothesis import HealthCheck, event, given, settings, strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
import pytest

from trailer_planner_ros.core import (Chart, ConfigurationError, Pattern, PatternError,
                                      PlanningTimeout, TrailerPlannerError, UnreachableError,
                                      execute, plan,
                                      simulate, simulate_commands, universal_configuration,
                                      validate_configuration, vector_fields, velocity)
from trailer_planner_ros.core import model
from trailer_planner_ros.core.chart import chart_functions
from trailer_planner_ros.core.kumpera_ruiz import (endpoint_u1_degrees, kappa2_factors,
                                                   kr_fields, kr_velocity, normalize_singular,
                                                   time_degrees, u2_coordinate)
from trailer_planner_ros.core.pattern import MAX_MAGNITUDE, MAX_TRAILERS
from trailer_planner_ros.core.plan import Plan
from trailer_planner_ros.core.quadrature import (MAX_DEGREE, PolynomialControls, endpoint,
                                                 endpoint_jacobian, endpoint_map, kr_trajectory,
                                                 trajectory_jacobian)
from trailer_planner_ros.core.segment import Segment
from trailer_planner_ros.core.solver import (endpoint_residual, minimal_structure,
                                             project_to_endpoint, solve_minimal)

pytestmark = [pytest.mark.filterwarnings('error')]

#: Deterministic hypothesis settings: derandomized, no database, no deadline.
FAST = settings(derandomize=True, database=None, deadline=None, max_examples=300,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.filter_too_much])
SLOW = settings(FAST, max_examples=60)

FIGURE_1 = ([0.0, 0.0, 0.0, 0.0, math.pi / 4], [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4])


# -- the contract ---------------------------------------------------------------------------
def outcome(function, *args, limit: float = 5.0, **kwargs):
    """Call ``function``; return its value or the documented error it raised.

    Anything but a :class:`TrailerPlannerError` with a message propagates and fails the
    test (hypothesis then prints the input); so does a call slower than ``limit`` s.
    """
    started = time.perf_counter()
    try:
        value = function(*args, **kwargs)
    except TrailerPlannerError as exc:
        assert isinstance(exc, ValueError)
        assert str(exc).strip(), f'{type(exc).__name__} raised without a message'
        value = exc
    elapsed = time.perf_counter() - started
    assert elapsed < limit, f'{getattr(function, "__name__", function)} took {elapsed:.2f} s'
    return value


def failed(value) -> bool:
    """Whether :func:`outcome` returned a documented error."""
    return isinstance(value, TrailerPlannerError)


def wrap(angle):
    """Reduce angles to [−π, π)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


# -- strategies -----------------------------------------------------------------------------
SPECIAL = [0.0, -0.0, 1.0, -1.0, math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324,
           -5e-324, 2.2250738585072014e-308, 1e-310, 1e6, -1e6, 1e12, 1e13, -1e15, 2.0 ** 53,
           math.pi / 2, -math.pi / 2, math.pi, 1e-300, 1e300]
floats = st.one_of(st.sampled_from(SPECIAL), st.floats(allow_nan=True, allow_infinity=True),
                   st.floats(-10.0, 10.0))
junk = st.one_of(
    st.none(), st.booleans(), st.text(max_size=3), st.binary(max_size=2),
    st.lists(st.text(max_size=2), min_size=1, max_size=4),
    st.just([[1.0, 2.0], [3.0]]), st.just([1.0, None, 2.0]), st.just({'x': 1.0}),
    st.just(object()), st.complex_numbers(max_magnitude=10.0),
    st.lists(st.complex_numbers(max_magnitude=10.0), min_size=3, max_size=5),
    st.just(np.zeros(0)), st.just(np.zeros((2, 0))), st.just(np.float64(1.0)),
    st.just(np.array(['1', '2', '3'])), st.just(np.arange(5, dtype=np.int64)),
)
scalars = st.one_of(floats, junk, st.integers(-10**20, 10**20))


def arrays(max_side: int = 6, max_dims: int = 2):
    """Float arrays of any small shape (0-d, 1-d, 2-d, empty) with hostile entries."""
    return hnp.arrays(np.float64, hnp.array_shapes(min_dims=0, max_dims=max_dims, min_side=0,
                                                   max_side=max_side), elements=floats)


def configurations(n: int):
    """Draw configurations of n trailers with hostile entries (NaN, inf, huge, tiny)."""
    return st.lists(floats, min_size=n + 3, max_size=n + 3)


anything = st.one_of(arrays(), junk, st.lists(floats, max_size=8), scalars)


def weighted(usual, *others, share: int = 4):
    """``usual`` ``share`` times out of ``share + 2``, else one of ``others``.

    (``st.one_of`` flattens nested ``one_of``'s, which would drown ``usual``.)
    """
    return st.integers(0, share + 1).flatmap(
        lambda k: usual if k < share else st.one_of(*others))


flags = st.lists(st.booleans(), max_size=3).map(tuple)
trailer_counts = st.one_of(st.integers(-3, MAX_TRAILERS + 3), st.sampled_from(
    [10**6, -10**6, 10**18, 2.0, 1.5, math.nan, '2', None, True]))


# -- pattern.py -----------------------------------------------------------------------------
@pytest.mark.timeout(60)
@FAST
@given(zeta=anything, trailers=trailer_counts)
def test_validate_configuration(zeta, trailers):
    value = outcome(validate_configuration, zeta, trailers)
    if not failed(value):
        assert value.dtype == np.float64 and value.ndim == 1 and 3 <= value.size
        assert value.size <= MAX_TRAILERS + 3
        assert np.all(np.isfinite(value)) and np.all(np.abs(value) <= MAX_MAGNITUDE)
        if trailers is not None:
            assert value.size == trailers + 3


@pytest.mark.timeout(60)
@FAST
@given(branch=st.one_of(st.sampled_from(['tan', 'cot', 'sin', '', 'TAN']), junk),
       singular=st.one_of(flags, st.lists(st.booleans(), max_size=3), st.tuples(scalars),
                          junk),
       text=st.one_of(st.text(alphabet='tancoRS, x', max_size=12), junk),
       trailers=trailer_counts,
       zeta=anything, tolerance=scalars)
def test_pattern_constructors(branch, singular, text, trailers, zeta, tolerance):
    made = outcome(Pattern, branch, singular)
    if not failed(made):
        assert made.branch in ('tan', 'cot') and all(type(f) is bool for f in made.singular)
        assert Pattern.parse(str(made)) == made
    parsed = outcome(Pattern.parse, text, trailers if isinstance(trailers, int) else None)
    if not failed(parsed):
        assert parsed.trailers <= MAX_TRAILERS
    outcome(Pattern.at, zeta, tolerance)


@pytest.mark.timeout(60)
def test_absurd_trailer_counts_are_rejected_quickly():
    """Refuse n above MAX_TRAILERS (up to 10^6) up front, in every entry point."""
    for n in (MAX_TRAILERS + 1, 10**6):
        zeta = np.zeros(n + 3)
        many = (False,) * n
        controls = PolynomialControls([1.0], [1.0])
        calls = [
            (validate_configuration, (zeta,), {}),
            (validate_configuration, ([0.0] * 3, n), {}),
            (Pattern, ('tan', many), {}),
            (Pattern.parse, ('tan' + ',R' * n,), {}),
            (Pattern.at, (zeta,), {}),
            (Chart, (zeta,), {}),
            (universal_configuration, (many, zeta), {}),
            (vector_fields, (zeta,), {}),
            (velocity, (zeta, 0.0, 1.0), {}),
            (simulate, (zeta, lambda t, z: (0.0, 1.0), 1.0), {}),
            (simulate_commands, (zeta, [0.0, 1.0], [0.0], [1.0]), {}),
            (plan, (zeta, zeta + 1.0), {'duration': 1.0}),
            (plan, ([0.0] * 3, [1.0] * 3), {'trailers': n, 'duration': 1.0}),
            (normalize_singular, (many,), {}),
            (kr_fields, (many, zeta), {}),
            (kr_trajectory, (many, zeta, controls), {}),
            (endpoint, (many, zeta, controls), {}),
            (solve_minimal, (many, zeta, zeta + 1.0), {}),
            (project_to_endpoint, (many, zeta, zeta + 1.0, controls), {}),
            (minimal_structure, (many,), {}),
        ]
        for function, args, kwargs in calls:
            value = outcome(function, *args, limit=0.5, **kwargs)
            assert isinstance(value, (ConfigurationError, PatternError)), function
            assert str(MAX_TRAILERS) in str(value) or 'entries' in str(value), str(value)
    # The largest supported n is accepted where that is cheap.
    assert Pattern('tan', (True,) * MAX_TRAILERS).trailers == MAX_TRAILERS
    assert validate_configuration(np.zeros(MAX_TRAILERS + 3), MAX_TRAILERS).size == 11


# -- chart.py -------------------------------------------------------------------------------
CHARTS = [Chart([0.0, 0.0, 0.1]), Chart([1.0, 2.0, 0.1, 0.4], 'tan,R'),
          Chart([0.0, 0.0, 2.0, 2.0 + math.pi / 2, 0.3], 'cot,S,R'),
          Chart([0.0, 0.0, 0.0, 0.2, 0.2 + math.pi / 2, 0.1], 'tan,R,S,R')]


@pytest.mark.timeout(60)
@FAST
@given(base=st.one_of(st.integers(0, 3).flatmap(configurations), anything),
       pattern=st.one_of(st.none(), st.text(alphabet='tancoRS,x', max_size=10),
                         st.builds(Pattern, st.sampled_from(['tan', 'cot']), flags), junk))
def test_chart_construction(base, pattern):
    if isinstance(pattern, Pattern) and pattern.trailers > 3:
        return
    chart = outcome(Chart, base, pattern)
    if not failed(chart):
        assert chart.contains(chart.base)
        assert np.all(np.isfinite(chart.phi(chart.base)))


@pytest.mark.timeout(60)
@FAST
@given(index=st.integers(0, len(CHARTS) - 1), data=st.data())
def test_chart_methods(index, data):
    chart = CHARTS[index]
    n = chart.trailers
    good = st.lists(st.floats(-4.0, 4.0), min_size=n + 3, max_size=n + 3)
    batch = hnp.arrays(np.float64, st.tuples(st.integers(0, 3), st.just(n + 3)),
                       elements=floats)
    zeta = data.draw(weighted(st.one_of(good, batch), configurations(n), anything, share=2),
                     label='zeta')
    check = data.draw(st.booleans(), label='check')
    for method in ('margins', 'min_margin', 'contains', 'psi', 'kappa',
                   'jacobian_and_feedback_gradient', 'feedback_gradient'):
        value = outcome(getattr(chart, method), zeta)
        if method == 'psi' and not failed(value):
            assert value.shape == np.shape(zeta)
    for method in ('phi', 'feedback', 'phi_and_feedback', 'inverse_feedback', 'jacobian'):
        outcome(getattr(chart, method), zeta, check=check)
    control = weighted(st.floats(-3.0, 3.0), floats, arrays(3, 1), junk, share=2)
    u1, u2 = data.draw(st.tuples(control, control), label='u')
    value = outcome(chart.commands, zeta, u1, u2, check=check)
    if not failed(value) and check:
        assert all(np.all(np.isfinite(v)) for v in value)


@pytest.mark.timeout(60)
@FAST
@given(singular=st.one_of(flags, junk, st.lists(scalars, max_size=3)), y=anything)
def test_universal_configuration(singular, y):
    p = outcome(universal_configuration, singular, y)
    if not failed(p):
        assert np.all(np.isfinite(p))
        if np.max(np.abs(y)) <= 100.0:     # moderate KR points: check φ(p) = y
            chart = Chart(p, Pattern('tan', tuple(singular)))
            assert np.allclose(chart.phi(p), y, rtol=1e-6, atol=1e-6)


# -- model.py -------------------------------------------------------------------------------
@pytest.mark.timeout(60)
@FAST
@given(zeta=st.one_of(anything, arrays(12, 2)), v1=st.one_of(floats, arrays(3, 1), junk),
       v2=st.one_of(floats, arrays(3, 1), junk), length=scalars)
def test_vector_fields_and_velocity(zeta, v1, v2, length):
    fields = outcome(vector_fields, zeta, length)
    if not failed(fields):
        assert all(np.all(np.isfinite(f)) for f in fields)
    speed = outcome(velocity, zeta, v1, v2, length)
    if not failed(speed):
        assert np.all(np.isfinite(speed))


CONTROLS = st.one_of(
    st.tuples(floats, floats).map(lambda c: (lambda t, z: c)),
    st.sampled_from([lambda t, z: None, lambda t, z: (1.0,), lambda t, z: 'ab',
                     lambda t, z: (np.ones(2), 1.0), lambda t, z: (1.0, 1.0, 1.0),
                     lambda t, z: (math.sin(1e3 * t), 1e3 * math.cos(t))]),
    junk)


@pytest.mark.timeout(60)
@SLOW
@given(zeta0=weighted(st.lists(st.floats(-3.0, 3.0), min_size=4, max_size=4),
                      configurations(1), anything), control=CONTROLS,
       duration=scalars, length=scalars, rtol=st.one_of(st.sampled_from([1e-8, 1e-16]), floats),
       samples=st.one_of(st.integers(-3, 50), st.sampled_from([10**9, 2.5, 'x', None])),
       max_step=st.one_of(st.just(math.inf), floats))
def test_simulate(zeta0, control, duration, length, rtol, samples, max_step):
    with mock.patch.object(model, 'MAX_EVALUATIONS', 3000):
        trajectory = outcome(simulate, zeta0, control, duration, length, rtol, 1e-8, samples,
                             max_step)
    if not failed(trajectory):
        assert np.all(np.isfinite(trajectory.zeta)) and trajectory.t[-1] == float(duration)


@pytest.mark.timeout(60)
@SLOW
@given(zeta0=weighted(st.lists(st.floats(-3.0, 3.0), min_size=5, max_size=5),
                      configurations(2), anything),
       times=weighted(st.just([0.0, 0.5, 1.25, 2.0]), st.lists(floats, max_size=4), anything,
                      share=2),
       v1=weighted(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
                   st.lists(floats, max_size=3), anything, share=2),
       v2=weighted(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
                   st.lists(floats, max_size=3), anything, share=2),
       length=scalars, rtol=st.one_of(st.just(1e-8), floats),
       atol=st.one_of(st.just(1e-8), floats))
def test_simulate_commands(zeta0, times, v1, v2, length, rtol, atol):
    with mock.patch.object(model, 'MAX_EVALUATIONS', 3000):
        trajectory = outcome(simulate_commands, zeta0, times, v1, v2, length, rtol, atol)
    if not failed(trajectory):
        assert np.all(np.isfinite(trajectory.zeta))


@pytest.mark.timeout(60)
def test_integration_budget_bounds_endless_simulations():
    """An oscillating simulation over 1e308 s stops at MAX_EVALUATIONS evaluations."""
    with mock.patch.object(model, 'MAX_EVALUATIONS', 20_000):
        error = outcome(simulate_commands, [0.0, 0.0, 0.0, 0.0], [0.0, 1e308], [1.0], [1.0],
                        limit=3.0)
        assert isinstance(error, ConfigurationError) and 'evaluations' in str(error)
        error = outcome(simulate, [0.0, 0.0, 0.0], lambda t, z: (1.0, 1.0), 1e300, limit=3.0)
        assert isinstance(error, ConfigurationError) and 'evaluations' in str(error)
    # The default budget itself is reached in seconds, not hours.
    error = outcome(simulate_commands, [0.0, 0.0, 0.0], [0.0, 1e308], [1.0], [1.0],
                    limit=15.0)
    assert isinstance(error, ConfigurationError)


# -- quadrature.py and kumpera_ruiz.py ------------------------------------------------------
coefficients = st.one_of(st.lists(st.floats(-5.0, 5.0), min_size=1, max_size=6),
                         st.lists(floats, min_size=0, max_size=6), anything)
SOME_FLAGS = [(), (False,), (True,), (False, True), (True, True, True)]
DEGREES = [10**9, 10**30, -10**9, 2.5, math.nan, math.inf, 'x', None, True, MAX_DEGREE + 1]


@pytest.mark.timeout(60)
@FAST
@given(u1=coefficients, u2=coefficients, basis=st.one_of(st.just('chebyshev'), junk),
       degree=scalars, t=st.one_of(floats, arrays(4, 2), junk))
def test_polynomial_controls(u1, u2, basis, degree, t):
    controls = outcome(PolynomialControls, u1, u2, basis)
    if not failed(controls):
        values = outcome(controls.evaluate, t)
        if not failed(values):
            assert all(np.all(np.isfinite(v)) for v in values)
    outcome(PolynomialControls.from_vector, u1, degree)
    outcome(PolynomialControls.from_monomial, u1, u2)


@pytest.mark.timeout(60)
@FAST
@given(singular=st.one_of(st.sampled_from(SOME_FLAGS), junk,
                          st.lists(st.integers(0, 1), max_size=3)),
       data=st.data())
def test_kr_trajectories(singular, data):
    n = len(singular) if isinstance(singular, tuple) else 1
    p = data.draw(weighted(st.lists(st.floats(-3.0, 3.0), min_size=n + 3, max_size=n + 3),
                           configurations(n), anything), label='p')
    controls = data.draw(st.one_of(
        st.builds(PolynomialControls, st.lists(st.floats(-1e200, 1e200), min_size=1,
                                               max_size=5),
                  st.lists(st.floats(-1e200, 1e200), min_size=1, max_size=3)),
        st.builds(PolynomialControls, st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=5),
                  st.lists(st.floats(-3.0, 3.0), min_size=1, max_size=3)),
        junk), label='controls')
    t = data.draw(st.one_of(floats, arrays(4, 1), junk), label='t')
    trajectory = outcome(kr_trajectory, singular, p, controls)
    if not failed(trajectory):
        for method in (trajectory, trajectory.derivative, trajectory.velocity):
            outcome(method, t)
        assert np.all(np.isfinite(trajectory.coefficients))
    outcome(endpoint, singular, p, controls)
    outcome(endpoint_jacobian, singular, p, controls)
    outcome(trajectory_jacobian, singular, p, controls, t)
    outcome(endpoint_residual, singular, p, p, controls)


@pytest.mark.timeout(60)
@FAST
@given(singular=st.one_of(st.sampled_from(SOME_FLAGS), junk), x=anything,
       u1=st.one_of(floats, arrays(3, 1), junk), u2=st.one_of(floats, arrays(3, 1), junk),
       d1=st.one_of(st.integers(-3, 40), st.sampled_from(DEGREES)),
       d2=st.one_of(st.integers(-3, 8), st.sampled_from(DEGREES)))
def test_kumpera_ruiz_functions(singular, x, u1, u2, d1, d2):
    fields = outcome(kr_fields, singular, x)
    if not failed(fields):
        assert all(np.all(np.isfinite(f)) for f in fields)
    outcome(kr_velocity, singular, x, u1, u2)
    for function in (u2_coordinate, kappa2_factors, endpoint_u1_degrees, minimal_structure):
        outcome(function, singular)
    outcome(time_degrees, singular, d1, d2)
    outcome(endpoint_map, singular, d1, d2, limit=2.0)


@pytest.mark.timeout(60)
def test_degrees_are_bounded():
    """Degrees whose quadratures would take minutes are rejected at once."""
    for d1, d2 in ((MAX_DEGREE + 1, 0), (10**9, 0), (0, 10**18), (400, 0)):
        error = outcome(endpoint_map, (True, True, True), d1, d2, limit=0.5)
        assert isinstance(error, ConfigurationError)
    error = outcome(PolynomialControls, np.ones(10**6), [1.0], limit=0.5)
    assert isinstance(error, ConfigurationError)
    # The gentle degrees of MAX_TRAILERS singular joints stay within the bound.
    assert max(time_degrees((True,) * MAX_TRAILERS, MAX_TRAILERS + 7, 4)) <= MAX_DEGREE


# -- solver.py ------------------------------------------------------------------------------
count_args = st.one_of(st.integers(-2, 50), st.sampled_from(
    [0, 10**9, 2.5, math.nan, math.inf, '3', None, True]))


@pytest.mark.timeout(60)
@SLOW
@given(singular=st.sampled_from(SOME_FLAGS + [(True,) * 5]), data=st.data())
def test_solve_minimal(singular, data):
    n = len(singular)
    point = weighted(st.lists(st.floats(-3.0, 3.0), min_size=n + 3, max_size=n + 3),
                     configurations(n), anything)
    p, q = data.draw(point, label='p'), data.draw(point, label='q')
    kwargs = data.draw(st.fixed_dictionaries({}, optional={
        'max_iterations': count_args, 'seeds': count_args, 'max_solutions': count_args,
        'time_limit': st.one_of(st.just(0.05), floats, junk),
        'tolerance': st.one_of(st.just(1e-12), floats),
        'abnormal_tolerance': st.one_of(st.just(1e-9), floats)}), label='kwargs')
    if isinstance(kwargs.get('time_limit'), float) and kwargs['time_limit'] > 0.05:
        kwargs['time_limit'] = 0.05           # finite limits are honoured; keep them short
    kwargs.setdefault('time_limit', 0.05)
    solutions = outcome(solve_minimal, singular, p, q, limit=1.5, **kwargs)
    if not failed(solutions):
        assert solutions
        for solution in solutions:
            assert np.all(np.isfinite(solution.controls.vector))
            assert solution.residual <= kwargs.get('tolerance', 1e-12)


@pytest.mark.timeout(60)
@SLOW
@given(singular=st.sampled_from(SOME_FLAGS), data=st.data())
def test_project_to_endpoint(singular, data):
    n = len(singular)
    point = weighted(st.lists(st.floats(-3.0, 3.0), min_size=n + 3, max_size=n + 3),
                     configurations(n), anything)
    p, q = data.draw(point, label='p'), data.draw(point, label='q')
    size = n + 4
    guess = data.draw(st.one_of(
        st.builds(PolynomialControls, st.lists(floats.filter(math.isfinite),
                                               min_size=size - 2, max_size=size - 2),
                  st.lists(floats.filter(math.isfinite), min_size=2, max_size=2)),
        st.builds(PolynomialControls, st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=3),
                  st.lists(st.floats(-2.0, 2.0), min_size=1, max_size=2)),
        junk), label='controls')
    kwargs = data.draw(st.fixed_dictionaries({}, optional={
        'max_iterations': count_args, 'tolerance': st.one_of(st.just(1e-12), floats),
        'time_limit': st.one_of(st.none(), st.just(0.05), floats, junk),
        'weights': st.one_of(st.none(), st.lists(floats, min_size=size, max_size=size),
                             anything)}), label='kwargs')
    if not (isinstance(kwargs.get('max_iterations'), int) and kwargs['max_iterations'] <= 50):
        kwargs['time_limit'] = 0.2            # many iterations: let the wall time bound them
    kwargs.setdefault('time_limit', 0.2)
    result = outcome(project_to_endpoint, singular, p, q, guess, limit=1.5, **kwargs)
    if not failed(result):
        assert endpoint_residual(singular, p, q, result) <= kwargs.get('tolerance', 1e-12)


@pytest.mark.timeout(60)
def test_solver_loops_are_bounded():
    """max_iterations, seeds and time_limit bound every solver loop."""
    p = np.array([0.3, -0.2, 0.1, 0.4, -0.5, 0.2, 0.7, -0.1])
    q = np.array([1.2, 0.8, -0.6, 0.9, 0.5, -0.3, 1.6, 0.4])
    hard = (True,) * 5                           # Newton with a cubic and more
    for kwargs in ({'max_iterations': 1, 'time_limit': 10.0},
                   {'max_iterations': 10**9, 'seeds': 10**9, 'time_limit': 0.05},
                   {'seeds': 10**9, 'time_limit': 1e-9}):
        outcome(solve_minimal, hard, p, q, limit=1.0, **kwargs)
    guess = PolynomialControls(np.zeros(8), [1.0, 0.0, 0.0])
    for kwargs in ({'max_iterations': 1}, {'max_iterations': 10**9, 'time_limit': 0.05,
                                           'tolerance': 5e-324}):
        outcome(project_to_endpoint, hard[:3], p[:6], q[:6], guess, limit=1.0, **kwargs)
    error = outcome(project_to_endpoint, hard[:3], p[:6], q[:6], guess, max_iterations=1)
    assert not failed(error) or 'did not converge' in str(error)
    for kwargs in ({'time_limit': math.nan}, {'time_limit': 0.0}, {'tolerance': math.inf}):
        assert isinstance(outcome(solve_minimal, hard, p, q, **kwargs), ConfigurationError)


# -- planner.py, plan.py, execution.py ------------------------------------------------------
PLAN_ARGUMENTS = {
    'mode': st.one_of(st.sampled_from(['gentle', 'minimal', 'fast', '', 'GENTLE']),
                      st.none(), st.integers(), st.lists(st.just('gentle'), max_size=1)),
    'duration': st.one_of(floats, junk),
    'max_speed': st.one_of(st.just(2.0), floats, junk),
    'max_yaw_rate': st.one_of(st.just(2.0), floats, junk),
    'hitch_length': st.one_of(st.sampled_from([1.0, 0.5, 1e3]), floats, junk),
    'max_charts': st.one_of(st.integers(-1, 4), st.sampled_from([10**9, 2.5, None])),
    'allow_fold': st.one_of(st.booleans(), junk),
    'trailers': trailer_counts,
    'time_limit': st.one_of(floats, junk)}
#: Mostly valid arguments with one or two hostile ones, so that the search runs.
plan_kwargs = st.tuples(
    st.sampled_from(['gentle', 'minimal']),
    st.lists(st.sampled_from(sorted(PLAN_ARGUMENTS)), max_size=2, unique=True),
    st.data()).map(lambda args: {'mode': args[0], 'duration': 1.0, 'time_limit': 0.1,
                                 **{key: args[2].draw(PLAN_ARGUMENTS[key], label=key)
                                    for key in args[1]}})


def check_plan(result: Plan, start, goal) -> None:
    """Check that a plan starts at ``start`` and ends at ``goal`` (angles mod 2π).

    Positions to 1e-8 of the distance travelled plus 1e-13 of their size (float64
    resolves 1e6 m to 1.2e-10 m); angles to 1e-8 rad plus 1e-14 of their size, whatever
    the size of the positions.
    """
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    positions = 1e-8 * max(1.0, float(np.max(np.abs(goal[:2] - start[:2])))) + 1e-13 * max(
        float(np.max(np.abs(start[:2]))), float(np.max(np.abs(goal[:2]))))
    angles = max(1.0, float(np.max(np.abs(start[2:]))), float(np.max(np.abs(goal[2:]))))
    angle_tolerance = 1e-8 + 1e-14 * angles
    for t, target in ((0.0, start), (result.duration, goal)):
        zeta = result.configuration(t)
        assert np.max(np.abs(zeta[:2] - target[:2])) <= positions
        assert np.max(np.abs(wrap(zeta[2:] - target[2:]))) <= angle_tolerance
    assert math.isfinite(result.duration) and result.duration > 0.0
    assert math.isfinite(result.effort)
    v1, v2 = result.commands(np.linspace(0.0, result.duration, 17))
    assert np.all(np.isfinite(v1)) and np.all(np.isfinite(v2))


@pytest.mark.timeout(60)
@SLOW
@given(n=st.integers(0, 2), data=st.data())
def test_plan_hostile_arguments(n, data):
    good = st.lists(st.floats(-2.0, 2.0), min_size=n + 3, max_size=n + 3)
    step = st.lists(st.one_of(st.floats(-2.0, -0.05), st.floats(0.05, 2.0)), min_size=n + 3,
                    max_size=n + 3)
    # Mostly valid start and goal (nested one_of's are flattened: pick by weight).
    start = data.draw(weighted(good, configurations(n), anything), label='start')
    floats_only = isinstance(start, list) and all(type(v) is float for v in start)
    moved = step.map(lambda d: [a + b for a, b in zip(start, d)] if floats_only
                     and len(start) == len(d) and all(map(math.isfinite, start)) else d)
    goal = data.draw(weighted(moved, configurations(n), anything), label='goal')
    kwargs = data.draw(plan_kwargs, label='kwargs')
    if isinstance(kwargs.get('time_limit'), float) and kwargs['time_limit'] > 0.1:
        kwargs['time_limit'] = 0.1            # keep the search short; huge limits below
    kwargs.setdefault('time_limit', 0.1)
    result = outcome(plan, start, goal, limit=4.0, **kwargs)
    event(type(result).__name__)
    if not failed(result):
        check_plan(result, start, goal)


@pytest.mark.timeout(60)
def test_plan_rejects_bad_durations_rates_lengths_and_modes():
    start, goal = FIGURE_1
    cases = [dict(duration=d) for d in (0.0, -1.0, math.nan, math.inf, -math.inf, 'x', None)]
    cases += [dict(max_speed=r, max_yaw_rate=1.0) for r in (0.0, -1.0, math.nan, math.inf)]
    cases += [dict(max_speed=1.0, max_yaw_rate=r) for r in (0.0, -2.0, math.nan, math.inf)]
    cases += [dict(duration=1.0, hitch_length=h)
              for h in (0.0, -1.0, math.inf, math.nan, 'x', None, -5e-324)]
    cases += [dict(duration=1.0, mode=m) for m in ('fast', '', None, 3, ['gentle'], b'gentle')]
    cases += [dict(duration=1.0, time_limit=t) for t in (0.0, -1.0, math.nan, -math.inf, None)]
    cases += [dict(duration=1.0, allow_fold=f) for f in (None, 'no', 1, np.array([True]))]
    cases += [dict(duration=1.0, max_charts=c) for c in (1, 0, -5, 2.5, True)]
    cases += [dict(duration=1.0, trailers=t) for t in (-1, 3, 10**6, 2.0, '2', True)]
    for kwargs in cases:
        if kwargs.get('duration', 1.0) is None:
            kwargs['max_speed'] = None
        error = outcome(plan, start, goal, limit=0.5, **kwargs)
        assert isinstance(error, ConfigurationError), kwargs


@pytest.mark.timeout(60)
def test_plan_rejects_array_modes():
    error = outcome(plan, *FIGURE_1, duration=1.0, mode=np.array(['gentle', 'minimal']))
    assert isinstance(error, ConfigurationError) and 'mode must be' in str(error)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('argument', ['hitch_length', 'time_limit'])
def test_plan_rejects_none_for_required_numbers(argument):
    error = outcome(plan, *FIGURE_1, duration=1.0, **{argument: None})
    assert isinstance(error, ConfigurationError) and f'{argument} is required' in str(error)


@pytest.mark.timeout(60)
def test_plan_rejects_array_allow_fold():
    error = outcome(plan, *FIGURE_1, duration=1.0, allow_fold=np.array([True, False]))
    assert isinstance(error, ConfigurationError) and 'allow_fold must be' in str(error)


@pytest.mark.timeout(60)
def test_plan_rejects_subnormal_durations():
    for duration in (5e-324, 1e-310):
        error = outcome(plan, *FIGURE_1, duration=duration, mode='minimal')
        assert isinstance(error, ConfigurationError) and 'duration must be between' in str(error)


@pytest.mark.timeout(60)
def test_plan_with_tiny_duration_is_rejected_or_finite():
    result = outcome(plan, *FIGURE_1, duration=2.2250738585072014e-308, mode='minimal')
    if not failed(result):
        check_plan(result, *FIGURE_1)


@pytest.mark.timeout(60)
def test_plan_with_subnormal_hitch_length():
    error = outcome(plan, [3.0, 4.0, 0.0, 0.0], [3.0, 5.0, 0.0, 0.5], duration=1.0,
                    hitch_length=5e-324)
    assert isinstance(error, ConfigurationError) and 'hitch_length must be between' in str(error)


@pytest.mark.timeout(60)
def test_gentle_plan_with_huge_hitch_length():
    error = outcome(plan, *FIGURE_1, duration=1.0, hitch_length=1e200, time_limit=0.3)
    assert isinstance(error, ConfigurationError) and 'hitch_length must be between' in str(error)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('mode', ['minimal', 'gentle'])
@pytest.mark.parametrize('start, goal', [
    ([0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.1, 3.0, -3.0, 3.0, -3.0]),
    ([0.0, 0.0, 0.0, 0.5, -0.5, 0.5], [5.0, -3.0, 2.5, 1.0, -2.0, 2.8]),
    ([0.0, 0.0, 0.0, 1.0, -1.0, 1.0, -1.0], [1.0, 1.0, 3.0, -2.0, 2.0, -2.0, 2.0]),
    ([0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, math.pi, math.pi, math.pi]),
], ids=['n3-flip', 'n3-far', 'n4-mix', 'n2-half-turn'])
def test_plan_time_limit_stops_hard_cases(start, goal, mode):
    """time_limit=0.05 on a hard case: a plan, or PlanningTimeout naming the stage."""
    outcome(plan, start, goal, duration=1.0, mode=mode, time_limit=0.05)   # warm the charts
    result = outcome(plan, start, goal, duration=1.0, mode=mode, time_limit=0.05)
    if failed(result):
        assert isinstance(result, (PlanningTimeout, UnreachableError)), result
    else:
        check_plan(result, start, goal)


EXTREME = st.sampled_from([1e6, -1e6, 123456.789, -987654.321])


@pytest.mark.timeout(60)
@SLOW
@given(n=st.integers(0, 2), data=st.data())
def test_plan_extreme_but_valid(n, data):
    """Positions of 1e6 m and angles of 1e6 rad plan exactly or fail with a documented error.

    The end configuration is checked by :func:`check_plan` (positions relative to the
    distance travelled, angles absolutely): the planner plans relative to the start.
    """
    far = data.draw(st.booleans(), 'far positions')
    position = EXTREME if far else st.floats(-2.0, 2.0)
    x0, y0, a0 = data.draw(position, 'x0'), data.draw(position, 'y0'), data.draw(EXTREME, 'a0')
    hitches = data.draw(st.lists(st.floats(-1.0, 1.0), min_size=n, max_size=n), 'hitches')
    start = [x0, y0, a0] + list(a0 + np.cumsum(hitches))
    delta = data.draw(st.lists(st.floats(-1.5, 1.5), min_size=n + 3, max_size=n + 3), 'delta')
    turns = data.draw(st.sampled_from([0.0, 2 * math.pi * 159155, -2 * math.pi * 3]), 'turns')
    goal = list(np.array(start) + np.array(delta))
    goal[2:] = list(np.array(goal[2:]) + turns)     # the same headings, many turns away
    mode = data.draw(st.sampled_from(['minimal', 'gentle']), 'mode')
    result = outcome(plan, start, goal, duration=2.0, mode=mode, time_limit=0.3, limit=4.0)
    event(type(result).__name__)
    if not failed(result):
        check_plan(result, start, goal)
        assert np.allclose(result.start, start) and np.allclose(result.goal, goal)


@pytest.mark.timeout(60)
def test_gentle_plan_far_from_the_origin_hits_the_goal_angles():
    # Planning relative to the start keeps the KR coordinates small far from the origin.
    a0 = 123456.789
    start = np.array([1e6, 1e6, a0, a0 + 0.75, a0 + 1.125])
    goal = start + np.array([0.0, 0.0, -1.25, 0.0, 0.0])
    result = outcome(plan, start, goal, duration=2.0, mode='gentle')
    assert not failed(result)
    check_plan(result, start, goal)


@pytest.fixture(scope='module')
def figure_plan() -> Plan:
    return plan(*FIGURE_1, duration=1.0, mode='minimal')


@pytest.mark.timeout(60)
@FAST
@given(t=st.one_of(floats, arrays(4, 2), junk, st.lists(floats, max_size=3)),
       zeta=weighted(st.lists(st.floats(-1.0, 1.0), min_size=5, max_size=5).map(
           lambda d: list(np.add(FIGURE_1[0], np.multiply(d, 0.1)))), configurations(2),
           anything, share=2),
       rate=st.one_of(st.floats(-10.0, 1000.0), junk, st.sampled_from(
           [0, -1, 7, math.nan, math.inf, 5e-324, 1e-300, 1e7 + 1.0, 1e308, np.float32(50.0)])))
def test_plan_methods(figure_plan, t, zeta, rate):
    for method in ('configuration', 'kr_state', 'commands'):
        value = outcome(getattr(figure_plan, method), t)
        if not failed(value):
            parts = value if isinstance(value, tuple) else (value,)
            assert all(np.all(np.isfinite(v)) for v in parts)
    outcome(figure_plan.segment_at, t)
    commands = outcome(figure_plan.feedback_commands, t, zeta)
    if not failed(commands):
        assert all(math.isfinite(v) for v in commands)
    samples = outcome(figure_plan.sample, rate, limit=2.0)
    if not failed(samples):
        assert samples.t[0] == 0.0 and samples.t[-1] == figure_plan.duration


@pytest.mark.timeout(60)
@SLOW
@given(start=weighted(st.just(None), configurations(2), anything, share=2),
       rtol=st.one_of(st.just(1e-8), floats, junk), atol=st.one_of(st.just(1e-8), floats),
       samples=st.one_of(st.integers(-2, 20), st.sampled_from([10**10, 2.5, 'x'])),
       closed_loop=st.booleans())
def test_execute(figure_plan, start, rtol, atol, samples, closed_loop):
    with mock.patch.object(model, 'MAX_EVALUATIONS', 3000):
        trajectory = outcome(execute, figure_plan, closed_loop, rtol, atol, start, samples)
    if not failed(trajectory):
        assert np.all(np.isfinite(trajectory.zeta))
    assert isinstance(outcome(execute, None), ConfigurationError)


@pytest.mark.timeout(60)
@FAST
@given(t_start=scalars, duration=scalars, length=scalars)
def test_segment_construction(figure_plan, t_start, duration, length):
    seg = figure_plan.segments[0]
    segment = outcome(Segment, seg.chart, seg.trajectory, t_start, duration, length, 'r', 'm')
    if not failed(segment):
        assert math.isfinite(segment.t_end) and segment.duration > 0.0
    assert failed(outcome(Segment, None, seg.trajectory, 0.0, 1.0, 1.0, 'r', 'm'))


@pytest.mark.timeout(60)
def test_chart_functions_reject_non_patterns():
    for value in (None, 'tan,R', ('tan', ()), 3, ['tan'], {'tan': ()}):
        assert isinstance(outcome(chart_functions, value), PatternError)


@pytest.mark.timeout(60)
def test_unreachable_same_configuration_is_documented():
    error = outcome(plan, [0.0, 0.0, 0.0], [0.0, 0.0, 2 * math.pi], duration=1.0)
    assert isinstance(error, UnreachableError)
