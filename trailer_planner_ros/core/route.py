"""Way points along a feasible motion: driving forward until the train is straight.

The chains of :mod:`.planner` cut the straight line between two configurations in
(ξ, θ0, hitch angles). That line is not a motion of the trailer system, and for four or
more trailers its pieces are far from any: in the chart of a span, the top KR
coordinates (derivatives of the last trailer's path of order up to n + 1) differ by
hundreds between the span's ends while the axle moves by a fraction of a metre, and the
minimal controls that join them are too violent for double precision. Halving the span
does not cure it: the halves join configurations that no short motion joins either.

Way points on an actual motion do not have this defect: consecutive points are joined
by a short feasible path, so the KR coordinates between them change as little as the
path is short. The motion used here needs no planning: the car drives forward (v2 = 1 on
the unit model) and steers towards the mean heading of its trailers, v1 = −k (θn − θ̄)
with θ̄ = (θ0 + … + θ_{n−1}) / n (continuous angles) and k = :data:`STEERING_GAIN`, and
the trailers align behind it (forward motion is the stable direction of the n-trailer).
With the wheel held straight instead (v1 = 0), a strongly bent train often folds a hitch
on the way: 27 of 200 random four-trailer and 51 of 200 five-trailer configurations of
the issue's benchmark set (hitch angles in [−2, 2]); with this law none of them folds,
and the trains are straight after 4 to 5 hitch lengths in the median instead of 7 to 8
(measured; n = 1 … 3: none folds either). A plan from
``start`` to ``goal`` can then go start → (forward) → the straightened start → (a
chain between two almost straight trains) → the straightened goal → (the goal's forward
motion run backwards) → goal, every span a short one.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.integrate import solve_ivp

from .errors import ConfigurationError
from .model import raw_velocity
from .pattern import validate_configuration

__all__ = ['ForwardPath', 'STEERING_GAIN', 'drive_forward', 'forward_curvature',
           'forward_way_points', 'forward_motion']

#: Gain k of the forward steering law v1 = −k (θn − θ̄) v2 (1/hitch length). Measured on
#: the 400 four- and five-trailer configurations above: k = 0 folds 78, k = 1 folds 16,
#: k = 3 folds 1, k = 5 folds none.
STEERING_GAIN = 5.0


@dataclass(frozen=True)
class ForwardPath:
    """Way points of a forward motion under the steering law (unit model, L = 1).

    Attributes
    ----------
    points : numpy.ndarray, shape (m, n + 3)
        Configurations every ``step`` of travel, the first one the initial configuration,
        the last one where the train counts as straight (or at the travel limit).
    distance : float
        Distance travelled by the car to the last point, in hitch lengths.
    straightness : float
        Largest |θ_i − θ_{i−1}| at the last point (rad, reduced to [−π, π)).
    fold_joint : int or None
        The first joint i (1-based, θ_i − θ_{i−1}) whose hitch angle passed ±π on the way
        (a physical fold), or None.
    """

    points: np.ndarray
    distance: float
    straightness: float
    fold_joint: int | None


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


def forward_curvature(zeta: np.ndarray) -> np.ndarray:
    """Return the yaw rate per unit speed of the forward steering law, v1 / v2.

    κ(ζ) = −k (θn − θ̄), θ̄ the mean of θ0 … θ_{n−1} (continuous angles, not wrapped: a
    train wound by more than π is unwound the way it is wound), k = :data:`STEERING_GAIN`.
    A function of the configuration only, so the motion driven backwards (v2 < 0, v1 =
    κ v2) retraces the forward one. ``zeta`` of shape (..., n + 3) with n ≥ 1; the result
    of shape (...), in rad per hitch length.
    """
    z = np.asarray(zeta, dtype=float)
    return -STEERING_GAIN * (z[..., -1] - np.mean(z[..., 2:-1], axis=-1))


def _steered(y: np.ndarray) -> np.ndarray:
    # The mean by a plain sum: np.mean costs several microseconds per call here.
    mean = sum(y[2:-1]) / (y.size - 3) if y.size > 3 else y[-1]
    return raw_velocity(y, -STEERING_GAIN * (y[-1] - mean), 1.0, 1.0)


def _integrate(z: np.ndarray, distance: float):
    solution = solve_ivp(lambda _t, y: _steered(y), (0.0, distance), z,
                         method='DOP853', rtol=1e-9, atol=1e-9, dense_output=True)
    if not solution.success or not np.all(np.isfinite(solution.y)):
        raise ConfigurationError(f'forward motion from the configuration could not be '
                                 f'integrated: {solution.message}')
    return solution


def drive_forward(zeta: np.ndarray, distance: float) -> np.ndarray:
    """Return the configuration after the car drives ``distance`` forward, steered.

    Unit model (distance in hitch lengths, > 0); ``zeta`` and the result have shape
    (n + 3,), with continuous (unwrapped) angles.
    """
    if not (math.isfinite(distance) and distance > 0.0):
        raise ConfigurationError(f'distance must be positive and finite, got {distance!r}')
    return _integrate(np.asarray(zeta, dtype=float), distance).y[:, -1]


def forward_motion(zeta: np.ndarray, distance: float, s: np.ndarray, reverse: bool = False
                   ) -> np.ndarray:
    """Sample the forward motion from ``zeta`` over ``distance`` at normalised times ``s``.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (n + 3,)
        Unit-model configuration where the motion starts.
    distance : float
        Travel in hitch lengths (> 0); the motion on s ∈ [0, 1] has speed v2 = distance.
    s : numpy.ndarray, shape (m,)
        Normalised times in [0, 1].
    reverse : bool
        Sample the motion backwards (from its end at s = 0 to ``zeta`` at s = 1, speed
        v2 = −distance).

    Returns
    -------
    numpy.ndarray, shape (m, n + 3)
    """
    if not (math.isfinite(distance) and distance > 0.0):
        raise ConfigurationError(f'distance must be positive and finite, got {distance!r}')
    travel = distance * (1.0 - s if reverse else s)
    return _integrate(np.asarray(zeta, dtype=float), distance).sol(travel).T


def forward_way_points(zeta: np.ndarray, step: float = 0.5, straight: float = 0.05,
                       max_distance: float | None = None) -> ForwardPath:
    """Drive forward from ``zeta``, steered, until every hitch angle is below ``straight``.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (n + 3,)
        Unit-model configuration (ξ in hitch lengths, angles in rad).
    step : float
        Travel between way points, in hitch lengths (> 0).
    straight : float
        The train counts as straight when every |θ_i − θ_{i−1}| ≤ ``straight`` (rad, > 0).
    max_distance : float, optional
        Most travel, in hitch lengths; by default 6 (n + 1), the length of six trains.

    Returns
    -------
    ForwardPath

    Raises
    ------
    ConfigurationError
        A malformed configuration or parameter, or a failed integration.
    """
    z0 = validate_configuration(zeta, name='configuration')
    n = z0.size - 3
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0.0):
        raise ConfigurationError(f'step must be a positive number of hitch lengths, got '
                                 f'{step!r}')
    if not (isinstance(straight, (int, float)) and math.isfinite(straight) and straight > 0.0):
        raise ConfigurationError(f'straight must be a positive angle in rad, got {straight!r}')
    limit = 6.0 * (n + 1) if max_distance is None else float(max_distance)
    if not (math.isfinite(limit) and limit > 0.0):
        raise ConfigurationError(f'max_distance must be positive and finite, got '
                                 f'{max_distance!r}')
    start_hitch = np.diff(z0[2:])
    offset = _wrap(start_hitch) - start_hitch  # continuous hitch angles, start in [−π, π)

    # Step 1: integrate forward in pieces of `step`, stopping once the train is straight.
    # The car's speed is 1, so time is travel.
    points = [z0]
    fold_joint: int | None = None
    z = z0
    travelled = 0.0
    while True:
        # Straightness needs the hitch angles reduced to [−π, π) only; the continuous
        # ones (with the offset) are for the fold test below.
        if n == 0 or float(np.max(np.abs(_wrap(np.diff(z[2:]))))) <= straight \
                or travelled >= limit:
            break
        solution = _integrate(z, step)
        # Step 2: a hitch that passes ±π on the way is a fold; keep its first joint.
        if fold_joint is None:
            inner = solution.sol(np.linspace(0.0, step, 17))
            continuous = np.diff(inner[2:], axis=0) + offset[:, None]
            folded = np.nonzero(np.max(np.abs(continuous), axis=1) >= math.pi)[0]
            if folded.size:
                fold_joint = int(folded[0]) + 1
        z = solution.y[:, -1]
        travelled += step
        points.append(z)
    last_hitch = _wrap(np.diff(z[2:])) if n else np.zeros(0)
    straightness = float(np.max(np.abs(last_hitch))) if n else 0.0
    return ForwardPath(np.array(points), travelled, straightness, fold_joint)
