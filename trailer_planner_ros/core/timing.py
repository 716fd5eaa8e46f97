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
from .segment import unit_commands_many, unit_summaries, warped_efforts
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

    Without ``warp`` every segment keeps the pace of its polynomial controls (the warps
    are None). Without ``total``, each segment gets the shortest duration within the
    limits; with it, ``total`` is shared in proportion to those needs, and
    UnreachableError is raised when that breaks a given limit.

    With ``warp``, see :func:`_warped_scaling`.
    """
    summaries = unit_summaries([(piece.chart, piece.trajectory) for piece in pieces],
                               hitch_length, known=[piece.summary for piece in pieces])
    for piece, summary in zip(pieces, summaries):
        piece.summary = summary
    if warp:
        return _warped_scaling(pieces, summaries, hitch_length, total, speed, yaw)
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

    def fitted(weight: Weight) -> list[WarpFit | None]:
        fits = fit_warps(evaluate, len(items), weight)
        return [None if (fit.seen_v1 < (1.0 - WARP_TOLERANCE) * p1
                         or fit.seen_v2 < (1.0 - WARP_TOLERANCE) * p2) else fit
                for fit, (p1, p2, _) in zip(fits, summaries)]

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
            return _warped_effort(pieces, fits, summaries, durations, hitch_length)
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
    return _warped_effort(pieces, fits, summaries, durations, hitch_length)


def _warped_effort(pieces: list[Piece], fits: list[WarpFit | None],
                   summaries: list[tuple[float, float, float]], durations: list[float],
                   hitch_length: float) -> tuple[list[float], float, list[TimeWarp | None]]:
    """Return the durations, the effort on the accurate rule and the warps of a timing.

    The warped segments' unit efforts by :func:`.segment.warped_efforts` (the fits'
    Simpson values choose the durations only); the others' from their summaries.
    """
    unit = [summary[2] for summary in summaries]
    warped = [k for k, fit in enumerate(fits) if fit is not None]
    values = warped_efforts([(pieces[k].chart, pieces[k].trajectory,
                              fits[k].warp) for k in warped],  # type: ignore[union-attr]
                            hitch_length)
    for k, value in zip(warped, values):
        unit[k] = value
    return (durations, sum(e / d for e, d in zip(unit, durations)),
            [fit.warp if fit else None for fit in fits])
