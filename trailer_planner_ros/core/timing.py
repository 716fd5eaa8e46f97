"""Time scaling of a plan's unit-model segments (step 6 of :func:`.planner.plan`).

The n-trailer is driftless, so a segment's path, planned on s ∈ [0, 1], can be driven at
any pace and still ends where planned. This module chooses the pace: either the
polynomial controls' own (commands divided by the segment's duration, as in the paper)
or a time warp per segment (:mod:`.warp`), and shares a given duration between the
segments or takes the shortest within the velocity limits.
"""

from __future__ import annotations

import math

import numpy as np

from .chart import Chart
from .errors import UnreachableError
from .quadrature import KRTrajectory
from .segment import gauss_nodes, unit_commands_many, unit_summaries, warped_efforts
from .warp import (WARP_TOLERANCE, TimeWarp, WarpFit, Weight, euclidean_weight, fit_warps,
                   limit_weight)

__all__ = ['Piece', 'WARP_LIMIT_MARGIN', 'time_scaling']


class Piece:
    """A unit-model segment before time scaling, with what its checks measured."""

    def __init__(self, chart: Chart, trajectory: KRTrajectory, reason: str,
                 method: str, gain: float, margin: float) -> None:
        self.chart = chart
        self.trajectory = trajectory
        self.reason = reason
        self.method = method
        self.gain = gain  # its closed-loop gain (sensitivity.closed_loop_gain)
        self.margin = margin  # Segment.min_margin()[0] (it does not depend on time scaling)
        # unit_summaries(...) of this piece (peaks, effort), when a ranking needed it
        self.summary: tuple[float, float, float] | None = None
        # α (rad): the piece was planned in the unit frame turned by α (:mod:`.local`)
        self.rotation = 0.0


#: Relative margin by which a warped segment timed by the velocity limits is longer than
#: the duration at which its commands reach a limit on the fit's points (between those
#: points the warped commands may rise a little above their level, see :mod:`.warp`).
WARP_LIMIT_MARGIN = 1e-3


def time_scaling(pieces: list[Piece], hitch_length: float, total: float | None,
                 speed: float | None, yaw: float | None, warp: bool = False
                 ) -> tuple[list[float], float, list[TimeWarp | None]]:
    """Return a candidate plan's segment durations (s), its effort and its time warps.

    The effort is ∫(v1² + v2²) dt. From each segment's peak commands on the unit model
    (step 6 of :func:`plan`). The peaks and the efforts of all segments are evaluated
    together (one compiled pass per chart pattern and round: a route plan has tens of
    segments), except those already known from a ranking of candidates; every piece
    keeps its summary.

    Without ``warp`` a single segment keeps the pace of its polynomial controls (its
    warp is None). Without ``total``, each segment gets the shortest duration within the
    limits; with it, ``total`` is shared in proportion to those needs, and
    UnreachableError is raised when that breaks a given limit. Several segments without
    ``warp`` keep that pace between ramps from and to rest (:func:`_ramped_scaling`).

    With ``warp``, see :func:`_warped_scaling`.

    In a plan of several segments every segment's warp starts and ends at rest
    (:meth:`.warp.TimeWarp.ramped`): the commands are continuous across the junctions,
    0 on both sides.
    """
    summaries = unit_summaries([(piece.chart, piece.trajectory) for piece in pieces],
                               hitch_length, known=[piece.summary for piece in pieces])
    for piece, summary in zip(pieces, summaries):
        piece.summary = summary
    if warp:
        return _warped_scaling(pieces, summaries, hitch_length, total, speed, yaw)
    if len(pieces) > 1:
        return _ramped_scaling(pieces, summaries, hitch_length, total, speed, yaw)
    peaks = [(v1, v2) for v1, v2, _ in summaries]
    need = [max(v1 / (yaw or 1.0), v2 / (speed or 1.0)) for v1, v2 in peaks]
    need = [max(value, 1e-12) for value in need]
    if total is None:
        durations = need
    else:
        durations = [total * value / sum(need) for value in need]
        if speed is not None or yaw is not None:
            shortest = sum(need) if speed is not None and yaw is not None else None
            over = [(v1 / d, v2 / d) for (v1, v2), d in zip(peaks, durations)]
            if _too_fast(over, speed, yaw):
                hint = f'; it needs at least {shortest:.6g} s' if shortest else ''
                raise UnreachableError(f'duration {total:g} s is too short for the velocity '
                                       f'limits{hint}')
    effort = sum(unit / d for (_, _, unit), d in zip(summaries, durations))
    return durations, effort, [None] * len(pieces)


def _too_fast(commands: list[tuple[float, float]], speed: float | None,
              yaw: float | None) -> bool:
    """Whether a pair of peak commands (|v1|, |v2|) breaks a given limit."""
    return any((yaw is not None and a > yaw * (1 + 1e-9))
               or (speed is not None and b > speed * (1 + 1e-9)) for a, b in commands)


def _warped_scaling(pieces: list[Piece], summaries: list[tuple[float, float, float]],
                    hitch_length: float, total: float | None, speed: float | None,
                    yaw: float | None) -> tuple[list[float], float, list[TimeWarp | None]]:
    """Time the pieces with warps (:mod:`.warp`): least effort, or fastest in the limits.

    1. With ``total``: every segment at constant speed along its path (the least effort
       of that path), and ``total`` shared in proportion to √(unit effort) of each (the
       least effort of the sum, Σ E_i / T_i with Σ T_i = T). Kept if within the given
       limits.
    2. Otherwise (no ``total``, or 1 breaks a limit): every segment at the pace where one
       limit or the other is reached everywhere, each as short as that allows (times
       1 + :data:`WARP_LIMIT_MARGIN`); with ``total`` stretched in proportion to it, and
       UnreachableError when ``total`` is shorter than their sum.

    A fit that missed a narrow peak of a segment's commands (its points never came
    within :data:`.warp.WARP_TOLERANCE` of the peak in the summary) leaves that segment
    at the pace of its polynomial controls.
    """
    items = [(piece.chart, piece.trajectory) for piece in pieces]

    def evaluate(indices: list[int], grids: list[np.ndarray]
                 ) -> list[tuple[np.ndarray, np.ndarray]]:
        values = unit_commands_many([items[i] for i in indices], grids)
        return [(v1, hitch_length * v2) for v1, v2 in values]

    ramps = len(pieces) > 1

    def fitted(weight: Weight) -> list[WarpFit | None]:
        fits = fit_warps(evaluate, len(items), weight)
        kept = [None if (fit.seen_v1 < (1.0 - WARP_TOLERANCE) * p1
                         or fit.seen_v2 < (1.0 - WARP_TOLERANCE) * p2) else fit
                for fit, (p1, p2, _) in zip(fits, summaries)]
        if not ramps:
            return kept
        return [_ramped_fit(fit, items[k], hitch_length, weight) if fit
                else _ramped_identity(items[k], summaries[k], hitch_length, weight)
                for k, fit in enumerate(kept)]

    limited = speed is not None or yaw is not None
    if total is not None:
        # Step 1: least effort. Unit efforts E_i and peaks (unit time) of each segment.
        fits = fitted(euclidean_weight)
        unit = [fit.effort if fit else summary[2] for fit, summary in zip(fits, summaries)]
        roots = [math.sqrt(max(value, 1e-300)) for value in unit]
        durations = [total * root / sum(roots) for root in roots]
        # (the fits' peaks are on their points: between them the warped commands may
        # rise by up to WARP_LIMIT_MARGIN, as in step 2)
        peaks = [(fit.peak_v1 * (1.0 + WARP_LIMIT_MARGIN), fit.peak_v2 * (1.0 + WARP_LIMIT_MARGIN))
                 if fit else summary[:2] for fit, summary in zip(fits, summaries)]
        if not (limited and _too_fast([(a / d, b / d) for (a, b), d
                                       in zip(peaks, durations)], speed, yaw)):
            return _warped_effort(pieces, fits, summaries, durations, hitch_length, ramps)
    # Step 2: fastest within the limits, stretched to ``total`` if given.
    weight = limit_weight(speed, yaw)
    fits = fitted(weight)
    need = [fit.level * (1.0 + WARP_LIMIT_MARGIN) if fit
            else float(weight(np.array(summary[0]), np.array(summary[1])))
            for fit, summary in zip(fits, summaries)]
    need = [max(value, 1e-12) for value in need]
    durations = need
    if total is not None:
        if sum(need) > total * (1.0 + 1e-12):
            raise UnreachableError(f'duration {total:g} s is too short for the velocity '
                                   f'limits; it needs at least {sum(need):.6g} s')
        durations = [total * value / sum(need) for value in need]
    return _warped_effort(pieces, fits, summaries, durations, hitch_length, ramps)


def _warped_effort(pieces: list[Piece], fits: list[WarpFit | None],
                   summaries: list[tuple[float, float, float]], durations: list[float],
                   hitch_length: float, ramped: bool = False
                   ) -> tuple[list[float], float, list[TimeWarp | None]]:
    """Return the durations, the effort on the accurate rule and the warps of a timing.

    The warped segments' unit efforts by :func:`.segment.warped_efforts` (the fits'
    Simpson values choose the durations only); the others' from their summaries.
    ``ramped``: the fits are those of :func:`_ramped_fit` and :func:`_ramped_identity`,
    whose efforts are already on the accurate rule.
    """
    if ramped:
        return (durations, sum(fit.effort / d for fit, d in zip(fits, durations)
                               if fit is not None),
                [fit.warp if fit else None for fit in fits])
    unit = [summary[2] for summary in summaries]
    warped = [k for k, fit in enumerate(fits) if fit is not None]
    values = warped_efforts([(pieces[k].chart, pieces[k].trajectory,
                              fits[k].warp) for k in warped],  # type: ignore[union-attr]
                            hitch_length)
    for k, value in zip(warped, values):
        unit[k] = value
    return (durations, sum(e / d for e, d in zip(unit, durations)),
            [fit.warp if fit else None for fit in fits])


#: Composite Gauss–Legendre rule of each ramp of a ramped warp (:func:`_ramped_fit`,
#: :func:`_ramped_identity`): panels and nodes per panel. The commands of an un-warped
#: segment may peak at its ends, where a path starts close to a chart boundary.
_RAMP_PANELS, _RAMP_NODES = 8, 8


def _ramp_points(warp: TimeWarp) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return w(τ) and w'(τ) on the first and last knot intervals, and weights in τ.

    Also the quadrature weights in τ of the nodes (the points: both intervals' nodes of
    the composite rule, then their panels' ends).
    """
    ends = [(warp.tau[0], warp.tau[1]), (warp.tau[-2], warp.tau[-1])]
    gauss, quadrature = _composite(ends)
    edges = np.concatenate([np.linspace(a, b, _RAMP_PANELS + 1) for a, b in ends])
    tau = np.concatenate([gauss, edges])
    return warp(tau), warp.rate(tau), quadrature


def _composite(intervals: list[tuple[float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the ramps' composite rule on each interval, concatenated."""
    nodes, weights = gauss_nodes(_RAMP_NODES, _RAMP_PANELS)
    return (np.concatenate([a + (b - a) * nodes for a, b in intervals]),
            np.concatenate([(b - a) * weights for a, b in intervals]))


def _ramped_fit(fit: WarpFit, item: tuple[Chart, KRTrajectory], hitch_length: float,
                weight: Weight) -> WarpFit:
    """Return a fit with its warp ramped from and to rest (:meth:`.warp.TimeWarp.ramped`).

    Between the ramps the warped commands are the fit's times the speed-up D; on the
    ramps they are evaluated (Gauss nodes and points along each ramp) for the level and
    the peaks. The effort is on the accurate rule (:func:`.segment.warped_efforts`).
    """
    warp, factor = fit.warp.ramped()
    s, rate, _ = _ramp_points(warp)
    (v1, v2), = unit_commands_many([item], [s])
    v2 = hitch_length * v2
    level = max(fit.level * factor, float(np.max(weight(v1, v2) * rate)))
    peak_v1 = max(fit.peak_v1 * factor, float(np.max(np.abs(v1) * rate)))
    peak_v2 = max(fit.peak_v2 * factor, float(np.max(np.abs(v2) * rate)))
    effort, = warped_efforts([(item[0], item[1], warp)], hitch_length)
    return WarpFit(warp, level, effort, peak_v1, peak_v2, fit.seen_v1, fit.seen_v2)


def _ramped_identity(item: tuple[Chart, KRTrajectory], summary: tuple[float, float, float],
                     hitch_length: float, weight: Weight) -> WarpFit:
    """Return the fit of the polynomial controls' own pace between ramps from and to rest.

    The warp is the identity ramped (:meth:`.warp.TimeWarp.ramped`): pace D between the
    ramps, less on them, so the peaks and the level are at most D times the summary's.
    Its unit effort: D ∫_{sa}^{sb} g ds (g = ṽ1² + L² ṽ2²; the summary's ∫_0^1 g ds less
    the ramps' stretches of path) plus ∫ g(w) w'² dτ over the ramps, both stretches by
    Gauss–Legendre.
    """
    identity = TimeWarp(np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.array([1.0, 1.0]))
    warp, factor = identity.ramped()
    s, rate, quadrature = _ramp_points(warp)
    stretches, stretch_weights = _composite([(0.0, float(warp.s[1])),
                                             (float(warp.s[-2]), 1.0)])
    (v1, v2), (w1, w2) = unit_commands_many([item, item], [s, stretches])
    g = v1 ** 2 + (hitch_length * v2) ** 2
    count = quadrature.size
    ramps = float(np.sum(quadrature * g[:count] * rate[:count] ** 2))
    middle = summary[2] - float(np.sum(stretch_weights * (w1 ** 2 + (hitch_length * w2) ** 2)))
    peak_v1, peak_v2 = summary[0] * factor, summary[1] * factor
    level = float(weight(np.array(peak_v1), np.array(peak_v2)))
    return WarpFit(warp, level, factor * middle + ramps, peak_v1, peak_v2, summary[0],
                   summary[1])


def _ramped_scaling(pieces: list[Piece], summaries: list[tuple[float, float, float]],
                    hitch_length: float, total: float | None, speed: float | None,
                    yaw: float | None) -> tuple[list[float], float, list[TimeWarp | None]]:
    """Time several segments at their polynomial controls' pace, ramped from and to rest.

    As the un-warped timing of :func:`time_scaling` (durations from the peak commands),
    with each segment's peaks those of :func:`_ramped_identity` (at most D times the
    un-warped ones) and its effort that of the ramped pace.
    """
    weight = limit_weight(speed or 1.0, yaw or 1.0)
    fits = [_ramped_identity((piece.chart, piece.trajectory), summary, hitch_length, weight)
            for piece, summary in zip(pieces, summaries)]
    peaks = [(fit.peak_v1, fit.peak_v2) for fit in fits]
    need = [max(max(v1 / (yaw or 1.0), v2 / (speed or 1.0)), 1e-12) for v1, v2 in peaks]
    if total is None:
        durations = need
    else:
        durations = [total * value / sum(need) for value in need]
        if (speed is not None or yaw is not None) and _too_fast(
                [(v1 / d, v2 / d) for (v1, v2), d in zip(peaks, durations)], speed, yaw):
            shortest = sum(need) if speed is not None and yaw is not None else None
            hint = f'; it needs at least {shortest:.6g} s' if shortest else ''
            raise UnreachableError(f'duration {total:g} s is too short for the velocity '
                                   f'limits{hint}')
    effort = sum(fit.effort / d for fit, d in zip(fits, durations))
    return durations, effort, [fit.warp for fit in fits]
