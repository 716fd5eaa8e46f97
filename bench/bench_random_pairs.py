"""The 500 seeded random start/goal pairs, planned and executed in closed loop.

Run: ``python bench/bench_random_pairs.py [--pairs 500] [--first 0] [--only I,J,...]
[--jobs 2] [--mode gentle] [--budget default] [--set NAME=VALUE ...] [--compare OTHER.json]
[--out bench/results/random_pairs]``.

Pairs as in ``bench_planner.random_case``: n = 1..5 in turn, ξ in [−1, 1]², θ0 in
[−1, 1], hitch angles in [−2, 2], every fourth pair with one joint exactly on the
singular locus (±π/2) at the start or at the goal; T = 1 s, L = 1 m. Each pair is
planned (``plan(..., duration=1)`` with the default search budget and time limit, as
the CLI and the node), then executed in closed loop on the original
trailer equations (:func:`execute`, DOP853, rtol = atol = 1e-12). Reported per n: pairs
planned, the error that made the others fail, the closed-loop final error distribution
(max over coordinates, angles modulo 2π), segment counts, the smallest chart margin and
the planning CPU time and the search steps. Every pair's record keeps its plan's digest
(:meth:`Plan.digest`): ``--compare OTHER.json`` counts the pairs whose plan differs
from another run's (the same code on another machine, or under load: none should).
A plan that misses the bound is executed once more as a
reference, with rtol = atol = 1e-13 and steps of at most 1 ms: where that run reaches
the goal, the miss is the integrator's (its error estimate underrates the closed loop's
sensitivity near a chart boundary), not the plan's. With ``--retry-limit S`` every pair
of at most ``--retry-trailers`` trailers that was not planned is planned once more with
a time limit of S seconds (and ``--retry-charts`` charts), reported in its own column.
By default only n ≤ 3 is retried, where the failures of the 10 s run are searches that
ran out of time; ``--retry-trailers 5`` retries every n (slow: each failing pair uses
the whole limit). ``--redo-misses`` plans and executes again the pairs of ``<out>.json``
that missed the bound, in place. Writes ``<out>.json``: every pair under ``pairs`` (a
retried pair keeps its first record and adds ``retry``), the run's ``header`` line and
the table in its ``report``. ``--only`` plans the listed pairs alone and ``--set`` changes
one field of the budget preset (``--set middle_share=0.25``), for the evidence of a
tuned share in docs/tuning.md.
"""

from __future__ import annotations

import argparse
import ast
from concurrent.futures import ProcessPoolExecutor
import dataclasses
import json
import os
import platform
import sys
import time
import warnings

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import single_thread  # noqa: E402,F401  (before numpy: one BLAS thread per process)

import numpy as np  # noqa: E402

from bench_planner import random_case  # noqa: E402
import report  # noqa: E402  (bench/report.py)
from trailer_planner_ros.core import (TIME_LIMIT, TrailerPlannerError,  # noqa: E402
                                      error_name, execute, plan)
from trailer_planner_ros.core.budget import SearchBudget, resolve_budget  # noqa: E402
from trailer_planner_ros.core.planner import configuration_error  # noqa: E402

MAX_TRAILERS = 5
#: Largest accepted closed-loop final error (m, rad).
ERROR_BOUND = 1e-7

#: Reference integration of the plans that miss ERROR_BOUND: tolerances and largest step (s).
REFERENCE_TOLERANCE = 1e-13
REFERENCE_MAX_STEP = 1e-3


def pairs(count: int) -> list:
    """Return ``count`` seeded pairs: (index, n, singular, start, goal)."""
    rngs = {n: np.random.default_rng(5000 + n) for n in range(1, MAX_TRAILERS + 1)}
    out = []
    for index in range(count):
        n = index % MAX_TRAILERS + 1
        singular = (index // MAX_TRAILERS) % 4 == 0
        start, goal = random_case(rngs[n], n, singular)
        out.append((index, n, singular, start.tolist(), goal.tolist()))
    return out


def _error(final: np.ndarray, goal: list) -> float:
    """Max-norm distance of two configurations: m, and rad modulo 2π (the same heading)."""
    return configuration_error(np.asarray(final, dtype=float), np.asarray(goal, dtype=float))


def run_pair(case: tuple, mode: str, time_limit: float, max_charts: int | None = None,
             budget: str | SearchBudget = 'default') -> dict:
    """Plan and execute one pair; return its record."""
    warnings.filterwarnings('ignore')
    index, n, singular, start, goal = case
    record: dict = {'index': index, 'n': n, 'singular': singular, 'start': start,
                    'goal': goal}
    began = time.process_time()
    try:
        result = plan(start, goal, mode=mode, duration=1.0, time_limit=time_limit,
                      max_charts=max_charts, budget=budget)
    except TrailerPlannerError as exc:
        # The start and the end of a long reason: why a chain was needed, and where the
        # last attempt (the straightening route) failed.
        reason = str(exc)
        reason = reason if len(reason) <= 600 else f'{reason[:300]} … {reason[-300:]}'
        record.update(planned=False, error=error_name(exc), reason=reason,
                      cpu_s=time.process_time() - began)
        return record
    record.update(planned=True, cpu_s=time.process_time() - began,
                  segments=len(result.segments), margin=float(result.min_chart_margin),
                  effort=float(result.effort), steps=result.search_steps,
                  digest=result.digest())
    try:
        final = execute(result).final
        record['final_error'] = _error(final, goal)
    except TrailerPlannerError as exc:
        record.update(final_error=float('inf'), execute_error=f'{error_name(exc)}: {exc}')
    if record['final_error'] > ERROR_BOUND:
        try:
            final = execute(result, rtol=REFERENCE_TOLERANCE, atol=REFERENCE_TOLERANCE,
                            max_step=REFERENCE_MAX_STEP).final
            record['reference_error'] = _error(final, goal)
        except TrailerPlannerError as exc:
            record.update(reference_error=float('inf'),
                          reference_execute_error=f'{error_name(exc)}: {exc}')
    return record


def _quantiles(values: list, qs: tuple = (0.5, 0.95, 1.0)) -> str:
    if not values:
        return '–'
    # 'nearest' keeps an infinite error (an execution that failed) out of interpolation.
    return ', '.join(f'{v:.2g}' for v in np.quantile(values, qs, method='nearest'))


def table(records: list, mode: str, jobs: int, elapsed: float, header: str = '') -> str:
    """Markdown summary of ``records`` (``header`` replaces the machine line)."""
    load = os.getloadavg()[0] if hasattr(os, 'getloadavg') else float('nan')
    lines = [
        header or f'machine: {platform.machine()}, {os.cpu_count()} CPUs, load average '
        f'{load:.1f}, python {platform.python_version()}; mode {mode}, T = 1 s, L = 1 m; '
        f'{len(records)} pairs in {elapsed:.0f} s on {jobs} processes',
        '',
        '| n | pairs | planned | final error ≤ 1e-7 | of the others, ≤ 1e-7 in the reference '
        'run | final error (median, p95, max) | segments (median, max) '
        '| min margin (min, median) | CPU s (median, p95, max) | failures '
        '| retried: planned, ≤ 1e-7 (CPU s max) |',
        '|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for n in range(1, MAX_TRAILERS + 1):
        rows = [r for r in records if r['n'] == n]
        done = [r for r in rows if r['planned']]
        errors = [r['final_error'] for r in done]
        good = sum(e <= ERROR_BOUND for e in errors)
        missed = [r for r in done if r['final_error'] > ERROR_BOUND]
        explained = sum(r.get('reference_error', np.inf) <= ERROR_BOUND for r in missed)
        segments = [r['segments'] for r in done]
        margins = [r['margin'] for r in done]
        failures: dict = {}
        for r in rows:
            if not r['planned']:
                failures[r['error']] = failures.get(r['error'], 0) + 1
        lines.append(
            f'| {n} | {len(rows)} | {len(done)} | {good} | {explained}/{len(missed)} | '
            f'{_quantiles(errors)} | '
            + (f'{int(np.median(segments))}, {max(segments)}' if segments else '–') + ' | '
            + (f'{min(margins):.3g}, {np.median(margins):.3g}' if margins else '–') + ' | '
            + _quantiles([r['cpu_s'] for r in rows]) + ' | '
            + (', '.join(f'{k} {v}' for k, v in sorted(failures.items())) or '–') + ' | '
            + _retry_cell([r['retry'] for r in rows if 'retry' in r]) + ' |')
    total = sum(r['planned'] for r in records)
    good = sum(r['planned'] and r['final_error'] <= ERROR_BOUND for r in records)
    singular = [r for r in records if r['singular']]
    explained = sum(r['planned'] and r['final_error'] > ERROR_BOUND
                    and r.get('reference_error', np.inf) <= ERROR_BOUND for r in records)
    lines += ['', f'All: {total}/{len(records)} planned, {good} with final error ≤ 1e-7 '
              f'(and {explained} more in the reference run); '
              f'pairs with a joint on the locus: {sum(r["planned"] for r in singular)}/'
              f'{len(singular)} planned.']
    retried = [r['retry'] for r in records if 'retry' in r]
    if retried:
        limits = sorted({(r['time_limit'], r['max_charts']) for r in retried})
        planned = [r for r in retried if r['planned']]
        lines.append(
            f'Retried with a longer search ({", ".join(f"{t:g} s, {c} charts" for t, c in limits)}'
            f'): {len(planned)}/{len(retried)} planned, '
            f'{sum(r["final_error"] <= ERROR_BOUND for r in planned)} with final error ≤ 1e-7.')
    return '\n'.join(lines) + '\n'


def _retry_cell(retried: list) -> str:
    if not retried:
        return '–'
    planned = [r for r in retried if r['planned']]
    good = sum(r['final_error'] <= ERROR_BOUND for r in planned)
    return (f'{len(planned)}/{len(retried)}, {good} '
            f'({max(r["cpu_s"] for r in retried):.1f})')


def main() -> int:
    """Run the pairs and write the tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--pairs', type=int, default=500)
    parser.add_argument('--first', type=int, default=0,
                        help='index of the first pair (a run of pairs FIRST .. PAIRS - 1)')
    parser.add_argument('--jobs', type=int, default=2)
    parser.add_argument('--mode', default='gentle')
    parser.add_argument('--time-limit', type=float, default=TIME_LIMIT,
                        help='safety net per plan (s)')
    parser.add_argument('--budget', default='default', help='search budget preset')
    parser.add_argument('--set', action='append', default=[], metavar='NAME=VALUE',
                        help='change one field of the budget preset (repeatable)')
    parser.add_argument('--only', default=None,
                        help='comma-separated pair indices: plan these pairs alone')
    parser.add_argument('--compare', default=None,
                        help='another run\'s JSON: count the pairs whose plan differs')
    parser.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results',
                                                      'random_pairs'))
    parser.add_argument('--retry-limit', type=float, default=None,
                        help='plan the unplanned pairs again with this time limit (s)')
    parser.add_argument('--retry-charts', type=int, default=16)
    parser.add_argument('--retry-trailers', type=int, default=3,
                        help='retry only pairs with at most this many trailers')
    parser.add_argument('--rebuild', action='store_true',
                        help="rewrite <out>.json's table from its pairs (keeps its machine line)")
    parser.add_argument('--redo-misses', action='store_true',
                        help='plan and execute again the pairs of <out>.json whose final '
                             'error exceeds the bound (e.g. after a fix of the error '
                             'measure), replacing their records, then rebuild')
    args = parser.parse_args()
    if args.redo_misses:
        records, header = load(args.out + '.json')
        cases = pairs(len(records))
        again = [k for k, r in enumerate(records)
                 if r['planned'] and not r['final_error'] <= ERROR_BOUND]
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            redone = list(pool.map(run_pair, [cases[k] for k in again],
                                   [args.mode] * len(again), [args.time_limit] * len(again)))
        for k, record in zip(again, redone):
            record['redone'] = True
            if 'retry' in records[k]:
                record['retry'] = records[k]['retry']
            records[k] = record
        print(f'redone {len(again)} pairs: {again}', file=sys.stderr)
        save(args.out + '.json', records, table(records, args.mode, args.jobs, 0.0, header))
        args.rebuild = True
    if args.rebuild:
        records, header = load(args.out + '.json')
        text = table(records, args.mode, args.jobs, 0.0, header)
        print(text)
        save(args.out + '.json', records, text)
        return 0
    machine = report.machine()
    if not 0 <= args.first < args.pairs:
        parser.error(f'--first must be in 0 .. {args.pairs - 1}, got {args.first}')
    cases = pairs(args.pairs)[args.first:]
    if args.only:
        wanted = {int(k) for k in args.only.split(',')}
        cases = [case for case in cases if case[0] in wanted]
    budget = edited_budget(args.budget, args.set)
    started = time.monotonic()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futures = [pool.submit(run_pair, case, args.mode, args.time_limit, None, budget)
                   for case in cases]
        records = []
        for k, future in enumerate(futures):
            records.append(future.result())
            if (k + 1) % 25 == 0:
                print(f'{k + 1}/{len(cases)} pairs, {time.monotonic() - started:.0f} s',
                      file=sys.stderr, flush=True)
        if args.retry_limit is not None:
            again = [k for k, r in enumerate(records)
                     if not r['planned'] and r['n'] <= args.retry_trailers]
            retries = [pool.submit(run_pair, cases[k], args.mode, args.retry_limit,
                                   args.retry_charts) for k in again]
            for k, future in zip(again, retries):
                retry = future.result()
                retry.update(time_limit=args.retry_limit, max_charts=args.retry_charts)
                for key in ('index', 'n', 'singular', 'start', 'goal'):
                    retry.pop(key)
                records[k]['retry'] = retry
    text = table(records, args.mode, args.jobs, time.monotonic() - started)
    if args.compare:
        text += compare_runs(records, load(args.compare)[0], args.compare)
    print(text)
    save(args.out + '.json', records, text, machine)
    return 0


def edited_budget(name: str, settings: list[str]) -> str | SearchBudget:
    """Return the preset ``name``, or a copy with each ``NAME=VALUE`` of ``settings``.

    A value is a Python literal: a number or a comma-separated tuple of numbers
    (``chain_share=0.5,0.5``).
    """
    if not settings:
        return name
    changes = {field: ast.literal_eval(text)
               for field, _, text in (item.partition('=') for item in settings)}
    return dataclasses.replace(resolve_budget(name), **changes)


def compare_runs(records: list, other: list, name: str) -> str:
    """Return a line counting the pairs planned differently from ``other``'s run."""
    theirs = {r['index']: r for r in other}
    common = [r for r in records if r['index'] in theirs]
    differ = [r['index'] for r in common
              if (r.get('digest'), r['planned']) != (theirs[r['index']].get('digest'),
                                                     theirs[r['index']]['planned'])]
    listed = f' (pairs {", ".join(map(str, differ[:20]))})' if differ else ''
    return (f'\nCompared with {os.path.basename(name)}: {len(differ)} of {len(common)} '
            f'plans differ{listed}.\n')


def load(path: str) -> tuple[list, str]:
    """Return the records and the header line of a result file (or of a bare record list)."""
    with open(path, encoding='utf-8') as stream:
        document = json.load(stream)
    if isinstance(document, list):
        return document, ''
    return document['pairs'], document.get('header', '')


def save(path: str, records: list, text: str, machine: str | None = None) -> None:
    """Write the records, the table's header line and the table as the result's report.

    Without ``machine`` (a table rebuilt from earlier records) the report keeps the
    machine, command and date of the run that produced the records.
    """
    header, _, body = text.partition('\n')
    tables, notes = report.tables_from_markdown(body)
    tables[0]['caption'] = 'Per n: seeded pairs, planned and executed in closed loop'
    command, date = report.command('bench/bench_random_pairs.py'), None
    if machine is None:
        try:
            with open(path, encoding='utf-8') as stream:
                previous = json.load(stream)['report']
            machine, command, date = previous['machine'], previous['command'], previous['date']
        except (OSError, KeyError, TypeError, ValueError):
            machine = report.machine(load=False)
    report.write_result(path, {'header': header, 'pairs': records}, report.make_report(
        'Random pairs planned and executed in closed loop', command,
        report.description(__doc__), tables, notes + [header], machine, date))


if __name__ == '__main__':
    sys.exit(main())
