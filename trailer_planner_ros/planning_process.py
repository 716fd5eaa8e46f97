"""A worker process that runs the planning core off the node's process.

Planning is pure Python and numpy for tens of milliseconds to seconds. In the node's
own process it would hold the interpreter lock against the command timer; in a worker
process it runs on another core and the node only waits for the (pickled) plan.

The worker is ``python -m trailer_planner_ros.planning_process`` (the same
interpreter), started once per node. It imports only the planning core, never the
caller's main module (so scripts without a ``__main__`` guard are safe), and serves
length-prefixed pickled calls on its stdin/stdout. A call that does not come back
within its time limit plus :data:`GRACE` seconds, or a worker that dies, ends the
worker; the next call starts a new one. Nothing here imports rclpy.

A call in progress can be abandoned from another thread (:meth:`PlanningProcess.abort`):
the worker gets SIGUSR1, whose handler raises :class:`PlanningAborted` inside the
running call (the core caches with ``functools``, which store nothing for a call that
raises, so the worker keeps its compiled chart formulas and stays usable). A signal
that arrives while the worker is between calls (the request still on its way) is kept
and abandons the next call as soon as it starts; where it was meant for a call that
had already answered, the caller runs its own call again. A worker that does not answer
within :data:`ABORT_TIMEOUT` s of the signal is ended.

Test hook: the environment variable :data:`DELAY_VARIABLE` (seconds, read by the worker
at start-up) makes the worker sleep that long before every call, so that tests of
cancel and preemption have a plan that is still being computed. It is meant for tests
only; nothing in the package sets it.
"""

from __future__ import annotations

import importlib
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from typing import Any, BinaryIO, Callable, Optional

__all__ = ['PlanningProcess', 'PlanningProcessError', 'PlanningAborted', 'GRACE',
           'WORKER_ENVIRONMENT', 'ABORT_TIMEOUT', 'DELAY_VARIABLE']

#: Seconds a call may overrun its time limit before the worker is ended: the plan's
#: summary after the search (seconds for a route plan of tens of segments). The planner
#: itself stops at its time limit (a safety net, core/clock.py) with PlanningTimeout.
GRACE = 30.0
#: Seconds the worker gets to start and import the core.
START_TIMEOUT = 60.0
#: Environment variables the worker gets unless the caller's environment sets them: one
#: BLAS thread. The planner's matrices are small; OpenBLAS's default of one thread per
#: core made no plan faster (five-trailer route plans: the same wall time, 1.5 times
#: the CPU time) and would take the core the node's command timer runs on.
WORKER_ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1',
                      'MKL_NUM_THREADS': '1'}
#: Seconds the worker gets to answer an abandoned call before it is ended.
ABORT_TIMEOUT = 2.0
#: Test-only environment variable: seconds the worker sleeps before every call.
DELAY_VARIABLE = 'TRAILER_PLANNER_TEST_PLANNING_DELAY'
#: Longest wait (s) of one ``select`` on the reply pipe: an abort shortens the deadline.
_POLL = 0.05
_HEADER = struct.Struct('!Q')


class PlanningProcessError(RuntimeError):
    """The worker process died or did not answer in time (not a planning error)."""


class PlanningAborted(PlanningProcessError):
    """The call was abandoned by :meth:`PlanningProcess.abort` (not a planning error)."""


def _write(stream: BinaryIO, value: Any) -> None:
    data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exact(fd: int, size: int, deadline: Callable[[], float]) -> bytes:
    """Read ``size`` bytes; ``deadline()`` (monotonic s) is asked again while waiting."""
    chunks = []
    while size > 0:
        left = deadline() - time.monotonic()
        if left <= 0.0:
            raise TimeoutError
        ready, _, _ = select.select([fd], [], [], min(left, _POLL))
        if not ready:
            continue
        chunk = os.read(fd, min(size, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        size -= len(chunk)
    return b''.join(chunks)


def _read(fd: int, deadline: Callable[[], float]) -> Any:
    (size,) = _HEADER.unpack(_read_exact(fd, _HEADER.size, deadline))
    return pickle.loads(_read_exact(fd, size, deadline))


class PlanningProcess:
    """One worker process for blocking calls, restarted when it dies or hangs.

    Calls come from one thread at a time (a lock makes concurrent calls queue);
    :meth:`abort` and :meth:`close` may come from any thread.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._state = threading.Lock()  # guards _busy, _abort_deadline, _process swaps
        self._process: Optional[subprocess.Popen] = None
        self._closed = False
        self._calls = 0
        self._busy = False
        self._abort_deadline: Optional[float] = None
        self._start()

    def abort(self) -> bool:
        """Abandon the call in progress, if any; return whether there was one.

        Does not wait: the call raises :class:`PlanningAborted` in its own thread as
        soon as the worker answers (within :data:`ABORT_TIMEOUT` s, else the worker is
        ended and restarted by the next call).
        """
        with self._state:
            process = self._process
            if not self._busy or process is None or self._abort_deadline is not None:
                return self._busy
            self._abort_deadline = time.monotonic() + ABORT_TIMEOUT
        try:
            process.send_signal(signal.SIGUSR1)
        except Exception:
            pass  # it has just ended: the call fails and is reported as abandoned
        return True

    def _start(self) -> None:
        package_root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
        env = dict(WORKER_ENVIRONMENT, **os.environ)
        env['PYTHONPATH'] = os.pathsep.join(
            [package_root] + [p for p in env.get('PYTHONPATH', '').split(os.pathsep) if p])
        self._process = subprocess.Popen(
            [sys.executable, '-m', 'trailer_planner_ros.planning_process'],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, env=env, close_fds=True)

    def _end(self) -> None:
        process, self._process = self._process, None
        if process is None:
            return
        try:
            process.kill()
            process.wait(timeout=5.0)
        except Exception:
            pass
        for stream in (process.stdin, process.stdout):
            try:
                if stream is not None:
                    stream.close()
            except Exception:
                pass

    def run(self, function: Any, *args: Any, time_limit: float, **kwargs: Any) -> Any:
        """Call ``function(*args, time_limit=time_limit, **kwargs)`` in the worker.

        ``function`` must be importable by its module and name. Returns its result;
        re-raises its exception (planning errors come through as they are).

        Raises
        ------
        PlanningProcessError
            The worker died, or gave no answer within ``time_limit + GRACE`` s (it is
            ended; the next call starts a new one), or this object was closed.
        """
        with self._lock:
            if self._closed:
                raise PlanningProcessError('the planning process was shut down')
            if self._process is None or self._process.poll() is not None:
                self._end()
                self._start()
            process = self._process
            assert process is not None and process.stdin is not None
            assert process.stdout is not None
            limit = float(time_limit) + GRACE
            # (the first call also waits for the worker to start)
            end = time.monotonic() + limit + START_TIMEOUT * (self._calls == 0)

            def deadline() -> float:
                aborted = self._abort_deadline
                return end if aborted is None else min(end, aborted)

            with self._state:
                self._busy, self._abort_deadline = True, None
            try:
                _write(process.stdin, (function.__module__, function.__qualname__, args,
                                       dict(kwargs, time_limit=time_limit)))
                status, value = _read(process.stdout.fileno(), deadline)
            except TimeoutError:
                self._end()
                if self._abort_deadline is not None:
                    raise PlanningAborted('the planning call was abandoned (the worker '
                                          'was ended; it will be restarted)') from None
                raise PlanningProcessError(
                    f'the planning process gave no answer within {time_limit:g} s + '
                    f'{GRACE:g} s; it was restarted') from None
            except (EOFError, OSError, ValueError, pickle.UnpicklingError) as exc:
                code = process.poll()
                self._end()
                if self._closed:
                    raise PlanningProcessError('the planning process was shut down') from None
                if self._abort_deadline is not None:
                    raise PlanningAborted('the planning call was abandoned') from None
                raise PlanningProcessError(
                    f'the planning process died (exit code {code}, {exc!r}); it will be '
                    'restarted') from None
            finally:
                self._calls += 1
                with self._state:
                    aborted = self._abort_deadline is not None
                    self._busy, self._abort_deadline = False, None
        if status == 'ok':
            return value
        if isinstance(value, PlanningAborted) and not aborted:
            # A signal meant for the previous call, delivered late: run this one again.
            return self.run(function, *args, time_limit=time_limit, **kwargs)
        raise value

    def close(self) -> None:
        """End the worker process (idempotent; a call in progress fails at once)."""
        self._closed = True
        self._end()


class _Calling:
    """Whether the worker is inside a call, and whether an abort waits for the next one.

    SIGUSR1 abandons the call in progress; between calls it is kept (``pending``) and
    abandons the next call before it runs.
    """

    active = False
    pending = False


def _abandoned() -> Exception:
    """Return the abandonment error.

    Of the importable module's class (this one runs as ``__main__``), so that the node
    can unpickle it.
    """
    module = importlib.import_module('trailer_planner_ros.planning_process')
    return module.PlanningAborted('the planning call was abandoned')


def _on_abort(signum: int, frame: Any) -> None:
    if _Calling.active:
        _Calling.active = False
        raise _abandoned()
    _Calling.pending = True


def _serve() -> int:
    """Worker loop: read calls from stdin, write ('ok', result) or ('error', exc)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends this process itself
    signal.signal(signal.SIGUSR1, _on_abort)
    delay = float(os.environ.get(DELAY_VARIABLE, '0') or 0.0)
    import trailer_planner_ros.core  # noqa: F401  (import numpy, scipy and the core now)
    requests = sys.stdin.buffer
    replies = sys.stdout.buffer
    sys.stdout = sys.stderr  # stray prints must not corrupt the reply stream
    while True:
        header = requests.read(_HEADER.size)
        if len(header) < _HEADER.size:
            return 0  # the node closed the pipe
        (size,) = _HEADER.unpack(header)
        module, name, args, kwargs = pickle.loads(requests.read(size))
        try:
            try:
                _Calling.active = True
                if _Calling.pending:
                    # An abort that arrived before this call started ends it unrun.
                    _Calling.pending = False
                    raise _abandoned()
                if delay > 0.0:
                    time.sleep(delay)
                function = importlib.import_module(module)
                for part in name.split('.'):
                    function = getattr(function, part)
                result = function(*args, **kwargs)
            finally:
                _Calling.active = False
            reply: tuple = ('ok', result)
        except Exception as exc:  # PlanningAborted too
            reply = ('error', exc)
        try:
            _write(replies, reply)
        except Exception as exc:  # e.g. a result that does not pickle
            _write(replies, ('error', PlanningProcessError(
                f'the planning process could not send its result: {exc!r}')))


if __name__ == '__main__':
    sys.exit(_serve())
