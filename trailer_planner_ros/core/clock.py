"""The planner's search clock: wall time without the one-time compilation of chart formulas.

A chart's formulas are generated and compiled the first time a pattern is used in a
process (:func:`.chart.chart_functions`), and two more compiled functions the first time
they are asked for: together about 1 s for each five-trailer pattern on a 2-core machine,
and a search may meet dozens of patterns. That cost is paid once per process, like a
trajectory optimiser's solver build, and says nothing about the search; a time limit
that counted it would refuse, in a fresh process, goals that the same search reaches in
a warm one. Every deadline of the planner and its solvers is therefore a value of
:func:`search_clock`, which stops while formulas compile.

The compilation time is counted for the whole process (a thread that compiles stops
every thread's search clock; the planning node plans on one thread). Inside
:func:`compile_allowance` (the planner's :func:`.planner.plan` uses
:data:`COMPILE_ALLOWANCE`) at most the given number of seconds is left out, so that
one call stays bounded in wall time however many patterns it meets; what it compiled
stays cached for the next call.
"""

from __future__ import annotations

import contextlib
import threading
import time
from typing import Iterator

__all__ = ['COMPILE_ALLOWANCE', 'compile_allowance', 'compile_seconds', 'compiling',
           'search_clock']

#: Most seconds of compilation one :func:`.planner.plan` call leaves out of its time
#: limit (all 64 five-trailer patterns with their lazy functions compile in 63 s here).
COMPILE_ALLOWANCE = 60.0

_lock = threading.Lock()
_compiling = 0          # nesting depth of :func:`compiling` (only the outermost counts)
_compile_seconds = 0.0  # total wall time spent compiling chart formulas in this process
_compile_started = 0.0
_allowance = threading.local()  # (compile_seconds at entry, seconds) of compile_allowance


def _now_and_compiled() -> tuple[float, float]:
    """Return (perf_counter, compile seconds so far), read together under the lock."""
    with _lock:
        now = time.perf_counter()
        running = now - _compile_started if _compiling else 0.0
        return now, _compile_seconds + running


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


@contextlib.contextmanager
def compile_allowance(seconds: float) -> Iterator[None]:
    """Leave at most ``seconds`` of compilation out of :func:`search_clock` (this thread).

    Deadlines must be taken inside the context; nested contexts restore the outer one.
    """
    previous = getattr(_allowance, 'value', None)
    _allowance.value = (_now_and_compiled()[1], float(seconds))
    try:
        yield
    finally:
        _allowance.value = previous


def compile_seconds() -> float:
    """Return the wall time (s) this process has spent compiling chart formulas so far."""
    return _now_and_compiled()[1]


def search_clock() -> float:
    """Return :func:`time.perf_counter` minus the compilation time left out (s).

    Monotonic; it stands still while chart formulas compile (inside
    :func:`compile_allowance`, until the allowance is used up). Deadlines of the
    planner (``time_limit``) are measured on it.
    """
    now, compiled = _now_and_compiled()
    allowance = getattr(_allowance, 'value', None)
    if allowance is None:
        return now - compiled
    base, seconds = allowance
    return now - base - min(compiled - base, seconds)
