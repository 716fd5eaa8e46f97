"""Command-line planner ``trailer-plan``: plan, summarise, export and plot one motion.

Usage::

    trailer-plan --trailers N --start Z0... --goal ZT...
                 [--duration T | --max-speed V --max-yaw-rate W] [--hitch-length L]
                 [--mode gentle|minimal] [--budget default|quick|thorough]
                 [--rate HZ] [--json] [--plot FILE.png] [--closed-loop]
                 [--time-limit S] [--title TEXT]
    trailer-plan --clear-cache

Configurations are ``x y theta_0 .. theta_n`` (m, rad; θ0 the last trailer, θn the
car). Every value may be a number or a small arithmetic expression such as ``pi/4``,
``-pi/4``, ``3*pi/4`` or ``45*deg``; it is read by a tiny recursive-descent parser,
never by :func:`eval`.

Without ``--json`` a short human summary is printed. With ``--json`` stdout carries
exactly one JSON object: the plan's summary (:meth:`Plan.to_dict`), the planning time
measured around the call in this process, and the plan sampled at ``--rate`` Hz
(t = 0 and t = T included). ``--closed-loop`` re-simulates the plan on the true trailer
equations with the closed-loop commands (paper §5, step iv; segment by segment,
re-anchored, :func:`.core.execute`) and reports the final error.
``--duration`` may be combined with the two limits; the planner then checks that the
duration respects them. The search budget and the time limit (a safety net, see
:mod:`.core.clock`) default to those of the Python API and the node, so the same
request gives the same plan everywhere. ``--clear-cache`` removes the disk cache of
compiled chart formulas (:mod:`.core.chart_cache`) and exits.

Exit status: 0 on success, 2 on any error (bad arguments, wrong number of values,
non-finite values, unreachable goal, planning failure, unwritable plot), with exactly
one line naming the problem on stderr.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import sys
import time
from typing import Callable, Iterable, NoReturn, Sequence

import numpy as np

from trailer_planner_ros import __version__
from trailer_planner_ros.core import (BUDGETS, MODES, TIME_LIMIT, Plan, TrailerPlannerError,
                                      clear_chart_cache, error_name, execute,
                                      plan as make_plan)

__all__ = ['main', 'parse_value', 'build_parser', 'CliError']

PROG = 'trailer-plan'

#: Named constants accepted in values (``deg`` converts degrees: ``45*deg``).
CONSTANTS = {'pi': math.pi, 'π': math.pi, 'tau': math.tau, 'deg': math.pi / 180.0}

#: Longest accepted value text (keeps the recursive parser shallow).
MAX_EXPRESSION = 200

#: Relative and absolute tolerances of the closed-loop re-simulation.
CLOSED_LOOP_TOLERANCE = 1e-12

_TOKEN = re.compile(r'\s*(?:(?P<number>(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)'
                    r'|(?P<name>[^\W\d]\w*)|(?P<op>[-+*/()]))')


class CliError(Exception):
    """An error of the command line; its message is printed as one line on stderr."""


# -- values: a tiny expression parser ---------------------------------------------------------
class _Parser:
    """Recursive-descent parser of ``expr := term (('+'|'-') term)*``.

    ``term := unary (('*'|'/') unary)*``, ``unary := ('+'|'-') unary | atom`` and
    ``atom := number | constant | '(' expr ')'``.
    """

    def __init__(self, text: str) -> None:
        self.text = text
        self.tokens = self._tokenize(text)
        self.index = 0

    @staticmethod
    def _tokenize(text: str) -> list[tuple[str, str]]:
        tokens = []
        position = 0
        stripped = text.rstrip()
        while position < len(stripped):
            match = _TOKEN.match(stripped, position)
            if match is None or match.end() == position:
                bad = stripped[position:].lstrip()[:1]
                raise ValueError(f'unexpected character {bad!r}')
            kind = match.lastgroup
            assert kind is not None
            tokens.append((kind, match.group(kind)))
            position = match.end()
        return tokens

    def _peek(self) -> str | None:
        return self.tokens[self.index][1] if self.index < len(self.tokens) else None

    def _take(self) -> tuple[str, str]:
        if self.index >= len(self.tokens):
            raise ValueError('unexpected end of expression')
        token = self.tokens[self.index]
        self.index += 1
        return token

    def parse(self) -> float:
        if not self.tokens:
            raise ValueError('empty value')
        value = self._expr()
        if self.index < len(self.tokens):
            raise ValueError(f'unexpected {self.tokens[self.index][1]!r}')
        return value

    def _expr(self) -> float:
        value = self._term()
        while self._peek() in ('+', '-'):
            op = self._take()[1]
            right = self._term()
            value = value + right if op == '+' else value - right
        return value

    def _term(self) -> float:
        value = self._unary()
        while self._peek() in ('*', '/'):
            op = self._take()[1]
            right = self._unary()
            if op == '*':
                value = value * right
            elif right == 0.0:
                raise ValueError('division by zero')
            else:
                value = value / right
        return value

    def _unary(self) -> float:
        if self._peek() in ('+', '-'):
            op = self._take()[1]
            value = self._unary()
            return -value if op == '-' else value
        return self._atom()

    def _atom(self) -> float:
        kind, text = self._take()
        if kind == 'number':
            return float(text)
        if kind == 'name':
            if text.lower() in ('nan', 'inf', 'infinity'):
                raise ValueError('not a finite number')
            if text not in CONSTANTS:
                known = ', '.join(sorted(c for c in CONSTANTS if c.isascii()))
                raise ValueError(f'unknown name {text!r} (known: {known})')
            return CONSTANTS[text]
        if text == '(':
            value = self._expr()
            if self._peek() != ')':
                raise ValueError("missing ')'")
            self._take()
            return value
        raise ValueError(f'unexpected {text!r}')


def parse_value(text: str) -> float:
    """Read a number or an arithmetic expression of numbers and constants.

    Parameters
    ----------
    text : str
        E.g. ``'0.5'``, ``'-pi/4'``, ``'3*pi/4'``, ``'(1 + 2) * deg'``, ``'1e-3'``.
        Operators ``+ - * /`` and parentheses; constants ``pi`` (or ``π``), ``tau``
        and ``deg`` (π/180).

    Returns
    -------
    float
        A finite value.

    Raises
    ------
    ValueError
        Malformed text, an unknown name, division by zero or a non-finite result.
    """
    source = str(text).strip()
    if len(source) > MAX_EXPRESSION:
        raise ValueError(f'value longer than {MAX_EXPRESSION} characters')
    try:
        value = _Parser(source).parse()
    except ValueError as exc:
        raise ValueError(f'invalid value {source!r}: {exc}') from None
    except OverflowError:
        value = math.inf
    if not math.isfinite(value):
        raise ValueError(f'invalid value {source!r}: not a finite number')
    return value


def _value_type(text: str) -> float:
    """Argparse ``type`` of configuration values (errors become usage errors)."""
    try:
        return parse_value(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _number_type(what: str, positive: bool = True) -> Callable[[str], float]:
    """Argparse ``type`` of a (positive) finite scalar option such as a duration."""
    def convert(text: str) -> float:
        try:
            value = parse_value(text)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        if positive and value <= 0.0:
            raise argparse.ArgumentTypeError(f'{what} must be positive, got {text.strip()!r}')
        return value
    return convert


def _trailers_type(text: str) -> int:
    """Argparse ``type`` of ``--trailers``: an integer >= 0."""
    try:
        value = int(text.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f'number of trailers must be an integer >= 0, got {text.strip()!r}') from None
    if value < 0:
        raise argparse.ArgumentTypeError(f'number of trailers must be >= 0, got {value}')
    return value


# -- arguments --------------------------------------------------------------------------------
class _Parser1Line(argparse.ArgumentParser):
    """An argument parser whose errors raise :class:`CliError` instead of exiting."""

    def error(self, message: str) -> NoReturn:
        """Raise the usage error; :func:`main` prints it as one line."""
        raise CliError(message)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``trailer-plan``."""
    parser = _Parser1Line(
        prog=PROG,
        description='Plan an exact motion of a car towing n trailers, possibly through the '
                    'singular locus. Configurations are x y theta_0..theta_n (m, rad; '
                    'theta_0 the last trailer, theta_n the car); values may be expressions '
                    'such as -pi/4, 3*pi/4 or 45*deg.')
    parser.add_argument('--trailers', type=_trailers_type, required=True, metavar='N',
                        help='number of trailers n (>= 0)')
    parser.add_argument('--start', type=_value_type, nargs='+', required=True,
                        metavar='Z0', help='start configuration: n + 3 values')
    parser.add_argument('--goal', type=_value_type, nargs='+', required=True,
                        metavar='ZT', help='goal configuration: n + 3 values')
    parser.add_argument('--duration', type=_number_type('duration'), metavar='T',
                        help='duration of the plan in s')
    parser.add_argument('--max-speed', type=_number_type('max speed'), metavar='V',
                        help='limit on |v2| in m/s (with --max-yaw-rate: shortest duration)')
    parser.add_argument('--max-yaw-rate', type=_number_type('max yaw rate'), metavar='W',
                        help='limit on |v1| in rad/s (with --max-speed: shortest duration)')
    parser.add_argument('--hitch-length', type=_number_type('hitch length'), default=1.0,
                        metavar='L', help='hitch length L in m (default 1)')
    parser.add_argument('--mode', choices=MODES, default='gentle',
                        help='least-effort exact plan (gentle, default) or the paper\'s '
                             'minimal polynomial plan')
    parser.add_argument('--rate', type=_number_type('sample rate'), default=100.0,
                        metavar='HZ', help='sample rate of the --json samples (default 100)')
    parser.add_argument('--budget', choices=sorted(BUDGETS), default='default',
                        help='search budget in counted work (default: default, as the '
                             'Python API and the node)')
    parser.add_argument('--time-limit', type=_number_type('time limit'), default=TIME_LIMIT,
                        metavar='S', help='safety net: abort planning after S s of wall time '
                                          f'(default {TIME_LIMIT:g}); never changes the plan')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON object (summary and samples) instead of text')
    parser.add_argument('--plot', metavar='FILE.png',
                        help='draw the path and the angles to this image (needs matplotlib)')
    parser.add_argument('--title', help='title of the --plot figure')
    parser.add_argument('--closed-loop', action='store_true',
                        help='re-simulate the plan in closed loop on the true equations '
                             f'(rtol {CLOSED_LOOP_TOLERANCE:g}) and report the final error')
    parser.add_argument('--version', action='version', version=f'%(prog)s {__version__}')
    parser.add_argument('--clear-cache', action=_ClearCache,
                        help='remove the disk cache of compiled chart formulas and exit')
    return parser


class _ClearCache(argparse.Action):
    """``--clear-cache``: remove the disk cache of chart formulas, say so, and exit."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help=kwargs.get('help'))  # type: ignore[arg-type]

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace,
                 values: object, option_string: str | None = None) -> None:
        removed = clear_chart_cache()
        sys.stdout.write(f'removed {removed} cached chart file{"s" if removed != 1 else ""}\n')
        parser.exit(0)


def _protect_negative_values(argv: Sequence[str], parser: argparse.ArgumentParser
                             ) -> list[str]:
    """Keep values such as ``-pi/4`` or ``-1e-3`` from being read as options.

    argparse only takes plain negative numbers like ``-0.5`` as values. A token that
    starts with a single ``-`` and is not an option of ``parser`` gets a leading space,
    which argparse treats as a value and the value parser strips.
    """
    options = set(parser._option_string_actions)
    out = []
    for token in argv:
        if (len(token) > 1 and token[0] == '-' and token[1] != '-'
                and token not in options):
            token = ' ' + token
        out.append(token)
    return out


def _check_arguments(args: argparse.Namespace) -> None:
    """Run the checks that argparse cannot express; raise :class:`CliError`."""
    # The configurations must have n + 3 values each.
    width = args.trailers + 3
    names = 'x y ' + ' '.join(f'theta_{i}' for i in range(args.trailers + 1))
    for option, values in (('--start', args.start), ('--goal', args.goal)):
        if len(values) != width:
            raise CliError(f'{option} needs {width} values ({names}) for {args.trailers} '
                           f'trailer{"s" if args.trailers != 1 else ""}, got {len(values)}')
    # Either a duration or both limits.
    limits = (args.max_speed is not None, args.max_yaw_rate is not None)
    if args.duration is None and not all(limits):
        raise CliError('give --duration, or both --max-speed and --max-yaw-rate')
    if args.plot is not None and not args.plot.strip():
        raise CliError('--plot needs a file name')


# -- closed loop ------------------------------------------------------------------------------
def _configuration_error(a: np.ndarray, b: np.ndarray) -> float:
    """Max-norm distance: m for positions, rad modulo 2π for the angles."""
    angles = (np.asarray(a[2:]) - np.asarray(b[2:]) + math.pi) % (2.0 * math.pi) - math.pi
    return float(max(np.max(np.abs(np.asarray(a[:2]) - np.asarray(b[:2]))),
                     np.max(np.abs(angles))))


def closed_loop_error(result: Plan) -> dict:
    """Re-simulate ``result`` with its closed-loop commands on the true equations.

    Parameters
    ----------
    result : Plan

    Returns
    -------
    dict
        ``final_error`` (max-norm, m and rad mod 2π), ``final`` (configuration),
        ``rtol`` and ``simulation_time_s``.

    Raises
    ------
    TrailerPlannerError
        The simulated state left the active segment's chart, or the integration failed.
    """
    started = time.perf_counter()
    # Segment by segment (a warped one between its knots), each re-anchored at the state
    # that reached its start (core.execute).
    trajectory = execute(result, rtol=CLOSED_LOOP_TOLERANCE, atol=CLOSED_LOOP_TOLERANCE,
                         samples_per_segment=2)
    final = trajectory.final
    return {'final_error': _configuration_error(final, result.goal),
            'final': [float(v) for v in final],
            'rtol': CLOSED_LOOP_TOLERANCE,
            'simulation_time_s': time.perf_counter() - started}


# -- output -----------------------------------------------------------------------------------
def peak_commands(result: Plan, points: int = 20001) -> tuple[float, float]:
    """Return max |v1| (rad/s) and max |v2| (m/s) of the open-loop commands.

    Evaluated on a grid of ``points`` equally spaced times plus the segment boundaries
    and the singular crossings, so that it does not depend on ``--rate`` (violent plans
    have narrow peaks that a 100 Hz sampling misses).
    """
    t = np.unique(np.concatenate([
        np.linspace(0.0, result.duration, points),
        [seg.t_start for seg in result.segments],
        [c.t for c in result.singular_crossings]]))
    v1, v2 = result.commands(t)
    return float(np.max(np.abs(v1))), float(np.max(np.abs(v2)))


def _document(result: Plan, planning_time: float, rate: float,
              closed_loop: dict | None) -> dict:
    """Build the ``--json`` object: summary, in-process planning time and samples."""
    doc = result.to_dict()
    doc['planning_time_s'] = float(planning_time)
    samples = result.sample(rate)
    doc['peak_v1'], doc['peak_v2'] = peak_commands(result)
    if closed_loop is not None:
        doc['closed_loop'] = closed_loop
    doc['rate_hz'] = float(rate)
    doc['samples'] = {'t': samples.t.tolist(),
                      'configuration': samples.configuration.tolist(),
                      'v1': samples.v1.tolist(),
                      'v2': samples.v2.tolist()}
    return doc


def _vector(values: Iterable[float]) -> str:
    return '(' + ', '.join(f'{float(v):.6g}' for v in values) + ')'


def summary_text(result: Plan, planning_time: float, closed_loop: dict | None = None,
                 plot: str | None = None) -> str:
    """Return a short human summary of a plan (several lines, no trailing newline)."""
    peak_v1, peak_v2 = peak_commands(result)
    n = result.trailers
    lines = [f'{PROG}: {n} trailer{"s" if n != 1 else ""}, mode {result.mode}, '
             f'hitch length {result.hitch_length:.6g} m',
             f'start               {_vector(result.start)}',
             f'goal                {_vector(result.goal)}',
             f'plan                {result.reason}',
             f'segments            {len(result.segments)}']
    # One line per segment: its chart, its time interval and how it was found.
    for k, seg in enumerate(result.segments, 1):
        lines.append(f'  {k:2d}  {seg.pattern:<12s} {seg.t_start:.6g} s .. {seg.t_end:.6g} s'
                     f'  {seg.method}')
    crossings = '; '.join(f'joint {c.joint} at t = {c.t:.6g} s'
                          for c in result.singular_crossings) or 'none'
    lines += [f'duration            {result.duration:.6g} s',
              f'effort              {result.effort:.6g}',
              f'singular crossings  {len(result.singular_crossings)}: {crossings}',
              f'min chart margin    {result.min_chart_margin:.6g}',
              f'closed-loop gain    {result.closed_loop_gain:.3g}',
              f'final error         {result.predicted_final_error:.3g} (planned)',
              f'peak commands       |v1| {peak_v1:.6g} rad/s, |v2| {peak_v2:.6g} m/s',
              f'planning time       {planning_time:.3f} s']
    if closed_loop is not None:
        lines.append(f'closed-loop error   {closed_loop["final_error"]:.3g} '
                     f'(re-simulated, rtol {closed_loop["rtol"]:g})')
    if plot is not None:
        lines.append(f'plot                {plot}')
    return '\n'.join(lines)


def _one_line(error: BaseException) -> str:
    text = ' '.join(str(error).split())
    return text or type(error).__name__


# -- entry point ------------------------------------------------------------------------------
def run(argv: Sequence[str]) -> int:
    """Parse, plan and report; raise :class:`CliError` or core errors on failure."""
    parser = build_parser()
    args = parser.parse_args(_protect_negative_values(list(argv), parser))
    _check_arguments(args)

    # Plan, timing the call in this process.
    started = time.perf_counter()
    result = make_plan(args.start, args.goal, trailers=args.trailers, mode=args.mode,
                       duration=args.duration, max_speed=args.max_speed,
                       max_yaw_rate=args.max_yaw_rate, hitch_length=args.hitch_length,
                       time_limit=args.time_limit, budget=args.budget)
    planning_time = time.perf_counter() - started

    # Optional closed-loop check and figure, before anything is printed, so that a
    # failure leaves stdout empty.
    closed = closed_loop_error(result) if args.closed_loop else None
    if args.plot is not None:
        from trailer_planner_ros.plotting import PlottingError, plot_plan
        try:
            plot_plan(result, args.plot, title=args.title)
        except PlottingError as exc:
            raise CliError(f'--plot: {exc}') from None

    # Report.
    if args.json:
        text = json.dumps(_document(result, planning_time, args.rate, closed),
                          allow_nan=False)
    else:
        text = summary_text(result, planning_time, closed, args.plot)
    sys.stdout.write(text + '\n')
    sys.stdout.flush()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``trailer-plan``; return the exit status (0 success, 2 error).

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success; 2 on any error, reported as one line on stderr.
    """
    arguments = list(sys.argv[1:] if argv is None else argv)
    try:
        return run(arguments)
    except SystemExit as exc:
        # --help and --version print to stdout and end the parse.
        return int(exc.code or 0) if not isinstance(exc.code, str) else 2
    except CliError as exc:
        message = _one_line(exc)
    except TrailerPlannerError as exc:
        message = f'{error_name(exc)}: {_one_line(exc)}'
    except OSError as exc:
        message = f'cannot write output: {_one_line(exc)}'
    except Exception as exc:  # noqa: BLE001  (report, never print a traceback)
        if os.environ.get('TRAILER_PLAN_DEBUG'):
            raise
        message = f'internal error {type(exc).__name__}: {_one_line(exc)}'
    sys.stderr.write(f'{PROG}: error: {message}\n')
    sys.stderr.flush()
    return 2


if __name__ == '__main__':
    sys.exit(main())
