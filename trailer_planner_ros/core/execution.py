"""Re-simulating a plan on the true trailer equations (open or closed loop)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp

from .errors import ConfigurationError
from .model import Trajectory, velocity
from .plan import Plan

__all__ = ['execute']


def execute(plan: Plan, closed_loop: bool = True, rtol: float = 1e-12, atol: float = 1e-12,
            start: np.ndarray | None = None, samples_per_segment: int = 50) -> Trajectory:
    """Integrate ζ' = τ1 v1 + τ2 v2 under the plan's commands, one segment at a time.

    Closed loop (paper §5, step iv): v = inverse feedback at the *integrated* state along
    the plan's KR controls u(t). Open loop: the planned v(t). Each segment is integrated
    on its own time interval (DOP853), so the command discontinuities at the segment
    junctions are never stepped over.

    Parameters
    ----------
    plan : Plan
    closed_loop : bool
    rtol, atol : float
        :func:`scipy.integrate.solve_ivp` tolerances.
    start : array_like, shape (n + 3,), optional
        Initial state (default ``plan.start``).
    samples_per_segment : int
        Output samples per segment (>= 2).

    Returns
    -------
    Trajectory
        Samples over [0, T]; ``.final`` is the end state.

    Raises
    ------
    ChartDomainError
        Closed loop: the state left the active segment's chart.
    ConfigurationError
        The integration failed.
    """
    z = np.array(plan.start if start is None else start, dtype=float)
    length = plan.hitch_length
    times, states = [np.array([0.0])], [z[None, :]]
    for segment in plan.segments:
        if closed_loop:
            # The state entering a segment must lie in its chart.
            segment.chart.phi(segment.to_unit(z))

            def rhs(t: float, q: np.ndarray, seg=segment) -> np.ndarray:
                v1, v2 = seg.feedback_commands(t, q, check=False)
                return velocity(q, v1, v2, length)
        else:

            def rhs(t: float, q: np.ndarray, seg=segment) -> np.ndarray:
                v1, v2 = seg.commands(np.array(t))
                return velocity(q, float(v1), float(v2), length)
        t_eval = np.linspace(segment.t_start, segment.t_end, max(2, samples_per_segment))
        sol = solve_ivp(rhs, (segment.t_start, segment.t_end), z, method='DOP853',
                        t_eval=t_eval, rtol=rtol, atol=atol)
        if not sol.success:
            raise ConfigurationError(f'integration of segment at t = {segment.t_start:.3g} s '
                                     f'failed: {sol.message}')
        z = sol.y[:, -1].copy()
        times.append(sol.t[1:])
        states.append(sol.y.T[1:])
    return Trajectory(np.concatenate(times), np.concatenate(states))
