"""The checks every planned path passes: finite commands, margin, fold and closed-loop gain.

Each check counts its work against the search budget (:func:`.budget.spend`, in
:func:`.budget.check_units`) and raises :class:`.failures.SearchFailure` when the path
fails it, so that a strategy tries the next candidate.
"""

from __future__ import annotations

import math

import numpy as np

from .budget import check_units, spend
from .chart import Chart
from .distance import max_hitch
from .failures import Failure, SearchFailure
from .quadrature import KRTrajectory
from .segment import Segment
from .sensitivity import SAMPLES as GAIN_SAMPLES, closed_loop_gain
from .settings import SETTINGS

__all__ = ['charge', 'check_gain', 'check_margin', 'check_no_fold', 'end_floor',
           'grid_quality', 'GAIN_SAMPLES', 'GRID_MARGIN_SHORTCUT']


def charge(chart: Chart, samples: int) -> None:
    """Count a check of a path on ``samples`` points against the search budget."""
    spend(check_units(chart.functions.core_size, samples))


def end_floor(chart: Chart, za: np.ndarray, zb: np.ndarray,
              accept_margin: float = SETTINGS.accept_margin) -> float:
    """Return the margin a path from za to zb in ``chart`` is held to.

    ``accept_margin``, or half the smaller margin of its end points where they lie
    closer to the chart's boundary.
    """
    return min(accept_margin, 0.5 * float(np.min(chart.margins(np.stack([za, zb])))))


#: Smallest margin that :func:`grid_quality` takes, when given a floor, from the
#: inverse chart's own feedback levels (:meth:`.chart.Chart.psi_feedback`, which
#: evaluates the commands too) instead of :meth:`.chart.Chart.margins` at ψ(x) (a second
#: compiled pass). The two differ by rounding, far less than this bound
#: (docs/minimal_speed.md), so that above it and twice the floor both lie above the floor.
GRID_MARGIN_SHORTCUT = 1e-3


def grid_quality(chart: Chart, trajectory: KRTrajectory,
                 samples: int = SETTINGS.grid_samples, floor: float | None = None
                 ) -> tuple[bool, float]:
    """Return (commands finite, smallest margin) of a candidate on a grid of ``samples``.

    The margin is :meth:`.chart.Chart.margins`' at ψ(x). With a ``floor`` the caller
    only compares it with, a margin above :data:`GRID_MARGIN_SHORTCUT` and twice the
    floor is instead the one the inverse chart evaluates with the commands: equal to
    rounding, and on the same side of the floor.
    """
    charge(chart, samples)
    x, u1, u2 = trajectory.state_and_controls(np.linspace(0.0, 1.0, samples))
    zeta, nu, eta, mu, margins = chart.psi_feedback(x, margins=floor is not None)
    with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
        v2 = u2 / mu
        v1 = (u1 - eta * v2) / nu
    finite = bool(np.all(np.isfinite(v1)) and np.all(np.isfinite(v2)))
    if margins is not None and floor is not None:
        margin = float(np.min(margins))
        if margin >= max(GRID_MARGIN_SHORTCUT, 2.0 * floor):
            return finite, margin
    return finite, float(np.min(chart.margins(zeta)))


def check_margin(chart: Chart, trajectory: KRTrajectory, floor: float,
                 samples: int = SETTINGS.check_samples) -> float:
    """Return a path's smallest chart margin; raise SearchFailure below ``floor``.

    The margin is checked on a grid of ``samples`` and refined around its minimum
    (:meth:`.segment.Segment.min_margin`).
    """
    charge(chart, samples)
    margin = Segment(chart, trajectory, 0.0, 1.0, 1.0, '', '').min_margin(samples)[0]
    if not margin >= floor:
        raise SearchFailure(Failure(
            'margin', f'the path in chart {chart.pattern} comes within margin {margin:.3g} '
            f'of the chart boundary (at least {floor:.3g} is needed for a well-conditioned '
            'closed loop)', chart=chart.pattern))
    return margin


def check_gain(chart: Chart, trajectory: KRTrajectory, samples: int = GAIN_SAMPLES,
               bound: float = SETTINGS.max_closed_loop_gain) -> float:
    """Return a segment's closed-loop gain; raise SearchFailure above ``bound``.

    On a grid of ``samples`` (:func:`.sensitivity.closed_loop_gain`).
    """
    charge(chart, samples)
    gain = closed_loop_gain([(chart, trajectory)], samples)
    if not gain <= bound:
        raise SearchFailure(Failure(
            'gain', f'the closed loop of the path in chart {chart.pattern} amplifies a '
            f'perturbation by {gain:.3g} (at most {bound:g} is accepted: a rounding error '
            f'of 1e-12 would miss the end of the segment by more than {1e-12 * bound:g})',
            chart=chart.pattern))
    return gain


def check_no_fold(chart: Chart, trajectory: KRTrajectory, za: np.ndarray,
                  samples: int = SETTINGS.check_samples) -> None:
    """Raise SearchFailure when a planned path folds a hitch (|θ_i − θ_{i−1}| ≥ π)."""
    s = np.linspace(0.0, 1.0, samples)
    if max_hitch(chart.psi(trajectory(s)), za) >= math.pi:
        raise SearchFailure(Failure(
            'fold', f'the path in chart {chart.pattern} folds a hitch through +-pi '
            '(trailer against the body in front)', chart=chart.pattern))
