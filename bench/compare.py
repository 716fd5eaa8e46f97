"""Compare the exact planner with a CasADi + IPOPT multiple-shooting baseline.

Run from the repository root::

    python bench/compare.py [--quick] [--cases K] [--out bench/results/compare.json]

The same cases are given, in the same run, to our planner (``mode='gentle'`` and
``mode='minimal'``, T = 1 s, the planner's defaults) and to the baseline of
:mod:`casadi_baseline` (50 intervals, RK4 with 4 sub-steps, minimum ∫(v1² + v2²) dt,
exact terminal constraint, straight-line warm start, one solver per n built before the
clock starts; likewise our chart formulas for n, :func:`compile_charts`). The cases are
the paper's Figures 1 and 2 (n = 2) and K seeded random start/goal pairs for each
n = 1..4 (default K = 40; ``--quick``: 3).

Every plan is re-simulated on the true trailer equations (``solve_ivp``, DOP853,
rtol = atol = 1e-12): ours by ``execute(plan, closed_loop=True)`` (inverse feedback at
the integrated state, each segment re-anchored at the state reaching its start), the
baseline's piecewise-constant controls open loop. Per case and method the bench records success
(final error ≤ 1e-6, max-norm, angles mod 2π), the median planning time over the
repeats, the final error, the effort, the singular crossings (sign changes of the cosine
of each hitch angle along the re-simulated path) and the largest |hitch angle|; then per
n the success rates, the median time ratios baseline/ours and the median effort ratio
gentle/baseline, next to the targets. Results: markdown tables (printed) and one JSON
file (``--out``) with the raw rows, the per-n summary and the tables in its report.

Run-time controls (to keep the default run near 25 minutes on a shared 2-core machine):

* each method is timed ``--repeats`` times (5) but no more once its runs took
  ``--repeat-budget`` s (2) in total, so a slow case is timed once; the
  rows keep every measured time;
* ``--jobs`` worker processes (2) run whole cases side by side; every method of a
  case is timed in the same process under the same load;
* a plan call that overruns 30 s, or a re-simulation that overruns 60 s (violent plans
  at rtol 1e-12), is stopped and counted as a failure with that reason.

A crossing is counted when cos(θi − θi−1) changes sign between samples where
|cos| ≥ 1e-6, so that jitter of a path that ends on the locus is not counted.
"""

from __future__ import annotations

import argparse
import contextlib
from dataclasses import dataclass
import json
import math
import os
import platform
import signal
import statistics
import sys
import threading
import time
import traceback
from typing import Any, Callable, Iterator, Sequence
import warnings

_HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(_HERE))
sys.path.insert(0, _HERE)
import single_thread  # noqa: E402,F401  (before numpy: one BLAS thread per process)

import numpy as np  # noqa: E402

from trailer_planner_ros.core import (TIME_LIMIT, TrailerPlannerError,  # noqa: E402
                                      compile_charts, execute, plan)

import report  # noqa: E402,I100  (bench/report.py)

#: Success threshold on the re-simulated final error (m, rad).
SUCCESS_TOLERANCE = 1e-6

#: Plan duration T in s.
DURATION = 1.0

#: Wall-clock allowance of one plan call / baseline solve and of one re-simulation, in s:
#: a call that runs past it is a failure with that reason. Our calls run with the
#: planner's default safety net TIME_LIMIT (the default search budget fixes the plan;
#: the net only aborts), so the allowance lies past it.
CALL_ALLOWANCE = TIME_LIMIT + 30.0
RESIMULATION_ALLOWANCE = 60.0

#: Numbers of trailers of the random cases.
TRAILER_COUNTS = (1, 2, 3, 4)

#: The targets of the comparison (success, speed and effort against the baseline).
TARGETS = {
    'success_ours': 1.0,          # fraction of cases, both modes
    'ratio_gentle': 1.0,          # median baseline time / gentle time, at least
    'ratio_minimal': 10.0,        # median baseline time / minimal time, at least
    'effort_gentle': 2.58,        # median gentle effort / baseline effort, at most
}

#: Method names, in table order.
METHODS = ('gentle', 'minimal', 'baseline')

#: Re-simulation samples: per baseline interval, and per segment of our plans.
_BASELINE_SAMPLES = 8
_SEGMENT_SAMPLES = 401

#: |cos| below this counts as "on the locus" and carries no sign (about the success
#: tolerance: a goal on the locus reached to 1e-7 must not count as crossings).
_COSINE_BAND = 1e-6


@dataclass(frozen=True)
class Case:
    """One start/goal pair.

    Attributes
    ----------
    name : str
        ``'figure1'``, ``'figure2'`` or ``'n<k>-<index>'``.
    kind : str
        ``'figure'`` or ``'random'``.
    start, goal : tuple of float
        Configurations (ξ1, ξ2, θ0, …, θn), unit hitch length.
    singular : str
        Empty, or where a joint was put on the locus (e.g. ``'start joint 2 = +pi/2'``).
    """

    name: str
    kind: str
    start: tuple[float, ...]
    goal: tuple[float, ...]
    singular: str = ''

    @property
    def trailers(self) -> int:
        """n."""
        return len(self.start) - 3


# -- cases -----------------------------------------------------------------------------------
def figure_cases() -> list[Case]:
    """Return the paper's Figure 1 and Figure 2 problems (n = 2, T = 1)."""
    goal = (0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4)
    return [Case('figure1', 'figure', (0.0, 0.0, 0.0, 0.0, math.pi / 4), goal),
            Case('figure2', 'figure', (0.0, 0.0, 0.0, -math.pi / 4, 0.0), goal)]


def _random_configuration(rng: np.random.Generator, n: int) -> np.ndarray:
    """ξ uniform in [−1, 1]², θ0 in [−1, 1], every hitch angle in [−2, 2]."""
    xi = rng.uniform(-1.0, 1.0, size=2)
    theta0 = rng.uniform(-1.0, 1.0)
    hitches = rng.uniform(-2.0, 2.0, size=n)
    return np.concatenate([xi, [theta0], theta0 + np.cumsum(hitches)])


def random_cases(n: int, count: int, seed: int = 2024) -> list[Case]:
    """``count`` seeded random pairs for n trailers; every fourth has a singular joint.

    Cases 0, 4, 8, … put one joint (chosen at random) exactly on θi − θi−1 = ±π/2,
    at the start or at the goal (chosen at random): a quarter of the cases when
    ``count`` is a multiple of 4.
    """
    rng = np.random.default_rng([seed, n])
    out = []
    for index in range(count):
        start = _random_configuration(rng, n)
        goal = _random_configuration(rng, n)
        note = ''
        if index % 4 == 0:
            # Re-build the chosen configuration's bodies from the singular joint on, so
            # that that hitch angle is ±π/2 and the others keep their drawn values.
            joint = int(rng.integers(1, n + 1))
            sign = 1.0 if rng.random() < 0.5 else -1.0
            at_start = bool(rng.random() < 0.5)
            target = start if at_start else goal
            hitches = np.diff(target[2:])
            hitches[joint - 1] = sign * math.pi / 2
            target[3:] = target[2] + np.cumsum(hitches)
            note = f'{"start" if at_start else "goal"} joint {joint} = {sign:+.0f}pi/2'
        out.append(Case(f'n{n}-{index:02d}', 'random', tuple(map(float, start)),
                        tuple(map(float, goal)), note))
    return out


# -- path metrics ----------------------------------------------------------------------------
def _wrap(angle: np.ndarray) -> np.ndarray:
    """Reduce angles to [−π, π)."""
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def final_error(end: Sequence[float], goal: Sequence[float]) -> float:
    """Max-norm distance: positions in m, angles in rad modulo 2π."""
    a, b = np.asarray(end, dtype=float), np.asarray(goal, dtype=float)
    return float(max(np.max(np.abs(a[:2] - b[:2])), np.max(np.abs(_wrap(a[2:] - b[2:])))))


def sign_changes(zeta: np.ndarray, band: float = _COSINE_BAND) -> int:
    """Crossings of the singular locus: sign changes of cos(θi − θi−1) along a path.

    A sign counts only once |cos| ≥ ``band``: a sample inside the band (on the locus,
    e.g. a singular start or goal, or rounding noise around it) keeps the last sign, so
    touching the locus and returning, or jittering on it, is not a crossing.
    """
    if zeta.shape[1] <= 3:
        return 0
    cosines = np.cos(np.diff(zeta[:, 2:], axis=1))
    total = 0
    for column in cosines.T:
        signs = np.sign(column[np.abs(column) >= band])
        total += int(np.count_nonzero(signs[1:] != signs[:-1]))
    return total


def max_hitch_angle(zeta: np.ndarray) -> float:
    """Largest |θi − θi−1| along a path, continuous from the start's hitches in [−π, π)."""
    if zeta.shape[1] <= 3:
        return 0.0
    hitch = np.unwrap(np.diff(zeta[:, 2:], axis=1), axis=0)
    hitch = hitch - hitch[0] + _wrap(hitch[0])
    return float(np.max(np.abs(hitch)))


# -- timing ----------------------------------------------------------------------------------
class WallClockExceeded(Exception):
    """A guarded call ran past its wall-clock allowance."""


@contextlib.contextmanager
def wall_clock_guard(seconds: float) -> Iterator[None]:
    """Raise :class:`WallClockExceeded` inside the block after ``seconds`` of wall time.

    Uses SIGALRM (main thread, POSIX); a no-op elsewhere or for ``seconds`` <= 0. The
    exception surfaces at the next Python bytecode, so it interrupts the solve_ivp loops
    and the planner's Python searches, not a single long call into compiled code.
    """
    usable = (seconds > 0 and hasattr(signal, 'setitimer')
              and threading.current_thread() is threading.main_thread())
    if not usable:
        yield
        return

    def expire(_signum: int, _frame: Any) -> None:
        raise WallClockExceeded(f'still running after {seconds:g} s of wall time')

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def timed_runs(run: Callable[[], Any], repeats: int, budget: float,
               allowance: float = CALL_ALLOWANCE) -> tuple[Any, list[float]]:
    """Call ``run`` up to ``repeats`` times; return the first result and the wall times.

    Each call runs under :func:`wall_clock_guard` with ``allowance`` s (0: unguarded,
    for calls that spend their time in compiled code where the guard cannot act).

    Stops early (after at least one call) once the calls so far took ``budget`` s in
    total, so that slow or failing cases do not dominate the run time. An exception
    is returned as the result; a timeout also ends the repeats.
    """
    result: Any = None
    times: list[float] = []
    for index in range(repeats):
        began = time.perf_counter()
        try:
            with wall_clock_guard(allowance):
                value: Any = run()
        except Exception as exc:  # noqa: BLE001 (the bench must never crash)
            value = exc
        times.append(time.perf_counter() - began)
        if index == 0:
            result = value
        if sum(times) >= budget or isinstance(value, WallClockExceeded):
            break
    return result, times


def _row(case: Case, method: str) -> dict[str, Any]:
    """Return a result row with every field present (NaN / empty until filled)."""
    return {
        'case': case.name, 'kind': case.kind, 'n': case.trailers, 'singular': case.singular,
        'start': list(case.start), 'goal': list(case.goal), 'method': method,
        'returned': False, 'success': False, 'reason': '', 'time': math.nan, 'times': [],
        'final_error': math.nan, 'effort': math.nan, 'crossings': -1,
        'max_hitch': math.nan, 'detail': {},
    }


def _path_metrics(row: dict[str, Any], zeta: np.ndarray, goal: Sequence[float]) -> None:
    """Fill the re-simulation fields of ``row`` and decide success."""
    row['final_error'] = final_error(zeta[-1], goal)
    row['crossings'] = sign_changes(zeta)
    row['max_hitch'] = max_hitch_angle(zeta)
    row['success'] = bool(row['final_error'] <= SUCCESS_TOLERANCE)
    if not row['success']:
        row['reason'] = (f'final error {row["final_error"]:.2e} > {SUCCESS_TOLERANCE:g} '
                         f'on the true equations' + (f'; {row["reason"]}' if row['reason']
                                                     else ''))


def run_ours(case: Case, mode: str, repeats: int, budget: float) -> dict[str, Any]:
    """Plan ``case`` with our planner in ``mode`` and re-simulate it in closed loop."""
    row = _row(case, mode)

    # Step 1: the timed plan calls (wall time around plan()).
    def call() -> Any:
        return plan(case.start, case.goal, mode=mode, duration=DURATION, time_limit=TIME_LIMIT)

    result, times = timed_runs(call, repeats, budget)
    row['times'] = times
    row['time'] = statistics.median(times)
    if isinstance(result, Exception):
        kind = ('planner error' if isinstance(result, TrailerPlannerError)
                else 'timeout' if isinstance(result, WallClockExceeded) else 'crash')
        row['reason'] = f'{kind} {type(result).__name__}: {result}'
        return row
    row['returned'] = True
    row['effort'] = float(result.effort)
    row['detail'] = {'segments': len(result.segments),
                     'planned_crossings': len(result.singular_crossings),
                     'planned_max_hitch': float(result.max_hitch_angle),
                     'planning_time_reported': float(result.planning_time),
                     'composition': result.reason}

    # Step 2: the closed-loop re-simulation on the true equations.
    began = time.perf_counter()
    try:
        with wall_clock_guard(RESIMULATION_ALLOWANCE):
            trajectory = execute(result, closed_loop=True, rtol=1e-12, atol=1e-12,
                                 samples_per_segment=_SEGMENT_SAMPLES)
    except Exception as exc:  # noqa: BLE001
        row['reason'] = f'execution failed {type(exc).__name__}: {exc}'
        return row
    finally:
        row['detail']['resimulation_time'] = time.perf_counter() - began
    _path_metrics(row, trajectory.zeta, case.goal)
    return row


def run_baseline(case: Case, baseline: Any, repeats: int, budget: float) -> dict[str, Any]:
    """Solve ``case`` with the prebuilt baseline and re-simulate its controls open loop."""
    from casadi_baseline import simulate_open_loop

    row = _row(case, 'baseline')

    # Step 1: the timed solves (the solver call only: the NLP is already built).
    # IPOPT's time is in compiled code, bounded by max_iter: no wall-clock guard.
    result, times = timed_runs(lambda: baseline.solve(case.start, case.goal), repeats, budget,
                               allowance=0.0)
    row['times'] = times
    row['time'] = statistics.median(times)
    if isinstance(result, Exception):
        kind = 'timeout' if isinstance(result, WallClockExceeded) else 'crash'
        row['reason'] = f'{kind} {type(result).__name__}: {result}'
        return row
    row['effort'] = float(result.effort)
    row['detail'] = {'status': result.status, 'iterations': result.iterations}
    row['returned'] = bool(result.converged)
    if not result.converged:
        row['reason'] = f'IPOPT: {result.status}'
    if not np.all(np.isfinite(result.v1)) or not np.all(np.isfinite(result.v2)):
        row['reason'] = f'IPOPT: {result.status}; non-finite controls'
        return row

    # Step 2: the open-loop re-simulation of the piecewise-constant controls.
    began = time.perf_counter()
    try:
        with wall_clock_guard(RESIMULATION_ALLOWANCE):
            trajectory = simulate_open_loop(case.start, result.times, result.v1, result.v2,
                                            rtol=1e-12, atol=1e-12,
                                            samples_per_interval=_BASELINE_SAMPLES)
    except Exception as exc:  # noqa: BLE001
        row['reason'] = f'execution failed {type(exc).__name__}: {exc}'
        return row
    finally:
        row['detail']['resimulation_time'] = time.perf_counter() - began
    _path_metrics(row, trajectory.zeta, case.goal)
    if not result.converged:
        row['success'] = False
    return row


# -- summary and table -----------------------------------------------------------------------
def _median(values: list[float]) -> float:
    finite = [v for v in values if v is not None and math.isfinite(v)]
    return statistics.median(finite) if finite else math.nan


def _paired(rows: list[dict[str, Any]], method: str) -> list[tuple[dict, dict]]:
    """(ours, baseline) row pairs of the same case where both returned a solution."""
    by_case: dict[str, dict[str, dict]] = {}
    for row in rows:
        by_case.setdefault(row['case'], {})[row['method']] = row
    pairs = []
    for methods in by_case.values():
        ours, base = methods.get(method), methods.get('baseline')
        if ours and base and ours['returned'] and base['returned']:
            pairs.append((ours, base))
    return pairs


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate rows of one group of cases (e.g. one n).

    Returns
    -------
    dict
        ``cases``; per method ``success`` (fraction), ``time`` (median s), ``crossings``
        and ``max_hitch`` (medians over successes); ``ratio_gentle`` / ``ratio_minimal``
        (median baseline time / our time) and ``effort_gentle`` / ``effort_minimal``
        (median our effort / baseline effort), each over the cases where both methods
        returned a solution, with the number of such pairs; ``solved_effort_gentle`` /
        ``solved_effort_minimal`` the same effort ratio over the cases where both
        succeeded (a baseline that misses the goal has the effort of a path that does
        not solve the problem), with ``solved_pairs_gentle`` / ``solved_pairs_minimal``.
    """
    out: dict[str, Any] = {'cases': len({row['case'] for row in rows})}
    for method in METHODS:
        mine = [row for row in rows if row['method'] == method]
        successes = [row for row in mine if row['success']]
        out[method] = {
            'success': len(successes) / len(mine) if mine else math.nan,
            'successes': len(successes),
            'total': len(mine),
            'time': _median([row['time'] for row in mine]),
            'crossings': _median([float(row['crossings']) for row in successes]),
            'max_hitch': _median([row['max_hitch'] for row in successes]),
        }
    for method in ('gentle', 'minimal'):
        pairs = _paired(rows, method)
        out[f'ratio_{method}'] = _median([b['time'] / o['time'] for o, b in pairs
                                          if o['time'] > 0])
        out[f'effort_{method}'] = _median([o['effort'] / b['effort'] for o, b in pairs
                                           if b['effort'] > 0])
        out[f'pairs_{method}'] = len(pairs)
        solved = [(o, b) for o, b in pairs if o['success'] and b['success']]
        out[f'solved_effort_{method}'] = _median([o['effort'] / b['effort'] for o, b in solved
                                                  if b['effort'] > 0])
        out[f'solved_pairs_{method}'] = len(solved)
    return out


def _fmt(value: float, spec: str = '.3g') -> str:
    """Format a number for the table; '—' for NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '—'
    return format(value, spec)


def _verdict(value: float, target: float, at_least: bool) -> str:
    """'met' / 'MISSED' (or 'n/a') of a measured value against its target."""
    if value is None or not math.isfinite(value):
        return 'n/a'
    ok = value >= target if at_least else value <= target
    return 'met' if ok else 'MISSED'


def machine_info() -> dict[str, Any]:
    """Architecture (``uname -m``), CPU model (/proc/cpuinfo) and core count."""
    model = report.cpu_model('unknown')
    try:
        load = ', '.join(f'{v:.2f}' for v in os.getloadavg())
    except OSError:
        load = 'unknown'
    return {'arch': platform.machine(), 'cpu': model, 'cores': os.cpu_count(),
            'python': platform.python_version(), 'load_at_start': load}


def build_table(rows: list[dict[str, Any]], machine: dict[str, Any],
                settings: dict[str, Any]) -> str:
    """Render the markdown report: targets, per-n summary, the figure rows, failures, machine.

    Parameters
    ----------
    rows : list of dict
        Result rows as produced by :func:`run_ours` / :func:`run_baseline`.
    machine : dict
        As :func:`machine_info` returns (``arch``, ``cpu``, ``cores``, …).
    settings : dict
        Free-form run settings printed under the title (cases per n, repeats, …).

    Returns
    -------
    str
        Markdown text ending in a newline.
    """
    lines = ['# Exact planner vs CasADi + IPOPT multiple shooting', '']
    lines.append('Settings: ' + ', '.join(f'{k} = {v}' for k, v in settings.items()) + '.')
    lines.append(f'Machine: `{machine.get("arch")}`, {machine.get("cpu")}, '
                 f'{machine.get("cores")} cores (load average at start: '
                 f'{machine.get("load_at_start", "unknown")}), Python '
                 f'{machine.get("python", "?")}.')
    lines.append('')

    # Step 1: the targets against the measurements over every case.
    everything = summarise(rows)
    ours_rows = [row for row in rows if row['method'] in ('gentle', 'minimal')]
    ours_success = (sum(row['success'] for row in ours_rows) / len(ours_rows)
                    if ours_rows else math.nan)
    lines += ['## Targets (all cases)', '',
              '| target | wanted | measured | verdict |', '|---|---|---|---|']
    lines.append(f'| our success rate (gentle and minimal) | 100% | '
                 f'{_fmt(100 * ours_success, ".1f")}% | '
                 f'{_verdict(ours_success, TARGETS["success_ours"], True)} |')
    lines.append(f'| median time ratio baseline/gentle | ≥ {TARGETS["ratio_gentle"]:g} | '
                 f'{_fmt(everything["ratio_gentle"], ".4g")} | '
                 f'{_verdict(everything["ratio_gentle"], TARGETS["ratio_gentle"], True)} |')
    lines.append(f'| median time ratio baseline/minimal | ≥ {TARGETS["ratio_minimal"]:g} | '
                 f'{_fmt(everything["ratio_minimal"], ".4g")} | '
                 f'{_verdict(everything["ratio_minimal"], TARGETS["ratio_minimal"], True)} |')
    lines.append(f'| median effort gentle/baseline | ≤ {TARGETS["effort_gentle"]:g} | '
                 f'{_fmt(everything["effort_gentle"], ".4g")} | '
                 f'{_verdict(everything["effort_gentle"], TARGETS["effort_gentle"], False)} |')
    lines.append(f'| the same, over the {everything["solved_pairs_gentle"]} cases both solved '
                 f'| ≤ {TARGETS["effort_gentle"]:g} | '
                 f'{_fmt(everything["solved_effort_gentle"], ".4g")} | '
                 f'{_verdict(everything["solved_effort_gentle"], TARGETS["effort_gentle"], False)}'
                 ' |')
    lines.append('')

    # Step 2: per n over the random cases.
    lines += ['## Per n (random cases)', '',
              '| n | cases | success gentle | success minimal | success baseline '
              '| median time gentle (s) | minimal (s) | baseline (s) '
              f'| time ratio base/gentle (≥ {TARGETS["ratio_gentle"]:g}) '
              f'| base/minimal (≥ {TARGETS["ratio_minimal"]:g}) '
              f'| effort gentle/base (≤ {TARGETS["effort_gentle"]:g}) '
              '| effort minimal/base | pairs '
              '| effort gentle/base, both solved | pairs |',
              '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    randoms = [row for row in rows if row['kind'] == 'random']
    groups = sorted({row['n'] for row in randoms})
    for label, group in [(str(n), [row for row in randoms if row['n'] == n]) for n in groups] \
            + ([('all', randoms)] if len(groups) > 1 else []):
        s = summarise(group)
        success = ' | '.join(f'{s[m]["successes"]}/{s[m]["total"]} '
                             f'({_fmt(100 * s[m]["success"], ".0f")}%)' for m in METHODS)
        times = ' | '.join(_fmt(s[m]['time']) for m in METHODS)
        lines.append(f'| {label} | {s["cases"]} | {success} | {times} '
                     f'| {_fmt(s["ratio_gentle"], ".4g")} | {_fmt(s["ratio_minimal"], ".4g")} '
                     f'| {_fmt(s["effort_gentle"], ".4g")} | {_fmt(s["effort_minimal"], ".4g")} '
                     f'| {s["pairs_gentle"]}/{s["pairs_minimal"]} '
                     f'| {_fmt(s["solved_effort_gentle"], ".4g")} | {s["solved_pairs_gentle"]} |')
    lines += ['', 'Ratios are medians of per-case ratios over the cases where both methods '
              'returned a solution (pairs: gentle/minimal), the last effort ratio over the '
              'cases where both reached the goal (final error <= 1e-6); times are medians '
              'of the repeats.', '']

    # Step 3: every figure row.
    figures = [row for row in rows if row['kind'] == 'figure']
    if figures:
        lines += ['## Paper figures (n = 2, T = 1)', '',
                  '| case | method | success | time (s) | final error | effort '
                  '| crossings | max abs hitch (rad) |',
                  '|---|---|---|---|---|---|---|---|']
        for row in figures:
            lines.append(f'| {row["case"]} | {row["method"]} | '
                         f'{"yes" if row["success"] else "no"} | {_fmt(row["time"])} | '
                         f'{_fmt(row["final_error"], ".2e")} | {_fmt(row["effort"], ".4g")} | '
                         f'{row["crossings"] if row["crossings"] >= 0 else "—"} | '
                         f'{_fmt(row["max_hitch"], ".3f")} |')
        lines.append('')

    # Step 4: the distribution of the path metrics, and the failures with their reasons.
    lines += ['## Path metrics (random cases, medians over successes)', '',
              '| n | crossings gentle | minimal | baseline '
              '| max abs hitch gentle (rad) | minimal | baseline |',
              '|---|---|---|---|---|---|---|']
    for n in groups:
        s = summarise([row for row in randoms if row['n'] == n])
        lines.append(f'| {n} | ' + ' | '.join(_fmt(s[m]['crossings']) for m in METHODS)
                     + ' | ' + ' | '.join(_fmt(s[m]['max_hitch'], '.3f') for m in METHODS)
                     + ' |')
    lines.append('')
    failures = [row for row in rows if not row['success']]
    lines += [f'## Failures ({len(failures)})', '']
    if failures:
        lines += ['| case | method | singular | reason |', '|---|---|---|---|']
        for row in failures:
            reason = row['reason'].replace('|', '/').replace('\n', ' ')
            if len(reason) > 160:
                reason = reason[:157] + '...'
            lines.append(f'| {row["case"]} | {row["method"]} | {row["singular"] or "—"} '
                         f'| {reason} |')
    else:
        lines.append('None.')
    lines.append('')
    return '\n'.join(lines)


def _jsonable(value: Any) -> Any:
    """Turn NaN and infinities into None, recursively, so the JSON is strict."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    return value


# -- running the cases ---------------------------------------------------------------------
#: Baselines built in this process, by n, with their build times (s).
_BASELINES: dict[int, Any] = {}
_BUILD_TIMES: dict[Any, float] = {}  # n: baseline, ('charts', n): our charts


def _baseline_for(n: int) -> Any:
    """Return this process's baseline solver for n trailers, built on first use (not timed)."""
    if n not in _BASELINES:
        from casadi_baseline import MultipleShootingBaseline

        began = time.perf_counter()
        _BASELINES[n] = MultipleShootingBaseline(n, duration=DURATION, intervals=50,
                                                 substeps=4, max_iter=3000)
        _BUILD_TIMES[n] = time.perf_counter() - began
    return _BASELINES[n]


def _charts_for(n: int) -> None:
    """Compile our chart formulas for n trailers in this process on first use (not timed).

    The counterpart of the baseline's build: the planner compiles each chart pattern's
    formulas once per process, on its first use (its time limit does not count that).
    """
    key = ('charts', n)
    if key not in _BUILD_TIMES:
        _BUILD_TIMES[key] = compile_charts(n)


def run_case(task: tuple[int, Case, int, float, float]) -> tuple[int, list[dict], dict]:
    """All three methods on one case: ``(index, case, repeats, budget, t0)`` -> rows.

    Returns the task index, the gentle / minimal / baseline rows and this process's
    baseline build times. Any exception becomes a failed row (the bench never crashes).
    """
    index, case, repeats, budget, t0 = task
    warnings.filterwarnings('ignore', category=RuntimeWarning)
    rows = []
    for method in METHODS:
        try:
            if method == 'baseline':
                row = run_baseline(case, _baseline_for(case.trailers), repeats, budget)
            else:
                _charts_for(case.trailers)
                row = run_ours(case, method, repeats, budget)
        except Exception:  # noqa: BLE001 (never crash the bench)
            row = _row(case, method)
            row['reason'] = 'crash: ' + traceback.format_exc(limit=1).replace('\n', ' ')
        rows.append(row)
        # Progress on stderr, one line per method (the table goes to stdout).
        print(f'[{time.time() - t0:7.1f} s] {case.name:9s} {method:8s} '
              f'{"ok  " if row["success"] else "FAIL"} plan {row["time"]:.3g} s x '
              f'{len(row["times"])}, re-simulation '
              f'{row["detail"].get("resimulation_time", math.nan):.3g} s '
              f'{row["reason"][:70]}', file=sys.stderr, flush=True)
    return index, rows, dict(_BUILD_TIMES)


def run_all(cases: list[Case], repeats: int, budget: float, jobs: int
            ) -> tuple[list[dict[str, Any]], dict[int, float]]:
    """Run every case, in ``jobs`` worker processes (1: in this process).

    The slowest cases (most trailers) are handed out first so that the workers finish
    together; the rows come back in the order of ``cases``. Each worker builds its own
    baseline per n (CasADi solvers do not cross processes), outside the timed calls.
    """
    t0 = time.time()
    tasks = sorted(((k, case, repeats, budget, t0) for k, case in enumerate(cases)),
                   key=lambda task: (-task[1].trailers, task[0]))
    results: dict[int, list[dict]] = {}
    builds: dict[Any, float] = {}
    if jobs <= 1:
        outcomes = map(run_case, tasks)
        pool = None
    else:
        import multiprocessing

        pool = multiprocessing.get_context('fork').Pool(jobs, maxtasksperchild=None)
        outcomes = pool.imap_unordered(run_case, tasks, chunksize=1)
    try:
        for index, rows, build in outcomes:
            results[index] = rows
            for n, seconds in build.items():
                builds[n] = max(builds.get(n, 0.0), seconds)
    finally:
        if pool is not None:
            pool.close()
            pool.join()
    return [row for k in sorted(results) for row in results[k]], builds


def _from_json(value: Any) -> Any:
    """Inverse of :func:`_jsonable` for the float fields of a row (None -> NaN)."""
    out = dict(value)
    for key in ('time', 'final_error', 'effort', 'max_hitch'):
        if out.get(key) is None:
            out[key] = math.nan
    return out


def write_report(rows: list[dict[str, Any]], machine: dict[str, Any],
                 settings: dict[str, Any], out: str,
                 previous: dict[str, Any] | None = None) -> str:
    """Print the tables and write the raw rows, the summary and the report to ``out``.

    ``previous`` is the report of the run whose rows are rendered again (``--rebuild``):
    its command and date are kept, since they describe how and when the rows were made.
    """
    text = build_table(rows, machine, settings)
    print(text)
    counts = sorted({row['n'] for row in rows})
    per_n = {str(n): summarise([r for r in rows if r['n'] == n and r['kind'] == 'random'])
             for n in counts}
    # The title line and the machine line are the report's own fields.
    body = '\n'.join(line for line in text.splitlines()[1:] if not line.startswith('Machine:'))
    tables, notes = report.tables_from_markdown(body)
    machine_line = (f'{machine.get("arch")}, {machine.get("cpu")}, {machine.get("cores")} '
                    f'cores, Python {machine.get("python", "?")}, load average '
                    f'{machine.get("load_at_start", "unknown")} at the start')
    report.write_result(out, _jsonable({'machine': machine, 'settings': settings,
                                        'targets': TARGETS, 'summary': per_n, 'rows': rows}),
                        report.make_report(
                            'Against a trajectory optimiser: CasADi + IPOPT multiple shooting',
                            previous['command'] if previous else report.command(
                                'bench/compare.py'),
                            report.description(__doc__), tables, notes, machine_line,
                            previous['date'] if previous else None))
    return text


# -- main ------------------------------------------------------------------------------------
def main(argv: Sequence[str] | None = None) -> int:
    """Run the comparison (or re-render an earlier one), print and write the report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='smoke run: 3 random cases per n')
    parser.add_argument('--cases', type=int, default=None,
                        help='random cases per n (default 40; --quick: 3)')
    parser.add_argument('--repeats', type=int, default=5, help='timed runs per case')
    parser.add_argument('--repeat-budget', type=float, default=2.0,
                        help='stop repeating a case once its runs took this many seconds')
    parser.add_argument('--jobs', type=int, default=2,
                        help='worker processes, each running whole cases (default 2)')
    parser.add_argument('--seed', type=int, default=2024)
    parser.add_argument('--trailers', type=int, nargs='+', default=list(TRAILER_COUNTS),
                        help='numbers of trailers to run (default 1 2 3 4)')
    parser.add_argument('--out', default=os.path.join(_HERE, 'results', 'compare.json'))
    parser.add_argument('--rebuild', metavar='JSON', default=None,
                        help='only re-render the report from the raw rows of an earlier run')
    args = parser.parse_args(argv)
    if args.rebuild:
        with open(args.rebuild, encoding='utf-8') as handle:
            raw = json.load(handle)
        write_report([_from_json(row) for row in raw['rows']], raw['machine'],
                     raw['settings'], args.out, raw.get('report'))
        return 0
    count = args.cases if args.cases is not None else (3 if args.quick else 40)
    # The comparison needs its baseline: without casadi every baseline row would be a
    # crash and the ratios meaningless, so the run stops before planning anything.
    try:
        import casadi  # noqa: F401
    except ImportError:
        print('bench/compare.py needs casadi for its baseline (pip install casadi)',
              file=sys.stderr)
        return 2
    # Overflow warnings of failing numerical searches are reported as failures instead.
    warnings.filterwarnings('ignore', category=RuntimeWarning)

    # Step 1: the cases (the figures are n = 2 cases of their own kind).
    counts = tuple(args.trailers)
    cases = [case for n in counts
             for case in (figure_cases() if n == 2 else []) + random_cases(n, count, args.seed)]
    machine = machine_info()
    began = time.perf_counter()

    # Step 2: every case with all three methods.
    rows, build_times = run_all(cases, args.repeats, args.repeat_budget, args.jobs)

    # Step 3: the report.
    settings = {'random cases per n': count, 'n': ', '.join(map(str, counts)),
                'T': f'{DURATION:g} s', 'seed': args.seed,
                'repeats': f'{args.repeats} (fewer once a case took {args.repeat_budget:g} s)',
                'worker processes': args.jobs,
                'success': f'final error <= {SUCCESS_TOLERANCE:g} on the true equations',
                'our time limit': f'{TIME_LIMIT:g} s',
                'baseline': '50 intervals, RK4 x 4, IPOPT max_iter 3000',
                'baseline build (s)': '/'.join(f'{build_times.get(n, math.nan):.2f}'
                                               for n in counts),
                'our chart compilation (s)': '/'.join(
                    f'{build_times.get(("charts", n), math.nan):.2f}' for n in counts),
                'total run time': f'{time.perf_counter() - began:.0f} s'}
    write_report(rows, machine, settings, args.out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
