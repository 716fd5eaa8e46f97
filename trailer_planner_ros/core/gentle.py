"""Gentle plans: low car-command effort among the exact polynomial solutions.

The minimal plan of paper §4–5 has exactly as many coefficients as end conditions and
its commands can be violent: at T = 1 the car's yaw rate in the paper's Figure 1
reaches thousands of rad/s because the path grazes the chart's boundary. With more
coefficients than equations (u1 of degree d1 = n + 7, u2 of degree 4, shifted
Chebyshev basis on [0, 1]) the exact solutions form a manifold, and we look on it for
a point of low

    E(c) = ∫_0^1 (v1(s)² + L² v2(s)²) ds,   v = inverse feedback at ψ(x(s; c)),

subject to x(1; c) = q, keeping a margin to the chart's boundary and the hitches away
from folding (|θ_i − θ_{i−1}| < π). The landscape has many local minima (plans with
different cusps), so several seeds compete.

Method
------
1. **Seeds.** The minimal solutions (exact as they are) and up to
   :data:`GENERIC_SEEDS` (:data:`GENERIC_SEEDS_LARGE` from three trailers on) generic
   starting vectors, drawn from a fixed random stream
   (:func:`neutral_seeds`; u2 changes sign, i.e. the plan has cusps), made exact by
   :meth:`GentleProblem.reach`. Every path inside the chart is the image under ψ of a
   KR path and gentle ones have small KR coordinates, so each seed is first pulled
   towards the smallest path, ∫ Σ_{j≥3} x_j² + ε (u1² + u2²) ds — a polynomial
   problem that needs no chart evaluation (:class:`_SizeObjective`).
2. **Objective.** ‖r‖² with r = (√w_k v1(s_k), √w_k L v2(s_k), √(ρ w_k) b(l_kj)): the
   effort on an adaptive Gauss–Legendre rule (s_k, w_k) fitted to the iterate (violent
   iterates have narrow peaks that a fixed rule would let the optimiser hide between
   its nodes), plus a barrier b(l) = 1/l − 1 on every normalised limit l < 1 — the
   joint margins over :data:`BARRIER_MARGIN` and the hitches' distances to ±π over
   π − :data:`FOLD_BARRIER` (:class:`_EffortObjective`).
3. **Exact derivatives, cheaply.** dx(s_k)/dc comes from the polynomial quadratures
   (:meth:`.quadrature.EndpointMap.propagate`). The derivatives of the feedback
   (ν, η, μ), of the margins and of the hitches with respect to x are taken by the
   *complex step* through the chart's compiled ψ and feedback formulas (only
   arithmetic, arctan, sin and cos, all analytic): one batched evaluation at
   K (N − 2) complex points gives them to rounding, 2–4 times faster than the
   compiled θ-derivatives.
4. **Steps on the constraint manifold** (:func:`_run`). At an exact iterate c
   (x(1) = q) with end-point Jacobian A, Z spans the null space of A; the
   Levenberg–Marquardt step y minimises ‖r + J_r Z y‖² + λ ‖D y‖² (Marquardt's
   scaling D, Nielsen's update of λ), and the trial c + Z y is projected back onto
   x(1) = q (:meth:`GentleProblem.settle`: one Jacobian, then value-only chord
   steps), so every accepted iterate is exact to 1e-12. A trial is judged on the
   current point's rule, refined where it needs it; it is accepted when its objective
   decreases, no margin falls below :data:`MARGIN_FLOOR` and no hitch passes
   :data:`FOLD_LIMIT`.
5. **Successive halving.** All seeds get a few steps, the better half more, and so on
   (:data:`SCHEDULE`); the ranking extrapolates each plan's effort one round ahead
   at its current rate of decrease, since plans that start worse often end better.
6. **Fallback.** The result is the best, on the accurate adaptive effort, of the
   finished plans and of the minimal solutions passed in — never worse than these —
   preferring plans that do not fold a hitch.

Every loop is bounded by an iteration count (``max_iterations`` bounds the total) and
the number of seeds, never by the time left: the same segment gets the same plan
under any load. The caller's safety net (:func:`.clock.check`) aborts a search that
overruns it with :class:`.errors.PlanningTimeout`.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

import numpy as np
from numpy.polynomial import chebyshev as cheb
from numpy.polynomial import legendre

from . import clock
from .budget import gentle_step_units, spend
from .chart import Chart
from .kumpera_ruiz import u2_coordinate
from .quadrature import PolynomialControls, endpoint_map
from .solver import TOLERANCE, residual_scale

__all__ = ['GentleResult', 'GentleProblem', 'gentle_controls', 'minimise_effort',
           'neutral_seeds', 'pad_controls']

#: Extra u1 degrees beyond the minimal n + 1, and the degree of u2.
GENTLE_EXTRA_U1 = 6
GENTLE_U2_DEGREE = 4

#: Steps to make a seed exact: on u1 alone (u2 fixed), then on all coefficients.
SLICE_ITERATIONS = 10
REACH_ITERATIONS = 60

#: Generic seeds made exact at most (up to two trailers; from three on, where every
#: step costs several times more), and the largest |KR coordinate| of p, q for which
#: they are tried.
GENERIC_SEEDS = 6
GENERIC_SEEDS_LARGE = 4
MAX_SCALE = 1e4

#: Generic seeds: how many are drawn, the random stream, and the amplitudes of u1 and u2.
SEED_COUNT = 8
SEED_STREAM = 20260
SEED_AMPLITUDE = (3.0, 2.0)

#: Steps of the size pull of every seed; effort steps of the successive-halving rounds
#: (all seeds, then the better half, …) and of the last plan standing at least.
SIZE_ITERATIONS = 12
SCHEDULE = (6, 12, 24, 48)
FINAL_ITERATIONS = 20

#: Seeds whose effort exceeds this multiple of the leader's are dropped between rounds.
PRUNE_RATIO = 100.0

#: Weight ε of the controls in the size objective, and its Gauss–Legendre nodes.
SIZE_CONTROL_WEIGHT = 1e-2
SIZE_NODES = 24

#: Margin below which the barrier acts, its weight relative to the seed's effort, and
#: the hard floor no accepted step may cross (unless the iterate is already below).
BARRIER_MARGIN = 0.08
BARRIER_WEIGHT = 1.0
MARGIN_FLOOR = 0.01

#: |θ_i − θ_{i−1}| where the fold barrier starts, and the largest accepted one along a
#: gentle path (π would fold the hitch: the planner refuses such plans).
FOLD_BARRIER = 2.5
FOLD_LIMIT = math.pi - 0.05

#: Initial Levenberg–Marquardt damping (relative to the diagonal of the normal matrix).
INITIAL_DAMPING = 1e-3

#: Stop when an accepted step lowers the objective by less than this fraction, or when
#: the undamped Gauss–Newton step promises less (a stationary point).
STEP_TOLERANCE = 1e-5
STATIONARY_TOLERANCE = 1e-4

#: Relative tolerances of the working adaptive rule and of the final comparison.
RULE_TOLERANCE = 1e-1
EFFORT_TOLERANCE = 1e-6

#: Panels and nodes (coarse; the fine rule has twice as many) of the adaptive rules.
RULE_PANELS = 8
RULE_NODES = 4
RULE_MAX_PANELS = 96


@dataclass(frozen=True, eq=False)
class GentleResult:
    """Outcome of :func:`gentle_controls` / :func:`minimise_effort`.

    Attributes
    ----------
    controls : PolynomialControls
        Exact controls (end-point residual ≤ 1e-12 relative).
    effort : float
        Unit-time effort ∫ (v1² + L² v2²) ds (adaptive quadrature).
    iterations : int
        Levenberg–Marquardt steps (accepted plus rejected) spent.
    min_margin : float
        Smallest chart margin found along the path.
    """

    controls: PolynomialControls
    effort: float
    iterations: int
    min_margin: float


def pad_controls(controls: PolynomialControls, u1_degree: int, u2_degree: int
                 ) -> PolynomialControls:
    """Pad controls with zero Chebyshev coefficients up to the given degrees.

    Coefficients above the given degrees are dropped (the polynomials change then).
    """
    u1 = np.zeros(u1_degree + 1)
    u2 = np.zeros(u2_degree + 1)
    u1[:min(controls.u1.size, u1.size)] = controls.u1[:u1_degree + 1]
    u2[:min(controls.u2.size, u2.size)] = controls.u2[:u2_degree + 1]
    return PolynomialControls(u1, u2)


class _Trig:
    """numpy functions under the names the chart's generated ψ uses."""

    pi = math.pi
    arctan = staticmethod(np.arctan)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)


@dataclass(eq=False)
class _Point:
    """An evaluated exact coefficient vector.

    ``effort`` is the quantity reported, ``objective`` the one minimised; ``s, w`` the
    rule the residuals ``r`` and their Jacobian ``jr`` (filled on demand) live on;
    ``damping`` the Levenberg–Marquardt parameter to resume a run with.
    """

    c: np.ndarray
    effort: float
    objective: float
    margin: float
    fold: float
    s: np.ndarray
    w: np.ndarray
    edges: np.ndarray | None = None
    vander: np.ndarray | None = None
    damping: float | None = None
    r: np.ndarray | None = None
    jr: np.ndarray | None = None


@dataclass(eq=False)
class _Adapted:
    """An adaptive integral: effort, penalty, final rule, panel edges, extremes."""

    effort: float
    penalty: float
    s: np.ndarray
    w: np.ndarray
    edges: np.ndarray
    margin: float
    fold: float


_COARSE = legendre.leggauss(4)
_FINE = legendre.leggauss(8)


def _adaptive_rule(integrand, tolerance: float, edges: np.ndarray | None,
                   max_panels: int, stop_above: float = math.inf,
                   max_rounds: int = 10) -> _Adapted | None:
    """Adaptive composite Gauss–Legendre (4 and 8 nodes per panel) of effort + penalty.

    Starts from the panel ``edges`` (default 8 equal panels) — a previous iterate's
    panels make a warm start, usually accepted in one round — and halves every panel
    whose two estimates differ by more than ``tolerance`` times the total, in
    proportion to its width. Bounded by ``max_rounds`` and ``max_panels``; stops early
    (None) when the running total exceeds ``stop_above``.
    """
    if edges is None:
        edges = np.linspace(0.0, 1.0, 9)
    lefts, widths = edges[:-1], np.diff(edges)
    kept_s: list = []
    kept_w: list = []
    kept_e: list = []
    kept_v: list = []
    done = np.zeros(2)
    margin, fold = math.inf, 0.0
    cx, cw = _COARSE
    fx, fw = _FINE
    for round_index in range(max_rounds):
        half = 0.5 * widths[:, None]
        mids = lefts[:, None] + half
        xs_c = (mids + half * cx).reshape(-1)
        xs_f = (mids + half * fx).reshape(-1)
        values = integrand(np.concatenate([xs_c, xs_f]))
        if values is None:
            return None
        effort, penalty, low, high = values
        margin, fold = min(margin, low), max(fold, high)
        total_values = effort + penalty
        split = xs_c.size
        est_c = (total_values[:split].reshape(-1, cx.size) @ cw) * half[:, 0]
        est_f = (total_values[split:].reshape(-1, fx.size) @ fw) * half[:, 0]
        total = float(done.sum() + est_f.sum())
        if not math.isfinite(total) or total > stop_above:
            return None
        bad = np.abs(est_f - est_c) > tolerance * abs(total) * widths
        if round_index == max_rounds - 1 or \
                len(kept_e) + lefts.size + np.count_nonzero(bad) > max_panels:
            bad[:] = False
        keep = ~bad
        w_f = (half[keep] * fw).reshape(-1)
        kept_s.append(xs_f.reshape(-1, fx.size)[keep].reshape(-1))
        kept_w.append(w_f)
        kept_e.extend(lefts[keep].tolist())
        kept_v.append(np.stack([effort[split:].reshape(-1, fx.size)[keep].reshape(-1),
                                penalty[split:].reshape(-1, fx.size)[keep].reshape(-1)]))
        done += kept_v[-1] @ w_f
        if not np.any(bad):
            break
        lefts = np.concatenate([lefts[bad], lefts[bad] + 0.5 * widths[bad]])
        widths = np.concatenate([0.5 * widths[bad], 0.5 * widths[bad]])
    s = np.concatenate(kept_s)
    order = np.argsort(s)
    return _Adapted(float(done[0]), float(done[1]), s[order], np.concatenate(kept_w)[order],
                    np.append(np.sort(np.array(kept_e)), 1.0), margin, fold)


class GentleProblem:
    """Paths, chart values, end point and projection of one chart, p, q and degrees.

    Parameters
    ----------
    chart : Chart
        Chart of the segment (unit model).
    p, q : numpy.ndarray, shape (N,)
        Start and goal in KR coordinates.
    u1_degree, u2_degree : int
        Control degrees (d1 + d2 + 2 > N).
    hitch_length : float
        L (weights v2 in the effort).
    """

    def __init__(self, chart: Chart, p: np.ndarray, q: np.ndarray, u1_degree: int,
                 u2_degree: int, hitch_length: float = 1.0) -> None:
        self.chart = chart
        self.flags = chart.pattern.singular
        self.p = np.asarray(p, dtype=float)
        self.q = np.asarray(q, dtype=float)
        self.d1 = u1_degree
        self.d2 = u2_degree
        self.size = u1_degree + u2_degree + 2
        self.dimension = self.p.size
        self.emap = endpoint_map(self.flags, u1_degree, u2_degree)
        self.length = float(hitch_length)
        self.top = max(self.emap.degrees)
        self.scale = residual_scale(self.p, self.q)
        # What one step of this problem costs in the search budget's units.
        self.step_units = gentle_step_units(chart.trailers)
        # Hitch angles of the chart's base point, to measure folds as the planner does.
        base_hitch = np.diff(chart.base[2:])
        self._hitch_shift = (base_hitch + math.pi) % (2 * math.pi) - math.pi - base_hitch
        # Complex-step directions: x3..xN (ψ and the feedback ignore x1, x2).
        self._directions = np.arange(self.dimension - 2)

    # -- chart values along a path -----------------------------------------------------
    def chart_values(self, x: np.ndarray, derivatives: bool = False
                     ) -> tuple[np.ndarray, ...] | None:
        """Feedback, margins and hitch angles at KR points x, shape (K, N).

        Returns (fb (K, 3), margins (K, n + 1), fold (K,), limits (K, 2n + 1)) — fold
        the largest |θ_i − θ_{i−1}| measured as the planner does, limits the margins
        over :data:`BARRIER_MARGIN` and the hitches' distances π − |θ_i − θ_{i−1}|
        over π − :data:`FOLD_BARRIER` (the barrier acts below 1) — and, with
        ``derivatives``, also d fb / dx and d limits / dx with respect to x3..xN,
        shapes (K, 3, N − 2) and (K, 2n + 1, N − 2), by the complex step. None when a
        value is not finite.
        """
        k, dim = x.shape
        n = dim - 3
        step = 1e-30
        if derivatives:
            flat = np.repeat(x[:, None, :], dim - 2, axis=1).astype(complex)
            flat[:, self._directions, self._directions + 2] += 1j * step
            flat = flat.reshape(-1, dim)
        else:
            flat = x
        functions = self.chart.functions
        rows = flat.shape[0]
        with np.errstate(all='ignore'):
            zeta = functions.psi_raw([flat[:, j] for j in range(dim)], self.chart.sheets,
                                     _Trig)
            theta = zeta[2:]
            hitch = [theta[i] - theta[i - 1] for i in range(1, n + 1)]
            atoms = [np.sin(theta[0]), np.cos(theta[0])] + [np.sin(h) for h in hitch] \
                + [np.cos(h) for h in hitch]
            values = functions.core(atoms)
            levels = values[n + 1:]
            raw = [atoms[1] if self.chart.pattern.branch == 'tan' else atoms[0]]
            for i in range(1, n + 1):
                if self.flags[i - 1]:
                    nu, eta = levels[3 * (i - 1)], levels[3 * (i - 1) + 1]
                    sign = np.sign(np.real(nu))
                    raw.append(levels[3 * i + 2] * sign / np.sqrt(nu * nu + eta * eta))
                else:
                    raw.append(atoms[2 + n + i - 1])
            # Assemble into preallocated arrays (constant outputs broadcast).
            kind = complex if derivatives else float
            fb = np.empty((rows, 3), dtype=kind)
            for column, value in enumerate(values[-3:]):
                fb[:, column] = value
            margins = np.empty((rows, n + 1), dtype=kind)
            for column, value in enumerate(raw):
                margins[:, column] = value * self.chart._parity[column]
            # Limits for the barrier: the chart margins and the hitches' distances to
            # the fold ±π, each divided by the level where its barrier starts.
            limits = np.empty((rows, 2 * n + 1), dtype=kind)
            limits[:, :n + 1] = margins / BARRIER_MARGIN
            fold = np.zeros(rows)
            for i, h in enumerate(hitch):
                shifted = h + self._hitch_shift[i]
                np.maximum(fold, np.abs(np.real(shifted)), out=fold)
                limits[:, n + 1 + i] = (math.pi - np.sign(np.real(shifted)) * shifted) \
                    / (math.pi - FOLD_BARRIER)
            total = fb.sum() + limits.sum()
        if not np.isfinite(total):
            return None
        if derivatives:
            fb = fb.reshape(k, dim - 2, 3)  # type: ignore[assignment]
            limits = limits.reshape(k, dim - 2, 2 * n + 1)
            out = (fb[:, 0].real, limits[:, 0, :n + 1].real * BARRIER_MARGIN,
                   fold.reshape(k, dim - 2)[:, 0], limits[:, 0].real,
                   np.transpose(fb.imag, (0, 2, 1)) / step,
                   np.transpose(limits.imag, (0, 2, 1)) / step)
            if not (np.isfinite(out[4].sum()) and np.isfinite(out[5].sum())):
                return None
            return out
        return fb, margins, fold, limits

    def coefficients(self, controls: PolynomialControls) -> np.ndarray:
        """Chebyshev coefficients of x(s), shape (N, L), for controls of any degrees."""
        if controls.degrees == (self.d1, self.d2):
            return self.emap.coefficients(self.p, controls.u1, controls.u2)
        emap = endpoint_map(self.flags, *controls.degrees)
        return emap.coefficients(self.p, controls.u1, controls.u2)

    def commands(self, controls: PolynomialControls, coef: np.ndarray, s: np.ndarray,
                 vander: np.ndarray | None = None
                 ) -> tuple[np.ndarray, ...] | None:
        """v1, v2, margins, fold and limits (see :meth:`chart_values`) at times s.

        ``vander`` (optional) is :func:`numpy.polynomial.chebyshev.chebvander` at
        2 s − 1 of at least the degrees involved (a cache for a fixed rule).
        """
        width = max(coef.shape[1], controls.u1.size, controls.u2.size)
        if vander is None or vander.shape[1] < width:
            vander = cheb.chebvander(2.0 * s - 1.0, width - 1)
        x = vander[:, :coef.shape[1]] @ coef.T
        values = self.chart_values(x)
        if values is None:
            return None
        fb, margins, fold, limits = values
        v2 = vander[:, :controls.u2.size] @ controls.u2 / fb[:, 2]
        v1 = (vander[:, :controls.u1.size] @ controls.u1 - fb[:, 1] * v2) / fb[:, 0]
        return v1, v2, margins, fold, limits

    def adaptive_effort(self, controls: PolynomialControls, tolerance: float,
                        edges: np.ndarray | None = None, barrier_weight: float = 0.0,
                        max_panels: int = 512, stop_above: float = math.inf
                        ) -> _Adapted | None:
        """Adaptive effort (and barrier) of any controls, see :func:`_adaptive_rule`.

        None when a value is not finite or the objective exceeds ``stop_above``.
        """
        coef = self.coefficients(controls)

        def integrand(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float] | None:
            values = self.commands(controls, coef, s)
            if values is None:
                return None
            v1, v2, margins, fold, limits = values
            effort = v1 * v1 + (self.length * v2) ** 2
            if barrier_weight > 0.0:
                penalty = barrier_weight * np.sum(_barrier(limits)[0] ** 2, axis=1)
            else:
                penalty = np.zeros_like(effort)
            return effort, penalty, float(np.min(margins)), float(np.max(fold))

        return _adaptive_rule(integrand, tolerance, edges, max_panels, stop_above)

    def grid_check(self, controls: PolynomialControls, samples: int = 257
                   ) -> tuple[float, float]:
        """(smallest margin, largest |hitch|) of any controls on a uniform grid."""
        coef = self.coefficients(controls)
        values = self.commands(controls, coef, np.linspace(0.0, 1.0, samples))
        if values is None:
            return -1.0, math.inf
        return float(np.min(values[2])), float(np.max(values[3]))

    def path_derivatives(self, c: np.ndarray, vander: np.ndarray) -> np.ndarray:
        """Return x and dx/dc at the nodes of ``vander`` (K, top + 1), shape (K, N, 1 + m)."""
        xs = self.emap.propagate(self.p, c[:self.d1 + 1], c[self.d1 + 1:], 2)
        return np.stack([vander[:, :x.shape[1]] @ x.T for x in xs], axis=1)

    def control_basis(self, vander: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """du1/dc and du2/dc at the nodes of ``vander``, each (K, m)."""
        s = vander[:, 0]
        du1 = np.zeros((s.size, self.size))
        du1[:, :self.d1 + 1] = vander[:, :self.d1 + 1]
        du2 = np.zeros((s.size, self.size))
        du2[:, self.d1 + 1:] = vander[:, :self.d2 + 1]
        return du1, du2

    # -- end point ---------------------------------------------------------------------
    def endpoint(self, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """x(1) − q and its Jacobian, shape (N, m)."""
        x1, jac = self.emap.endpoint_jacobian(self.p, c[:self.d1 + 1], c[self.d1 + 1:], 2)
        return x1 - self.q, jac

    def project(self, c: np.ndarray, max_steps: int = 8, tolerance: float = TOLERANCE,
                start: tuple[np.ndarray, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray] | None:
        """Minimum-norm Newton steps (with halving) to x(1) = q.

        Returns the vector with max |x(1) − q| ≤ ``tolerance`` · max(1, |p|, |q|) and the
        end-point Jacobian there, or None when the residual stops decreasing or is not
        small after ``max_steps`` steps. ``start`` is (x(1) − q, Jacobian) at c when
        already known.
        """
        residual, jac = self.endpoint(c) if start is None else start
        error = float(np.linalg.norm(residual))
        bound = tolerance * self.scale
        for _ in range(max_steps):
            if not math.isfinite(error):
                return None
            if float(np.max(np.abs(residual))) <= bound:
                return c, jac
            spend(self.step_units)
            step = np.linalg.lstsq(jac, residual, rcond=None)[0]
            # Backtrack (halving, at most 6 times) until the residual decreases.
            for _ in range(7):
                trial = c - step
                trial_residual, trial_jac = self.endpoint(trial)
                trial_error = float(np.linalg.norm(trial_residual))
                if trial_error < error:
                    break
                step = 0.5 * step
            else:
                return None
            c, residual, jac, error = trial, trial_residual, trial_jac, trial_error
        if float(np.max(np.abs(residual))) <= bound:
            return c, jac
        return None

    def settle(self, c: np.ndarray, max_steps: int = 8
               ) -> tuple[np.ndarray, np.ndarray] | None:
        """Newton–chord projection of a trial point onto x(1) = q, 1e-12 relative.

        One end-point Jacobian A at c (the trial lies O(step²) off the manifold), then
        chord steps −A⁺ r with its factorisation, one value-only propagation each,
        while they at least halve the residual; :meth:`project` (full Newton) takes
        over otherwise. Returns the exact vector and A — a Jacobian a chord step's
        length away, good enough for the next null space — or None.
        """
        residual, jac = self.endpoint(c)
        bound = TOLERANCE * self.scale
        basis, triangle = np.linalg.qr(jac.T)
        start, previous = c, math.inf
        for _ in range(max_steps + 1):
            error = float(np.max(np.abs(residual)))
            if not math.isfinite(error) or error > 0.5 * previous:
                break
            if error <= bound:
                return c, jac
            start, previous = c, error
            c = c - basis @ np.linalg.solve(triangle.T, residual)
            residual = self.emap.endpoint(self.p, c[:self.d1 + 1], c[self.d1 + 1:]) - self.q
        return self.project(start, 6)

    def reach(self, c: np.ndarray, max_steps: int = REACH_ITERATIONS
              ) -> tuple[np.ndarray, np.ndarray] | None:
        """Make any c exact; the exact vector and the end-point Jacobian there, or None.

        1. Minimum-norm Newton on u1 alone, u2 fixed: with u2 fixed the end conditions
           are polynomial in the u1 coefficients and for many patterns (every regular
           one, one trailer, (S, R, …)) affine, solved by one step.
        2. Levenberg–Marquardt on ‖x(1) − q‖² in all coefficients: the end-point
           Jacobian of a KR system is very badly conditioned in its high-order
           bracket directions, where damped least-squares steps are robust.
        3. :meth:`project` polishes to 1e-12.

        At most ``max_steps`` Jacobian evaluations in each of steps 1 and 2.
        """
        sliced = self._least_squares(c, SLICE_ITERATIONS, self.d1 + 1)
        if sliced is not None:
            exact = self.project(sliced, 6)
            if exact is not None:
                return exact
        full = self._least_squares(c, max_steps, self.size)
        return self.project(full, 6) if full is not None else None

    def _least_squares(self, c: np.ndarray, max_steps: int, active: int
                       ) -> np.ndarray | None:
        """Drive x(1) − q to 1e-7 relative in the first ``active`` coefficients.

        Each step tries the minimum-norm Newton step (kept when it divides the
        residual by 2) and otherwise a Levenberg–Marquardt step (Nielsen's update).
        """
        c = np.array(c, dtype=float)
        residual, jac = self.endpoint(c)
        jac = jac[:, :active]
        value = float(residual @ residual)
        damping = 1e-3
        growth = 2.0
        for _ in range(max_steps):
            if not math.isfinite(value):
                return None
            if float(np.max(np.abs(residual))) <= 1e-7 * self.scale:
                return c
            spend(self.step_units)
            trial = c.copy()
            trial[:active] -= np.linalg.lstsq(jac, residual, rcond=None)[0]
            trial_residual, trial_jac = self.endpoint(trial)
            trial_value = float(trial_residual @ trial_residual)
            if math.isfinite(trial_value) and trial_value < 0.25 * value:
                c, residual, jac, value = trial, trial_residual, trial_jac[:, :active], \
                    trial_value
                continue
            normal = jac.T @ jac
            gradient = jac.T @ residual
            # Marquardt's scaling: damp each coefficient by its own curvature.
            diag = np.maximum(np.diag(normal), 1e-12 * float(np.max(np.diag(normal))))
            step = np.linalg.solve(normal + damping * np.diag(diag), -gradient)
            trial = c.copy()
            trial[:active] += step
            trial_residual, trial_jac = self.endpoint(trial)
            trial_value = float(trial_residual @ trial_residual)
            if math.isfinite(trial_value) and trial_value < value:
                predicted = -(2.0 * gradient @ step + step @ normal @ step)
                gain = (value - trial_value) / predicted if predicted > 0.0 else 0.0
                c, residual, jac, value = trial, trial_residual, trial_jac[:, :active], \
                    trial_value
                damping *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
                growth = 2.0
            else:
                damping *= growth
                growth *= 2.0
                if damping > 1e16:
                    return None
        return c if float(np.max(np.abs(residual))) <= 1e-7 * self.scale else None

    def controls(self, c: np.ndarray) -> PolynomialControls:
        """Split a coefficient vector into controls."""
        return PolynomialControls(c[:self.d1 + 1], c[self.d1 + 1:])


class _EffortObjective:
    """Effort on the iterate's adaptive rule plus the margin barrier (step 2)."""

    def __init__(self, problem: GentleProblem, barrier_weight: float) -> None:
        self.problem = problem
        self.barrier_weight = barrier_weight

    def point(self, c: np.ndarray, edges: np.ndarray | None = None,
              stop_above: float = math.inf) -> _Point | None:
        """Adaptive effort, margin, fold and objective of c (values only).

        ``edges`` warm-starts the adaptive rule; None when the objective is not finite
        or exceeds ``stop_above``.
        """
        pb = self.problem
        adapted = pb.adaptive_effort(pb.controls(c), RULE_TOLERANCE, edges,
                                     self.barrier_weight, RULE_MAX_PANELS, stop_above)
        if adapted is None or not adapted.margin > 0.0:
            return None
        return _Point(c, adapted.effort, adapted.effort + adapted.penalty, adapted.margin,
                      adapted.fold, adapted.s, adapted.w, adapted.edges)

    def on_rule(self, c: np.ndarray, point: _Point) -> tuple[float, float, float] | None:
        """(objective, margin, fold) of c on the rule of ``point`` (values only)."""
        pb = self.problem
        controls = pb.controls(c)
        if point.vander is None:
            point.vander = cheb.chebvander(2.0 * point.s - 1.0, pb.top)
        values = pb.commands(controls, pb.coefficients(controls), point.s, point.vander)
        if values is None:
            return None
        v1, v2, margins, fold, limits = values
        value = v1 * v1 + (pb.length * v2) ** 2
        if self.barrier_weight > 0.0:
            value = value + self.barrier_weight * np.sum(_barrier(limits)[0] ** 2, axis=1)
        return float(point.w @ value), float(np.min(margins)), float(np.max(fold))

    def linearise(self, point: _Point) -> bool:
        """Fill the residuals and their Jacobian on the point's rule; False if not finite."""
        pb = self.problem
        c = point.c
        if point.vander is None:
            point.vander = cheb.chebvander(2.0 * point.s - 1.0, pb.top)
        stacked = pb.path_derivatives(c, point.vander)
        values = pb.chart_values(stacked[..., 0], True)
        if values is None:
            return False
        fb, _, _, limits, dfb_dx, dlimit_dx = values
        nu, eta, mu = fb[:, 0], fb[:, 1], fb[:, 2]
        du1, du2 = pb.control_basis(point.vander)
        u1, u2 = du1 @ c, du2 @ c
        v2 = u2 / mu
        v1 = (u1 - eta * v2) / nu
        dx = stacked[:, 2:, 1:]                                      # (K, N − 2, m)
        dnu, deta, dmu = np.moveaxis(dfb_dx @ dx, 1, 0)              # each (K, m)
        dv2 = du2 / mu[:, None] - (v2 / mu)[:, None] * dmu
        dv1 = (du1 - deta * v2[:, None] - eta[:, None] * dv2) / nu[:, None] \
            - (v1 / nu)[:, None] * dnu
        root_w = np.sqrt(point.w)
        parts_r = [root_w * v1, root_w * pb.length * v2]
        parts_j = [root_w[:, None] * dv1, root_w[:, None] * pb.length * dv2]
        barrier, slope = _barrier(limits)
        if self.barrier_weight > 0.0 and np.any(slope):
            # Barrier rows √(ρ w_k) b(l_kj) and their Jacobian (db/dl) (dl/dx) (dx/dc).
            weight = math.sqrt(self.barrier_weight) * root_w[:, None]
            dlimit = dlimit_dx @ dx                                  # (K, 2n + 1, m)
            parts_r.append((weight * barrier).reshape(-1))
            parts_j.append(((weight * slope)[..., None] * dlimit).reshape(-1, pb.size))
        point.r = np.concatenate(parts_r)
        point.jr = np.concatenate(parts_j)
        return bool(np.all(np.isfinite(point.jr)))


def _barrier(limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """b(l) = max(0, 1 / l − 1) and db/dl for normalised limits l.

    Below l = 0.1 the barrier continues along its tangent, so that it stays finite
    for a hitch already past the fold (l ≤ 0) and pulls it back.
    """
    low = limits < 1.0
    safe = np.where(low, np.maximum(limits, 0.1), 1.0)
    value = np.where(low, 1.0 / safe - 1.0, 0.0)
    slope = np.where(low, -1.0 / safe ** 2, 0.0)
    return value + slope * np.minimum(limits - 0.1, 0.0), slope


class _SizeObjective:
    """∫ Σ_{j≥3} x_j² + ε (u1² + u2²) ds on a fixed rule: a polynomial problem (step 1)."""

    def __init__(self, problem: GentleProblem, nodes: int = SIZE_NODES,
                 control_weight: float = SIZE_CONTROL_WEIGHT) -> None:
        self.problem = problem
        t, w = legendre.leggauss(nodes)
        self.s = 0.5 * (t + 1.0)
        self.w = 0.5 * w
        self.vander = cheb.chebvander(t, problem.top)
        self.eps = control_weight
        self.du1, self.du2 = problem.control_basis(self.vander)

    def _stacked(self, c: np.ndarray, mode: int) -> np.ndarray:
        pb = self.problem
        xs = pb.emap.propagate(pb.p, c[:pb.d1 + 1], c[pb.d1 + 1:], mode)
        return np.stack([self.vander[:, :x.shape[1]] @ x.T for x in xs], axis=1)

    def point(self, c: np.ndarray, edges: np.ndarray | None = None,
              stop_above: float = math.inf) -> _Point | None:
        """Evaluate the size of the path of c (the rule is fixed: ``edges`` is ignored)."""
        x = self._stacked(c, 0)[:, 2:, 0]
        u1, u2 = self.du1 @ c, self.du2 @ c
        value = float(self.w @ (np.sum(x * x, axis=1) + self.eps * (u1 * u1 + u2 * u2)))
        if not math.isfinite(value):
            return None
        return _Point(c, value, value, 1.0, 0.0, self.s, self.w)

    def on_rule(self, c: np.ndarray, point: _Point) -> tuple[float, float, float] | None:
        """(objective, 1, 0) of c: the rule is fixed."""
        trial = self.point(c)
        return None if trial is None else (trial.objective, 1.0, 0.0)

    def linearise(self, point: _Point) -> bool:
        """Residuals √w_k x_j(s_k), √(ε w_k) u(s_k) and their Jacobian."""
        stacked = self._stacked(point.c, 2)[:, 2:]
        root_w = np.sqrt(self.w)[:, None]
        root_e = math.sqrt(self.eps)
        point.r = np.concatenate([(root_w * stacked[..., 0]).reshape(-1),
                                  root_e * root_w[:, 0] * (self.du1 @ point.c),
                                  root_e * root_w[:, 0] * (self.du2 @ point.c)])
        point.jr = np.concatenate([(root_w[..., None] * stacked[..., 1:]).reshape(
            -1, self.problem.size), root_e * root_w * self.du1, root_e * root_w * self.du2])
        return bool(np.all(np.isfinite(point.jr)))


@dataclass(eq=False)
class _Entry:
    """A seed in the successive halving: its point, Jacobian, objective and state."""

    point: _Point
    jac: np.ndarray
    objective: _EffortObjective
    done: bool = False
    before: float = math.inf

    @property
    def outlook(self) -> float:
        """The effort extrapolated one round ahead, E (E / E_before)² (step 2)."""
        effort = self.point.effort
        if self.done or not math.isfinite(self.before) or self.before <= 0.0:
            return effort
        return effort * min(1.0, effort / self.before) ** 2


def _same_rule(a: _Point, b: _Point) -> bool:
    """Whether two points were evaluated on the same quadrature rule."""
    return a.s is b.s or (a.s.size == b.s.size and bool(np.array_equal(a.s, b.s)))


def _null_space(jac: np.ndarray) -> np.ndarray:
    """Orthonormal basis (m, m − N) of the null space of a full-rank (N, m) Jacobian."""
    q_full, _ = np.linalg.qr(jac.T, mode='complete')
    return q_full[:, jac.shape[0]:]


def _run(objective: _EffortObjective | _SizeObjective, point: _Point, jac: np.ndarray,
         max_iterations: int, floor: float = MARGIN_FLOOR
         ) -> tuple[_Point, np.ndarray, int, bool]:
    """Levenberg–Marquardt on x(1) = q from an exact, evaluated point (step 4).

    Returns the best point, the end-point Jacobian there, the steps spent (accepted
    plus rejected, at most ``max_iterations``) and whether the run stopped by itself
    (converged or stalled) rather than on the step bound.
    """
    problem = objective.problem
    damping = INITIAL_DAMPING if point.damping is None else point.damping
    growth = 2.0
    iterations = 0
    linearised = point.jr is not None or objective.linearise(point)
    stopped = not linearised
    while linearised and iterations < max_iterations:
        clock.check('the gentle optimiser (Levenberg-Marquardt steps)')
        spend(problem.step_units)
        iterations += 1
        # Damped Gauss–Newton step in the null space of the end-point Jacobian, with
        # Marquardt's scaling by the diagonal of the reduced normal matrix.
        null = _null_space(jac)
        jz = point.jr @ null
        gradient = jz.T @ point.r
        hessian = jz.T @ jz
        # Stationary: even the undamped Gauss–Newton step promises almost nothing.
        promise = float(gradient @ np.linalg.lstsq(hessian, gradient, rcond=1e-12)[0])
        if promise < STATIONARY_TOLERANCE * point.objective:
            stopped = True
            break
        diag = np.diag(hessian)
        diag = np.maximum(diag, 1e-12 * max(float(diag.max()), 1e-300))
        y = np.linalg.solve(hessian + damping * np.diag(diag), -gradient)
        predicted = -(2.0 * gradient @ y + y @ hessian @ y)
        if not predicted > 0.0:
            stopped = True
            break
        # Project the trial point back onto x(1) = q and judge it on the current
        # point's rule, refined where the trial needs it; after a refinement the
        # current point is judged on the refined rule too (the rules' errors cancel).
        settled = problem.settle(point.c + null @ y)
        projected = settled[0] if settled is not None else None
        trial = objective.point(projected, point.edges) if projected is not None else None
        reference = None
        if trial is not None:
            if _same_rule(point, trial):
                reference = point.objective
            else:
                again = objective.on_rule(point.c, trial)
                reference = again[0] if again is not None else None
        if trial is not None and reference is not None and trial.objective < reference \
                and trial.margin >= min(floor, point.margin) \
                and trial.fold <= max(FOLD_LIMIT, point.fold) \
                and objective.linearise(trial):
            gain = (reference - trial.objective) / predicted
            decrease = (reference - trial.objective) / reference
            damping *= max(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
            growth = 2.0
            assert settled is not None  # linearise(trial) succeeded, so it settled
            point, jac = trial, settled[1]
            if decrease < STEP_TOLERANCE:
                stopped = True
                break
        else:
            damping *= growth
            growth *= 2.0
            if damping > 1e10:
                stopped = True
                break
    point.damping = damping
    return point, jac, iterations, stopped


def minimise_effort(chart: Chart, p: np.ndarray, q: np.ndarray,
                    initial: PolynomialControls, *, u1_degree: int, u2_degree: int,
                    hitch_length: float = 1.0, max_iterations: int = FINAL_ITERATIONS,
                    margin_floor: float = MARGIN_FLOOR) -> GentleResult | None:
    """Low-effort exact controls from one starting point (steps 2–4 of the module doc).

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
        L (weights v2 in the effort).
    max_iterations : int
        Bound on Levenberg–Marquardt steps (accepted or rejected).
    margin_floor : float
        Steps may not push the margin below ``min(margin_floor, current)``.

    Returns
    -------
    GentleResult or None
        None when ``initial`` cannot be projected onto x(1) = q or evaluated.
    """
    problem = GentleProblem(chart, p, q, u1_degree, u2_degree, hitch_length)
    start = problem.reach(pad_controls(initial, u1_degree, u2_degree).vector)
    if start is None:
        return None
    first = _EffortObjective(problem, 0.0).point(start[0])
    if first is None:
        return None
    objective = _EffortObjective(problem, BARRIER_WEIGHT * first.effort)
    first = objective.point(start[0])
    if first is None:
        return None
    point, _, iterations, _ = _run(objective, first, start[1], max_iterations, margin_floor)
    return GentleResult(problem.controls(point.c), point.effort, iterations, point.margin)


def neutral_seeds(flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray, u1_degree: int,
                  u2_degree: int, count: int | None = None) -> list[np.ndarray]:
    """Deterministic starting vectors [u1, u2] (not exact) whose u2 changes sign.

    u1 = a_0 + Σ_k a_k T_k(2s − 1), u2 = b_0 + Σ_k b_k T_k(2s − 1) with a_0, b_0 such
    that ∫ u1 = q_N − p_N and ∫ u2 = q_j − p_j (j the u2-coordinate): the two
    coordinates they drive already match. a_k, b_k (k ≥ 1) are drawn from a fixed
    random stream with amplitudes :data:`SEED_AMPLITUDE` / k: generic controls, since
    the end-point Jacobian at controls with few terms is singular. ``count`` vectors
    (default :data:`SEED_COUNT`).
    """
    count = SEED_COUNT if count is None else count
    j = u2_coordinate(flags)
    rng = np.random.default_rng(SEED_STREAM)
    out = []
    for _ in range(count):
        u1 = rng.normal(size=u1_degree + 1) * SEED_AMPLITUDE[0] / np.arange(1, u1_degree + 2)
        u2 = rng.normal(size=u2_degree + 1) * SEED_AMPLITUDE[1] / np.arange(1, u2_degree + 2)
        # ∫_0^1 T_k(2s − 1) ds is 1/(1 − k²) for even k and 0 for odd k.
        u1[0] = q[-1] - p[-1] - u1[1:] @ _chebyshev_means(u1_degree)[1:]
        u2[0] = q[j] - p[j] - u2[1:] @ _chebyshev_means(u2_degree)[1:]
        out.append(np.concatenate([u1, u2]))
    return out


def _chebyshev_means(degree: int) -> np.ndarray:
    """∫_0^1 T_k(2s − 1) ds for k = 0..degree: 1 / (1 − k²) for even k, 0 for odd k."""
    means = np.zeros(degree + 1)
    even = np.arange(0, degree + 1, 2)
    means[even] = 1.0 / (1.0 - even * even)
    return means


def gentle_controls(chart: Chart, p: np.ndarray, q: np.ndarray,
                    minimal: Sequence[PolynomialControls], *, hitch_length: float = 1.0,
                    max_iterations: int | None = None, generic_seeds: int | None = None
                    ) -> GentleResult | None:
    """Plan one segment gently (see the module docstring).

    Parameters
    ----------
    chart : Chart
        Chart of the segment (unit model).
    p, q : numpy.ndarray, shape (N,)
        Start and goal in KR coordinates.
    minimal : sequence of PolynomialControls
        Exact minimal solutions (may be empty, e.g. in the abnormal case): fallbacks.
    hitch_length : float
        L (weights v2 in the effort).
    max_iterations : int, optional
        Bound on all Levenberg–Marquardt steps of the size pulls and of the effort
        search together (default: only the module's per-run bounds). Making a seed
        exact is bounded separately (:data:`SLICE_ITERATIONS`,
        :data:`REACH_ITERATIONS`).
    generic_seeds : int, optional
        Generic seeds made exact at most (default :data:`GENERIC_SEEDS` up to two
        trailers, :data:`GENERIC_SEEDS_LARGE` from three on).

    Returns
    -------
    GentleResult or None
        None when no seed could be made exact and no minimal solution is given.
        ``iterations`` counts the steps bounded by ``max_iterations``.
    """
    flags = chart.pattern.singular
    p = np.asarray(p, dtype=float)
    q = np.asarray(q, dtype=float)
    d1, d2 = len(flags) + 1 + GENTLE_EXTRA_U1, GENTLE_U2_DEGREE
    budget = math.inf if max_iterations is None else max(0, int(max_iterations))
    spent = 0
    problem = GentleProblem(chart, p, q, d1, d2, hitch_length)
    size = _SizeObjective(problem)

    def steps(wanted: int) -> int:
        return int(min(wanted, budget - spent))

    # Step 1: exact seeds — the minimal solutions (padded, exact as they are) and
    # generic starting vectors made exact — each pulled towards a small KR path.
    # KR coordinates beyond MAX_SCALE mean a configuration at the very edge of the
    # chart: no smooth plan is to be found there, only the minimal solutions compete.
    seeds: list[tuple[np.ndarray, np.ndarray]] = []
    starts = [pad_controls(m, d1, d2).vector for m in minimal
              if m.degrees[0] <= d1 and m.degrees[1] <= d2]
    generic = neutral_seeds(flags, p, q, d1, d2) if problem.scale <= MAX_SCALE else []
    found = 0
    if generic_seeds is None:
        wanted = GENERIC_SEEDS if len(flags) <= 2 else GENERIC_SEEDS_LARGE
    else:
        wanted = max(0, int(generic_seeds))
    for index, vector in enumerate(starts + generic):
        if spent >= budget:
            break
        if index >= len(starts) and found >= wanted:
            break
        start = problem.reach(vector) if index >= len(starts) else problem.project(vector)
        point = size.point(start[0]) if start is not None else None
        if point is None:
            continue
        found += index >= len(starts)
        assert start is not None
        point, jac, used, _ = _run(size, point, start[1], steps(SIZE_ITERATIONS))
        spent += used
        seeds.append((point.c, jac))

    # Step 2: successive halving on the effort. Every seed gets a few steps, the
    # better half goes on with more steps, and so on until one is left, which is
    # finished. After a few steps the effort alone is a poor guide (plans that start
    # worse often end better), so the halving ranks by the effort extrapolated one
    # round ahead at the round's rate of decrease, E (E / E_before)²: quickly
    # improving plans are kept, plans settling on a plateau are dropped.
    pool: list[_Entry] = []
    for c, jac in seeds:
        first = _EffortObjective(problem, 0.0).point(c)
        if first is None:
            continue
        objective = _EffortObjective(problem, BARRIER_WEIGHT * first.effort)
        point = objective.point(c)
        if point is not None:
            pool.append(_Entry(point, jac, objective))
    pool.sort(key=lambda entry: entry.point.effort)
    finished: list[_Point] = [entry.point for entry in pool
                              if entry.point.effort > PRUNE_RATIO * pool[0].point.effort]
    pool = pool[:len(pool) - len(finished)]
    for round_steps in SCHEDULE:
        if not pool:
            break
        if len(pool) == 1:
            round_steps = max(round_steps, FINAL_ITERATIONS)
        for entry in pool:
            entry.before = entry.point.effort
            if entry.done or spent >= budget:
                continue
            entry.point, entry.jac, used, entry.done = _run(
                entry.objective, entry.point, entry.jac, steps(round_steps))
            spent += used
        if len(pool) == 1:
            break
        pool.sort(key=lambda entry: entry.outlook)
        # Keep the better half, without those hopelessly behind the leader.
        leader = min(entry.point.effort for entry in pool)
        keep = [entry for entry in pool[:(len(pool) + 1) // 2]
                if entry.point.effort <= PRUNE_RATIO * leader]
        finished += [entry.point for entry in pool if entry not in keep]
        pool = keep
    finished += [entry.point for entry in pool]

    # Step 3: the best of the finished plans and of the minimal solutions on the
    # accurate adaptive effort, preferring plans that do not fold a hitch.
    candidates = [problem.controls(point.c)
                  for point in sorted(finished, key=lambda item: item.effort)[:2]]
    ranked = []
    for controls in candidates + list(minimal):
        adapted = problem.adaptive_effort(controls, EFFORT_TOLERANCE)
        if adapted is None:
            continue
        grid_margin, fold = problem.grid_check(controls)
        ranked.append((max(fold, adapted.fold) >= math.pi, adapted.effort,
                       min(adapted.margin, grid_margin), controls))
    if not ranked:
        return None
    _, effort, margin, controls = min(ranked, key=lambda item: (item[0], item[1]))
    return GentleResult(controls, effort, spent, margin)
