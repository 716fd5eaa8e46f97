"""The disk cache of compiled chart formulas (core/chart_cache.py)."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from trailer_planner_ros.core import Chart, Pattern, chart_cache, chart_functions, plan
from trailer_planner_ros.core import chart as chart_module

PATTERN = Pattern.parse('tan,S,R')
BASE = np.array([0.2, -0.1, 0.3, 0.3 + math.pi / 2, 0.5])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """Give the test an empty cache folder of its own, the in-memory cache emptied."""
    monkeypatch.setenv(chart_cache.ENVIRONMENT, str(tmp_path / 'cache'))
    chart_functions.cache_clear()
    yield tmp_path / 'cache'
    chart_functions.cache_clear()


def _evaluate(pattern: Pattern) -> tuple:
    functions = chart_functions(pattern)
    chart = Chart(BASE, pattern)
    zeta = BASE + 0.01
    return (tuple(chart.phi(zeta)), tuple(np.ravel(chart.feedback(zeta))),
            functions.psi_levels()(chart.phi(zeta), chart.sheets, np),
            functions.theta_derivatives()(*[0.1 * k for k in range(1, 7)]))


def test_formulas_loaded_from_disk_are_the_formulas_built(cache, monkeypatch):
    built = _evaluate(PATTERN)
    files = sorted(p.name for p in cache.rglob('*.code'))
    assert files == ['tan,S,R.core.code', 'tan,S,R.psi_levels.code',
                     'tan,S,R.theta_derivatives.code']
    chart_functions.cache_clear()

    def no_graph(pattern):
        raise AssertionError('the graph was built although every formula is on disk')

    monkeypatch.setattr(chart_module, '_chart_graph', no_graph)
    loaded = _evaluate(PATTERN)
    assert repr(loaded) == repr(built)  # to the last bit


def test_a_corrupt_entry_is_rebuilt(cache):
    built = _evaluate(PATTERN)
    for path in cache.rglob('*.code'):
        path.write_bytes(b'not a code object')
    chart_functions.cache_clear()
    assert repr(_evaluate(PATTERN)) == repr(built)


def test_off_disables_the_cache(cache, monkeypatch):
    monkeypatch.setenv(chart_cache.ENVIRONMENT, 'off')
    assert chart_cache.cache_directory() is None
    _evaluate(PATTERN)
    assert not cache.exists()


def test_the_key_names_version_python_and_generator(cache):
    folder = chart_cache.cache_directory()
    from trailer_planner_ros import __version__
    assert folder.parent == cache
    assert folder.name.startswith(f'v{__version__}-{sys.implementation.cache_tag}-')


def test_clear_removes_every_file(cache):
    _evaluate(PATTERN)
    assert chart_cache.clear_chart_cache() == 3
    assert not cache.exists()
    assert chart_cache.clear_chart_cache() == 0


def test_an_unwritable_folder_warns_once_and_plans_anyway(tmp_path, monkeypatch):
    blocker = tmp_path / 'a file'
    blocker.write_text('')
    monkeypatch.setenv(chart_cache.ENVIRONMENT, str(blocker / 'cache'))
    monkeypatch.setattr(chart_cache, '_warned', False)
    chart_functions.cache_clear()
    try:
        with pytest.warns(RuntimeWarning, match='not cached on disk'):
            result = plan([0.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], mode='minimal',
                          duration=1.0)
        assert result.predicted_final_error <= 1e-9
    finally:
        chart_functions.cache_clear()


def test_concurrent_processes_share_one_cache(cache):
    # Four processes build the same patterns into one empty folder at the same time.
    script = ('import itertools, sys; from trailer_planner_ros.core import Pattern, '
              'chart_functions\n'
              'for flags in itertools.product((False, True), repeat=3):\n'
              '    f = chart_functions(Pattern("cot", flags)); f.psi_levels()\n'
              'print("ok")')
    env = dict(os.environ, **{chart_cache.ENVIRONMENT: str(cache)})
    workers = [subprocess.Popen([sys.executable, '-c', script], env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
               for _ in range(4)]
    outputs = [worker.communicate(timeout=300) for worker in workers]
    assert all(worker.returncode == 0 for worker in workers), outputs
    entries = list(cache.rglob('*.code'))
    assert len(entries) == 16 and not list(cache.rglob('.tmp-*'))
    for entry in entries:
        assert chart_cache.load(entry.name.split('.')[0], entry.name.split('.')[1]) is not None
