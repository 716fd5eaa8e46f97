"""Reaching any KR goal with over-parametrised polynomial controls by continuation.

The minimal plan of paper §4 (exactly N coefficients for N end conditions) is a square
polynomial system: near the singular locus it can be unsolvable (the reachability
parabola of §5) and for n ≥ 3 its numerical solution needs a good seed. With more
coefficients than equations the end-point map c ↦ x(1; c) is a submersion away from the
abnormal controls, and a target can be reached by following a path of targets:

1. Start from simple controls c0 (u1 and u2 constant, u2 ≠ 0, so that c0 is not
   abnormal) and their exact end point y0 = x(1; c0).
2. Move the target along q(λ) = y0 + λ (q − y0), λ from 0 to 1. At each λ a few
   Gauss–Newton steps of minimum weighted norm bring x(1; c) to q(λ); the weights grow
   with the Chebyshev degree so that the corrections stay smooth.
3. The step in λ grows after a success and is halved after a failure; the number of
   steps and the wall time are bounded.
4. The final target q is met to the caller's tolerance (relative to
   max(1, |p|∞, |q|∞)) or :class:`.errors.UnreachableError` is raised.
"""

from __future__ import annotations

import time

import numpy as np

from .errors import UnreachableError
from .kumpera_ruiz import u2_coordinate
from .quadrature import EndpointMap, PolynomialControls, endpoint_map
from .solver import residual_scale

__all__ = ['reach', 'CONTINUATION_STEPS']

#: Bound on the number of λ steps (successful or not) of one continuation.
CONTINUATION_STEPS = 80


def _gauss_newton(emap: EndpointMap, p: np.ndarray, target: np.ndarray, c: np.ndarray,
                  root_w: np.ndarray, d1: int, tolerance: float, iterations: int
                  ) -> tuple[np.ndarray, float]:
    """Minimum-weighted-norm Gauss–Newton towards ``target``; returns (c, residual)."""
    scale = residual_scale(p, target)
    x1, jac = emap.endpoint_jacobian(p, c[:d1 + 1], c[d1 + 1:], 2)
    res = x1 - target
    norm = float(np.max(np.abs(res))) / scale
    for _ in range(iterations):
        if norm <= tolerance:
            break
        # δ = −W^{-1/2} (J W^{-1/2})⁺ res: the least weighted-norm correction.
        scaled = jac / root_w
        step = -np.linalg.lstsq(scaled, res, rcond=None)[0] / root_w
        accepted = False
        for _ in range(6):
            trial = c + step
            x1_t, jac_t = emap.endpoint_jacobian(p, trial[:d1 + 1], trial[d1 + 1:], 2)
            res_t = x1_t - target
            norm_t = float(np.max(np.abs(res_t))) / scale
            if np.isfinite(norm_t) and norm_t < norm:
                c, res, jac, norm, accepted = trial, res_t, jac_t, norm_t, True
                break
            step = 0.5 * step
        if not accepted:
            break
    return c, norm


def reach(singular: tuple[bool, ...], p: np.ndarray, q: np.ndarray, *, u1_degree: int,
          u2_degree: int, tolerance: float = 1e-12, deadline: float = float('inf'),
          max_steps: int = CONTINUATION_STEPS) -> PolynomialControls:
    """Exact over-parametrised controls steering the KR system from p to q.

    Parameters
    ----------
    singular : tuple of bool, length n
        Prolongation sequence (chart pattern).
    p, q : numpy.ndarray, shape (N,)
        Start and goal in KR coordinates.
    u1_degree, u2_degree : int
        Control degrees, with u1_degree + u2_degree + 2 > N.
    tolerance : float
        Final relative end-point residual.
    deadline : float
        :func:`time.perf_counter` value after which the search gives up.
    max_steps : int
        Bound on the number of continuation steps.

    Raises
    ------
    UnreachableError
        The continuation stalled (step below 1e-4), ran out of steps or of time.
    """
    emap = endpoint_map(singular, u1_degree, u2_degree)
    d1 = u1_degree
    j = u2_coordinate(singular)
    span = max(1.0, float(np.max(np.abs(q - p))))
    # Step 1: a non-abnormal start (u2 ≠ 0) and its exact end point.
    c = np.zeros(u1_degree + u2_degree + 2)
    c[0] = q[-1] - p[-1]
    c[d1 + 1] = q[j] - p[j] if abs(q[j] - p[j]) > 1e-3 * span else 0.5 * span
    degrees = np.concatenate([np.arange(u1_degree + 1), np.arange(u2_degree + 1)])
    root_w = 1.0 + degrees.astype(float)
    y0 = emap.endpoint(p, c[:d1 + 1], c[d1 + 1:])
    if not np.all(np.isfinite(y0)):
        raise UnreachableError('continuation start has a non-finite end point')
    # Steps 2–3: follow the targets, adapting the step.
    lam, step, steps = 0.0, 0.25, 0
    while lam < 1.0:
        if steps >= max_steps or time.perf_counter() > deadline:
            raise UnreachableError(
                f'continuation towards the goal stopped at lambda = {lam:.3g} after '
                f'{steps} steps (step or time limit)')
        steps += 1
        trial_lam = min(1.0, lam + step)
        target = y0 + trial_lam * (q - y0)
        final = trial_lam == 1.0
        trial, norm = _gauss_newton(emap, p, target, c, root_w, d1,
                                    tolerance if final else 1e-9, 12 if final else 6)
        if norm <= (tolerance if final else 1e-9):
            c, lam = trial, trial_lam
            step = min(2.0 * step, 0.5)
        else:
            step *= 0.5
            if step < 1e-4:
                raise UnreachableError(
                    f'continuation towards the goal stalled at lambda = {lam:.3g} '
                    f'(residual {norm:.3g})')
    return PolynomialControls(c[:d1 + 1], c[d1 + 1:])
