"""Kinematic model of a car towing n trailers (paper §3, trailer-control-system).

State ζ = (ξ1, ξ2, θ0, …, θn): (ξ1, ξ2) the midpoint of the last trailer's axle (m),
θ0 the last trailer's heading, θn the car's heading (rad, REP-103: counter-clockwise
from the ξ1 axis). Controls v1 = car yaw rate (rad/s) and v2 = car speed (m/s).

The paper's recursion τ1^n = ∂/∂θn, τ2^n = s_n τ1^{n−1} + c_n τ2^{n−1}, with
s_i = sin(θi − θ_{i−1}), c_i = cos(θi − θ_{i−1}), unrolls to

    ξ1' = P_1 cos θ0 v2,   ξ2' = P_1 sin θ0 v2,
    θ_{k−1}' = s_k P_{k+1} v2 / L  (k = 1..n),   θn' = v1,

where P_k = c_k c_{k+1} … c_n (P_{n+1} = 1). The paper's model is L = 1; a hitch
length L is the same system in the length unit L (ξ/L, v2/L), which is what the
division by L above implements.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike

from .errors import ConfigurationError
from .pattern import MAX_MAGNITUDE, MAX_TRAILERS, float_array, validate_configuration

__all__ = [
    'vector_fields',
    'velocity',
    'simulate',
    'simulate_commands',
    'Trajectory',
    'MAX_EVALUATIONS',
    'MAX_SAMPLES',
]

#: Most right-hand-side evaluations of one integration (:func:`simulate`, each interval
#: of :func:`simulate_commands`, each segment of :func:`.execution.execute`): bounds the
#: work of an endless, stiff or diverging integration to seconds. The violent minimal
#: plan of the paper's Figure 1 needs about 5000 at rtol = atol = 1e-12.
MAX_EVALUATIONS = 100_000

#: Most output samples of one integration call.
MAX_SAMPLES = 1_000_000

#: Smallest relative tolerance :func:`scipy.integrate.solve_ivp` accepts (100 ε).
_RTOL_FLOOR = 100 * np.finfo(float).eps


def _check_hitch_length(hitch_length: float) -> float:
    try:
        length = float(hitch_length)
    except (TypeError, ValueError):
        length = math.nan
    if not np.isfinite(length) or length <= 0.0 or not math.isfinite(1.0 / length):
        raise ConfigurationError(f'hitch_length must be a positive finite length in m (not '
                                 f'subnormal), got {hitch_length!r}')
    return length


def _number(value: object, name: str) -> float:
    """Return ``value`` as a float, or raise ConfigurationError naming ``name``."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ConfigurationError(f'{name} must be a number, got {value!r}')
    try:
        return float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError, OverflowError):
        raise ConfigurationError(f'{name} must be a number, got {value!r}') from None


def check_tolerances(rtol: float, atol: float) -> tuple[float, float]:
    """Check integrator tolerances: finite, rtol >= 100 ε (scipy's floor), atol >= 0.

    Raises
    ------
    ConfigurationError
        Otherwise.
    """
    r, a = _number(rtol, 'rtol'), _number(atol, 'atol')
    if not (math.isfinite(r) and r >= _RTOL_FLOOR):
        raise ConfigurationError(f'rtol must be a finite number >= {_RTOL_FLOOR:.3g}, got '
                                 f'{rtol!r}')
    if not (math.isfinite(a) and a >= 0.0):
        raise ConfigurationError(f'atol must be a finite number >= 0, got {atol!r}')
    return r, a


def check_samples(samples: object, name: str = 'samples') -> int:
    """Check a sample count: an integer in 2..:data:`MAX_SAMPLES`.

    Raises
    ------
    ConfigurationError
        Otherwise.
    """
    ok = not isinstance(samples, (bool, np.bool_))
    if ok:
        try:
            count = int(samples)  # type: ignore[call-overload]
            ok = count == samples and 2 <= count <= MAX_SAMPLES
        except (TypeError, ValueError, OverflowError):
            ok = False
    if not ok:
        raise ConfigurationError(f'{name} must be an integer in 2..{MAX_SAMPLES}, got '
                                 f'{samples!r}')
    return count


class _Exhausted(Exception):
    """Raised inside an integration when its evaluation budget is spent."""


def integrate(rhs: Callable[[float, np.ndarray], np.ndarray], t_span: tuple[float, float],
              z0: np.ndarray, t_eval: np.ndarray | None, rtol: float, atol: float,
              max_step: float = np.inf, what: str = 'simulation'
              ) -> tuple[np.ndarray, np.ndarray]:
    """Integrate with DOP853 in :data:`MAX_EVALUATIONS` evaluations; return (t, y).

    ``y`` has shape (N, m). Floating-point warnings inside the integrator are
    suppressed: a diverging integration fails or ends in non-finite states, both
    reported.

    Raises
    ------
    ConfigurationError
        The budget is exhausted, the integrator fails, or the state is not finite.
    """
    budget = int(MAX_EVALUATIONS)
    left = [budget]

    def counted(t: float, z: np.ndarray) -> np.ndarray:
        left[0] -= 1
        if left[0] < 0:
            raise _Exhausted
        return rhs(t, z)

    # (scipy.integrate is imported on first use: it takes longer to import than a
    # minimal plan takes to compute, and a plan needs it only to integrate.)
    from scipy.integrate import solve_ivp
    try:
        with np.errstate(all='ignore'):
            sol = solve_ivp(counted, t_span, z0, method='DOP853', t_eval=t_eval, rtol=rtol,
                            atol=atol, max_step=max_step)
    except _Exhausted:
        raise ConfigurationError(
            f'{what} needs more than {budget} right-hand-side evaluations (a very '
            f'long, violent or diverging integration); refusing to go on') from None
    if not sol.success:
        raise ConfigurationError(f'{what} failed: {sol.message}')
    if not np.all(np.isfinite(sol.y)):
        raise ConfigurationError(f'{what} diverged to a non-finite state')
    return sol.t, sol.y


def vector_fields(zeta: np.ndarray, hitch_length: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate τ1^n and τ2^n at one or many configurations.

    Parameters
    ----------
    zeta : array_like, shape (..., n + 3)
        Configurations (m, rad); any leading batch shape.
    hitch_length : float
        L in m (> 0).

    Returns
    -------
    tau1, tau2 : numpy.ndarray, shape (..., n + 3)
        The two vector fields, so that ζ' = tau1 v1 + tau2 v2.

    Raises
    ------
    ConfigurationError
        Not numbers, a last axis shorter than 3 or longer than
        :data:`.pattern.MAX_TRAILERS` + 3, non-finite entries or angles beyond
        :data:`.pattern.MAX_MAGNITUDE` rad; a bad hitch length.
    """
    length = _check_hitch_length(hitch_length)
    z = float_array(zeta, 'configuration array')
    if z.ndim < 1 or not 3 <= z.shape[-1] <= MAX_TRAILERS + 3:
        raise ConfigurationError(f'configuration array must end in an axis of length 3..'
                                 f'{MAX_TRAILERS + 3} (at most {MAX_TRAILERS} trailers), got '
                                 f'shape {z.shape}')
    if not np.all(np.isfinite(z)):
        raise ConfigurationError('configuration array has non-finite entries')
    if np.any(np.abs(z[..., 2:]) > MAX_MAGNITUDE):
        raise ConfigurationError(f'configuration array has angles beyond +-{MAX_MAGNITUDE:g} '
                                 f'rad')
    return _fields(z, length)


def _fields(z: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray]:
    """τ1, τ2 without validation (the integrators' trial stages may be non-finite)."""
    n = z.shape[-1] - 3
    theta = z[..., 2:]
    tau1 = np.zeros_like(z)
    tau1[..., -1] = 1.0
    tau2 = np.zeros_like(z)
    # Walk from the car back to the last trailer, accumulating P_{k+1} = c_{k+1}…c_n.
    product = np.ones(z.shape[:-1])
    for k in range(n, 0, -1):
        hitch = theta[..., k] - theta[..., k - 1]
        tau2[..., 2 + k - 1] = np.sin(hitch) * product / length
        product = product * np.cos(hitch)
    tau2[..., 0] = product * np.cos(theta[..., 0])
    tau2[..., 1] = product * np.sin(theta[..., 0])
    return tau1, tau2


def velocity(zeta: np.ndarray, v1: float | np.ndarray, v2: float | np.ndarray,
             hitch_length: float = 1.0) -> np.ndarray:
    """Return ζ' = τ1 v1 + τ2 v2, shape (..., n + 3).

    Raises
    ------
    ConfigurationError
        As :func:`vector_fields`; commands that are not finite numbers, do not
        broadcast against the configurations, or give an overflowing velocity.
    """
    tau1, tau2 = vector_fields(zeta, hitch_length)
    w1, w2 = float_array(v1, 'yaw rate v1'), float_array(v2, 'speed v2')
    if not (np.all(np.isfinite(w1)) and np.all(np.isfinite(w2))):
        raise ConfigurationError('commands v1, v2 must be finite')
    try:
        with np.errstate(over='ignore', invalid='ignore'):
            out = tau1 * w1[..., None] + tau2 * w2[..., None]
    except ValueError as exc:
        raise ConfigurationError(f'commands do not broadcast against the configurations: '
                                 f'{exc}') from None
    if not np.all(np.isfinite(out)):
        raise ConfigurationError('the velocity overflows (commands too large)')
    return out


def raw_velocity(z: np.ndarray, v1: float, v2: float, length: float) -> np.ndarray:
    """ζ' for one state without validation: the right-hand side inside an integrator.

    A trial stage may be non-finite; the integrator's error control rejects it, so
    this must not raise. ``z`` of shape (n + 3,), floats ``v1``, ``v2``, ``length``.
    """
    tau1, tau2 = _fields(z, length)
    return tau1 * v1 + tau2 * v2


@dataclass(frozen=True)
class Trajectory:
    """A simulated trajectory.

    Attributes
    ----------
    t : numpy.ndarray, shape (m,)
        Sample times in s.
    zeta : numpy.ndarray, shape (m, n + 3)
        Configurations at those times.
    """

    t: np.ndarray
    zeta: np.ndarray

    @property
    def final(self) -> np.ndarray:
        """The last configuration, shape (n + 3,)."""
        return self.zeta[-1]


def simulate(zeta0: ArrayLike,
             control: Callable[[float, np.ndarray], tuple[float, float]],
             duration: float, hitch_length: float = 1.0, rtol: float = 1e-10,
             atol: float = 1e-10, samples: int = 201, max_step: float = np.inf) -> Trajectory:
    """Integrate ζ' = τ1 v1 + τ2 v2 with a state feedback or open-loop control.

    Parameters
    ----------
    zeta0 : array_like, shape (n + 3,)
        Initial configuration.
    control : callable ``(t, zeta) -> (v1, v2)``
        Yaw rate (rad/s) and speed (m/s) at time t (s) and state ζ.
    duration : float
        Final time in s (> 0, finite).
    hitch_length : float
        L in m.
    rtol, atol : float
        Tolerances of :func:`scipy.integrate.solve_ivp` (DOP853): finite,
        rtol >= 100 ε, atol >= 0.
    samples : int
        Number of equally spaced output samples (2..:data:`MAX_SAMPLES`).
    max_step : float
        Largest integrator step in s (> 0; ``inf`` for none).

    Returns
    -------
    Trajectory

    Raises
    ------
    ConfigurationError
        Malformed arguments; ``control`` not returning two finite numbers; more than
        :data:`MAX_EVALUATIONS` evaluations; a failed or diverging integration.
    """
    z0 = validate_configuration(zeta0, name='initial configuration')
    length = _check_hitch_length(hitch_length)
    total = _number(duration, 'duration')
    if not math.isfinite(total) or total <= 0.0:
        raise ConfigurationError(f'duration must be positive and finite, got {duration!r}')
    rtol, atol = check_tolerances(rtol, atol)
    count = check_samples(samples)
    step = _number(max_step, 'max_step')
    if not step > 0.0:
        raise ConfigurationError(f'max_step must be positive (inf for none), got {max_step!r}')
    if not callable(control):
        raise ConfigurationError(f'control must be a callable (t, zeta) -> (v1, v2), got '
                                 f'{control!r}')

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        commands = control(t, z)
        try:
            v1, v2 = commands
            w1, w2 = float(v1), float(v2)
        except (TypeError, ValueError):
            raise ConfigurationError(f'control must return two numbers (v1, v2), got '
                                     f'{commands!r}') from None
        if not (math.isfinite(w1) and math.isfinite(w2)):
            raise ConfigurationError(f'control returned non-finite commands ({w1}, {w2}) at '
                                     f't = {t:.6g} s')
        return raw_velocity(z, w1, w2, length)

    t_eval = np.linspace(0.0, total, count)
    t, y = integrate(rhs, (0.0, total), z0, t_eval, rtol, atol, step)
    return Trajectory(t, y.T.copy())


def simulate_commands(zeta0: ArrayLike, times: ArrayLike, v1: ArrayLike,
                      v2: ArrayLike, hitch_length: float = 1.0, rtol: float = 1e-10,
                      atol: float = 1e-10) -> Trajectory:
    """Integrate a stamped sequence of piecewise-constant commands (zero-order hold).

    Command k, (v1[k], v2[k]), holds on [times[k], times[k + 1]); the last entry of
    ``times`` is the end time and has no command.

    Parameters
    ----------
    zeta0 : array_like, shape (n + 3,)
    times : array_like, shape (m + 1,)
        Strictly increasing stamps in s.
    v1, v2 : array_like, shape (m,)
        Yaw rates (rad/s) and speeds (m/s).
    hitch_length : float
        L in m.
    rtol, atol : float
        As :func:`simulate`.

    Returns
    -------
    Trajectory
        The configuration at every stamp, shape (m + 1, n + 3).

    Raises
    ------
    ConfigurationError
        Malformed arguments (not numbers, wrong lengths, non-finite, stamps not strictly
        increasing); more than :data:`MAX_EVALUATIONS` evaluations on one interval; a
        failed or diverging integration.
    """
    z = validate_configuration(zeta0, name='initial configuration')
    length = _check_hitch_length(hitch_length)
    rtol, atol = check_tolerances(rtol, atol)
    stamps = float_array(times, 'times')
    yaw = float_array(v1, 'v1')
    speed = float_array(v2, 'v2')
    if stamps.ndim != 1 or stamps.size < 2:
        raise ConfigurationError('times must be a 1-D array with at least two stamps')
    if yaw.shape != (stamps.size - 1,) or speed.shape != (stamps.size - 1,):
        raise ConfigurationError(
            f'v1 and v2 must have len(times) - 1 = {stamps.size - 1} entries, '
            f'got {yaw.shape} and {speed.shape}')
    if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(yaw))
            and np.all(np.isfinite(speed))):
        raise ConfigurationError('times and commands must be finite')
    if np.any(np.diff(stamps) <= 0.0):
        raise ConfigurationError('times must be strictly increasing')
    if stamps.size > MAX_SAMPLES:
        raise ConfigurationError(f'at most {MAX_SAMPLES} stamps, got {stamps.size}')
    out = [z.copy()]
    for k in range(yaw.size):
        w, s = float(yaw[k]), float(speed[k])
        _, y = integrate(lambda _t, q: raw_velocity(q, w, s, length), (stamps[k], stamps[k + 1]),
                         z, None, rtol, atol, what=f'simulation of interval {k}')
        z = y[:, -1]
        out.append(z.copy())
    return Trajectory(stamps.copy(), np.array(out))
