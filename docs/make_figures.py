"""Regenerate the paper's Figures 1 and 2 in both planner modes with ``trailer-plan``.

Run from the repository root (needs matplotlib)::

    python docs/make_figures.py

Writes ``docs/figure{1,2}_{gentle,minimal}.png``. Both figures steer the two-trailer
system in T = 1 s (L = 1 m) into a goal on the singular locus θ2 − θ1 = π/2
(Pasillas-Lépine and Respondek, 2000, §5):

- Figure 1: ζ0 = (0, 0, 0, 0, π/4) to ζT = (0, 1, 0, π/4, 3π/4);
- Figure 2: ζ0 = (0, 0, 0, −π/4, 0) to the same ζT.

Each figure is drawn by calling the command line's ``main`` with ``--plot`` (and
``--closed-loop``, so that the summary printed for each figure also gives the
closed-loop final error).
"""

from __future__ import annotations

import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from trailer_planner_ros.cli import main  # noqa: E402  (after the path is set)

#: name -> (caption, start, goal), values as the command line reads them.
FIGURES = {
    'figure1': ('Paper Figure 1', ['0', '0', '0', '0', 'pi/4'],
                ['0', '1', '0', 'pi/4', '3*pi/4']),
    'figure2': ('Paper Figure 2', ['0', '0', '0', '-pi/4', '0'],
                ['0', '1', '0', 'pi/4', '3*pi/4']),
}

MODES = ('gentle', 'minimal')


def _pretty(values: list[str]) -> str:
    """``['0', '3*pi/4']`` -> ``'0, 3π/4'``."""
    return ', '.join(v.replace('*', '').replace('pi', 'π').replace('-', '−') for v in values)


def make_figure(name: str, mode: str, directory: str = HERE) -> int:
    """Plan and draw one figure in one mode; return the command line's exit status."""
    caption, start, goal = FIGURES[name]
    path = os.path.join(directory, f'{name}_{mode}.png')
    title = (f'{caption}, {mode} mode: ζ0 = ({_pretty(start)}) → ζT = ({_pretty(goal)}), '
             f'T = 1 s, L = 1 m')
    print(f'== {path}', flush=True)
    return main(['--trailers', '2', '--start', *start, '--goal', *goal, '--duration', '1',
                 '--mode', mode, '--closed-loop', '--plot', path, '--title', title])


def main_figures() -> int:
    """Draw every figure in every mode; return 0 when all succeeded, else 2."""
    statuses = [make_figure(name, mode) for name in FIGURES for mode in MODES]
    return 0 if all(status == 0 for status in statuses) else 2


if __name__ == '__main__':
    sys.exit(main_figures())
