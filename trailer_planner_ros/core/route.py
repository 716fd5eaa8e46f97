"""Way points along a feasible motion: driving forward until the train is straight.

The chains of :mod:`.chain` cut the straight line between two configurations in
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
on the way; steering towards the mean heading folds none of the random benchmark's
configurations (hitch angles in [−2, 2]) and straightens the trains sooner
(docs/tuning.md, ``STEERING_GAIN``). A plan from
``start`` to ``goal`` can then go start → (forward) → the straightened start → (a
chain between two almost straight trains) → the straightened goal → (the goal's forward
motion run backwards) → goal, every span a short one.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from .distance import wrap
from .errors import ConfigurationError
from .model import raw_velocity
from .pattern import validate_configuration

__all__ = ['ForwardPath', 'LineTracking', 'MeanHeading', 'STEERING_GAIN', 'SteeringLaw',
           'car_position', 'drive_forward', 'forward_curvature', 'forward_motion',
           'forward_way_points', 'track_line']

#: Gain k of the forward steering law v1 = −k (θn − θ̄) v2 (1/hitch length): the
#: smallest of the gains tried under which no configuration of the random benchmark
#: folds a hitch (docs/tuning.md).
STEERING_GAIN = 5.0


@dataclass(frozen=True)
class ForwardPath:
    """Way points of a forward motion under a steering law (unit model, L = 1).

    Attributes
    ----------
    points : numpy.ndarray, shape (m, n + 3)
        Configurations every ``step`` of travel, the first one the initial configuration,
        the last one where the motion's goal is met (or at the travel limit).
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


def car_position(zeta: np.ndarray) -> np.ndarray:
    """Return the car's axle, ξ plus one hitch length along each trailer's heading.

    Unit model; ``zeta`` of shape (..., n + 3), the result of shape (..., 2).
    """
    z = np.asarray(zeta, dtype=float)
    bodies = z[..., 2:-1]
    return z[..., :2] + np.stack([np.sum(np.cos(bodies), axis=-1),
                                  np.sum(np.sin(bodies), axis=-1)], axis=-1)


class SteeringLaw:
    """A yaw rate per unit speed κ(ζ) = v1 / v2 of the car, driving forward.

    A function of the configuration only, so the motion driven backwards (v2 < 0,
    v1 = κ v2) retraces the forward one.
    """

    def curvature(self, zeta: np.ndarray) -> np.ndarray:
        """Return κ(ζ), rad per hitch length; ``zeta`` (..., n + 3) → shape (...)."""
        raise NotImplementedError

    def field(self) -> Callable[[float, np.ndarray], np.ndarray]:
        """Return the unit-speed right-hand side ζ' (travel as time) for an integrator."""
        return lambda _t, y: raw_velocity(y, float(self.curvature(y)), 1.0, 1.0)


@dataclass(frozen=True)
class MeanHeading(SteeringLaw):
    """The straightening law: steer towards the trailers' mean heading.

    κ(ζ) = −k (θn − θ̄), θ̄ the mean of θ0 … θ_{n−1} (continuous angles, not wrapped: a
    train wound by more than π is unwound the way it is wound).
    """

    gain: float = STEERING_GAIN

    def curvature(self, zeta: np.ndarray) -> np.ndarray:
        z = np.asarray(zeta, dtype=float)
        if z.shape[-1] == 3:
            return np.zeros(z.shape[:-1])
        return -self.gain * (z[..., -1] - np.mean(z[..., 2:-1], axis=-1))

    def field(self) -> Callable[[float, np.ndarray], np.ndarray]:
        gain = self.gain

        def velocity(_t: float, y: np.ndarray) -> np.ndarray:
            # The mean by a plain sum: np.mean costs several microseconds per call here.
            mean = sum(y[2:-1]) / (y.size - 3) if y.size > 3 else y[-1]
            return raw_velocity(y, -gain * (y[-1] - mean), 1.0, 1.0)
        return velocity


@dataclass(frozen=True)
class LineTracking(SteeringLaw):
    """Steer the car onto a straight line and along it, in the line's direction.

    The car's lateral offset e from the line (through ``point``, direction ``heading``;
    e > 0 on its left) sets the heading it aims for, ψ = heading − atan(e / look_ahead),
    and κ = −gain · (θn − ψ) (the difference reduced to [−π, π)), clipped to
    ±``max_curvature``: far from the line the car heads for it at right angles, on it
    the train straightens behind the car (forward motion is stable), and a train that
    faces the other way turns round on a circle of radius 1 / ``max_curvature``.

    Attributes
    ----------
    point : tuple of float
        A point of the line (unit model), where the car of the target train is.
    heading : float
        Direction of the line, rad.
    look_ahead : float
        Hitch lengths (> 0).
    gain : float
        1/hitch length (> 0).
    max_curvature : float
        Largest |κ| (> 0): a circle the whole train can follow needs a radius above
        √n hitch lengths; the route uses 1 / √(n + 1).
    """

    point: tuple[float, float]
    heading: float
    look_ahead: float = 2.0
    gain: float = 3.0
    max_curvature: float = 0.5

    def offset_and_along(self, zeta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the car's lateral offset from the line and its position along it."""
        rel = car_position(zeta) - np.asarray(self.point)
        c, s = math.cos(self.heading), math.sin(self.heading)
        return -s * rel[..., 0] + c * rel[..., 1], c * rel[..., 0] + s * rel[..., 1]

    def error(self, zeta: np.ndarray) -> np.ndarray:
        """Return max(|lateral offset|, |θ_i − heading| for every body) (m and rad)."""
        z = np.asarray(zeta, dtype=float)
        offset, _ = self.offset_and_along(z)
        angles = np.abs(wrap(z[..., 2:] - self.heading))
        return np.maximum(np.abs(offset), np.max(angles, axis=-1))

    def curvature(self, zeta: np.ndarray) -> np.ndarray:
        z = np.asarray(zeta, dtype=float)
        offset, _ = self.offset_and_along(z)
        aim = self.heading - np.arctan(offset / self.look_ahead)
        return np.clip(-self.gain * wrap(z[..., -1] - aim), -self.max_curvature,
                       self.max_curvature)


_STRAIGHTENING = MeanHeading()


def forward_curvature(zeta: np.ndarray) -> np.ndarray:
    """Return κ(ζ) = v1 / v2 of the straightening law (:class:`MeanHeading`).

    Gain :data:`STEERING_GAIN`; ``zeta`` (..., n + 3) with n ≥ 1 → shape (...), rad per
    hitch length.
    """
    return _STRAIGHTENING.curvature(zeta)


def _integrate(z: np.ndarray, distance: float, law: SteeringLaw):
    from scipy.integrate import solve_ivp  # on first use (see model.simulate)
    solution = solve_ivp(law.field(), (0.0, distance), z,
                         method='DOP853', rtol=1e-9, atol=1e-9, dense_output=True)
    if not solution.success or not np.all(np.isfinite(solution.y)):
        raise ConfigurationError(f'forward motion from the configuration could not be '
                                 f'integrated: {solution.message}')
    return solution


def drive_forward(zeta: np.ndarray, distance: float, law: SteeringLaw | None = None
                  ) -> np.ndarray:
    """Return the configuration after the car drives ``distance`` forward, steered.

    Unit model (distance in hitch lengths, > 0); ``zeta`` and the result have shape
    (n + 3,), with continuous (unwrapped) angles; ``law`` by default the straightening
    law.
    """
    if not (math.isfinite(distance) and distance > 0.0):
        raise ConfigurationError(f'distance must be positive and finite, got {distance!r}')
    return _integrate(np.asarray(zeta, dtype=float), distance,
                      law or _STRAIGHTENING).y[:, -1]


def forward_motion(zeta: np.ndarray, distance: float, s: np.ndarray, reverse: bool = False,
                   law: SteeringLaw | None = None) -> np.ndarray:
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
    law : SteeringLaw, optional
        By default the straightening law (:class:`MeanHeading`).

    Returns
    -------
    numpy.ndarray, shape (m, n + 3)
    """
    if not (math.isfinite(distance) and distance > 0.0):
        raise ConfigurationError(f'distance must be positive and finite, got {distance!r}')
    travel = distance * (1.0 - s if reverse else s)
    return _integrate(np.asarray(zeta, dtype=float), distance,
                      law or _STRAIGHTENING).sol(travel).T


def _check_positive(value: object, name: str, what: str) -> float:
    if not (isinstance(value, (int, float)) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0.0):
        raise ConfigurationError(f'{name} must be a positive {what}, got {value!r}')
    return float(value)


def _travel_limit(max_distance: float | None, default: float) -> float:
    """Return the most travel: ``max_distance`` (positive and finite) or ``default``."""
    limit = default if max_distance is None else float(max_distance)
    if not (math.isfinite(limit) and limit > 0.0):
        raise ConfigurationError(f'max_distance must be positive and finite, got '
                                 f'{max_distance!r}')
    return limit


def _drive_until(z0: np.ndarray, law: SteeringLaw, step: float, limit: float,
                 done: Callable[[np.ndarray, float], bool]) -> ForwardPath:
    """Return way points every ``step`` of forward travel under ``law``.

    Until ``done(ζ, travel)`` or the travel ``limit``; a hitch passing ±π on the way is
    reported as a fold.
    """
    n = z0.size - 3
    start_hitch = np.diff(z0[2:])
    offset = wrap(start_hitch) - start_hitch  # continuous hitch angles, start in [−π, π)
    points = [z0]
    fold_joint: int | None = None
    z = z0
    travelled = 0.0
    while not (done(z, travelled) or travelled >= limit):
        solution = _integrate(z, step, law)
        # A hitch that passes ±π on the way is a fold; keep its first joint.
        if fold_joint is None:
            inner = solution.sol(np.linspace(0.0, step, 17))
            continuous = np.diff(inner[2:], axis=0) + offset[:, None]
            folded = np.nonzero(np.max(np.abs(continuous), axis=1) >= math.pi)[0]
            if folded.size:
                fold_joint = int(folded[0]) + 1
        z = solution.y[:, -1]
        travelled += step
        points.append(z)
    last_hitch = wrap(np.diff(z[2:])) if n else np.zeros(0)
    straightness = float(np.max(np.abs(last_hitch))) if n else 0.0
    return ForwardPath(np.array(points), travelled, straightness, fold_joint)


def forward_way_points(zeta: np.ndarray, step: float = 0.5, straight: float = 0.05,
                       max_distance: float | None = None,
                       law: SteeringLaw | None = None) -> ForwardPath:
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
    law : SteeringLaw, optional
        The steering law; by default :class:`MeanHeading` with :data:`STEERING_GAIN`.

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
    step = _check_positive(step, 'step', 'number of hitch lengths')
    straight = _check_positive(straight, 'straight', 'angle in rad')
    limit = _travel_limit(max_distance, 6.0 * (n + 1))
    if law is not None and not isinstance(law, SteeringLaw):
        raise ConfigurationError(f'law must be a SteeringLaw, got {type(law).__name__}')

    # Integrate forward in pieces of `step` (the car's speed is 1, so time is travel),
    # stopping once the train is straight: the hitch angles reduced to [−π, π) are all
    # small (the continuous ones are for the fold test).
    def straightened(z: np.ndarray, _travelled: float) -> bool:
        return n == 0 or float(np.max(np.abs(wrap(np.diff(z[2:]))))) <= straight

    return _drive_until(z0, _STRAIGHTENING if law is None else law, step, limit, straightened)


def track_line(zeta: np.ndarray, law: LineTracking, step: float = 2.0,
               tolerance: float = 1e-2, behind: float = 4.0,
               max_distance: float | None = None) -> ForwardPath:
    """Drive forward from ``zeta`` under ``law`` until the train lies on its line.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (n + 3,)
        Unit-model configuration, usually a straight train.
    law : LineTracking
        The line and the gains.
    step : float
        Travel between way points, in hitch lengths (> 0).
    tolerance : float
        Stop once :meth:`LineTracking.error` ≤ ``tolerance`` (m and rad, > 0) ...
    behind : float
        ... and the car is at most ``behind`` hitch lengths before the line's point
        (≥ 0), so that the train there can be joined to a train further along the line.
    max_distance : float, optional
        Most travel, in hitch lengths; by default 12 (n + 1).

    Returns
    -------
    ForwardPath

    Raises
    ------
    ConfigurationError
        A malformed configuration or parameter, or a failed integration.
    """
    z0 = validate_configuration(zeta, name='configuration')
    if not isinstance(law, LineTracking):
        raise ConfigurationError(f'law must be a LineTracking, got {type(law).__name__}')
    step = _check_positive(step, 'step', 'number of hitch lengths')
    tolerance = _check_positive(tolerance, 'tolerance', 'number')
    if not (isinstance(behind, (int, float)) and math.isfinite(behind) and behind >= 0.0):
        raise ConfigurationError(f'behind must be a number >= 0, got {behind!r}')
    limit = _travel_limit(max_distance, 12.0 * (z0.size - 2))

    def on_line(z: np.ndarray, _travelled: float) -> bool:
        _, along = law.offset_and_along(z)
        return float(law.error(z)) <= tolerance and float(along) >= -behind

    return _drive_until(z0, law, step, limit, on_line)
