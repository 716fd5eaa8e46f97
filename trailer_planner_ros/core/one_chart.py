"""Steps 3 and 4 of the planner: segments inside one chart, and via or meeting points.

Inside one chart ψ is defined on all of ℝ^{n+3}, so every KR path maps back into the
chart. :func:`plan_in_chart` plans one segment from za to zb if it can
(:func:`accepted_segment`), else two through an intermediate KR point of the same chart:
fixed via points (:func:`via_points`) or, in the minimal mode, meeting points
(:func:`.solver.iter_meeting_points`).
"""

from __future__ import annotations

import math
from typing import Iterator

import numpy as np

from . import clock
from .chart import Chart
from .checks import check_gain, check_margin, check_no_fold, end_floor, grid_quality
from .errors import ConfigurationError, UnreachableError
from .failures import Failure, SearchFailure, failure_of
from .gentle import gentle_controls
from .kumpera_ruiz import u2_coordinate
from .quadrature import KRTrajectory, PolynomialControls, kr_trajectory
from .search import SearchContext
from .segment import unit_summaries
from .solver import iter_meeting_points, minimal_structure, solve_minimal
from .timing import Piece

__all__ = ['accepted_segment', 'candidate_summaries', 'plan_in_chart', 'single_segment',
           'via_points']

Known = tuple[PolynomialControls, ...]


def single_segment(ctx: SearchContext, chart: Chart, p: np.ndarray, q: np.ndarray,
                   known: Known = ()) -> list[tuple[KRTrajectory, str]]:
    """List the candidate controls of one segment from p to q in ``chart``.

    Minimal mode: every minimal solution whose commands are finite and whose path keeps
    ``ctx.settings.margin_floor`` on a grid (the caller ranks them by effort and checks
    them further). Gentle mode: the one least-effort exact plan. ``known`` are exact
    minimal controls from p to q found otherwise (a meeting point's half): candidates
    besides those of the minimal solve. Raises SearchFailure when there is none.
    """
    budget, settings = ctx.budget, ctx.settings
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
            finite, margin = grid_quality(chart, trajectory, settings.grid_samples,
                                          floor=settings.margin_floor)
        except (ConfigurationError, np.linalg.LinAlgError):
            continue  # the path overflows somewhere: not a usable candidate
        if finite and margin >= settings.margin_floor:
            candidates.append((trajectory, method))
    if ctx.mode == 'minimal':
        if minimal_error is not None:
            raise minimal_error
        if not candidates:
            raise SearchFailure(Failure(
                'grazing', f'every minimal solution in chart {chart.pattern} grazes the chart '
                f'boundary (margin < {settings.margin_floor:g})', chart=chart.pattern))
        return candidates
    try:
        result = gentle_controls(chart, p, q, [t.controls for t, _ in candidates],
                                 hitch_length=ctx.hitch_length,
                                 generic_seeds=budget.seeds(len(flags)))
    except (ConfigurationError, np.linalg.LinAlgError) as exc:
        cause = failure_of(exc)
        raise SearchFailure(Failure(
            'gentle-numerical', f'gentle plan in chart {chart.pattern} failed numerically: '
            f'{cause.text}', chart=chart.pattern, causes=(cause,))) from None
    if result is None:
        causes = () if minimal_error is None else (failure_of(minimal_error),)
        reason = causes[0].text if causes else 'no exact seed converged'
        raise SearchFailure(Failure(
            'gentle', f'gentle plan in chart {chart.pattern} failed: {reason}',
            chart=chart.pattern, causes=causes))
    return [(kr_trajectory(flags, p, result.controls), 'gentle')]


def accepted_segment(ctx: SearchContext, chart: Chart, p: np.ndarray, q: np.ndarray,
                     za: np.ndarray, floor: float, known: Known = ()) -> Piece:
    """Return the best candidate segment from p to q that passes every check.

    The checks, cheapest first: no fold (unless allowed), the refined margin ≥
    ``floor``, the closed-loop gain ≤ ``ctx.settings.max_closed_loop_gain``. When there
    are several candidates (a quadratic's two roots, several Newton seeds) the
    documented rule keeps the one of least effort among those that pass: the
    candidates are ranked by effort (adaptive rule to 1e-8 relative,
    :func:`candidate_summaries`, kept with the peaks for the plan's summary; a grid
    estimate ranks them wrongly too often, docs/tuning.md) and checked in that order
    until one passes. Raises SearchFailure with the first candidate's failure when none
    passes. ``known``: see :func:`single_segment`.
    """
    settings = ctx.settings
    candidates = single_segment(ctx, chart, p, q, known)
    # Several candidates: rank them by effort first, so that the checks below stop at
    # the first (least-effort) candidate that passes them all; that candidate is the
    # least-effort one among those that pass, as if every candidate were checked.
    # Candidates whose effort cannot be computed come last, in their original order.
    summaries: list = [None] * len(candidates)
    efforts = [math.nan] * len(candidates)
    if len(candidates) > 1:
        summaries = candidate_summaries(chart, candidates, ctx.hitch_length)
        efforts = [summary[2] for summary in summaries]
    ranked = sorted((k for k in range(len(candidates)) if np.isfinite(efforts[k])),
                    key=lambda k: efforts[k])
    order = ranked + [k for k in range(len(candidates)) if k not in ranked]
    failures: dict[int, Failure] = {}
    for k in order:
        trajectory, method = candidates[k]
        try:
            if not ctx.allow_fold:
                check_no_fold(chart, trajectory, za, settings.check_samples)
            margin = check_margin(chart, trajectory, floor, settings.check_samples)
            gain = check_gain(chart, trajectory, bound=settings.max_closed_loop_gain)
        except UnreachableError as exc:
            failures[k] = failure_of(exc)
            continue
        piece = Piece(chart, trajectory, '', method, gain, margin)
        if summaries[k] is not None and all(math.isfinite(v) for v in summaries[k]):
            piece.summary = summaries[k]
        return piece
    raise SearchFailure(failures[min(failures)])  # the first candidate's failure


def candidate_summaries(chart: Chart, candidates: list[tuple[KRTrajectory, str]],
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


def via_points(flags: tuple[bool, ...], p: np.ndarray, q: np.ndarray) -> list[np.ndarray]:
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


def plan_in_chart(ctx: SearchContext, chart: Chart, za: np.ndarray, zb: np.ndarray
                  ) -> list[Piece]:
    """Plan the segments from za to zb inside one chart: one if possible, else via points.

    The inputs are already validated, so a :class:`.errors.ConfigurationError` raised
    inside (a KR path that overflows to a non-finite configuration) means this chart
    failed. Raises SearchFailure.
    """
    try:
        return _segments_in_chart(ctx, chart, za, zb)
    except (ConfigurationError, np.linalg.LinAlgError) as exc:
        cause = failure_of(exc)
        raise SearchFailure(Failure(
            'in-chart-numerical', f'planning in chart {chart.pattern} failed numerically: '
            f'{cause.text}', chart=chart.pattern, causes=(cause,))) from None


def _segments_in_chart(ctx: SearchContext, chart: Chart, za: np.ndarray, zb: np.ndarray
                       ) -> list[Piece]:
    """Plan one segment from za to zb in ``chart``, else two split at a via or meeting point.

    Numerical errors (an overflowing path, a singular matrix) propagate to
    :func:`plan_in_chart`, which makes them this chart's failure.
    """
    budget = ctx.budget
    p, q = chart.phi(za), chart.phi(zb)
    floor = end_floor(chart, za, zb, ctx.settings.accept_margin)
    try:
        piece = accepted_segment(ctx, chart, p, q, za, floor)
        piece.reason = 'single segment'
        return [piece]
    except UnreachableError as exc:
        why = failure_of(exc)
    flags = chart.pattern.singular
    # Two kinds of split, each half checked like any segment:
    # * fixed via points (:func:`via_points`), tried in a fixed order;
    # * in minimal mode, meeting points (:func:`.solver.iter_meeting_points`): two minimal
    #   segments, exact by construction (solved to a tenth of the tolerance, then
    #   checked), that reach what one segment cannot (the abnormal case, a negative
    #   discriminant, a system without real solutions).
    # The gentle mode makes its own seeds exact and uses the fixed via points. The
    # minimal mode tries them first where its solve is a closed form (cheap), then
    # meeting points; where its solve is numerical it uses meeting points only: the
    # halves at fixed via points rarely have real solutions, and each failure costs a
    # full Newton search (docs/tuning.md).
    minimal = ctx.mode == 'minimal'
    numerical = minimal_structure(flags).method == 'newton'
    use_via = not minimal or not numerical

    def splits() -> Iterator[tuple[str, np.ndarray, Known, Known]]:
        # Lazily: the meeting points are only searched once the via points failed.
        if use_via:
            for w in via_points(flags, p, q)[:budget.via_points]:
                yield 'via', w, (), ()
        if minimal:
            for meeting in iter_meeting_points(flags, p, q, count=budget.meeting_points,
                                               attempts=budget.meeting_attempts,
                                               max_iterations=budget.meeting_iterations):
                yield 'meeting', meeting.point, (meeting.first,), (meeting.second,)

    halves: list[Failure] = []  # why each tried split failed
    tried = {'via': 0, 'meeting': 0}
    for kind, w, known_first, known_second in splits():
        clock.check(f'the via and meeting points in chart {chart.pattern}')
        tried[kind] += 1
        try:
            first = accepted_segment(ctx, chart, p, w, za, floor, known_first)
            second = accepted_segment(ctx, chart, w, q, za, floor, known_second)
        except UnreachableError as exc:
            halves.append(failure_of(exc))
            continue
        label = 'via point' if kind == 'via' else 'meeting point'
        first.reason = second.reason = (f'{label} in chart {chart.pattern} because one '
                                        f'segment fails: {why.text}')
        return [first, second]
    counts = [f'{tried["via"]} via points' if use_via else
              'no via points (numerical minimal solve)']
    if minimal:
        counts.append(f'{tried["meeting"]} meeting points')
    summary = ' and '.join(counts) + ' tried'
    if halves:
        summary += f', the first failing because {halves[0].text}'
    raise SearchFailure(Failure(
        'in-chart', f'{why.text} ({summary})', chart=chart.pattern,
        where=f'no single segment or via point reaches the goal in chart {chart.pattern}: ',
        params=(use_via, minimal, bool(halves)), causes=(why,) + tuple(halves[:1])))
