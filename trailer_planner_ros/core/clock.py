"""The planner's search clock: wall time without the one-time compilation of chart formulas.

A chart's formulas are generated and compiled the first time a pattern is used in a
process (:func:`.chart.chart_functions`), and two more compiled functions the first time
they are asked for: together about 1 s for each five-trailer pattern on a 2-core machine,
and a search may meet dozens of patterns. That cost is paid once per process, like a
trajectory optimiser's solver build, and says nothing about the search; a time limit
that counted it would refuse, in a fresh process, goals that the same search reaches in
a warm one. Every deadline of the planner and its solvers is therefore a value of
:func:`search_clock`, which stops while formulas compile.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Iterator

_lock = threading.Lock()
_compiling = 0          # nesting depth of :func:`compiling` (only the outermost counts)
_compile_seconds = 0.0  # total wall time spent compiling chart formulas in this process
_compile_started = 0.0


@contextlib.contextmanager
def compiling() -> Iterator[None]:
    """Context manager around a one-time compilation: its wall time is not searched."""
    global _compiling, _compile_seconds, _compile_started
    with _lock:
        _compiling += 1
        if _compiling == 1:
            _compile_started = time.perf_counter()
    try:
        yield
    finally:
        with _lock:
            _compiling -= 1
            if _compiling == 0:
                _compile_seconds += time.perf_counter() - _compile_started


def compile_seconds() -> float:
    """Return the wall time (s) this process has spent compiling chart formulas so far."""
    with _lock:
        running = time.perf_counter() - _compile_started if _compiling else 0.0
        return _compile_seconds + running


def search_clock() -> float:
    """Return :func:`time.perf_counter` minus :func:`compile_seconds` (s).

    Monotonic; it stands still while chart formulas compile. Deadlines of the planner
    (``time_limit``) are measured on it.
    """
    return time.perf_counter() - compile_seconds()
