"""Tests of the ``trailer-plan`` command line and of the figure (plain pytest, no ROS).

The command line runs in-process through :func:`trailer_planner_ros.cli.main` (output
captured by capsys or by redirection) and, a few times, as a subprocess
(``python -m trailer_planner_ros.cli``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from trailer_planner_ros import cli
from trailer_planner_ros.cli import main, parse_value

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: The paper's Figure 1: two trailers, T = 1 s, into the singular locus.
FIGURE1 = ['--trailers', '2', '--start', '0', '0', '0', '0', 'pi/4',
           '--goal', '0', '1', '0', 'pi/4', '3*pi/4', '--duration', '1']
FIGURE1_START = [0.0, 0.0, 0.0, 0.0, math.pi / 4]
FIGURE1_GOAL = [0.0, 1.0, 0.0, math.pi / 4, 3 * math.pi / 4]

#: A quick one-trailer plan (a fraction of a second in minimal mode).
QUICK = ['--trailers', '1', '--start', '0', '0', '0', '0', '--goal', '1', '0.2', '0.1', '0.2',
         '--duration', '2', '--mode', 'minimal']

REQUIRED_KEYS = {'trailers', 'mode', 'start', 'goal', 'duration', 'segments',
                 'singular_crossings', 'effort', 'min_chart_margin', 'planning_time_s',
                 'samples'}


def run(argv: list[str]) -> tuple[int, str, str]:
    """Run ``main(argv)`` in-process; return (status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def one_object(text: str) -> dict:
    """Parse ``text`` as exactly one strict JSON object (no NaN, nothing after it)."""
    def refuse(name: str) -> None:
        raise AssertionError(f'non-standard JSON constant {name}')
    decoder = json.JSONDecoder(parse_constant=refuse)
    doc, end = decoder.raw_decode(text.strip())
    assert text.strip()[end:].strip() == '', 'more than one JSON value on stdout'
    assert isinstance(doc, dict)
    return doc


def assert_one_error_line(code: int, out: str, err: str, *needles: str) -> None:
    """Exit status 2, nothing on stdout, one stderr line containing every needle."""
    assert code == 2, (code, out, err)
    assert out == ''
    assert err.endswith('\n') and err.count('\n') == 1, repr(err)
    assert 'Traceback' not in err
    assert err.startswith('trailer-plan: error: ')
    for needle in needles:
        assert needle.lower() in err.lower(), (needle, err)


@pytest.fixture(scope='module')
def figure1_json() -> dict:
    """Return the ``--json`` document of the paper's Figure 1 (default, gentle mode)."""
    code, out, err = run(FIGURE1 + ['--json'])
    assert code == 0, err
    assert err == ''
    return one_object(out)


# -- values ---------------------------------------------------------------------------------
@pytest.mark.parametrize('text, value', [
    ('0', 0.0), ('1.5', 1.5), ('-2', -2.0), ('.5', 0.5), ('2.', 2.0), ('1e-3', 1e-3),
    ('-1E+2', -100.0), ('pi', math.pi), ('pi/4', math.pi / 4), ('-pi/4', -math.pi / 4),
    ('3*pi/4', 3 * math.pi / 4), (' 3 * pi / 4 ', 3 * math.pi / 4), ('-3*pi/4', -3 * math.pi / 4),
    ('(1 + 2) * deg', 3 * math.pi / 180), ('tau/8', math.pi / 4), ('π/2', math.pi / 2),
    ('2 - 3 - 4', -5.0), ('8 / 4 / 2', 1.0), ('--1', 1.0), ('-(pi - 1)', 1 - math.pi),
])
def test_parse_value_accepts_numbers_and_expressions(text: str, value: float) -> None:
    """Numbers, constants and + - * / with parentheses evaluate exactly."""
    assert parse_value(text) == pytest.approx(value, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize('text, needle', [
    ('', 'empty'), ('pi/', 'end'), ('pi pi', 'unexpected'), ('2**3', 'unexpected'),
    ('1/0', 'division by zero'), ('nan', 'finite'), ('-inf', 'finite'), ('1e400', 'finite'),
    ('x', 'unknown name'), ('__import__', 'unknown name'), ('(1', "missing ')'"),
    ('__import__("os")', 'unexpected character'), ('(1 2)', "missing ')'"),
    ('1)', 'unexpected'), ('3pi', 'unexpected'), ('1,5', 'unexpected character'),
])
def test_parse_value_rejects_bad_text(text: str, needle: str) -> None:
    """Malformed, unknown or non-finite values raise a ValueError naming the problem."""
    with pytest.raises(ValueError, match='invalid value') as info:
        parse_value(text)
    assert needle in str(info.value)


# -- --json on the paper's Figure 1 -----------------------------------------------------------
def test_figure1_json_has_the_required_keys(figure1_json: dict) -> None:
    """Figure 1 with --json is one object with the summary keys and crossings."""
    doc = figure1_json
    assert REQUIRED_KEYS <= set(doc)
    assert doc['trailers'] == 2
    assert doc['mode'] == 'gentle'
    assert doc['start'] == pytest.approx(FIGURE1_START, abs=1e-15)
    assert doc['goal'] == pytest.approx(FIGURE1_GOAL, abs=1e-15)
    assert doc['duration'] == pytest.approx(1.0, abs=1e-12)
    assert doc['effort'] > 0 and math.isfinite(doc['effort'])
    assert doc['min_chart_margin'] > 0
    assert 1.0 <= doc['closed_loop_gain'] <= 1e5
    assert 0 < doc['planning_time_s'] < 60
    assert doc['segments'] and all({'pattern', 't_start', 't_end'} <= set(s)
                                   for s in doc['segments'])
    assert doc['segments'][0]['t_start'] == 0.0
    assert doc['segments'][-1]['t_end'] == pytest.approx(1.0, abs=1e-12)
    # The goal lies on the singular locus θ2 − θ1 = π/2: the plan reaches it at joint 2
    # (it may also cross it on the way).
    for crossing in doc['singular_crossings']:
        assert set(crossing) == {'joint', 't'}
        assert crossing['joint'] in (1, 2)
        assert 0.0 < crossing['t'] < doc['duration']
    last = doc['samples']['configuration'][-1]
    assert abs(math.cos(last[4] - last[3])) < 1e-8


def test_figure1_samples_start_and_end_exactly(figure1_json: dict) -> None:
    """The 100 Hz samples include t = 0 and t = T and hit start and goal to 1e-8."""
    samples = figure1_json['samples']
    assert set(samples) >= {'t', 'configuration', 'v1', 'v2'}
    t = np.array(samples['t'])
    configuration = np.array(samples['configuration'])
    # 100 Hz over 1 s: t = 0, 0.01, ..., 1 (both ends included).
    assert t.shape == (101,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(np.diff(t), 0.01, atol=1e-12)
    assert configuration.shape == (101, 5)
    assert len(samples['v1']) == len(samples['v2']) == 101
    assert np.all(np.isfinite(configuration))
    assert np.max(np.abs(configuration[0] - FIGURE1_START)) < 1e-8
    assert np.max(np.abs(configuration[-1] - FIGURE1_GOAL)) < 1e-8


def test_rate_is_respected() -> None:
    """--rate 30 on a 2 s plan gives 61 samples 1/30 s apart."""
    code, out, err = run(QUICK + ['--json', '--rate', '30'])
    assert code == 0, err
    doc = one_object(out)
    t = np.array(doc['samples']['t'])
    # 2 s at 30 Hz: 61 samples 1/30 s apart.
    assert t.shape == (61,)
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0, abs=1e-12)
    assert np.allclose(np.diff(t), 1 / 30, atol=1e-12)
    assert doc['rate_hz'] == 30.0
    assert np.array(doc['samples']['configuration']).shape == (61, 4)


def test_rate_that_does_not_divide_the_duration_still_ends_at_t() -> None:
    """A rate that does not divide T still samples t = T last."""
    code, out, err = run(QUICK + ['--json', '--rate', '7'])
    assert code == 0, err
    t = np.array(one_object(out)['samples']['t'])
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0, abs=1e-12)
    assert np.allclose(np.diff(t[:-1]), 1 / 7, atol=1e-12)
    assert 0 < t[-1] - t[-2] <= 1 / 7 + 1e-12


def test_negative_expressions_are_values_not_options() -> None:
    """Values such as -pi/8 and -1e-1 are read as values, not options."""
    argv = ['--trailers', '1', '--start', '0', '0', '-pi/8', '-1e-1', '--goal', '1', '0',
            '0', '-0.05', '--duration', '2', '--mode', 'minimal', '--json', '--rate', '10']
    code, out, err = run(argv)
    assert code == 0, err
    doc = one_object(out)
    assert doc['start'] == pytest.approx([0, 0, -math.pi / 8, -0.1], abs=1e-15)
    assert doc['goal'] == pytest.approx([1, 0, 0, -0.05], abs=1e-15)


def test_speed_limits_choose_the_duration() -> None:
    """With both limits and no duration the commands respect the limits."""
    argv = QUICK[:QUICK.index('--duration')] + ['--max-speed', '0.5', '--max-yaw-rate', '1',
                                                '--mode', 'minimal', '--json']
    code, out, err = run(argv)
    assert code == 0, err
    doc = one_object(out)
    assert doc['duration'] > 0
    assert max(abs(v) for v in doc['samples']['v2']) <= 0.5 * (1 + 1e-6)
    assert max(abs(v) for v in doc['samples']['v1']) <= 1.0 * (1 + 1e-6)
    assert doc['peak_v1'] <= 1.0 * (1 + 1e-6)


def test_closed_loop_reports_a_small_final_error() -> None:
    """--closed-loop re-simulates the plan and reports its final error."""
    code, out, err = run(QUICK + ['--json', '--closed-loop'])
    assert code == 0, err
    closed = one_object(out)['closed_loop']
    assert closed['rtol'] == 1e-12
    assert 0 <= closed['final_error'] < 1e-6
    assert len(closed['final']) == 4


# -- the human summary ------------------------------------------------------------------------
def test_human_summary_contains_the_numbers(capsys: pytest.CaptureFixture,
                                            monkeypatch: pytest.MonkeyPatch) -> None:
    """Without --json the summary shows the plan's own numbers."""
    # Record the plan the command line makes, to compare its numbers with the text.
    plans = []
    real_plan = cli.make_plan

    def recording_plan(*args: Any, **kwargs: Any) -> Any:
        plans.append(real_plan(*args, **kwargs))
        return plans[-1]

    monkeypatch.setattr(cli, 'make_plan', recording_plan)
    assert main(FIGURE1 + ['--closed-loop']) == 0
    out, err = capsys.readouterr()
    assert err == ''
    (plan,) = plans
    assert 'segments' in out and 'tan,R,S' in out
    assert f'{plan.duration:.6g} s' in out
    assert f'effort              {plan.effort:.6g}' in out
    assert f'min chart margin    {plan.min_chart_margin:.6g}' in out
    assert f'closed-loop gain    {plan.closed_loop_gain:.3g}' in out
    assert f'{plan.predicted_final_error:.3g}' in out
    assert f'singular crossings  {len(plan.singular_crossings)}' in out
    for crossing in plan.singular_crossings:
        assert f'joint {crossing.joint} at t = {crossing.t:.6g} s' in out
    assert 'planning time' in out and 'closed-loop error' in out
    assert not out.lstrip().startswith('{')


# -- errors: exit status 2 and one stderr line ------------------------------------------------
N2 = ['--trailers', '2']
START2 = ['--start', '0', '0', '0', '0', '0']
GOAL2 = ['--goal', '1', '0', '0', '0', '0']


@pytest.mark.parametrize('argv, needles', [
    ([], ('required', '--trailers')),
    (N2 + GOAL2 + ['--duration', '1'], ('required', '--start')),
    (N2 + ['--start', '0', '0', '0', '0'] + GOAL2 + ['--duration', '1'],
     ('--start needs 5 values', 'got 4')),
    (N2 + START2 + ['--goal', '1', '0', '0', '0', '0', '0'] + ['--duration', '1'],
     ('--goal needs 5 values', 'got 6')),
    (N2 + ['--start', '0', '0', 'nan', '0', '0'] + GOAL2 + ['--duration', '1'],
     ('--start', 'not a finite number')),
    (N2 + START2 + ['--goal', '1', '0', '0', 'inf', '0'] + ['--duration', '1'],
     ('--goal', 'not a finite number')),
    (N2 + START2 + ['--goal', '1', '0', '0', 'pi/', '0'] + ['--duration', '1'],
     ('invalid value', 'pi/')),
    (N2 + START2 + ['--goal', '1', '0', '0', 'foo', '0'] + ['--duration', '1'],
     ('unknown name',)),
    (N2 + START2 + ['--goal', '1', '0', '0', '1/0', '0'] + ['--duration', '1'],
     ('division by zero',)),
    (N2 + START2 + GOAL2, ('give --duration',)),
    (N2 + START2 + GOAL2 + ['--max-speed', '1'], ('give --duration',)),
    (N2 + START2 + GOAL2 + ['--duration', '-1'], ('duration must be positive',)),
    (N2 + START2 + GOAL2 + ['--duration', '0'], ('duration must be positive',)),
    (N2 + START2 + GOAL2 + ['--duration', '1', '--hitch-length', '0'], ('hitch length',)),
    (N2 + START2 + GOAL2 + ['--duration', '1', '--rate', '0'], ('sample rate',)),
    (N2 + START2 + GOAL2 + ['--duration', '1', '--mode', 'fast'], ('invalid choice',)),
    (N2 + START2 + GOAL2 + ['--duration', '1', '--bogus'], ('unrecognized', '--bogus')),
    (['--trailers', '-1'] + START2 + GOAL2 + ['--duration', '1'], ('trailers', '>= 0')),
    (['--trailers', '1.5'] + START2 + GOAL2 + ['--duration', '1'], ('trailers', 'integer')),
    (N2 + START2 + ['--goal', '0', '0', '0', '0', '0', '--duration', '1'],
     ('UnreachableError', 'same configuration')),
    (QUICK[:QUICK.index('--duration')] + ['--duration', '0.001', '--max-speed', '0.1',
                                          '--max-yaw-rate', '0.1', '--mode', 'minimal'],
     ('UnreachableError', 'too short')),
])
def test_errors_exit_2_with_one_line(argv: list[str], needles: tuple[str, ...],
                                     capsys: pytest.CaptureFixture) -> None:
    """Every error exits 2 with nothing on stdout and one line on stderr."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert_one_error_line(code, out, err, *needles)


def test_help_and_version_exit_0(capsys: pytest.CaptureFixture) -> None:
    """--help and --version print to stdout and return 0."""
    assert main(['--help']) == 0
    out, _ = capsys.readouterr()
    assert 'usage: trailer-plan' in out and '--max-yaw-rate' in out
    assert main(['--version']) == 0
    out, _ = capsys.readouterr()
    assert out.startswith('trailer-plan ')


def test_missing_matplotlib_is_one_error_line(tmp_path: object,
                                              monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture) -> None:
    """Without matplotlib --plot fails cleanly, naming matplotlib."""
    # A None entry in sys.modules makes every import of matplotlib fail.
    monkeypatch.setitem(sys.modules, 'matplotlib', None)
    target = os.path.join(str(tmp_path), 'plan.png')
    code = main(QUICK + ['--plot', target])
    out, err = capsys.readouterr()
    assert_one_error_line(code, out, err, '--plot', 'matplotlib')
    assert not os.path.exists(target)


# -- --plot -------------------------------------------------------------------------------------
def test_plot_writes_a_png(tmp_path: object) -> None:
    """--plot writes a non-empty PNG file."""
    pytest.importorskip('matplotlib')
    target = os.path.join(str(tmp_path), 'quick.png')
    code, out, err = run(QUICK + ['--plot', target, '--title', 'quick plan'])
    assert code == 0, err
    assert err == ''
    assert target in out
    with open(target, 'rb') as handle:
        data = handle.read()
    assert len(data) > 10_000
    assert data[:8] == b'\x89PNG\r\n\x1a\n'


def test_plot_of_figure1_with_json(tmp_path: object) -> None:
    """--plot and --json together: one JSON object and a PNG of Figure 1."""
    pytest.importorskip('matplotlib')
    target = os.path.join(str(tmp_path), 'figure1.png')
    code, out, err = run(FIGURE1 + ['--mode', 'minimal', '--json', '--plot', target])
    assert code == 0, err
    assert one_object(out)['singular_crossings']
    assert os.path.getsize(target) > 10_000


@pytest.mark.parametrize('name, needles', [
    ('plan.xyz', ('--plot', 'not supported')),
    (os.path.join('no', 'such', 'folder', 'plan.png'), ('cannot write',)),
])
def test_plot_errors_exit_2(name: str, needles: tuple[str, ...], tmp_path: object,
                            capsys: pytest.CaptureFixture) -> None:
    """An unsupported format or an unwritable path exits 2 with one line."""
    pytest.importorskip('matplotlib')
    code = main(QUICK + ['--plot', os.path.join(str(tmp_path), name)])
    out, err = capsys.readouterr()
    assert_one_error_line(code, out, err, *needles)


def test_plot_plan_without_trailers(tmp_path: object) -> None:
    """plot_plan draws a car alone (n = 0) and defaults to PNG."""
    pytest.importorskip('matplotlib')
    from trailer_planner_ros.core import plan
    from trailer_planner_ros.plotting import plot_plan
    result = plan([0, 0, 0], [2, 1, 0.5], mode='minimal', duration=3.0)
    target = plot_plan(result, os.path.join(str(tmp_path), 'car'), title='a car alone')
    assert target.endswith('car') and os.path.getsize(target) > 10_000


# -- as a subprocess ------------------------------------------------------------------------
def _subprocess(argv: list[str]) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env['PYTHONPATH'] = ROOT + os.pathsep + env.get('PYTHONPATH', '')
    return subprocess.run([sys.executable, '-m', 'trailer_planner_ros.cli', *argv],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)


def test_module_runs_as_a_program() -> None:
    """Run as ``python -m trailer_planner_ros.cli``: it plans and prints one JSON object."""
    done = _subprocess(QUICK + ['--json', '--rate', '20'])
    assert done.returncode == 0, done.stderr
    assert done.stderr == ''
    doc = one_object(done.stdout)
    assert REQUIRED_KEYS <= set(doc)
    assert len(doc['samples']['t']) == 41


def test_module_error_is_one_line_without_traceback() -> None:
    """As a program an error exits 2 with one stderr line and no traceback."""
    done = _subprocess(['--trailers', '2', '--start', '0', '0', '0', '0', '--goal', '0', '1',
                        '0', '0', '0', '--duration', '1'])
    assert_one_error_line(done.returncode, done.stdout, done.stderr, '--start needs 5 values')
