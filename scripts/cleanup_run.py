"""End the processes a run left behind and remove the shared-memory files it created.

Usage: ``cleanup_run.py RUN_DIR SHM_BEFORE``. A process belongs to the run when its
environment holds ``TRAILER_PLANNER_RUN_DIR=RUN_DIR`` (set by scripts/ros_env.sh);
each such process except this one and its ancestors is sent SIGTERM, then SIGKILL,
by process id. Fast DDS files in /dev/shm that were not there before the run
(listed in SHM_BEFORE) and that no process has open are removed.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import sys
import time


def ancestors() -> set:
    """Return the ids of this process and its ancestors."""
    found = set()
    pid = os.getpid()
    while pid > 1 and pid not in found:
        found.add(pid)
        try:
            stat = Path(f'/proc/{pid}/stat').read_text()
            pid = int(stat.rsplit(')', 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return found


def run_processes(run_dir: str) -> list:
    """Return the ids of processes whose environment names ``run_dir``."""
    marker = f'TRAILER_PLANNER_RUN_DIR={run_dir}'.encode()
    keep = ancestors()
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit() or int(entry.name) in keep:
            continue
        try:
            environ = (entry / 'environ').read_bytes()
        except OSError:
            continue
        if marker in environ.split(b'\0'):
            found.append(int(entry.name))
    return found


def open_files() -> set:
    """Return every path some process has open or mapped."""
    paths = set()
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            for fd in (entry / 'fd').iterdir():
                try:
                    paths.add(os.readlink(fd))
                except OSError:
                    pass
            for line in (entry / 'maps').read_text().splitlines():
                parts = line.split(maxsplit=5)
                if len(parts) == 6:
                    paths.add(parts[5])
        except OSError:
            continue
    return paths


def main() -> int:
    """Clean up after one run."""
    run_dir, before_file = sys.argv[1], sys.argv[2]
    left = run_processes(run_dir)
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in left:
            try:
                os.kill(pid, sig)
            except OSError:
                pass
        deadline = time.monotonic() + 3.0
        while left and time.monotonic() < deadline:
            left = [p for p in left if Path(f'/proc/{p}').exists()]
            time.sleep(0.05)
        if not left:
            break
    try:
        before = set(Path(before_file).read_text().split())
    except OSError:
        before = set()
    in_use = open_files()
    removed = 0
    for path in Path('/dev/shm').glob('*'):
        name = path.name
        if name in before or not ('fastrtps' in name or 'fastdds' in name):
            continue
        if str(path) in in_use:
            continue
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    if removed:
        print(f'removed {removed} shared-memory files left by the run')
    return 0


if __name__ == '__main__':
    sys.exit(main())
