"""Zero-order-hold integration of stamped car commands (used by both nodes).

The simulator integrates the true n-trailer with it; the planner uses it to predict
the configuration from the stamp of the latest measurement to the middle of the
coming command period, with the commands it has sent (latency compensation).
Classic fourth-order Runge–Kutta with a bounded number of steps. It runs hundreds of
times per second inside callbacks, so the right-hand side is :func:`fast_velocity`, a
plain-float transcription of the core's ``velocity`` for one configuration (the tests
check that the two agree to rounding).
"""

from __future__ import annotations

import math
from typing import List, Sequence

import numpy as np

__all__ = ['fast_velocity', 'rk4', 'integrate_commands', 'MAX_STEPS']

#: Upper bound on Runge–Kutta steps in one call (bounded loops everywhere).
MAX_STEPS = 100_000


def fast_velocity(zeta: Sequence[float], v1: float, v2: float,
                  hitch_length: float) -> List[float]:
    """Return ζ' = τ1 v1 + τ2 v2 at one configuration, as a list of floats.

    Same formulas as :func:`trailer_planner_ros.core.velocity`: ξ1' = P_1 cos θ0 v2,
    ξ2' = P_1 sin θ0 v2, θ_{k-1}' = s_k P_{k+1} v2 / L, θn' = v1, with
    P_k = c_k … c_n.
    """
    theta = zeta[2:]
    n = len(theta) - 1
    out = [0.0] * (n + 3)
    out[-1] = v1
    product = 1.0
    for k in range(n, 0, -1):
        hitch = theta[k] - theta[k - 1]
        out[2 + k - 1] = math.sin(hitch) * product * v2 / hitch_length
        product *= math.cos(hitch)
    out[0] = product * math.cos(theta[0]) * v2
    out[1] = product * math.sin(theta[0]) * v2
    return out


def rk4(zeta: np.ndarray, v1: float, v2: float, duration: float, hitch_length: float,
        max_step: float = 0.005) -> np.ndarray:
    """Integrate ζ' = τ1 v1 + τ2 v2 with constant (v1, v2) over ``duration`` s.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (n + 3,)
    v1, v2 : float
        Yaw rate in rad/s and speed in m/s.
    duration : float
        Time in s (<= 0: ``zeta`` is returned unchanged).
    hitch_length : float
        L in m.
    max_step : float
        Largest Runge–Kutta step in s.

    Returns
    -------
    numpy.ndarray, shape (n + 3,)
    """
    if duration <= 0.0 or (v1 == 0.0 and v2 == 0.0):
        return np.array(zeta, dtype=float)
    z = [float(v) for v in zeta]
    v1, v2, length = float(v1), float(v2), float(hitch_length)
    steps = min(MAX_STEPS, max(1, int(math.ceil(duration / max_step))))
    h = duration / steps
    for _ in range(steps):
        k1 = fast_velocity(z, v1, v2, length)
        k2 = fast_velocity([a + 0.5 * h * b for a, b in zip(z, k1)], v1, v2, length)
        k3 = fast_velocity([a + 0.5 * h * b for a, b in zip(z, k2)], v1, v2, length)
        k4 = fast_velocity([a + h * b for a, b in zip(z, k3)], v1, v2, length)
        z = [a + (h / 6.0) * (p + 2.0 * q + 2.0 * r + s)
             for a, p, q, r, s in zip(z, k1, k2, k3, k4)]
    return np.array(z)


def integrate_commands(zeta: np.ndarray, t_from_ns: int, t_to_ns: int,
                       commands: Sequence[tuple], hitch_length: float,
                       max_step: float = 0.005) -> np.ndarray:
    """Integrate from ``t_from_ns`` to ``t_to_ns`` under stamped commands.

    Parameters
    ----------
    zeta : numpy.ndarray, shape (n + 3,)
        Configuration at ``t_from_ns``.
    t_from_ns, t_to_ns : int
        Times in ns (nothing happens when ``t_to_ns <= t_from_ns``).
    commands : sequence of (stamp_ns, v1, v2)
        Sorted by stamp; each holds from its stamp to the next one. Before the first
        stamp the velocity is zero.
    hitch_length : float
    max_step : float

    Returns
    -------
    numpy.ndarray, shape (n + 3,)
    """
    z = np.array(zeta, dtype=float)
    if t_to_ns <= t_from_ns:
        return z
    v1, v2 = 0.0, 0.0
    t = t_from_ns
    for stamp, c1, c2 in commands:
        if stamp <= t:
            v1, v2 = c1, c2
            continue
        if stamp >= t_to_ns:
            break
        z = rk4(z, v1, v2, (stamp - t) * 1e-9, hitch_length, max_step)
        t = stamp
        v1, v2 = c1, c2
    return rk4(z, v1, v2, (t_to_ns - t) * 1e-9, hitch_length, max_step)
