"""Closed-loop sensitivity of a plan: how much a perturbation grows until the goal.

Executed in closed loop (paper §5, step iv: the inverse feedback evaluated at the
measured configuration), a segment's configuration obeys, in its KR coordinates, the
KR system x' = κ1(x) u1(s) + κ2(x) u2(s) itself: the loop does not correct a
perturbation, it carries it along. A perturbation δζ at normalised time s therefore
reaches the segment's end as

    δζ(1) = M(s) δζ(s),   M(s) = Dψ(x(1)) Φ(1, s) Dψ(x(s))⁻¹,

with Φ the transition matrix of the variational equation δx' = A(s) δx,
A = u2 ∂κ2/∂x (κ1 = ∂/∂x_N is constant). A is strictly upper triangular (every g_j of
κ2 depends on x_{j+1}..x_N only, :func:`.kumpera_ruiz.kappa2_factors`), so Φ(s, 0) is
found row by row from the bottom by quadratures:

    Φ_j(s) = e_j + ∫_0^s Σ_{k>j} A_jk Φ_k.

Across a chain the segments' maps multiply (the state leaving one segment enters the
next). The *closed-loop gain* of a plan is max over s of ‖M_total(s)‖∞: the factor by
which the worst perturbation — an integrator's rounding, a measurement error — grows
by the goal. Plans whose path lies close to a chart boundary or whose commands are
violent have large gains; their closed loop misses the goal even on a perfect model.

Re-anchored execution (:func:`.execution.execute`'s default) corrects every segment's
controls from the state that reaches its start, which removes the error carried into
it: there each segment's own gain is what counts (the planner holds each to
``max_closed_loop_gain`` of :mod:`.settings`), and the gain of a chain describes
execution without re-anchoring.
"""

from __future__ import annotations

import numpy as np

from .chart import Chart
from .kumpera_ruiz import kappa2_factors
from .quadrature import KRTrajectory

__all__ = ['segment_sensitivity', 'chain_gain', 'closed_loop_gain']

#: Samples of s ∈ [0, 1] for the quadratures and the maximum: enough that the sampled
#: gain is within about 1 % of a finely sampled one, well inside the factor of two that
#: separates plans that reach the goal from plans that miss it (docs/tuning.md).
SAMPLES = 257

#: Relative step of the central differences of ψ.
_STEP = 1e-6


def _psi_jacobian(chart: Chart, x: np.ndarray) -> np.ndarray:
    """Dψ at KR points x (K, N) by central differences, shape (K, N, N)."""
    k, dim = x.shape
    h = _STEP * np.maximum(1.0, np.abs(x))
    shifted = np.repeat(x[:, None, :], 2 * dim, axis=1)
    index = np.arange(dim)
    shifted[:, index, index] += h
    shifted[:, dim + index, index] -= h
    values = chart.psi(shifted.reshape(-1, dim)).reshape(k, 2 * dim, dim)
    # Column j of Dψ is (ψ(x + h e_j) − ψ(x − h e_j)) / 2h_j.
    return np.transpose((values[:, :dim] - values[:, dim:]) / (2.0 * h[:, :, None]),
                        (0, 2, 1))


def segment_sensitivity(chart: Chart, trajectory: KRTrajectory, samples: int = SAMPLES
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Return the perturbation maps M(s) of one unit-model segment.

    Parameters
    ----------
    chart : Chart
        The segment's chart.
    trajectory : KRTrajectory
        Its KR path on s ∈ [0, 1].
    samples : int
        Grid size (≥ 3).

    Returns
    -------
    s : numpy.ndarray, shape (K,)
    maps : numpy.ndarray, shape (K, N, N)
        δζ(1) = maps[k] δζ(s_k) (unit model: positions in hitch lengths); all inf
        where Dψ Φ is singular (a path through a degenerate point of the chart).
    """
    s = np.linspace(0.0, 1.0, max(3, int(samples)))
    x, _, u2 = trajectory.state_and_controls(s)
    count, dim = x.shape
    # Step 1: A(s) = u2(s) ∂κ2/∂x; each g_j is a square-free monomial, so ∂g_j/∂x_k is
    # the product of its other factors.
    a = np.zeros((count, dim, dim))
    for j, factors in enumerate(kappa2_factors(chart.pattern.singular)):
        monomial = factors or ()  # None for x_N (x_N' = u1), () for g_j = 1
        for k in monomial:
            others = [i for i in monomial if i != k]
            a[:, j, k] = u2 * (np.prod(x[:, others], axis=1) if others else 1.0)
    # Step 2: Φ(s, 0) row by row from the bottom (rows below j are already known), by
    # the cumulative trapezoidal rule (scipy's cumulative_trapezoid, written out: the
    # same operations without its per-call overhead).
    phi = np.zeros((count, dim, dim))
    steps = np.diff(s)[:, None]
    for j in range(dim - 1, -1, -1):
        integrand = np.einsum('kc,kcm->km', a[:, j, :], phi)
        phi[1:, j, :] = np.cumsum(steps * (integrand[1:] + integrand[:-1]) / 2.0, axis=0)
        phi[:, j, j] += 1.0
    # Step 3: M(s) = Dψ(x(1)) Φ(1) (Dψ(x(s)) Φ(s))⁻¹.
    jac = _psi_jacobian(chart, x)
    end = jac[-1] @ phi[-1]
    with np.errstate(all='ignore'):
        try:
            return s, end @ np.linalg.inv(jac @ phi)
        except np.linalg.LinAlgError:
            return s, np.full((count, dim, dim), np.inf)


def closed_loop_gain(segments: list[tuple[Chart, KRTrajectory]],
                     samples: int = SAMPLES) -> float:
    """Return the closed-loop gain of a chain of segments (see the module docstring).

    Parameters
    ----------
    segments : list of (Chart, KRTrajectory)
        The plan's unit-model segments in order.
    samples : int
        Grid size per segment.

    Returns
    -------
    float
        max over every segment and s of ‖M_total(s)‖∞ (≥ 1 up to the quadrature's
        error: a perturbation at the goal itself is not amplified); inf when a map is
        not finite.
    """
    return chain_gain([segment_sensitivity(chart, trajectory, samples)[1]
                       for chart, trajectory in segments])


def chain_gain(segment_maps: list[np.ndarray]) -> float:
    """Return the closed-loop gain of a chain from its segments' maps, in order.

    Parameters
    ----------
    segment_maps : list of numpy.ndarray, each shape (K, N, N)
        :func:`segment_sensitivity` of every segment (so that a caller who has them
        does not compute them again).

    Returns
    -------
    float
        As :func:`closed_loop_gain`.
    """
    gain = 0.0
    tail = None  # the map from the end of the current segment to the goal
    for maps in reversed(segment_maps):
        with np.errstate(all='ignore'):
            total = maps if tail is None else tail @ maps
        if not np.all(np.isfinite(total)):
            return float('inf')
        gain = max(gain, float(np.max(np.sum(np.abs(total), axis=2))))
        tail = total[0]
    return gain
