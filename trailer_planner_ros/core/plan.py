"""The result of planning: a frozen, self-describing sequence of polynomial segments."""

from __future__ import annotations

from dataclasses import dataclass
import hashlib
import math
from typing import Any

import numpy as np

from .errors import ConfigurationError
from .pattern import float_array
from .segment import Segment

__all__ = ['Plan', 'Crossing', 'Samples']


@dataclass(frozen=True)
class Crossing:
    """A crossing of the singular locus θ_i − θ_{i−1} = ±π/2.

    Attributes
    ----------
    joint : int
        i, 1..n.
    t : float
        Time in s.
    """

    joint: int
    t: float


@dataclass(frozen=True, eq=False)
class Samples:
    """A plan sampled at a fixed rate.

    Attributes
    ----------
    t : numpy.ndarray, shape (m,)
        Times in s, from 0 to the duration inclusive.
    configuration : numpy.ndarray, shape (m, n + 3)
    v1, v2 : numpy.ndarray, shape (m,)
        Open-loop yaw rate (rad/s) and speed (m/s).
    """

    t: np.ndarray
    configuration: np.ndarray
    v1: np.ndarray
    v2: np.ndarray


@dataclass(frozen=True, eq=False)
class Plan:
    """An exact plan from ``start`` to ``goal``.

    Attributes
    ----------
    trailers : int
        n.
    mode : str
        ``'gentle'`` or ``'minimal'``.
    hitch_length : float
        L in m.
    start, goal : numpy.ndarray, shape (n + 3,)
        As requested (m, rad).
    segments : tuple of Segment
        In time order; ``segments[k].t_end == segments[k + 1].t_start``.
    singular_crossings : tuple of Crossing
        Every crossing of θ_i − θ_{i−1} = ±π/2 strictly inside a segment.
    effort : float
        ∫_0^T (v1² + v2²) dt of the open-loop commands (rad²/s + m²/s).
    min_chart_margin : float
        Smallest chart margin along the plan (see :mod:`.chart`).
    predicted_final_error : float
        max-norm distance (m and rad, angles mod 2π) of the planned end
        configuration from the goal.
    planning_time : float
        Wall time spent in :func:`plan`, s.
    max_hitch_angle : float
        Largest |θ_i − θ_{i−1}| along the plan, rad (continuous from the start's
        hitches in [−π, π); π would be a fold).
    reason : str
        How the plan was composed (number of segments and why).
    closed_loop_gain : float
        Largest factor by which a perturbation of the configuration grows by the end
        of its segment under the closed loop, the largest over the segments
        (:func:`.sensitivity.closed_loop_gain` of each; unit model). With the segments
        re-anchored at their starts (:func:`.execution.execute`) it bounds the growth
        until the goal. NaN when not computed.
    search_steps : int
        Steps (end-point evaluations with their Jacobian, :mod:`.budget`) the search
        spent: the same under any load for the same request and budget.
    """

    trailers: int
    mode: str
    hitch_length: float
    start: np.ndarray
    goal: np.ndarray
    segments: tuple[Segment, ...]
    singular_crossings: tuple[Crossing, ...]
    effort: float
    min_chart_margin: float
    predicted_final_error: float
    planning_time: float
    max_hitch_angle: float
    reason: str
    closed_loop_gain: float = math.nan
    search_steps: int = 0

    @property
    def duration(self) -> float:
        """Return the total duration T in s."""
        return self.segments[-1].t_end

    def _times(self, t: Any) -> np.ndarray:
        times = float_array(t, 'plan evaluation times')
        if not np.all(np.isfinite(times)):
            raise ConfigurationError('plan evaluation times must be finite')
        return np.clip(times, 0.0, self.duration)

    @staticmethod
    def _time(t: Any) -> float:
        """One plan time in s as a finite float (ConfigurationError otherwise)."""
        times = float_array(t, 'plan time')
        if times.shape != () or not math.isfinite(float(times)):
            raise ConfigurationError(f'plan time must be one finite number of s, got {t!r}')
        return float(times)

    def _segment_index(self, times: np.ndarray) -> np.ndarray:
        ends = np.array([seg.t_end for seg in self.segments[:-1]])
        return np.searchsorted(ends, times, side='right')

    def segment_at(self, t: float) -> Segment:
        """Return the segment that is active at time t (s, one number, clipped to [0, T]).

        Raises
        ------
        ConfigurationError
            ``t`` is not one finite number.
        """
        return self.segments[int(self._segment_index(self._times(self._time(t))))]

    def _gather(self, t: Any, method: str, width: int | None) -> Any:
        times = self._times(t)
        flat = np.atleast_1d(times).reshape(-1)
        index = self._segment_index(flat)
        results: Any = None
        for k, segment in enumerate(self.segments):
            mask = index == k
            if not np.any(mask):
                continue
            value = getattr(segment, method)(flat[mask])
            if results is None:
                if isinstance(value, tuple):
                    results = tuple(np.zeros(flat.shape) for _ in value)
                else:
                    results = np.zeros(flat.shape + (width,))
            if isinstance(value, tuple):
                for out, part in zip(results, value):
                    out[mask] = part
            else:
                results[mask] = value
        shape = np.shape(times)
        if results is None:     # no times at all (an empty array)
            if width is None:
                return np.zeros(shape), np.zeros(shape)
            return np.zeros(shape + (width,))
        if isinstance(results, tuple):
            return tuple(r.reshape(shape) for r in results)
        return results.reshape(shape + (width,))

    def configuration(self, t: Any) -> np.ndarray:
        """Evaluate ζ(t) = ψ(x(t)), shape t.shape + (n + 3,), at t in s (clipped to [0, T])."""
        times = self._times(t)
        if times.ndim == 0:  # one time (the closed loop's reference): no gathering
            return self.segment_at(float(times)).configuration(times)
        return self._gather(times, 'configuration', self.trailers + 3)

    def kr_state(self, t: Any) -> np.ndarray:
        """Evaluate the KR coordinates x(t) in the active segment's chart, shape t.shape + (N,)."""
        return self._gather(t, 'kr_state', self.trailers + 3)

    def commands(self, t: Any) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the open-loop car commands, v1 in rad/s and v2 in m/s."""
        return self._gather(t, 'commands', None)

    def feedback_commands(self, t: float, zeta: Any) -> tuple[float, float]:
        """Evaluate closed-loop commands at a measured configuration (paper §5, step iv).

        Parameters
        ----------
        t : float
            Plan time in s (clipped to [0, T]); past T the commands are zero.
        zeta : array_like, shape (n + 3,)
            Measured configuration.

        Raises
        ------
        ConfigurationError
            Malformed ``zeta`` or ``t`` (not one finite number).
        ChartDomainError
            ``zeta`` is outside the active segment's chart.
        """
        time_s = self._time(t)
        z = float_array(zeta, 'measured configuration')
        if z.shape != (self.trailers + 3,) or not np.all(np.isfinite(z)):
            raise ConfigurationError(
                f'measured configuration must be {self.trailers + 3} finite numbers, got '
                f'shape {z.shape}')
        if time_s >= self.duration:
            return 0.0, 0.0
        return self.segment_at(time_s).feedback_commands(time_s, z)

    def sample(self, rate: float) -> Samples:
        """Sample the plan at ``rate`` Hz, including t = 0 and t = T.

        Raises
        ------
        ConfigurationError
            ``rate`` not positive and finite, or more than 10⁷ samples.
        """
        if not (isinstance(rate, (int, float, np.integer, np.floating))
                and not isinstance(rate, bool) and math.isfinite(rate) and rate > 0):
            raise ConfigurationError(f'sample rate must be a positive number of Hz, got {rate!r}')
        estimate = self.duration * float(rate)
        if not estimate < 10_000_000:
            raise ConfigurationError(f'sampling {self.duration:.3g} s at {rate} Hz would give '
                                     f'{estimate + 1:.3g} samples (more than 10^7)')
        count = int(math.floor(estimate + 1e-9)) + 1
        t = np.arange(count) / float(rate)
        if self.duration - t[-1] > 1e-12:
            t = np.append(t, self.duration)
        else:
            t[-1] = self.duration
        v1, v2 = self.commands(t)
        return Samples(t, self.configuration(t), v1, v2)

    def digest(self) -> str:
        """Return a hex digest of everything that defines the plan's motion, to the bit.

        Every segment's chart (pattern and base point), KR start point and controls,
        timing, time warp, reason and method, and the plan's effort, reason, gain and
        margin; not the planning time. Two calls with the same request and budget give
        the same digest under any load, in any process, where numpy and OpenBLAS
        compute alike (:mod:`.budget`; docs/algorithm.md §6).
        """
        digest = hashlib.sha256()

        def add(*values: Any) -> None:
            for value in values:
                if isinstance(value, (str, tuple)) or not isinstance(
                        value, (float, int, np.floating, np.ndarray)):
                    digest.update(str(value).encode())
                else:
                    digest.update(np.ascontiguousarray(value, dtype=np.float64).tobytes())

        for segment in self.segments:
            trajectory = segment.trajectory
            add(segment.chart.pattern, segment.chart.base, trajectory.start,
                trajectory.controls.vector, segment.t_start, segment.duration,
                segment.reason, segment.method)
            if segment.warp is not None:
                add(segment.warp.tau, segment.warp.s, segment.warp.slope)
            rotation = getattr(segment, 'rotation', 0.0)  # a TurnedSegment's frame
            if rotation:
                add('rotation', rotation)
        add(self.effort, self.reason, self.closed_loop_gain, self.min_chart_margin)
        return digest.hexdigest()

    def to_dict(self) -> dict:
        """Return a JSON-able summary (see msg_schemas/ for its schema)."""
        return {
            'trailers': self.trailers,
            'mode': self.mode,
            'hitch_length': self.hitch_length,
            'start': [float(v) for v in self.start],
            'goal': [float(v) for v in self.goal],
            'duration': float(self.duration),
            'segments': [{
                'pattern': seg.pattern,
                'base': [float(v) for v in seg.to_physical(seg.chart.base)],
                't_start': float(seg.t_start),
                't_end': float(seg.t_end),
                'u1': [float(v) for v in seg.coefficients[0]],
                'u2': [float(v) for v in seg.coefficients[1]],
                'basis': 'shifted-chebyshev',
                'time_warp': seg.warp.to_dict() if seg.warp is not None else None,
                'method': seg.method,
                'reason': seg.reason,
            } for seg in self.segments],
            'singular_crossings': [{'joint': c.joint, 't': float(c.t)}
                                   for c in self.singular_crossings],
            'effort': float(self.effort),
            'min_chart_margin': float(self.min_chart_margin),
            'predicted_final_error': float(self.predicted_final_error),
            'planning_time_s': float(self.planning_time),
            'max_hitch_angle': float(self.max_hitch_angle),
            'closed_loop_gain': (float(self.closed_loop_gain)
                                 if math.isfinite(self.closed_loop_gain) else None),
            'search_steps': int(self.search_steps),
            'digest': self.digest(),
            'reason': self.reason,
        }
