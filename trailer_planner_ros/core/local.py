"""Local moves next to the singular locus: one gentle segment in the best-oriented frame.

A local move starts on a singular pattern (a hitch at ±π/2) and ends a few tenths away
in every coordinate, in the same chart. The gentle optimiser (:mod:`.gentle`) plans it
in one segment, but its effort depends strongly on the frame the move is written in:
the n-trailer is invariant under rotations of the plane (ξ ↦ R_α ξ, θ_i ↦ θ_i + α, the
commands unchanged), while the Kumpera–Ruiz coordinates are not — x3 = tan θ0 (or
cot θ0) and every coordinate built on it change with α. A rotation that brings a body's
mean heading to 0 writes the move in coordinates centred between start and goal, where
the KR coordinates of start and goal are small and the optimiser's landscape is mild
(the paper's homogeneity: the same displacement is "smaller" in the dilated sense when
the base point lies between its ends rather than at one of them).

:func:`plan_local` tries a fixed, short list of frames (the plain one, then each body's
mean heading brought to 0), plans one gentle segment in each, checks it as the planner
checks a segment (margin, closed-loop gain), and keeps the one of least effort at
1 s (least-effort time warp, :func:`.timing.time_scaling`). The work is counted: at
most :data:`LOCAL_FRAMES` frames, each with a bounded gentle search; the caller's
``check`` is called once per frame (its safety net may raise there); no clock is read.

Its pieces live in the rotated unit frame (:func:`rotate`): a plan built from them
drives the rotated start to the rotated goal, with the same commands as the original
move (the system is equivariant). :func:`rotate` maps configurations both ways, and a
:class:`TurnedSegment` executes such a piece in the original frame.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from .chart import Chart
from .chart_choice import select_chart
from .checks import check_gain, check_margin
from .distance import configuration_error
from .errors import ConfigurationError, TrailerPlannerError, UnreachableError
from .gentle import gentle_controls
from .plan import Plan
from .quadrature import kr_trajectory
from .segment import Segment
from .settings import SETTINGS, PlannerSettings
from .timing import Piece, time_scaling

__all__ = ['LocalPlan', 'LOCAL_FRAMES', 'LOCAL_MAX_ITERATIONS', 'TurnedSegment',
           'is_local_case', 'local_frames', 'plan_local', 'rotate']

#: Most frames :func:`plan_local` plans in (the plain one first, then each body's mean
#: heading brought to 0, from the last trailer to the car).
LOCAL_FRAMES = 7
#: Bound on the gentle search's Levenberg–Marquardt steps in each frame
#: (:func:`.gentle.gentle_controls` ``max_iterations``).
LOCAL_MAX_ITERATIONS = 150
#: Generic seeds of each frame's gentle search (None: :mod:`.gentle`'s default).
LOCAL_GENERIC_SEEDS: int | None = None
#: Frames closer than this (rad) to one already listed are not planned again.
_SAME_FRAME = 1e-3
#: Largest |coordinate difference| of a local move (m on the unit model, rad), and the
#: largest distance (rad) of a joint from ±π/2 that counts as on the locus.
LOCAL_SPAN = 0.5
_ON_LOCUS = 1e-9

Check = Callable[[str], None]


@dataclass(frozen=True, eq=False)
class LocalPlan:
    """The outcome of :func:`plan_local`.

    Attributes
    ----------
    pieces : list of Piece
        One piece, planned in the frame rotated by ``rotation`` (unit model).
    rotation : float
        α (rad): the pieces steer ``rotate(za, α)`` to ``rotate(zb, α)``.
    effort : float
        Effort ∫ (v1² + v2²) dt of the pieces at a duration of 1 s, least-effort pace.
    tried : tuple of (float, str)
        Every frame planned, in order, with its effort at 1 s or why it failed.
    """

    pieces: list
    rotation: float
    effort: float
    tried: tuple

    def as_plan(self, za: np.ndarray, zb: np.ndarray) -> Plan:
        """Return the pieces as a :class:`.plan.Plan` in their own (rotated) frame.

        Unit model, T = 1 s at the least-effort pace; ``za``, ``zb`` are the unrotated
        start and goal (unit model, shape (n + 3,)). For benchmarks and tests: the
        plan's start and goal are ``rotate(za, rotation)`` and ``rotate(zb, rotation)``.
        """
        a, b = rotate(za, self.rotation), rotate(zb, self.rotation)
        durations, effort, warps = time_scaling(self.pieces, 1.0, 1.0, None, None, warp=True)
        segments, t = [], 0.0
        for piece, duration, warp in zip(self.pieces, durations, warps):
            segments.append(Segment(piece.chart, piece.trajectory, t, duration, 1.0,
                                    piece.reason, piece.method, (0.0, 0.0), warp))
            t += duration
        end = segments[-1].configuration(np.array(t))
        error = configuration_error(end, b)
        return Plan(a.size - 3, 'gentle', 1.0, a, b, tuple(segments), (), effort,
                    min(piece.margin for piece in self.pieces), error, 0.0, 0.0, 'local',
                    max(piece.gain for piece in self.pieces))


def rotate(zeta: np.ndarray, angle: float) -> np.ndarray:
    """Return configurations turned by ``angle`` about the origin of the plane.

    ξ ↦ R_α ξ and every heading θ_i ↦ θ_i + α; ``rotate(rotate(ζ, α), −α) = ζ``.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (..., n + 3)
    angle : float
        α in rad.

    Returns
    -------
    numpy.ndarray, shape (..., n + 3)
    """
    z = np.array(zeta, dtype=float, copy=True)
    c, s = math.cos(angle), math.sin(angle)
    x, y = z[..., 0].copy(), z[..., 1].copy()
    z[..., 0] = c * x - s * y
    z[..., 1] = s * x + c * y
    z[..., 2:] += angle
    return z


@dataclass(frozen=True, eq=False)
class TurnedSegment(Segment):
    """A segment planned in a frame turned by ``rotation`` (:func:`rotate`), run unturned.

    Its chart and path are those of the turned unit frame; :meth:`to_physical` turns
    their configurations back by −α before the scaling by L and the origin, and
    :meth:`to_unit` does the inverse. The commands are those of the turned frame (the
    n-trailer's equations commute with rotations), so every other method of
    :class:`.segment.Segment` applies unchanged.

    Attributes
    ----------
    rotation : float
        α (rad): the segment's unit frame is the planner's turned by α.
    """

    rotation: float = 0.0

    def to_physical(self, zeta_unit: np.ndarray) -> np.ndarray:
        """Convert turned unit-model configurations to physical ones."""
        return super().to_physical(rotate(zeta_unit, -self.rotation))

    def to_unit(self, zeta: np.ndarray) -> np.ndarray:
        """Convert physical configurations to the turned unit model."""
        return rotate(super().to_unit(zeta), self.rotation)


def is_local_case(za: np.ndarray, zb: np.ndarray) -> bool:
    """Whether a unit-model move is local: a joint of ``za`` on the locus, a short span.

    Some hitch θ_i − θ_{i−1} of the start is ±π/2 (to 1e-9 rad) and every coordinate
    differs by at most :data:`LOCAL_SPAN` (angles mod 2π).
    """
    za = np.asarray(za, dtype=float)
    zb = np.asarray(zb, dtype=float)
    if za.shape != zb.shape or za.size < 4:
        return False
    hitch = np.diff(za[2:])
    on = np.abs(np.abs((hitch + math.pi) % (2 * math.pi) - math.pi) - math.pi / 2) <= _ON_LOCUS
    delta = zb - za
    delta[2:] = (delta[2:] + math.pi) % (2 * math.pi) - math.pi
    return bool(np.any(on) and np.max(np.abs(delta)) <= LOCAL_SPAN)


def local_frames(za: np.ndarray, zb: np.ndarray, count: int = LOCAL_FRAMES) -> list[float]:
    """Return the rotations to try, in order: 0, then −(mean heading of body k), k = 0..n.

    The mean of θ_k at start and goal (on the circle); duplicates within 1e-3 rad of a
    listed one are dropped; at most ``count``.
    """
    out = [0.0]
    n = za.size - 3
    for k in range(n + 1):
        mean = math.atan2(math.sin(za[2 + k]) + math.sin(zb[2 + k]),
                          math.cos(za[2 + k]) + math.cos(zb[2 + k]))
        angle = -mean
        if all(abs((angle - other + math.pi) % (2 * math.pi) - math.pi) > _SAME_FRAME
               for other in out):
            out.append(angle)
    return out[:max(1, int(count))]


def plan_local(za: np.ndarray, zb: np.ndarray, hitch_length: float = 1.0,
               check: Check | None = None, frames: int = LOCAL_FRAMES,
               max_iterations: int = LOCAL_MAX_ITERATIONS,
               generic_seeds: int | None = LOCAL_GENERIC_SEEDS,
               settings: PlannerSettings = SETTINGS) -> LocalPlan | None:
    """Plan a local move in one gentle segment, in the frame where it costs least.

    Parameters
    ----------
    za, zb : numpy.ndarray, shape (n + 3,)
        Unit-model start and goal (positions relative to the start, divided by L).
    hitch_length : float
        L (weights v2 in the effort).
    check : callable, optional
        Called with a stage name before each frame is planned (the caller's safety net).
    frames : int
        Most frames planned (:func:`local_frames`).
    max_iterations : int
        Bound on each frame's gentle search.
    generic_seeds : int, optional
        Generic seeds of each frame's gentle search (None: the gentle module's default).
    settings : PlannerSettings
        The planner's tuned constants (the checks' margin, samples and gain bound, the
        chart selection's evaluations).

    Returns
    -------
    LocalPlan or None
        None when no frame has a chart with start and goal, or no segment passes the
        checks in any.

    Raises
    ------
    ConfigurationError
        Malformed configurations.
    """
    za = np.asarray(za, dtype=float)
    zb = np.asarray(zb, dtype=float)
    if za.shape != zb.shape or za.ndim != 1 or za.size < 3 \
            or not (np.all(np.isfinite(za)) and np.all(np.isfinite(zb))):
        raise ConfigurationError('plan_local needs two finite configurations of one size')
    best: LocalPlan | None = None
    tried: list[tuple[float, str]] = []
    for angle in local_frames(za, zb, frames):
        if check is not None:
            check('local frame')
        a, b = rotate(za, angle), rotate(zb, angle)
        try:
            piece = _frame_piece(a, b, hitch_length, max_iterations, generic_seeds,
                                 settings)
            effort = time_scaling([piece], hitch_length, 1.0, None, None, warp=True)[1]
        except (TrailerPlannerError, np.linalg.LinAlgError) as exc:
            tried.append((angle, f'failed: {exc}'))
            continue
        tried.append((angle, f'effort {effort:.6g}'))
        if best is None or effort < best.effort:
            best = LocalPlan([piece], angle, effort, ())
    if best is None:
        return None
    return LocalPlan(best.pieces, best.rotation, best.effort, tuple(tried))


def _frame_piece(a: np.ndarray, b: np.ndarray, hitch_length: float, max_iterations: int,
                 generic_seeds: int | None, settings: PlannerSettings) -> Piece:
    """Return the checked gentle piece from a to b in their common chart (one frame).

    Raises a TrailerPlannerError (or LinAlgError) when there is no common chart, the
    gentle search finds nothing, or the path fails a check.
    """
    chart: Chart | None = select_chart(a, b, evaluations=settings.select_evaluations)
    if chart is None:
        raise UnreachableError('no chart holds start and goal in this frame')
    p, q = chart.phi(a), chart.phi(b)
    result = gentle_controls(chart, p, q, [], hitch_length=hitch_length,
                             max_iterations=max_iterations, generic_seeds=generic_seeds)
    if result is None:
        raise UnreachableError(f'no gentle plan in chart {chart.pattern}')
    trajectory = kr_trajectory(chart.pattern.singular, p, result.controls)
    floor = min(settings.accept_margin, 0.5 * float(np.min(chart.margins(np.stack([a, b])))))
    margin = check_margin(chart, trajectory, floor, settings.check_samples)
    gain = check_gain(chart, trajectory, bound=settings.max_closed_loop_gain)
    return Piece(chart, trajectory, 'local move in one chart', 'gentle', gain, margin)
