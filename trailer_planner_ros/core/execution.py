"""Re-simulating a plan on the true trailer equations (open or closed loop)."""

from __future__ import annotations

import numpy as np

from .errors import ConfigurationError
from .model import Trajectory, check_samples, check_tolerances, integrate, raw_velocity
from .pattern import validate_configuration
from .plan import Plan

__all__ = ['execute']


def execute(plan: Plan, closed_loop: bool = True, rtol: float = 1e-12, atol: float = 1e-12,
            start: np.ndarray | None = None, samples_per_segment: int = 50,
            max_step: float = np.inf, reanchor: bool = True) -> Trajectory:
    """Integrate ζ' = τ1 v1 + τ2 v2 under the plan's commands, one segment at a time.

    Closed loop (paper §5, step iv): v = inverse feedback at the *integrated* state along
    the plan's KR controls u(t); with ``reanchor`` every segment's controls are first
    corrected from the state that actually reached its start
    (:meth:`.segment.Segment.reanchored`), so that an error does not travel on from one
    segment to the next. Open loop: the planned v(t). Each segment is integrated on its
    own time interval (DOP853), so the command discontinuities at the segment junctions
    are never stepped over.

    Parameters
    ----------
    plan : Plan
    closed_loop : bool
    rtol, atol : float
        :func:`scipy.integrate.solve_ivp` tolerances (finite, rtol >= 100 ε, atol >= 0).
    start : array_like, shape (n + 3,), optional
        Initial state (default ``plan.start``).
    samples_per_segment : int
        Output samples per segment (2..:data:`.model.MAX_SAMPLES`).
    max_step : float
        Largest integrator step in s (> 0; default unbounded). DOP853's error estimate
        can miss the error of the closed loop near a chart's boundary, where the
        inverse feedback is ill-conditioned; a bounded step gives a reference
        integration.
    reanchor : bool
        Closed loop only: re-anchor each segment at the state reached at its start
        (default). Without it a perturbation grows by the plan's chain of perturbation
        maps (:func:`.sensitivity.closed_loop_gain`).

    Returns
    -------
    Trajectory
        Samples over [0, T]; ``.final`` is the end state.

    Raises
    ------
    ChartDomainError
        Closed loop: the state left the active segment's chart.
    PlanningError
        Re-anchoring a segment did not converge.
    ConfigurationError
        Malformed arguments (``plan`` not a Plan, a bad ``start``, tolerances, sample
        count or ``max_step``); the integration failed, diverged or needed more than
        :data:`.model.MAX_EVALUATIONS` evaluations on a segment.
    """
    if not isinstance(plan, Plan):
        raise ConfigurationError(f'plan must be a Plan, got {type(plan).__name__}')
    rtol, atol = check_tolerances(rtol, atol)
    samples = check_samples(samples_per_segment, 'samples_per_segment')
    try:
        step = float(max_step)
    except (TypeError, ValueError):
        step = float('nan')
    if isinstance(max_step, (bool, np.bool_)) or not step > 0.0:
        raise ConfigurationError(f'max_step must be a positive number of seconds, got '
                                 f'{max_step!r}')
    if not isinstance(reanchor, (bool, np.bool_)):
        raise ConfigurationError(f'reanchor must be True or False, got {reanchor!r}')
    z = validate_configuration(plan.start if start is None else start, plan.trailers,
                               name='start configuration').copy()
    length = plan.hitch_length
    times, states = [np.array([0.0])], [z[None, :]]
    for segment in plan.segments:
        if closed_loop:
            # The state entering a segment must lie in its chart (φ raises otherwise;
            # re-anchoring maps it through φ itself).
            if reanchor:
                segment = segment.reanchored(z)
            else:
                segment.chart.phi(segment.to_unit(z))

            def rhs(t: float, q: np.ndarray, seg=segment) -> np.ndarray:
                try:
                    v1, v2 = seg.feedback_commands(t, q, check=False)
                except ConfigurationError:
                    # A trial stage thrown far off (angles beyond the configurations'
                    # range) by the ill-conditioned feedback near a chart boundary: a
                    # non-finite slope makes the error control reject the step.
                    return np.full(q.shape, np.inf)
                return raw_velocity(q, v1, v2, length)
        else:

            def rhs(t: float, q: np.ndarray, seg=segment) -> np.ndarray:
                v1, v2 = seg.commands(np.array(t))
                return raw_velocity(q, float(v1), float(v2), length)
        # A warped segment is integrated between the times of its warp's knots, where
        # the pace w' has kinks that an integrator of high order should not step over.
        t_eval = np.linspace(segment.t_start, segment.t_end, samples)
        breaks = [segment.t_start, segment.t_end] if segment.warp is None else \
            list(segment.t_start + segment.warp.tau * segment.duration)
        breaks[-1] = segment.t_end
        what = f'integration of segment at t = {segment.t_start:.3g} s'
        for a, b in zip(breaks[:-1], breaks[1:]):
            inside = t_eval[(t_eval > a) & (t_eval <= b)]
            t, y = integrate(rhs, (a, b), z, np.unique(np.concatenate([[a], inside, [b]])),
                             rtol, atol, step, what)
            z = y[:, -1].copy()
            keep = np.isin(t, inside)
            times.append(t[keep])
            states.append(y.T[keep])
    return Trajectory(np.concatenate(times), np.concatenate(states))
