"""Tests of the exact quadrature of the Kumpera–Ruiz system (paper §4, §5)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from trailer_planner_ros.core.errors import ConfigurationError, PatternError
from trailer_planner_ros.core.kumpera_ruiz import kr_velocity, time_degrees
from trailer_planner_ros.core.quadrature import (NODE_LIMIT, VALUE_NODE_LIMIT, PolynomialControls,
                                                 _NodeTables, endpoint, endpoint_jacobian,
                                                 endpoint_map, kr_trajectory,
                                                 trajectory_jacobian)


def random_case(seed: int, n: int):
    """Return a seeded random pattern, start point and moderate controls."""
    rng = np.random.default_rng(seed)
    flags = tuple(bool(b) for b in rng.integers(0, 2, size=n))
    d1, d2 = int(rng.integers(0, 5)), int(rng.integers(0, 3))
    p = rng.normal(size=n + 3)
    controls = PolynomialControls(0.7 * rng.normal(size=d1 + 1), 0.7 * rng.normal(size=d2 + 1))
    return flags, p, controls


CASES = [(seed, n) for n in range(6) for seed in range(3)]


@pytest.mark.parametrize('seed,n', CASES)
def test_quadrature_matches_ode_integration(seed, n):
    """Exact quadrature = DOP853 at rtol 1e-12, to 1e-9 relative."""
    flags, p, controls = random_case(seed, n)
    traj = kr_trajectory(flags, p, controls)

    def rhs(t, x):
        u1, u2 = controls.evaluate(t)
        return kr_velocity(flags, x, u1, u2)

    ts = np.linspace(0.0, 1.0, 9)
    sol = solve_ivp(rhs, (0.0, 1.0), p, method='DOP853', rtol=1e-12, atol=1e-13, t_eval=ts)
    assert sol.success
    exact = traj(ts)
    scale = max(1.0, float(np.max(np.abs(exact))))
    assert np.max(np.abs(sol.y.T - exact)) <= 1e-9 * scale
    # Derivative of the polynomials = the vector field along them.
    np.testing.assert_allclose(traj.derivative(ts), traj.velocity(ts),
                               rtol=1e-11, atol=1e-11 * scale)
    np.testing.assert_allclose(traj(0.0), p, rtol=0, atol=1e-14 * scale)
    np.testing.assert_allclose(traj.end, endpoint(flags, p, controls), rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(traj.u1(ts), controls.evaluate(ts)[0])
    assert traj(np.zeros((2, 3))).shape == (2, 3, n + 3)


@pytest.mark.parametrize('seed,n', CASES)
def test_state_and_controls_match_separate_evaluation(seed, n):
    """One Vandermonde matrix for x, u1, u2 = the separate evaluations, to rounding."""
    flags, p, controls = random_case(seed, n)
    traj = kr_trajectory(flags, p, controls)
    ts = np.linspace(0.0, 1.0, 37)
    x, u1, u2 = traj.state_and_controls(ts)
    exact = traj(ts)
    scale = max(1.0, float(np.max(np.abs(exact))))
    assert np.max(np.abs(x - exact)) <= 1e-13 * scale
    w1, w2 = controls.evaluate(ts)
    assert np.max(np.abs(u1 - w1)) <= 1e-13 * max(1.0, float(np.max(np.abs(w1))))
    assert np.max(np.abs(u2 - w2)) <= 1e-13 * max(1.0, float(np.max(np.abs(w2))))
    with pytest.raises(ConfigurationError, match='one-dimensional'):
        traj.state_and_controls(np.zeros((2, 2)))
    with pytest.raises(ConfigurationError, match='finite'):
        traj.state_and_controls(np.array([0.0, np.nan]))


@pytest.mark.parametrize('seed,n', CASES)
def test_one_point_evaluation_matches_the_array_evaluation(seed, n):
    """KRTrajectory.at (plain floats, Clenshaw) = __call__ to rounding, ends included."""
    flags, p, controls = random_case(seed, n)
    traj = kr_trajectory(flags, p, controls)
    ts = np.linspace(0.0, 1.0, 23)
    exact = traj(ts)
    scale = max(1.0, float(np.max(np.abs(exact))))
    one_by_one = np.array([traj.at(t) for t in ts])
    assert np.max(np.abs(one_by_one - exact)) <= 1e-14 * scale
    assert all(isinstance(v, float) for v in traj.at(0.5))
    with pytest.raises(ConfigurationError, match='overflows'):
        traj.at(1e308)  # (far outside [0, 1]: the polynomials overflow)
    u1, u2 = controls.evaluate(ts)
    at = np.array([controls.at(t) for t in ts])
    assert np.max(np.abs(at[:, 0] - u1)) <= 1e-14 * max(1.0, float(np.max(np.abs(u1))))
    assert np.max(np.abs(at[:, 1] - u2)) <= 1e-14 * max(1.0, float(np.max(np.abs(u2))))
    if controls.degrees != (0, 0):
        with pytest.raises(ConfigurationError, match='controls u1'):
            controls.at(1e308)


@pytest.mark.parametrize('seed,n', CASES)
def test_jacobians_match_central_differences(seed, n):
    """Forward-mode Jacobians of x(1) and x(t_k) = central differences."""
    flags, p, controls = random_case(100 + seed, n)
    vec = controls.vector
    d1 = controls.degrees[0]
    x1, jac = endpoint_jacobian(flags, p, controls)
    nodes = np.array([0.0, 0.3, 0.77, 1.0])
    xt, jac_t = trajectory_jacobian(flags, p, controls, nodes)
    assert jac.shape == (n + 3, vec.size) and jac_t.shape == (4, n + 3, vec.size)
    np.testing.assert_allclose(xt[-1], x1, rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(jac_t[-1], jac, rtol=1e-12, atol=1e-12)
    h = 1e-6
    fd = np.zeros_like(jac)
    fd_t = np.zeros_like(jac_t)
    for k in range(vec.size):
        e = np.zeros_like(vec)
        e[k] = h
        plus = PolynomialControls.from_vector(vec + e, d1)
        minus = PolynomialControls.from_vector(vec - e, d1)
        fd[:, k] = (endpoint(flags, p, plus) - endpoint(flags, p, minus)) / (2 * h)
        fd_t[:, :, k] = (kr_trajectory(flags, p, plus)(nodes)
                         - kr_trajectory(flags, p, minus)(nodes)) / (2 * h)
    scale = max(1.0, float(np.max(np.abs(jac))))
    assert np.max(np.abs(fd - jac)) <= 1e-6 * scale
    assert np.max(np.abs(fd_t - jac_t)) <= 1e-6 * scale


def test_paper_two_trailer_endpoint_formulas():
    """Reproduce the printed x1(1)..x5(1) of §5 (p = 0, (R, S), matlab-controls)."""
    rng = np.random.default_rng(42)
    for _ in range(5):
        a1, a2, a3, a4, a5 = rng.normal(size=5) * 2
        controls = PolynomialControls.from_monomial([a2, a3, a4, a5], [a1])
        x = endpoint((False, True), np.zeros(5), controls)
        printed = [
            a1 * (a2 / 2 + a3 / 6 + a4 / 12 + a5 / 20),
            a1 ** 3 * (a2 ** 2 / 15 + a3 ** 2 / 112 + a4 ** 2 / 405 + a5 ** 2 / 1056
                       + 7 / 144 * a2 * a3 + 8 / 315 * a2 * a4 + 5 / 320 * a2 * a5
                       + 3 / 320 * a3 * a4 + 5 / 864 * a3 * a5 + 11 / 3600 * a4 * a5),
            a1 ** 2 * (a2 / 3 + a3 / 8 + a4 / 15 + a5 / 24),
            a1,
            a2 + a3 / 2 + a4 / 3 + a5 / 4,
        ]
        np.testing.assert_allclose(x, printed, rtol=1e-13, atol=1e-13)
    assert 5 / 320 == 1 / 64


def test_controls_dataclass():
    """PolynomialControls: frozen, read-only, conversions round-trip."""
    c = PolynomialControls([1.0, 2.0], [3.0])
    assert c.degrees == (1, 0) and c.size == 3 and c.basis == 'chebyshev'
    np.testing.assert_array_equal(c.vector, [1, 2, 3])
    assert PolynomialControls.from_vector(c.vector, 1) == c
    assert c != PolynomialControls([1.0, 2.0], [3.5])
    with pytest.raises(ValueError):
        c.u1[0] = 5.0                               # read-only
    with pytest.raises(AttributeError):
        c.u1 = np.zeros(2)                          # frozen
    mono = [0.5, -1.0, 2.0, 0.25]
    m = PolynomialControls.from_monomial(mono, [1.5])
    np.testing.assert_allclose(m.to_monomial()[0], mono, atol=1e-14)
    t = np.linspace(0, 1, 5)
    np.testing.assert_allclose(m.evaluate(t)[0], np.polyval(mono[::-1], t), atol=1e-14)
    np.testing.assert_allclose(m.evaluate(t)[1], 1.5)


def test_controls_validation():
    """Malformed coefficients raise ConfigurationError."""
    with pytest.raises(ConfigurationError, match="basis must be 'chebyshev'"):
        PolynomialControls([1.0], [1.0], basis='monomial')
    with pytest.raises(ConfigurationError, match='u1 coefficients are not finite'):
        PolynomialControls([1.0, np.nan], [1.0])
    with pytest.raises(ConfigurationError, match='u2 coefficients must be a non-empty 1-D'):
        PolynomialControls([1.0], [])
    with pytest.raises(ConfigurationError, match='non-empty 1-D'):
        PolynomialControls([[1.0]], [1.0])
    with pytest.raises(ConfigurationError, match='must be numbers'):
        PolynomialControls(['a'], [1.0])
    with pytest.raises(ConfigurationError, match='cannot split'):
        PolynomialControls.from_vector([1.0, 2.0], 1)


def test_input_validation():
    """Malformed points, controls, nodes and degrees are rejected."""
    c = PolynomialControls([1.0], [1.0])
    with pytest.raises(PatternError, match='p has 4 KR coordinates but the pattern has 2'):
        endpoint((False, True), np.zeros(4), c)
    with pytest.raises(ConfigurationError, match=r'p has non-finite entries at indices \[2\]'):
        endpoint((False, True), [0, 0, np.inf, 0, 0], c)
    with pytest.raises(ConfigurationError, match='one-dimensional'):
        kr_trajectory((), np.zeros((3, 1)), c)
    with pytest.raises(ConfigurationError, match='must be a PolynomialControls'):
        endpoint_jacobian((), np.zeros(3), ([1.0], [1.0]))
    with pytest.raises(ConfigurationError, match='nodes t must be a finite'):
        trajectory_jacobian((), np.zeros(3), c, [0.0, np.nan])
    with pytest.raises(PatternError, match='must be a bool'):
        endpoint((1, 0), np.zeros(5), c)
    with pytest.raises(ConfigurationError, match='degrees must be integers'):
        endpoint_map((), -1, 0)


@pytest.mark.parametrize('flags', [(), (True,), (False, True), (True, True, False),
                                   (True,) * 5, (False, True, False, True, True)])
def test_time_degrees_are_exact(flags):
    """time_degrees gives the exact degree of every x_j(t)."""
    rng = np.random.default_rng(3)
    emap = endpoint_map(flags, 3, 1)
    coef = emap.coefficients(rng.normal(size=len(flags) + 3), rng.normal(size=4),
                             rng.normal(size=2))
    degrees = time_degrees(flags, 3, 1)
    assert emap.degrees == degrees
    for j, d in enumerate(degrees):
        assert coef[j, d] != 0.0 and not np.any(coef[j, d + 1:])


def test_trajectory_does_not_freeze_caller_arrays():
    """kr_trajectory stores copies: the caller's start point stays writeable."""
    p = np.zeros(5)
    traj = kr_trajectory((False, True), p, PolynomialControls([1.0], [1.0]))
    p[0] = 3.0
    assert traj.start[0] == 0.0 and not traj.start.flags.writeable


@pytest.mark.parametrize('count', [2, 3, 8, 33, 274])
def test_node_tables_integrate_exactly_at_chebyshev_points(count):
    """Values times the quadrature matrix are the values of the integral from t = 0."""
    rng = np.random.default_rng(count)
    tables = _NodeTables(count, 3, 1)
    t = 0.5 + 0.5 * np.cos(np.pi * np.arange(count) / (count - 1))
    coef = rng.normal(size=max(count - 1, 1))   # degree below K - 1
    values = np.polynomial.chebyshev.chebval(2 * t - 1, coef)
    integral = np.polynomial.chebyshev.chebint(coef, lbnd=-1.0, scl=0.5)
    exact = np.polynomial.chebyshev.chebval(2 * t - 1, integral)
    np.testing.assert_allclose(values @ tables.quadrature, exact, rtol=0,
                               atol=1e-14 * count * np.max(np.abs(coef)))
    # The controls' rows: T*_i and its integral from 0, at the points.
    for i in range(4):
        unit = np.eye(4)[i]
        np.testing.assert_allclose(tables.u1_integral[i], np.polynomial.chebyshev.chebval(
            2 * t - 1, np.polynomial.chebyshev.chebint(unit, lbnd=-1.0, scl=0.5)),
            rtol=0, atol=1e-15)
    np.testing.assert_allclose(tables.u2_values[1], 2 * t - 1, rtol=0, atol=1e-15)


@pytest.mark.parametrize('seed,n', CASES + [(7, 5)])
@pytest.mark.parametrize('mode', [0, 1, 2])
def test_values_at_chebyshev_points_are_the_coefficient_form_evaluated(seed, n, mode):
    """propagate_at_nodes holds the same polynomials and derivatives as propagate."""
    flags, p, controls = random_case(seed, n)
    if seed == 7:   # a large map: every joint singular, degrees 12
        flags = (True,) * n
        controls = PolynomialControls(0.1 * np.ones(13), 0.1 * np.ones(13))
    emap = endpoint_map(flags, *controls.degrees)
    count = max(emap.degrees) + 1
    s = np.cos(np.pi * np.arange(count) / (count - 1))
    nodes = emap.propagate_at_nodes(p, controls.u1, controls.u2, mode)
    for coefficients, values in zip(emap.propagate(p, controls.u1, controls.u2, mode), nodes):
        expected = np.polynomial.chebyshev.chebval(s, coefficients.T)
        assert values.shape == expected.shape
        scale = max(1.0, float(np.max(np.abs(expected))))
        np.testing.assert_allclose(values, expected, rtol=0, atol=1e-13 * scale)


@pytest.mark.parametrize('flags, degrees', [((True, False), (3, 0)),
                                            ((True,) * 5, (12, 12)), ((True,) * 5, (20, 20))])
def test_endpoint_jacobian_is_the_same_in_either_form(flags, degrees):
    """Whichever form endpoint and endpoint_jacobian use, both forms give x(1) and J.

    Values at Chebyshev points below NODE_LIMIT (Jacobians) and VALUE_NODE_LIMIT (end
    points), coefficients above; each result is compared with both forms computed
    explicitly, so one comparison is always against the other form.
    """
    emap = endpoint_map(flags, *degrees)
    count = max(emap.degrees) + 1
    assert (count <= NODE_LIMIT) == (degrees == (3, 0))
    assert (count > VALUE_NODE_LIMIT) == (degrees == (20, 20))
    rng = np.random.default_rng(3)
    p = rng.normal(size=len(flags) + 3)
    c1, c2 = 0.2 * rng.normal(size=degrees[0] + 1), 0.2 * rng.normal(size=degrees[1] + 1)
    x1, jac = emap.endpoint_jacobian(p, c1, c2, 2)
    sums = np.array([x.sum(axis=1) for x in emap.propagate(p, c1, c2, 2)])
    at_one = np.array([x[:, 0] for x in emap.propagate_at_nodes(p, c1, c2, 2)])
    scale = max(1.0, float(np.max(np.abs(sums))))
    for reference in (sums, at_one):
        np.testing.assert_allclose(x1, reference[:, 0], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(jac, reference[:, 1:], rtol=0, atol=1e-13 * scale)
        np.testing.assert_allclose(emap.endpoint(p, c1, c2), reference[:, 0], rtol=0,
                                   atol=1e-13 * scale)
