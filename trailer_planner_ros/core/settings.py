"""The planner's tuned constants, in one frozen, dimensionless settings object.

Every figure here is for the unit model (hitch length 1; positions in hitch lengths,
angles in rad, efforts ∫(v1² + v2²) dt at a duration of 1 s), so no setting depends on
the hitch length or the timing of a request. The evidence for each value, with the
command that reproduces it, is in docs/tuning.md. A search's counted work is not here
but in :class:`.budget.SearchBudget`.
"""

from __future__ import annotations

from dataclasses import dataclass

from .errors import ConfigurationError
from .route import STEERING_GAIN

__all__ = ['GOAL_TOLERANCE', 'PlannerSettings', 'SETTINGS']

#: Largest accepted distance (m, rad) of the planned end configuration from the goal.
GOAL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class PlannerSettings:
    """Tuned constants of the planner's strategies (see docs/tuning.md).

    Attributes
    ----------
    margin_floor : float
        Smallest chart margin a minimal-mode candidate may have on its grid.
    accept_margin : float
        Smallest chart margin a path may have between its end points; below it the
        inverse feedback is so ill-conditioned that a closed loop misses the goal. A
        path whose own end points lie closer to the boundary is held to half their
        margin.
    max_closed_loop_gain : float
        Largest accepted closed-loop gain of a segment: a perturbation of 1e-12 (the
        integrator's tolerance in the closed-loop checks) may grow to 1e-7 by the
        segment's end. Per segment, since the closed loop re-anchors every segment.
    grid_samples : int
        Points of a candidate's first check (finite commands, margin).
    check_samples : int
        Points of a segment's margin and fold checks.
    select_evaluations : int
        Most truncated charts :func:`.chart_choice.select_chart` scores in its
        backtracking search (there are 2^(n+2) − 4: 124 for five trailers).
    route_step : float
        Travel between the straightening route's way points (hitch lengths).
    route_straight : float
        Largest hitch angle (rad) of a train the route counts as straight.
    route_gains : tuple of float
        Steering gains of the straightening law the route is tried with, in order, each
        only after the route under the previous one failed.
    motion_nodes, motion_degree : int
        Chebyshev points and degree of the fit of a forward motion's KR controls.
    motion_iterations : int
        Most Gauss–Newton steps of a motion piece's correction onto its end point.
    motion_undamped_steps : int
        Plain Gauss–Newton steps tried first in that correction.
    motion_samples : int
        Grid of a motion piece's margin and gain checks.
    motion_end_tolerance : float
        Relative end-point residual first tried for the piece that ends at the goal.
    motion_fallback_tolerance : float
        Relative end-point residual a motion piece is held to where 1e-12 is below the
        rounding of its quadratures (such a piece's end is verified in configurations).
    track_step : float
        Travel between way points of the start's train driven onto the goal's line.
    track_tolerance : float
        How close (m and rad) to that line the train must get.
    join_distance : float
        How far behind the goal's train the tracked train is joined to it.
    gentle_middle_trailers : int
        Most trailers for which the route's middle is also planned as one gentle span.
    route_end_tolerance : float
        Largest distance of the route's last piece's end from the goal before a
        correcting segment is tried (a tenth of :data:`GOAL_TOLERANCE`).
    piece_end_tolerance : float
        Largest distance of a motion piece's end, mapped back by ψ, from its end
        configuration where that is checked (half of :data:`GOAL_TOLERANCE`).
    route_comparison_effort : float
        Effort of a gentle plan found in the charts (unit model, 1 s) above which the
        straightening route is planned too and the plan of less effort is kept.
    route_comparison_effort_one_trailer : float
        The same threshold for one trailer, whose route is short and cheap to plan.
    """

    margin_floor: float = 1e-6
    accept_margin: float = 1e-3
    max_closed_loop_gain: float = 1e5
    grid_samples: int = 129
    check_samples: int = 257
    select_evaluations: int = 256
    route_step: float = 0.5
    route_straight: float = 0.05
    route_gains: tuple[float, ...] = (STEERING_GAIN, 3.0, 10.0)
    motion_nodes: int = 40
    motion_degree: int = 12
    motion_iterations: int = 40
    motion_undamped_steps: int = 12
    motion_samples: int = 65
    motion_end_tolerance: float = 1e-14
    motion_fallback_tolerance: float = 1e-10
    track_step: float = 2.0
    track_tolerance: float = 1e-2
    join_distance: float = 4.0
    gentle_middle_trailers: int = 4
    route_end_tolerance: float = 0.1 * GOAL_TOLERANCE
    piece_end_tolerance: float = 0.5 * GOAL_TOLERANCE
    route_comparison_effort: float = 250.0
    route_comparison_effort_one_trailer: float = 60.0

    def __post_init__(self) -> None:
        positive = ('margin_floor', 'accept_margin', 'max_closed_loop_gain', 'route_step',
                    'route_straight', 'motion_end_tolerance', 'motion_fallback_tolerance',
                    'track_step', 'track_tolerance', 'join_distance', 'route_end_tolerance',
                    'piece_end_tolerance')
        for name in positive:
            value = getattr(self, name)
            if not (_is_number(value) and value > 0):
                raise ConfigurationError(f'PlannerSettings.{name} must be > 0, got {value!r}')
        for name in ('route_comparison_effort', 'route_comparison_effort_one_trailer'):
            value = getattr(self, name)
            if not (_is_number(value) and value >= 0):
                raise ConfigurationError(f'PlannerSettings.{name} must be >= 0, got {value!r}')
        counts = ('grid_samples', 'check_samples', 'select_evaluations', 'motion_nodes',
                  'motion_degree', 'motion_iterations', 'motion_samples')
        for name in counts:
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 2):
                raise ConfigurationError(f'PlannerSettings.{name} must be an integer >= 2, '
                                         f'got {value!r}')
        for name in ('motion_undamped_steps', 'gentle_middle_trailers'):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 0):
                raise ConfigurationError(f'PlannerSettings.{name} must be an integer >= 0, '
                                         f'got {value!r}')
        if not (isinstance(self.route_gains, tuple) and self.route_gains
                and all(_is_number(g) and g > 0 for g in self.route_gains)):
            raise ConfigurationError(f'PlannerSettings.route_gains must be positive gains, got '
                                     f'{self.route_gains!r}')

    def route_comparison(self, trailers: int) -> float:
        """Return the effort at 1 s above which a gentle plan is compared with the route."""
        return (self.route_comparison_effort_one_trailer if trailers == 1
                else self.route_comparison_effort)


def _is_number(value: object) -> bool:
    """Whether ``value`` is a real number (not a bool, not NaN)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and value == value)


#: The settings every planning call uses unless given others.
SETTINGS = PlannerSettings()
