"""Functions the planning-process tests run in the worker (imported there by name)."""

from __future__ import annotations

import os
import time


def sleep_for(seconds: float, time_limit: float) -> float:
    """Sleep ``seconds`` (ignoring ``time_limit``) and return them."""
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


def swallow_for(seconds: float, time_limit: float) -> float:
    """Sleep ``seconds`` in steps, swallowing every exception (an abort included)."""
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        try:
            time.sleep(0.05)
        except Exception:
            pass
    return seconds
