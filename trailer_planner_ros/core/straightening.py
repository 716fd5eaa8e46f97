"""Step 5b of the planner: the straightening route, way points on actual motions.

When the chain of charts fails (with four or more trailers it usually does: the
straight line between start and goal is no motion, and its pieces' KR coordinates are
too far apart for double precision), the car drives forward, steering towards its
trailers' mean heading, from the start and from the goal until both trains are straight
(:mod:`.route`); the start's train then drives onto the line of the goal's train, one
short span joins it to the goal's train driven a little further along the line, and the
plan follows the goal's motions backwards. Each piece of a motion is its own KR controls
fitted by polynomials and corrected onto the exact end point (else halved along the
motion, and at the last planned like any span). In the gentle mode (up to
``settings.gentle_middle_trailers`` trailers) the middle is also planned as one gentle
span between the straightened trains, and the route keeps the middle of less effort.
"""

from __future__ import annotations

import math

import numpy as np

from . import clock
from .budget import allowance
from .chain import plan_span
from .chart import Chart
from .chart_choice import select_chart
from .checks import check_gain, check_margin, check_no_fold, end_floor
from .distance import configuration_error
from .errors import (ChartDomainError, ConfigurationError, PlanningError, PlanningTimeout,
                     TrailerPlannerError, UnreachableError)
from .failures import Failure, SearchFailure, failure_of, short
from .one_chart import plan_in_chart
from .quadrature import KRTrajectory, PolynomialControls, kr_trajectory
from .route import (STEERING_GAIN, LineTracking, MeanHeading, SteeringLaw, car_position,
                    drive_forward, forward_motion, forward_way_points, track_line)
from .search import SearchContext
from .settings import PlannerSettings
from .solver import project_to_endpoint
from .timing import Piece, time_scaling

__all__ = ['RouteSpan', 'correcting_span', 'effort_at_one_second', 'gentle_middle',
           'motion_piece', 'plan_forward_span', 'plan_route', 'route_middle',
           'route_span_pieces', 'route_with_gains']

#: A span of the straightening route: (a, b, law, reverse, travel); see :func:`plan_route`.
RouteSpan = tuple[np.ndarray, np.ndarray, SteeringLaw | None, bool | None, float]


def route_with_gains(ctx: SearchContext, za: np.ndarray, zb: np.ndarray, because: str
                     ) -> tuple[list[Piece], str]:
    """Plan the straightening route under each steering gain of the settings in turn.

    The first gain that plans wins (the first one, :data:`.route.STEERING_GAIN`, is the
    route's default; the others drive through other configurations);
    ``ctx.budget.route_gains`` gains at most. ``because``: why the route is planned
    (for the plan's reason). Raises SearchFailure listing every gain's failure.
    """
    failures: list[Failure] = []
    texts: list[str] = []
    for gain in ctx.settings.route_gains[:ctx.budget.route_gains]:
        try:
            return plan_route(ctx, za, zb, because, gain)
        except UnreachableError as exc:
            failures.append(failure_of(exc))
            texts.append(f'with steering gain {gain:g}: {failures[-1].text}')
    raise SearchFailure(Failure('route', f'the straightening route failed '
                                f'{"; then ".join(texts)}', causes=tuple(failures)))


def plan_route(ctx: SearchContext, za: np.ndarray, zb: np.ndarray, because: str,
               gain: float = STEERING_GAIN) -> tuple[list[Piece], str]:
    """Plan along the straightening route: way points on feasible forward motions.

    Step 1: the way points of the car driving forward (steered towards its trailers'
    mean heading, :class:`.route.MeanHeading` with ``gain``) from za, and from zb, every
    ``settings.route_step`` of travel until each train is straight
    (:func:`.route.forward_way_points`). A motion that folds a hitch (through ±π) is
    refused: no chart holds a fold, so no span could follow it.
    Step 2: the middle, from the straightened start to the straightened goal
    (:func:`route_middle`): the start's train driven onto the line of the goal's train
    (:func:`.route.track_line`), one short span that joins it to the goal's train driven
    a little further along that line, and the goal's train driven back.
    Step 3: each piece of a motion by :func:`plan_forward_span` (the goal's motions run
    backwards), the joining span like a chain's span, all in minimal mode whatever
    ``ctx.mode`` (:func:`route_span_pieces`). Step 3b, in the gentle mode up to
    ``settings.gentle_middle_trailers`` trailers: the middle planned once more as one
    gentle span between the straightened trains (:func:`gentle_middle`), a few hitch
    lengths apart where the tracked middle drives tens; the route keeps the middle of
    less effort (at a duration of 1 s, :func:`effort_at_one_second`), and the gentle one
    where the tracked one failed. Step 4: the end. The last piece ends at φ(zb) to
    1e-12 relative to the largest KR coordinate of its two ends, which near a chart
    boundary can be large, while ψ can be steep at zb. So that piece is refused (and
    its span halved) where its end, mapped back, misses zb by more than
    ``settings.piece_end_tolerance`` (:func:`motion_piece`); where it still misses by
    more than ``settings.route_end_tolerance``, one more short span from where it ends
    to zb is tried (:func:`correcting_span`). The plan ends exactly at zb.

    ``gain`` is the steering law's (:class:`.route.MeanHeading`), for the forward
    motions of both ends and the goal's line; the plan's reason names it where it is not
    the default :data:`.route.STEERING_GAIN`. ``because`` ends the plan's reason (why
    the route was planned). The route keeps its own record of failures.
    """
    ctx = ctx.fresh()
    settings = ctx.settings
    straightening = MeanHeading(gain)
    ahead_a = forward_way_points(za, step=settings.route_step,
                                 straight=settings.route_straight, law=straightening)
    ahead_b = forward_way_points(zb, step=settings.route_step,
                                 straight=settings.route_straight, law=straightening)
    for name, ahead in (('start', ahead_a), ('goal', ahead_b)):
        if ahead.fold_joint is not None:
            raise SearchFailure(Failure(
                'route-fold', f'driving forward from the {name} folds joint '
                f'{ahead.fold_joint} (its hitch angle passes +-pi), and no chart holds a '
                'fold', params=(name,)))
    # The spans in order: pieces of motions (a, b, law, False, d) from a to b = a driven
    # forward by d under the law, or (a, b, law, True, d) from b back to a; and the
    # joining span (a, b, None, None, 0), a chain's span.
    front: list[RouteSpan] = [(a, b, straightening, False, settings.route_step)
                              for a, b in zip(ahead_a.points[:-1], ahead_a.points[1:])]
    middle, travel = route_middle(settings, ahead_a.points[-1], ahead_b.points[-1],
                                  straightening)
    back: list[RouteSpan] = [(a, b, straightening, True, settings.route_step)
                             for a, b in zip(ahead_b.points[-2::-1], ahead_b.points[:0:-1])]
    spans = front + middle + back
    lengths = (f'forward {ahead_a.distance:g} from the start, {travel:g} in the middle, '
               f'{ahead_b.distance:g} from the goal')
    planned: list[list[Piece]] = []
    middle_failure: Failure | None = None
    gentle = ctx.mode == 'gentle' and za.size - 3 <= settings.gentle_middle_trailers
    for k, span in enumerate(spans):
        in_middle = len(front) <= k < len(front) + len(middle)
        if middle_failure is not None and in_middle:
            planned.append([])
            continue
        clock.check(f'the straightening route (span {k + 1} of {len(spans)})')
        try:
            planned.append(route_span_pieces(ctx, span, exact_end=k == len(spans) - 1))
        except UnreachableError as exc:
            law, reverse = span[2], span[3]
            where = 'the join' if law is None else (
                'backward to the goal' if reverse else 'forward from the start')
            cause = failure_of(exc)
            failure = Failure('route-span', f'span {k + 1} of {len(spans)} ({where}; '
                              f'{lengths}): {cause.text}', params=(where,), causes=(cause,))
            if not (in_middle and gentle):
                raise SearchFailure(failure) from None
            # The gentle middle below may still replace the tracked one.
            middle_failure = failure
            planned.append([])
    forward = [piece for added in planned[:len(front)] for piece in added]
    between = [piece for added in planned[len(front):len(front) + len(middle)]
               for piece in added]
    backward = [piece for added in planned[len(front) + len(middle):] for piece in added]
    # Step 3b (gentle mode): one gentle span from the straightened start to the
    # straightened goal, kept where the route with it costs less than with the tracked
    # middle (or where that failed).
    span_note = f'{len(spans)} spans in minimal mode'
    middle_note = f'{travel:g} in the middle'
    if gentle:
        direct = gentle_middle(ctx, ahead_a.points[-1], ahead_b.points[-1])
        tracked_effort = math.inf if middle_failure is not None else effort_at_one_second(
            forward + between + backward, ctx.hitch_length)
        if direct is not None and effort_at_one_second(
                forward + direct + backward, ctx.hitch_length) < tracked_effort:
            between, middle_failure = direct, None
            span_note = (f'{len(front) + 1 + len(back)} spans in minimal mode but the '
                         f'middle')
            middle_note = (f'one gentle span of {len(direct)} segment'
                           f'{"s" if len(direct) > 1 else ""} in the middle instead of '
                           f'{travel:g} hitch lengths')
    if middle_failure is not None:
        raise SearchFailure(Failure(
            'route-middle', f'{middle_failure.text}; the gentle middle failed too: '
            f'{short(ctx.last_failure.text)}', causes=(middle_failure, ctx.last_failure)))
    pieces = forward + between + backward
    # Step 4: a correcting span where the last piece's end misses zb (kept without it
    # where the correction fails but the miss is within the piece end tolerance).
    # (ψ at the last piece's end is finite: its margin check evaluated it at s = 1.)
    last = pieces[-1]
    end = last.chart.psi(last.trajectory.end)
    miss = configuration_error(end, zb)
    if miss > settings.route_end_tolerance:
        correction = correcting_span(ctx, last.chart, end, zb)
        if correction is not None:
            for piece in correction:
                piece.reason = (f'straightening route: correction of the last piece\'s '
                                f'end, {miss:.3g} from the goal')
            pieces += correction
        elif miss > settings.piece_end_tolerance:
            raise SearchFailure(Failure(
                'route-end', f'the straightening route ends {miss:.3g} from the goal and '
                f'the span that would correct it failed: {short(ctx.last_failure.text)}',
                causes=(ctx.last_failure,)))
    law_note = '' if gain == STEERING_GAIN else f', steering gain {gain:g}'
    return pieces, (f'straightening route of {span_note}{law_note} '
                    f'(forward {ahead_a.distance:g} hitch lengths from the start, '
                    f'{middle_note}, {ahead_b.distance:g} to the goal), {len(pieces)} '
                    f'segments, because {because}')


def route_span_pieces(ctx: SearchContext, span: RouteSpan, exact_end: bool) -> list[Piece]:
    """Plan one span of the straightening route (Step 3 of :func:`plan_route`).

    In the minimal mode whatever the plan's mode: the pieces of the motions follow a
    motion already, and gentle solves of them cost seconds each for four trailers and
    rarely plan (docs/tuning.md); the gentle middle of Step 3b is one span.
    """
    a, b, law, reverse, distance = span
    ctx = ctx.in_mode('minimal')
    if law is None or reverse is None:
        if not configuration_error(a, b) > 0.0:
            return []
        return plan_span(ctx, a, b, [ctx.budget.route_middle_spans])
    added = plan_forward_span(ctx, a, b, distance, reverse, law, ctx.budget.route_splits,
                              exact_end=exact_end)
    for piece in added:
        piece.reason = piece.reason or _route_reason(law, reverse)
    return added


def gentle_middle(ctx: SearchContext, a: np.ndarray, b: np.ndarray) -> list[Piece] | None:
    """Plan the straightening route's middle gently, or return None (Step 3b of plan_route).

    From the straightened start a to the straightened goal b (a few hitch lengths apart,
    every hitch angle within ``settings.route_straight``) as a chain's span of at most
    ``budget.gentle_middle_spans`` spans in the gentle mode, within the budget's
    ``middle_share``. A failure is recorded in ``ctx.failures``.
    """
    budget = ctx.budget
    try:
        with allowance(int(budget.middle_share * budget.steps),
                       'the gentle middle of the route'):
            pieces = plan_span(ctx.in_mode('gentle'), a, b, [budget.gentle_middle_spans])
    except PlanningTimeout:
        raise
    except (TrailerPlannerError, np.linalg.LinAlgError) as exc:
        # Any failure, an overflowing path too, leaves the tracked middle in place.
        record = failure_of(exc)
        ctx.failed(record if record.detail else Failure(record.kind, record.kind))
        return None
    for piece in pieces:
        piece.reason = 'straightening route: a gentle span between the straightened trains'
    return pieces


def effort_at_one_second(pieces: list[Piece], hitch_length: float, warp: bool = True
                         ) -> float:
    """Return the effort ∫(v1² + v2²) dt of the pieces timed to 1 s in all (step 6).

    Warped (:func:`.timing.time_scaling`), as the gentle mode times its plans by default
    (so also with ``plan(time_warp=False)``: it ranks the route's middles, a proxy
    there); inf where it cannot be evaluated (a path that overflows).
    """
    try:
        return time_scaling(pieces, hitch_length, 1.0, None, None, warp=warp)[1]
    except (TrailerPlannerError, np.linalg.LinAlgError):
        return math.inf


def _end_miss(chart: Chart, trajectory: KRTrajectory, target: np.ndarray) -> float:
    """Return the distance of ψ(x(1)) from ``target`` (inf where ψ overflows there)."""
    try:
        return configuration_error(chart.psi(trajectory.end), target)
    except (ChartDomainError, ConfigurationError):
        return math.inf


def correcting_span(ctx: SearchContext, chart: Chart, end: np.ndarray, zb: np.ndarray
                    ) -> list[Piece] | None:
    """Plan from ``end`` to the nearby zb (Step 4 of :func:`plan_route`), or None.

    In the minimal mode, in ``chart`` (the last piece's: its closed loop passed the gain
    check there, and the short path stays near zb's KR coordinates) first, else as a
    chain's span. Failures are recorded in ``ctx.failures``.
    """
    ctx = ctx.in_mode('minimal')
    try:
        return plan_in_chart(ctx, chart, end, zb)
    except UnreachableError as exc:
        ctx.failed(exc)
    try:
        return plan_span(ctx, end, zb, [ctx.budget.route_middle_spans])
    except UnreachableError as exc:
        ctx.failed(exc)
    return None


def _route_reason(law: SteeringLaw, reverse: bool) -> str:
    """Return why a piece of a route's motion exists."""
    if isinstance(law, LineTracking):
        return ('straightening route: the start\'s train driven onto the line of the '
                'goal\'s train')
    if reverse:
        return 'straightening route: the goal\'s forward motion, backwards'
    return 'straightening route: the start\'s forward motion'


def route_middle(settings: PlannerSettings, a: np.ndarray, b: np.ndarray,
                 straightening: MeanHeading) -> tuple[list[RouteSpan], float]:
    """Return the middle spans of the route from the straight train a to the straight b.

    Step 1: the line of the goal's train: where b's car heads when driven on (b driven
    forward by 3 (n + 1), its car's heading and position, the position moved back
    beside b's car). Step 2: a driven forward onto that line under
    :class:`.route.LineTracking` (at most 1 / √(n + 1) of curvature, so the whole train
    follows a turn), until the train lies on it within ``settings.track_tolerance`` and its
    car is at most ``settings.join_distance`` behind b's. Step 3: b driven forward so far
    that its car is ``settings.join_distance`` ahead of the tracked train's (in equal
    pieces of at most ``settings.track_step``), and the tracked train joined to it by one
    span (a chain's span between two nearly straight trains on one line, which the
    minimal solve plans in one or two segments: measured for five trailers at 1e-4 to
    1e-2 off the line). Where a does not get onto the line (a fold, the travel limit),
    the middle is one span from a to b.

    ``straightening`` is the route's steering law (Step 1 and Step 3). Returns the
    spans (as in :func:`plan_route`) and the middle's travel in hitch lengths (0
    without tracking).
    """
    n = a.size - 3
    # Step 1: the line.
    far = drive_forward(b, 3.0 * (n + 1), straightening)
    heading = float(far[-1])
    direction = np.array([math.cos(heading), math.sin(heading)])
    far_car = car_position(far)
    point = far_car + float(direction @ (car_position(b) - far_car)) * direction
    law = LineTracking((float(point[0]), float(point[1])), heading, look_ahead=2.0, gain=3.0,
                       max_curvature=1.0 / math.sqrt(n + 1))
    # Step 2: onto the line.
    tracked = track_line(a, law, step=settings.track_step, tolerance=settings.track_tolerance,
                         behind=settings.join_distance)
    end = tracked.points[-1]
    if tracked.fold_joint is not None or float(law.error(end)) > settings.track_tolerance:
        return [(a, b, None, None, 0.0)], 0.0
    # Step 3: b driven on to the join, and the join (its end moved by whole turns so that
    # its headings are the tracked train's: the same configuration).
    _, along = law.offset_and_along(end)
    ahead = float(along) + settings.join_distance
    extension = [b]
    if ahead > 0.05 * settings.track_step:
        count = math.ceil(ahead / settings.track_step)
        for _ in range(count):
            extension.append(drive_forward(extension[-1], ahead / count, straightening))
    target = extension[-1].copy()
    target[2:] += 2.0 * math.pi * round(float(end[2] - target[2]) / (2.0 * math.pi))
    spans: list[RouteSpan] = [(p, q, law, False, settings.track_step)
                              for p, q in zip(tracked.points[:-1], tracked.points[1:])]
    spans.append((end, target, None, None, 0.0))
    spans += [(p, q, straightening, True, ahead / max(len(extension) - 1, 1))
              for p, q in zip(extension[-2::-1], extension[:0:-1])]
    return spans, tracked.distance + ahead


def plan_forward_span(ctx: SearchContext, a: np.ndarray, b: np.ndarray, distance: float,
                      reverse: bool, law: SteeringLaw, splits: int, exact_end: bool = False
                      ) -> list[Piece]:
    """Plan from a to b (b = a driven forward by ``distance`` under ``law``), or back.

    First the motion itself made exact (:func:`motion_piece`); where that fails, the
    span is halved at the true midpoint of the motion (not of the straight line, which
    is no motion), at most ``splits`` times in depth. A piece at the greatest depth whose
    motion fails is planned like a chain's span (minimal solve, via and meeting points);
    where that fails too, the whole span fails. (Only the deepest pieces fall back on
    the chain's planning: for the longer spans above them it costs much and rescues
    little, docs/tuning.md.) Failures are recorded in ``ctx.failures``.
    ``exact_end``: the span ends at the plan's goal (see :func:`motion_piece`).
    """
    try:
        return [motion_piece(ctx.settings, a, b, distance, reverse, law, ctx.allow_fold,
                             exact_end)]
    except UnreachableError as exc:
        ctx.failed(exc)
    clock.check('a forward span of the straightening route')
    if splits > 0:
        middle = drive_forward(a, 0.5 * distance, law)
        halves = [(a, middle), (middle, b)]
        if reverse:
            halves.reverse()
        out: list[Piece] = []
        for k, (first, second) in enumerate(halves):
            out += plan_forward_span(ctx, first, second, 0.5 * distance, reverse, law,
                                     splits - 1, exact_end and k == 1)
        return out
    za, zb = (b, a) if reverse else (a, b)
    return plan_span(ctx, za, zb, [1])


def _unexact(chart: Chart, cause: BaseException) -> SearchFailure:
    record = failure_of(cause)
    return SearchFailure(Failure(
        'motion-exact', f'the motion in chart {chart.pattern} could not be made exact: '
        f'{record.text}', chart=chart.pattern, causes=(record,)))


def motion_piece(settings: PlannerSettings, a: np.ndarray, b: np.ndarray, distance: float,
                 reverse: bool, law: SteeringLaw, allow_fold: bool, exact_end: bool = False
                 ) -> Piece:
    """Return the segment that follows the forward motion from a to b (or back), made exact.

    Step 1: the chart of the span (based at its start; where the motion between the
    ends leaves the chart of the ends, one that contains the motion's nodes too,
    :func:`.chart_choice.select_chart` with ``through``) and the motion's KR controls
    at Chebyshev points: with v2 = ±distance and the law's v1 = κ(ζ) v2
    (:class:`.route.SteeringLaw`), u1 = (ν κ + η) v2 and u2 = μ v2. Step 2: their
    Chebyshev interpolants of degree ``settings.motion_degree`` (u1 and u2, so the
    quadratures stay polynomial), which end near the span's end. Step 3: the
    minimum-norm Gauss–Newton correction onto the exact end point
    (:func:`.solver.project_to_endpoint`, relative residual ≤ 1e-12). Step 4: the checks
    of any segment (fold, margin, gain). With ``exact_end`` (the piece that ends at the
    plan's goal) Step 3 first tries ``settings.motion_end_tolerance``: near a start or
    goal the top KR coordinates can reach hundreds, and 1e-12 of them mapped back by ψ
    can miss the goal by more than the plan's own end check allows.
    """
    za, zb = (b, a) if reverse else (a, b)
    count = settings.motion_nodes
    nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(count) + 0.5) / count)
    try:
        zeta = forward_motion(a, distance, nodes, reverse, law)
    except ConfigurationError as exc:
        cause = failure_of(exc)
        raise SearchFailure(Failure('motion-sample', f'the motion could not be sampled: '
                                    f'{cause.text}', causes=(cause,))) from None
    # The chart of the span's ends; where the motion between them leaves it, the chart
    # that contains the motion's nodes too (none: the span is split).
    chart = select_chart(za, zb, evaluations=settings.select_evaluations)
    if chart is None:
        raise SearchFailure(Failure('motion-no-chart', 'no single chart contains both ends '
                                    'of a span of the motion'))
    try:
        levels = chart.feedback(zeta)
    except ChartDomainError:
        levels = None
        chart = select_chart(za, zb, through=zeta, evaluations=settings.select_evaluations)
        if chart is None:
            raise SearchFailure(Failure(
                'motion-no-chart-through', 'no single chart contains both ends of a span '
                'of the motion and the motion between them')) from None
    flags = chart.pattern.singular
    degree, undamped = settings.motion_degree, settings.motion_undamped_steps
    try:
        nu, eta, mu = chart.feedback(zeta) if levels is None else levels
        speed = -distance if reverse else distance
        # The steering law's yaw rate is v1 = κ(ζ) v2, so u1 = (ν κ + η) v2.
        u1 = np.polynomial.chebyshev.chebfit(2.0 * nodes - 1.0,
                                             (nu * law.curvature(zeta) + eta) * speed, degree)
        u2 = np.polynomial.chebyshev.chebfit(2.0 * nodes - 1.0, mu * speed, degree)
        p, q = chart.phi(za), chart.phi(zb)
        guess = PolynomialControls(u1, u2)
        controls = None
        if exact_end:
            try:
                controls = project_to_endpoint(flags, p, q, guess, max_iterations=1,
                                               tolerance=settings.motion_end_tolerance,
                                               undamped_steps=undamped)
            except PlanningError:
                pass
        verify = exact_end
        if controls is None:
            try:
                controls = project_to_endpoint(flags, p, q, guess,
                                               max_iterations=settings.motion_iterations,
                                               undamped_steps=undamped)
            except PlanningError as exc:
                # Stalled above 1e-12 at the rounding floor of the quadratures: again
                # to the fallback tolerance (plain steps from the guess), accepted only
                # where the end, mapped back, is verified below.
                try:
                    controls = project_to_endpoint(
                        flags, p, q, guess, max_iterations=1,
                        tolerance=settings.motion_fallback_tolerance, undamped_steps=undamped)
                except PlanningError:
                    raise exc from None
                verify = True
        trajectory = kr_trajectory(flags, p, controls)
    except (ChartDomainError, ConfigurationError, PlanningError, np.linalg.LinAlgError) as exc:
        raise _unexact(chart, exc) from None
    if verify:
        # The end in configurations: ψ can be steep at zb (see plan_route Step 4); a
        # shorter piece (the span halved) ends elsewhere in KR coordinates and may
        # round less.
        miss = _end_miss(chart, trajectory, zb)
        if miss > settings.piece_end_tolerance:
            # (miss is inf where ψ overflows at the piece's KR end)
            what = ('that ends at the goal' if exact_end
                    else f'projected to {settings.motion_fallback_tolerance:g}')
            raise SearchFailure(Failure(
                'motion-end', f'the motion piece {what} misses its end configuration by '
                f'{miss:.3g} (rounding of its KR end point mapped back)',
                chart=chart.pattern, params=(exact_end,)))
    floor = end_floor(chart, za, zb, settings.accept_margin)
    try:
        if not allow_fold:
            check_no_fold(chart, trajectory, za, settings.check_samples)
        margin = check_margin(chart, trajectory, floor, settings.motion_samples)
        gain = check_gain(chart, trajectory, settings.motion_samples,
                          settings.max_closed_loop_gain)
    except (ChartDomainError, ConfigurationError, np.linalg.LinAlgError) as exc:
        # The exact path overflows between its ends (ψ or the feedback non-finite).
        cause = failure_of(exc)
        raise SearchFailure(Failure(
            'motion-leaves', f'the motion piece\'s path in chart {chart.pattern} leaves the '
            f'chart numerically: {cause.text}', chart=chart.pattern,
            causes=(cause,))) from None
    return Piece(chart, trajectory, '', 'motion', gain, margin)
