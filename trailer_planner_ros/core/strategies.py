"""The planner's strategies, tried in a stated order under one rule (steps 1b–5c).

A strategy plans the unit-model move from ``za`` to ``zb`` with the shared
:class:`.search.SearchContext`, or says it does not apply (None), or fails with an
:class:`.errors.UnreachableError`. :func:`search` tries :data:`STRATEGIES` in order:

1. :class:`LocalMove` — a start on the singular locus with a goal nearby, gentle mode
   (:func:`.local.is_local_case`): one gentle segment in the cheapest of a few turned
   frames (:func:`.local.plan_local`), within ``budget.local_share`` of the steps. Where
   it finds none it leaves no failure behind: the next strategies plan the move as any.
2. :class:`ChainOfCharts` — one chart if a chart holds both ends (via points inside
   it, :mod:`.one_chart`), else the straight line in (ξ, θ0, hitch angles) bisected
   where a span fails (:mod:`.chain`); with the route after it, within
   ``budget.chain_steps(n)``.
3. :class:`StraighteningRoute` — way points on actual forward motions
   (:mod:`.straightening`), under each steering gain of the settings in turn.

**The rule.** The first strategy that plans wins. A gentle plan from the charts whose
effort on the unit model timed to 1 s exceeds ``settings.route_comparison(n)`` is the
one exception: the route is planned too and the plan of less effort, as it will be
timed, is kept (:func:`compare_with_route`). When every strategy that applies fails,
the error lists their failures in order ('…; then …').
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from . import clock
from . import straightening
from .budget import allowance
from .chain import plan_span
from .errors import PlanningTimeout, TrailerPlannerError, UnreachableError
from .failures import Failure, SearchFailure, failure_of, short
from .local import is_local_case, plan_local
from .search import SearchContext
from .timing import Piece, time_scaling

__all__ = ['ChainOfCharts', 'LocalMove', 'Move', 'Outcome', 'STRATEGIES', 'Strategy',
           'StraighteningRoute', 'compare_with_route', 'search']


@dataclass(frozen=True, eq=False)
class Move:
    """The unit-model move every strategy plans.

    Attributes
    ----------
    start, goal : ndarray, shape (n + 3,)
        Configurations on the unit model (hitch length 1, start at the origin).
    max_pieces : int
        Most spans of a chain of charts.
    route : bool
        Whether the straightening route may be planned.
    """

    start: np.ndarray
    goal: np.ndarray
    max_pieces: int
    route: bool

    @property
    def trailers(self) -> int:
        """n."""
        return self.start.size - 3

    @property
    def route_applies(self) -> bool:
        """Whether the straightening route is tried (it needs a trailer)."""
        return self.route and self.trailers > 0


@dataclass(frozen=True)
class Outcome:
    """A strategy's plan: its pieces, its reason and whether it is final.

    A final plan (a local move's, the route's) is not compared with the route.
    """

    pieces: list[Piece]
    reason: str
    final: bool


class Strategy(Protocol):
    """One way of planning a move."""

    name: str

    def plan(self, ctx: SearchContext, move: Move, failed: list[Failure]) -> Outcome | None:
        """Plan ``move``; None where the strategy does not apply.

        ``failed``: the failures of the strategies tried before, in order.
        """


class LocalMove:
    """A local move next to the singular locus in one gentle segment (:mod:`.local`)."""

    name = 'local move'

    def plan(self, ctx: SearchContext, move: Move, failed: list[Failure]) -> Outcome | None:
        """Plan the move in a turned frame; None where it does not apply or finds none."""
        if not (ctx.mode == 'gentle' and ctx.allow_fold
                and is_local_case(move.start, move.goal)):
            return None
        try:
            with allowance(int(ctx.budget.local_share * ctx.budget.steps), 'the local planner'):
                local = plan_local(move.start, move.goal, ctx.hitch_length, clock.check,
                                   settings=ctx.settings)
        except UnreachableError:
            return None
        if local is None:
            return None
        tried = len(local.tried)
        # The pieces carry the frame's rotation (plan() makes them TurnedSegments).
        for piece in local.pieces:
            piece.rotation = local.rotation
            piece.reason = (f'local move: 1 segment in chart {piece.chart.pattern} of the '
                            f'frame turned by {local.rotation:.6g} rad, the cheapest of '
                            f'{tried} frame{"s" if tried != 1 else ""}')
        return Outcome(local.pieces, local.pieces[0].reason, True)


class ChainOfCharts:
    """One chart if possible, else a chain of charts along the bisected straight line."""

    name = 'chain of charts'

    def plan(self, ctx: SearchContext, move: Move, failed: list[Failure]) -> Outcome:
        """Plan the move in the charts; raises the chain's failure."""
        # With the route to fall back on, the chain gets a fixed share of the steps.
        steps = (ctx.budget.chain_steps(move.trailers) if move.route_applies
                 else ctx.budget.steps)
        spans_before = len(ctx.failures)
        with allowance(steps, 'the chain of charts'):
            pieces = plan_span(ctx, move.start, move.goal, [move.max_pieces])
        charts = [pieces[0].chart]
        for piece in pieces[1:]:
            if piece.chart is not charts[-1]:
                charts.append(piece.chart)
        count = len(pieces)
        if len(charts) == 1:
            return Outcome(pieces, f'{count} segment{"s" if count > 1 else ""} in one chart '
                           f'{charts[0].pattern}', False)
        patterns = ' -> '.join(str(c.pattern) for c in charts)
        first = ctx.failures[spans_before].text
        return Outcome(pieces, f'chain of {len(charts)} charts ({patterns}) because {first}; '
                       f'{count} segments', False)


class StraighteningRoute:
    """Way points on actual forward motions (:mod:`.straightening`)."""

    name = 'straightening route'

    def plan(self, ctx: SearchContext, move: Move, failed: list[Failure]) -> Outcome | None:
        """Plan the route; None where it does not apply (no trailer, or ``route`` off)."""
        if not move.route_applies:
            return None
        # The route follows the chain of charts, which always applies: its failure is
        # the last one.
        because = f'the chain failed: {short(failed[-1].text)}'
        pieces, reason = straightening.route_with_gains(ctx, move.start, move.goal, because)
        return Outcome(pieces, reason, True)


#: The strategies in the order :func:`search` tries them.
STRATEGIES: tuple[Strategy, ...] = (LocalMove(), ChainOfCharts(), StraighteningRoute())


def search(ctx: SearchContext, move: Move) -> Outcome:
    """Try :data:`STRATEGIES` in order; return the first plan (the module's rule).

    Parameters
    ----------
    ctx : SearchContext
        The call's shared context (its record of failures fills up).
    move : Move
        The unit-model move.

    Returns
    -------
    Outcome
        The first strategy's plan that is not None.

    Raises
    ------
    UnreachableError
        The only failure as it is, or a :class:`.failures.SearchFailure` listing every
        failure in order ('…; then …').
    PlanningTimeout
        The safety net ran out.
    """
    failed: list[Failure] = []
    errors: list[UnreachableError] = []
    for strategy in STRATEGIES:
        try:
            outcome = strategy.plan(ctx, move, failed)
        except UnreachableError as exc:
            errors.append(exc)
            failed.append(failure_of(exc))
            continue
        if outcome is not None:
            return outcome
    if not errors:
        raise UnreachableError('no strategy applies to this move')
    if len(errors) == 1:
        raise errors[0]
    raise SearchFailure(Failure('strategies', '; then '.join(f.text for f in failed),
                                causes=tuple(failed))) from None


def compare_with_route(ctx: SearchContext, move: Move, outcome: Outcome,
                       timing: tuple[float | None, float | None, float | None],
                       warp: bool = True) -> Outcome:
    """Gentle mode: return the charts' plan, or the route's where it costs less.

    Parameters
    ----------
    ctx : SearchContext
        The call's shared context.
    move : Move
        The unit-model move.
    outcome : Outcome
        The plan found in the charts.
    timing : tuple
        The plan's (duration, max_speed, max_yaw_rate), each None or > 0.
    warp : bool
        Whether the plan is warped.

    Returns
    -------
    Outcome
        ``outcome`` or the route's plan.

    Notes
    -----
    ``timing`` is the plan's (duration, max_speed, max_yaw_rate) and ``warp`` whether it
    is warped; the efforts compared are those of :func:`.timing.time_scaling`, as each
    plan will be timed (∫(v1² + v2²) dt at each plan's own duration: with velocity limits
    the longer plan is also the slower one). A plan whose effort on the unit model timed
    to 1 s (:func:`.straightening.effort_at_one_second` with hitch length 1: a
    dimensionless figure, the same for every hitch length and timing) is at most
    ``settings.route_comparison(n)`` is returned at once. Otherwise the straightening
    route is planned too and the plan of less effort is returned, the route's with a
    reason that gives both efforts. The first plan is kept when the route fails in any
    way (no route within the budget, a path that overflows, a given duration too short
    for the limits) while its own time scaling does not; a :class:`PlanningTimeout` is
    never caught.
    """
    pieces, reason = outcome.pieces, outcome.reason
    try:
        effort = time_scaling(pieces, ctx.hitch_length, *timing, warp)[1]
    except UnreachableError:
        return outcome  # the plan's own time scaling reports it
    at_one_second = straightening.effort_at_one_second(pieces, 1.0, warp)
    threshold = ctx.settings.route_comparison(move.trailers)
    if not at_one_second > threshold:
        return outcome
    try:
        route_pieces, route_reason = straightening.route_with_gains(
            ctx, move.start, move.goal,
            f'the gentle plan ({short(reason, 120)}) has effort {effort:.4g} '
            f'({at_one_second:.4g} on the unit model at 1 s, more than {threshold:g})')
        route_effort = time_scaling(route_pieces, ctx.hitch_length, *timing, warp)[1]
    except PlanningTimeout:
        raise
    except (TrailerPlannerError, np.linalg.LinAlgError):
        return outcome
    if not route_effort < effort:
        return outcome
    return Outcome(route_pieces, f'{route_reason}; the route has effort {route_effort:.4g}',
                   True)
