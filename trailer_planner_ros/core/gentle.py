"""Gentle plans: least car-command effort among the exact polynomial solutions (issue 3).

The minimal plan of paper §4–5 has exactly as many coefficients as end conditions and
its commands can be violent: at T = 1 the car's yaw rate in the paper's Figure 1
reaches thousands of rad/s because the path grazes the chart's boundary. With more
coefficients than equations (u1 of degree d1, u2 of degree d2, shifted Chebyshev basis
on [0, 1]) the exact solutions form a manifold, and we pick a point of least effort

    E(c) = ∫_0^1 (v1(s)² + L² v2(s)²) ds,   v = inverse feedback at ψ(x(s; c)),

subject to x(1; c) = q. The algorithm is a Gauss–Newton/Levenberg–Marquardt method on
the manifold:

1. Residuals r_k = √w_k (v1(s_k), L v2(s_k)) at the nodes s_k of an adaptive
   Gauss–Legendre rule fitted to the current iterate (violent plans have sharp peaks),
   so that E ≈ ‖r‖². Their Jacobian is exact: dx(s_k)/dc from the polynomial quadratures
   (:meth:`.quadrature.EndpointMap.propagate`), dζ/dx = Dφ(ζ)⁻¹ from the chart's exact
   Jacobian, and ∂(ν, η, μ)/∂ζ from the chart's compiled derivatives.
2. A step δ = δ_p + Z y: δ_p the minimum-norm correction of the linearised end
   conditions, Z an orthonormal basis of their null space, y the damped Gauss–Newton
   step in that null space.
3. The trial point is projected back onto x(1) = q by minimum-norm Newton steps
   (:func:`.solver.project_to_endpoint`), so every accepted iterate is an exact plan.
4. Accept when the effort, integrated adaptively for the trial itself, decreases and the smallest chart margin at the nodes does
   not fall below ``min(margin_floor, current margin)``; otherwise raise the damping.

Iterations and wall time are bounded by the caller's arguments.
"""

from __future__ import annotations

from dataclasses import dataclass
import time

import numpy as np
from numpy.polynomial import chebyshev as cheb

from .chart import Chart
from .errors import PlanningError, TrailerPlannerError
from .kumpera_ruiz import u2_coordinate
from .quadrature import PolynomialControls, endpoint_map
from .segment import adaptive_rule
from .solver import project_to_endpoint

__all__ = ['GentleResult', 'gentle_controls', 'minimise_effort', 'neutral_seeds', 'pad_controls']


@dataclass(frozen=True, eq=False)
class GentleResult:
    """Outcome of :func:`minimise_effort`.

    Attributes
    ----------
    controls : PolynomialControls
        Exact controls (end-point residual ≤ 1e-12 relative).
    effort : float
        Unit-time effort at the quadrature nodes.
    iterations : int
        Accepted plus rejected steps.
    min_margin : float
        Smallest chart margin at the nodes.
    """

    controls: PolynomialControls
    effort: float
    iterations: int
    min_margin: float


def pad_controls(controls: PolynomialControls, u1_degree: int, u2_degree: int
                 ) -> PolynomialControls:
    """The same polynomials with zero higher Chebyshev coefficients up to the given degrees."""
    u1 = np.zeros(u1_degree + 1)
    u2 = np.zeros(u2_degree + 1)
    u1[:controls.u1.size] = controls.u1[:u1_degree + 1]
    u2[:controls.u2.size] = controls.u2[:u2_degree + 1]
    return PolynomialControls(u1, u2)


class _Problem:
    """Effort residuals of one chart, start, goal and control degrees."""

    def __init__(self, chart: Chart, p: np.ndarray, q: np.ndarray, u1_degree: int,
                 u2_degree: int, hitch_length: float, max_panels: int) -> None:
        self.chart = chart
        self.p = p
        self.q = q
        self.d1 = u1_degree
        self.d2 = u2_degree
        self.emap = endpoint_map(chart.pattern.singular, u1_degree, u2_degree)
        self.length = hitch_length
        self.max_panels = max_panels
        self.top = max(self.emap.degrees)

    def _split(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return c[:self.d1 + 1], c[self.d1 + 1:]

    def commands(self, c: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """ζ, v1, v2, ν, η, μ, u1, u2 at normalised times s (values only)."""
        c1, c2 = self._split(c)
        coef = self.emap.coefficients(self.p, c1, c2)
        x = np.moveaxis(cheb.chebval(2.0 * s - 1.0, coef.T), 0, -1)
        zeta = self.chart.psi(x)
        values = self.chart._evaluate(zeta)
        nu, eta, mu = (np.broadcast_to(v, s.shape) for v in values[-3:])
        u1 = cheb.chebval(2.0 * s - 1.0, c1)
        u2 = cheb.chebval(2.0 * s - 1.0, c2)
        v2 = u2 / mu
        v1 = (u1 - eta * v2) / nu
        return zeta, v1, v2, values

    def effort(self, c: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, float]:
        """Adaptive effort of c, the adapted rule (s, w) and the margin at its nodes."""
        def integrand(s: np.ndarray) -> np.ndarray:
            _, v1, v2, _ = self.commands(c, s)
            return v1 ** 2 + (self.length * v2) ** 2

        value, s, w = adaptive_rule(integrand, tolerance=1e-6, panels=8, nodes=4,
                                    max_panels=self.max_panels)
        zeta = self.chart.psi(np.moveaxis(cheb.chebval(
            2.0 * np.linspace(0.0, 1.0, 65) - 1.0,
            self.emap.coefficients(self.p, *self._split(c)).T), 0, -1))
        margin = float(np.min(self.chart.margins(zeta)))
        return value, s, w, margin

    def residuals(self, c: np.ndarray, s: np.ndarray, w: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """Residuals r (2K,) with ‖r‖² ≈ effort on the rule (s, w) and their Jacobian."""
        c1, c2 = self._split(c)
        root_w = np.sqrt(w)
        xs = self.emap.propagate(self.p, c1, c2, 2)
        vander = cheb.chebvander(2.0 * s - 1.0, self.top)
        # Values and coefficient derivatives of x at the nodes: (K, N, 1 + m).
        stacked = np.stack([vander[:, :x.shape[1]] @ x.T for x in xs], axis=1)
        zeta = self.chart.psi(stacked[..., 0])
        values = self.chart._evaluate(zeta)
        nu, eta, mu = (np.broadcast_to(v, s.shape) for v in values[-3:])
        v1_basis, v2_basis = vander[:, :self.d1 + 1], vander[:, :self.d2 + 1]
        u1, u2 = v1_basis @ c1, v2_basis @ c2
        v2 = u2 / mu
        v1 = (u1 - eta * v2) / nu
        r = np.concatenate([root_w * v1, root_w * self.length * v2])
        dx = stacked[..., 1:]                                     # (K, N, m)
        jac, grad = self.chart.jacobian_and_feedback_gradient(zeta)   # (K,N,N), (K,3,N)
        # d(ν, η, μ)/dx = ∂(ν, η, μ)/∂ζ · Dφ⁻¹, then chain with dx/dc.
        dfb_dx = np.linalg.solve(np.transpose(jac, (0, 2, 1)),
                                 np.transpose(grad, (0, 2, 1))).transpose(0, 2, 1)
        dfb = dfb_dx @ dx                                         # (K, 3, m)
        m = c.size
        du1 = np.zeros((s.size, m))
        du1[:, :self.d1 + 1] = v1_basis
        du2 = np.zeros((s.size, m))
        du2[:, self.d1 + 1:] = v2_basis
        dnu, deta, dmu = dfb[:, 0], dfb[:, 1], dfb[:, 2]
        dv2 = du2 / mu[:, None] - (v2 / mu)[:, None] * dmu
        dv1 = (du1 - deta * v2[:, None] - eta[:, None] * dv2) / nu[:, None] \
            - (v1 / nu)[:, None] * dnu
        jr = np.concatenate([root_w[:, None] * dv1, root_w[:, None] * self.length * dv2])
        return r, jr

    def endpoint(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.emap.endpoint_jacobian(self.p, c[:self.d1 + 1], c[self.d1 + 1:], 2)


def minimise_effort(chart: Chart, p: np.ndarray, q: np.ndarray,
                    initial: PolynomialControls, *, u1_degree: int, u2_degree: int,
                    hitch_length: float = 1.0, max_iterations: int = 40,
                    deadline: float = float('inf'), margin_floor: float = 0.05,
                    max_panels: int = 48, tolerance: float = 1e-7) -> GentleResult:
    """Least-effort exact controls from ``initial`` (see the module docstring).

    Parameters
    ----------
    chart : Chart
        Chart of the segment (unit model).
    p, q : numpy.ndarray, shape (N,)
        Start and goal in KR coordinates.
    initial : PolynomialControls
        An exact solution (or close to one); padded to the degrees below.
    u1_degree, u2_degree : int
        Degrees of the optimised controls; d1 + d2 + 2 > N.
    hitch_length : float
        L in m (weights v2 in the effort).
    max_iterations : int
        Bound on Gauss–Newton steps (accepted or rejected).
    deadline : float
        :func:`time.perf_counter` value after which the best iterate is returned.
    margin_floor : float
        Steps may not push the node margin below ``min(margin_floor, current)``.
    max_panels : int
        Largest number of panels of the adaptive effort quadrature (8 nodes each).
    tolerance : float
        Stop when a step lowers the effort by less than this fraction.

    Raises
    ------
    PlanningError
        ``initial`` cannot be projected onto the end conditions.
    """
    problem = _Problem(chart, p, q, u1_degree, u2_degree, hitch_length, max_panels)
    flags = chart.pattern.singular
    controls = project_to_endpoint(flags, p, q, pad_controls(initial, u1_degree, u2_degree),
                                   max_iterations=20)
    c = controls.vector
    effort, s, w, margin = problem.effort(c)
    if not np.isfinite(effort):
        raise PlanningError('initial gentle-plan guess has non-finite effort')
    r, jr = problem.residuals(c, s, w)
    damping = 1e-3 * max(1.0, effort)
    iterations = 0
    m = c.size
    n_eq = p.size
    while iterations < max_iterations and time.perf_counter() < deadline:
        iterations += 1
        # Step 2: minimum-norm correction plus a damped step in the null space.
        residual, a = problem.endpoint(c)
        residual = residual - q
        q_full, r_tri = np.linalg.qr(a.T, mode='complete')
        basis, null = q_full[:, :n_eq], q_full[:, n_eq:]
        delta_p = -basis @ np.linalg.solve(r_tri[:n_eq].T, residual)
        jz = jr @ null
        rhs = -(jz.T @ (r + jr @ delta_p))
        y = np.linalg.solve(jz.T @ jz + damping * np.eye(m - n_eq), rhs)
        trial = c + delta_p + null @ y
        # Step 3: project the trial point back onto x(1) = q.
        try:
            projected = project_to_endpoint(
                flags, p, q, PolynomialControls.from_vector(trial, u1_degree),
                max_iterations=8).vector
        except PlanningError:
            damping *= 5.0
            if damping > 1e12:
                break
            continue
        effort_new, s_new, w_new, margin_new = problem.effort(projected)
        # Step 4: accept (true, adaptively integrated decrease) or damp.
        if np.isfinite(effort_new) and effort_new < effort and \
                margin_new >= min(margin_floor, margin):
            gain = (effort - effort_new) / effort
            c, effort, s, w, margin = projected, effort_new, s_new, w_new, margin_new
            damping = max(damping / 4.0, 1e-12)
            if gain < tolerance:
                break
            r, jr = problem.residuals(c, s, w)
        else:
            damping *= 5.0
            if damping > 1e12:
                break
    return GentleResult(PolynomialControls.from_vector(c, u1_degree), effort, iterations,
                        margin)


#: Extra u1 degrees (beyond the minimal n + 1) and the u2 degree of gentle plans.
GENTLE_EXTRA_U1 = 6
GENTLE_U2_DEGREE = 2

#: Gauss–Newton steps of the scouting run from each seed, and of the final run.
SCOUT_ITERATIONS = 8
FINAL_ITERATIONS = 80

#: Gentle steps may not push the chart margin below this (unless already below).
MARGIN_FLOOR = 0.01


def neutral_seeds(flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray, u1_degree: int,
                  u2_degree: int) -> list[PolynomialControls]:
    """Exact starting points whose u2 changes sign (plans with cusps).

    u2 = (q_j − p_j) + β T_1(2s − 1) for a few β, u1 from the minimum-norm projection
    onto x(1) = q; j is the u2-coordinate. Seeds that do not project are skipped.
    """
    j = u2_coordinate(flags)
    span = max(1.0, float(np.max(np.abs(q - p))))
    out = []
    for beta in (1.0, -1.0, 2.0, -2.0):
        u1 = np.zeros(u1_degree + 1)
        u1[0] = q[-1] - p[-1]
        u2 = np.zeros(u2_degree + 1)
        u2[0] = q[j] - p[j]
        u2[1] = beta * span
        try:
            out.append(project_to_endpoint(flags, p, q, PolynomialControls(u1, u2),
                                           max_iterations=30))
        except TrailerPlannerError:
            continue
    return out


def gentle_controls(chart: Chart, p: np.ndarray, q: np.ndarray,
                    minimal: list[PolynomialControls], *, hitch_length: float = 1.0,
                    deadline: float = float('inf')) -> GentleResult | None:
    """The gentle plan of one segment: scout every seed briefly, then finish the best.

    Parameters
    ----------
    chart : Chart
    p, q : numpy.ndarray, shape (N,)
        Start and goal in KR coordinates.
    minimal : list of PolynomialControls
        Minimal solutions (may be empty, e.g. in the abnormal case).
    hitch_length : float
    deadline : float
        :func:`time.perf_counter` value bounding the whole search.

    Returns
    -------
    GentleResult or None
        None when no seed could be made exact.
    """
    flags = chart.pattern.singular
    d1, d2 = len(flags) + 1 + GENTLE_EXTRA_U1, GENTLE_U2_DEGREE
    seeds = list(minimal) + neutral_seeds(flags, p, q, d1, d2)
    trials = []
    for seed in seeds:
        if time.perf_counter() > deadline:
            break
        try:
            trials.append(minimise_effort(chart, p, q, seed, u1_degree=d1, u2_degree=d2,
                                          hitch_length=hitch_length, deadline=deadline,
                                          max_iterations=SCOUT_ITERATIONS,
                                          margin_floor=MARGIN_FLOOR))
        except PlanningError:
            continue
    if not trials:
        return None
    best = min(trials, key=lambda result: result.effort)
    try:
        best = minimise_effort(chart, p, q, best.controls, u1_degree=d1, u2_degree=d2,
                               hitch_length=hitch_length, deadline=deadline,
                               max_iterations=FINAL_ITERATIONS, margin_floor=MARGIN_FLOOR)
    except PlanningError:
        pass
    return best
