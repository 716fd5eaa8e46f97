"""Exact integration of the Kumpera–Ruiz system for polynomial controls (paper §4).

For polynomial controls u1(t), u2(t) on t ∈ [0, 1] the triangular system
x_N' = u1, x_j' = g_j(x_{j+1}, …, x_N) u2 (see :mod:`.kumpera_ruiz`) is solved by
successive quadratures from x_N down to x_1 (the step from nice-controls to
polynomial-system): every x_j(t) is a polynomial in t, computed exactly by
polynomial products and integrals — no numerical ODE integration.

Basis
-----
Controls and trajectories are expanded in the *shifted Chebyshev* basis
T*_k(t) = T_k(2t − 1) on [0, 1]: the space of degree-D polynomials is the same as
with monomials, but coefficients stay of the size of the values, so products,
integrals and the solver's linear algebra are well conditioned. T*_k(1) = 1, so
x(1) is the sum of the coefficients. :meth:`PolynomialControls.from_monomial`
converts the paper's monomial controls (matlab-controls).

The solver's end points (up to :data:`VALUE_NODE_LIMIT` points) and their Jacobians
(up to :data:`NODE_LIMIT` points) are computed in an equivalent form, by the values of
the same polynomials at Chebyshev–Lobatto points (:meth:`EndpointMap.propagate_at_nodes`):
products there are products of values, and each quadrature is one fixed matrix.

Derivatives
-----------
The Jacobian of x(1) (or of x(t_k)) with respect to the stacked coefficient vector
[u1 coefficients, u2 coefficients] is propagated in forward mode through the same
products (Leibniz rule), so it is exact up to rounding.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
from functools import lru_cache
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike
from numpy.polynomial import chebyshev as cheb
from numpy.polynomial import Chebyshev, Polynomial

from .errors import ConfigurationError, PatternError
from .kumpera_ruiz import (SingularLike, check_degree, kappa2_factors, kr_velocity,
                           normalize_singular, time_degrees)
from .pattern import all_finite, float_array

__all__ = [
    'BASIS',
    'PolynomialControls',
    'KRTrajectory',
    'EndpointMap',
    'endpoint_map',
    'kr_trajectory',
    'endpoint',
    'endpoint_jacobian',
    'trajectory_jacobian',
    'validate_point',
    'MAX_DEGREE',
]

#: Name of the only supported coefficient basis: shifted Chebyshev T_k(2t − 1).
BASIS = 'chebyshev'

#: Largest degree of a control and of a trajectory x_j(t). The products of the
#: quadrature use dense (L, 2L) matrices, so the work grows like L³; the gentle plans of
#: :data:`.pattern.MAX_TRAILERS` singular joints need degree 819.
MAX_DEGREE = 1024


# ---------------------------------------------------------------------------
# Controls
# ---------------------------------------------------------------------------

def _coefficients(values: ArrayLike, name: str) -> np.ndarray:
    """Return a read-only, finite, non-empty 1-D float copy of ``values``."""
    arr = float_array(values, f'{name} coefficients', copy=True)
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigurationError(
            f'{name} coefficients must be a non-empty 1-D sequence, got shape {arr.shape}')
    if arr.size > MAX_DEGREE + 1:
        raise ConfigurationError(
            f'{name} has {arr.size} coefficients; the degree is limited to {MAX_DEGREE}')
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        raise ConfigurationError(f'{name} coefficients are not finite at indices {bad}')
    arr.flags.writeable = False
    return arr


def _clenshaw(row: Sequence[float], t: float) -> float:
    """Evaluate Σ_k row[k] T_k(2t − 1) at one time t in plain floats (Clenshaw)."""
    s2 = 2.0 * (2.0 * t - 1.0)
    b1 = b2 = 0.0
    for c in row[:0:-1]:
        b1, b2 = c + s2 * b1 - b2, b1
    return row[0] + 0.5 * s2 * b1 - b2


@dataclass(frozen=True, eq=False)
class PolynomialControls:
    """Polynomial controls u1(t), u2(t) on t ∈ [0, 1] in the shifted Chebyshev basis.

    Parameters
    ----------
    u1 : array_like, shape (d1 + 1,)
        Coefficients of u1(t) = Σ_k u1[k] T_k(2t − 1) (unit of x_N per unit time).
    u2 : array_like, shape (d2 + 1,)
        Coefficients of u2(t); ``u2 = [b0]`` is the paper's constant u2 = b0.
    basis : str
        Must be ``'chebyshev'`` (:data:`BASIS`).

    Raises
    ------
    ConfigurationError
        Empty, non-1-D, non-numeric or non-finite coefficients, a degree above
        :data:`MAX_DEGREE`, or an unknown basis.

    Notes
    -----
    Instances are immutable (the arrays are read-only copies); ``==`` compares
    coefficients exactly.
    """

    u1: np.ndarray
    u2: np.ndarray
    basis: str = BASIS

    def __post_init__(self) -> None:
        """Validate the basis and freeze read-only copies of the coefficients."""
        if not isinstance(self.basis, str) or self.basis != BASIS:
            raise ConfigurationError(
                f'control basis must be {BASIS!r} (shifted Chebyshev on [0, 1]), '
                f'got {self.basis!r}')
        object.__setattr__(self, 'u1', _coefficients(self.u1, 'u1'))
        object.__setattr__(self, 'u2', _coefficients(self.u2, 'u2'))

    def __eq__(self, other: object) -> bool:
        """Return True for the same basis and exactly equal coefficients."""
        if not isinstance(other, PolynomialControls):
            return NotImplemented
        return (self.basis == other.basis and np.array_equal(self.u1, other.u1)
                and np.array_equal(self.u2, other.u2))

    __hash__ = None  # type: ignore[assignment]

    def at(self, t: float) -> tuple[float, float]:
        """Return u1(t), u2(t) at one time t as plain floats (see :meth:`KRTrajectory.at`).

        Raises
        ------
        ConfigurationError
            The values are not finite (overflow).
        """
        u1, u2 = (_clenshaw(row, float(t)) for row in self._rows)
        if not (math.isfinite(u1) and math.isfinite(u2)):
            raise ConfigurationError('the controls u1(t), u2(t) overflow to non-finite '
                                     'values')
        return u1, u2

    @functools.cached_property
    def _rows(self) -> tuple[list[float], list[float]]:
        return self.u1.tolist(), self.u2.tolist()

    @property
    def degrees(self) -> tuple[int, int]:
        """Degrees (d1, d2) of u1 and u2."""
        return self.u1.size - 1, self.u2.size - 1

    @property
    def size(self) -> int:
        """Number d1 + d2 + 2 of coefficients (length of :attr:`vector`)."""
        return self.u1.size + self.u2.size

    @property
    def vector(self) -> np.ndarray:
        """Stacked coefficients [u1, u2], shape (d1 + d2 + 2,) (a fresh array)."""
        return np.concatenate([self.u1, self.u2])

    @classmethod
    def from_vector(cls, vector: ArrayLike, u1_degree: int) -> 'PolynomialControls':
        """Split a stacked vector [u1 coefficients, u2 coefficients].

        Parameters
        ----------
        vector : array_like, shape (d1 + d2 + 2,)
        u1_degree : int
            d1; the remaining entries are the u2 coefficients.

        Raises
        ------
        ConfigurationError
            A vector that is not 1-D numbers, or a degree that is not an integer
            leaving at least one u2 coefficient.
        """
        vec = float_array(vector, 'coefficient vector')
        u1_degree = check_degree(u1_degree, 'u1_degree')
        if vec.ndim != 1 or not 0 <= u1_degree < vec.size - 1:
            raise ConfigurationError(
                f'cannot split a coefficient vector of shape {vec.shape} with u1 degree '
                f'{u1_degree}: need 1-D with at least {u1_degree + 2} entries')
        return cls(vec[:u1_degree + 1], vec[u1_degree + 1:])

    @classmethod
    def from_monomial(cls, u1: ArrayLike, u2: ArrayLike) -> 'PolynomialControls':
        """Build controls from monomial coefficients u(t) = Σ_k c_k t^k.

        Parameters
        ----------
        u1, u2 : array_like, shapes (d1 + 1,), (d2 + 1,)
            Coefficients of t^0, t^1, … (matlab-controls: u1 = [a2, a3, a4, a5],
            u2 = [a1]).

        Raises
        ------
        ConfigurationError
            As the constructor, or when the conversion overflows.
        """
        c1 = _coefficients(u1, 'u1')
        c2 = _coefficients(u2, 'u2')
        try:
            with np.errstate(all='ignore'):
                out = _monomial_to_chebyshev(c1), _monomial_to_chebyshev(c2)
        except (TypeError, ValueError, ArithmeticError):
            out = None
        if out is None or not all(np.all(np.isfinite(c)) for c in out):
            raise ConfigurationError('monomial coefficients too large: their Chebyshev '
                                     'coefficients overflow')
        return cls(*out)

    def to_monomial(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the monomial coefficients (of t^0, t^1, …) of u1 and u2."""
        return _chebyshev_to_monomial(self.u1), _chebyshev_to_monomial(self.u2)

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return u1(t), u2(t), each of the shape of ``t``.

        Raises
        ------
        ConfigurationError
            Non-numeric or non-finite ``t``, or values that overflow.
        """
        times = _times(t)
        with np.errstate(over='ignore', invalid='ignore'):
            s = 2.0 * times - 1.0
            u1, u2 = cheb.chebval(s, self.u1), cheb.chebval(s, self.u2)
        _finite((u1, u2), 'the controls u1(t), u2(t)')
        return u1, u2


def _times(t: ArrayLike) -> np.ndarray:
    """Return evaluation times as a finite float array (ConfigurationError otherwise)."""
    times = float_array(t, 'times t')
    if not all_finite(times):
        raise ConfigurationError('times t must be finite')
    return times


def _finite(arrays: tuple[np.ndarray, ...], what: str) -> None:
    """Raise ConfigurationError unless every array is finite (an overflow happened)."""
    if not all(all_finite(a) for a in arrays):
        raise ConfigurationError(f'{what} overflow (inputs too large for double precision)')


def _monomial_to_chebyshev(coef: np.ndarray) -> np.ndarray:
    out = Polynomial(coef).convert(kind=Chebyshev, domain=[0.0, 1.0]).coef
    return np.pad(out, (0, max(0, coef.size - out.size)))[:coef.size]


def _chebyshev_to_monomial(coef: np.ndarray) -> np.ndarray:
    out = Chebyshev(coef, domain=[0.0, 1.0]).convert(kind=Polynomial).coef
    return np.pad(out, (0, max(0, coef.size - out.size)))[:coef.size]


# ---------------------------------------------------------------------------
# Chebyshev arithmetic on stacked (value, Jacobian) arrays
# ---------------------------------------------------------------------------

@lru_cache(maxsize=None)
def _integration_matrix(length: int) -> np.ndarray:
    """Matrix (L, L + 1) mapping coefficients of f to those of ∫_0^t f.

    With s = 2t − 1, ∫_0^t f dt' = ½ ∫_{−1}^s f ds' (scale ½, lower bound −1).
    """
    mat = cheb.chebint(np.eye(length), m=1, lbnd=-1.0, scl=0.5, axis=1)
    mat.flags.writeable = False
    return mat


@lru_cache(maxsize=None)
def _product_indices(la: int, lb: int) -> np.ndarray:
    """Gather indices (3, la, la + lb − 1) of the Chebyshev multiplication matrix.

    T_i T_k = ½ (T_{i+k} + T_{|i−k|}), so the coefficient of T_j in T_i · Σ b_k T_k
    is ½ (b_{j−i} + b_{i+j} + [j > 0] b_{i−j}); out-of-range indices point to a
    zero appended to b (index lb).
    """
    i = np.arange(la)[:, None]
    j = np.arange(la + lb - 1)[None, :]
    idx = np.stack(np.broadcast_arrays(j - i, i + j, np.where(j > 0, i - j, -1)))
    idx = np.where((idx >= 0) & (idx < lb), idx, lb)
    idx.flags.writeable = False
    return idx


def _mul_matrix(b: np.ndarray, la: int) -> np.ndarray:
    """Matrix (la, la + len(b) − 1) of multiplication by the Chebyshev series b."""
    padded = np.append(b, 0.0)
    return 0.5 * padded[_product_indices(la, b.size)].sum(axis=0)


def _stacked_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Product of two stacked arrays [value; Jacobian rows] (Leibniz rule).

    Parameters
    ----------
    a, b : numpy.ndarray, shapes (r, la), (r, lb)
        Row 0 holds Chebyshev coefficients, rows 1.. their derivatives with respect
        to the r − 1 active unknowns.

    Returns
    -------
    numpy.ndarray, shape (r, la + lb − 1)
    """
    if b.shape[1] == 1:
        a, b = b, a
    if a.shape[1] == 1:
        # Multiplication by a constant: d(αb) = dα b + α db.
        out = b * a[0, 0]
        if out.shape[0] > 1:
            out[1:] += a[1:, :1] * b[0]
        return out
    # [a; Da] @ M_b gives [ab; Da b]; then add a Db.
    out = a @ _mul_matrix(b[0], a.shape[1])
    if out.shape[0] > 1:
        out[1:] += b[1:] @ _mul_matrix(a[0], b.shape[1])
    return out


# ---------------------------------------------------------------------------
# Precomputed structure per (pattern, degrees)
# ---------------------------------------------------------------------------

#: Most Chebyshev points of :meth:`EndpointMap.propagate_at_nodes` in
#: :meth:`EndpointMap.endpoint_jacobian`: its quadratures are dense (K, K) products, so
#: with derivative rows it becomes the slower form as K grows; above this limit the
#: coefficient form is used (evidence in docs/tuning.md).
NODE_LIMIT = 128
#: Most Chebyshev points of the values form in :meth:`EndpointMap.endpoint` (values
#: alone, no derivative rows, where the values form is the faster one at every K
#: tried). Above it the coefficient form, which keeps no (K, K) table (1.2 MB at this
#: limit, per cached map).
VALUE_NODE_LIMIT = 384


class _NodeTables:
    """Matrices of the values form of the quadratures, for K Chebyshev–Lobatto points.

    With s_k = cos(π k / (K − 1)) and A[k, i] = T_i(s_k), values v = A c; the inverse
    is the discrete cosine transform A⁻¹ = 2 / (K − 1) · diag(1 / γ) Aᵀ diag(w), with
    w and γ equal to ½ and 2 at the first and last index and 1 elsewhere. A row of
    values times ``quadrature`` = A⁻ᵀ · I · Aᵀ (I the first K columns of the
    integration matrix) is the row of values of ∫_0^t: exact for polynomials of degree
    below K − 1, whose integral has degree below K.

    Attributes
    ----------
    count : int
        K.
    quadrature : numpy.ndarray, shape (K, K)
    u1_integral : numpy.ndarray, shape (d1 + 1, K)
        Row i: the values of ∫_0^t T*_i (coefficient row of u1 → values of x_N − p_N).
    u2_values : numpy.ndarray, shape (d2 + 1, K)
        Row i: the values of T*_i.
    """

    def __init__(self, count: int, u1_degree: int, u2_degree: int) -> None:
        points = np.cos(np.pi * np.arange(count) / (count - 1))
        vander = cheb.chebvander(points, count - 1)                 # A, (K, K)
        w = np.ones(count)
        w[[0, -1]] = 0.5
        inverse = (2.0 / (count - 1)) * (vander * w[:, None]).T     # diag(1/γ) Aᵀ diag(w)
        inverse[[0, -1]] *= 0.5
        integral = _integration_matrix(count)[:, :count]            # (K, K + 1) → K cols
        self.count = count
        self.quadrature = inverse.T @ integral @ vander.T
        self.u1_integral = (_integration_matrix(u1_degree + 1)
                            @ cheb.chebvander(points, u1_degree + 1).T)
        self.u2_values = cheb.chebvander(points, u2_degree).T.copy()
        for matrix in (self.quadrature, self.u1_integral, self.u2_values):
            matrix.flags.writeable = False


class EndpointMap:
    """Exact map from (p, control coefficients) to x(t) for one pattern and degrees.

    Built once per (pattern, d1, d2) by :func:`endpoint_map` (cached); its methods do
    no validation, so they are the fast path used by :mod:`.solver`.

    Parameters
    ----------
    flags : tuple of bool, length n
        Prolongation sequence.
    u1_degree, u2_degree : int
        Degrees d1, d2 of the controls.

    Attributes
    ----------
    dimension : int
        N = n + 3.
    degrees : tuple of int, length N
        Degree in t of each x_j(t).
    """

    def __init__(self, flags: tuple[bool, ...], u1_degree: int, u2_degree: int) -> None:
        self.flags = flags
        self.u1_degree = u1_degree
        self.u2_degree = u2_degree
        self.dimension = len(flags) + 3
        self.degrees = time_degrees(flags, u1_degree, u2_degree)
        factors = kappa2_factors(flags)
        # Plan the quadratures x_{N−1}, …, x_1. Each integrand u2 · ∏ x_i is built
        # as a chain of products keyed by its prefix (u2, i_1, i_2, …) with the
        # factor indices in decreasing order, so that integrands sharing the
        # factors of the later singular prolongations reuse the same products.
        # Each step: the coordinate j, the slot of its integrand, and the products
        # (dest, src, factor) first needed by it, prods[dest] = prods[src] · x_factor.
        slots: dict[tuple[int, ...], int] = {(): 0}
        self._steps: list[tuple[int, int, tuple[tuple[int, int, int], ...]]] = []
        for j in range(self.dimension - 2, -1, -1):
            key: tuple[int, ...] = ()
            products = []
            for i in factors[j] or ():
                new = key + (i,)
                if new not in slots:
                    slots[new] = len(slots)
                    products.append((slots[new], slots[key], i))
                key = new
            self._steps.append((j, slots[key], tuple(products)))
        self._slot_count = len(slots)
        # Warm the caches of the matrices used at every evaluation.
        _integration_matrix(u1_degree + 1)
        for j in range(self.dimension - 1):
            _integration_matrix(self.degrees[j])
        self._nodes: _NodeTables | None = None

    def _node_tables(self) -> '_NodeTables':
        if self._nodes is None:
            self._nodes = _NodeTables(max(self.degrees) + 1, self.u1_degree, self.u2_degree)
        return self._nodes

    # -- core propagation ---------------------------------------------------

    def propagate(self, p: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                  mode: int = 0) -> list[np.ndarray]:
        """Integrate the system and return the stacked coefficients of every x_j.

        Parameters
        ----------
        p : numpy.ndarray, shape (N,)
            Start point x(0).
        c1, c2 : numpy.ndarray, shapes (d1 + 1,), (d2 + 1,)
            Chebyshev coefficients of u1 and u2.
        mode : {0, 1, 2}
            0: values only; 1: also derivatives with respect to c1; 2: with respect
            to [c1, c2].

        Returns
        -------
        list of numpy.ndarray, length N
            Entry j has shape (1 + m, deg x_j + 1): row 0 the coefficients of
            x_j(t), rows 1.. their derivatives with respect to the m active unknowns
            (m = 0, d1 + 1 or d1 + d2 + 2).
        """
        m1 = c1.size if mode else 0
        m2 = c2.size if mode == 2 else 0
        rows = 1 + m1 + m2
        # Step 1: the controls as stacked arrays (value row, identity derivative).
        u1 = np.zeros((rows, c1.size))
        u1[0] = c1
        u2 = np.zeros((rows, c2.size))
        u2[0] = c2
        if m1:
            u1[1:1 + m1] = np.eye(m1)
        if m2:
            u2[1 + m1:] = np.eye(m2)
        xs: list[np.ndarray] = [None] * self.dimension   # type: ignore[list-item]
        # Step 2: x_N = p_N + ∫_0^t u1.
        last = u1 @ _integration_matrix(c1.size)
        last[0, 0] += p[-1]
        xs[-1] = last
        # Step 3: x_j = p_j + ∫_0^t u2 ∏ x_i, from j = N − 1 down to 1; the
        # integrand of x_j only involves already computed x_i (i > j).
        prods: list[np.ndarray] = [None] * self._slot_count   # type: ignore[list-item]
        prods[0] = u2
        for j, slot, products in self._steps:
            for dest, src, factor in products:
                prods[dest] = _stacked_product(prods[src], xs[factor])
            integrand = prods[slot]
            xj = integrand @ _integration_matrix(integrand.shape[1])
            xj[0, 0] += p[j]
            xs[j] = xj
        return xs

    def propagate_at_nodes(self, p: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                           mode: int = 0) -> list[np.ndarray]:
        """Integrate the system as :meth:`propagate`, in values at Chebyshev points.

        The same polynomials, each held by its values at the K = max deg x_j + 1
        Chebyshev–Lobatto points t_k = (1 + cos(π k / (K − 1))) / 2 (t_0 = 1), which
        determine every x_j and every integrand exactly (their degrees are below K):
        a product is then a product of values (Leibniz rule for the derivative rows)
        and a quadrature one matrix product (:class:`_NodeTables`). Fewer and
        cheaper array operations than the coefficient form; the results agree with it
        to rounding (relative differences of 1e-16 to 1e-14, test/test_quadrature.py).

        Returns
        -------
        list of numpy.ndarray, length N
            Entry j has shape (1 + m, K): row 0 the values of x_j at the points, rows
            1.. their derivatives (m as in :meth:`propagate`).
        """
        tables = self._node_tables()
        m1 = c1.size if mode else 0
        m2 = c2.size if mode == 2 else 0
        rows = 1 + m1 + m2
        # Step 1: x_N = p_N + ∫_0^t u1, linear in c1: its values and derivative rows.
        last = np.zeros((rows, tables.count))
        last[0] = c1 @ tables.u1_integral
        last[0] += p[-1]
        if m1:
            last[1:1 + m1] = tables.u1_integral
        u2 = np.zeros((rows, tables.count))
        u2[0] = c2 @ tables.u2_values
        if m2:
            u2[1 + m1:] = tables.u2_values
        xs: list[np.ndarray] = [None] * self.dimension   # type: ignore[list-item]
        xs[-1] = last
        # Step 2: x_j = p_j + ∫_0^t u2 ∏ x_i, products of values, as in propagate.
        prods: list[np.ndarray] = [None] * self._slot_count   # type: ignore[list-item]
        prods[0] = u2
        quadrature = tables.quadrature
        for j, slot, products in self._steps:
            for dest, src, factor in products:
                a, b = prods[src], xs[factor]
                out = a * b[0]
                if rows > 1:
                    out[1:] += a[0] * b[1:]
                prods[dest] = out
            xj = prods[slot] @ quadrature
            xj[0] += p[j]
            xs[j] = xj
        return xs

    # -- convenience --------------------------------------------------------

    def endpoint(self, p: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
        """Return x(1), shape (N,).

        Up to :data:`VALUE_NODE_LIMIT` points the values at the point t_0 = 1
        (:meth:`propagate_at_nodes`), above the sums of the coefficients (T_k(1) = 1).
        """
        if max(self.degrees) < VALUE_NODE_LIMIT:
            xs = self.propagate_at_nodes(p, c1, c2, 0)
            return np.array([x[0, 0] for x in xs])
        xs = self.propagate(p, c1, c2, 0)
        return np.array([x[0].sum() for x in xs])

    def endpoint_jacobian(self, p: np.ndarray, c1: np.ndarray, c2: np.ndarray,
                          mode: int = 2) -> tuple[np.ndarray, np.ndarray]:
        """Return x(1), shape (N,), and its Jacobian, shape (N, m).

        ``mode`` 1 differentiates with respect to c1 only (m = d1 + 1), 2 with respect
        to [c1, c2] (m = d1 + d2 + 2). In values at Chebyshev points
        (:meth:`propagate_at_nodes`) up to :data:`NODE_LIMIT` points, where that is the
        faster form; above, in coefficients (T_k(1) = 1: x(1) is their sum).
        """
        if max(self.degrees) < NODE_LIMIT:
            xs = self.propagate_at_nodes(p, c1, c2, mode)
            ends = np.array([x[:, 0] for x in xs])
        else:
            xs = self.propagate(p, c1, c2, mode)
            ends = np.array([x.sum(axis=1) for x in xs])
        return ends[:, 0], ends[:, 1:]

    def coefficients(self, p: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
        """Return the Chebyshev coefficients of x(t), zero-padded, shape (N, L)."""
        xs = self.propagate(p, c1, c2, 0)
        out = np.zeros((self.dimension, max(self.degrees) + 1))
        for j, x in enumerate(xs):
            out[j, :x.shape[1]] = x[0]
        return out


def endpoint_map(singular: SingularLike, u1_degree: int, u2_degree: int) -> EndpointMap:
    """Return the cached :class:`EndpointMap` of a pattern and control degrees.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    u1_degree, u2_degree : int
        Degrees d1, d2 ≥ 0 of u1 and u2.

    Raises
    ------
    ConfigurationError
        Degrees that are not integers >= 0, or a trajectory degree above
        :data:`MAX_DEGREE`.
    """
    flags = normalize_singular(singular)
    try:
        d1 = check_degree(u1_degree, 'u1_degree')
        d2 = check_degree(u2_degree, 'u2_degree')
    except ConfigurationError:
        raise ConfigurationError(f'control degrees must be integers >= 0, got '
                                 f'{u1_degree!r}, {u2_degree!r}') from None
    if d1 > MAX_DEGREE or d2 > MAX_DEGREE or max(time_degrees(flags, d1, d2)) > MAX_DEGREE:
        raise ConfigurationError(
            f'control degrees ({d1}, {d2}) with {len(flags)} joints give trajectories of '
            f'degree above {MAX_DEGREE}')
    return _endpoint_map(flags, d1, d2)


@lru_cache(maxsize=256)
def _endpoint_map(flags: tuple[bool, ...], d1: int, d2: int) -> EndpointMap:
    return EndpointMap(flags, d1, d2)


# ---------------------------------------------------------------------------
# Public functions with validation
# ---------------------------------------------------------------------------

def validate_point(point: ArrayLike, flags: tuple[bool, ...],
                   name: str = 'p') -> np.ndarray:
    """Check and convert one point of KR coordinates.

    Parameters
    ----------
    point : array_like, shape (N,)
    flags : tuple of bool, length n
        Pattern, fixing N = n + 3.
    name : str
        Name used in error messages.

    Returns
    -------
    numpy.ndarray, shape (N,), float64
        A fresh copy.

    Raises
    ------
    ConfigurationError
        Not numbers, not one-dimensional, or not finite.
    PatternError
        Length different from n + 3.
    """
    arr = float_array(point, name, copy=True)        # a copy: callers may freeze it
    if arr.ndim != 1:
        raise ConfigurationError(f'{name} must be one-dimensional, got shape {arr.shape}')
    dim = len(flags) + 3
    if arr.size != dim:
        raise PatternError(
            f'{name} has {arr.size} KR coordinates but the pattern has {len(flags)} joints '
            f'(N = n + 3 = {dim})')
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr)).tolist()
        raise ConfigurationError(f'{name} has non-finite entries at indices {bad}')
    return arr


def _check_controls(controls: PolynomialControls) -> PolynomialControls:
    if not isinstance(controls, PolynomialControls):
        raise ConfigurationError(
            f'controls must be a PolynomialControls, got {type(controls).__name__}')
    return controls


@dataclass(frozen=True, eq=False)
class KRTrajectory:
    """Solution x(t), t ∈ [0, 1], of the KR system for polynomial controls.

    Attributes
    ----------
    singular : tuple of bool, length n
        Prolongation sequence.
    start : numpy.ndarray, shape (N,)
        x(0) = p.
    controls : PolynomialControls
    coefficients : numpy.ndarray, shape (N, L)
        Shifted Chebyshev coefficients of x_1(t)..x_N(t), zero-padded to the largest
        length L = max degree + 1.
    degrees : tuple of int, length N
        Degree in t of each x_j.
    """

    singular: tuple[bool, ...]
    start: np.ndarray
    controls: PolynomialControls
    coefficients: np.ndarray
    degrees: tuple[int, ...]

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """Evaluate x(t).

        Parameters
        ----------
        t : array_like, shape (...)
            Times in [0, 1] (values outside are the polynomial continuation).

        Returns
        -------
        numpy.ndarray, shape (..., N)

        Raises
        ------
        ConfigurationError
            Non-numeric or non-finite ``t``, or values that overflow.
        """
        times = _times(t)
        with np.errstate(over='ignore', invalid='ignore'):
            s = 2.0 * times - 1.0
            x = np.moveaxis(cheb.chebval(s, self.coefficients.T), 0, -1)
        _finite((x,), 'the trajectory x(t)')
        return x

    def state_and_controls(self, t: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate x(t), u1(t) and u2(t) together for times t of shape (m,).

        One Chebyshev–Vandermonde matrix serves all of them (faster than
        ``self(t)`` and :meth:`PolynomialControls.evaluate` apart, equal to rounding).

        Returns
        -------
        x : numpy.ndarray, shape (m, N)
        u1, u2 : numpy.ndarray, shape (m,)

        Raises
        ------
        ConfigurationError
            Non-numeric, non-finite or not one-dimensional ``t``, or values that overflow.
        """
        times = _times(t)
        if times.ndim != 1:
            raise ConfigurationError(f'times t must be one-dimensional, got shape '
                                     f'{times.shape}')
        stacked = self._stacked_coefficients
        with np.errstate(over='ignore', invalid='ignore'):
            values = cheb.chebvander(2.0 * times - 1.0, stacked.shape[0] - 1) @ stacked
        _finite((values,), 'the trajectory x(t) or the controls u1(t), u2(t)')
        dim = self.coefficients.shape[0]
        return values[:, :dim], values[:, dim], values[:, dim + 1]

    @functools.cached_property
    def _stacked_coefficients(self) -> np.ndarray:
        """Coefficients of x_1..x_N, u1, u2 as columns, zero-padded, shape (width, N + 2)."""
        u1, u2 = self.controls.u1, self.controls.u2
        width = max(self.coefficients.shape[1], u1.size, u2.size)
        out = np.zeros((width, self.coefficients.shape[0] + 2))
        out[:self.coefficients.shape[1], :-2] = self.coefficients.T
        out[:u1.size, -2] = u1
        out[:u2.size, -1] = u2
        out.flags.writeable = False
        return out

    def at(self, t: float) -> list[float]:
        """Evaluate x(t) at one time t in plain floats (Clenshaw's recurrence).

        For the sequential root searches along a segment, where one point is evaluated
        at a time: about 5 µs for two trailers against 30 µs for ``self(t)`` (numpy's
        overhead on one point). Values are those of ``self(t)`` to rounding.

        Raises
        ------
        ConfigurationError
            The value is not finite (overflow).
        """
        time = float(t)
        out = [_clenshaw(row, time) for row in self._coefficient_rows]
        if not all(math.isfinite(v) for v in out):
            raise ConfigurationError('the trajectory x(t) overflows to non-finite values')
        return out

    @functools.cached_property
    def _coefficient_rows(self) -> list[list[float]]:
        rows = self.coefficients.tolist()
        return [row[:degree + 1] for row, degree in zip(rows, self.degrees)]

    def derivative(self, t: np.ndarray) -> np.ndarray:
        """Evaluate x'(t) (derivative of the polynomials), shape (..., N)."""
        times = _times(t)
        with np.errstate(over='ignore', invalid='ignore'):
            s = 2.0 * times - 1.0
            der = cheb.chebder(self.coefficients, m=1, scl=2.0, axis=1)
            out = np.moveaxis(cheb.chebval(s, der.T), 0, -1)
        _finite((out,), "the derivative x'(t)")
        return out

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """Evaluate κ1(x(t)) u1(t) + κ2(x(t)) u2(t), shape (..., N).

        Equal to :meth:`derivative` up to rounding; provided as a check.
        """
        u1, u2 = self.controls.evaluate(t)
        return kr_velocity(self.singular, self(t), u1, u2)

    def u1(self, t: np.ndarray) -> np.ndarray:
        """Evaluate the first control at t (same shape as ``t``)."""
        return self.controls.evaluate(t)[0]

    def u2(self, t: np.ndarray) -> np.ndarray:
        """Evaluate the second control at t (same shape as ``t``)."""
        return self.controls.evaluate(t)[1]

    @property
    def end(self) -> np.ndarray:
        """x(1), shape (N,)."""
        return self.coefficients.sum(axis=1)


def kr_trajectory(singular: SingularLike, p: ArrayLike,
                  controls: PolynomialControls) -> KRTrajectory:
    """Integrate x' = κ1 u1 + κ2 u2 exactly from x(0) = p for polynomial controls.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p : array_like, shape (N,)
        Start point in KR coordinates.
    controls : PolynomialControls

    Returns
    -------
    KRTrajectory

    Raises
    ------
    PatternError, ConfigurationError
        On inconsistent or non-finite inputs, degrees above :data:`MAX_DEGREE`, or a
        trajectory that overflows.
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    controls = _check_controls(controls)
    emap = endpoint_map(flags, *controls.degrees)
    with np.errstate(over='ignore', invalid='ignore'):
        coef = emap.coefficients(start, controls.u1, controls.u2)
    _finite((coef,), 'the trajectory coefficients')
    coef.flags.writeable = False
    start.flags.writeable = False
    return KRTrajectory(flags, start, controls, coef, emap.degrees)


def endpoint(singular: SingularLike, p: ArrayLike,
             controls: PolynomialControls) -> np.ndarray:
    """Return x(1) for x(0) = p and polynomial controls.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p : array_like, shape (N,)
    controls : PolynomialControls

    Returns
    -------
    numpy.ndarray, shape (N,)

    Raises
    ------
    PatternError, ConfigurationError
        As :func:`kr_trajectory`.
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    controls = _check_controls(controls)
    emap = endpoint_map(flags, *controls.degrees)
    with np.errstate(over='ignore', invalid='ignore'):
        x1 = emap.endpoint(start, controls.u1, controls.u2)
    _finite((x1,), 'the end point x(1)')
    return x1


def endpoint_jacobian(singular: SingularLike, p: ArrayLike,
                      controls: PolynomialControls) -> tuple[np.ndarray, np.ndarray]:
    """Return x(1) and its exact Jacobian with respect to [u1 coeffs, u2 coeffs].

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p : array_like, shape (N,)
    controls : PolynomialControls
        Degrees (d1, d2).

    Returns
    -------
    x1 : numpy.ndarray, shape (N,)
    jacobian : numpy.ndarray, shape (N, d1 + d2 + 2)
        ``jacobian[j, k]`` = ∂x_{j+1}(1)/∂c_k with c = ``controls.vector``.

    Raises
    ------
    PatternError, ConfigurationError
        As :func:`kr_trajectory`.
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    controls = _check_controls(controls)
    emap = endpoint_map(flags, *controls.degrees)
    with np.errstate(over='ignore', invalid='ignore'):
        x1, jac = emap.endpoint_jacobian(start, controls.u1, controls.u2, 2)
    _finite((x1, jac), 'the end point x(1) and its Jacobian')
    return x1, jac


def trajectory_jacobian(singular: SingularLike, p: ArrayLike,
                        controls: PolynomialControls,
                        t: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Return x(t_k) and its exact Jacobian with respect to [u1 coeffs, u2 coeffs].

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p : array_like, shape (N,)
    controls : PolynomialControls
    t : array_like, shape (K,)
        Nodes in [0, 1].

    Returns
    -------
    x : numpy.ndarray, shape (K, N)
    jacobian : numpy.ndarray, shape (K, N, d1 + d2 + 2)

    Raises
    ------
    PatternError, ConfigurationError
        As :func:`kr_trajectory`; nodes that are not a finite 1-D array.
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    controls = _check_controls(controls)
    nodes = np.atleast_1d(float_array(t, 'nodes t'))
    if nodes.ndim != 1 or not np.all(np.isfinite(nodes)):
        raise ConfigurationError(f'nodes t must be a finite 1-D array, got {t!r}')
    emap = endpoint_map(flags, *controls.degrees)
    with np.errstate(over='ignore', invalid='ignore'):
        xs = emap.propagate(start, controls.u1, controls.u2, 2)
        # Evaluate each stacked polynomial at the nodes: V (K, L) @ stacked.T (L, 1 + m).
        vander = cheb.chebvander(2.0 * nodes - 1.0, max(emap.degrees))
        out = np.stack([vander[:, :x.shape[1]] @ x.T for x in xs], axis=1)  # (K, N, 1+m)
    _finite((out,), 'the trajectory x(t) and its Jacobian')
    return out[..., 0], out[..., 1:]
