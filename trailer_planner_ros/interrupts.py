"""Recognising a requested stop (SIGINT) when rclpy reports it as a RuntimeError.

When SIGINT arrives while the executor converts a received message to Python, the
``KeyboardInterrupt`` raised inside the conversion comes out of rclpy as a
``RuntimeError`` ("Unable to convert call argument '0' to Python object"), and the
context may still be up at that moment because rclpy shuts it down from another
thread. A node's ``main()`` therefore records SIGINT itself: a Python handler,
installed before ``rclpy.init`` (which chains to it), notes the signal and then
behaves like Python's default handler.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType
from typing import Any, Optional


class InterruptRecord:
    """Remembers whether SIGINT has been received since :meth:`install`."""

    def __init__(self) -> None:
        self._received = threading.Event()
        self._previous: Any = None

    def install(self) -> 'InterruptRecord':
        """Install the recording SIGINT handler; returns ``self``.

        Outside the main thread (where Python allows no signal handler) nothing is
        installed and only the context's state is consulted.
        """
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._on_sigint)
        return self

    def uninstall(self) -> None:
        """Restore the SIGINT handler found by :meth:`install`."""
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None

    def _on_sigint(self, signum: int, frame: Optional[FrameType]) -> None:
        self._received.set()
        raise KeyboardInterrupt

    @property
    def received(self) -> bool:
        """Whether SIGINT has arrived."""
        return self._received.is_set()

    def explains(self, context_ok: bool) -> bool:
        """Whether an error from the executor is the requested stop.

        Parameters
        ----------
        context_ok : bool
            ``rclpy.ok()`` at the time of the error.

        Returns
        -------
        bool
            True when SIGINT has arrived or the context is already shut down.
        """
        return self.received or not context_ok
