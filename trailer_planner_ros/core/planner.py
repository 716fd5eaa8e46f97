"""Exact motion planning of the n-trailer through the singular locus (paper §4–5).

``plan(start, goal)`` returns a :class:`.plan.Plan` whose open-loop commands steer the
trailer system *exactly* (to rounding) from ``start`` to ``goal``. The steps:

1. **Validate and scale.** Configurations are checked; positions are divided by the
   hitch length L so that the paper's unit model applies.
1b. **Local moves (gentle mode).** A start on the singular locus with a goal nearby
   (:func:`.local.is_local_case`) is planned first as one gentle segment in the
   cheapest of a few turned frames (:func:`.local.plan_local`; the KR coordinates are
   not invariant under rotations); such a plan is final (not compared with the route).
   Where it finds none, the steps below plan it like any move.
2. **One chart if possible.** A chart is chosen joint by joint (base branch, then R or S
   at every joint) so that start and goal lie on the same sheets with the largest
   margin, backtracking where a choice leaves none for a later joint
   (:func:`select_chart`). Inside one chart ψ is defined on all of ℝ^{n+3}, so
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
   only a half that fails is split again (at most ``max_charts`` spans).
5b. **The straightening route.** When the chain fails (with four or more trailers it
   usually does: that line is no motion, and its pieces' KR coordinates are too far
   apart for double precision), way points are taken on actual motions instead: the
   car drives forward, steering towards its trailers' mean heading, from the start and
   from the goal until both trains are straight (:mod:`.route`); the start's train then
   drives onto the line of the goal's train, one short span joins it to the goal's train
   driven a little further along the line, and the plan follows the goal's motions
   backwards. Each piece of a motion is its own KR controls fitted by polynomials and
   corrected onto the exact end point (else halved along the motion, and at the last
   planned like any span). In the gentle mode (up to four trailers) the middle is also
   planned as one gentle span between the straightened trains, and the route keeps the
   middle of less effort.
5c. **Gentle plans against the route.** In the gentle mode, a plan found in one chart
   or a chain of charts whose effort is high (above :data:`ROUTE_COMPARISON_EFFORT` at a
   duration of 1 s, :data:`ROUTE_COMPARISON_EFFORT_ONE_TRAILER` for one trailer: gentle
   segments that graze chart boundaries) is compared with the straightening route,
   planned in the time left, and the plan of less effort is kept.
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
   gain (:mod:`.sensitivity`) must not exceed :data:`MAX_CLOSED_LOOP_GAIN` — each is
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
import re
from typing import Iterator

import numpy as np
from numpy.typing import ArrayLike

from . import clock
from .budget import (SearchBudget, allowance, check_units, resolve_budget, spend,
                     steps_spent)
from .chart import Chart
from .errors import (ChartDomainError, ConfigurationError, PatternError, PlanningError,
                     PlanningTimeout, TrailerPlannerError, UnreachableError)
from .gentle import gentle_controls
from .kumpera_ruiz import u2_coordinate
from .local import TurnedSegment, is_local_case, plan_local
from .pattern import Pattern, validate_configuration
from .plan import Crossing, Plan
from .quadrature import KRTrajectory, PolynomialControls, kr_trajectory
from .route import (STEERING_GAIN, LineTracking, MeanHeading, SteeringLaw, car_position,
                    drive_forward, forward_motion, forward_way_points, track_line)
from .segment import Segment, unit_commands, unit_summaries
from .sensitivity import SAMPLES as GAIN_SAMPLES, closed_loop_gain
from .solver import (iter_meeting_points, minimal_structure, project_to_endpoint,
                     solve_minimal)
from .timing import Piece as _Piece, time_scaling as _time_scaling

__all__ = ['plan', 'select_chart', 'max_hitch', 'configuration_error', 'MODES',
           'GOAL_TOLERANCE', 'MAX_CLOSED_LOOP_GAIN', 'TIME_LIMIT']

#: Default safety net of :func:`plan` in s: far above what the default budget needs on
#: a loaded two-core machine, so that it only stops a search that cannot finish.
TIME_LIMIT = 120.0

#: Most truncated charts :func:`select_chart` scores in its backtracking search (there
#: are 2^(n+2) − 4 in all: 124 for five trailers, 252 for six).
_SELECT_EVALUATIONS = 256

#: Planning modes.
MODES = ('gentle', 'minimal')

#: Largest accepted distance (m, rad) of the planned end configuration from the goal.
GOAL_TOLERANCE = 1e-9

#: Smallest chart margin a minimal-mode path may have anywhere.
_MARGIN_FLOOR = 1e-6
#: Smallest chart margin a path may have between its end points; below it the inverse
#: feedback is so ill-conditioned that a closed loop misses the goal (docs/tuning.md). A
#: path whose own end points lie closer to the boundary is held to half their margin.
ACCEPT_MARGIN = 1e-3

#: Largest accepted closed-loop gain of a segment: a perturbation of 1e-12 (the
#: integrator's tolerance in the closed-loop checks) may grow to at most 1e-7 (their
#: bound) by the segment's end. The bound is per segment: the closed loop re-anchors
#: every segment at its start, so gains do not multiply along a chain
#: (docs/tuning.md).
MAX_CLOSED_LOOP_GAIN = 1e5

#: Travel between the straightening route's way points, in hitch lengths.
_ROUTE_STEP = 0.5
#: Largest hitch angle (rad) of a train the straightening route counts as straight.
_ROUTE_STRAIGHT = 0.05
#: Steering gains of the straightening law (:class:`.route.MeanHeading`) the route is
#: tried with, in order, each one only after the route under the previous one failed
#: (a stiffer law swings the car through other configurations, away from a chart
#: boundary that the default gain's first swing grazes); so the plans the default gain
#: finds are unchanged by the others (docs/tuning.md).
_ROUTE_GAINS = (STEERING_GAIN, 3.0, 10.0)
#: Chebyshev points and degree of the fit of a forward motion's KR controls, and most
#: Gauss–Newton steps of its correction onto the exact end point (degree 12: the lowest
#: that makes as many pieces exact as higher ones, docs/tuning.md).
_MOTION_NODES = 40
_MOTION_DEGREE = 12
_MOTION_ITERATIONS = 40
#: Plain Gauss–Newton steps tried first (see :func:`.solver.project_to_endpoint`).
_MOTION_UNDAMPED_STEPS = 12
#: Grid of a motion piece's margin and gain checks (a piece is a short smooth motion;
#: other segments are checked on 257 points).
_MOTION_SAMPLES = 65
#: Relative end-point residual first tried for the piece that ends at the goal.
_MOTION_END_TOLERANCE = 1e-14
#: Relative end-point residual a motion piece is held to where 1e-12 is below the
#: rounding of its quadratures (long five-trailer pieces): such a piece is kept only
#: where its end, mapped back by ψ, lies within _PIECE_END_TOLERANCE of the span's end
#: configuration.
_MOTION_FALLBACK_TOLERANCE = 1e-10
#: The middle of the route (:func:`_route_middle`): travel between way points of the
#: start's train driven onto the goal's line (hitch lengths), how close to the line it
#: must get (m and rad), and how far behind the goal's train it is joined to it (hitch
#: lengths; one span, which the minimal solve plans in one or two segments).
_TRACK_STEP = 2.0
_TRACK_TOLERANCE = 1e-2
_JOIN_DISTANCE = 4.0
#: The gentle mode's middle of the route (:func:`_gentle_middle`): the most trailers it
#: is tried for (the most spans of its chain are the budget's ``gentle_middle_spans``).
#: The tracked middle drives tens of hitch lengths while the straightened trains are a
#: few hitch lengths apart; from five trailers on the gentle middle rarely plans
#: (docs/tuning.md).
_GENTLE_MIDDLE_TRAILERS = 4
#: Largest distance (m, rad, unit model) of the straightening route's last piece's end
#: from the goal before a correcting segment is tried (:func:`_plan_route` Step 4): a
#: tenth of the plan's own :data:`GOAL_TOLERANCE`.
_ROUTE_END_TOLERANCE = 0.1 * GOAL_TOLERANCE
#: Largest distance (m, rad, unit model) of a motion piece's end, mapped back by ψ, from
#: its end configuration where that is checked (the piece that ends at the goal, and
#: pieces projected to _MOTION_FALLBACK_TOLERANCE): half of GOAL_TOLERANCE, so that a
#: plan whose last piece meets it passes the plan's own end check.
_PIECE_END_TOLERANCE = 0.5 * GOAL_TOLERANCE


def _positive(value: float | None, name: str, unit: str, required: bool = False
              ) -> float | None:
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


def _wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Reduce angles to [−π, π)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def configuration_error(a: np.ndarray, b: np.ndarray) -> float:
    """Return the max-norm distance of two configurations (m, and rad mod 2π)."""
    return float(max(np.max(np.abs(a[:2] - b[:2])),
                     np.max(np.abs(_wrap(a[2:] - b[2:])))))


# -- step 2: chart selection -----------------------------------------------------------------
def select_chart(za: np.ndarray, zb: np.ndarray, through: np.ndarray | None = None
                 ) -> Chart | None:
    """Return a chart based at ``za`` that also contains ``zb``, or None.

    The branch of θ0 and then the kind of every joint are chosen in turn; joint i's
    margin depends only on joints 0..i, so each choice is made on the truncated
    (i-trailer) system, preferring the option with the larger smaller margin of the two
    configurations. Joint i's singular margin depends on the kinds of the joints below
    it (through their feedback levels), so a choice that leaves no option for a later
    joint is undone: the search goes depth first, best option first, and backtracks
    (at most :data:`_SELECT_EVALUATIONS` truncated charts). Where the best option at
    every joint leads through, the chart is the greedy choice. Unit-model
    configurations, shape (n + 3,); ``through``, shape (m, n + 3), optional: more
    configurations the chart must contain (the margins scored are those of all).
    """
    n = za.size - 3
    evaluations = [0]
    extra = None if through is None else np.asarray(through, dtype=float).reshape(-1, n + 3)

    def score(joint: int, pattern: Pattern) -> float:
        return _joint_score(za[:joint + 3], zb[:joint + 3], pattern, joint,
                            None if extra is None else extra[:, :joint + 3])

    def ranked(branch: str, flags: tuple[bool, ...]) -> list[tuple[bool, ...]]:
        # The kinds of the next joint that contain both configurations, best first
        # (a tie keeps the regular kind first).
        joint = len(flags) + 1
        scored = []
        for option in (flags + (False,), flags + (True,)):
            if evaluations[0] >= _SELECT_EVALUATIONS:
                break
            evaluations[0] += 1
            value = score(joint, Pattern(branch, option))
            if value > 0.0:
                scored.append((value, option))
        return [option for _, option in sorted(scored, key=lambda item: -item[0])]

    def extend(branch: str, flags: tuple[bool, ...]) -> tuple[bool, ...] | None:
        # Step 2: depth first over the joints' kinds.
        if len(flags) == n:
            return flags
        for option in ranked(branch, flags):
            found = extend(branch, option)
            if found is not None:
                return found
        return None

    # Step 1: the branches of θ0 that contain both, best first.
    branches = sorted(((value, branch) for branch in ('tan', 'cot')
                       if (value := score(0, Pattern(branch, ()))) > 0.0),
                      key=lambda item: -item[0])
    for _, branch in branches:
        flags = extend(branch, ())
        if flags is not None:
            return Chart(za, Pattern(branch, flags))
    return None


def _joint_score(za: np.ndarray, zb: np.ndarray, pattern: Pattern, joint: int,
                 through: np.ndarray | None = None) -> float:
    """Score min(margin of za, margin of zb) at ``joint`` in the chart of ``pattern`` at za.

    0 when the chart does not contain both, or when going from za to zb inside the
    chart's sheet would fold the hitch (carry θ_j − θ_{j−1} through ±π). ``through``
    (m, joint + 3): more configurations whose margins count in the minimum.
    """
    try:
        chart = Chart(za, pattern)
    except ChartDomainError:
        return 0.0
    points = np.stack([za, zb]) if through is None else np.vstack([za, zb, through])
    score = float(np.min(chart.margins(points)[:, joint]))
    if score <= 0.0 or joint == 0:
        return max(score, 0.0)
    representative = chart.psi(chart.phi(zb, check=False))
    start_hitch = float(za[joint + 2] - za[joint + 1])
    end = float(_wrap(start_hitch)) + float(representative[joint + 2] - representative[joint + 1]
                                            - start_hitch)
    return score if abs(end) < math.pi else 0.0


def max_hitch(zeta: np.ndarray, reference: np.ndarray) -> float:
    """Return the largest |θ_i − θ_{i−1}| along a continuous path, measured from ``reference``.

    The path's hitch angles are continuous in the chart; they are shifted so that the
    reference configuration's hitches lie in [−π, π). Reaching π means a fold.
    """
    if zeta.shape[-1] <= 3:
        return 0.0
    hitch = np.diff(zeta[:, 2:], axis=1)
    ref = np.diff(reference[2:])
    shifted = hitch - ref + _wrap(ref)
    return float(np.max(np.abs(shifted)))


# -- step 3: one segment ---------------------------------------------------------------------
def _charge(chart: Chart, samples: int) -> None:
    """Count a check of a path on ``samples`` points against the search budget."""
    spend(check_units(chart.functions.core_size, samples))


def _grid_quality(chart: Chart, trajectory: KRTrajectory) -> tuple[bool, float]:
    """Return (commands finite, smallest margin) of a candidate on a 129-point grid."""
    _charge(chart, 129)
    zeta, v1, v2 = unit_commands(chart, trajectory, np.linspace(0.0, 1.0, 129))
    finite = bool(np.all(np.isfinite(v1)) and np.all(np.isfinite(v2)))
    return finite, float(np.min(chart.margins(zeta)))


def _single_segment(chart: Chart, p: np.ndarray, q: np.ndarray, mode: str,
                    hitch_length: float, budget: SearchBudget,
                    known: tuple[PolynomialControls, ...] = ()
                    ) -> list[tuple[KRTrajectory, str]]:
    """List the candidate controls of one segment from p to q in ``chart``.

    Minimal mode: every minimal solution whose commands are finite and whose path keeps
    :data:`_MARGIN_FLOOR` on a grid (the caller ranks them by effort and checks them
    further). Gentle mode: the one least-effort exact plan. ``known`` are exact minimal
    controls from p to q found otherwise (a meeting point's half): candidates besides
    those of the minimal solve. Raises UnreachableError when there is none.
    """
    flags = chart.pattern.singular
    solutions: list = []
    minimal_error: UnreachableError | None = None
    # A closed form lists every minimal solution cheaply; a numerical solve is skipped
    # when exact controls are already known (it would cost a Newton search for at best
    # one more candidate).
    if not (known and minimal_structure(flags).method == 'newton'):
        try:
            solutions = solve_minimal(flags, p, q, seeds=budget.minimal_seeds,
                                      max_iterations=budget.minimal_iterations)
        except UnreachableError as exc:
            minimal_error = exc
    controls = [solution.controls for solution in solutions]
    methods = [solution.method for solution in solutions]
    for extra in known:
        if not any(np.allclose(extra.vector, c.vector, rtol=1e-7, atol=1e-9 * max(
                1.0, float(np.max(np.abs(c.vector))))) for c in controls):
            controls.append(extra)
            methods.append('meeting-point')
    if known:
        minimal_error = None
    candidates = []
    for solution, method in zip(controls, methods):
        trajectory = kr_trajectory(flags, p, solution)
        try:
            finite, margin = _grid_quality(chart, trajectory)
        except (ConfigurationError, np.linalg.LinAlgError):
            continue  # the path overflows somewhere: not a usable candidate
        if finite and margin >= _MARGIN_FLOOR:
            candidates.append((trajectory, method))
    if mode == 'minimal':
        if minimal_error is not None:
            raise minimal_error
        if not candidates:
            raise UnreachableError(
                f'every minimal solution in chart {chart.pattern} grazes the chart boundary '
                f'(margin < {_MARGIN_FLOOR:g})')
        return candidates
    try:
        result = gentle_controls(chart, p, q, [t.controls for t, _ in candidates],
                                 hitch_length=hitch_length,
                                 generic_seeds=budget.seeds(len(flags)))
    except (ConfigurationError, np.linalg.LinAlgError) as exc:
        raise UnreachableError(f'gentle plan in chart {chart.pattern} failed numerically: '
                               f'{exc}') from None
    if result is None:
        reason = str(minimal_error) if minimal_error else 'no exact seed converged'
        raise UnreachableError(f'gentle plan in chart {chart.pattern} failed: {reason}')
    return [(kr_trajectory(flags, p, result.controls), 'gentle')]


def _accepted_segment(chart: Chart, p: np.ndarray, q: np.ndarray, mode: str,
                      hitch_length: float, budget: SearchBudget, za: np.ndarray, floor: float,
                      allow_fold: bool, known: tuple[PolynomialControls, ...] = ()
                      ) -> _Piece:
    """Return the best candidate segment from p to q that passes every check.

    The checks, cheapest first: no fold (unless allowed), the refined margin ≥
    ``floor``, the closed-loop gain ≤ :data:`MAX_CLOSED_LOOP_GAIN`. When there are
    several candidates (a quadratic's two roots, several Newton seeds) the documented
    rule keeps the one of least effort among those that pass: the candidates are
    ranked by effort (adaptive rule to 1e-8 relative, :func:`_candidate_summaries`, kept
    with the peaks for the plan's summary; a grid estimate is no use here: on 125 such
    pairs it was off by up to 100 times and ranked 59 of them wrongly) and checked in
    that order until one passes. Raises
    UnreachableError with the first candidate's reason when none passes. ``known``: see
    :func:`_single_segment`.
    """
    candidates = _single_segment(chart, p, q, mode, hitch_length, budget, known)
    # Several candidates: rank them by effort first, so that the checks below stop at
    # the first (least-effort) candidate that passes them all; that candidate is the
    # least-effort one among those that pass, as if every candidate were checked.
    # Candidates whose effort cannot be computed come last, in their original order.
    summaries: list = [None] * len(candidates)
    efforts = [math.nan] * len(candidates)
    if len(candidates) > 1:
        summaries = _candidate_summaries(chart, candidates, hitch_length)
        efforts = [summary[2] for summary in summaries]
    ranked = sorted((k for k in range(len(candidates)) if np.isfinite(efforts[k])),
                    key=lambda k: efforts[k])
    order = ranked + [k for k in range(len(candidates)) if k not in ranked]
    reasons: dict[int, str] = {}
    for k in order:
        trajectory, method = candidates[k]
        try:
            if not allow_fold:
                _check_no_fold(chart, trajectory, za)
            margin = _check_margin(chart, trajectory, floor)
            gain = _check_gain(chart, trajectory)
        except UnreachableError as exc:
            reasons[k] = str(exc)
            continue
        piece = _Piece(chart, trajectory, '', method, gain, margin)
        if summaries[k] is not None and all(math.isfinite(v) for v in summaries[k]):
            piece.summary = summaries[k]
        return piece
    raise UnreachableError(reasons[min(reasons)])  # the first candidate's reason


def _candidate_summaries(chart: Chart, candidates: list[tuple[KRTrajectory, str]],
                         hitch_length: float) -> list[tuple[float, float, float]]:
    """Return :func:`.segment.unit_summaries` of every candidate, evaluated together.

    All candidates' peaks and efforts in lockstep rounds, one compiled pass a round; a
    candidate whose path overflows somewhere gets (inf, inf, inf).
    """
    items = [(chart, trajectory) for trajectory, _ in candidates]
    try:
        return unit_summaries(items, hitch_length)
    except (ConfigurationError, np.linalg.LinAlgError):
        out = []
        for item in items:  # one of them overflows: each on its own
            try:
                out.append(unit_summaries([item], hitch_length)[0])
            except (ConfigurationError, np.linalg.LinAlgError):
                out.append((math.inf, math.inf, math.inf))
        return out


def _via_points(flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
    """List the intermediate KR points to try, in order (deterministic).

    First the midpoint shifted along the u2-coordinate (so that both halves have
    b0 ≠ 0 and opposite signs, which reverses the reachability condition of the second
    half), then seeded random points around the midpoint at three spreads.
    """
    j = u2_coordinate(flags)
    span = max(1.0, float(np.max(np.abs(q - p))))
    mid = 0.5 * (p + q)
    out = []
    for factor in (0.5, -0.5, 1.0, -1.0, 2.0, -2.0):
        w = mid.copy()
        w[j] += factor * span
        out.append(w)
    rng = np.random.default_rng(7)
    for spread in (0.5, 1.0, 2.0):
        for _ in range(6):
            out.append(mid + rng.normal(scale=spread * span, size=p.size))
    return out


def _plan_in_chart(chart: Chart, za: np.ndarray, zb: np.ndarray, mode: str,
                   hitch_length: float, budget: SearchBudget, allow_fold: bool) -> list[_Piece]:
    """Plan the segments from za to zb inside one chart: one if possible, else via points.

    The inputs are already validated, so a :class:`ConfigurationError` raised inside
    (a KR path that overflows to a non-finite configuration) means this chart failed.
    """
    try:
        return _plan_in_chart_checked(chart, za, zb, mode, hitch_length, budget, allow_fold)
    except (ConfigurationError, np.linalg.LinAlgError) as exc:
        raise UnreachableError(f'planning in chart {chart.pattern} failed numerically: '
                               f'{exc}') from None


def _plan_in_chart_checked(chart: Chart, za: np.ndarray, zb: np.ndarray, mode: str,
                           hitch_length: float, budget: SearchBudget, allow_fold: bool
                           ) -> list[_Piece]:
    p, q = chart.phi(za), chart.phi(zb)
    floor = min(ACCEPT_MARGIN, 0.5 * float(np.min(chart.margins(np.stack([za, zb])))))
    try:
        piece = _accepted_segment(chart, p, q, mode, hitch_length, budget, za, floor,
                                  allow_fold)
        piece.reason = 'single segment'
        return [piece]
    except UnreachableError as exc:
        why = str(exc)
    flags = chart.pattern.singular
    # Two kinds of split, each half checked like any segment:
    # * fixed via points (:func:`_via_points`), tried in a fixed order;
    # * in minimal mode, meeting points (:func:`.solver.iter_meeting_points`): two minimal
    #   segments, exact by construction (solved to a tenth of the tolerance, then
    #   checked), that reach what one segment cannot (the abnormal case, a negative
    #   discriminant, a system without real solutions).
    # The gentle mode makes its own seeds exact and uses the fixed via points. The
    # minimal mode tries them first where its solve is a closed form (cheap), then
    # meeting points; where its solve is numerical it uses meeting points only: the
    # halves at fixed via points rarely have real solutions, and each failure costs a
    # full Newton search (docs/tuning.md).
    numerical = minimal_structure(flags).method == 'newton'
    use_via = mode != 'minimal' or not numerical
    Known = tuple[PolynomialControls, ...]

    def splits() -> Iterator[tuple[str, np.ndarray, Known, Known]]:
        # Lazily: the meeting points are only searched once the via points failed.
        if use_via:
            for w in _via_points(flags, p, q)[:budget.via_points]:
                yield 'via', w, (), ()
        if mode == 'minimal':
            for meeting in iter_meeting_points(flags, p, q, count=budget.meeting_points,
                                               attempts=budget.meeting_attempts,
                                               max_iterations=budget.meeting_iterations):
                yield 'meeting', meeting.point, (meeting.first,), (meeting.second,)

    halves: list[str] = []  # why each tried split failed
    tried = {'via': 0, 'meeting': 0}
    for kind, w, known_first, known_second in splits():
        clock.check(f'the via and meeting points in chart {chart.pattern}')
        tried[kind] += 1
        try:
            first = _accepted_segment(chart, p, w, mode, hitch_length, budget, za, floor,
                                      allow_fold, known_first)
            second = _accepted_segment(chart, w, q, mode, hitch_length, budget, za, floor,
                                       allow_fold, known_second)
        except UnreachableError as exc:
            halves.append(str(exc))
            continue
        label = 'via point' if kind == 'via' else 'meeting point'
        first.reason = second.reason = (f'{label} in chart {chart.pattern} because one '
                                        f'segment fails: {why}')
        return [first, second]
    counts = [f'{tried["via"]} via points' if use_via else
              'no via points (numerical minimal solve)']
    if mode == 'minimal':
        counts.append(f'{tried["meeting"]} meeting points')
    summary = ' and '.join(counts) + ' tried'
    if halves:
        summary += f', the first failing because {halves[0]}'
    raise UnreachableError(f'no single segment or via point reaches the goal in chart '
                           f'{chart.pattern}: {why} ({summary})')


def _check_margin(chart: Chart, trajectory: KRTrajectory, floor: float,
                  samples: int = 257) -> float:
    """Return a path's smallest chart margin; raise UnreachableError below ``floor``.

    The margin is checked on a grid of ``samples`` and refined around its minimum
    (:meth:`Segment.min_margin`).
    """
    _charge(chart, samples)
    margin = Segment(chart, trajectory, 0.0, 1.0, 1.0, '', '').min_margin(samples)[0]
    if not margin >= floor:
        raise UnreachableError(f'the path in chart {chart.pattern} comes within margin '
                               f'{margin:.3g} of the chart boundary (at least {floor:.3g} '
                               'is needed for a well-conditioned closed loop)')
    return margin


def _check_gain(chart: Chart, trajectory: KRTrajectory, samples: int = GAIN_SAMPLES
                ) -> float:
    """Return a segment's closed-loop gain; raise UnreachableError above the bound.

    On a grid of ``samples`` (:func:`.sensitivity.closed_loop_gain`).
    """
    _charge(chart, samples)
    gain = closed_loop_gain([(chart, trajectory)], samples)
    if not gain <= MAX_CLOSED_LOOP_GAIN:
        raise UnreachableError(_gain_reason(gain, f'in chart {chart.pattern}'))
    return gain


def _gain_reason(gain: float, where: str) -> str:
    return (f'the closed loop of the path {where} amplifies a perturbation by {gain:.3g} '
            f'(at most {MAX_CLOSED_LOOP_GAIN:g} is accepted: a rounding error of 1e-12 '
            f'would miss the end of the segment by more than '
            f'{1e-12 * MAX_CLOSED_LOOP_GAIN:g})')


def _check_no_fold(chart: Chart, trajectory: KRTrajectory, za: np.ndarray) -> None:
    """Raise UnreachableError when a planned path folds a hitch (|θ_i − θ_{i−1}| ≥ π)."""
    s = np.linspace(0.0, 1.0, 257)
    if max_hitch(chart.psi(trajectory(s)), za) >= math.pi:
        raise UnreachableError(f'the path in chart {chart.pattern} folds a hitch through '
                               f'+-pi (trailer against the body in front)')


# -- step 5: chains of charts ------------------------------------------------------------
def _way_points(za: np.ndarray, zb: np.ndarray, pieces: int) -> list[np.ndarray]:
    """Cut the straight line in (ξ, θ0, hitch angles) into ``pieces`` parts."""
    hitch_a = _wrap(np.diff(za[2:]))
    hitch_b = _wrap(np.diff(zb[2:]))
    theta_a = za[2]
    theta_b = theta_a + float(_wrap(zb[2] - za[2]))
    out = [za]
    for k in range(1, pieces):
        f = k / pieces
        hitch = (1 - f) * hitch_a + f * hitch_b
        theta0 = (1 - f) * theta_a + f * theta_b
        xy = (1 - f) * za[:2] + f * zb[:2]
        out.append(np.concatenate([xy, [theta0], theta0 + np.cumsum(hitch)]))
    out.append(zb)
    return out


def _plan_unit(za: np.ndarray, zb: np.ndarray, mode: str, hitch_length: float,
               budget: SearchBudget, max_pieces: int, allow_fold: bool, route: bool = True
               ) -> tuple[list[_Piece], str, bool]:
    """Plan from za to zb: in one chart if possible, else through a chain of charts.

    Returns the pieces, the plan's reason and whether the plan is final: the
    straightening route's, or a local move's (which stays local: it is not compared
    with the route, step 5c of :func:`plan`).

    The chain bisects the straight line in (ξ, θ0, hitch angles) recursively: a span
    that no chart covers, or that fails in its chart, is split at its midpoint, and
    only the failing halves are split again (at most ``max_pieces`` spans in all).
    When that fails and ``route`` is set, the straightening route (:func:`_plan_route`)
    is tried, under each steering gain of :data:`_ROUTE_GAINS` in turn (the first
    ``budget.route_gains`` of them) until one plans.
    """
    # A local move next to the singular locus (gentle mode): one gentle segment in the
    # cheapest of a few turned frames (:mod:`.local`), within its share of the budget;
    # where it finds none, the charts and the route as for any move.
    if mode == 'gentle' and allow_fold and is_local_case(za, zb):
        local = _plan_local(za, zb, hitch_length, budget)
        if local is not None:
            return local
    failures: list[str] = []
    # With the route to fall back on, the chain gets a fixed share of the call's steps.
    chain_steps = budget.chain_steps(za.size - 3) if route and za.size > 3 else budget.steps
    try:
        with allowance(chain_steps, 'the chain of charts'):
            pieces = _plan_span(za, zb, mode, hitch_length, budget, allow_fold, [max_pieces],
                                failures)
    except UnreachableError as exc:
        if not (route and za.size > 3):
            raise
        try:
            return _route_with_gains(za, zb, mode, hitch_length, budget, allow_fold,
                                     f'the chain failed: {_short(str(exc))}') + (True,)
        except UnreachableError as route_exc:
            raise UnreachableError(f'{exc}; then {route_exc}') from None
    charts = [pieces[0].chart]
    for piece in pieces[1:]:
        if piece.chart is not charts[-1]:
            charts.append(piece.chart)
    count = len(pieces)
    if len(charts) == 1:
        return pieces, f'{count} segment{"s" if count > 1 else ""} in one chart ' \
            f'{charts[0].pattern}', False
    patterns = ' -> '.join(str(c.pattern) for c in charts)
    return pieces, (f'chain of {len(charts)} charts ({patterns}) because {failures[0]}; '
                    f'{count} segments'), False


def _plan_local(za: np.ndarray, zb: np.ndarray, hitch_length: float, budget: SearchBudget
                ) -> tuple[list[_Piece], str, bool] | None:
    """Plan a local move in one gentle segment of a turned frame, or return None.

    :func:`.local.plan_local` within ``budget.local_share`` of the call's steps; the
    pieces carry the frame's rotation (step 6 makes them :class:`.local.TurnedSegment`).
    """
    try:
        with allowance(int(budget.local_share * budget.steps), 'the local planner'):
            local = plan_local(za, zb, hitch_length, clock.check)
    except UnreachableError:
        return None
    if local is None:
        return None
    tried = len(local.tried)
    for piece in local.pieces:
        piece.rotation = local.rotation
        piece.reason = (f'local move: 1 segment in chart {piece.chart.pattern} of the frame '
                        f'turned by {local.rotation:.6g} rad, the cheapest of {tried} '
                        f'frame{"s" if tried != 1 else ""}')
    return local.pieces, local.pieces[0].reason, True


def _route_with_gains(za: np.ndarray, zb: np.ndarray, mode: str, hitch_length: float,
                      budget: SearchBudget, allow_fold: bool, because: str
                      ) -> tuple[list[_Piece], str]:
    """Plan the straightening route under each steering gain of :data:`_ROUTE_GAINS` in turn.

    The first gain that plans wins (the first one, STEERING_GAIN, is the route's
    default; the others drive through other configurations); ``budget.route_gains``
    gains at most. ``because``: why the route is planned (for the plan's reason).
    Raises UnreachableError listing every gain's failure.
    """
    route_failures: list[str] = []
    for gain in _ROUTE_GAINS[:budget.route_gains]:
        try:
            return _plan_route(za, zb, mode, hitch_length, budget, allow_fold, because, gain)
        except UnreachableError as route_exc:
            route_failures.append(f'with steering gain {gain:g}: {route_exc}')
    raise UnreachableError(f'the straightening route failed {"; then ".join(route_failures)}')


#: A span of the straightening route: (a, b, law, reverse, travel); see :func:`_plan_route`.
_RouteSpan = tuple[np.ndarray, np.ndarray, SteeringLaw | None, bool | None, float]


def _plan_route(za: np.ndarray, zb: np.ndarray, mode: str, hitch_length: float,
                budget: SearchBudget, allow_fold: bool, because: str, gain: float = STEERING_GAIN
                ) -> tuple[list[_Piece], str]:
    """Plan along the straightening route: way points on feasible forward motions.

    Step 1: the way points of the car driving forward (steered towards its trailers'
    mean heading, :class:`.route.MeanHeading` with ``gain``) from za, and from zb, every
    :data:`_ROUTE_STEP` of travel until each train is straight
    (:func:`.route.forward_way_points`). A motion that folds a hitch (through ±π) is
    refused: no chart holds a fold, so no span could follow it.
    Step 2: the middle, from the straightened start to the straightened goal
    (:func:`_route_middle`): the start's train driven onto the line of the goal's train
    (:func:`.route.track_line`), one short span that joins it to the goal's train driven
    a little further along that line, and the goal's train driven back.
    Step 3: each piece of a motion by :func:`_plan_forward_span` (the goal's motions run
    backwards), the joining span like a chain's span, all in minimal mode whatever
    ``mode`` (:func:`_route_span_pieces`). Step 3b, in the gentle mode up to
    :data:`_GENTLE_MIDDLE_TRAILERS` trailers: the middle planned once more as one gentle
    span between the straightened trains (:func:`_gentle_middle`), a few hitch lengths
    apart where the tracked middle drives tens; the route keeps the middle of less effort
    (at a duration of 1 s, :func:`_effort_at_one_second`), and the gentle one where the
    tracked one failed. Step 4: the end. The last piece ends at φ(zb) to 1e-12 relative to
    the largest KR coordinate of its two ends, which near a chart boundary can be large,
    while ψ can be steep at zb: two five-trailer plans of the 500-pair benchmark ended
    4.5e-9 and 3e-6 from the goal. So that piece is refused (and its span halved) where
    its end, mapped back, misses zb by more than :data:`_PIECE_END_TOLERANCE`
    (:func:`_motion_piece`); where it still misses by more than
    :data:`_ROUTE_END_TOLERANCE`, one more short span from where it ends to zb is tried
    (:func:`_correcting_span`). The plan ends exactly at zb.

    ``gain`` is the steering law's (:class:`.route.MeanHeading`), for the forward
    motions of both ends and the goal's line; the plan's reason names it where it is not
    the default :data:`.route.STEERING_GAIN`. ``because`` ends the plan's reason (why
    the route was planned).
    """
    straightening = MeanHeading(gain)
    ahead_a = forward_way_points(za, step=_ROUTE_STEP, straight=_ROUTE_STRAIGHT,
                                 law=straightening)
    ahead_b = forward_way_points(zb, step=_ROUTE_STEP, straight=_ROUTE_STRAIGHT,
                                 law=straightening)
    for name, ahead in (('start', ahead_a), ('goal', ahead_b)):
        if ahead.fold_joint is not None:
            raise UnreachableError(f'driving forward from the {name} folds joint '
                                   f'{ahead.fold_joint} (its hitch angle passes +-pi), and '
                                   f'no chart holds a fold')
    # The spans in order: pieces of motions (a, b, law, False, d) from a to b = a driven
    # forward by d under the law, or (a, b, law, True, d) from b back to a; and the
    # joining span (a, b, None, None, 0), a chain's span.
    front: list[_RouteSpan] = [(a, b, straightening, False, _ROUTE_STEP)
                               for a, b in zip(ahead_a.points[:-1], ahead_a.points[1:])]
    middle, travel = _route_middle(ahead_a.points[-1], ahead_b.points[-1], straightening)
    back: list[_RouteSpan] = [(a, b, straightening, True, _ROUTE_STEP)
                              for a, b in zip(ahead_b.points[-2::-1], ahead_b.points[:0:-1])]
    spans = front + middle + back
    lengths = (f'forward {ahead_a.distance:g} from the start, {travel:g} in the middle, '
               f'{ahead_b.distance:g} from the goal')
    planned: list[list[_Piece]] = []
    failures: list[str] = []
    middle_failure = ''
    gentle_middle = mode == 'gentle' and za.size - 3 <= _GENTLE_MIDDLE_TRAILERS
    for k, span in enumerate(spans):
        in_middle = len(front) <= k < len(front) + len(middle)
        if middle_failure and in_middle:
            planned.append([])
            continue
        clock.check(f'the straightening route (span {k + 1} of {len(spans)})')
        try:
            planned.append(_route_span_pieces(span, hitch_length, budget, allow_fold,
                                              failures, exact_end=k == len(spans) - 1))
        except UnreachableError as exc:
            law, reverse = span[2], span[3]
            where = 'the join' if law is None else (
                'backward to the goal' if reverse else 'forward from the start')
            message = f'span {k + 1} of {len(spans)} ({where}; {lengths}): {exc}'
            if not (in_middle and gentle_middle):
                raise UnreachableError(message) from None
            # The gentle middle below may still replace the tracked one.
            middle_failure = message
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
    if gentle_middle:
        direct = _gentle_middle(ahead_a.points[-1], ahead_b.points[-1], hitch_length,
                                budget, allow_fold, failures)
        tracked_effort = math.inf if middle_failure else _effort_at_one_second(
            forward + between + backward, hitch_length)
        if direct is not None and _effort_at_one_second(
                forward + direct + backward, hitch_length) < tracked_effort:
            between, middle_failure = direct, ''
            span_note = (f'{len(front) + 1 + len(back)} spans in minimal mode but the '
                         f'middle')
            middle_note = (f'one gentle span of {len(direct)} segment'
                           f'{"s" if len(direct) > 1 else ""} in the middle instead of '
                           f'{travel:g} hitch lengths')
    if middle_failure:
        raise UnreachableError(f'{middle_failure}; the gentle middle failed too: '
                               f'{_short(failures[-1])}')
    pieces = forward + between + backward
    # Step 4: a correcting span where the last piece's end misses zb (kept without it
    # where the correction fails but the miss is within _PIECE_END_TOLERANCE).
    # (ψ at the last piece's end is finite: its margin check evaluated it at s = 1.)
    last = pieces[-1]
    end = last.chart.psi(last.trajectory.end)
    miss = configuration_error(end, zb)
    if miss > _ROUTE_END_TOLERANCE:
        correction = _correcting_span(last.chart, end, zb, hitch_length, budget,
                                      allow_fold, failures)
        if correction is not None:
            for piece in correction:
                piece.reason = (f'straightening route: correction of the last piece\'s '
                                f'end, {miss:.3g} from the goal')
            pieces += correction
        elif miss > _PIECE_END_TOLERANCE:
            raise UnreachableError(f'the straightening route ends {miss:.3g} from the goal '
                                   f'and the span that would correct it failed: '
                                   f'{_short(failures[-1])}')
    law_note = '' if gain == STEERING_GAIN else f', steering gain {gain:g}'
    return pieces, (f'straightening route of {span_note}{law_note} '
                    f'(forward {ahead_a.distance:g} hitch lengths from the start, '
                    f'{middle_note}, {ahead_b.distance:g} to the goal), {len(pieces)} '
                    f'segments, because {because}')


def _route_span_pieces(span: _RouteSpan, hitch_length: float, budget: SearchBudget,
                       allow_fold: bool, failures: list[str], exact_end: bool
                       ) -> list[_Piece]:
    """Plan one span of the straightening route (Step 3 of :func:`_plan_route`)."""
    a, b, law, reverse, distance = span
    # Minimal mode whatever the plan's mode: the pieces of the motions follow a motion
    # already, and gentle solves (seconds each for four trailers) did not fit in the
    # 10 s limit (a comparison run with the tracked middle's pieces in gentle mode
    # planned none of 21 four-trailer cases; the gentle middle of Step 3b is one span).
    if law is None or reverse is None:
        if not configuration_error(a, b) > 0.0:
            return []
        return _plan_span(a, b, 'minimal', hitch_length, budget, allow_fold,
                          [budget.route_middle_spans], failures)
    added = _plan_forward_span(a, b, distance, reverse, law, budget.route_splits, 'minimal',
                               hitch_length, budget, allow_fold, failures,
                               exact_end=exact_end)
    for piece in added:
        piece.reason = piece.reason or _route_reason(law, reverse)
    return added


def _gentle_middle(a: np.ndarray, b: np.ndarray, hitch_length: float, budget: SearchBudget,
                   allow_fold: bool, failures: list[str]) -> list[_Piece] | None:
    """Plan the straightening route's middle gently, or return None (Step 3b of _plan_route).

    From the straightened start a to the straightened goal b (a few hitch lengths apart,
    every hitch angle within :data:`_ROUTE_STRAIGHT`) as a chain's span of at most
    ``budget.gentle_middle_spans`` spans in the gentle mode. Failures are appended to
    ``failures``.
    """
    try:
        with allowance(int(budget.middle_share * budget.steps),
                       'the gentle middle of the route'):
            pieces = _plan_span(a, b, 'gentle', hitch_length, budget, allow_fold,
                                [budget.gentle_middle_spans], failures)
    except PlanningTimeout:
        raise
    except (TrailerPlannerError, np.linalg.LinAlgError) as exc:
        # Any failure, an overflowing path too, leaves the tracked middle in place.
        failures.append(str(exc) or type(exc).__name__)
        return None
    for piece in pieces:
        piece.reason = 'straightening route: a gentle span between the straightened trains'
    return pieces


def _effort_at_one_second(pieces: list[_Piece], hitch_length: float, warp: bool = True
                          ) -> float:
    """Return the effort ∫(v1² + v2²) dt of the pieces timed to 1 s in all (step 6).

    Warped (:func:`.timing.time_scaling`), as the gentle mode times its plans by default (so
    also with ``plan(time_warp=False)``: it ranks the route's middles, a proxy there);
    inf where it cannot be evaluated (a path that overflows).
    """
    try:
        return _time_scaling(pieces, hitch_length, 1.0, None, None, warp=warp)[1]
    except (TrailerPlannerError, np.linalg.LinAlgError):
        return math.inf


def _end_miss(chart: Chart, trajectory: KRTrajectory, target: np.ndarray) -> float:
    """Return the distance of ψ(x(1)) from ``target`` (inf where ψ overflows there)."""
    try:
        return configuration_error(chart.psi(trajectory.end), target)
    except (ChartDomainError, ConfigurationError):
        return math.inf


def _correcting_span(chart: Chart, end: np.ndarray, zb: np.ndarray, hitch_length: float,
                     budget: SearchBudget, allow_fold: bool, failures: list[str]
                     ) -> list[_Piece] | None:
    """Plan from ``end`` to the nearby zb (Step 4 of :func:`_plan_route`), or None.

    In ``chart`` (the last piece's: its closed loop passed the gain check there, and the
    short path stays near zb's KR coordinates) first, else as a chain's span. Failures
    are appended to ``failures``.
    """
    try:
        return _plan_in_chart(chart, end, zb, 'minimal', hitch_length, budget, allow_fold)
    except UnreachableError as exc:
        failures.append(str(exc))
    try:
        return _plan_span(end, zb, 'minimal', hitch_length, budget, allow_fold,
                          [budget.route_middle_spans], failures)
    except UnreachableError as exc:
        failures.append(str(exc))
    return None


def _route_reason(law: SteeringLaw, reverse: bool) -> str:
    """Return why a piece of a route's motion exists."""
    if isinstance(law, LineTracking):
        return ('straightening route: the start\'s train driven onto the line of the '
                'goal\'s train')
    if reverse:
        return 'straightening route: the goal\'s forward motion, backwards'
    return 'straightening route: the start\'s forward motion'


def _route_middle(a: np.ndarray, b: np.ndarray, straightening: MeanHeading
                  ) -> tuple[list[_RouteSpan], float]:
    """Return the middle spans of the route from the straight train a to the straight b.

    Step 1: the line of the goal's train: where b's car heads when driven on (b driven
    forward by 3 (n + 1), its car's heading and position, the position moved back
    beside b's car). Step 2: a driven forward onto that line under
    :class:`.route.LineTracking` (at most 1 / √(n + 1) of curvature, so the whole train
    follows a turn), until the train lies on it within :data:`_TRACK_TOLERANCE` and its
    car is at most :data:`_JOIN_DISTANCE` behind b's. Step 3: b driven forward so far
    that its car is :data:`_JOIN_DISTANCE` ahead of the tracked train's (in equal
    pieces of at most :data:`_TRACK_STEP`), and the tracked train joined to it by one
    span (a chain's span between two nearly straight trains on one line, which the
    minimal solve plans in one or two segments: measured for five trailers at 1e-4 to
    1e-2 off the line). Where a does not get onto the line (a fold, the travel limit),
    the middle is one span from a to b.

    ``straightening`` is the route's steering law (Step 1 and Step 3). Returns the
    spans (as in :func:`_plan_route`) and the middle's travel in hitch lengths (0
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
    tracked = track_line(a, law, step=_TRACK_STEP, tolerance=_TRACK_TOLERANCE,
                         behind=_JOIN_DISTANCE)
    end = tracked.points[-1]
    if tracked.fold_joint is not None or float(law.error(end)) > _TRACK_TOLERANCE:
        return [(a, b, None, None, 0.0)], 0.0
    # Step 3: b driven on to the join, and the join (its end moved by whole turns so that
    # its headings are the tracked train's: the same configuration).
    _, along = law.offset_and_along(end)
    ahead = float(along) + _JOIN_DISTANCE
    extension = [b]
    if ahead > 0.05 * _TRACK_STEP:
        count = math.ceil(ahead / _TRACK_STEP)
        for _ in range(count):
            extension.append(drive_forward(extension[-1], ahead / count, straightening))
    target = extension[-1].copy()
    target[2:] += 2.0 * math.pi * round(float(end[2] - target[2]) / (2.0 * math.pi))
    spans: list[_RouteSpan] = [(p, q, law, False, _TRACK_STEP)
                               for p, q in zip(tracked.points[:-1], tracked.points[1:])]
    spans.append((end, target, None, None, 0.0))
    spans += [(p, q, straightening, True, ahead / max(len(extension) - 1, 1))
              for p, q in zip(extension[-2::-1], extension[:0:-1])]
    return spans, tracked.distance + ahead


def _plan_forward_span(a: np.ndarray, b: np.ndarray, distance: float, reverse: bool,
                       law: SteeringLaw, splits: int, mode: str, hitch_length: float,
                       budget: SearchBudget, allow_fold: bool, failures: list[str],
                       exact_end: bool = False) -> list[_Piece]:
    """Plan from a to b (b = a driven forward by ``distance`` under ``law``), or back.

    First the motion itself made exact (:func:`_motion_piece`); where that fails, the
    span is halved at the true midpoint of the motion (not of the straight line, which
    is no motion), at most ``splits`` times in depth. A piece at the greatest depth whose
    motion fails is planned like a chain's span (minimal solve, via and meeting points);
    where that fails too, the whole span fails. (Only the deepest pieces fall back on
    the chain's planning: for the longer spans above them it costs much and rescues
    little, docs/tuning.md.)
    ``exact_end``: the span ends at the plan's goal (see :func:`_motion_piece`).
    """
    try:
        return [_motion_piece(a, b, distance, reverse, law, hitch_length, allow_fold,
                              exact_end)]
    except UnreachableError as exc:
        failures.append(str(exc))
    clock.check('a forward span of the straightening route')
    if splits > 0:
        middle = drive_forward(a, 0.5 * distance, law)
        halves = [(a, middle), (middle, b)]
        if reverse:
            halves.reverse()
        out: list[_Piece] = []
        for k, (first, second) in enumerate(halves):
            out += _plan_forward_span(first, second, 0.5 * distance, reverse, law,
                                      splits - 1, mode, hitch_length, budget,
                                      allow_fold, failures, exact_end and k == 1)
        return out
    za, zb = (b, a) if reverse else (a, b)
    return _plan_span(za, zb, mode, hitch_length, budget, allow_fold, [1], failures)


def _motion_piece(a: np.ndarray, b: np.ndarray, distance: float, reverse: bool,
                  law: SteeringLaw, hitch_length: float, allow_fold: bool,
                  exact_end: bool = False) -> _Piece:
    """Return the segment that follows the forward motion from a to b (or back), made exact.

    Step 1: the chart of the span (based at its start; where the motion between the
    ends leaves the chart of the ends, one that contains the motion's nodes too,
    :func:`select_chart` with ``through``) and the motion's KR controls at Chebyshev
    points: with v2 = ±distance and the law's v1 = κ(ζ) v2
    (:class:`.route.SteeringLaw`), u1 = (ν κ + η) v2 and u2 = μ v2. Step 2:
    their Chebyshev interpolants of degree :data:`_MOTION_DEGREE` (u1 and u2, so the
    quadratures stay polynomial), which end near the span's end. Step 3: the minimum-norm
    Gauss–Newton correction onto the exact end point (:func:`.solver.project_to_endpoint`,
    relative residual ≤ 1e-12). Step 4: the checks of any segment (fold, margin, gain).
    With ``exact_end`` (the piece that ends at the plan's goal) Step 3 first tries
    :data:`_MOTION_END_TOLERANCE`: near a start or goal the top KR coordinates can reach
    hundreds, and 1e-12 of them mapped back by ψ missed the goal by 3e-9 and 5e-9 in two
    five-trailer plans (the plan's own end check needs 1e-9).
    """
    za, zb = (b, a) if reverse else (a, b)
    nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(_MOTION_NODES) + 0.5) / _MOTION_NODES)
    try:
        zeta = forward_motion(a, distance, nodes, reverse, law)
    except ConfigurationError as exc:
        raise UnreachableError(f'the motion could not be sampled: {exc}') from None
    # The chart of the span's ends; where the motion between them leaves it, the chart
    # that contains the motion's nodes too (none: the span is split).
    chart = select_chart(za, zb)
    if chart is None:
        raise UnreachableError('no single chart contains both ends of a span of the motion')
    try:
        levels = chart.feedback(zeta)
    except ChartDomainError:
        levels = None
        chart = select_chart(za, zb, through=zeta)
        if chart is None:
            raise UnreachableError('no single chart contains both ends of a span of the '
                                   'motion and the motion between them') from None
    flags = chart.pattern.singular
    try:
        nu, eta, mu = chart.feedback(zeta) if levels is None else levels
        speed = -distance if reverse else distance
        # The steering law's yaw rate is v1 = κ(ζ) v2, so u1 = (ν κ + η) v2.
        u1 = np.polynomial.chebyshev.chebfit(2.0 * nodes - 1.0,
                                             (nu * law.curvature(zeta) + eta) * speed,
                                             _MOTION_DEGREE)
        u2 = np.polynomial.chebyshev.chebfit(2.0 * nodes - 1.0, mu * speed, _MOTION_DEGREE)
        p, q = chart.phi(za), chart.phi(zb)
        guess = PolynomialControls(u1, u2)
        controls = None
        if exact_end:
            try:
                controls = project_to_endpoint(flags, p, q, guess, max_iterations=1,
                                               tolerance=_MOTION_END_TOLERANCE,
                                               undamped_steps=_MOTION_UNDAMPED_STEPS)
            except PlanningError:
                pass
        verify = exact_end
        if controls is None:
            try:
                controls = project_to_endpoint(flags, p, q, guess,
                                               max_iterations=_MOTION_ITERATIONS,
                                               undamped_steps=_MOTION_UNDAMPED_STEPS)
            except PlanningError as exc:
                # Stalled above 1e-12 at the rounding floor of the quadratures: again
                # to _MOTION_FALLBACK_TOLERANCE (plain steps from the guess), accepted
                # only where the end, mapped back, is verified below.
                try:
                    controls = project_to_endpoint(flags, p, q, guess, max_iterations=1,
                                                   tolerance=_MOTION_FALLBACK_TOLERANCE,
                                                   undamped_steps=_MOTION_UNDAMPED_STEPS)
                except PlanningError:
                    raise exc from None
                verify = True
        trajectory = kr_trajectory(flags, p, controls)
    except (ChartDomainError, ConfigurationError, PlanningError, np.linalg.LinAlgError) as exc:
        raise UnreachableError(f'the motion in chart {chart.pattern} could not be made exact: '
                               f'{exc}') from None
    if verify:
        # The end in configurations: ψ can be steep at zb (see _plan_route Step 4); a
        # shorter piece (the span halved) ends elsewhere in KR coordinates and may
        # round less.
        miss = _end_miss(chart, trajectory, zb)
        if miss > _PIECE_END_TOLERANCE:
            # (miss is inf where ψ overflows at the piece's KR end)
            what = ('that ends at the goal' if exact_end
                    else f'projected to {_MOTION_FALLBACK_TOLERANCE:g}')
            raise UnreachableError(f'the motion piece {what} misses its end configuration '
                                   f'by {miss:.3g} (rounding of its KR end point mapped back)')
    floor = min(ACCEPT_MARGIN, 0.5 * float(np.min(chart.margins(np.stack([za, zb])))))
    try:
        if not allow_fold:
            _check_no_fold(chart, trajectory, za)
        margin = _check_margin(chart, trajectory, floor, _MOTION_SAMPLES)
        gain = _check_gain(chart, trajectory, _MOTION_SAMPLES)
    except (ChartDomainError, ConfigurationError, np.linalg.LinAlgError) as exc:
        # The exact path overflows between its ends (ψ or the feedback non-finite).
        raise UnreachableError(f'the motion piece\'s path in chart {chart.pattern} leaves '
                               f'the chart numerically: {exc}') from None
    return _Piece(chart, trajectory, '', 'motion', gain, margin)


def _failure_cause(reason: str) -> str:
    """Return what failed in a span (a via-point failure's first cause, else the reason)."""
    return reason.split(': ', 1)[1] if reason.startswith('no single segment') else reason


def _short(text: str, limit: int = 300) -> str:
    """Cut a reason to ``limit`` characters (an ellipsis marks the cut)."""
    return text if len(text) <= limit else text[:limit - 1] + '…'


def _chain_failure(failures: list[str]) -> str:
    """Return the reason of a failed chain search: the chain limit stopped it, then why.

    One failed span: its reason. Several: their number, the first one's reason (why a
    chain was needed), and the three most frequent kinds of cause (causes differ within
    a kind only in numbers and chart names), each as 'k x <its first cause>', cut to
    300 characters each.
    """
    head = 'goal not reached within the chain limit (the most spans of a chain)'
    if len(failures) == 1:
        return f'{head}: {failures[0]}'
    kinds: dict[str, list[str]] = {}
    for reason in failures:
        cause = _failure_cause(reason)
        kind = re.sub(r'[-+]?\d[\d.]*(e[-+]?\d+)?', '#',
                      re.sub(r'\b(tan|cot)(,[RS])*', 'chart', cause))
        kinds.setdefault(kind, []).append(cause)
    ranked = sorted(kinds.values(), key=len, reverse=True)[:3]
    parts = '; '.join(f'{len(group)} x {_short(group[0])}' for group in ranked)
    return (f'{head}; {len(failures)} spans failed, the first because '
            f'{_short(failures[0])}; most often: {parts}')


def _plan_span(za: np.ndarray, zb: np.ndarray, mode: str, hitch_length: float,
               budget: SearchBudget, allow_fold: bool, spans: list[int], failures: list[str]
               ) -> list[_Piece]:
    """Plan one span of a chain; ``spans[0]`` is the number of spans still allowed."""
    chart = select_chart(za, zb)
    why = 'no single chart contains both start and goal'
    if chart is not None:
        try:
            return _plan_in_chart(chart, za, zb, mode, hitch_length, budget, allow_fold)
        except UnreachableError as exc:
            why = str(exc)
    failures.append(why)
    # Splitting turns one span into two: it needs one more span of the budget.
    if spans[0] < 2:
        raise UnreachableError(_chain_failure(failures))
    spans[0] -= 1
    middle = _way_points(za, zb, 2)[1]
    first = _plan_span(za, middle, mode, hitch_length, budget, allow_fold, spans, failures)
    return first + _plan_span(middle, zb, mode, hitch_length, budget, allow_fold, spans,
                              failures)


# -- time scaling and the gentle mode's comparison ------------------------------------------
#: Effort of a gentle plan found in the charts (one chart or a chain) on the unit model
#: (hitch length 1, so the threshold is dimensionless) at a duration of 1 s, above which
#: the gentle mode plans the straightening route too and keeps the plan of less effort:
#: below it the route, which drives tens of hitch lengths, rarely costs less
#: (docs/tuning.md).
ROUTE_COMPARISON_EFFORT = 250.0
#: The same threshold for one trailer, whose route is short and cheap to plan.
ROUTE_COMPARISON_EFFORT_ONE_TRAILER = 60.0


def _route_comparison_effort(trailers: int) -> float:
    """Return the effort at 1 s above which a gentle plan is compared with the route."""
    return ROUTE_COMPARISON_EFFORT_ONE_TRAILER if trailers == 1 else ROUTE_COMPARISON_EFFORT


def _compare_with_route(
        pieces: list[_Piece], reason: str, za: np.ndarray, zb: np.ndarray,
        hitch_length: float, budget: SearchBudget, allow_fold: bool,
        timing: tuple[float | None, float | None, float | None], warp: bool = True
) -> tuple[list[_Piece], str]:
    """Gentle mode: return the plan found in the charts, or the route's where it costs less.

    ``timing`` is the plan's (duration, max_speed, max_yaw_rate) and ``warp`` whether it
    is warped; the efforts compared are those of :func:`.timing.time_scaling`, as each plan
    will be timed (∫(v1² + v2²) dt at
    each plan's own duration: with velocity limits the longer plan is also the slower
    one). A plan whose effort on the unit model timed to 1 s (:func:`_effort_at_one_second`
    with hitch length 1: a dimensionless figure, the same for every hitch length and
    timing) is at most :data:`ROUTE_COMPARISON_EFFORT`
    (:data:`ROUTE_COMPARISON_EFFORT_ONE_TRAILER` for one trailer) is returned at once.
    Otherwise the straightening route is planned too (:func:`_route_with_gains`), and
    the plan of less effort is returned, the route's with a reason that gives both
    efforts. The first plan is kept when the route fails in any way (no route within
    the budget, a path that overflows, a given duration too short for the limits)
    while its own time scaling does not; a :class:`PlanningTimeout` is never caught.
    """
    try:
        effort = _time_scaling(pieces, hitch_length, *timing, warp)[1]
    except UnreachableError:
        return pieces, reason  # the plan's own time scaling reports it
    at_one_second = _effort_at_one_second(pieces, 1.0, warp)
    threshold = _route_comparison_effort(len(za) - 3)
    if not at_one_second > threshold:
        return pieces, reason
    try:
        route_pieces, route_reason = _route_with_gains(
            za, zb, 'gentle', hitch_length, budget, allow_fold,
            f'the gentle plan ({_short(reason, 120)}) has effort {effort:.4g} '
            f'({at_one_second:.4g} on the unit model at 1 s, more than {threshold:g})')
        route_effort = _time_scaling(route_pieces, hitch_length, *timing, warp)[1]
    except PlanningTimeout:
        raise
    except (TrailerPlannerError, np.linalg.LinAlgError):
        return pieces, reason
    if not route_effort < effort:
        return pieces, reason
    return route_pieces, f'{route_reason}; the route has effort {route_effort:.4g}'


# -- the entry point ------------------------------------------------------------------------
def plan(start: ArrayLike, goal: ArrayLike, *, trailers: int | None = None,
         mode: str = 'gentle', duration: float | None = None,
         max_speed: float | None = None, max_yaw_rate: float | None = None,
         hitch_length: float = 1.0, time_limit: float = TIME_LIMIT,
         max_charts: int | None = None, allow_fold: bool = True, route: bool = True,
         time_warp: bool | None = None, budget: SearchBudget | str | None = None) -> Plan:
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
        goal's ones backwards) with short segments (:func:`_plan_route`). Such a plan
        has tens of segments and drives tens of hitch lengths. In the gentle mode the
        route is also planned where the plan found in the charts (one chart or a
        chain) costs more than :data:`ROUTE_COMPARISON_EFFORT` at a duration of 1 s
        (:data:`ROUTE_COMPARISON_EFFORT_ONE_TRAILER` for one trailer), and the plan of
        less effort is returned (its reason gives both efforts).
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
        closed loop that amplifies perturbations more than :data:`MAX_CLOSED_LOOP_GAIN`).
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

    # Steps 2–5: unit-model segments, within the budget's counted work; the safety
    # net only aborts (PlanningTimeout), it never chooses between plans.
    with clock.safety_net(limit), allowance(search.steps, 'the search'):
        pieces, reason, final = _plan_unit(unit_start, unit_goal, mode, length, search,
                                           int(max_charts), bool(allow_fold), bool(route))
        # Step 5c (gentle mode): a plan in the charts of high effort against the
        # straightening route (:func:`_compare_with_route`).
        if mode == 'gentle' and route and n > 0 and not final:
            pieces, reason = _compare_with_route(
                pieces, reason, unit_start, unit_goal, length, search, bool(allow_fold),
                (total, speed, yaw), bool(time_warp))
        steps = steps_spent()

    # Step 6: time scaling (:func:`.timing.time_scaling`), with a warp per segment or none.
    durations, effort, warps = _time_scaling(pieces, length, total, speed, yaw,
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
    angle_error = float(np.max(np.abs(_wrap(end[2:] - zg[2:]))))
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


# Keep PatternError importable from here for callers that catch planner errors by name.
_ = PatternError
