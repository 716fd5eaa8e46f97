"""A fresh ``trailer-plan`` process: wall time from start to answer, warm disk cache.

Run: ``python bench/bench_cli.py [--repeats 7]``. Times, as whole processes, (a) the
import of the command line (``python -c 'import trailer_planner_ros.cli'``), (b)
``trailer-plan`` for the paper's Figure 1 in the minimal and the gentle mode
(``--duration 1``) with the chart formulas already in the disk cache
(:mod:`trailer_planner_ros.core.chart_cache`; one run first fills it), (c) the same
with the disk cache off (``TRAILER_PLANNER_CACHE=off``: every formula compiled).
Reports the median, minimum and maximum wall time of ``--repeats`` runs each, run in
turn so that a change of the machine's speed spreads over all of them.

The timed processes run with Python's default bytecode cache (``PYTHONDONTWRITEBYTECODE``
is removed from their environment): the warm-up run writes the package's compiled
modules, as a user's first run or a non-editable ``pip install`` does, so the figures
do not include compiling the package's sources again in every process.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import report  # noqa: E402  (bench/report.py)

FIGURE_1 = ['--trailers', '2', '--start', '0', '0', '0', '0', 'pi/4',
            '--goal', '0', '1', '0', 'pi/4', '3*pi/4', '--duration', '1']


def commands() -> dict:
    """Return the timed commands by name: (argv, extra environment)."""
    cli = [sys.executable, '-m', 'trailer_planner_ros.cli']
    return {
        'import trailer_planner_ros.cli': ([sys.executable, '-c',
                                            'import trailer_planner_ros.cli'], {}),
        'trailer-plan Figure 1 minimal, warm cache': (cli + FIGURE_1 + ['--mode', 'minimal'],
                                                      {}),
        'trailer-plan Figure 1 gentle, warm cache': (cli + FIGURE_1 + ['--mode', 'gentle'], {}),
        'trailer-plan Figure 1 gentle, no disk cache': (
            cli + FIGURE_1 + ['--mode', 'gentle'], {'TRAILER_PLANNER_CACHE': 'off'}),
    }


def main() -> int:
    """Time the commands and write the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=7)
    parser.add_argument('--out', default=os.path.join(os.path.dirname(__file__), 'results',
                                                      'bench_cli.json'))
    args = parser.parse_args()
    machine = report.machine()
    cache = tempfile.mkdtemp(prefix='trailer_planner_cache_')
    base = dict(os.environ, TRAILER_PLANNER_CACHE=cache)
    base.pop('PYTHONDONTWRITEBYTECODE', None)
    timed = commands()
    # One run of each fills the disk cache and the bytecode cache and warms the OS's caches.
    for argv, extra in timed.values():
        subprocess.run(argv, env=dict(base, **extra), capture_output=True, check=True)
    walls: dict = {name: [] for name in timed}
    for _ in range(args.repeats):
        for name, (argv, extra) in timed.items():
            began = time.perf_counter()
            subprocess.run(argv, env=dict(base, **extra), capture_output=True, check=True)
            walls[name].append(time.perf_counter() - began)
    rows = [[name, f'{statistics.median(values):.2f}', f'{min(values):.2f}',
             f'{max(values):.2f}'] for name, values in walls.items()]
    for line in rows:
        print(' | '.join(line), flush=True)
    tables = [{'caption': f'Wall time of a fresh process (s), {args.repeats} runs each',
               'columns': ['command', 'median', 'min', 'max'], 'rows': rows}]
    report.write_result(args.out, {'walls': walls}, report.make_report(
        'A fresh trailer-plan process', report.command('bench/bench_cli.py'),
        report.description(__doc__), tables, [], machine))
    return 0


if __name__ == '__main__':
    sys.exit(main())
