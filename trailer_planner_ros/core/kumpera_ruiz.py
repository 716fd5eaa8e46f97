"""Kumpera–Ruiz normal forms κ^N = σ_n ∘ … ∘ σ_1(κ³) on R^N, N = n + 3 (paper §1).

The Pfaff–Darboux form on R³ is κ³ = (∂/∂x3, x3 ∂/∂x2 + ∂/∂x1). For k = 4..N the
k-th coordinate is added by the prolongation σ_{k−3} chosen by joint i = k − 3:

* regular, R_0 (ieee-regular-prolongation with c_k = 0):
  κ1^k = ∂/∂x_k,  κ2^k = x_k κ1^{k−1} + κ2^{k−1} = x_k ∂/∂x_{k−1} + κ2^{k−1};
* singular, S (ieee-singular-prolongation):
  κ1^k = ∂/∂x_k,  κ2^k = κ1^{k−1} + x_k κ2^{k−1} = ∂/∂x_{k−1} + x_k κ2^{k−1};

where the fields of R^{k−1} are lifted to R^k with a zero last component
(notation not-ieee-lift). The control system x' = κ1^N u1 + κ2^N u2 is triangular
(§4): x_N' = u1 and x_j' = g_j(x_{j+1}, …, x_N) u2 for j < N.

Two facts follow from the recursion and are used by the quadrature
(:mod:`.quadrature`):

* every g_j (j < N) is a single square-free monomial with coefficient 1 — a regular
  prolongation writes the monomial x_k into the empty slot k − 1, a singular one
  writes 1 there and multiplies every lower slot by x_k;
* exactly one g_j is the constant 1: g_1 when no joint is singular, otherwise
  g_{k*−1} where k* is the coordinate of the last singular joint. This is the
  *u2-coordinate*: x_{j*}(1) − x_{j*}(0) = ∫ u2, whatever u1.

Indices in the mathematics are 1-based (x_1..x_N); arrays and the values returned by
the functions of this module are 0-based (x[..., 0] is x_1).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence, Union

import numpy as np

from .errors import ConfigurationError, PatternError
from .pattern import MAX_TRAILERS, Pattern, float_array

__all__ = [
    'SingularLike',
    'normalize_singular',
    'kr_dimension',
    'kr_fields',
    'kr_velocity',
    'u2_coordinate',
    'kappa2_polynomials',
    'kappa2_factors',
    'time_degrees',
    'endpoint_u1_degrees',
]

#: What the functions accept as a prolongation sequence: a :class:`Pattern` (its
#: branch is irrelevant here) or one bool per joint 1..n (True = singular, S).
SingularLike = Union[Pattern, Sequence[bool]]

#: A polynomial as a tuple of monomials (coefficient, exponents of x_1..x_N).
Polynomial = tuple[tuple[float, tuple[int, ...]], ...]


def normalize_singular(singular: SingularLike) -> tuple[bool, ...]:
    """Return the prolongation sequence as a tuple of bools, one per joint 1..n.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
        ``singular[i - 1]`` is True when joint i uses the singular prolongation S.

    Returns
    -------
    tuple of bool, length n

    Raises
    ------
    PatternError
        When ``singular`` is not a sequence, one entry is not a bool, or there are
        more than :data:`.pattern.MAX_TRAILERS` joints.
    """
    if isinstance(singular, Pattern):
        return singular.singular
    if isinstance(singular, (str, bytes)) or not hasattr(singular, '__len__'):
        raise PatternError(
            f'singular flags must be a sequence of bools (one per joint), got {singular!r}')
    try:
        count = len(singular)
    except TypeError:
        raise PatternError(f'singular flags must be a sequence of bools (one per joint), '
                           f'got {singular!r}') from None
    if count > MAX_TRAILERS:
        raise PatternError(f'{count} singular flags (joints) given; at most {MAX_TRAILERS} '
                           f'trailers are supported')
    if isinstance(singular, tuple) and all(type(flag) is bool for flag in singular):
        return singular
    flags = []
    for i, flag in enumerate(singular):
        if not isinstance(flag, (bool, np.bool_)):
            raise PatternError(f'singular flag of joint {i + 1} must be a bool, got {flag!r}')
        flags.append(bool(flag))
    return tuple(flags)


def kr_dimension(singular: SingularLike) -> int:
    """Return N = n + 3, the dimension of the Kumpera–Ruiz normal form."""
    return len(normalize_singular(singular)) + 3


def u2_coordinate(singular: SingularLike) -> int:
    """Return the 0-based index j* of the coordinate whose velocity is exactly u2.

    With k* the 1-based coordinate of the last singular prolongation (joint
    i* = k* − 3), x_{k*−1}' = u2, i.e. j* = k* − 2 = i* + 1 (0-based); with no
    singular joint x_1' = u2 and j* = 0.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n

    Returns
    -------
    int
        0-based index in 0..n+1.

    Examples
    --------
    >>> u2_coordinate((False, True))    # two trailers, S(R_0(κ³)): x4' = u2
    3
    """
    flags = normalize_singular(singular)
    last = max((i + 1 for i, flag in enumerate(flags) if flag), default=0)
    return last + 1 if last else 0


def kr_fields(singular: SingularLike, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the Kumpera–Ruiz fields κ1^N and κ2^N at one or many points.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
        Prolongation sequence (True = S, False = R_0) of joints 1..n.
    x : array_like, shape (..., N)
        KR coordinates x_1..x_N, N = n + 3.

    Returns
    -------
    kappa1, kappa2 : numpy.ndarray, shape (..., N)
        Components of κ1^N = ∂/∂x_N and of κ2^N (whose last component is 0).

    Raises
    ------
    PatternError
        When the last axis of ``x`` is not n + 3.
    ConfigurationError
        When ``x`` is not numbers or not finite, or κ2 overflows.
    """
    flags = normalize_singular(singular)
    x = float_array(x, 'KR points x')
    dim = len(flags) + 3
    if x.ndim == 0 or x.shape[-1] != dim:
        raise PatternError(f'pattern with {len(flags)} joints needs points with {dim} KR '
                           f'coordinates on the last axis, got shape {x.shape}')
    if not np.all(np.isfinite(x)):
        raise ConfigurationError('KR points x have non-finite entries')
    with np.errstate(over='ignore', invalid='ignore'):
        kappa1, kappa2 = _kr_fields(flags, x)
    if not np.all(np.isfinite(kappa2)):
        raise ConfigurationError('kappa2 overflows at these KR points (products of huge '
                                 'coordinates)')
    return kappa1, kappa2


def _kr_fields(flags: tuple[bool, ...], x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    kappa1 = np.zeros_like(x)
    kappa1[..., -1] = 1.0
    # Pfaff–Darboux form κ2³ = ∂/∂x1 + x3 ∂/∂x2 (0-based slots 0, 1).
    kappa2 = np.zeros_like(x)
    kappa2[..., 0] = 1.0
    kappa2[..., 1] = x[..., 2]
    # Prolongations k = 4..N (0-based coordinate k − 1). Before step k the lifted
    # κ2^{k−1} has zero components k − 1..N (0-based k − 2..), so each step only
    # writes slot k − 2 (and, for S, rescales the slots below it).
    for joint, flag in enumerate(flags, start=1):
        k = joint + 3
        xk = x[..., k - 1]
        if flag:
            # ieee-singular-prolongation: κ2^k = ∂/∂x_{k−1} + x_k κ2^{k−1}.
            kappa2[..., :k - 2] *= xk[..., None]
            kappa2[..., k - 2] = 1.0
        else:
            # ieee-regular-prolongation, c_k = 0: κ2^k = x_k ∂/∂x_{k−1} + κ2^{k−1}.
            kappa2[..., k - 2] = xk
    return kappa1, kappa2


def kr_velocity(singular: SingularLike, x: np.ndarray, u1: np.ndarray,
                u2: np.ndarray) -> np.ndarray:
    """Evaluate x' = κ1^N(x) u1 + κ2^N(x) u2 (kumpera-ruiz-control-system).

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    x : array_like, shape (..., N)
    u1, u2 : array_like, broadcastable to shape (...)

    Returns
    -------
    numpy.ndarray, shape (..., N)

    Raises
    ------
    PatternError
        When the last axis of ``x`` is not n + 3.
    ConfigurationError
        Non-numeric or non-finite ``x``, ``u1``, ``u2``, shapes that do not broadcast,
        or an overflowing velocity.
    """
    kappa1, kappa2 = kr_fields(singular, x)
    u1 = float_array(u1, 'u1')[..., None]
    u2 = float_array(u2, 'u2')[..., None]
    if not (np.all(np.isfinite(u1)) and np.all(np.isfinite(u2))):
        raise ConfigurationError('controls u1, u2 must be finite')
    try:
        with np.errstate(over='ignore', invalid='ignore'):
            out = kappa1 * u1 + kappa2 * u2
    except ValueError as exc:
        raise ConfigurationError(f'x, u1 and u2 do not broadcast: {exc}') from None
    if not np.all(np.isfinite(out)):
        raise ConfigurationError('the KR velocity overflows at these points and controls')
    return out


def kappa2_polynomials(singular: SingularLike) -> tuple[Polynomial, ...]:
    """Return the components g_1..g_N of κ2^N as explicit polynomials.

    The prolongation formulas are applied symbolically (a polynomial is a mapping
    from exponent tuples to coefficients), without using the monomial shortcut.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n

    Returns
    -------
    tuple of length N
        Entry j (0-based) is g_{j+1} as a tuple of ``(coefficient, exponents)``
        monomials with ``exponents`` of length N (exponent of x_1..x_N); the last
        entry (g_N) is the empty tuple, the zero polynomial.
    """
    return _kappa2_polynomials(normalize_singular(singular))


@lru_cache(maxsize=None)
def _kappa2_polynomials(flags: tuple[bool, ...]) -> tuple[Polynomial, ...]:
    dim = len(flags) + 3

    def monomial(*indices: int) -> dict[tuple[int, ...], float]:
        exps = [0] * dim
        for i in indices:
            exps[i] += 1
        return {tuple(exps): 1.0}

    def times(poly: dict, index: int) -> dict:
        out = {}
        for exps, coef in poly.items():
            new = list(exps)
            new[index] += 1
            out[tuple(new)] = coef
        return out

    def add(a: dict, b: dict) -> dict:
        out = dict(a)
        for exps, coef in b.items():
            out[exps] = out.get(exps, 0.0) + coef
        return {e: c for e, c in out.items() if c != 0.0}

    # κ2³ = 1·∂/∂x1 + x3 ∂/∂x2; components beyond the current dimension are zero.
    comps: list[dict] = [monomial(), monomial(2), {}] + [{} for _ in range(dim - 3)]
    for joint, flag in enumerate(flags, start=1):
        k = joint + 3                                   # 1-based new coordinate
        if flag:
            # S: κ2^k = κ1^{k−1} + x_k κ2^{k−1}, with κ1^{k−1} = ∂/∂x_{k−1}.
            comps = [times(c, k - 1) for c in comps]
            comps[k - 2] = add(comps[k - 2], monomial())
        else:
            # R_0: κ2^k = x_k κ1^{k−1} + κ2^{k−1}.
            comps[k - 2] = add(comps[k - 2], monomial(k - 1))
    return tuple(tuple(sorted((c, e) for e, c in comp.items())) for comp in comps)


def kappa2_factors(singular: SingularLike) -> tuple[tuple[int, ...] | None, ...]:
    """Return each g_j as the 0-based indices of the coordinates it multiplies.

    Every g_j (j < N) is a square-free monomial with coefficient 1, so it is
    described by the set of coordinates in it: ``()`` means g_j = 1 (the
    u2-coordinate). The indices are sorted in decreasing order.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n

    Returns
    -------
    tuple of length N
        Entry j is a tuple of 0-based indices, all > j (triangular form, §4), or
        ``None`` for the last coordinate (x_N' = u1).
    """
    return _kappa2_factors(normalize_singular(singular))


@lru_cache(maxsize=None)
def _kappa2_factors(flags: tuple[bool, ...]) -> tuple[tuple[int, ...] | None, ...]:
    polys = _kappa2_polynomials(flags)
    out: list[tuple[int, ...] | None] = []
    for j, poly in enumerate(polys):
        if j == len(polys) - 1:
            assert poly == (), 'κ2 has a nonzero last component'
            out.append(None)
            continue
        # The recursion guarantees one monomial with coefficient 1 and exponents 0/1.
        assert len(poly) == 1 and poly[0][0] == 1.0, f'g_{j + 1} is not a monomial'
        exps = poly[0][1]
        assert max(exps) <= 1 and not any(exps[: j + 1]), f'g_{j + 1} is not triangular'
        out.append(tuple(sorted((i for i, e in enumerate(exps) if e), reverse=True)))
    return tuple(out)


def time_degrees(singular: SingularLike, u1_degree: int, u2_degree: int) -> tuple[int, ...]:
    """Return the degree in t of each x_j(t) for polynomial controls.

    x_N = p_N + ∫u1 has degree d1 + 1 and x_j = p_j + ∫ g_j(x) u2 has degree
    1 + d2 + Σ_{i in g_j} deg x_i (exact for nonzero leading coefficients).

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    u1_degree, u2_degree : int
        Degrees d1, d2 ≥ 0 of the controls.

    Returns
    -------
    tuple of int, length N

    Raises
    ------
    ConfigurationError
        A degree that is not an integer >= 0.
    """
    return _time_degrees(normalize_singular(singular), check_degree(u1_degree, 'u1_degree'),
                         check_degree(u2_degree, 'u2_degree'))


def check_degree(value: object, name: str) -> int:
    """Return ``value`` as an int if it is an integer >= 0, else raise ConfigurationError."""
    if isinstance(value, (bool, np.bool_)):
        raise ConfigurationError(f'{name} must be an integer >= 0, got {value!r}')
    try:
        integer = int(value)  # type: ignore[call-overload]
        ok = integer == value and integer >= 0
    except (TypeError, ValueError, OverflowError):
        ok = False
    if not ok:
        raise ConfigurationError(f'{name} must be an integer >= 0, got {value!r}')
    return integer


@lru_cache(maxsize=None)
def _time_degrees(flags: tuple[bool, ...], d1: int, d2: int) -> tuple[int, ...]:
    factors = _kappa2_factors(flags)
    dim = len(factors)
    deg = [0] * dim
    deg[-1] = d1 + 1
    for j in range(dim - 2, -1, -1):
        deg[j] = 1 + d2 + sum(deg[i] for i in factors[j] or ())
    return tuple(deg)


def endpoint_u1_degrees(singular: SingularLike) -> tuple[int, ...]:
    """Return the degree of each x_j(1) as a polynomial in the coefficients of u1.

    For a constant u2 = b0 ≠ 0 (nice-controls) x_N(1) is affine in the u1
    coefficients and x_j(1) = p_j + b0 ∫ g_j(x) has degree Σ_{i in g_j} deg x_i;
    the u2-coordinate has degree 0. This is the structural degree: the leading
    homogeneous part does not depend on p_j (j ≠ j*) and is a nonzero polynomial
    for generic data; the solver still checks ranks and leading coefficients.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n

    Returns
    -------
    tuple of int, length N
        Entry j is the degree of equation x_{j+1}(1) = q_{j+1}.
    """
    return _endpoint_u1_degrees(normalize_singular(singular))


@lru_cache(maxsize=None)
def _endpoint_u1_degrees(flags: tuple[bool, ...]) -> tuple[int, ...]:
    factors = _kappa2_factors(flags)
    dim = len(factors)
    deg = [0] * dim
    deg[-1] = 1
    for j in range(dim - 2, -1, -1):
        deg[j] = sum(deg[i] for i in factors[j] or ())
    return tuple(deg)
