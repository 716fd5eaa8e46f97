"""Distances between configurations and the hitch angles along a path.

Unit-model or physical configurations (ξ1, ξ2, θ0, …, θn), shape (n + 3,): positions
compared as they are, angles modulo 2π.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ['configuration_error', 'max_hitch', 'wrap']


def wrap(angle: np.ndarray | float) -> np.ndarray | float:
    """Reduce angles (rad) to [−π, π)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def configuration_error(a: np.ndarray, b: np.ndarray) -> float:
    """Return the max-norm distance of two configurations (m, and rad mod 2π)."""
    return float(max(np.max(np.abs(a[:2] - b[:2])),
                     np.max(np.abs(wrap(a[2:] - b[2:])))))


def max_hitch(zeta: np.ndarray, reference: np.ndarray) -> float:
    """Return the largest |θ_i − θ_{i−1}| along a continuous path, measured from ``reference``.

    The path's hitch angles (``zeta``, shape (m, n + 3)) are continuous in the chart;
    they are shifted so that the reference configuration's hitches lie in [−π, π).
    Reaching π means a fold.
    """
    if zeta.shape[-1] <= 3:
        return 0.0
    hitch = np.diff(zeta[:, 2:], axis=1)
    ref = np.diff(reference[2:])
    shifted = hitch - ref + wrap(ref)
    return float(np.max(np.abs(shifted)))
