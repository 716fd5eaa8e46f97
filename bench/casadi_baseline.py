"""A generic optimal-control baseline for the n-trailer: CasADi + IPOPT multiple shooting.

The problem solved is the one the exact planner answers, posed the usual numerical way:

    minimise   ∫_0^T (v1² + v2²) dt
    subject to ζ' = τ1(ζ) v1 + τ2(ζ) v2,   ζ(0) = ζ_start,   ζ(T) = ζ_goal,

with the controls piecewise constant on N equal intervals (direct multiple shooting:
the state at every node is a decision variable and each interval is integrated by RK4
with a fixed number of sub-steps). Start and goal enter as NLP *parameters*, so one
solver per number of trailers is built once and reused for every case; building it is
not part of the per-case solve time.

The model is the unit one (L = 1) of :mod:`trailer_planner_ros.core.model`, written
again in CasADi symbols; :func:`simulate_open_loop` re-integrates the resulting
piecewise-constant controls on the true (numpy) equations with
:func:`scipy.integrate.solve_ivp`.
"""

from __future__ import annotations

from dataclasses import dataclass
import time
from typing import Sequence

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from trailer_planner_ros.core.model import Trajectory, velocity

__all__ = ['BaselineResult', 'MultipleShootingBaseline', 'simulate_open_loop',
           'trailer_rhs']


def trailer_rhs(n: int) -> ca.Function:
    """Build the trailer vector field as a CasADi function ``f(ζ, v) -> ζ'``.

    Parameters
    ----------
    n : int
        Number of trailers (>= 0).

    Returns
    -------
    casadi.Function
        Inputs ``zeta`` (n + 3) and ``v`` = (v1, v2); output ``dzeta`` (n + 3).
    """
    zeta = ca.SX.sym('zeta', n + 3)
    v = ca.SX.sym('v', 2)
    theta = [zeta[2 + k] for k in range(n + 1)]
    rates = [None] * (n + 1)
    # Walk from the car (θn' = v1) back to the last trailer, carrying P_{k+1} = c_{k+1}…c_n
    # so that θ_{k−1}' = s_k P_{k+1} v2.
    rates[n] = v[0]
    product = ca.SX(1.0)
    for k in range(n, 0, -1):
        hitch = theta[k] - theta[k - 1]
        rates[k - 1] = ca.sin(hitch) * product * v[1]
        product = product * ca.cos(hitch)
    # The last trailer's axle moves along its heading at speed P_1 v2.
    dxi1 = product * ca.cos(theta[0]) * v[1]
    dxi2 = product * ca.sin(theta[0]) * v[1]
    dzeta = ca.vertcat(dxi1, dxi2, *rates)
    return ca.Function('trailer_rhs', [zeta, v], [dzeta], ['zeta', 'v'], ['dzeta'])


def _rk4_interval(rhs: ca.Function, n: int, step: float, substeps: int) -> ca.Function:
    """One shooting interval: ``substeps`` classical RK4 steps at constant control."""
    zeta = ca.SX.sym('zeta', n + 3)
    v = ca.SX.sym('v', 2)
    h = step / substeps
    z = zeta
    for _ in range(substeps):
        k1 = rhs(z, v)
        k2 = rhs(z + 0.5 * h * k1, v)
        k3 = rhs(z + 0.5 * h * k2, v)
        k4 = rhs(z + h * k3, v)
        z = z + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function('rk4_interval', [zeta, v], [z], ['zeta', 'v'], ['zeta_next'])


@dataclass(frozen=True, eq=False)
class BaselineResult:
    """The outcome of one baseline solve.

    Attributes
    ----------
    times : numpy.ndarray, shape (N + 1,)
        Interval boundaries in s.
    v1, v2 : numpy.ndarray, shape (N,)
        Piecewise-constant yaw rate (rad/s) and speed (m/s).
    nodes : numpy.ndarray, shape (N + 1, n + 3)
        The shooting-node states of the solution.
    effort : float
        ∫ (v1² + v2²) dt of the piecewise-constant controls (the NLP objective).
    converged : bool
        IPOPT reported success.
    status : str
        IPOPT's return status.
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall time of the solver call in s.
    """

    times: np.ndarray
    v1: np.ndarray
    v2: np.ndarray
    nodes: np.ndarray
    effort: float
    converged: bool
    status: str
    iterations: int
    solve_time: float


class MultipleShootingBaseline:
    """Minimum-effort steering by direct multiple shooting, built once per n.

    Parameters
    ----------
    n : int
        Number of trailers.
    duration : float
        T in s.
    intervals : int
        Number of shooting intervals N (piecewise-constant controls).
    substeps : int
        RK4 steps per interval.
    max_iter : int
        IPOPT iteration limit.

    Notes
    -----
    Decision vector w = (ζ_0, …, ζ_N, v_0, …, v_{N−1}); parameters (ζ_start, ζ_goal).
    Equality constraints: ζ_0 = ζ_start, ζ_{k+1} = RK4(ζ_k, v_k), ζ_N = ζ_goal (the exact
    terminal constraint). No bounds on states or controls.
    """

    def __init__(self, n: int, duration: float = 1.0, intervals: int = 50,
                 substeps: int = 4, max_iter: int = 3000) -> None:
        self.n = int(n)
        self.duration = float(duration)
        self.intervals = int(intervals)
        self.substeps = int(substeps)
        nx = self.n + 3
        step = self.duration / self.intervals
        interval = _rk4_interval(trailer_rhs(self.n), self.n, step, self.substeps)

        # Step 1: symbols for the nodes, the controls and the (start, goal) parameters.
        nodes = ca.SX.sym('nodes', nx, self.intervals + 1)
        controls = ca.SX.sym('controls', 2, self.intervals)
        params = ca.SX.sym('params', 2 * nx)
        start, goal = params[:nx], params[nx:]

        # Step 2: the continuity (shooting) constraints between the boundary ones.
        gaps = [nodes[:, 0] - start]
        for k in range(self.intervals):
            gaps.append(interval(nodes[:, k], controls[:, k]) - nodes[:, k + 1])
        gaps.append(nodes[:, self.intervals] - goal)

        # Step 3: the objective, exact for piecewise-constant controls.
        effort = step * ca.sumsqr(controls)
        w = ca.vertcat(ca.vec(nodes), ca.vec(controls))
        g = ca.vertcat(*gaps)
        options = {
            'ipopt.print_level': 0,
            'ipopt.max_iter': int(max_iter),
            'ipopt.sb': 'yes',
            'print_time': False,
        }
        self._solver = ca.nlpsol('trailer_baseline', 'ipopt',
                                 {'x': w, 'f': effort, 'g': g, 'p': params}, options)
        self._nx = nx
        self._ng = int(g.shape[0])
        self.times = np.linspace(0.0, self.duration, self.intervals + 1)

    def warm_start(self, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """Return the initial guess: nodes on the straight line from start to goal.

        The controls are the constant ones that the straight line suggests: v1 the
        car's mean turn rate, v2 the displacement of the last axle projected on the
        mean heading of the last trailer, divided by T (a small forward speed when
        that projection vanishes, where the speed Jacobian would be degenerate).
        """
        fractions = np.linspace(0.0, 1.0, self.intervals + 1)[:, None]
        nodes = (1.0 - fractions) * start[None, :] + fractions * goal[None, :]
        heading = 0.5 * (start[2] + goal[2])
        v1 = (goal[-1] - start[-1]) / self.duration
        v2 = float(np.dot(goal[:2] - start[:2], [np.cos(heading), np.sin(heading)]))
        v2 = v2 / self.duration if abs(v2) > 1e-6 else 0.1
        controls = np.tile([v1, v2], (self.intervals, 1))
        # CasADi's vec() is column-major: node k occupies entries k*nx .. k*nx + nx − 1.
        return np.concatenate([nodes.reshape(-1), controls.reshape(-1)])

    def solve(self, start: Sequence[float], goal: Sequence[float]) -> BaselineResult:
        """Solve one case from the straight-line warm start.

        Parameters
        ----------
        start, goal : array_like, shape (n + 3,)
            Configurations (m, rad), unit hitch length.

        Returns
        -------
        BaselineResult
            Also when IPOPT did not converge (``converged`` is then False).
        """
        zs = np.asarray(start, dtype=float)
        zg = np.asarray(goal, dtype=float)
        if zs.shape != (self._nx,) or zg.shape != (self._nx,):
            raise ValueError(f'start and goal must have {self._nx} entries')
        guess = self.warm_start(zs, zg)
        began = time.perf_counter()
        out = self._solver(x0=guess, p=np.concatenate([zs, zg]), lbg=np.zeros(self._ng),
                           ubg=np.zeros(self._ng))
        elapsed = time.perf_counter() - began
        stats = self._solver.stats()
        w = np.asarray(out['x']).reshape(-1)
        split = self._nx * (self.intervals + 1)
        nodes = w[:split].reshape(self.intervals + 1, self._nx)
        controls = w[split:].reshape(self.intervals, 2)
        return BaselineResult(self.times.copy(), controls[:, 0].copy(), controls[:, 1].copy(),
                              nodes, float(out['f']), bool(stats.get('success', False)),
                              str(stats.get('return_status', 'unknown')),
                              int(stats.get('iter_count', -1)), elapsed)


def simulate_open_loop(start: Sequence[float], times: Sequence[float], v1: Sequence[float],
                       v2: Sequence[float], rtol: float = 1e-12, atol: float = 1e-12,
                       samples_per_interval: int = 8) -> Trajectory:
    """Integrate piecewise-constant controls on the true equations, interval by interval.

    Parameters
    ----------
    start : array_like, shape (n + 3,)
    times : array_like, shape (N + 1,)
        Interval boundaries in s.
    v1, v2 : array_like, shape (N,)
        The constant yaw rate and speed on each interval.
    rtol, atol : float
        :func:`scipy.integrate.solve_ivp` (DOP853) tolerances.
    samples_per_interval : int
        Output samples per interval besides its start (>= 1).

    Returns
    -------
    Trajectory
        N · samples_per_interval + 1 samples over [times[0], times[-1]].
    """
    z = np.array(start, dtype=float)
    stamps = np.asarray(times, dtype=float)
    out_t, out_z = [stamps[:1]], [z[None, :]]
    for k in range(stamps.size - 1):
        w, s = float(v1[k]), float(v2[k])
        grid = np.linspace(stamps[k], stamps[k + 1], max(1, samples_per_interval) + 1)
        sol = solve_ivp(lambda _t, q: velocity(q, w, s), (stamps[k], stamps[k + 1]), z,
                        method='DOP853', t_eval=grid, rtol=rtol, atol=atol)
        if not sol.success:
            raise RuntimeError(f'integration of interval {k} failed: {sol.message}')
        z = sol.y[:, -1].copy()
        out_t.append(sol.t[1:])
        out_z.append(sol.y.T[1:])
    return Trajectory(np.concatenate(out_t), np.concatenate(out_z))
