"""Functions the planning-process tests run in the worker (imported there by name)."""

from __future__ import annotations

import os
import signal
import time


def _mark(started: str | None) -> None:
    """Create the file ``started`` (when given): the call is now running in the worker."""
    if started is not None:
        with open(started, 'w'):
            pass


def sleep_for(seconds: float, time_limit: float, started: str | None = None) -> float:
    """Sleep ``seconds`` (ignoring ``time_limit``) and return them.

    With ``started``, first create that file, so that a test can wait until the call runs.
    """
    _mark(started)
    time.sleep(seconds)
    return seconds


def exit_now(time_limit: float) -> None:
    """End the worker process abruptly."""
    os._exit(3)


def print_and_return(value: int, time_limit: float) -> int:
    """Print to stdout (which must not corrupt the reply stream), then return ``value``."""
    print('noise on stdout')
    return value


def environment_value(name: str, time_limit: float) -> str | None:
    """Return the worker's environment variable ``name`` (None when unset)."""
    return os.environ.get(name)


def ignore_abort_for(seconds: float, time_limit: float, started: str | None = None) -> float:
    """Sleep ``seconds`` with the abort signal (SIGUSR1) ignored, as a stuck call would.

    An exception handler around the sleep would not do: the signal's handler runs
    between any two bytecodes, the loop's own included. With ``started``, first create
    that file, as :func:`sleep_for` does.
    """
    previous = signal.signal(signal.SIGUSR1, signal.SIG_IGN)
    try:
        _mark(started)
        time.sleep(seconds)
    finally:
        signal.signal(signal.SIGUSR1, previous)
    return seconds
