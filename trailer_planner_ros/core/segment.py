"""One polynomial segment of a plan: a chart, KR controls and its place in time.

A segment is planned on the paper's unit-hitch model over normalised time s ∈ [0, 1]
(§4: u1 polynomial, u2 polynomial, x(s) by quadratures); it executes over physical
time t ∈ [t_start, t_start + duration] with s = (t − t_start) / duration, or with
s = w((t − t_start) / duration) for a time warp w (:mod:`.warp`). The system is
driftless, so a plan on [0, 1] executes on [0, T] with the commands divided by T (and
multiplied by w'); a hitch length L scales positions and the speed by L (see
:mod:`.model`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import functools
import math
from typing import Generator, Sequence

import numpy as np
from numpy.typing import ArrayLike
from numpy.polynomial import legendre

from .chart import Chart, psi_feedback_many
from .errors import ConfigurationError, PlanningError
from .quadrature import KRTrajectory, kr_trajectory
from .solver import TOLERANCE, project_to_endpoint
from .warp import TimeWarp

__all__ = ['Segment', 'adaptive_rule', 'adaptive_rules', 'first_round_points', 'gauss_nodes',
           'unit_commands', 'unit_effort', 'unit_commands_many', 'unit_summaries',
           'warped_efforts',
           'REANCHOR_ITERATIONS', 'REANCHOR_FALLBACK_TOLERANCE', 'REANCHOR_UNDAMPED_STEPS']

#: Most Gauss–Newton trial steps of :meth:`Segment.reanchored` (a small correction
#: converges in one or two; a straightening route's motion segment, u1 and u2 of degree
#: 16, may need more than 20 to reach the fallback tolerance; docs/tuning.md).
REANCHOR_ITERATIONS = 40
#: Relative end-point residual a re-anchored segment is held to when 1e-12 is below
#: the rounding of its end-point map: an error of this order at the segment's end, which
#: the next segment's re-anchoring corrects. 1e-9 lies just above where the damped steps
#: stall on the straightening route's motion segments (u1 and u2 of degree 16; evidence
#: in docs/tuning.md).
REANCHOR_FALLBACK_TOLERANCE = 1e-9
#: Plain Gauss–Newton steps of :meth:`Segment.reanchored`'s last two attempts (after both
#: damped ones failed): as for the route's motion pieces (:func:`.solver.project_to_endpoint`
#: ``undamped_steps``): where the damped steps stall along nearly singular directions,
#: plain steps converge quadratically (docs/tuning.md).
REANCHOR_UNDAMPED_STEPS = 12


@functools.lru_cache(maxsize=32)
def _legendre_rule(count: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss–Legendre nodes and weights on [−1, 1] (cached; the arrays are read-only)."""
    nodes, weights = legendre.leggauss(count)
    nodes.flags.writeable = False
    weights.flags.writeable = False
    return nodes, weights


def gauss_nodes(count: int, panels: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Return composite Gauss–Legendre nodes and weights on [0, 1].

    Parameters
    ----------
    count : int
        Nodes per panel.
    panels : int
        Number of equal panels (violent plans have sharp peaks: use many).

    Returns
    -------
    nodes, weights : numpy.ndarray, shape (count * panels,)
    """
    nodes, weights = _legendre_rule(count)
    left = np.arange(panels) / panels
    s = (left[:, None] + 0.5 * (nodes[None, :] + 1.0) / panels).reshape(-1)
    w = np.tile(0.5 * weights / panels, panels)
    return s, w


def _round_points(lefts: np.ndarray, widths: np.ndarray, nodes: int) -> np.ndarray:
    """Coarse (``nodes``) then fine (``2 * nodes``) Gauss points of the given panels."""
    coarse_x, _ = _legendre_rule(nodes)
    fine_x, _ = _legendre_rule(2 * nodes)
    half = 0.5 * widths[:, None]
    mids = lefts[:, None] + half
    return np.concatenate([(mids + half * coarse_x[None, :]).reshape(-1),
                           (mids + half * fine_x[None, :]).reshape(-1)])


def first_round_points(panels: int, nodes: int) -> np.ndarray:
    """Return the points :func:`adaptive_rule` evaluates first, shape (3 · panels · nodes,)."""
    edges = np.linspace(0.0, 1.0, panels + 1)
    return _round_points(edges[:-1], np.diff(edges), nodes)


def adaptive_rule(integrand, tolerance: float = 1e-8, panels: int = 16, nodes: int = 6,
                  max_rounds: int = 14, max_panels: int = 4096, split: int = 4,
                  first_values: np.ndarray | None = None
                  ) -> tuple[float, np.ndarray, np.ndarray]:
    """Adaptive composite Gauss–Legendre integration of a vectorized integrand on [0, 1].

    Each round evaluates every open panel with ``nodes`` and ``2 * nodes`` points and
    splits the panels whose two estimates differ by more than ``tolerance`` times the
    running total into ``split`` equal parts (four: the sharp peaks of violent plans
    are resolved in half the rounds of bisection, and a round's cost is mostly its
    fixed overhead); the loop is bounded by ``max_rounds`` and ``max_panels``.
    :func:`adaptive_rules` runs several such integrals in lockstep.

    Parameters
    ----------
    integrand : callable
        Maps an array of s values, shape (m,), to values, shape (m,).
    first_values : numpy.ndarray, optional
        The integrand at :func:`first_round_points` (``panels``, ``nodes``), evaluated
        elsewhere (several integrals at once); the first round then calls nothing.

    Returns
    -------
    value : float
        The integral.
    s, w : numpy.ndarray
        The final nodes and weights (the fine rule of every panel), usable as a
        quadrature rule adapted to this integrand.
    """
    return adaptive_rules(lambda _, grids: [integrand(grids[0])], 1, tolerance, panels, nodes,
                          max_rounds, max_panels, split,
                          None if first_values is None else [first_values])[0]


def adaptive_rules(integrands, count: int, tolerance: float = 1e-8, panels: int = 16,
                   nodes: int = 6, max_rounds: int = 14, max_panels: int = 4096,
                   split: int = 4, first_values: Sequence[np.ndarray | None] | None = None,
                   *, keep_rule: bool = True) -> list[tuple[float, np.ndarray, np.ndarray]]:
    """Run :func:`adaptive_rule` on ``count`` integrals in lockstep.

    ``integrands(indices, grids)`` maps the indices of the integrals still open and
    their point arrays to the list of their values; it is called once a round, so that
    one compiled pass serves every integral (a pass costs mostly its fixed overhead).
    ``first_values``: per integral, as in :func:`adaptive_rule`, or None. Each result
    equals :func:`adaptive_rule`'s for that integral alone; with ``keep_rule=False`` its
    nodes and weights are empty (a caller that needs the values only is spared
    gathering and sorting them).
    """
    firsts = list(first_values) if first_values is not None else [None] * count
    rules = [_adaptive_rounds(tolerance, panels, nodes, max_rounds, max_panels, split,
                              keep_rule)
             for _ in range(count)]
    results: list = [None] * count
    wanted = {k: next(rule) for k, rule in enumerate(rules)}
    given = {k: firsts[k] for k in wanted if firsts[k] is not None}
    while wanted:
        open_ = [k for k in wanted if k not in given]
        values = dict(given)
        if open_:
            values.update(zip(open_, integrands(open_, [wanted[k] for k in open_])))
        given = {}
        for k in list(wanted):
            try:
                wanted[k] = rules[k].send(np.asarray(values[k], dtype=float))
            except StopIteration as stop:
                results[k] = stop.value
                del wanted[k]
    return results


def _adaptive_rounds(tolerance: float, panels: int, nodes: int, max_rounds: int,
                     max_panels: int, split: int, keep_rule: bool = True
                     ) -> Generator[np.ndarray, np.ndarray, tuple[float, np.ndarray, np.ndarray]]:
    """Run :func:`adaptive_rule`'s rounds as a generator: yield points, receive values.

    The generator's return value is (value, s, w); s and w are empty unless
    ``keep_rule`` (the value is the same either way).
    """
    _, coarse_w = _legendre_rule(nodes)
    _, fine_w = _legendre_rule(2 * nodes)
    edges = np.linspace(0.0, 1.0, panels + 1)
    lefts, widths = edges[:-1], np.diff(edges)
    done_s: list[np.ndarray] = []
    done_w: list[np.ndarray] = []
    done_panels = 0
    total_done = 0.0
    for round_index in range(max_rounds):
        half = 0.5 * widths[:, None]
        points = _round_points(lefts, widths, nodes)
        xs_c, xs_f = points[:lefts.size * nodes], points[lefts.size * nodes:]
        values = yield points
        if values.shape != points.shape:
            raise ConfigurationError(f'first_values must have shape {points.shape}, '
                                     f'got {values.shape}')
        vc = values[:xs_c.size].reshape(-1, nodes)
        vf = values[xs_c.size:].reshape(-1, 2 * nodes)
        est_c = np.sum(vc * coarse_w[None, :], axis=1) * half[:, 0]
        est_f = np.sum(vf * fine_w[None, :], axis=1) * half[:, 0]
        if not np.all(np.isfinite(est_f)):
            weights = np.repeat(half[:, 0], 2 * nodes) * np.tile(fine_w, len(half))
            return float('inf'), xs_f, weights
        total = total_done + float(np.sum(est_f))
        bad = np.abs(est_f - est_c) > tolerance * max(abs(total), 1e-300) / max(1, len(est_f))
        open_panels = done_panels + len(est_f)
        last = round_index == max_rounds - 1 or open_panels + (split - 1) * np.count_nonzero(
            bad) > max_panels
        keep = ~bad | last
        done_panels += int(np.count_nonzero(keep))
        if keep_rule:
            done_s.append(xs_f.reshape(-1, 2 * nodes)[keep].reshape(-1))
            done_w.append((half[keep] * fine_w[None, :]).reshape(-1))
        total_done += float(np.sum(est_f[keep]))
        if not np.any(~keep):
            break
        part = widths[~keep] / split
        lefts = np.concatenate([lefts[~keep] + k * part for k in range(split)])
        widths = np.tile(part, split)
    if not keep_rule:
        return total_done, np.zeros(0), np.zeros(0)
    s = np.concatenate(done_s)
    w = np.concatenate(done_w)
    order = np.argsort(s)
    return total_done, s[order], w[order]


def _inverse_feedback(u1: np.ndarray, u2: np.ndarray, nu: np.ndarray, eta: np.ndarray,
                      mu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Invert u1 = ν v1 + η v2, u2 = μ v2 pointwise (inf or NaN on the boundary)."""
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        v2 = u2 / mu
        v1 = (u1 - eta * v2) / nu
    return v1, v2


def unit_commands(chart: Chart, trajectory: KRTrajectory, s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Evaluate configurations and unit-model car commands along a KR trajectory.

    Parameters
    ----------
    chart : Chart
    trajectory : KRTrajectory
    s : numpy.ndarray, shape (m,)
        Normalised times in [0, 1].

    Returns
    -------
    zeta : numpy.ndarray, shape (m, n + 3)
        ψ(x(s)) on the unit model.
    v1, v2 : numpy.ndarray, shape (m,)
        Inverse feedback v1 = ν̂ u1 + η̂ u2, v2 = μ̂ u2 (per unit normalised time).
    """
    x, u1, u2 = trajectory.state_and_controls(np.reshape(s, -1))
    zeta, nu, eta, mu, _ = chart.psi_feedback(x, margins=False)
    v1, v2 = _inverse_feedback(u1, u2, nu, eta, mu)
    shape = np.shape(s)
    return zeta.reshape(shape + (chart.dimension,)), v1.reshape(shape), v2.reshape(shape)


#: Panels and coarse nodes of the first round of :func:`unit_effort`'s rule. Eight-point
#: coarse and sixteen-point fine rules: on the paper's figures (both roots) as accurate
#: as six and twelve (1e-15 against a 1e-13 reference) in one round fewer, 1.15 times
#: faster.
EFFORT_PANELS, EFFORT_NODES = 32, 8
#: Gauss–Legendre nodes per knot interval of a warped segment's effort
#: (:func:`warped_efforts`).
WARPED_EFFORT_NODES = 4


def warped_efforts(items: Sequence[tuple[Chart, KRTrajectory, TimeWarp]],
                   hitch_length: float) -> list[float]:
    """Return the unit efforts of warped segments, evaluated together.

    ∫_0^1 (ṽ1² + L² ṽ2²)(w(τ)) w'(τ)² dτ for each (chart, trajectory, warp), by
    :data:`WARPED_EFFORT_NODES`-point Gauss–Legendre on each knot interval of the warp,
    where the integrand is smooth and nearly constant (:mod:`.warp`); one compiled pass
    per chart pattern.
    """
    nodes, weights = _legendre_rule(WARPED_EFFORT_NODES)
    grids, rates, quadrature = [], [], []
    for _, _, warp in items:
        left, width = warp.tau[:-1, None], np.diff(warp.tau)[:, None]
        tau = (left + 0.5 * width * (nodes[None, :] + 1.0)).reshape(-1)
        grids.append(warp(tau))
        rates.append(warp.rate(tau))
        quadrature.append((0.5 * width * weights[None, :]).reshape(-1))
    values = unit_commands_many([(chart, trajectory) for chart, trajectory, _ in items], grids)
    return [float(np.sum(w * (v1 ** 2 + (hitch_length * v2) ** 2) * rate ** 2))
            for (v1, v2), rate, w in zip(values, rates, quadrature)]


def unit_effort(chart: Chart, trajectory: KRTrajectory, hitch_length: float = 1.0,
                tolerance: float = 1e-8, first_values: np.ndarray | None = None) -> float:
    """Return ∫_0^1 (ṽ1² + L² ṽ2²) ds of a KR trajectory in a chart (adaptive quadrature).

    ``first_values``: the integrand at ``first_round_points(EFFORT_PANELS,
    EFFORT_NODES)`` when already evaluated (see :func:`adaptive_rule`).
    """
    def integrand(s: np.ndarray) -> np.ndarray:
        _, v1, v2 = unit_commands(chart, trajectory, s)
        return v1 ** 2 + (hitch_length * v2) ** 2

    return adaptive_rule(integrand, tolerance=tolerance, panels=EFFORT_PANELS,
                         nodes=EFFORT_NODES, first_values=first_values)[0]


def unit_commands_many(items: Sequence[tuple[Chart, KRTrajectory]],
                       grids: Sequence[np.ndarray]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Return (ṽ1, ṽ2) of every item at its grid, one compiled pass per chart pattern.

    Equal to :func:`unit_commands` item by item; an item whose path overflows is
    evaluated on its own so that it raises that function's error.
    """
    out: list = [None] * len(items)
    groups: dict = {}
    for k, (chart, _) in enumerate(items):
        groups.setdefault(chart.pattern, []).append(k)
    for members in groups.values():
        states = [items[k][1].state_and_controls(grids[k]) for k in members]
        values = psi_feedback_many([items[k][0] for k in members], [x for x, _, _ in states])
        for k, (_, u1, u2), value in zip(members, states, values):
            if value is None:
                _, v1, v2 = unit_commands(items[k][0], items[k][1], grids[k])  # raises
            else:
                v1, v2 = _inverse_feedback(u1, u2, *value[1:])
            out[k] = (v1, v2)
    return out


#: Points of each zoom around a peak in :func:`unit_summaries`: over ± the current width
#: (first the grid's largest gap), a step of a sixteenth of it, the next zoom's width.
_ZOOM_POINTS = 33


def unit_summaries(items: Sequence[tuple[Chart, KRTrajectory]], hitch_length: float,
                   efforts: Sequence[float] | None = None,
                   known: Sequence[tuple[float, float, float] | None] | None = None
                   ) -> list[tuple[float, float, float]]:
    """Return the peak commands and the effort of many segments, evaluated together.

    For every (chart, trajectory): max |ṽ1|, max |L ṽ2| and ∫_0^1 (ṽ1² + L² ṽ2²) ds (as
    :func:`unit_effort`, the same value). The peaks are searched on the effort rule's
    first-round points (composite Gauss–Legendre, 768 points, largest gap 0.003) and
    the ends s = 0, 1, then refined by three zooms (by 1/16) around each maximum. Each
    round of evaluations is one compiled pass per chart pattern for all the segments
    (:func:`.chart.psi_feedback_many`), and the zooms share their passes with the
    efforts' adaptive rounds: a pass costs about 8 ms for five trailers whatever its
    size up to a few hundred points (then about 35 µs per point), and a route plan has
    tens of segments.

    Parameters
    ----------
    items : sequence of (Chart, KRTrajectory)
        Each segment's chart and its KR path x(s), s in [0, 1], on the unit model.
    hitch_length : float
        L in m.
    efforts : sequence of float, optional
        Efforts already known, one per item (finite values are kept, non-finite ones
        computed).
    known : sequence of (peak_v1, peak_v2, effort) or None, optional
        Whole summaries already known, one per item (those items are not evaluated).

    Returns
    -------
    list of (peak_v1, peak_v2, effort)
        Unit time; peak_v2 and the effort include L.

    Raises
    ------
    ConfigurationError
        A segment's path overflows (ψ or the commands are not finite numbers).
    """
    wanted = list(efforts) if efforts is not None else [math.nan] * len(items)
    whole: list[tuple[float, float, float] | None] = (
        list(known) if known is not None else [None] * len(items))
    if len(wanted) != len(items) or len(whole) != len(items):
        raise ConfigurationError(f'unit_summaries needs one effort and one summary per '
                                 f'segment, got {len(wanted)} and {len(whole)} for '
                                 f'{len(items)}')
    todo = [k for k in range(len(items)) if whole[k] is None]
    members = [items[k] for k in todo]
    first = first_round_points(EFFORT_PANELS, EFFORT_NODES)
    grid = np.concatenate([first, [0.0, 1.0]])
    # Step 1: every segment on the first-round points and the ends, in one pass each
    # pattern; the effort's first round and the peaks' starting grid.
    values = unit_commands_many(members, [grid] * len(members))
    best_s: list[list[float]] = []
    best: list[list[float]] = []
    firsts: list = []
    for v1, v2 in values:
        row_s, row = [], []
        for column in (np.abs(v1), np.abs(v2)):
            k = int(np.argmax(column))
            row_s.append(float(grid[k]))
            row.append(float(column[k]))
        best_s.append(row_s)
        best.append(row)
        firsts.append(v1[:first.size] ** 2 + (hitch_length * v2[:first.size]) ** 2)
    # Steps 2 and 3 together: three zooms by 1/16 around each maximum, and the adaptive
    # rounds of the efforts not known (from the first round already evaluated), every
    # segment's zoom and effort points of a round in one pass.
    zoom = {'rounds': 0, 'width': float(np.max(np.diff(np.sort(grid))))}
    points = _ZOOM_POINTS

    def zoom_grids() -> list[list[np.ndarray]]:
        width = zoom['width']
        return [[np.clip(np.linspace(c - width, c + width, points), 0.0, 1.0) for c in row]
                for row in best_s]

    def absorb(grids: list[list[np.ndarray]], commands: list) -> None:
        for k, (w1, w2) in enumerate(commands):
            for column, local in enumerate((np.abs(w1[:points]), np.abs(w2[points:]))):
                j = int(np.argmax(local))
                if local[j] > best[k][column]:
                    best_s[k][column] = float(grids[k][column][j])
                    best[k][column] = float(local[j])
        zoom['rounds'] += 1
        zoom['width'] /= 16.0

    unknown = [i for i, k in enumerate(todo) if not math.isfinite(wanted[k])]

    def integrands(indices: list[int], grids: list[np.ndarray]) -> list[np.ndarray]:
        effort_grids = dict(zip((unknown[i] for i in indices), grids))
        zooms = zoom_grids() if zoom['rounds'] < 3 else None
        parts = []
        for i in range(len(members)):
            own = [np.concatenate(zooms[i])] if zooms is not None else []
            if i in effort_grids:
                own.append(effort_grids[i])
            parts.append(own)
        rows = [i for i in range(len(members)) if parts[i]]
        commands = unit_commands_many([members[i] for i in rows],
                                      [np.concatenate(parts[i]) for i in rows])
        by_row = dict(zip(rows, commands))
        skip = 2 * points if zooms is not None else 0  # (each row's zoom points first)
        if zooms is not None:
            absorb(zooms, [(by_row[i][0][:skip], by_row[i][1][:skip])
                           for i in range(len(members))])
        out = []
        for i in (unknown[j] for j in indices):
            v1, v2 = by_row[i][0][skip:], by_row[i][1][skip:]
            out.append(v1 ** 2 + (hitch_length * v2) ** 2)
        return out

    results = adaptive_rules(integrands, len(unknown), 1e-8, EFFORT_PANELS, EFFORT_NODES,
                             first_values=[firsts[i] for i in unknown], keep_rule=False)
    while zoom['rounds'] < 3:  # the zooms the efforts' rounds did not carry
        zooms = zoom_grids()
        absorb(zooms, unit_commands_many(members, [np.concatenate(pair) for pair in zooms]))
    for i, (value, _, _) in zip(unknown, results):
        wanted[todo[i]] = value
    for i, k in enumerate(todo):
        whole[k] = (best[i][0], best[i][1] * hitch_length, wanted[k])
    return [summary for summary in whole if summary is not None]


@dataclass(frozen=True, eq=False)
class Segment:
    """A polynomial segment of a plan.

    Attributes
    ----------
    chart : Chart
        The chart (pattern and base point, unit model) the segment is planned in.
    trajectory : KRTrajectory
        x(s), u1(s), u2(s) for s ∈ [0, 1].
    t_start : float
        Start time in s.
    duration : float
        Duration in s (> 0).
    hitch_length : float
        L in m.
    reason : str
        Why this segment exists (e.g. 'single segment', 'via point: abnormal b0 = 0').
    method : str
        How its controls were found ('linear', 'quadratic-root-0', 'gentle', ...).
    origin : tuple of float
        Position (m) of the unit model's origin: the model is invariant under
        translations of ξ, so planning is done relative to the start.
    warp : TimeWarp or None
        The pace along the path: s = w(τ), τ = (t − t_start) / duration; None for
        s = τ (the polynomial controls in time, as in the paper).

    Raises
    ------
    ConfigurationError
        ``chart``, ``trajectory`` or ``warp`` of the wrong type, their dimensions
        differ, or ``t_start``, ``duration``, ``hitch_length`` or the end time are not
        finite numbers (``duration`` and ``hitch_length`` > 0), or ``duration`` is
        subnormal.
    """

    chart: Chart
    trajectory: KRTrajectory
    t_start: float
    duration: float
    hitch_length: float
    reason: str
    method: str
    origin: tuple[float, float] = (0.0, 0.0)
    warp: TimeWarp | None = None

    def __post_init__(self) -> None:
        """Check the types, the time interval and the hitch length."""
        if not isinstance(self.chart, Chart) or not isinstance(self.trajectory, KRTrajectory):
            raise ConfigurationError('a segment needs a Chart and a KRTrajectory')
        if self.warp is not None and not isinstance(self.warp, TimeWarp):
            raise ConfigurationError(f'a segment\'s warp must be a TimeWarp or None, got '
                                     f'{type(self.warp).__name__}')
        if len(self.trajectory.singular) != self.chart.trailers:
            raise ConfigurationError(f'trajectory has {len(self.trajectory.singular)} joints, '
                                     f'the chart {self.chart.trailers}')
        for name, positive in (('t_start', False), ('duration', True), ('hitch_length', True)):
            value = getattr(self, name)
            try:
                number = math.nan if isinstance(value, (str, bytes, bool, np.bool_)) \
                    else float(value)
            except (TypeError, ValueError):
                number = math.nan
            if not math.isfinite(number) or (positive and not number > 0.0):
                raise ConfigurationError(f'segment {name} must be a finite number'
                                         f'{" > 0" if positive else ""}, got {value!r}')
            object.__setattr__(self, name, number)
        if not math.isfinite(self.t_start + self.duration):
            raise ConfigurationError(f'segment end time t_start + duration overflows '
                                     f'({self.t_start!r} + {self.duration!r})')
        if not math.isfinite(1.0 / self.duration):
            raise ConfigurationError(f'segment duration {self.duration!r} s is subnormal: '
                                     f'its commands (divided by it) would overflow')

    @property
    def pattern(self) -> str:
        """Return the chart pattern as text, e.g. ``'tan,R,S'``."""
        return str(self.chart.pattern)

    @property
    def t_end(self) -> float:
        """Return the end time in s."""
        return self.t_start + self.duration

    @property
    def coefficients(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the shifted Chebyshev coefficients of u1 and u2 on s ∈ [0, 1]."""
        return self.trajectory.controls.u1, self.trajectory.controls.u2

    def reanchored(self, zeta: ArrayLike) -> 'Segment':
        """Return this segment with its controls corrected to start from ``zeta``.

        A closed loop that reaches the segment's start a little off the plan (rounding,
        a measurement) carries the error on through the segment (the inverse feedback
        does not correct it, :mod:`.sensitivity`). Re-anchored, the segment starts at
        p' = φ(ζ) and still ends at its planned KR end point q = x(1): the controls are
        corrected by minimum-norm Gauss–Newton steps on the exact polynomial end-point
        map (:func:`.solver.project_to_endpoint`, relative residual ≤ 1e-12, or
        :data:`REANCHOR_FALLBACK_TOLERANCE` where rounding does not allow it). For a
        small error the correction is small and of the same order.

        Parameters
        ----------
        zeta : array_like, shape (n + 3,)
            The physical configuration reached at ``t_start``.

        Returns
        -------
        Segment
            Same chart, times and controls' degrees; the same object when ζ already
            maps to the planned start exactly.

        Raises
        ------
        ChartDomainError
            ``zeta`` is outside the segment's chart.
        PlanningError
            The correction did not reach :data:`REANCHOR_FALLBACK_TOLERANCE` within
            :data:`REANCHOR_ITERATIONS` steps.
        """
        p = self.chart.phi(self.to_unit(np.asarray(zeta, dtype=float)))
        if np.array_equal(p, self.trajectory.start):
            return self
        flags = self.chart.pattern.singular
        # Step 1: damped minimum-norm steps to 1e-12, then to the fallback tolerance (an
        # end-point map whose rounding sits just above 1e-12: 2.6e-12 on one minimal
        # plan of the comparison). Step 2, where the damping stalls along nearly
        # singular directions of the end-point map: plain steps first, then damped ones,
        # to the same two tolerances. Plain steps are last because they can land on
        # another exact solution far from the planned controls (tried second, they sent
        # one four-trailer route plan's closed loop 0.16 off its goal).
        attempts = ((TOLERANCE, 0), (REANCHOR_FALLBACK_TOLERANCE, 0),
                    (TOLERANCE, REANCHOR_UNDAMPED_STEPS),
                    (REANCHOR_FALLBACK_TOLERANCE, REANCHOR_UNDAMPED_STEPS))
        for k, (tolerance, undamped) in enumerate(attempts):
            try:
                controls = project_to_endpoint(flags, p, self.trajectory.end,
                                               self.trajectory.controls,
                                               max_iterations=REANCHOR_ITERATIONS,
                                               tolerance=tolerance, undamped_steps=undamped)
                break
            except PlanningError:
                if k == len(attempts) - 1:
                    raise
        # (a warp is kept: fitted to the planned path, it is still a valid pace along
        # the corrected one, which differs by the small correction)
        return replace(self, trajectory=kr_trajectory(flags, p, controls))

    def unit_time(self, t: ArrayLike) -> np.ndarray:
        """Return τ = (t − t_start) / duration, clipped to [0, 1]."""
        if isinstance(t, float):  # one time (the closed loop): without numpy's overhead
            return np.float64(min(max((t - self.t_start) / self.duration, 0.0), 1.0))
        return np.clip((np.asarray(t, dtype=float) - self.t_start) / self.duration, 0.0, 1.0)

    def local_time(self, t: ArrayLike) -> np.ndarray:
        """Return the path's normalised time s = w(τ) (τ without a warp) at times t (s)."""
        tau = self.unit_time(t)
        if self.warp is None:
            return tau
        if tau.ndim == 0:
            return np.asarray(self.warp.at(float(tau))[0])
        return self.warp(tau)

    def _pace(self, t: ArrayLike) -> np.ndarray:
        """Return ds/dt = w'(τ) / duration at times t (1 / duration without a warp)."""
        if self.warp is None:
            return np.full(np.shape(t), 1.0 / self.duration)
        return self.warp.rate(self.unit_time(t)) / self.duration

    def to_physical(self, zeta_unit: np.ndarray) -> np.ndarray:
        """Convert unit-model configurations to physical ones (positions times L)."""
        out = np.array(zeta_unit, dtype=float, copy=True)
        out[..., :2] = out[..., :2] * self.hitch_length + np.asarray(self.origin)
        return out

    def to_unit(self, zeta: np.ndarray) -> np.ndarray:
        """Convert physical configurations to the unit model (positions divided by L)."""
        out = np.array(zeta, dtype=float, copy=True)
        out[..., :2] = (out[..., :2] - np.asarray(self.origin)) / self.hitch_length
        return out

    def configuration(self, t: np.ndarray) -> np.ndarray:
        """Evaluate the planned configuration at times t (s), shape t.shape + (n + 3,)."""
        s = self.local_time(t)
        if s.ndim == 0:  # one time: plain floats (KRTrajectory.at, the one-point psi)
            return self.to_physical(self.chart.psi(np.array(self.trajectory.at(float(s)))))
        return self.to_physical(self.chart.psi(self.trajectory(s)))

    def kr_state(self, t: np.ndarray) -> np.ndarray:
        """Evaluate the KR coordinates x at times t (unit model), shape t.shape + (n + 3,)."""
        return self.trajectory(self.local_time(t))

    def commands(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the open-loop car commands at times t: v1 in rad/s, v2 in m/s."""
        s = np.atleast_1d(self.local_time(t))
        _, v1, v2 = unit_commands(self.chart, self.trajectory, s)
        shape = np.shape(t)
        pace = np.reshape(self._pace(t), -1)
        return ((v1 * pace).reshape(shape), (v2 * self.hitch_length * pace).reshape(shape))

    def feedback_commands(self, t: float, zeta: np.ndarray, check: bool = True
                          ) -> tuple[float, float]:
        """Evaluate closed-loop commands at a measured configuration (paper §5, step iv).

        v1 = ν̂(ζ) u1(s) + η̂(ζ) u2(s), v2 = μ̂(ζ) u2(s), rescaled to physical time and L.

        ``check=False`` skips the domain check (an integrator's trial stages may step
        outside for a moment; its error control rejects such steps).

        Raises
        ------
        ChartDomainError
            The measured configuration is outside this segment's chart.
        """
        # One point: plain floats (PolynomialControls.at, Chart.commands_at).
        tau = float(self.unit_time(float(t)))
        s, rate = (tau, 1.0) if self.warp is None else self.warp.at(tau)
        u1, u2 = self.trajectory.controls.at(s)
        z = self.to_unit(np.asarray(zeta, dtype=float)).tolist()
        v1, v2 = self.chart.commands_at(z, u1, u2, check=check)
        pace = rate / self.duration
        return v1 * pace, v2 * self.hitch_length * pace

    def unit_effort(self) -> float:
        """Return ∫_0^1 (ṽ1² + L² ṽ2²)(w(τ)) w'(τ)² dτ on the unit model.

        Without a warp ∫_0^1 (ṽ1² + L² ṽ2²) ds (adaptive Gauss–Legendre, 1e-8); with one,
        :func:`warped_efforts`.
        """
        if self.warp is None:
            return unit_effort(self.chart, self.trajectory, self.hitch_length)
        return warped_efforts([(self.chart, self.trajectory, self.warp)], self.hitch_length)[0]

    def effort(self) -> float:
        """Return the physical effort ∫ (v1² + v2²) dt over the segment."""
        return self.unit_effort() / self.duration

    def peak_unit_commands(self) -> tuple[float, float]:
        """Return max |ṽ1| and max |L ṽ2| over the segment (unit time).

        Without a warp by :func:`unit_summaries`; with one, on eight points per knot
        interval of the warp and its knots (the warped commands vary little there).
        """
        if self.warp is None:
            # (a known effort, 0, so that none is computed)
            return unit_summaries([(self.chart, self.trajectory)], self.hitch_length,
                                  [0.0])[0][:2]
        left, width = self.warp.tau[:-1, None], np.diff(self.warp.tau)[:, None]
        tau = np.concatenate([(left + width * np.linspace(0.0, 1.0, 9)[None, :-1]).reshape(-1),
                              [1.0]])
        _, v1, v2 = unit_commands(self.chart, self.trajectory, self.warp(tau))
        rate = self.warp.rate(tau)
        return (float(np.max(np.abs(v1) * rate)),
                float(np.max(np.abs(v2) * rate)) * self.hitch_length)

    def min_margin(self, samples: int = 257) -> tuple[float, float, int]:
        """Return the smallest chart margin along the segment, refined where it shrinks.

        The margin is evaluated on a uniform grid, then twice more on a fine grid of
        the two cells around the current minimum (a zoom by 1/64 each time).

        Returns
        -------
        margin : float
        s : float
            Normalised time where it occurs.
        joint : int
        """
        s = np.linspace(0.0, 1.0, samples)
        margins = self.chart.psi_feedback(self.trajectory(s))[4]
        assert margins is not None
        flat = int(np.argmin(margins))
        k, joint = divmod(flat, margins.shape[1])
        best_s, best = float(s[k]), float(margins[k, joint])
        width = 1.0 / (samples - 1)
        for _ in range(2):
            grid = np.clip(np.linspace(best_s - width, best_s + width, 65), 0.0, 1.0)
            local = self.chart.psi_feedback(self.trajectory(grid))[4]
            assert local is not None
            flat = int(np.argmin(local))
            k, joint_k = divmod(flat, local.shape[1])
            if local[k, joint_k] < best:
                best_s, best, joint = float(grid[k]), float(local[k, joint_k]), joint_k
            width /= 32.0
        return best, best_s, joint

    def singular_crossings(self, samples: int = 401) -> list[tuple[int, float]]:
        """Find the joints i and times t where θ_i − θ_{i−1} crosses ±π/2 inside the segment.

        Sign changes of cos(θ_i − θ_{i−1}) on a fine grid, each refined by the Illinois
        iteration (modified regula falsi) to 1e-13 in s or |cos| ≤ 1e-14 (60 iterations
        at most), one point at a time in plain floats (``KRTrajectory.at`` and the
        chart's one-point ψ: some 10 µs an iteration against 100 µs for a numpy pass).
        Returns a list of (joint, physical time).
        """
        n = self.chart.trailers
        if n == 0:
            return []
        s = np.linspace(0.0, 1.0, samples)
        theta = self.chart.psi(self.trajectory(s))[:, 2:]
        g = np.cos(np.diff(theta, axis=-1))
        # Brackets [s_k, s_{k+1}] with a sign change of cos(θ_i − θ_{i−1}); a joint
        # exactly on the locus at a segment end (|cos| at rounding level) touches it
        # without crossing, so such values count as zero, not as a sign.
        g = np.where(np.abs(g) < 1e-10, 0.0, g)
        ks, joints = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) < 0)
        out = []
        for k, joint in zip(ks.tolist(), joints.tolist()):
            root = self._crossing(joint, float(s[k]), float(s[k + 1]), float(g[k, joint]),
                                  float(g[k + 1, joint]))
            tau = root if self.warp is None else self.warp.inverse(root)
            out.append((joint + 1, self.t_start + tau * self.duration))
        return sorted(out, key=lambda item: item[1])

    def _crossing(self, joint: int, lo: float, hi: float, g_lo: float, g_hi: float
                  ) -> float:
        """Refine one bracket of cos(θ_{joint+1} − θ_joint) = 0 (Illinois), in s."""
        def cosine(value: float) -> float:
            zeta = self.chart.psi(np.array(self.trajectory.at(value)))
            return math.cos(zeta[joint + 3] - zeta[joint + 2])

        # lo is the kept end, hi the newest iterate: either may be the larger. The
        # search stops once the bracket is narrower than 1e-13 or the newest iterate has
        # |cos| at rounding level (further steps on rounding noise wander).
        for _ in range(60):
            mid = hi - g_hi * (hi - lo) / (g_hi - g_lo) if g_hi != g_lo else math.nan
            left, right = min(lo, hi), max(lo, hi)
            if not left < mid < right:
                mid = 0.5 * (lo + hi)
            g_mid = cosine(mid)
            if math.copysign(1.0, g_mid) == math.copysign(1.0, g_hi):
                g_lo *= 0.5
            else:
                lo, g_lo = hi, g_hi
            hi, g_hi = mid, g_mid
            if abs(hi - lo) < 1e-13 or abs(g_mid) <= 1e-14:
                break
        return hi
