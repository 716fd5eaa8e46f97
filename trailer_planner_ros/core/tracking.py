"""Tracking a plan with sampled commands: re-anchoring the running segment.

The paper's closed loop (§5, step iv) applies v1 = ν̂ u1 + η̂ u2, v2 = μ̂ u2
(inverse-feedback-transformation) at the measured configuration ζ. In the segment's KR
coordinates x = φ(ζ) the loop is the Kumpera–Ruiz system (kumpera-ruiz-control-system)
driven by the *planned* controls u(s): a perturbation δx(s) — a sampled command held
over a period, a measurement, a push — is not removed but carried to the segment's end
by the variational equation (:mod:`.sensitivity`), so one pass ends off the goal by
the perturbations accumulated over the whole plan.

The law
-------
Let the running segment be planned on normalised path time s ∈ [0, 1] (s = w(τ) with a
time warp), from p to its planned end q = x(1). At a plan time t_a with path time s_a
and measured configuration ζ_a, the controls on the rest of the segment are
re-anchored: on σ = (s − s_a) / (1 − s_a) ∈ [0, 1] the system is again of the form
(kumpera-ruiz-control-system) with controls (1 − s_a) u(s_a + (1 − s_a) σ), polynomials
of the same degrees (a change of the Chebyshev basis' domain), so the exact end-point
map (polynomial-system) of :mod:`.quadrature` applies to it. Starting from these
controls, minimum-norm Gauss–Newton steps (:func:`.solver.project_to_endpoint`) find
the nearest controls ũ(σ) with

    x(σ = 0) = φ(ζ_a),   x(σ = 1) = q

exactly (relative residual :data:`ANCHOR_TOLERANCE`). The loop then applies the inverse
feedback with ũ. Argument: right after an anchoring the KR error is zero and the rest
of the segment, executed without further perturbation, ends exactly at q; a
perturbation arising after t_a reaches the end multiplied by the segment's perturbation
map M(s) (:mod:`.sensitivity`, bounded by the plan's closed-loop gain), but only the
part of it arising after the *last* anchoring does, because every anchoring restarts
the error at zero. Anchoring every :attr:`TrackingLaw.interval` s of plan time, and at
once when the deviation from the anchored reference exceeds
:attr:`TrackingLaw.deviation`, bounds the end error by the gain times the
perturbation of the last interval instead of that of the whole plan. The anchored
controls are the planned ones plus a correction of the order of the error (the map is
a submersion at the planned controls: a minimum-norm step is linear in the residual),
so the commands stay close to the plan's.

Large corrections are cut. Near the segment's end a correction of a given error needs
controls that grow as the rest of the segment shrinks (the Jacobian of the end point
with respect to the controls on [s_a, 1] vanishes with 1 − s_a), and a violent
correction makes the held commands' own error larger than the one it removes. So no
anchoring happens in the last :attr:`TrackingLaw.final_window` s of a segment, and a
correction larger than :attr:`TrackingLaw.max_correction` of the controls is applied
only in part, α = max_correction / correction of the Gauss–Newton correction: to
first order the end error is then multiplied by 1 − α, and the next anchoring goes on
from there; a part that would not end nearer the planned end than the running
controls (far from the linear regime) is not applied. An anchoring that does not
converge leaves the previous anchor in place (a failed correction never stops the
loop). The next segment of a chain starts from the configuration actually reached and
is anchored there.

Commands are held over a period (zero-order hold) and computed as the node does
(:func:`period_command`): at the period's midpoint, with the configuration predicted
there under the previous command, so that the sampled loop stays second-order accurate;
plus the mean of the anchored reference's commands over the period minus their
midpoint value, so that a command that changes fast within a period (a cusp passed
quickly) still moves the car's heading (θn' = v1 in trailer-control-system) by the
reference's increment; and slowed along the plan (the same path: the system is
driftless) where a limit would be exceeded. :func:`simulate_tracking` runs that loop
against the exact model with seeded perturbations, the core-level check of the node's
execution.

The zero-order-hold integration (:func:`rk4`, :func:`integrate_commands`) is the
prediction both nodes use (latency compensation in the planner, the simulator's model).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import functools
import math
from typing import List, Optional, Sequence

import numpy as np
from numpy.polynomial import chebyshev
from numpy.typing import ArrayLike

from .errors import ConfigurationError, PlanningError, PlanningTimeout
from .pattern import validate_configuration
from .plan import Plan
from .quadrature import KRTrajectory, PolynomialControls, endpoint, kr_trajectory
from .segment import Segment
from .solver import project_to_endpoint

__all__ = ['fast_velocity', 'rk4', 'integrate_commands', 'MAX_STEPS', 'TrackingLaw', 'Anchor',
           'Tracker', 'PeriodCommand', 'period_command', 'TrackingRun', 'simulate_tracking',
           'ANCHOR_TOLERANCE', 'ANCHOR_ITERATIONS', 'ANCHOR_UNDAMPED_STEPS', 'MIN_PACE']

#: Upper bound on Runge–Kutta steps in one :func:`rk4` call (bounded loops everywhere).
MAX_STEPS = 100_000
#: Relative end-point residual of an anchoring (the error it leaves at the segment's end
#: is this times max(1, |p|, |q|), far below a sampled loop's own error).
ANCHOR_TOLERANCE = 1e-10
#: Damped Gauss–Newton steps of one anchoring at most (after the plain ones).
ANCHOR_ITERATIONS = 12
#: Plain (undamped) minimum-norm Gauss–Newton steps tried first: the guess is the
#: previous anchor's controls, a small correction away, where they converge
#: quadratically.
ANCHOR_UNDAMPED_STEPS = 4
#: Slowest pace along the plan when a command is scaled into the velocity limits: below
#: it the command exceeds the limits instead of the maneuver stalling.
MIN_PACE = 0.1


def fast_velocity(zeta: Sequence[float] | np.ndarray, v1: float, v2: float,
                  hitch_length: float) -> List[float]:
    """Return ζ' = τ1 v1 + τ2 v2 at one configuration, as a list of floats.

    Same formulas as :func:`.model.velocity` (trailer-control-system): ξ1' = P_1 cos θ0
    v2, ξ2' = P_1 sin θ0 v2, θ_{k-1}' = s_k P_{k+1} v2 / L, θn' = v1, with
    P_k = c_k … c_n, in plain floats (it runs hundreds of times per second inside the
    nodes' callbacks).
    """
    theta = zeta[2:]
    n = len(theta) - 1
    out = [0.0] * (n + 3)
    out[-1] = v1
    product = 1.0
    for k in range(n, 0, -1):
        hitch = theta[k] - theta[k - 1]
        out[2 + k - 1] = math.sin(hitch) * product * v2 / hitch_length
        product *= math.cos(hitch)
    out[0] = product * math.cos(theta[0]) * v2
    out[1] = product * math.sin(theta[0]) * v2
    return out


def rk4(zeta: Sequence[float] | np.ndarray, v1: float, v2: float, duration: float,
        hitch_length: float, max_step: float = 0.005) -> np.ndarray:
    """Integrate ζ' = τ1 v1 + τ2 v2 with constant (v1, v2) over ``duration`` s.

    Classic fourth-order Runge–Kutta with at most :data:`MAX_STEPS` steps.

    Parameters
    ----------
    zeta : array_like, shape (n + 3,)
    v1, v2 : float
        Yaw rate in rad/s and speed in m/s.
    duration : float
        Time in s (<= 0: ``zeta`` is returned unchanged).
    hitch_length : float
        L in m.
    max_step : float
        Largest Runge–Kutta step in s.

    Returns
    -------
    numpy.ndarray, shape (n + 3,)
    """
    if duration <= 0.0 or (v1 == 0.0 and v2 == 0.0):
        return np.array(zeta, dtype=float)
    z = [float(v) for v in zeta]
    v1, v2, length = float(v1), float(v2), float(hitch_length)
    steps = min(MAX_STEPS, max(1, int(math.ceil(duration / max_step))))
    h = duration / steps
    for _ in range(steps):
        k1 = fast_velocity(z, v1, v2, length)
        k2 = fast_velocity([a + 0.5 * h * b for a, b in zip(z, k1)], v1, v2, length)
        k3 = fast_velocity([a + 0.5 * h * b for a, b in zip(z, k2)], v1, v2, length)
        k4 = fast_velocity([a + h * b for a, b in zip(z, k3)], v1, v2, length)
        z = [a + (h / 6.0) * (p + 2.0 * q + 2.0 * r + s)
             for a, p, q, r, s in zip(z, k1, k2, k3, k4)]
    return np.array(z)


def integrate_commands(zeta: Sequence[float] | np.ndarray, t_from_ns: int, t_to_ns: int,
                       commands: Sequence[tuple], hitch_length: float,
                       max_step: float = 0.005) -> np.ndarray:
    """Integrate from ``t_from_ns`` to ``t_to_ns`` under stamped commands.

    Parameters
    ----------
    zeta : array_like, shape (n + 3,)
        Configuration at ``t_from_ns``.
    t_from_ns, t_to_ns : int
        Times in ns (nothing happens when ``t_to_ns <= t_from_ns``).
    commands : sequence of (stamp_ns, v1, v2)
        Sorted by stamp; each holds from its stamp to the next one. Before the first
        stamp the velocity is zero.
    hitch_length : float
    max_step : float

    Returns
    -------
    numpy.ndarray, shape (n + 3,)
    """
    z = np.array(zeta, dtype=float)
    if t_to_ns <= t_from_ns:
        return z
    v1, v2 = 0.0, 0.0
    t = t_from_ns
    for stamp, c1, c2 in commands:
        if stamp <= t:
            v1, v2 = c1, c2
            continue
        if stamp >= t_to_ns:
            break
        z = rk4(z, v1, v2, (stamp - t) * 1e-9, hitch_length, max_step)
        t = stamp
        v1, v2 = c1, c2
    return rk4(z, v1, v2, (t_to_ns - t) * 1e-9, hitch_length, max_step)


def _positive(value: float, name: str, unit: str) -> float:
    """Return ``value`` as a float > 0 (ConfigurationError otherwise)."""
    try:
        number = math.nan if isinstance(value, (bool, np.bool_, str)) else float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not (math.isfinite(number) and number > 0.0):
        raise ConfigurationError(f'{name} must be a positive finite number{unit}, got '
                                 f'{value!r}')
    return number


@dataclass(frozen=True)
class TrackingLaw:
    """When and how far the running segment is re-anchored (see the module docstring).

    Attributes
    ----------
    interval : float
        Plan time between two anchorings, s.
    deviation : float
        Deviation (max-abs, m and rad) of the configuration from the anchored
        reference that anchors at once, before ``interval`` has passed.
    final_window : float
        No anchoring in the last ``final_window`` s (plan time) of a segment.
    max_correction : float
        Largest change of the anchored controls' coefficients, relative to their
        largest one (max-abs); a larger correction is cut to this size along its
        direction.

    Raises
    ------
    ConfigurationError
        A value that is not a positive finite number.
    """

    interval: float = 0.1
    deviation: float = 5e-4
    final_window: float = 0.05
    max_correction: float = 0.05

    def __post_init__(self) -> None:
        """Check that every value is a positive finite number."""
        for name, unit in (('interval', ' of s'), ('deviation', ' (m, rad)'),
                           ('final_window', ' of s'), ('max_correction', '')):
            object.__setattr__(self, name, _positive(getattr(self, name), f'tracking {name}',
                                                     unit))


@dataclass(frozen=True, eq=False)
class Anchor:
    """The rest of one segment re-anchored at a measured configuration.

    Attributes
    ----------
    index : int
        Index of the segment in the plan.
    t : float
        Plan time of the anchoring, s.
    s : float
        The segment's path time s_a ∈ [0, 1) there.
    trajectory : KRTrajectory
        x(σ), σ = (s − s_a) / (1 − s_a) ∈ [0, 1], from φ(ζ_a) to the segment's planned
        end (unit model).
    correction : float
        Max-abs change of the controls' coefficients made by the anchoring, relative
        to their largest one (at most :attr:`TrackingLaw.max_correction`).
    exact : bool
        Whether the trajectory ends at the planned end (False: a part of the exact
        correction, cut to :attr:`TrackingLaw.max_correction`).
    """

    index: int
    t: float
    s: float
    trajectory: KRTrajectory
    correction: float
    exact: bool = True

    def sigma(self, s: float) -> float:
        """Return σ = (s − s_a) / (1 − s_a), clipped to [0, 1]."""
        return min(max((s - self.s) / (1.0 - self.s), 0.0), 1.0)


@functools.lru_cache(maxsize=64)
def _interpolation(degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev points σ_k on [0, 1] and the inverse of their Vandermonde matrix.

    ``inverse @ values`` gives the shifted Chebyshev coefficients of the polynomial of
    degree ``degree`` with these values at the points (read-only arrays, cached).
    """
    points = 0.5 * (1.0 - np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)))
    inverse = np.linalg.inv(chebyshev.chebvander(2.0 * points - 1.0, degree))
    points.flags.writeable = False
    inverse.flags.writeable = False
    return points, inverse


def _restricted(controls: PolynomialControls, start: float) -> PolynomialControls:
    """Return (1 − a) u(a + (1 − a) σ) on σ ∈ [0, 1] for controls u on [0, 1], a = start.

    The same degrees: interpolation at d + 1 Chebyshev points is exact for a
    polynomial of degree d (up to rounding).
    """
    scale = 1.0 - start
    parts = []
    for c in (controls.u1, controls.u2):
        points, inverse = _interpolation(c.size - 1)
        values = chebyshev.chebval(2.0 * (start + scale * points) - 1.0, c)
        parts.append(inverse @ (scale * values))
    return PolynomialControls(parts[0], parts[1])


def _path_time(segment: Segment, t: float) -> tuple[float, float]:
    """Return (s, ds/dτ) of a segment at plan time t (τ clipped to [0, 1])."""
    tau = float(segment.unit_time(float(t)))
    if segment.warp is None:
        return tau, 1.0
    return segment.warp.at(tau)


@dataclass(frozen=True, eq=False)
class Tracker:
    """The tracking law on one plan: the current anchor and how to use it.

    Immutable: :meth:`update` returns the tracker to use from then on.

    Attributes
    ----------
    plan : Plan
    law : TrackingLaw or None
        None: the paper's closed loop on the planned controls (no anchoring).
    anchor : Anchor or None
        The running anchor (None before the first one, or where the running segment
        has none).
    anchorings, refusals : int
        Anchorings made, and refused (the correction did not converge, or a part of
        it would not end nearer the planned end).
    last_try : (int, float, bool) or None
        Segment index and plan time of the last anchoring tried, and whether it was
        refused (after a refusal the next try waits for the interval).
    """

    plan: Plan
    law: Optional[TrackingLaw] = field(default_factory=TrackingLaw)
    anchor: Optional[Anchor] = None
    anchorings: int = 0
    refusals: int = 0
    last_try: Optional[tuple[int, float, bool]] = None

    def __post_init__(self) -> None:
        """Check the types (without a law any object with a Plan's methods will do)."""
        if self.law is None:
            return
        if not isinstance(self.law, TrackingLaw):
            raise ConfigurationError(f'law must be a TrackingLaw or None, got '
                                     f'{type(self.law).__name__}')
        if not isinstance(self.plan, Plan):
            raise ConfigurationError(f'plan must be a Plan, got {type(self.plan).__name__}')

    def _index(self, t: float) -> int:
        ends = [seg.t_end for seg in self.plan.segments[:-1]]
        return int(np.searchsorted(ends, t, side='right'))

    def _active(self, t: float) -> tuple[int, Segment, Optional[Anchor]]:
        index = self._index(min(max(t, 0.0), self.plan.duration))
        anchor = self.anchor
        if anchor is not None and (anchor.index != index or t < anchor.t):
            anchor = None
        return index, self.plan.segments[index], anchor

    def reference(self, t: float) -> np.ndarray:
        """Return the configuration the loop steers along at plan time t, shape (n + 3,).

        The anchored trajectory where the running segment has an anchor, else the plan.
        """
        if self.law is None:
            return np.asarray(self.plan.configuration(float(t)), dtype=float)
        index, segment, anchor = self._active(float(t))
        if anchor is None:
            return np.asarray(self.plan.configuration(float(t)), dtype=float)
        s, _ = _path_time(segment, t)
        x = np.array(anchor.trajectory.at(anchor.sigma(s)))
        return segment.to_physical(segment.chart.psi(x))

    def commands(self, t: float, zeta: ArrayLike, check: bool = True
                 ) -> tuple[float, float]:
        """Return the closed-loop yaw rate v1 (rad/s) and speed v2 (m/s) at time t and ζ.

        The inverse feedback (inverse-feedback-transformation) at ζ with the anchored
        controls, or the plan's (:meth:`.plan.Plan.feedback_commands`); zero past the
        plan's end.

        Raises
        ------
        ChartDomainError
            ``check`` and ζ outside the running segment's chart.
        """
        t = float(t)
        if self.law is None:
            return self.plan.feedback_commands(t, zeta)
        if t >= self.plan.duration:
            return 0.0, 0.0
        index, segment, anchor = self._active(t)
        if anchor is None:
            return segment.feedback_commands(t, np.asarray(zeta, dtype=float), check=check)
        s, rate = _path_time(segment, t)
        u1, u2 = anchor.trajectory.controls.at(anchor.sigma(s))
        z = segment.to_unit(np.asarray(zeta, dtype=float)).tolist()
        v1, v2 = segment.chart.commands_at(z, u1, u2, check=check)
        pace = rate / (segment.duration * (1.0 - anchor.s))
        return v1 * pace, v2 * segment.hitch_length * pace

    def due(self, t: float, zeta: ArrayLike) -> bool:
        """Return whether the law anchors at plan time t with configuration ζ."""
        if self.law is None:
            return False
        t = float(t)
        index, segment, anchor = self._active(t)
        if segment.t_end - t <= self.law.final_window:
            return False
        last = self.last_try
        if last is None or last[0] != index or t - last[1] >= self.law.interval * (1 - 1e-9):
            return True
        if last[2] or anchor is None:
            return False
        deviation = float(np.max(np.abs(np.asarray(zeta, dtype=float) - self.reference(t))))
        return deviation > self.law.deviation

    def update(self, t: float, zeta: ArrayLike) -> 'Tracker':
        """Anchor at plan time t from the configuration ζ when the law says so.

        Returns
        -------
        Tracker
            This tracker when nothing is due; else one with the new anchor, or with one
            more refusal (and the previous anchor) where the correction did not
            converge or a part of it would not end nearer the planned end.

        Raises
        ------
        ChartDomainError
            ζ is outside the running segment's chart.
        """
        if not self.due(t, zeta):
            return self
        assert self.law is not None
        t = float(t)
        index, segment, anchor = self._active(t)
        s, _ = _path_time(segment, t)
        if anchor is None:
            guess = _restricted(segment.trajectory.controls, s)
        else:
            guess = _restricted(anchor.trajectory.controls, anchor.sigma(s))
        p = segment.chart.phi(segment.to_unit(np.asarray(zeta, dtype=float)))
        try:
            found = self._corrected(segment.chart.pattern.singular, p,
                                    segment.trajectory.end, guess)
        except (PlanningError, PlanningTimeout, ConfigurationError):
            found = None  # not converged, or an overflow far from the linear regime
        if found is None:
            return replace(self, refusals=self.refusals + 1, last_try=(index, t, True))
        trajectory, correction, exact = found
        new = Anchor(index, t, s, trajectory, correction, exact)
        return replace(self, anchor=new, anchorings=self.anchorings + 1,
                       last_try=(index, t, False))

    def _corrected(self, flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray,
                   guess: PolynomialControls
                   ) -> Optional[tuple[KRTrajectory, float, bool]]:
        """Return the anchored trajectory from p to q, its correction and exactness.

        None where a cut correction would not end nearer q than ``guess`` does.
        """
        assert self.law is not None
        controls = project_to_endpoint(flags, p, q, guess, max_iterations=ANCHOR_ITERATIONS,
                                       tolerance=ANCHOR_TOLERANCE,
                                       undamped_steps=ANCHOR_UNDAMPED_STEPS)
        scale = max(float(np.max(np.abs(guess.vector))), 1e-300)
        correction = float(np.max(np.abs(controls.vector - guess.vector))) / scale
        exact = correction <= self.law.max_correction
        if not exact:
            # A part of the step: to first order the end error shrinks by the factor
            # 1 − α; kept only where it does end nearer the planned end than the
            # running controls would from here (far from the linear regime a cut
            # Gauss–Newton step can lead further off).
            alpha = self.law.max_correction / correction
            controls = PolynomialControls.from_vector(
                guess.vector + alpha * (controls.vector - guess.vector), guess.degrees[0])
            correction = self.law.max_correction
        trajectory = kr_trajectory(flags, p, controls)
        if not exact and not (np.max(np.abs(trajectory.end - q))
                              < np.max(np.abs(endpoint(flags, p, guess) - q))):
            return None
        return trajectory, correction, exact


@dataclass(frozen=True)
class PeriodCommand:
    """The command of one period and where it leaves the plan time.

    Attributes
    ----------
    v1, v2 : float
        Yaw rate (rad/s) and speed (m/s), held over the period.
    t_end : float
        Plan time at the end of the period, s.
    within : bool
        Whether the command is within the limits (False only at :data:`MIN_PACE`).
    """

    v1: float
    v2: float
    t_end: float
    within: bool


def period_command(tracker: Tracker, t: float, zeta: ArrayLike,
                   previous: tuple[float, float], dt: float, hitch_length: float,
                   max_speed: float = 0.0, max_yaw_rate: float = 0.0) -> PeriodCommand:
    """Return the command held over one period from plan time t and configuration ζ.

    The commands are evaluated at the period's midpoint: at the configuration
    predicted there under the ``previous`` command (an O(dt²) guess, which keeps the
    sampled loop second-order accurate) and at the plan time of the midpoint; with a
    law, corrected by the reference's commands' mean over the period minus their
    midpoint value (three-point Gauss–Legendre along the anchored reference). Where
    they would exceed ``max_speed`` or ``max_yaw_rate`` the plan time advances more
    slowly and the commands shrink by the same factor (the same path: the system is
    driftless), down to :data:`MIN_PACE`; evaluated once more at the slower pace's
    midpoint.

    Parameters
    ----------
    tracker : Tracker
    t : float
        Plan time at the start of the period, s.
    zeta : array_like, shape (n + 3,)
        Configuration (predicted) at the start of the period.
    previous : (float, float)
        The command of the previous period.
    dt : float
        Period, s (> 0).
    hitch_length : float
        L in m.
    max_speed, max_yaw_rate : float
        Limits (m/s, rad/s); 0 for none.

    Raises
    ------
    ChartDomainError
        The configuration is outside the running segment's chart.
    ConfigurationError
        Non-finite commands.
    """
    duration = tracker.plan.duration
    z_mid = rk4(np.asarray(zeta, dtype=float), previous[0], previous[1], 0.5 * dt, hitch_length)
    s0 = min(t, duration)
    pace = 1.0
    for _ in range(2):
        s1 = min(s0 + pace * dt, duration)
        w1, w2 = _held_commands(tracker, s0, s1, z_mid)
        used = (s1 - s0) / dt
        v1, v2 = float(w1) * used, float(w2) * used
        within = _within_limits(v1, v2, max_speed, max_yaw_rate)
        if within >= 1.0:
            break
        pace = max(MIN_PACE, used * within)
    if not (math.isfinite(v1) and math.isfinite(v2)):
        raise ConfigurationError(f'non-finite command v1={v1!r}, v2={v2!r}')
    if within < 1.0:
        # Into the limits (the midpoint's commands were still a little above them),
        # but not slower than MIN_PACE (a last, short period may be slower).
        factor = within if used <= MIN_PACE else max(within, MIN_PACE / used)
        v1, v2, s1 = v1 * factor, v2 * factor, s0 + (s1 - s0) * factor
        within = _within_limits(v1, v2, max_speed, max_yaw_rate)
    return PeriodCommand(v1, v2, s1, within >= 1.0 - 1e-12)


#: Offset (in half-periods) and weight of the outer nodes of three-point Gauss–Legendre.
_GAUSS_OFFSET, _GAUSS_WEIGHT = math.sqrt(0.6), 5.0 / 18.0


def _held_commands(tracker: Tracker, s0: float, s1: float, z_mid: np.ndarray
                   ) -> tuple[float, float]:
    """Return the commands to hold over plan times [s0, s1], per unit plan time.

    The feedback at the midpoint and its configuration; with a law, plus the difference
    between the mean of the reference's commands over the period (three-point
    Gauss–Legendre along the anchored reference) and their midpoint value: the held
    command then moves the car's heading, θn' = v1, by the reference's own increment,
    where the commands change fast (a cusp passed quickly).
    """
    mid = 0.5 * (s0 + s1)
    w1, w2 = tracker.commands(mid, z_mid)
    if tracker.law is None or s1 <= s0:
        return w1, w2
    r1, r2 = tracker.commands(mid, tracker.reference(mid), check=False)
    h = 0.5 * (s1 - s0) * _GAUSS_OFFSET
    for t in (mid - h, mid + h):
        a1, a2 = tracker.commands(t, tracker.reference(t), check=False)
        w1 += _GAUSS_WEIGHT * (a1 - r1)
        w2 += _GAUSS_WEIGHT * (a2 - r2)
    return w1, w2


def _within_limits(v1: float, v2: float, max_speed: float, max_yaw_rate: float) -> float:
    """Return the factor (≤ 1) that brings (v1, v2) within the limits, or 1."""
    factor = 1.0
    for value, limit in ((v1, max_yaw_rate), (v2, max_speed)):
        if abs(value) > limit > 0.0:
            factor = min(factor, limit / abs(value))
    return factor


@dataclass(frozen=True)
class TrackingRun:
    """The outcome of :func:`simulate_tracking`.

    Attributes
    ----------
    final : numpy.ndarray, shape (n + 3,)
        Configuration when the plan's time ran out.
    final_error : float
        max-abs distance of ``final`` from the goal (m, rad; angles not wrapped).
    max_deviation : float
        Largest deviation (max-abs) of the configuration from the plan at a period's
        start.
    periods : int
    anchorings, refusals : int
        As in :class:`Tracker`.
    """

    final: np.ndarray
    final_error: float
    max_deviation: float
    periods: int
    anchorings: int
    refusals: int


def simulate_tracking(plan: Plan, rate: float, law: Optional[TrackingLaw] = None,
                      anchored: bool = True, start: Optional[ArrayLike] = None,
                      kicks: Sequence[tuple[float, ArrayLike]] = (),
                      max_speed: float = 0.0, max_yaw_rate: float = 0.0,
                      max_periods: int = 1_000_000, max_step: float = 0.001) -> TrackingRun:
    """Run the node's sampled closed loop against the exact model (zero-order hold).

    Every period of 1 / ``rate`` s, as the planner node does: :func:`period_command`
    gives the command from the configuration at the period's start (the node's
    prediction of it is exact here), the tracker is updated at the configuration
    predicted at the next period's start under that command (:func:`rk4`, the node's
    steps), and the model (trailer-control-system) is integrated under it (:func:`rk4`,
    steps of at most ``max_step``) until the next period; the plan time advances as the
    command says. A kick (physical time s, δζ) adds δζ to the state at
    the first period starting at or after that time.

    Parameters
    ----------
    plan : Plan
    rate : float
        Command rate, Hz.
    law : TrackingLaw, optional
        Default :class:`TrackingLaw`'s defaults.
    anchored : bool
        False: the paper's closed loop on the planned controls.
    start : array_like, shape (n + 3,), optional
        Initial state (default the plan's start).
    kicks : sequence of (float, array_like)
    max_speed, max_yaw_rate : float
        Limits as in :func:`period_command`.
    max_periods : int
        Bound on the number of periods.
    max_step : float
        Integration step bound, s.

    Raises
    ------
    ConfigurationError
        Malformed arguments, or more than ``max_periods`` periods.
    ChartDomainError
        The state left the running segment's chart.
    """
    if not isinstance(plan, Plan):
        raise ConfigurationError(f'plan must be a Plan, got {type(plan).__name__}')
    dt = 1.0 / _positive(rate, 'rate', ' of Hz')
    n = plan.trailers
    z = validate_configuration(plan.start if start is None else start, n,
                               name='start configuration').copy()
    pending = sorted(((float(time), np.asarray(delta, dtype=float)) for time, delta in kicks),
                     key=lambda item: item[0])
    for _, delta in pending:
        if delta.shape != (n + 3,) or not np.all(np.isfinite(delta)):
            raise ConfigurationError(f'a kick must be {n + 3} finite numbers')
    tracker = Tracker(plan, (law or TrackingLaw()) if anchored else None)
    hitch = plan.hitch_length
    previous = (0.0, 0.0)
    t_plan, elapsed, periods, worst = 0.0, 0.0, 0, 0.0
    while t_plan < plan.duration - 1e-12:
        if periods >= max_periods:
            raise ConfigurationError(f'the plan did not end within {max_periods} periods')
        while pending and pending[0][0] <= elapsed + 1e-12:
            z = z + pending.pop(0)[1]
        worst = max(worst, float(np.max(np.abs(z - plan.configuration(t_plan)))))
        step = period_command(tracker, t_plan, z, previous, dt, hitch, max_speed,
                              max_yaw_rate)
        # As the node: anchor once the command is out, from the configuration
        # predicted at the next period's start under it.
        tracker = tracker.update(step.t_end, rk4(z, step.v1, step.v2, dt, hitch))
        z = rk4(z, step.v1, step.v2, dt, hitch, max_step)
        previous = (step.v1, step.v2)
        t_plan = step.t_end
        elapsed += dt
        periods += 1
    error = float(np.max(np.abs(z - plan.goal)))
    return TrackingRun(z, error, worst, periods, tracker.anchorings, tracker.refusals)
