"""Time warps: the same path of a segment at another pace.

The n-trailer is driftless: a segment planned as a KR path x(s), s ∈ [0, 1], is reached
exactly along any monotone reparametrisation s = w(τ) of its normalised time
τ = (t − t_start) / T. Its commands become (ṽ1, ṽ2)(w(τ)) w'(τ) / T: the path and the end
point are those planned, the pace is chosen here.

A :class:`TimeWarp` is a monotone cubic Hermite map of [0, 1] onto itself (knots in τ,
values s and slopes ds/dτ that satisfy the Fritsch–Carlson condition, so w is strictly
increasing and C¹: the commands stay continuous). :func:`fit_warps` fits one to a weight
g(s) > 0 of the unit commands so that the warped weight g(w(τ)) w'(τ) is nearly constant:

- g = |ṽ| = √(ṽ1² + L² ṽ2²): constant speed along the path, the least effort of that path
  for a given duration (Cauchy–Schwarz: ∫_0^1 |ṽ|² w'² dτ ≥ (∫_0^1 |ṽ| ds)², with
  equality for w' ∝ 1 / |ṽ|);
- g = max(|ṽ1| / max_yaw_rate, L |ṽ2| / max_speed): one limit or the other reached
  everywhere, the shortest duration of that path within the limits.

The un-warped pace w(τ) = τ (the paper's polynomial controls in time) has commands that
peak where the path grazes a chart boundary; a warp spreads them over the segment.

In a plan of several segments every segment's pace starts and ends at rest
(:meth:`TimeWarp.ramped`, w'(0) = w'(1) = 0), so that the commands are continuous across
the junctions: both sides of a junction command 0.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from .errors import ConfigurationError

__all__ = ['TimeWarp', 'WarpFit', 'Weight', 'euclidean_weight', 'fit_warps', 'limit_weight',
           'WARP_START_KNOTS', 'WARP_TOLERANCE', 'WARP_ROUNDS', 'WARP_MAX_KNOTS', 'WARP_FLOOR',
           'WARP_RAMP']

#: Knots of a fit's first round (equally spaced in s).
WARP_START_KNOTS = 9
#: Largest relative deviation of the warped weight from its level at the check points of
#: the knot intervals (a quarter, half and three quarters of each in τ); an interval that
#: deviates more is split at its midpoint.
WARP_TOLERANCE = 0.02
#: Rounds of splitting at most, and knots at most per segment.
WARP_ROUNDS = 14
WARP_MAX_KNOTS = 513
#: Floor of the weight, relative to its mean along the path (∫_0^1 g ds on the knots): a
#: path that nearly stops (ṽ → 0, a cusp where the car reverses) is passed at most
#: 1 / WARP_FLOOR times faster than the average pace, so that the commands turn round
#: smoothly there instead of within a few milliseconds, for plans a few percent longer
#: at the limits and of about 1 % more effort at a given duration (docs/tuning.md).
WARP_FLOOR = 0.3
#: Share of a segment's duration over which its pace rises from rest at its start, and
#: as much over which it falls back to rest at its end, in a plan of several segments
#: (:meth:`TimeWarp.ramped`): the commands are continuous across the junctions (both
#: sides are 0 there). A linear ramp over a share r at each end raises the effort of a
#: path at constant speed by the factor (1 − 4 r / 3) / (1 − r)² ≈ 1 + 2 r / 3.
WARP_RAMP = 0.02


def _slope_bound(tau: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Three times the smaller secant slope of the intervals next to each knot, shape (k,)."""
    secant = np.diff(s) / np.diff(tau)
    return 3.0 * np.minimum(np.concatenate([secant[:1], secant]),
                            np.concatenate([secant, secant[-1:]]))


def _increasing(tau: np.ndarray, s: np.ndarray, slope: np.ndarray) -> bool:
    """Whether the cubic Hermite pieces have w' > 0 inside every interval (exactly).

    On an interval of width h, secant δ and end slopes m0, m1 ≥ 0, w' in the local
    coordinate u ∈ [0, 1] is the quadratic A u² + B u + m0 with A = 3 (m0 + m1) − 6 δ and
    B = 6 δ − 4 m0 − 2 m1; it is positive inside when its ends are ≥ 0 and, where its
    vertex lies inside with A > 0, its value there is positive. (The Fritsch–Carlson
    condition, slopes below three secants, is a sufficient one.)
    """
    delta = np.diff(s) / np.diff(tau)
    m0, m1 = slope[:-1], slope[1:]
    a = 3.0 * (m0 + m1) - 6.0 * delta
    b = 6.0 * delta - 4.0 * m0 - 2.0 * m1
    with np.errstate(divide='ignore', invalid='ignore'):
        vertex = np.where(a > 0.0, -b / (2.0 * a), -1.0)
        low = np.where((vertex > 0.0) & (vertex < 1.0), m0 - b * b / (4.0 * a), 1.0)
    return bool(np.all(low > 0.0) and np.all(delta > 0.0))


@dataclass(frozen=True, eq=False)
class TimeWarp:
    """A strictly increasing C¹ map s = w(τ) of [0, 1] onto itself (cubic Hermite).

    Attributes
    ----------
    tau : numpy.ndarray, shape (k,)
        Knots in normalised time, strictly increasing from 0 to 1.
    s : numpy.ndarray, shape (k,)
        w at the knots, strictly increasing from 0 to 1.
    slope : numpy.ndarray, shape (k,)
        w' at the knots, > 0 (or 0 at τ = 0 and τ = 1: a pace that starts or ends at
        rest), such that w' > 0 inside every interval (for instance less than three
        times the secant slope of each adjacent interval, the Fritsch–Carlson condition).

    Raises
    ------
    ConfigurationError
        Shapes differ, fewer than two knots, values not finite, not increasing, not
        from 0 to 1, or slopes that break the monotonicity condition.
    """

    tau: np.ndarray
    s: np.ndarray
    slope: np.ndarray

    def __post_init__(self) -> None:
        """Check the knots, values and slopes; store read-only copies."""
        arrays = []
        for name in ('tau', 's', 'slope'):
            value = np.array(getattr(self, name), dtype=float)
            if value.ndim != 1:
                raise ConfigurationError(f'time warp {name} must be one-dimensional, '
                                         f'got shape {value.shape}')
            if not np.all(np.isfinite(value)):
                raise ConfigurationError(f'time warp {name} must be finite')
            value.flags.writeable = False
            object.__setattr__(self, name, value)
            arrays.append(value)
        tau, s, slope = arrays
        if not (tau.size == s.size == slope.size) or tau.size < 2:
            raise ConfigurationError(f'time warp needs at least two knots and as many values '
                                     f'and slopes, got {tau.size}, {s.size}, {slope.size}')
        for name, value in (('tau', tau), ('s', s)):
            if value[0] != 0.0 or value[-1] != 1.0 or not np.all(np.diff(value) > 0.0):
                raise ConfigurationError(f'time warp {name} must increase strictly from 0 '
                                         f'to 1')
        if not (np.all(slope >= 0.0) and np.all(slope[1:-1] > 0.0)):
            raise ConfigurationError('time warp slopes must be > 0 (or 0 at the ends)')
        if not _increasing(tau, s, slope):
            raise ConfigurationError('time warp slopes must keep w\' > 0 inside every '
                                     'interval (for instance less than three times the '
                                     'secant slope of each adjacent interval)')
        object.__setattr__(self, '_tau_list', tau.tolist())

    @classmethod
    def from_weight(cls, s: np.ndarray, weight: np.ndarray) -> 'TimeWarp':
        """Return the warp of pace w' ∝ 1 / g through knots s with weights g > 0.

        τ(s) = ∫_0^s g / ∫_0^1 g by the trapezoidal rule on the knots, w'(τ_k) = G / g_k
        (G = ∫_0^1 g), then clamped to the Fritsch–Carlson bound.
        """
        s = np.asarray(s, dtype=float)
        g = np.asarray(weight, dtype=float)
        cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(s))])
        total = float(cumulative[-1])
        tau = cumulative / total
        tau[-1] = 1.0
        slope = np.minimum(total / g, _slope_bound(tau, s) * (1.0 - 1e-12))
        return cls(tau, s.copy(), slope)

    def ramped(self, fraction: float | None = None) -> tuple['TimeWarp', float]:
        """Return this warp with its pace brought to rest at both ends, and its speed-up.

        The path is the same, traversed in the same order: near each end (about
        ``fraction`` of the new time, default :data:`WARP_RAMP`) the pace w' rises
        linearly from 0 to its value where the original warp is cut, and in between the
        new warp is the original one shifted in time, so its pace is that of the
        original times the speed-up factor D ≥ 1 (the new time is shorter there by D,
        as each ramp takes twice the time the original took over its stretch of path).
        The commands of a segment with the returned warp are therefore 0 at both ends
        and continuous in between, and at most D times the original's peaks.

        Parameters
        ----------
        fraction : float, optional
            Share of the new normalised time of each ramp, in (0, 0.25).

        Returns
        -------
        warp : TimeWarp
            w'(0) = w'(1) = 0.
        factor : float
            D: the new pace over the original's, in the middle (the ramps' pace is less
            than D times the original's at the cut).

        Raises
        ------
        ConfigurationError
            ``fraction`` outside (0, 0.25).
        """
        fraction = WARP_RAMP if fraction is None else float(fraction)
        if not 0.0 < fraction < 0.25:
            raise ConfigurationError(f'ramp fraction must be in (0, 0.25), got {fraction!r}')
        # Cut the original warp at τa and 1 − τa: a linear ramp over the same stretch of
        # path takes 2 sa / ma, so each ramp lasts about 2 τa of 1 + 2 τa in all.
        cut = fraction / (2.0 * (1.0 - fraction))
        sa, ma = self.at(cut)
        sb, mb = self.at(1.0 - cut)
        inner = (self.tau > cut) & (self.tau < 1.0 - cut)
        ramp_a, ramp_b = 2.0 * sa / ma, 2.0 * (1.0 - sb) / mb
        times = np.concatenate([[0.0, ramp_a], ramp_a + self.tau[inner] - cut,
                                [ramp_a + 1.0 - 2.0 * cut, ramp_a + 1.0 - 2.0 * cut + ramp_b]])
        factor = float(times[-1])
        values = np.concatenate([[0.0, sa], self.s[inner], [sb, 1.0]])
        slopes = np.concatenate([[0.0, ma], self.slope[inner], [mb, 0.0]]) * factor
        times = times / factor
        times[-1] = 1.0
        return TimeWarp(times, values, slopes), factor

    def _pieces(self, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Interval index, local coordinate u ∈ [0, 1] and width of each τ (clipped)."""
        tau = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
        k = np.clip(np.searchsorted(self.tau, tau, side='right') - 1, 0, self.tau.size - 2)
        width = self.tau[k + 1] - self.tau[k]
        return k, (tau - self.tau[k]) / width, width

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Return s = w(τ) (τ clipped to [0, 1]), the shape of τ."""
        k, u, h = self._pieces(tau)
        u2, u3 = u * u, u * u * u
        return ((2 * u3 - 3 * u2 + 1) * self.s[k] + (u3 - 2 * u2 + u) * h * self.slope[k]
                + (-2 * u3 + 3 * u2) * self.s[k + 1] + (u3 - u2) * h * self.slope[k + 1])

    def rate(self, tau: np.ndarray) -> np.ndarray:
        """Return w'(τ) = ds/dτ (τ clipped to [0, 1]), the shape of τ."""
        k, u, h = self._pieces(tau)
        u2 = u * u
        return ((6 * u2 - 6 * u) * (self.s[k] - self.s[k + 1]) / h
                + (3 * u2 - 4 * u + 1) * self.slope[k] + (3 * u2 - 2 * u) * self.slope[k + 1])

    def at(self, tau: float) -> tuple[float, float]:
        """Return (w(τ), w'(τ)) of one τ in plain floats (the closed loop's fast path)."""
        knots: list = self._tau_list  # type: ignore[attr-defined]
        tau = min(max(float(tau), 0.0), 1.0)
        k = min(max(bisect.bisect_right(knots, tau) - 1, 0), len(knots) - 2)
        h = knots[k + 1] - knots[k]
        u = (tau - knots[k]) / h
        s0, s1 = float(self.s[k]), float(self.s[k + 1])
        m0, m1 = float(self.slope[k]), float(self.slope[k + 1])
        u2 = u * u
        u3 = u2 * u
        value = ((2 * u3 - 3 * u2 + 1) * s0 + (u3 - 2 * u2 + u) * h * m0
                 + (-2 * u3 + 3 * u2) * s1 + (u3 - u2) * h * m1)
        rate = (6 * u2 - 6 * u) * (s0 - s1) / h + (3 * u2 - 4 * u + 1) * m0 \
            + (3 * u2 - 2 * u) * m1
        return value, rate

    def inverse(self, s: float) -> float:
        """Return τ with w(τ) = s (s clipped to [0, 1]) to 1e-15: bisection and Newton."""
        s = min(max(float(s), 0.0), 1.0)
        k = min(max(int(np.searchsorted(self.s, s, side='right')) - 1, 0), self.s.size - 2)
        lo, hi = float(self.tau[k]), float(self.tau[k + 1])
        tau = lo + (hi - lo) * (s - self.s[k]) / (self.s[k + 1] - self.s[k])
        for _ in range(200):
            value, rate = self.at(tau)
            error = value - s
            if abs(error) <= 4e-16:
                break
            if error > 0.0:
                hi = tau
            else:
                lo = tau
            if hi - lo <= 1e-15:
                break
            step = tau - error / rate if rate > 0.0 else math.nan
            tau = step if lo < step < hi else 0.5 * (lo + hi)
        return tau

    def to_dict(self) -> dict:
        """Return the knots, values and slopes as lists (JSON-able)."""
        return {'tau': self.tau.tolist(), 's': self.s.tolist(), 'slope': self.slope.tolist()}


@dataclass(frozen=True, eq=False)
class WarpFit:
    """A fitted warp of one segment and its unit-time figures (one time unit = T).

    Attributes
    ----------
    warp : TimeWarp
    level : float
        Largest warped weight g(w(τ)) w'(τ) on the knots and the check points: the duration
        (in units of the segment's duration over the unit model) at which the weight
        reaches 1.
    effort : float
        ∫_0^1 (ṽ1² + L² ṽ2²)(w(τ)) w'(τ)² dτ, Simpson's rule on each knot interval.
    peak_v1, peak_v2 : float
        Largest |ṽ1| w' and |L ṽ2| w' on the knots and the check points.
    seen_v1, seen_v2 : float
        Largest un-warped |ṽ1| and |L ṽ2| on the same points: below a peak known from a
        finer search, the fit has missed a narrow feature of the commands.
    """

    warp: TimeWarp
    level: float
    effort: float
    peak_v1: float
    peak_v2: float
    seen_v1: float
    seen_v2: float


Evaluate = Callable[[list[int], list[np.ndarray]], list[tuple[np.ndarray, np.ndarray]]]
Weight = Callable[[np.ndarray, np.ndarray], np.ndarray]


def euclidean_weight(v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
    """|ṽ| = √(ṽ1² + ṽ2²) (ṽ2 including L): the least-effort pace."""
    return np.hypot(v1, v2)


def limit_weight(max_speed: float | None, max_yaw_rate: float | None) -> Weight:
    """max(|ṽ1| / max_yaw_rate, |ṽ2| / max_speed) over the limits given: the fastest pace."""
    def weight(v1: np.ndarray, v2: np.ndarray) -> np.ndarray:
        parts = []
        if max_yaw_rate is not None:
            parts.append(np.abs(v1) / max_yaw_rate)
        if max_speed is not None:
            parts.append(np.abs(v2) / max_speed)
        return np.maximum.reduce(parts) if len(parts) > 1 else parts[0]
    return weight


def fit_warps(evaluate: Evaluate, count: int, weight: Weight) -> list[WarpFit]:
    """Fit a warp of nearly constant warped weight to each of ``count`` segments.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(indices, grids)`` returns the unit commands (ṽ1, L ṽ2) of segment
        ``indices[j]`` at the normalised times ``grids[j]``, one pair of arrays each (all
        segments of a round in one call, so that they share compiled passes).
    count : int
        Number of segments.
    weight : callable
        g(ṽ1, L ṽ2) ≥ 0, vectorized (:func:`euclidean_weight`, :func:`limit_weight`).

    Returns
    -------
    list of WarpFit
        One per segment.

    Raises
    ------
    ConfigurationError
        A command is not finite, or a segment's weight is zero everywhere on its knots
        (a segment that does not move).
    """
    # Step 1: the first knots, equally spaced in s.
    start = np.linspace(0.0, 1.0, WARP_START_KNOTS)
    knots: list[np.ndarray] = [start] * count
    values = evaluate(list(range(count)), [start] * count)
    commands = [np.stack(pair) for pair in values]
    fits: list[WarpFit | None] = [None] * count
    open_ = list(range(count))
    for round_ in range(WARP_ROUNDS + 1):
        # Step 2: the warp of every open segment from its knots, and its check points:
        # a quarter, half and three quarters of each knot interval in τ.
        warps, checks_tau, checks_s, floors, weights = {}, {}, {}, {}, {}
        for i in open_:
            g = weights[i] = _checked(weight(*commands[i]), i)
            floors[i] = WARP_FLOOR * float(np.sum(0.5 * (g[1:] + g[:-1]) * np.diff(knots[i])))
            warps[i] = TimeWarp.from_weight(knots[i], np.maximum(g, floors[i]))
            left, width = warps[i].tau[:-1], np.diff(warps[i].tau)
            checks_tau[i] = (left[:, None] + width[:, None] * _CHECKS[None, :]).reshape(-1)
            checks_s[i] = warps[i](checks_tau[i])
        check_values = evaluate(open_, [checks_s[i] for i in open_])
        still_open = []
        for i, (c1, c2) in zip(open_, check_values):
            warp = warps[i]
            rate_knots, rate_checks = warp.slope, warp.rate(checks_tau[i])
            checks = _checked(weight(c1, c2), i)
            g_knots = weights[i] * rate_knots
            g_checks = checks * rate_checks
            # Judged on the floored weight, which the warp makes constant: where the
            # floor acts the warped weight itself is below that level, as intended.
            target = float(np.max(np.maximum(weights[i], floors[i]) * rate_knots))
            floored = np.maximum(checks, floors[i]) * rate_checks
            deviation = np.abs(floored / target - 1.0).reshape(-1, _CHECKS.size)
            bad = np.max(deviation, axis=1) > WARP_TOLERANCE
            level = float(np.max(g_knots))
            # Step 3: split the intervals with a check point that deviates (at their
            # midpoints), while rounds and knots last; otherwise the fit is final,
            # judged on the knots and the check points.
            if np.any(bad) and round_ < WARP_ROUNDS \
                    and knots[i].size + int(np.sum(bad)) <= WARP_MAX_KNOTS:
                mid = 1  # (the midpoint among the check points of an interval)
                new_s = checks_s[i].reshape(-1, _CHECKS.size)[bad, mid]
                new_c = np.stack([c1, c2]).reshape(2, -1, _CHECKS.size)[:, bad, mid]
                order = np.argsort(np.concatenate([knots[i], new_s]))
                knots[i] = np.concatenate([knots[i], new_s])[order]
                commands[i] = np.concatenate([commands[i], new_c], axis=1)[:, order]
                still_open.append(i)
                continue
            fits[i] = _final(warp, commands[i], rate_knots, np.stack([c1, c2]), rate_checks,
                             max(level, float(np.max(g_checks))))
        open_ = still_open
        if not open_:
            break
    assert all(fit is not None for fit in fits)  # (the final pass finalises every fit)
    return [fit for fit in fits if fit is not None]


#: Check points of a knot interval (fractions of its width in τ).
_CHECKS = np.array([0.25, 0.5, 0.75])


def _final(warp: TimeWarp, knot_commands: np.ndarray, rate_knots: np.ndarray,
           check_commands: np.ndarray, rate_checks: np.ndarray, level: float) -> WarpFit:
    """Return the fit of a final warp: effort by Simpson's rule on each knot interval."""
    f_knots = np.sum(knot_commands ** 2, axis=0) * rate_knots ** 2
    f_mids = (np.sum(check_commands ** 2, axis=0) * rate_checks ** 2).reshape(
        -1, _CHECKS.size)[:, 1]
    effort = float(np.sum(np.diff(warp.tau) * (f_knots[:-1] + 4.0 * f_mids
                                               + f_knots[1:]) / 6.0))
    peaks = [max(float(np.max(np.abs(knot_commands[j]) * rate_knots)),
                 float(np.max(np.abs(check_commands[j]) * rate_checks))) for j in (0, 1)]
    seen = [max(float(np.max(np.abs(knot_commands[j]))),
                float(np.max(np.abs(check_commands[j])))) for j in (0, 1)]
    return WarpFit(warp, level, effort, *peaks, *seen)


def _checked(g: np.ndarray, index: int) -> np.ndarray:
    """Return the weights of segment ``index``; ConfigurationError if not finite or all 0."""
    if not np.all(np.isfinite(g)):
        raise ConfigurationError(f'segment {index}: its commands are not finite numbers, '
                                 f'it cannot be timed')
    if not float(np.max(g)) > 0.0:
        raise ConfigurationError(f'segment {index}: its commands are zero wherever '
                                 f'evaluated, it cannot be timed')
    return g
