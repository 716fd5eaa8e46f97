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
from typing import Any, BinaryIO, Optional

from .core.clock import COMPILE_ALLOWANCE

__all__ = ['PlanningProcess', 'PlanningProcessError', 'GRACE', 'WORKER_ENVIRONMENT']

#: Seconds a call may overrun its time limit before the worker is ended: the plan's
#: summary after the search (seconds for a route plan of tens of segments), and the
#: one-time compilation of chart formulas, which the planner's time limit does not count
#: up to COMPILE_ALLOWANCE s per call (core/clock.py; a fresh worker planning for five
#: trailers may compile for about a minute, 1 s per chart pattern it meets).
GRACE = 30.0 + COMPILE_ALLOWANCE
#: Seconds the worker gets to start and import the core.
START_TIMEOUT = 60.0
#: Environment variables the worker gets unless the caller's environment sets them: one
#: BLAS thread. The planner's matrices are small; OpenBLAS's default of one thread per
#: core made no plan faster (five-trailer route plans: the same wall time, 1.5 times
#: the CPU time) and would take the core the node's command timer runs on.
WORKER_ENVIRONMENT = {'OPENBLAS_NUM_THREADS': '1', 'OMP_NUM_THREADS': '1',
                      'MKL_NUM_THREADS': '1'}
_HEADER = struct.Struct('!Q')


class PlanningProcessError(RuntimeError):
    """The worker process died or did not answer in time (not a planning error)."""


def _write(stream: BinaryIO, value: Any) -> None:
    data = pickle.dumps(value, protocol=pickle.HIGHEST_PROTOCOL)
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exact(fd: int, size: int, deadline: float) -> bytes:
    chunks = []
    while size > 0:
        left = deadline - time.monotonic()
        if left <= 0.0:
            raise TimeoutError
        ready, _, _ = select.select([fd], [], [], left)
        if not ready:
            raise TimeoutError
        chunk = os.read(fd, min(size, 1 << 20))
        if not chunk:
            raise EOFError
        chunks.append(chunk)
        size -= len(chunk)
    return b''.join(chunks)


def _read(fd: int, deadline: float) -> Any:
    (size,) = _HEADER.unpack(_read_exact(fd, _HEADER.size, deadline))
    return pickle.loads(_read_exact(fd, size, deadline))


class PlanningProcess:
    """One worker process for blocking calls, restarted when it dies or hangs.

    Calls come from one thread at a time (a lock makes concurrent calls queue).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._process: Optional[subprocess.Popen] = None
        self._closed = False
        self._calls = 0
        self._start()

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
            try:
                _write(process.stdin, (function.__module__, function.__qualname__, args,
                                       dict(kwargs, time_limit=time_limit)))
                # (the first call also waits for the worker to start)
                status, value = _read(process.stdout.fileno(),
                                      time.monotonic() + limit + START_TIMEOUT * (
                                          self._calls == 0))
            except TimeoutError:
                self._end()
                raise PlanningProcessError(
                    f'the planning process gave no answer within {time_limit:g} s + '
                    f'{GRACE:g} s; it was restarted') from None
            except (EOFError, OSError, ValueError, pickle.UnpicklingError) as exc:
                code = process.poll()
                self._end()
                if self._closed:
                    raise PlanningProcessError('the planning process was shut down') from None
                raise PlanningProcessError(
                    f'the planning process died (exit code {code}, {exc!r}); it will be '
                    'restarted') from None
            finally:
                self._calls += 1
        if status == 'ok':
            return value
        raise value

    def close(self) -> None:
        """End the worker process (idempotent; a call in progress fails at once)."""
        self._closed = True
        self._end()


def _serve() -> int:
    """Worker loop: read calls from stdin, write ('ok', result) or ('error', exc)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node ends this process itself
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
            function = importlib.import_module(module)
            for part in name.split('.'):
                function = getattr(function, part)
            reply: tuple = ('ok', function(*args, **kwargs))
        except Exception as exc:
            reply = ('error', exc)
        try:
            _write(replies, reply)
        except Exception as exc:  # e.g. a result that does not pickle
            _write(replies, ('error', PlanningProcessError(
                f'the planning process could not send its result: {exc!r}')))


if __name__ == '__main__':
    sys.exit(_serve())
