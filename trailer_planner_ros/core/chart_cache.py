"""A per-user disk cache of the compiled chart formulas (Python code objects).

A chart pattern's formulas are generated as straight-line Python and compiled on the
pattern's first use in a process (:mod:`.chart`); for five trailers that is about a
second per pattern. This cache keeps the compiled code objects on disk, so that a
fresh process loads them in milliseconds instead.

Layout: ``<root>/<key>/<pattern>.<function>.code``, where ``<root>`` is
``$TRAILER_PLANNER_CACHE`` if set, else ``$XDG_CACHE_HOME/trailer_planner_ros`` or
``~/.cache/trailer_planner_ros``, and ``<key>`` names the package version, the Python
implementation (code objects are specific to it) and a digest of the generator's own
source, so that a changed generator never reads formulas of another. Setting
``TRAILER_PLANNER_CACHE`` to ``off`` disables the cache.

Concurrency: an entry is written to a temporary file in the same folder and renamed
into place (atomic on POSIX), so concurrent processes read either nothing or a whole
entry; an unreadable or corrupt entry counts as missing and is rebuilt. A folder that
cannot be written leaves the process without a disk cache (it compiles, as without
one), with one warning.
"""

from __future__ import annotations

import functools
import hashlib
import marshal
import os
from pathlib import Path
import shutil
import sys
import tempfile
import types
from typing import Any
import warnings

from .. import __version__

__all__ = ['cache_directory', 'clear_chart_cache', 'load', 'store']

#: Environment variable naming the cache's root folder (``off``: no disk cache).
ENVIRONMENT = 'TRAILER_PLANNER_CACHE'

_warned = False


def _root() -> Path | None:
    """Return the root folder of the cache, or None when disabled."""
    value = os.environ.get(ENVIRONMENT)
    if value is not None:
        return None if value.strip().lower() in ('off', '0', '') else Path(value)
    base = os.environ.get('XDG_CACHE_HOME') or os.path.join(os.path.expanduser('~'), '.cache')
    return Path(base) / 'trailer_planner_ros'


@functools.lru_cache(maxsize=None)
def _generator_digest() -> str:
    """Return a digest of the modules whose source generates the formulas."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for name in ('chart.py', 'expr.py', 'chart_cache.py'):
        digest.update((here / name).read_bytes())
    return digest.hexdigest()[:16]


def cache_directory() -> Path | None:
    """Return the folder of this version's entries (None when the cache is disabled)."""
    root = _root()
    if root is None:
        return None
    tag = sys.implementation.cache_tag or sys.implementation.name
    return root / f'v{__version__}-{tag}-{_generator_digest()}'


def _path(pattern: str, function: str) -> Path | None:
    folder = cache_directory()
    return None if folder is None else folder / f'{pattern}.{function}.code'


def load(pattern: str, function: str) -> Any:
    """Return the cached value of ``function`` for ``pattern``, or None if absent.

    The value is what :func:`store` was given (code objects, numbers, tuples of them).
    """
    path = _path(pattern, function)
    if path is None:
        return None
    try:
        return marshal.loads(path.read_bytes())
    except (OSError, ValueError, EOFError, TypeError):
        return None


def store(pattern: str, function: str, value: Any) -> None:
    """Write ``value`` (marshal-able: code objects, numbers, tuples) for ``pattern``."""
    global _warned
    path = _path(pattern, function)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, temporary = tempfile.mkstemp(dir=path.parent, prefix='.tmp-')
        try:
            with os.fdopen(handle, 'wb') as out:
                out.write(marshal.dumps(value))
            os.replace(temporary, path)
        except BaseException:
            os.unlink(temporary)
            raise
    except OSError as error:
        if not _warned:
            _warned = True
            warnings.warn(f'chart formulas are not cached on disk ({error}); set '
                          f'{ENVIRONMENT} to a writable folder, or to off', RuntimeWarning,
                          stacklevel=2)


def clear_chart_cache() -> int:
    """Remove the whole disk cache (every version); return the number of files removed."""
    root = _root()
    if root is None or not root.is_dir():
        return 0
    count = sum(1 for item in root.rglob('*') if item.is_file())
    shutil.rmtree(root, ignore_errors=True)
    return count


def code_of(value: Any) -> types.CodeType | None:
    """Return ``value`` if it is a code object (a guard against foreign entries)."""
    return value if isinstance(value, types.CodeType) else None
