"""Exact motion planning of the n-trailer through the singular locus (paper §4–5).

``plan(start, goal)`` returns a :class:`.plan.Plan` whose open-loop commands steer the
trailer system *exactly* (to rounding) from ``start`` to ``goal``. The steps:

1. **Validate and scale.** Configurations are checked; positions are divided by the
   hitch length L so that the paper's unit model applies.
1b. **Local moves (gentle mode).** A start on the singular locus with a goal nearby
   (:func:`.local.is_local_case`) is planned first as one gentle segment in the
   cheapest of a few turned frames (:func:`.local.plan_local`; the KR coordinates are
   not invariant under rotations); such a plan is final (not compared with the route).
   Where it finds none, the steps below plan it like any move. Steps 1b to 5c are the
   strategies of :mod:`.strategies`, tried in that order under one rule: the first
   that plans wins, except the comparison of step 5c.
2. **One chart if possible.** A chart is chosen joint by joint (base branch, then R or S
   at every joint) so that start and goal lie on the same sheets with the largest
   margin, backtracking where a choice leaves none for a later joint
   (:func:`.chart_choice.select_chart`). Inside one chart ψ is defined on all of ℝ^{n+3}, so
   every KR path maps back into the chart.
3. **Polynomial steering in KR coordinates.** ``mode='minimal'``: the paper's controls
   (u2 = b0, u1 of degree n + 1) by :func:`.solver.solve_minimal` (closed form or
   Newton); among the solutions whose path keeps a positive margin, the one of least
   effort is kept (documented rule). ``mode='gentle'`` (default): more coefficients
   than equations and the least-effort exact solution (:mod:`.gentle`), seeded by the
   minimal solutions.
4. **Via points.** When one segment cannot reach the goal (abnormal case b0 = 0,
   negative discriminant of the quadratic, a failed numerical solve) the segment is
   split at intermediate KR points of the same chart: fixed via points tried in a
   fixed order (gentle mode; minimal mode where its solve is a closed form), then in
   minimal mode meeting points (:func:`.solver.meeting_points`: two minimal segments,
   from each end, whose end points coincide, so both halves are exact by
   construction), which replace the fixed via points where its solve is numerical.
5. **Chains of charts.** When no chart contains both start and goal (θ0 across ±π/2
   between the tan and cot branches, a hitch angle past a sheet's boundary, large
   rotations), or when planning in the common chart fails, the straight line between
   them in (ξ, θ0, hitch angles) is bisected: each half is planned the same way, and
   only a half that fails is split again (at most ``max_charts`` spans; :mod:`.chain`,
   each span planned by :mod:`.one_chart`).
5b. **The straightening route.** When the chain fails (with four or more trailers it
   usually does: that line is no motion, and its pieces' KR coordinates are too far
   apart for double precision), way points are taken on actual motions instead: the
   car drives forward, steering towards its trailers' mean heading, from the start and
   from the goal until both trains are straight (:mod:`.route`); the start's train then
   drives onto the line of the goal's train, one short span joins it to the goal's train
   driven a little further along the line, and the plan follows the goal's motions
   backwards (:mod:`.straightening`). Each piece of a motion is its own KR controls
   fitted by polynomials and corrected onto the exact end point (else halved along the
   motion, and at the last planned like any span). In the gentle mode (up to
   ``settings.gentle_middle_trailers`` trailers) the middle is also planned as one
   gentle span between the straightened trains, and the route keeps the middle of less
   effort.
5c. **Gentle plans against the route.** In the gentle mode, a plan found in one chart
   or a chain of charts whose effort is high (above ``settings.route_comparison(n)`` on
   the unit model at a duration of 1 s: gentle segments that graze chart boundaries) is
   compared with the straightening route, and the plan of less effort is kept
   (:func:`.strategies.compare_with_route`).
6. **Time scaling.** Each segment is planned on s ∈ [0, 1]; it executes on
   [t_k, t_k + T_k]. Minimal mode: s = (t − t_k) / T_k, commands divided by T_k; T is
   given (shared between segments in proportion to their peak commands), or the
   smallest that keeps |v1| ≤ max_yaw_rate and |v2| ≤ max_speed. Gentle mode: a time
   warp s = w((t − t_k) / T_k) per segment (:mod:`.warp`, :func:`.timing.time_scaling`):
   with T, constant speed along each path and T shared in proportion to √(effort) (the
   least effort of the paths), unless that breaks a limit; otherwise (and without T)
   one limit reached all along, each segment as short as that allows, stretched to T
   if given.
7. **Verification.** The planned end configuration must match the goal to 1e-9 (m,
   rad) or :class:`.errors.PlanningError` is raised, and every segment's closed-loop
   gain (:mod:`.sensitivity`) must not exceed ``settings.max_closed_loop_gain`` — each is
   held to it during the search, so that the other root, via points and chains are
   tried instead — or :class:`.errors.UnreachableError` is raised: a plan that misses
   its goal, open or closed loop, is never returned. The bound is per segment because
   the closed loop re-anchors every segment at the state that reaches its start
   (:meth:`.segment.Segment.reanchored`, :func:`.execution.execute`): an error left
   at a junction is corrected there instead of being multiplied by the next segment's
   gain.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from . import clock
from . import strategies
from .budget import SearchBudget, allowance, resolve_budget, steps_spent
from .chart_choice import select_chart
from .distance import configuration_error, max_hitch, wrap
from .errors import ConfigurationError, PlanningError, UnreachableError
from .local import TurnedSegment
from .pattern import validate_configuration
from .plan import Crossing, Plan
from .search import SearchContext
from .segment import Segment
from .settings import GOAL_TOLERANCE, SETTINGS, PlannerSettings
from .strategies import Move
from .timing import time_scaling

__all__ = ['plan', 'select_chart', 'max_hitch', 'configuration_error', 'MODES',
           'GOAL_TOLERANCE', 'MAX_CLOSED_LOOP_GAIN', 'TIME_LIMIT']

#: Default safety net of :func:`plan` in s: far above what the default budget needs on
#: a loaded two-core machine, so that it only stops a search that cannot finish.
TIME_LIMIT = 120.0

#: Planning modes.
MODES = ('gentle', 'minimal')

#: Largest accepted closed-loop gain of a segment with the default settings.
MAX_CLOSED_LOOP_GAIN = SETTINGS.max_closed_loop_gain


def _positive(value: float | None, name: str, unit: str, required: bool = False
              ) -> float | None:
    """Return ``value`` as a positive finite float (None if absent and not required)."""
    if value is None:
        if required:
            raise ConfigurationError(f'{name} is required: a positive number in {unit}')
        return None
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigurationError(f'{name} must be a number in {unit}, got {value!r}') from None
    if not math.isfinite(number) or number <= 0.0:
        raise ConfigurationError(f'{name} must be positive and finite ({unit}), got {value!r}')
    return number


def plan(start: ArrayLike, goal: ArrayLike, *, trailers: int | None = None,
         mode: str = 'gentle', duration: float | None = None,
         max_speed: float | None = None, max_yaw_rate: float | None = None,
         hitch_length: float = 1.0, time_limit: float = TIME_LIMIT,
         max_charts: int | None = None, allow_fold: bool = True, route: bool = True,
         time_warp: bool | None = None, budget: SearchBudget | str | None = None,
         settings: PlannerSettings | None = None) -> Plan:
    """Plan an exact motion of the n-trailer from ``start`` to ``goal``.

    Parameters
    ----------
    start, goal : array_like, shape (n + 3,)
        Configurations (ξ1, ξ2, θ0, …, θn): the last trailer's axle in m, headings in
        rad (θ0 the last trailer, θn the car).
    trailers : int, optional
        n; when given the lengths must match.
    mode : {'gentle', 'minimal'}
        Least-effort exact plan (default) or the paper's minimal polynomial plan.
    duration : float, optional
        Total duration T in s. Without it, T is the smallest that respects the limits.
    max_speed : float, optional
        Limit on |v2| in m/s.
    max_yaw_rate : float, optional
        Limit on |v1| in rad/s.
    hitch_length : float
        L in m (> 0).
    time_limit : float
        Safety net in s (> 0; inf for none): a call that runs longer raises
        :class:`.errors.PlanningTimeout`, naming the stage. The search itself is bounded
        by ``budget``, never by the time left, so the plan does not depend on the
        machine's speed or load; chart formulas compiled on a pattern's first use
        (cached on disk, :mod:`.chart_cache`) count too.
    max_charts : int, optional
        Most spans of a chain of charts (≥ 2; default: the budget's ``chain_spans``).
    allow_fold : bool
        Whether a path may carry a hitch angle through ±π (a physical fold; the
        paper's own Figure 1 and 2 plans do). Charts are always chosen so that start
        and goal are joined without a fold when possible; with ``False`` a path that
        folds is rejected and via points or chains are tried instead.
    route : bool
        Whether to try the straightening route when the chain of charts fails: the car
        drives forward (steered towards its trailers' mean heading) from the start and
        from the goal until both trains are straight, the start's train drives onto the
        goal train's line and is joined to it, and the plan follows those motions (the
        goal's ones backwards) with short segments (:func:`.straightening.plan_route`). Such a plan
        has tens of segments and drives tens of hitch lengths. In the gentle mode the
        route is also planned where the plan found in the charts (one chart or a
        chain) costs more than ``settings.route_comparison(n)`` on the unit model at a
        duration of 1 s (:mod:`.strategies`), and the plan of less effort is returned
        (its reason gives both efforts).
    time_warp : bool, optional
        Whether to choose the pace along each segment's path (:mod:`.warp`): with a
        duration, constant speed along the path (the least effort of that path); with
        limits only, one limit reached everywhere (the shortest duration of that path).
        With both, the least-effort pace if it respects the limits, else the fastest one
        stretched to the duration. Without it the segments execute their polynomial
        controls in time, with the commands divided by each segment's duration, as in
        the paper. Default: True in
        the gentle mode, False in the minimal mode (the paper's plan). The path, the
        goal reached and the closed-loop gain are the same either way.
    budget : SearchBudget or str, optional
        Counted work of every search (:mod:`.budget`): a :class:`.budget.SearchBudget` or
        the name of a preset of :data:`.budget.BUDGETS` (default ``'default'``, the
        budget of the CLI and the node too). The same inputs and budget give the same
        plan.
    settings : PlannerSettings, optional
        The strategies' tuned constants (default :data:`.settings.SETTINGS`;
        docs/tuning.md gives their evidence).

    Returns
    -------
    Plan

    Raises
    ------
    ConfigurationError
        Malformed configurations or parameters (wrong length, NaN, n < 0, bad mode,
        zero or negative duration, neither duration nor both limits).
    UnreachableError
        No plan within the limits; the message says why (e.g. the duration is too
        short for the limits, no chain of charts found, the only plans found have a
        closed loop that amplifies perturbations more than
        ``settings.max_closed_loop_gain``).
    PlanningError
        A numerical failure (the plan would miss the goal).
    PlanningTimeout
        The safety net ``time_limit`` ran out; no plan is returned.
    """
    started = clock.now()
    # Step 1: validation and scaling to the unit model.
    if trailers is not None and (not isinstance(trailers, (int, np.integer))
                                 or isinstance(trailers, bool)):
        raise ConfigurationError(f'trailers must be an integer, got {trailers!r}')
    if trailers is not None and trailers < 0:
        raise ConfigurationError(f'number of trailers must be >= 0, got {trailers}')
    zs = validate_configuration(start, trailers, name='start configuration')
    zg = validate_configuration(goal, zs.size - 3, name='goal configuration')
    if not isinstance(mode, str) or mode not in MODES:
        raise ConfigurationError(f"mode must be 'gentle' or 'minimal', got {mode!r}")
    length = _positive(hitch_length, 'hitch_length', 'm', required=True)
    assert length is not None
    if not 1e-6 <= length <= 1e6:
        raise ConfigurationError(f'hitch_length must be between 1e-6 m and 1e6 m, got {length!r}')
    assert length is not None
    total = _positive(duration, 'duration', 's')
    if total is not None and not 1e-6 <= total <= 1e9:
        raise ConfigurationError(f'duration must be between 1e-6 s and 1e9 s, got {total!r}')
    speed = _positive(max_speed, 'max_speed', 'm/s')
    yaw = _positive(max_yaw_rate, 'max_yaw_rate', 'rad/s')
    limit = (math.inf if time_limit == math.inf
             else _positive(time_limit, 'time_limit', 's', required=True))
    search = resolve_budget(budget)
    if settings is None:
        settings = SETTINGS
    if not isinstance(settings, PlannerSettings):
        raise ConfigurationError(f'settings must be a PlannerSettings, got {settings!r}')
    if not isinstance(allow_fold, (bool, np.bool_)):
        raise ConfigurationError(f'allow_fold must be True or False, got {allow_fold!r}')
    if not isinstance(route, (bool, np.bool_)):
        raise ConfigurationError(f'route must be True or False, got {route!r}')
    if time_warp is None:
        time_warp = mode == 'gentle'
    if not isinstance(time_warp, (bool, np.bool_)):
        raise ConfigurationError(f'time_warp must be True, False or None, got {time_warp!r}')
    assert limit is not None
    if total is None and (speed is None or yaw is None):
        raise ConfigurationError('give a duration, or both max_speed and max_yaw_rate to '
                                 'choose the duration from')
    n = zs.size - 3
    if max_charts is None:
        max_charts = max(2, search.spans(n))
    if (not isinstance(max_charts, (int, np.integer)) or isinstance(max_charts, bool)
            or max_charts < 2):
        raise ConfigurationError(f'max_charts must be an integer >= 2, got {max_charts!r}')
    # The model is invariant under translations of ξ: plan relative to the start, so
    # that far-away positions do not inflate the KR coordinates.
    origin = (float(zs[0]), float(zs[1]))
    unit_start, unit_goal = zs.copy(), zg.copy()
    unit_start[:2] = 0.0
    unit_goal[:2] = (zg[:2] - zs[:2]) / length
    if not np.all(np.isfinite(unit_goal[:2])):
        raise ConfigurationError('goal position minus start position overflows')
    if configuration_error(unit_start, unit_goal) == 0.0:
        raise UnreachableError('start and goal are the same configuration: nothing to plan '
                               '(a zero-length plan has no duration)')

    # Steps 1b–5c: the strategies (:mod:`.strategies`) on the unit model, within the
    # budget's counted work; the safety net only aborts (PlanningTimeout), it never
    # chooses between plans.
    ctx = SearchContext(mode, length, search, settings, bool(allow_fold))
    move = Move(unit_start, unit_goal, int(max_charts), bool(route))
    with clock.safety_net(limit), allowance(search.steps, 'the search'):
        outcome = strategies.search(ctx, move)
        if mode == 'gentle' and move.route_applies and not outcome.final:
            outcome = strategies.compare_with_route(ctx, move, outcome, (total, speed, yaw),
                                                    bool(time_warp))
        steps = steps_spent()
    pieces, reason = outcome.pieces, outcome.reason

    # Step 6: time scaling (:func:`.timing.time_scaling`), with a warp per segment or none.
    durations, effort, warps = time_scaling(pieces, length, total, speed, yaw,
                                            bool(time_warp))
    segments: list[Segment] = []
    t = 0.0
    for piece, dur, warp in zip(pieces, durations, warps):
        if piece.rotation:
            segments.append(TurnedSegment(piece.chart, piece.trajectory, t, dur, length,
                                          piece.reason, piece.method, origin, warp,
                                          rotation=piece.rotation))
        else:
            segments.append(Segment(piece.chart, piece.trajectory, t, dur, length,
                                    piece.reason, piece.method, origin, warp))
        t += dur

    # Step 7: verification and summary.
    last = segments[-1]
    end = last.configuration(np.array(last.t_end))
    error = configuration_error(end, zg)
    # Positions to GOAL_TOLERANCE relative to the distance travelled (and to the size
    # of the coordinates, which limits the rounding of ξ itself), angles absolutely.
    position_tolerance = max(GOAL_TOLERANCE * max(1.0, float(np.max(np.abs(zg[:2] - zs[:2])))),
                             100.0 * np.finfo(float).eps * float(np.max(np.abs(zg[:2]))))
    angle_error = float(np.max(np.abs(wrap(end[2:] - zg[2:]))))
    position_error = float(np.max(np.abs(end[:2] - zg[:2])))
    if not (angle_error <= GOAL_TOLERANCE and position_error <= position_tolerance):
        raise PlanningError(f'planned end configuration misses the goal by {error:.3g} '
                            f'(tolerance {GOAL_TOLERANCE:g}); refusing the plan')
    # Every segment passed its own gain check; re-anchored at each junction, the plan's
    # closed loop is as sensitive as its worst segment.
    gain = max(piece.gain for piece in pieces)
    crossings = tuple(Crossing(j, ts) for seg in segments for j, ts in seg.singular_crossings())
    margin = min(piece.margin for piece in pieces)
    path = np.concatenate([seg.configuration(np.linspace(seg.t_start, seg.t_end, 129))
                           for seg in segments])
    hitch = max_hitch(path, zs)
    return Plan(n, mode, length, zs.copy(), zg.copy(), tuple(segments), crossings, effort,
                margin, error, clock.now() - started, hitch, reason, gain, steps)
