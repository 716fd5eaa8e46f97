"""Small stand-ins for the core's Plan, for tests of conversions and node mechanics.

:class:`OpenLoopPlan` follows given open-loop car commands from ``start`` (its
``goal`` is where they lead); its ``feedback_commands`` ignores the measured
configuration, so node tests with it check timing, stamps and prediction, not the
planner.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Callable

import numpy as np
from scipy.integrate import solve_ivp

from trailer_planner_ros.core import velocity


@dataclass(frozen=True)
class FakeSegment:
    """Stand-in for core Segment."""

    pattern: str
    t_start: float
    t_end: float
    reason: str = 'single segment'


@dataclass(frozen=True)
class FakeCrossing:
    """Stand-in for core Crossing."""

    joint: int
    t: float


@dataclass
class OpenLoopPlan:
    """Plan-like object driven by open-loop commands ``(v1(t), v2(t))``."""

    start: np.ndarray
    duration: float
    command: Callable[[float], tuple]
    hitch_length: float = 1.0
    mode: str = 'gentle'
    segments: tuple = ()
    singular_crossings: tuple = ()
    effort: float = 1.0
    min_chart_margin: float = 0.5
    predicted_final_error: float = 1e-12
    planning_time: float = 1e-3
    _grid: np.ndarray = field(init=False, repr=False)
    _states: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        """Integrate the commands once to get the reference trajectory."""
        self.start = np.asarray(self.start, dtype=float)
        self._grid = np.linspace(0.0, self.duration, 2001)

        def rhs(t: float, z: np.ndarray) -> np.ndarray:
            v1, v2 = self.command(t)
            return velocity(z, v1, v2, self.hitch_length)

        sol = solve_ivp(rhs, (0.0, self.duration), self.start, t_eval=self._grid,
                        rtol=1e-11, atol=1e-11, method='DOP853')
        self._states = sol.y.T
        if not self.segments:
            self.segments = (FakeSegment('tan,' + ','.join('R' * self.trailers), 0.0,
                                         self.duration),)

    @property
    def trailers(self) -> int:
        """Number of trailers."""
        return self.start.size - 3

    @property
    def goal(self) -> np.ndarray:
        """Return where the commands lead."""
        return self._states[-1].copy()

    def configuration(self, t):
        """Interpolated reference configuration at t (clipped to [0, duration])."""
        tt = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        out = np.stack([np.interp(tt, self._grid, self._states[:, j])
                        for j in range(self._states.shape[1])], axis=-1)
        return out

    def commands(self, t):
        """Open-loop commands."""
        return self.command(float(np.clip(t, 0.0, self.duration)))

    def feedback_commands(self, t, zeta):
        """Return the open-loop commands (zeta is ignored)."""
        return self.commands(t)

    def sample(self, rate_hz: float):
        """Sample at rate_hz including both ends."""
        m = max(2, int(np.ceil(self.duration * rate_hz)) + 1)
        t = np.linspace(0.0, self.duration, m)
        v = np.array([self.command(float(s)) for s in t])
        return SimpleNamespace(t=t, configuration=self.configuration(t), v1=v[:, 0],
                               v2=v[:, 1])


def wiggle(duration: float = 2.0, amplitude: float = 0.5, speed: float = 0.5):
    """Commands that steer left and right while driving forward."""
    def command(t: float) -> tuple:
        return amplitude * np.sin(2 * np.pi * t / duration), speed
    return command
