"""Steering the Kumpera–Ruiz system between two points (paper §4–§5).

Minimal plan
------------
With the nice-controls of §4, u2 = b0 constant and u1 a polynomial of degree n + 1
(n + 2 coefficients), the N = n + 3 end conditions x(1) = q form the
polynomial-system of §4 in N unknowns. It is solved in three steps:

1. The u2-coordinate x_{j*} (:func:`.kumpera_ruiz.u2_coordinate`) has x_{j*}' = u2,
   so b0 = q_{j*} − p_{j*}. b0 = 0 is the abnormal case the method excludes
   (:class:`UnreachableError`, the caller inserts a via point).
2. With b0 fixed, equation j is a polynomial in the u1 coefficients a of the
   structural degree :func:`.kumpera_ruiz.endpoint_u1_degrees`. The equations of
   degree 1 are solved exactly from one evaluation of x(1) and of its Jacobian at
   a = 0 (an affine map is its own linearisation).
3. The remaining equations:

   * none (every regular pattern, and e.g. (S, R)): one linear solve, method
     ``'linear'``;
   * exactly one quadratic (two trailers (R, S), (S, S); three trailers when the
     car's joint is regular, NOTES.md item 9): the linear equations leave a line
     a = a_p + s v; the quadratic restricted to it is α s² + β s + γ, whose three
     coefficients are read exactly from three evaluations; both real roots are
     returned (methods ``'quadratic-root-0'``, ``'quadratic-root-1'``), a negative
     discriminant raises :class:`UnreachableError` (§5: the reachability parabola);
   * otherwise (three trailers with a singular car joint: a quadratic and a cubic;
     larger n): Newton's method with the exact Jacobian from deterministic seeds on
     the affine set of the linear equations, methods ``'newton-seed-k'``.

Every solution is checked: max_j |x_j(1) − q_j| ≤ tolerance · max(1, |p|∞, |q|∞).

Meeting points
--------------
A minimal plan does not reach every goal in one segment (the abnormal case, a negative
discriminant, a system with no real solution). :func:`meeting_points` splits the
motion into two minimal segments that are exact by construction: minimal controls from
p and from q (the latter run backwards) whose end points coincide, found by
minimum-norm Gauss–Newton on the 2(n + 3) coefficients of both.

Projection
----------
:func:`project_to_endpoint` corrects an over-parametrised coefficient vector (u1 and
u2 of any degrees) by minimum-norm Gauss–Newton steps until x(1) = q; a gentle-plan
optimiser uses it to keep the end point exact at every iterate.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
import math
from typing import Callable, Iterator

import numpy as np
from numpy.typing import ArrayLike

from . import clock
from .budget import spend
from .errors import ConfigurationError, PlanningError, UnreachableError
from .failures import Failure, SearchFailure
from .kumpera_ruiz import SingularLike, endpoint_u1_degrees, normalize_singular, u2_coordinate
from .pattern import float_array
from .quadrature import PolynomialControls, endpoint_map, validate_point

__all__ = [
    'KRSolution',
    'MinimalStructure',
    'minimal_structure',
    'residual_scale',
    'endpoint_residual',
    'solve_minimal',
    'MeetingPoint',
    'meeting_points',
    'iter_meeting_points',
    'reversed_controls',
    'project_to_endpoint',
]

#: Default relative end-point tolerance of every accepted solution.
TOLERANCE = 1e-12

#: Seed of the deterministic random starting points of the numerical solve.
_SEED = 20000


@dataclass(frozen=True, eq=False)
class KRSolution:
    """One minimal plan from p to q.

    Attributes
    ----------
    controls : PolynomialControls
        u1 of degree n + 1 and u2 = [b0] (shifted Chebyshev coefficients).
    residual : float
        max_j |x_j(1) − q_j| / max(1, |p|∞, |q|∞).
    method : str
        ``'linear'``, ``'quadratic-root-0'``, ``'quadratic-root-1'`` or
        ``'newton-seed-k'`` (k the index of the starting point that converged).
    iterations : int
        Newton iterations spent on this solution (including polishing).
    """

    controls: PolynomialControls
    residual: float
    method: str
    iterations: int = 0


@dataclass(frozen=True)
class MinimalStructure:
    """Degree structure of the minimal-plan equations of one pattern.

    Attributes
    ----------
    singular : tuple of bool, length n
    u2_coordinate : int
        0-based index j* of the equation fixing b0.
    degrees : tuple of int, length N
        Degree of x_{j+1}(1) in the u1 coefficients (0 for j*).
    linear : tuple of int
        0-based indices of the degree-1 equations.
    nonlinear : tuple of int
        0-based indices of the equations of degree ≥ 2.
    method : {'linear', 'quadratic', 'newton'}
        How :func:`solve_minimal` solves this pattern.
    """

    singular: tuple[bool, ...]
    u2_coordinate: int
    degrees: tuple[int, ...]
    linear: tuple[int, ...]
    nonlinear: tuple[int, ...]
    method: str


def minimal_structure(singular: SingularLike) -> MinimalStructure:
    """Return the degree structure and solution method of a pattern's minimal plan.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n

    Returns
    -------
    MinimalStructure
    """
    return _minimal_structure(normalize_singular(singular))


@lru_cache(maxsize=None)
def _minimal_structure(flags: tuple[bool, ...]) -> MinimalStructure:
    degrees = endpoint_u1_degrees(flags)
    jstar = u2_coordinate(flags)
    linear = tuple(j for j, d in enumerate(degrees) if d == 1)
    nonlinear = tuple(j for j, d in enumerate(degrees) if d >= 2)
    assert len(linear) + len(nonlinear) == len(degrees) - 1 and degrees[jstar] == 0
    if not nonlinear:
        method = 'linear'
    elif len(nonlinear) == 1 and degrees[nonlinear[0]] == 2:
        method = 'quadratic'
    else:
        method = 'newton'
    return MinimalStructure(flags, jstar, degrees, linear, nonlinear, method)


def residual_scale(p: np.ndarray, q: np.ndarray) -> float:
    """Return the scale max(1, |p|∞, |q|∞) of the relative end-point residual."""
    return max(1.0, float(np.max(np.abs(p))), float(np.max(np.abs(q))))


def endpoint_residual(singular: SingularLike, p: ArrayLike, q: ArrayLike,
                      controls: PolynomialControls) -> float:
    """Return max_j |x_j(1) − q_j| / max(1, |p|∞, |q|∞) for controls from p.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p, q : array_like, shape (N,)
    controls : PolynomialControls

    Returns
    -------
    float
        ``inf`` when the end point overflows double precision.

    Raises
    ------
    PatternError, ConfigurationError
        Malformed pattern, points or controls.
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    goal = validate_point(q, flags, 'q')
    if not isinstance(controls, PolynomialControls):
        raise ConfigurationError(
            f'controls must be a PolynomialControls, got {type(controls).__name__}')
    emap = endpoint_map(flags, *controls.degrees)
    with np.errstate(all='ignore'):
        x1 = emap.endpoint(start, controls.u1, controls.u2)
        error = float(np.max(np.abs(x1 - goal))) / residual_scale(start, goal)
    return error if math.isfinite(error) else math.inf


def _check_positive_int(value: int, name: str) -> int:
    ok = not isinstance(value, (bool, np.bool_))
    if ok:
        try:
            ok = bool(int(value) == value and value >= 1)
        except (TypeError, ValueError, OverflowError):
            ok = False
    if not ok:
        raise ConfigurationError(f'{name} must be an integer >= 1, got {value!r}')
    return int(value)


def _check_positive_float(value: float | None, name: str, allow_none: bool = False,
                          finite: bool = False) -> float:
    if value is None and allow_none:
        return math.inf
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ConfigurationError(f'{name} must be a positive number, got {value!r}') from None
    if not out > 0.0 or math.isnan(out):
        raise ConfigurationError(f'{name} must be a positive number, got {value!r}')
    if finite and not math.isfinite(out):
        raise ConfigurationError(f'{name} must be a positive number, and finite: got '
                                 f'{value!r}')
    return out


def _unreachable(kind: str, text: str, *params: str) -> SearchFailure:
    """Build the error of a minimal solve that fails (a :class:`.failures.Failure`)."""
    return SearchFailure(Failure(kind, text, params=params))


def _overflow(what: str, name: str | None = None) -> UnreachableError:
    """Build the error for KR data whose end-point map leaves double precision.

    ``name`` identifies ``what`` among the overflows where ``what`` has numbers in it.
    """
    return _unreachable('minimal-overflow', f'precision: {what} overflows double precision '
                        f'(KR points or controls too large); insert a via point or rescale',
                        what if name is None else name)


# ---------------------------------------------------------------------------
# Minimal plan
# ---------------------------------------------------------------------------

class _System:
    """The square system F(a) = x(1) − q without the u2-coordinate row (b0 fixed)."""

    def __init__(self, flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray,
                 b0: float) -> None:
        n = len(flags)
        self.emap = endpoint_map(flags, n + 1, 0)
        self.p = p
        self.q = q
        self.c2 = np.array([b0])
        self.rows = np.array([j for j in range(n + 3) if j != u2_coordinate(flags)])
        self.scale = residual_scale(p, q)

    def value(self, a: np.ndarray) -> np.ndarray:
        """Residual x(1) − q of the N − 1 equations, shape (N − 1,)."""
        return (self.emap.endpoint(self.p, a, self.c2) - self.q)[self.rows]

    def value_and_jacobian(self, a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residual, shape (N − 1,), and its Jacobian in a, shape (N − 1, N − 1)."""
        x1, jac = self.emap.endpoint_jacobian(self.p, a, self.c2, 1)
        return (x1 - self.q)[self.rows], jac[self.rows]

    def relative(self, a: np.ndarray) -> float:
        """Relative residual over all N equations (the u2 row included)."""
        x1 = self.emap.endpoint(self.p, a, self.c2)
        return float(np.max(np.abs(x1 - self.q))) / self.scale


def _newton(system: _System, a: np.ndarray, max_iterations: int, tolerance: float
            ) -> tuple[np.ndarray, float, int]:
    """Damped Newton iteration on the square system from ``a``.

    Returns the last iterate, its relative residual (from the plain evaluation,
    :meth:`_System.relative`) and the iterations spent. Stops as soon as the
    residual is ≤ ``tolerance``; after ``max_iterations`` steps; when no halving of the
    Newton step
    decreases ‖F‖₂ (a local minimum of the merit function, or the rounding floor);
    or on divergence.
    """
    res, jac = system.value_and_jacobian(a)
    merit = float(res @ res)
    limit = 1e12 * system.scale
    it = 0
    while True:
        # Converged? The Jacobian pass rounds differently from the plain
        # evaluation, so confirm with the plain one (the one callers recompute).
        if math.sqrt(merit) <= tolerance * system.scale:
            rel = system.relative(a)
            if rel <= tolerance:
                return a, rel, it
        if it >= max_iterations:
            break
        clock.check('the minimal solve (Newton iterations)')
        spend()
        it += 1
        if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(res))):
            break
        # Newton step J δ = −F (least squares if J is numerically singular).
        try:
            step = np.linalg.solve(jac, -res)
        except np.linalg.LinAlgError:
            try:
                step = np.linalg.lstsq(jac, -res, rcond=None)[0]
            except np.linalg.LinAlgError:
                break
        if not np.all(np.isfinite(step)):
            break
        # Backtracking: halve the step (at most 10 times) until ‖F‖₂ decreases.
        lam = 1.0
        for _ in range(10):
            trial = a + lam * step
            tres = system.value(trial)
            tmerit = float(tres @ tres)
            if tmerit < merit:
                break
            lam *= 0.5
        else:
            break
        a = trial
        if float(np.max(np.abs(a))) > limit:
            break
        res, jac = system.value_and_jacobian(a)
        merit = float(res @ res)
    if not (np.all(np.isfinite(a)) and np.isfinite(merit)):
        return a, math.inf, it
    return a, system.relative(a), it


def _affine_solution(jac_lin: np.ndarray, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-norm solution and null-space basis of a full-row-rank system.

    Parameters
    ----------
    jac_lin : numpy.ndarray, shape (r, m), r ≤ m
    rhs : numpy.ndarray, shape (r,)

    Returns
    -------
    particular : numpy.ndarray, shape (m,)
    null : numpy.ndarray, shape (m, m − r), orthonormal columns

    Raises
    ------
    UnreachableError
        When ``jac_lin`` is numerically rank-deficient, or it, ``rhs`` or the
        solution is not finite (an overflow).
    """
    r = jac_lin.shape[0]
    if not r:
        return np.zeros(jac_lin.shape[1]), np.eye(jac_lin.shape[1])
    if not (np.all(np.isfinite(jac_lin)) and np.all(np.isfinite(rhs))):
        raise _overflow('the linear end-point equations')
    # Equilibrate the rows (their scales differ by powers of b0): the solution set,
    # hence its minimum-norm element and null space, is unchanged.
    row_scale = np.max(np.abs(jac_lin), axis=1)
    if not np.all(row_scale > 0.0):
        raise _unreachable('minimal-linear-independent', 'a linear end-point equation does '
                           'not depend on u1; cannot solve the minimal plan')
    u, sing, vt = np.linalg.svd(jac_lin / row_scale[:, None])
    if not sing[-1] > 1e-14 * sing[0]:
        raise _unreachable(
            'minimal-rank-deficient',
            f'the linear end-point equations are numerically rank-deficient (singular '
            f'values {sing[0]:.3g} … {sing[-1]:.3g} after row scaling); cannot solve '
            f'the minimal plan')
    particular = vt[:r].T @ ((u.T @ (rhs / row_scale)) / sing)
    if not np.all(np.isfinite(particular)):
        raise _overflow('the solution of the linear end-point equations')
    return particular, vt[r:].T


def _quadratic_roots(system: _System, row: int, a_p: np.ndarray,
                     v: np.ndarray) -> list[np.ndarray]:
    """Both real roots of the single quadratic equation on the line a_p + s v.

    Parameters
    ----------
    row : int
        Position of the quadratic equation in ``system.rows``.

    Raises
    ------
    UnreachableError
        When the discriminant is negative, or the quadratic overflows.
    """
    # f(s) = α s² + β s + γ exactly (degree 2 in a along a line), so three values
    # determine it; h is of the size of a_p to keep the differences well scaled.
    h = max(1.0, float(np.linalg.norm(a_p)))
    f0 = system.value(a_p)[row]
    fp = system.value(a_p + h * v)[row]
    fm = system.value(a_p - h * v)[row]
    if not (math.isfinite(f0) and math.isfinite(fp) and math.isfinite(fm)):
        raise _overflow('the quadratic end-point equation')
    alpha = (fp + fm - 2.0 * f0) / (2.0 * h * h)
    beta = (fp - fm) / (2.0 * h)
    gamma = f0
    eq = system.rows[row] + 1
    size = abs(beta) * h + abs(gamma) + abs(alpha) * h * h
    if abs(alpha) * h * h <= 1e-14 * size:
        # Degenerate leading coefficient (not expected for b0 ≠ 0): one root.
        if abs(beta) * h <= 1e-14 * size:
            raise _unreachable(
                'minimal-free-direction',
                f'equation x_{eq}(1) = q_{eq} does not depend on the free direction of '
                f'the minimal controls; the goal is not reachable with them')
        return [a_p + (-gamma / beta) * v]
    disc = beta * beta - 4.0 * alpha * gamma
    if disc < 0.0:
        if disc >= -1e-12 * (beta * beta + 4.0 * abs(alpha * gamma)):
            disc = 0.0          # tangent within rounding: one double root
        else:
            raise _unreachable(
                'minimal-discriminant',
                f'goal not reachable with the minimal controls: the quadratic '
                f'{alpha:.6g} s^2 + {beta:.6g} s + {gamma:.6g} = 0 from x_{eq}(1) = q_{eq} '
                f'has negative discriminant {disc:.6g} (beyond the reachability '
                f'parabola, paper §5)')
    # Numerically stable roots: one from the quadratic formula without cancellation,
    # the other from the product of the roots γ / α.
    root = math.sqrt(disc)
    big = -0.5 * (beta + math.copysign(root, beta))
    roots = [big / alpha]
    if big != 0.0:
        roots.append(gamma / big)
    else:
        roots.append(0.0)
    return [a_p + s * v for s in roots]


def solve_minimal(singular: SingularLike, p: ArrayLike, q: ArrayLike, *,
                  max_iterations: int = 40, time_limit: float | None = None,
                  seeds: int = 16,
                  tolerance: float = TOLERANCE, abnormal_tolerance: float = 1e-9,
                  max_solutions: int | None = None) -> list[KRSolution]:
    """Steer the KR system from p to q with the paper's minimal controls.

    u2 = b0 constant and u1 of degree n + 1 (nice-controls; for n = 2 the
    matlab-controls of §5): N unknowns for the N equations x(1) = q.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
        Prolongation sequence of the chart.
    p, q : array_like, shape (N,)
        Start and goal in KR coordinates (N = n + 3).
    max_iterations : int
        Newton iterations per starting point of the numerical solve (``'newton'``
        patterns only; closed forms use at most 3 polishing steps).
    time_limit : float, optional
        Safety net in s (positive): past it the call raises
        :class:`.errors.PlanningTimeout`. The work is bounded by ``seeds`` and
        ``max_iterations``, never by the time left (default: no limit of its own; a
        limit of the calling thread, :func:`.clock.safety_net`, still applies).
    seeds : int
        Number of deterministic starting points of the numerical solve (the first
        is the minimum-norm solution of the linear equations, the second the
        linearisation of the whole system at u1 = 0, the others pseudo-random).
    tolerance : float
        Accepted relative residual max_j |x_j(1) − q_j| / max(1, |p|∞, |q|∞)
        (positive, finite).
    abnormal_tolerance : float
        |b0| ≤ abnormal_tolerance · max(1, |p|∞, |q|∞) counts as b0 = 0.
    max_solutions : int, optional
        Stop the numerical solve once this many distinct solutions are found
        (default: try every starting point).

    Returns
    -------
    list of KRSolution
        At least one; sorted by increasing norm of the u1 coefficients and
        de-duplicated.

    Raises
    ------
    PatternError, ConfigurationError
        Malformed pattern, points or parameters (non-integer or non-positive counts,
        non-positive or non-finite time limit or tolerances).
    UnreachableError
        Abnormal case b0 = 0 (message contains 'abnormal'); negative discriminant
        of the quadratic ('discriminant'); no converged Newton start ('numerical
        solve failed'); numerically rank-deficient linear equations
        ('rank-deficient'); or a closed-form solution whose controls are so large
        that double precision cannot bring the residual within ``tolerance``
        ('precision', also when the end-point map overflows at these points). In the
        last two cases the minimal plan exists in exact arithmetic but is useless in
        practice; a via point helps.
    """
    # Step 0: validate everything up front.
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    goal = validate_point(q, flags, 'q')
    max_iterations = _check_positive_int(max_iterations, 'max_iterations')
    seeds = _check_positive_int(seeds, 'seeds')
    if time_limit is not None:
        time_limit = _check_positive_float(time_limit, 'time_limit')
    tolerance = _check_positive_float(tolerance, 'tolerance', finite=True)
    abnormal_tolerance = _check_positive_float(abnormal_tolerance, 'abnormal_tolerance',
                                               finite=True)
    wanted = math.inf if max_solutions is None else _check_positive_int(max_solutions,
                                                                        'max_solutions')
    # Overflows (huge KR points) surface as non-finite values, checked below.
    with np.errstate(all='ignore'), clock.safety_net(time_limit):
        return _solve_minimal(flags, start, goal, max_iterations, seeds, tolerance,
                              abnormal_tolerance, wanted)


def _solve_minimal(flags: tuple[bool, ...], start: np.ndarray, goal: np.ndarray,
                   max_iterations: int, seeds: int, tolerance: float,
                   abnormal_tolerance: float, wanted: float) -> list[KRSolution]:
    """Run steps 1–4 of :func:`solve_minimal` on validated inputs."""
    structure = _minimal_structure(flags)

    # Step 1: b0 from the u2-coordinate.
    jstar = structure.u2_coordinate
    b0 = float(goal[jstar] - start[jstar])
    scale = residual_scale(start, goal)
    if not math.isfinite(b0):
        raise _overflow(f'b0 = q_{jstar + 1} - p_{jstar + 1}', 'b0')
    if abs(b0) <= abnormal_tolerance * scale:
        raise _unreachable(
            'minimal-abnormal',
            f'abnormal case b0 = 0: the u2-coordinate x_{jstar + 1} (x_{jstar + 1}\' = u2) '
            f'has q_{jstar + 1} - p_{jstar + 1} = {b0:.3g}, so the constant u2 = b0 of the '
            f'minimal plan vanishes and only abnormal trajectories remain; insert a via '
            f'point that changes x_{jstar + 1}')
    system = _System(flags, start, goal, b0)

    # Step 2: the degree-1 equations, exactly, from the linearisation at a = 0.
    m = len(flags) + 2
    zero = np.zeros(m)
    res0, jac0 = system.value_and_jacobian(zero)
    if not (np.all(np.isfinite(res0)) and np.all(np.isfinite(jac0))):
        raise _overflow('the end-point map at u1 = 0')
    lin = [int(np.flatnonzero(system.rows == j)[0]) for j in structure.linear]
    a_p, null = _affine_solution(jac0[lin], -res0[lin])

    # Step 3: the remaining equations.
    if structure.method == 'linear':
        candidates = [(a_p, 'linear')]
    elif structure.method == 'quadratic':
        row = int(np.flatnonzero(system.rows == structure.nonlinear[0])[0])
        roots = _quadratic_roots(system, row, a_p, null[:, 0])
        candidates = [(a, 'quadratic') for a in roots]
    else:
        return _solve_newton(system, a_p, null, jac0, res0, max_iterations, seeds,
                             tolerance, b0, wanted)

    # Step 4 (closed forms): polish by at most 3 Newton steps and check.
    found: list[tuple[np.ndarray, float, int]] = []
    worst = 0.0
    for a, _ in candidates:
        rel = system.relative(a)
        its = 0
        if rel > tolerance:
            a, rel, its = _newton(system, a, 3, tolerance)
        worst = max(worst, rel)
        if rel <= tolerance:
            found.append((a, rel, its))
    if not found:
        # The closed form is right but double precision cannot certify it: with
        # coefficients of size |a| the end point is only known to ≈ ε |a| |J|.
        size = max(float(np.max(np.abs(a))) for a, _ in candidates)
        raise _unreachable(
            'minimal-precision',
            f'precision: the closed-form minimal plan ({structure.method}) misses the goal '
            f'by a relative residual {worst:.3g} > {tolerance:.3g} after polishing; its u1 '
            f'coefficients reach {size:.3g}, too violent for double precision (|b0| = '
            f'{abs(b0):.3g}); insert a via point', structure.method)
    found = _deduplicate(found)
    out = []
    for k, (a, rel, its) in enumerate(found):
        method = 'linear' if structure.method == 'linear' else f'quadratic-root-{k}'
        out.append(KRSolution(PolynomialControls(a, np.array([b0])), rel, method, its))
    return out


def _deduplicate(found: list[tuple]) -> list[tuple]:
    """Sort by ‖a‖ and drop entries within 1e-7 relative of an earlier one."""
    found = sorted(found, key=lambda item: float(np.linalg.norm(item[0])))
    kept: list[tuple] = []
    for item in found:
        a = item[0]
        if all(np.linalg.norm(a - k[0]) > 1e-7 * max(1.0, float(np.linalg.norm(a)))
               for k in kept):
            kept.append(item)
    return kept


def _solve_newton(system: _System, a_p: np.ndarray, null: np.ndarray, jac0: np.ndarray,
                  res0: np.ndarray, max_iterations: int, seeds: int, tolerance: float,
                  b0: float, wanted: float) -> list[KRSolution]:
    """Newton's method from deterministic starting points on the linear equations' set."""
    # Starting points a = a_p + null @ s: s = 0 (minimum-norm solution of the linear
    # equations), the linearisation of the whole system at a = 0 projected onto the
    # affine set, then pseudo-random s of growing spread.
    # The starts are generated lazily: ``seeds`` may be huge, and a solve that finds
    # ``wanted`` solutions stops early.
    def starts() -> Iterator[np.ndarray]:
        yield a_p
        try:
            lin_guess = np.linalg.solve(jac0, -res0)
        except np.linalg.LinAlgError:
            pass
        else:
            yield a_p + null @ (null.T @ (lin_guess - a_p))
        rng = np.random.default_rng(_SEED)
        spread = max(1.0, float(np.linalg.norm(a_p)))
        factors = (0.3, 1.0, 3.0, 10.0)
        k = 0
        while True:
            s = rng.standard_normal(null.shape[1]) * spread * factors[k % len(factors)]
            yield a_p + null @ s
            k += 1

    found: list[tuple[np.ndarray, float, int, int]] = []
    best = math.inf
    tried = 0
    for index, a in zip(range(seeds), starts()):
        tried += 1
        a, rel, its = _newton(system, a, max_iterations, tolerance)
        best = min(best, rel)
        if rel <= tolerance:
            found.append((a, rel, its, index))
            if len(_deduplicate(found)) >= wanted:
                break
    if not found:
        raise _unreachable(
            'minimal-newton',
            f'numerical solve failed: no Newton start of {tried}/{seeds} reached the goal '
            f'within {max_iterations} iterations (best relative residual {best:.3g} > '
            f'{tolerance:.3g})')
    return [KRSolution(PolynomialControls(a, np.array([b0])), rel, f'newton-seed-{index}', its)
            for a, rel, its, index in _deduplicate(found)]


# ---------------------------------------------------------------------------
# Meeting points: two minimal segments that are exact by construction
# ---------------------------------------------------------------------------

#: Seed of the pseudo-random starting points of :func:`meeting_points`.
_MEETING_SEED = 31


@dataclass(frozen=True, eq=False)
class MeetingPoint:
    """Two minimal segments p → w → q (the result of :func:`meeting_points`).

    Attributes
    ----------
    point : numpy.ndarray, shape (N,)
        The intermediate KR point w.
    first, second : PolynomialControls
        Minimal controls (u1 of degree n + 1, constant u2) of p → w and of w → q.
    residual : float
        Relative end-point residual of the second segment (the first ends at w by
        definition of w).
    """

    point: np.ndarray
    first: PolynomialControls
    second: PolynomialControls
    residual: float


def reversed_controls(controls: PolynomialControls) -> PolynomialControls:
    """Return the controls that run a path backwards: u(t) ↦ −u(1 − t).

    The KR system is driftless, so if ``controls`` steer p to q on [0, 1], the result
    steers q to p along the same path. In the shifted Chebyshev basis T_k(2(1 − t) − 1)
    = (−1)^k T_k(2t − 1), so coefficient k is multiplied by −(−1)^k.
    """
    def flip(c: np.ndarray) -> np.ndarray:
        return -c * (-1.0) ** np.arange(c.size)
    return PolynomialControls(flip(controls.u1), flip(controls.u2))


def meeting_points(singular: SingularLike, p: ArrayLike, q: ArrayLike, *,
                   count: int = 4, attempts: int = 12, max_iterations: int = 120,
                   tolerance: float = TOLERANCE, time_limit: float | None = None
                   ) -> list[MeetingPoint]:
    """Split p → q into two exact minimal segments that meet at an intermediate point.

    The list of :func:`iter_meeting_points` (same parameters, same points in the same
    order).
    """
    return list(iter_meeting_points(singular, p, q, count=count, attempts=attempts,
                                    max_iterations=max_iterations, tolerance=tolerance,
                                    time_limit=time_limit))


def iter_meeting_points(singular: SingularLike, p: ArrayLike, q: ArrayLike, *,
                        count: int = 4, attempts: int = 12, max_iterations: int = 120,
                        tolerance: float = TOLERANCE, time_limit: float | None = None
                        ) -> Iterator[MeetingPoint]:
    """Split p → q into two exact minimal segments that meet at an intermediate point.

    Unknowns: minimal controls (a, b) from p and (a', b') from q, 2(n + 3) coefficients;
    equations: the N end points agree, x(1; p, a, b) = x(1; q, a', b'). The
    Levenberg–Marquardt-damped minimum-norm Gauss–Newton of :func:`project_to_endpoint`
    solves them from seeds with b and b' away from 0, and solutions with |b| or |b'|
    at the abnormal threshold of :func:`solve_minimal` are dropped. The meeting point w
    is the end point of p → w under (a, b); w → q uses the controls from q run
    backwards (:func:`reversed_controls`), and its end point is checked with the plain
    end-point map against ``tolerance``.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p, q : array_like, shape (N,)
        Start and goal in KR coordinates.
    count : int
        Stop after this many distinct meeting points.
    attempts : int
        Number of seeds.
    max_iterations : int
        Gauss–Newton steps per seed.
    tolerance : float
        Accepted relative residual of each segment.
    time_limit : float, optional
        Safety net in s from the call (the time the caller spends between two points
        counts too): past it the search raises :class:`.errors.PlanningTimeout`. The
        work is bounded by ``attempts`` and ``max_iterations``, never by the time left
        (a limit of the calling thread, :func:`.clock.safety_net`, applies too).

    Returns
    -------
    iterator of MeetingPoint
        Possibly empty; in the order of the seeds that found them. The parameters are
        checked on the call; each point is searched for when the next one is asked for,
        so a caller that stops at the first point that suits it pays for no others.

    Raises
    ------
    PatternError, ConfigurationError
        Malformed pattern, points or parameters (on the call).
    """
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    goal = validate_point(q, flags, 'q')
    count = _check_positive_int(count, 'count')
    attempts = _check_positive_int(attempts, 'attempts')
    max_iterations = _check_positive_int(max_iterations, 'max_iterations')
    tolerance = _check_positive_float(tolerance, 'tolerance', finite=True)
    limit = None if time_limit is None else _check_positive_float(time_limit, 'time_limit')
    until = None if limit is None else clock.now() + limit
    return _meeting_search(flags, start, goal, count, attempts, max_iterations, tolerance,
                           limit, until)


def _meeting_search(flags: tuple[bool, ...], start: np.ndarray, goal: np.ndarray, count: int,
                    attempts: int, max_iterations: int, tolerance: float,
                    limit: float | None, until: float | None) -> Iterator[MeetingPoint]:
    """Search of :func:`iter_meeting_points` on validated inputs (a generator)."""
    n = len(flags)
    m = n + 3  # coefficients of one minimal control: u1 (n + 2) and b0
    emap = endpoint_map(flags, n + 1, 0)
    scale = residual_scale(start, goal)
    jstar = u2_coordinate(flags)

    def evaluate(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        xa, ja = emap.endpoint_jacobian(start, v[:m - 1], v[m - 1:m], 2)
        xb, jb = emap.endpoint_jacobian(goal, v[m:2 * m - 1], v[2 * m - 1:], 2)
        res = xa - xb
        return res, np.hstack([ja, -jb]), float(np.max(np.abs(res)))

    # Seeds alternate u1 = 0 and pseudo-random u1 of size 0.5 on both sides; u2 moves
    # the u2-coordinate half-way from each end, plus a common offset (0, then ± 2, ± 0.5
    # and ± 4 times the half-way step, at least 0.5), so that b = half + offset and
    # b' = −half + offset stay away from 0 (the abnormal case); a seed with either
    # below a quarter of that step is skipped. Large constants make the system strongly
    # nonlinear (x_j' = u2 · ∏ x_i), so the offsets stay on the scale of the motion.
    half = 0.5 * float(goal[jstar] - start[jstar])
    unit = max(0.5, abs(half))
    offsets = (0.0, 2.0, -2.0, 0.5, -0.5, 4.0, -4.0)
    abnormal = 1e-9 * scale  # solve_minimal's default abnormal threshold
    # The two constants weigh 100 times more in the minimum-norm metric: steps then
    # keep them near their seeds and bend u1 instead, which converges far more often
    # (docs/tuning.md).
    root_w = np.ones(2 * m)
    root_w[[m - 1, 2 * m - 1]] = 10.0
    rng = np.random.default_rng(_MEETING_SEED)
    found: list[MeetingPoint] = []

    def attempt(k: int) -> MeetingPoint | None:
        # One seed: its meeting point, or None.
        offset = offsets[(k // 2) % len(offsets)] * unit
        b, b_goal = half + offset, -half + offset
        v = rng.standard_normal(2 * m) * (0.0, 0.5)[k % 2]
        if min(abs(b), abs(b_goal)) < 0.25 * unit:
            return None
        v[m - 1] = b          # x_j* goes from p_j* to the meeting point
        v[2 * m - 1] = b_goal  # and from q_j* to the meeting point
        # (A tenth of the tolerance: the second segment's end point is recomputed from
        # w, which adds its own rounding.)
        v, norm = _levenberg_marquardt(evaluate, v, root_w, max_iterations,
                                       0.1 * tolerance * scale)
        if not norm <= 0.1 * tolerance * scale or not np.all(np.isfinite(v)):
            return None
        if min(abs(v[m - 1]), abs(v[2 * m - 1])) <= abnormal:
            return None  # a half drifted into the abnormal case
        first = PolynomialControls(v[:m - 1], v[m - 1:m])
        second = reversed_controls(PolynomialControls(v[m:2 * m - 1], v[2 * m - 1:]))
        # w is the end point of the first segment by definition; the second must bring
        # it to q (exact in exact arithmetic, checked in floating point).
        w = emap.endpoint(start, first.u1, first.u2)
        residual = (float(np.max(np.abs(emap.endpoint(w, second.u1, second.u2) - goal)))
                    / residual_scale(w, goal))
        if not (np.all(np.isfinite(w)) and residual <= tolerance):
            return None
        if any(np.max(np.abs(w - other.point)) <= 1e-9 * residual_scale(w, other.point)
               for other in found):
            return None
        return MeetingPoint(w, first, second, residual)

    for k in range(attempts):
        if len(found) >= count:
            break
        # (The floating-point state and the safety net are only changed around the
        # attempt: a generator must not yield inside them, which would leak into the
        # caller.)
        with np.errstate(all='ignore'), clock.safety_net(limit, until):
            point = attempt(k)
        if point is None:
            continue
        found.append(point)
        yield point


# ---------------------------------------------------------------------------
# Projection onto the end-point constraint
# ---------------------------------------------------------------------------

def project_to_endpoint(singular: SingularLike, p: ArrayLike, q: ArrayLike,
                        controls: PolynomialControls, *, max_iterations: int = 100,
                        tolerance: float = TOLERANCE,
                        weights: ArrayLike | None = None,
                        time_limit: float | None = None,
                        undamped_steps: int = 0) -> PolynomialControls:
    """Correct controls by minimum-norm Gauss–Newton steps so that x(1) = q.

    The undamped step δ minimises Σ_k w_k δ_k² subject to J δ = q − x(1), with J the
    exact Jacobian of x(1) with respect to the stacked coefficients [u1, u2]
    (:func:`.quadrature.endpoint_jacobian`). It is damped à la Levenberg–Marquardt
    (minimise ‖J δ − (q − x(1))‖² + μ Σ_k w_k δ_k², μ adapted so that ‖x(1) − q‖₂
    decreases at every step and → 0 near the solution), which keeps the correction
    small where J is nearly singular.

    Parameters
    ----------
    singular : Pattern or sequence of bool, length n
    p, q : array_like, shape (N,)
        Start and goal in KR coordinates.
    controls : PolynomialControls
        Initial guess, u1 and u2 of any degrees with d1 + d2 + 2 ≥ N coefficients.
    max_iterations : int
        Maximum number of trial steps (each one evaluation of x(1) and J).
    tolerance : float
        Required relative residual max_j |x_j(1) − q_j| / max(1, |p|∞, |q|∞).
    weights : array_like, shape (d1 + d2 + 2,), optional
        Positive weights of the minimum-norm metric (default all 1).
    time_limit : float, optional
        Safety net in s: past it the call raises :class:`.errors.PlanningTimeout`
        (default: none of its own). The work is bounded by ``max_iterations``.
    undamped_steps : int
        Plain (undamped) minimum-norm Gauss–Newton steps tried first (≥ 0), for a guess
        already close to the solution: where J has singular values far below its largest
        (1e-8 against 1 along the forward motions of :func:`.straightening.motion_piece`),
        the damping keeps the residual in their directions for tens of steps, while the
        plain steps converge quadratically. The best of them is kept when it meets the
        tolerance, else the damped iteration starts from it.

    Returns
    -------
    PolynomialControls
        Same degrees as ``controls``, with relative end-point residual ≤ tolerance.

    Raises
    ------
    PatternError, ConfigurationError
        Malformed inputs, or fewer coefficients than equations.
    PlanningError
        Not converged; the message gives the residual.
    """
    # Step 0: validation.
    flags = normalize_singular(singular)
    start = validate_point(p, flags, 'p')
    goal = validate_point(q, flags, 'q')
    if not isinstance(controls, PolynomialControls):
        raise ConfigurationError(
            f'controls must be a PolynomialControls, got {type(controls).__name__}')
    max_iterations = _check_positive_int(max_iterations, 'max_iterations')
    tolerance = _check_positive_float(tolerance, 'tolerance')
    limit = None if time_limit is None else _check_positive_float(time_limit, 'time_limit')
    if not (isinstance(undamped_steps, int) and not isinstance(undamped_steps, bool)
            and undamped_steps >= 0):
        raise ConfigurationError(f'undamped_steps must be an integer >= 0, got '
                                 f'{undamped_steps!r}')
    dim = len(flags) + 3
    if controls.size < dim:
        raise ConfigurationError(
            f'controls have {controls.size} coefficients, fewer than the {dim} end-point '
            f'equations; raise the degree of u1 or u2')
    if weights is None:
        root_w = np.ones(controls.size)
    else:
        w = float_array(weights, 'weights')
        if w.shape != (controls.size,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ConfigurationError(
                f'weights must be {controls.size} positive finite numbers, got shape '
                f'{w.shape}')
        root_w = np.sqrt(w)
    emap = endpoint_map(flags, *controls.degrees)
    d1 = controls.degrees[0]
    scale = residual_scale(start, goal)
    vec = controls.vector

    def evaluate(v: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        x1, jac = emap.endpoint_jacobian(start, v[:d1 + 1], v[d1 + 1:], 2)
        res = x1 - goal
        return res, jac, float(np.max(np.abs(res)))

    # Step 1: Levenberg–Marquardt-damped minimum-norm Gauss–Newton. In the scaled
    # variables δ̃ = √w δ the step minimises ‖J̃ δ̃ + F‖² + μ ‖δ̃‖² (a least-squares
    # problem with the stacked matrix [J̃; √μ I]); μ → 0 gives the minimum-norm
    # Gauss–Newton step (quadratic convergence), a larger μ a shorter, safer step
    # where the linearisation is poor or J is nearly singular. μ follows Nielsen's
    # rule from the gain ratio ρ = actual / predicted decrease of ‖F‖².
    # Huge inputs overflow to non-finite values: the loop then stops and the
    # PlanningError below reports the residual.
    with np.errstate(all='ignore'), clock.safety_net(limit):
        norm = math.inf
        if undamped_steps:
            vec, norm = _gauss_newton(evaluate, vec, root_w, undamped_steps,
                                      tolerance * scale)
        if not norm <= tolerance * scale:
            vec, norm = _levenberg_marquardt(evaluate, vec, root_w, max_iterations,
                                             tolerance * scale)
    rel = norm / scale
    if not rel <= tolerance:
        raise PlanningError(
            f'end-point projection did not converge: relative residual {rel:.3g} > '
            f'{tolerance:.3g} after at most {max_iterations} Gauss-Newton steps (the end-point '
            f'map may be nearly singular at these controls)')
    return PolynomialControls(vec[:d1 + 1], vec[d1 + 1:])


_Evaluation = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, float]]


def _gauss_newton(evaluate: _Evaluation, vec: np.ndarray, root_w: np.ndarray, steps: int,
                  target: float) -> tuple[np.ndarray, float]:
    """Undamped steps of :func:`project_to_endpoint`: the best iterate and its residual.

    Not monotone (a step may raise the residual before the next one lands), so the best
    iterate is kept; a non-finite iterate ends the steps.
    """
    res, jac, norm = evaluate(vec)
    best, best_norm = vec, norm
    for _ in range(steps):
        if best_norm <= target:
            break
        spend()
        scaled = jac / root_w
        if not (np.all(np.isfinite(scaled)) and np.all(np.isfinite(res))):
            break
        try:
            step_s = np.linalg.lstsq(scaled, -res, rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        vec = vec + step_s / root_w
        res, jac, norm = evaluate(vec)
        if not math.isfinite(norm):
            break
        if norm < best_norm:
            best, best_norm = vec, norm
    return best, best_norm


def _levenberg_marquardt(evaluate: _Evaluation,
                         vec: np.ndarray, root_w: np.ndarray, max_iterations: int,
                         target: float) -> tuple[np.ndarray, float]:
    """Step 1 of :func:`project_to_endpoint`: the last iterate and its max-norm residual."""
    size = vec.size
    res, jac, norm = evaluate(vec)
    merit = float(res @ res)
    eye = np.eye(size)
    mu = 1e-6 * float(np.max(np.sum((jac / root_w) ** 2, axis=0)))
    growth = 2.0
    for _ in range(max_iterations):
        if norm <= target:
            break
        clock.check('a Gauss-Newton projection onto the end point')
        spend()
        scaled = jac / root_w
        if not (math.isfinite(mu) and np.all(np.isfinite(scaled))
                and np.all(np.isfinite(res))):
            break
        stacked = np.vstack([scaled, math.sqrt(mu) * eye])
        try:
            step_s = np.linalg.lstsq(stacked, np.concatenate([-res, np.zeros(size)]),
                                     rcond=None)[0]
        except np.linalg.LinAlgError:
            break
        model = res + scaled @ step_s
        predicted = merit - float(model @ model)
        trial = vec + step_s / root_w
        tres, tjac, tnorm = evaluate(trial)
        tmerit = float(tres @ tres)
        gain = (merit - tmerit) / predicted if predicted > 0.0 else -1.0
        if gain > 0.0 and np.isfinite(tmerit):
            vec, res, jac, norm, merit = trial, tres, tjac, tnorm, tmerit
            mu *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            growth = 2.0
        else:
            mu *= growth
            growth *= 2.0
            if not np.isfinite(mu) or mu > 1e300:
                break
    return vec, norm
