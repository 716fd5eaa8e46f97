"""Tests of the Kumpera–Ruiz normal forms (paper §1, §4)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from trailer_planner_ros.core.errors import PatternError
from trailer_planner_ros.core.kumpera_ruiz import (endpoint_u1_degrees, kappa2_factors,
                                                   kappa2_polynomials, kr_dimension, kr_fields,
                                                   kr_velocity, normalize_singular,
                                                   time_degrees, u2_coordinate)
from trailer_planner_ros.core.pattern import Pattern


def all_patterns(max_n: int = 5):
    """Every prolongation sequence with 0..max_n joints."""
    for n in range(max_n + 1):
        yield from itertools.product([False, True], repeat=n)


PATTERNS = list(all_patterns())


def reference_fields(flags, x):
    """Independent recursion on explicit vectors: κ^k from κ^{k−1} by lifting."""
    k1 = np.array([0.0, 0.0, 1.0])
    k2 = np.array([1.0, x[2], 0.0])
    for joint, singular in enumerate(flags, start=1):
        k = joint + 3
        lifted1 = np.append(k1, 0.0)
        lifted2 = np.append(k2, 0.0)
        if singular:
            k2 = lifted1 + x[k - 1] * lifted2         # ieee-singular-prolongation
        else:
            k2 = x[k - 1] * lifted1 + lifted2         # ieee-regular-prolongation
        k1 = np.zeros(k)
        k1[-1] = 1.0
    return k1, k2


def evaluate_polynomial(poly, x):
    """Evaluate a tuple of (coefficient, exponents) monomials at x."""
    return sum(c * np.prod(x ** np.array(e)) for c, e in poly)


def test_two_trailer_form_rs():
    """S(R_0(κ³)): x1'=x5u2, x2'=x5x3u2, x3'=x5x4u2, x4'=u2, x5'=u1 (paper §5)."""
    rng = np.random.default_rng(0)
    x = rng.normal(size=(7, 5))
    k1, k2 = kr_fields((False, True), x)
    x1, x2, x3, x4, x5 = x.T
    np.testing.assert_array_equal(k1, np.tile([0, 0, 0, 0, 1.0], (7, 1)))
    expected = np.stack([x5, x5 * x3, x5 * x4, np.ones(7), np.zeros(7)], axis=-1)
    np.testing.assert_allclose(k2, expected, rtol=0, atol=1e-15)
    u1, u2 = rng.normal(size=7), rng.normal(size=7)
    vel = kr_velocity((False, True), x, u1, u2)
    np.testing.assert_allclose(
        vel, np.stack([x5 * u2, x5 * x3 * u2, x5 * x4 * u2, u2, u1], axis=-1), atol=1e-15)
    assert kappa2_factors((False, True)) == ((4,), (4, 2), (4, 3), (), None)
    assert u2_coordinate((False, True)) == 3


def test_pfaff_darboux_and_engel():
    """κ³ = (∂3, x3∂2 + ∂1), κ⁴ = R_0(κ³) = (∂4, x4∂3 + x3∂2 + ∂1)."""
    x = np.array([0.3, -1.2, 2.0])
    k1, k2 = kr_fields((), x)
    np.testing.assert_array_equal(k1, [0, 0, 1])
    np.testing.assert_array_equal(k2, [1, 2.0, 0])
    x = np.array([0.3, -1.2, 2.0, 5.0])
    np.testing.assert_array_equal(kr_fields((False,), x)[1], [1, 2.0, 5.0, 0])


@pytest.mark.parametrize('flags', PATTERNS, ids=lambda f: ''.join('S' if s else 'R' for s in f)
                         or 'none')
def test_fields_match_recursion_and_polynomials(flags):
    """kr_fields = an independent recursion = the symbolic polynomials."""
    rng = np.random.default_rng(len(flags) * 31 + sum(flags))
    dim = len(flags) + 3
    x = rng.normal(size=(4, dim))
    k1, k2 = kr_fields(flags, x)
    polys = kappa2_polynomials(flags)
    for row in range(4):
        r1, r2 = reference_fields(flags, x[row])
        np.testing.assert_allclose(k1[row], r1, atol=1e-15)
        np.testing.assert_allclose(k2[row], r2, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose([evaluate_polynomial(p, x[row]) if p else 0.0
                                    for p in polys], r2, rtol=1e-14, atol=1e-15)


@pytest.mark.parametrize('flags', PATTERNS, ids=lambda f: ''.join('S' if s else 'R' for s in f)
                         or 'none')
def test_u2_coordinate_and_triangular_form(flags):
    """Exactly one g_j is 1, at the u2-coordinate; g_j depends on x_{j+1..N} only."""
    dim = len(flags) + 3
    polys = kappa2_polynomials(flags)
    assert polys[-1] == ()                       # κ2 has no ∂/∂x_N component
    # Exactly one g_j (j < N) is the constant 1 ...
    constant = [j for j, p in enumerate(polys[:-1]) if p == ((1.0, (0,) * dim),)]
    assert constant == [u2_coordinate(flags)]
    # ... and it is x_1 with no singular joint, else x_{k*−1} for the last singular k*.
    if any(flags):
        k_star = max(i for i, s in enumerate(flags, start=1) if s) + 3
        assert u2_coordinate(flags) == k_star - 2
    else:
        assert u2_coordinate(flags) == 0
    # Triangular: g_j depends only on x_{j+1}, …, x_N (1-based), i.e. indices > j.
    for j, poly in enumerate(polys):
        for _, exps in poly:
            assert not any(exps[:j + 1])
    # Numerically: changing x_1..x_j leaves g_j unchanged.
    rng = np.random.default_rng(5)
    x = rng.normal(size=dim)
    k2 = kr_fields(flags, x)[1]
    for j in range(dim):
        y = x.copy()
        y[:j + 1] = rng.normal(size=j + 1)
        assert kr_fields(flags, y)[1][j] == k2[j]
    # The monomial factors agree with the polynomials.
    factors = kappa2_factors(flags)
    for j, fac in enumerate(factors[:-1]):
        exps = tuple(1 if i in fac else 0 for i in range(dim))
        assert polys[j] == ((1.0, exps),)


def test_degrees_two_and_three_trailers():
    """Structural degrees of the minimal-plan equations and of x_j(t)."""
    assert endpoint_u1_degrees((False, True)) == (1, 2, 1, 0, 1)
    assert endpoint_u1_degrees((True, True)) == (1, 2, 1, 0, 1)
    assert endpoint_u1_degrees((True, False)) == (1, 1, 0, 1, 1)
    assert endpoint_u1_degrees((False, False)) == (0, 1, 1, 1, 1)
    # NOTES.md item 9: car joint singular → a quadratic and a cubic.
    assert sorted(endpoint_u1_degrees((False, False, True)))[-2:] == [2, 3]
    assert time_degrees((False, True), 3, 0) == (5, 11, 6, 1, 4)


def test_inputs():
    """Patterns and point shapes are validated."""
    assert kr_dimension(Pattern('cot', (True, False))) == 5
    assert normalize_singular([np.bool_(True), False]) == (True, False)
    with pytest.raises(PatternError, match='joint 2 must be a bool'):
        normalize_singular([True, 1])
    with pytest.raises(PatternError, match='sequence of bools'):
        normalize_singular('RS')
    with pytest.raises(PatternError, match='needs points with 5 KR coordinates'):
        kr_fields((False, True), np.zeros(4))
    with pytest.raises(PatternError, match='needs points with 3 KR coordinates'):
        kr_fields((), 1.0)


def test_vectorised_shapes():
    """Fields broadcast over leading axes."""
    x = np.random.default_rng(1).normal(size=(2, 3, 6))
    k1, k2 = kr_fields((True, False, True), x)
    assert k1.shape == k2.shape == (2, 3, 6)
    assert kr_velocity((True, False, True), x, 1.0, np.ones((2, 3))).shape == (2, 3, 6)
