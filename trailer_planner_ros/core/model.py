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
from typing import Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy.integrate import solve_ivp

from .errors import ConfigurationError
from .pattern import validate_configuration

__all__ = [
    'vector_fields',
    'velocity',
    'simulate',
    'simulate_commands',
    'Trajectory',
]


def _check_hitch_length(hitch_length: float) -> float:
    length = float(hitch_length)
    if not np.isfinite(length) or length <= 0.0:
        raise ConfigurationError(f'hitch_length must be a positive finite length in m, '
                                 f'got {hitch_length!r}')
    return length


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
    """
    length = _check_hitch_length(hitch_length)
    z = np.asarray(zeta, dtype=float)
    if z.ndim < 1 or z.shape[-1] < 3:
        raise ConfigurationError(f'configuration array must end in an axis of length >= 3, '
                                 f'got shape {z.shape}')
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
    """Return ζ' = τ1 v1 + τ2 v2, shape (..., n + 3)."""
    tau1, tau2 = vector_fields(zeta, hitch_length)
    return tau1 * np.asarray(v1)[..., None] + tau2 * np.asarray(v2)[..., None]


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
        Final time in s (> 0).
    hitch_length : float
        L in m.
    rtol, atol : float
        Tolerances of :func:`scipy.integrate.solve_ivp` (DOP853).
    samples : int
        Number of equally spaced output samples (>= 2).
    max_step : float
        Largest integrator step in s.

    Returns
    -------
    Trajectory
    """
    z0 = validate_configuration(zeta0, name='initial configuration')
    length = _check_hitch_length(hitch_length)
    if not np.isfinite(duration) or duration <= 0.0:
        raise ConfigurationError(f'duration must be positive and finite, got {duration!r}')

    def rhs(t: float, z: np.ndarray) -> np.ndarray:
        v1, v2 = control(t, z)
        return velocity(z, float(v1), float(v2), length)

    t_eval = np.linspace(0.0, float(duration), max(2, int(samples)))
    sol = solve_ivp(rhs, (0.0, float(duration)), z0, method='DOP853', t_eval=t_eval,
                    rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise ConfigurationError(f'simulation failed: {sol.message}')
    return Trajectory(sol.t, sol.y.T.copy())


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

    Returns
    -------
    Trajectory
        The configuration at every stamp, shape (m + 1, n + 3).
    """
    z = validate_configuration(zeta0, name='initial configuration')
    length = _check_hitch_length(hitch_length)
    stamps = np.asarray(times, dtype=float)
    yaw = np.asarray(v1, dtype=float)
    speed = np.asarray(v2, dtype=float)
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
    out = [z.copy()]
    for k in range(yaw.size):
        w, s = float(yaw[k]), float(speed[k])
        sol = solve_ivp(lambda _t, q: velocity(q, w, s, length), (stamps[k], stamps[k + 1]),
                        z, method='DOP853', rtol=rtol, atol=atol)
        if not sol.success:
            raise ConfigurationError(f'simulation failed on interval {k}: {sol.message}')
        z = sol.y[:, -1]
        out.append(z.copy())
    return Trajectory(stamps.copy(), np.array(out))
