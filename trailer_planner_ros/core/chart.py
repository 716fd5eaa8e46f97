"""The Kumpera–Ruiz chart of the n-trailer at a regular or singular base point (paper §3).

For a base point p the chart is the map x = φ(ζ) of (ieee-regular-trailer-transformation)
and (ieee-singular-trailer-transformation) together with the triangular feedback
u1 = ν_n v1 + η_n v2, u2 = μ_n v2 that turns ζ' = τ1 v1 + τ2 v2 into the Kumpera–Ruiz
system x' = κ1(x) u1 + κ2(x) u2 (ieee-trailer-as-kumpera), and its inverse
v1 = ν̂ u1 + η̂ u2, v2 = μ̂ u2 (inverse-feedback-transformation).

Construction
------------
* Base (NOTES.md item 1 fixes the paper's order of x1, x2):
  tan branch: x1 = ξ1, x2 = ξ2, x3 = tan θ0, μ0 = cos θ0, ν0 = sec² θ0, η0 = 0;
  cot branch: x1 = ξ2, x2 = ξ1, x3 = cot θ0, μ0 = sin θ0, ν0 = −csc² θ0, η0 = 0.
* Joint i, regular: x_{i+3} = (s_i ν_{i−1} + c_i η_{i−1}) / (c_i μ_{i−1}),
  μ_i = c_i μ_{i−1}; singular: x_{i+3} = c_i μ_{i−1} / (s_i ν_{i−1} + c_i η_{i−1}),
  μ_i = s_i ν_{i−1} + c_i η_{i−1}; in both cases ν_i = L_{τ1^i} x_{i+3} and
  η_i = L_{τ2^i} x_{i+3}.

Because x_{i+3} depends on θ_i only through s_i, c_i, the derivative along τ1^i = ∂/∂θ_i
has the closed forms ν_i = ν_{i−1} / (c_i² μ_{i−1}) (regular) and
ν_i = −μ_{i−1} ν_{i−1} / (s_i ν_{i−1} + c_i η_{i−1})² (singular), which are used; η_i is
built exactly as the Lie derivative along τ2^i on an expression graph
(:mod:`.expr`), where τ2^i acts on the atoms sin θ0, cos θ0, s_k, c_k as the derivation
Σ_{k<i} s_{k+1} c_{k+2}…c_i ∂/∂θ_k. The graph is generated once per pattern, compiled
to straight-line Python (floats for one point, numpy arrays for many) and cached; the
README gives the measured construction and evaluation times per n.

Domain
------
ν_i and μ_i never vanish where the formulas are defined: regular joints need c_i ≠ 0,
singular joints s_i ν_{i−1} + c_i η_{i−1} ≠ 0, the base cos θ0 ≠ 0 (tan) or
sin θ0 ≠ 0 (cot). Each condition cuts the circle of one angle into sheets of length π,
on each of which x_{i+3} is a diffeomorphism onto ℝ (a homography in tan or cot of
θ_i − θ_{i−1}); the chart of p is the product of the sheets that contain p, and φ maps it
diffeomorphically onto ℝ^{n+3} (the paper's V for n = 2). The *margin* of a joint is the
sine of the angular distance to its sheet's boundary, in [−1, 1]: |cos θ0| or |sin θ0| at
the base, |c_i| at a regular joint, |s_i ν + c_i η| / √(ν² + η²) at a singular one, with a
negative sign when the configuration lies on another sheet. The configuration is in the
chart exactly when every margin is positive.

The chart is for the paper's model with unit hitch length; the planner rescales for L.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import functools
import itertools
import math
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from . import chart_cache, clock
from .errors import ChartDomainError, ConfigurationError, PatternError
from .expr import Derivation, Graph, emit_assignments, graph_source, reachable, release_dead
from .kumpera_ruiz import kr_fields, normalize_singular
from .pattern import (MAX_MAGNITUDE, MAX_TRAILERS, Pattern, all_finite, float_array,
                      validate_configuration)

__all__ = ['Chart', 'ChartFunctions', 'chart_functions', 'universal_configuration',
           'JointMargin', 'compile_charts', 'psi_feedback_many']

#: Most array values (points times graph nodes) one call of the generated ψ holds in
#: :func:`psi_feedback_many` (160 MB): 3800 points for five trailers, 140 for eight.
_BATCH_VALUES = 20_000_000
#: Largest batch of configurations evaluated point by point on floats (see
#: :meth:`Chart._evaluate`); larger batches go through the array expressions.
_SCALAR_BATCH = 8


@dataclass(frozen=True)
class JointMargin:
    """The smallest margin of a configuration and the joint where it occurs.

    Attributes
    ----------
    joint : int
        0 for the base (θ0), i for joint i.
    margin : float
        Signed margin in [−1, 1].
    """

    joint: int
    margin: float


@dataclass(frozen=True)
class ChartFunctions:
    """Compiled formulas of a chart pattern (independent of the base point's sheet).

    Attributes
    ----------
    pattern : Pattern
    graph_size : int
        Number of nodes of the expression graph after construction.
    core_size : int
        Number of generated assignments of the main evaluation function.
    construction_time : float
        Seconds spent building and compiling, or loading from the disk cache
        (:mod:`.chart_cache`), on the first use of the pattern in this process.
    """

    pattern: Pattern
    graph_size: int
    core_size: int
    construction_time: float
    _core: object = field(repr=False)
    _psi: object = field(repr=False)
    _graph: Graph | None = field(repr=False)
    _outputs: tuple | None = field(repr=False)
    _lazy: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def trailers(self) -> int:
        """Return the number of trailers n."""
        return self.pattern.trailers

    def core(self, atoms: Sequence) -> tuple:
        """Evaluate (x3..x_{n+3}, ν_0, η_0, μ_0, …, ν_n, η_n, μ_n) from atom values."""
        return self._core(*atoms)  # type: ignore[operator]

    def psi_raw(self, x: Sequence, sheets: Sequence[int], trig: object) -> tuple:
        """Evaluate the inverse chart with the math or numpy module ``trig``."""
        return self._psi(x, sheets, trig)  # type: ignore[operator]

    def psi_levels(self) -> Callable[..., tuple]:
        """Return the compiled ψ that also returns the feedback levels and atoms (lazily).

        See :func:`_psi_source` (``with_levels``) for the layout of its result.
        """
        def generate() -> str:
            graph, outputs = self._graph_and_outputs()
            n = self.trailers
            flat = outputs[n + 1:]
            levels = [tuple(flat[3 * i:3 * i + 3]) for i in range(n + 1)]
            return _psi_source(graph, self.pattern, levels, with_levels=True)
        return self._lazy_function('psi_levels', 'psi', generate)

    def theta_derivatives(self) -> Callable[..., tuple]:
        """Return the compiled ∂/∂θ_j, j = 0..n, of x3..x_{n+3} and of ν_n, η_n, μ_n (lazily).

        Returns a function of the atoms giving a flat tuple, row-major over the
        n + 1 + 3 functions and the n + 1 angles.
        """
        def generate() -> str:
            graph, all_outputs = self._graph_and_outputs()
            n = self.trailers
            xs = all_outputs[:n + 1]
            feedback = all_outputs[-3:]
            partial = [_partial_theta(graph, n, j) for j in range(n + 1)]
            outputs = [partial[j](f) for f in list(xs) + list(feedback) for j in range(n + 1)]
            return graph_source(graph, _atom_names(n), outputs, name='theta_derivatives')[0]
        return self._lazy_function('theta_derivatives', 'theta_derivatives', generate)

    def _graph_and_outputs(self) -> tuple[Graph, tuple]:
        """Return the expression graph and φ's outputs, built now if loaded from disk."""
        if self._graph is not None and self._outputs is not None:
            return self._graph, self._outputs
        if 'graph' not in self._lazy:
            graph, outputs, _ = _chart_graph(self.pattern)
            self._lazy['graph'] = (graph, outputs)
        return self._lazy['graph']

    def _lazy_function(self, kind: str, name: str, generate: Callable[[], str]
                       ) -> Callable[..., tuple]:
        """Return the function ``name`` of the lazily compiled ``kind``, disk cache first."""
        if kind not in self._lazy:
            key = str(self.pattern)
            code = chart_cache.code_of(chart_cache.load(key, kind))
            if code is None:
                code = compile(generate(), f'<{name}>', 'exec')
                chart_cache.store(key, kind, code)
            self._lazy[kind] = _function(code, name)
        return self._lazy[kind]


def _function(code: Any, name: str) -> Callable[..., tuple]:
    """Run generated module code and return its function ``name``."""
    scope: dict = {}
    exec(code, scope)  # noqa: S102 - code generated by this module
    return scope[name]


def _atom_names(n: int) -> list[str]:
    return ['S0', 'C0'] + [f's{i}' for i in range(1, n + 1)] + [f'c{i}' for i in range(1, n + 1)]


def _partial_theta(graph: Graph, n: int, k: int) -> Derivation:
    """Build the derivation ∂/∂θ_k on the atoms (θ_k enters s_k, c_k and s_{k+1}, c_{k+1})."""
    on_atoms: dict[str, int] = {}
    if k == 0:
        on_atoms['S0'] = graph.atom('C0')
        on_atoms['C0'] = graph.neg(graph.atom('S0'))
    else:
        on_atoms[f's{k}'] = graph.atom(f'c{k}')
        on_atoms[f'c{k}'] = graph.neg(graph.atom(f's{k}'))
    if k + 1 <= n:
        on_atoms[f's{k + 1}'] = graph.neg(graph.atom(f'c{k + 1}'))
        on_atoms[f'c{k + 1}'] = graph.atom(f's{k + 1}')
    return Derivation(graph, on_atoms)


def _tau2_derivation(graph: Graph, n: int, level: int,
                     partials: list[Derivation]) -> Derivation:
    """Build L_{τ2^level} on functions of θ0..θ_level (the ξ components act on nothing here).

    τ2^level has θ_k component s_{k+1} c_{k+2} … c_level for k < level and none on θ_level.
    """
    coefficients = []
    for k in range(level):
        coef = graph.atom(f's{k + 1}')
        for j in range(k + 2, level + 1):
            coef = graph.mul(coef, graph.atom(f'c{j}'))
        coefficients.append(coef)
    names = ['S0', 'C0'] + [f's{i}' for i in range(1, level + 1)] + \
        [f'c{i}' for i in range(1, level + 1)]
    on_atoms = {}
    for name in names:
        atom = graph.atom(name)
        on_atoms[name] = graph.sum(graph.mul(coefficients[k], partials[k](atom))
                                   for k in range(level))
    return Derivation(graph, on_atoms)


def _atom_level(name: str) -> int:
    return 0 if name in ('S0', 'C0') else int(name[1:])


def chart_functions(pattern: Pattern) -> ChartFunctions:
    """Build (once per pattern, then cached) the compiled chart formulas.

    Parameters
    ----------
    pattern : Pattern

    Returns
    -------
    ChartFunctions

    Raises
    ------
    PatternError
        ``pattern`` is not a :class:`Pattern` (checked before the cache, so that
        unhashable arguments raise it too).
    """
    if not isinstance(pattern, Pattern):
        raise PatternError(f'expected a Pattern, got {type(pattern).__name__}')
    return _chart_functions(pattern)


@functools.lru_cache(maxsize=None)
def _chart_functions(pattern: Pattern) -> ChartFunctions:
    return _build_chart_functions(pattern)


def _build_chart_functions(pattern: Pattern) -> ChartFunctions:
    """Load the pattern's compiled φ, feedback and ψ from the disk cache, or build them."""
    started = clock.now()
    key = str(pattern)
    cached = chart_cache.load(key, 'core')
    graph: Graph | None = None
    outputs: tuple | None = None
    if (isinstance(cached, tuple) and len(cached) == 4
            and all(chart_cache.code_of(item) is not None for item in cached[:2])):
        core_code, psi_code, graph_size, core_size = cached
    else:
        graph, outputs, levels = _chart_graph(pattern)
        # Step 3: φ and all feedback levels in one function of the atoms.
        source, core_size = graph_source(graph, _atom_names(pattern.trailers), outputs,
                                         name='chart_core')
        core_code = compile(source, '<chart_core>', 'exec')
        # Step 4: the inverse chart ψ, interleaving the angle solves with the graph code.
        psi_code = compile(_psi_source(graph, pattern, levels), '<psi>', 'exec')
        graph_size = len(graph)
        chart_cache.store(key, 'core', (core_code, psi_code, graph_size, core_size))
    return ChartFunctions(pattern, graph_size, core_size, clock.now() - started,
                          _function(core_code, 'chart_core'), _function(psi_code, 'psi'),
                          graph, outputs)


def _chart_graph(pattern: Pattern) -> tuple[Graph, tuple, list[tuple[int, int, int]]]:
    """Build the expression graph of φ and the feedback (paper §3), steps 1–2.

    Returns the graph, the outputs (x3..x_{n+3}, then ν_i, η_i, μ_i for i = 0..n) and
    the feedback levels [(ν_i, η_i, μ_i)].
    """
    n = pattern.trailers
    graph = Graph()
    for name in _atom_names(n):
        graph.atom(name)
    partials = [_partial_theta(graph, n, k) for k in range(n + 1)]
    S0, C0 = graph.atom('S0'), graph.atom('C0')

    # Step 1: the base, tan or cot branch of θ0.
    if pattern.branch == 'tan':
        x = [graph.div(S0, C0)]
        mu, nu = C0, graph.div(graph.one, graph.mul(C0, C0))
    else:
        x = [graph.div(C0, S0)]
        mu, nu = S0, graph.neg(graph.div(graph.one, graph.mul(S0, S0)))
    eta = graph.zero
    levels = [(nu, eta, mu)]

    # Step 2: one joint at a time, x_{i+3} and the new feedback (ν_i, η_i, μ_i).
    for i in range(1, n + 1):
        s, c = graph.atom(f's{i}'), graph.atom(f'c{i}')
        numerator = graph.add(graph.mul(s, nu), graph.mul(c, eta))
        if pattern.singular[i - 1]:
            x_new = graph.div(graph.mul(c, mu), numerator)
            nu_new = graph.neg(graph.div(graph.mul(mu, nu), graph.mul(numerator, numerator)))
            mu_new = numerator
        else:
            mu_new = graph.mul(c, mu)
            x_new = graph.div(numerator, mu_new)
            nu_new = graph.div(nu, graph.mul(graph.mul(c, c), mu))
        eta_new = _tau2_derivation(graph, n, i, partials)(x_new)
        x.append(x_new)
        nu, eta, mu = nu_new, eta_new, mu_new
        levels.append((nu, eta, mu))

    outputs = tuple(x) + tuple(node for level in levels for node in level)
    return graph, outputs, levels


#: The cache of :func:`chart_functions` (``cache_clear``, ``cache_info``).
chart_functions.cache_clear = _chart_functions.cache_clear  # type: ignore[attr-defined]
chart_functions.cache_info = _chart_functions.cache_info  # type: ignore[attr-defined]


def _psi_source(graph: Graph, pattern: Pattern, levels: list[tuple[int, int, int]],
                with_levels: bool = False) -> str:
    """Generate the source of ψ = φ⁻¹: θ0 from x3, then θ_i from x_{i+3} given θ0..θ_{i−1}.

    Regular joint: tan(θ_i − θ_{i−1}) = (μ_{i−1} x_{i+3} − η_{i−1}) / ν_{i−1}.
    Singular joint: with β = arctan(η_{i−1}/ν_{i−1}) and ω = θ_i − θ_{i−1} + β,
    cot ω = x_{i+3} (ν² + η²) / (μ ν) − η / ν, ω on the sheet (mπ, mπ + π).

    The solve already evaluates the feedback levels 0..n − 1 (each angle needs the one
    below it). With ``with_levels`` the function also finishes level n and returns,
    after ζ, the 3 (n + 1) values ν_0, η_0, μ_0, …, ν_n, η_n, μ_n and the atoms S0, C0,
    s_1..s_n, c_1..c_n (in :func:`_atom_names` order): ψ, the feedback and the margins
    of KR points in one pass, without evaluating φ's graph a second time.
    """
    n = pattern.trailers
    level_of = {}
    for node in reachable(graph, [v for lv in levels[:-1] for v in lv]):
        mask, level = graph.mask[node], 0
        for bit, name in enumerate(graph.atom_names):
            if mask >> bit & 1:
                level = max(level, _atom_level(name))
        level_of[node] = level
    lines = ['def psi(x, m, T):', '    pi = T.pi']
    if pattern.branch == 'tan':
        lines.append('    th0 = T.arctan(x[2]) + m[0] * pi')
    else:
        lines.append('    th0 = 0.5 * pi - T.arctan(x[2]) + m[0] * pi')
    lines += ['    S0 = T.sin(th0)', '    C0 = T.cos(th0)']
    names = {graph.atom('S0'): 'S0', graph.atom('C0'): 'C0'}
    for i in range(1, n + 1):
        nu, eta, mu = levels[i - 1]
        lines += emit_assignments(graph, [v for v, lv in level_of.items() if lv == i - 1],
                                  names)
        a, b, c = names[nu], names[eta], names[mu]
        if pattern.singular[i - 1]:
            lines += [f'    beta = T.arctan({b} / {a})',
                      f'    w = 0.5 * pi - T.arctan(x[{i + 2}] * ({a} * {a} + {b} * {b})'
                      f' / ({c} * {a}) - {b} / {a}) + m[{i}] * pi',
                      f'    ph{i} = w - beta']
        else:
            lines.append(f'    ph{i} = T.arctan(({c} * x[{i + 2}] - {b}) / {a}) + m[{i}] * pi')
        lines += [f'    th{i} = th{i - 1} + ph{i}', f'    s{i} = T.sin(ph{i})',
                  f'    c{i} = T.cos(ph{i})']
        names[graph.atom(f's{i}')] = f's{i}'
        names[graph.atom(f'c{i}')] = f'c{i}'
    thetas = ', '.join(f'th{i}' for i in range(n + 1))
    extra = ''
    if with_levels:
        flat = [v for level in levels for v in level]
        lines += emit_assignments(graph, reachable(graph, flat), names)
        atoms = [names[graph.atom(a)] for a in _atom_names(n)]
        extra = ', ' + ', '.join([names[v] for v in flat] + atoms)
    if pattern.branch == 'tan':
        lines.append(f'    return (x[0], x[1], {thetas}{extra})')
    else:
        lines.append(f'    return (x[1], x[0], {thetas}{extra})')
    return '\n'.join(release_dead(lines)) + '\n'


def _float_atoms(theta: Sequence[float]) -> list[float]:
    """Return the atoms S0, C0, s_1..s_n, c_1..c_n of one configuration's headings."""
    hitches = [theta[i] - theta[i - 1] for i in range(1, len(theta))]
    return ([math.sin(theta[0]), math.cos(theta[0])] + [math.sin(h) for h in hitches]
            + [math.cos(h) for h in hitches])


class _MathArrays:
    """numpy functions under the names the generated ψ uses."""

    pi = math.pi
    arctan = staticmethod(np.arctan)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)


class _MathScalars:
    """math functions under the names the generated ψ uses."""

    pi = math.pi
    arctan = staticmethod(math.atan)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)


class Chart:
    """A Kumpera–Ruiz chart: a pattern and the sheet of every angle that contains a base point.

    Parameters
    ----------
    base : array_like, shape (n + 3,)
        Base point p (m, rad). It fixes the sheets and, unless ``pattern`` is given,
        the pattern by the paper's rule (:meth:`Pattern.at`).
    pattern : Pattern or str, optional
        An explicit pattern, e.g. ``'tan,R,S'``.

    Raises
    ------
    ConfigurationError
        ``base`` is malformed.
    PatternError
        ``pattern`` does not match n.
    ChartDomainError
        ``base`` lies on the boundary of its own chart (margin 0 at some joint), or so
        close to it that its KR coordinates or feedback overflow.

    Notes
    -----
    All methods accept one configuration, shape (n + 3,), or a batch, shape (m, n + 3)
    (any leading shape), and return matching shapes.
    """

    def __init__(self, base: ArrayLike, pattern: Pattern | str | None = None) -> None:
        p = validate_configuration(base, name='chart base point')
        n = p.size - 3
        if pattern is None:
            pattern = Pattern.at(p)
        elif isinstance(pattern, str):
            pattern = Pattern.parse(pattern, trailers=n)
        if not isinstance(pattern, Pattern):
            raise PatternError(f'pattern must be a Pattern or a string, got {pattern!r}')
        if pattern.trailers != n:
            raise PatternError(f'pattern {pattern} has {pattern.trailers} joints but the base '
                               f'point has {n} trailers')
        self.pattern = pattern
        self.trailers = n
        self.dimension = n + 3
        self.base = p.copy()
        self.base.setflags(write=False)
        self.functions = chart_functions(pattern)
        # Sheet index of every angle, read off the base point (φ's graph evaluated
        # once there for the sheets, the margins and the overflow check).
        values = self._evaluate(p)
        self.sheets = tuple(int(v) for v in self._sheet_indices(p, values))
        self._parity = np.array([(-1.0) ** m for m in self.sheets])
        margins = self._margins_from(self._atoms(p), values)
        worst = int(np.argmin(margins))
        if not margins[worst] > 0.0:
            raise ChartDomainError(
                f'base point lies on the boundary of its own chart {pattern} at '
                f'{_joint_name(worst)} (margin {margins[worst]:.3g})', joint=worst)
        if not all(math.isfinite(float(v)) for v in values):
            raise ChartDomainError(
                f'base point lies numerically on the boundary of its own chart {pattern} at '
                f'{_joint_name(worst)} (margin {margins[worst]:.3g}: its KR coordinates or '
                f'feedback overflow)', joint=worst)

    def __repr__(self) -> str:
        return f'Chart(pattern={str(self.pattern)!r}, base={self.base.tolist()!r})'

    def __reduce__(self) -> tuple:
        """Pickle as (base, pattern): the compiled functions are rebuilt (and cached)."""
        return (Chart, (self.base.copy(), str(self.pattern)))

    # -- evaluation helpers --------------------------------------------------------------
    def _check(self, zeta: ArrayLike, name: str = 'configuration'
               ) -> np.ndarray:
        """Convert and check configurations (or KR coordinates, by ``name``).

        Raises ConfigurationError on non-numbers, a last axis of the wrong length,
        non-finite entries, and for configurations angles beyond
        :data:`.pattern.MAX_MAGNITUDE` rad (their hitch differences would overflow).
        """
        z = float_array(zeta, name)
        if z.ndim == 0 or z.shape[-1] != self.dimension:
            raise ConfigurationError(
                f'{name} must have {self.dimension} entries (x, y, theta_0..theta_'
                f'{self.trailers}) for {self.trailers} trailers, got shape {z.shape}')
        if not all_finite(z):
            raise ConfigurationError(f'{name} has non-finite entries')
        if name != 'KR coordinates' and z.size \
                and not float(np.abs(z[..., 2:]).max()) <= MAX_MAGNITUDE:
            raise ConfigurationError(f'{name} has angles beyond +-{MAX_MAGNITUDE:g} rad')
        return z

    def _atoms(self, z: np.ndarray) -> list:
        theta = z[..., 2:]
        if z.ndim == 1:
            return _float_atoms([float(v) for v in theta])
        hitch = np.diff(theta, axis=-1)
        return ([np.sin(theta[..., 0]), np.cos(theta[..., 0])]
                + [np.sin(hitch[..., k]) for k in range(self.trailers)]
                + [np.cos(hitch[..., k]) for k in range(self.trailers)])

    def _evaluate(self, z: np.ndarray) -> tuple:
        if z.ndim == 2 and 1 < z.shape[0] <= _SCALAR_BATCH:
            # A few points: the compiled expressions on Python floats, point by point,
            # and the results stacked. On arrays every operation costs about a
            # microsecond whatever the size (for five trailers 2 points took 6.9 ms that
            # way, against about 0.25 ms per point on floats). Python's math raises
            # where numpy gives inf or nan (an infinite angle, an overflow): such a
            # batch goes through the arrays, as before.
            try:
                rows = [self._evaluate(row) for row in z]
                return tuple(np.array(column, dtype=float) for column in zip(*rows))
            except (ArithmeticError, ValueError):
                pass
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            try:
                return self.functions.core(self._atoms(z))
            except ZeroDivisionError:
                # A pole at this point: evaluate as an array (inf/nan) and unwrap.
                return tuple(float(np.asarray(v).reshape(-1)[0])
                             for v in self._evaluate(z[None, :]))

    def _sheet_indices(self, p: np.ndarray, values: tuple) -> list[int]:
        """Return the sheet index of θ0 and of every joint at the base point p.

        ``values`` is ``self._evaluate(p)``.
        """
        theta = p[2:]
        if self.pattern.branch == 'tan':
            sheets = [math.floor(theta[0] / math.pi + 0.5)]
        else:
            sheets = [math.floor(theta[0] / math.pi)]
        n = self.trailers
        levels = values[n + 1:]
        for i in range(1, n + 1):
            hitch = theta[i] - theta[i - 1]
            if self.pattern.singular[i - 1]:
                nu, eta = float(levels[3 * (i - 1)]), float(levels[3 * (i - 1) + 1])
                usable = nu != 0.0 and math.isfinite(nu) and math.isfinite(eta)
                omega = hitch + math.atan(eta / nu) if usable else hitch
                sheets.append(math.floor(omega / math.pi))
            else:
                sheets.append(math.floor(hitch / math.pi + 0.5))
        return sheets

    def _margins_from(self, atoms: list, values: tuple) -> np.ndarray:
        return self._margins_of_levels(atoms, values[self.trailers + 1:])

    def _raw_margins(self, atoms: Sequence, levels: Sequence, sign: Callable,
                     hypot: Callable) -> list:
        """Unsigned-sheet margins of every joint from the atoms and the feedback levels.

        ``levels`` are ν_0, η_0, μ_0, …, ν_n, η_n, μ_n; ``sign`` and ``hypot`` are numpy's
        (arrays) or plain-float ones (:meth:`_float_margins`).
        """
        n = self.trailers
        raw = [atoms[1] if self.pattern.branch == 'tan' else atoms[0]]
        for i in range(1, n + 1):
            if self.pattern.singular[i - 1]:
                nu, eta = levels[3 * (i - 1)], levels[3 * (i - 1) + 1]
                den = levels[3 * i + 2]  # μ_i = s_i ν_{i−1} + c_i η_{i−1}
                raw.append(den * sign(nu) / hypot(nu, eta))
            else:
                raw.append(atoms[2 + n + i - 1])
        return raw

    def _margins_of_levels(self, atoms: Sequence, levels: Sequence) -> np.ndarray:
        """Margins from the atoms and the feedback levels ν_0, η_0, μ_0, …, ν_n, η_n, μ_n."""
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            raw = self._raw_margins(atoms, levels, np.sign, np.hypot)
        margins = np.stack(np.broadcast_arrays(*[np.asarray(r, dtype=float) for r in raw]),
                           axis=-1) * self._parity
        # A margin that cannot be computed (a lower joint already outside) counts as −1.
        return np.where(np.isfinite(margins), margins, -1.0)

    # -- public API -----------------------------------------------------------------------
    def margins(self, zeta: ArrayLike) -> np.ndarray:
        """Evaluate the signed margin of every joint to the boundary of this chart.

        Parameters
        ----------
        zeta : array_like, shape (..., n + 3)

        Returns
        -------
        numpy.ndarray, shape (..., n + 1)
            Entry 0 for the base (θ0), entry i for joint i; in [−1, 1], positive exactly
            inside the chart's sheet.
        """
        z = self._check(zeta)
        return self._margins_from(self._atoms(z), self._evaluate(z))

    def min_margin(self, zeta: ArrayLike) -> JointMargin:
        """Return the smallest margin over all joints (and all configurations of a batch).

        Raises
        ------
        ConfigurationError
            Malformed configurations, or an empty batch.
        """
        m = self.margins(zeta).reshape(-1, self.trailers + 1)
        if m.size == 0:
            raise ConfigurationError('min_margin of an empty batch of configurations')
        flat = int(np.argmin(m))
        return JointMargin(flat % (self.trailers + 1), float(m.reshape(-1)[flat]))

    def contains(self, zeta: ArrayLike) -> np.ndarray | bool:
        """Tell whether each configuration lies inside the chart (every margin positive)."""
        inside = np.all(self.margins(zeta) > 0.0, axis=-1)
        return bool(inside) if np.ndim(inside) == 0 else inside

    def _require_inside(self, z: np.ndarray, atoms: list, values: tuple) -> None:
        margins = self._margins_from(atoms, values)
        bad = ~(margins > 0.0)
        if np.any(bad):
            flat = bad.reshape(-1, self.trailers + 1)
            row = int(np.argmax(flat.any(axis=1)))
            joint = int(np.argmax(flat[row]))
            where = '' if z.ndim == 1 else f' (configuration {row} of the batch)'
            value = margins.reshape(-1, self.trailers + 1)[row, joint]
            raise ChartDomainError(
                f'configuration is outside chart {self.pattern} at {_joint_name(joint)}'
                f'{where}: margin {value:.3g}', joint=joint)
        # Inside, but so close to the boundary that φ or the feedback overflow: blame
        # the joint of the smallest margin.
        for v in values:
            finite = math.isfinite(v) if isinstance(v, float) else \
                all_finite(np.asarray(v, dtype=float))
            if not finite:
                joint = int(np.argmin(margins.reshape(-1, self.trailers + 1).min(axis=0)))
                raise ChartDomainError(
                    f'configuration is numerically on the boundary of chart {self.pattern} '
                    f'at {_joint_name(joint)}: its KR coordinates or feedback overflow '
                    f'(smallest margin {float(np.min(margins)):.3g})', joint=joint)

    def phi(self, zeta: ArrayLike, check: bool = True) -> np.ndarray:
        """Evaluate the KR coordinates x = φ(ζ).

        Parameters
        ----------
        zeta : array_like, shape (..., n + 3)
        check : bool
            Raise :class:`ChartDomainError` (naming the joint) outside the chart, or
            so close to its boundary that φ or the feedback overflow.

        Returns
        -------
        numpy.ndarray, shape (..., n + 3)

        Raises
        ------
        ConfigurationError
            Malformed configurations (see :meth:`margins`).
        ChartDomainError
            With ``check``, as above.
        """
        z = self._check(zeta)
        atoms = self._atoms(z)
        values = self._evaluate(z)
        if check:
            self._require_inside(z, atoms, values)
        return self._stack_x(z, values)

    def _stack_x(self, z: np.ndarray, values: tuple) -> np.ndarray:
        n = self.trailers
        first, second = (z[..., 0], z[..., 1]) if self.pattern.branch == 'tan' else \
            (z[..., 1], z[..., 0])
        if z.ndim == 1:
            return np.array([first, second] + [float(v) for v in values[:n + 1]])
        parts = [first, second] + [np.broadcast_to(v, z.shape[:-1]) for v in values[:n + 1]]
        return np.stack(parts, axis=-1)

    def feedback(self, zeta: ArrayLike, check: bool = True
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate ν_n, η_n, μ_n of the feedback u1 = ν v1 + η v2, u2 = μ v2.

        Returns
        -------
        nu, eta, mu : numpy.ndarray, shape (...)
        """
        z = self._check(zeta)
        values = self._evaluate(z)
        if check:
            self._require_inside(z, self._atoms(z), values)
        nu, eta, mu = values[-3:]
        shape = z.shape[:-1]
        return (np.broadcast_to(nu, shape) * 1.0, np.broadcast_to(eta, shape) * 1.0,
                np.broadcast_to(mu, shape) * 1.0)

    def phi_and_feedback(self, zeta: ArrayLike, check: bool = True
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate φ(ζ) and (ν, η, μ) in one pass (the fast path of the planner)."""
        z = self._check(zeta)
        values = self._evaluate(z)
        if check:
            self._require_inside(z, self._atoms(z), values)
        shape = z.shape[:-1]
        nu, eta, mu = (np.broadcast_to(v, shape) * 1.0 for v in values[-3:])
        return self._stack_x(z, values), nu, eta, mu

    def inverse_feedback(self, zeta: ArrayLike, check: bool = True
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate (ν̂, η̂, μ̂) = (1/ν, −η/(μν), 1/μ) (inverse-feedback-transformation).

        With ``check=False`` the values at a chart boundary are infinite or NaN.
        """
        nu, eta, mu = self.feedback(zeta, check)
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            return 1.0 / nu, -eta / (mu * nu), 1.0 / mu

    def commands(self, zeta: ArrayLike, u1: float | np.ndarray,
                 u2: float | np.ndarray, check: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the car commands v1 = ν̂ u1 + η̂ u2, v2 = μ̂ u2 for KR controls (u1, u2).

        ``u1``, ``u2`` broadcast against the batch shape of ``zeta``. With
        ``check=False`` the commands at a chart boundary are infinite or NaN.

        Raises
        ------
        ConfigurationError
            Malformed ``zeta``; ``u1``, ``u2`` not finite numbers or not broadcastable.
        ChartDomainError
            ``check`` and a configuration outside the chart.
        """
        nu, eta, mu = self.feedback(zeta, check)
        w1, w2 = float_array(u1, 'KR control u1'), float_array(u2, 'KR control u2')
        if not (all_finite(w1) and all_finite(w2)):
            raise ConfigurationError('KR controls u1, u2 must be finite')
        try:
            with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
                v2 = w2 / mu
                v1 = (w1 - eta * v2) / nu
        except ValueError as exc:
            raise ConfigurationError(f'KR controls do not broadcast against the '
                                     f'configurations: {exc}') from None
        return v1, v2

    def commands_at(self, zeta: Sequence[float], u1: float, u2: float, check: bool = True
                    ) -> tuple[float, float]:
        """Evaluate :meth:`commands` at one configuration, in plain floats.

        The closed loop's path (a command period, an integrator's right-hand side): the
        chart's expressions on Python floats, without numpy's per-operation overhead
        (for two trailers about 15 µs against 80 µs). Where the floats cannot decide
        (a malformed or non-finite input, a pole, an overflow, a margin within 1e-12 of
        the boundary) it defers to :meth:`commands`, whose results and errors it
        returns.

        Parameters
        ----------
        zeta : sequence of float, length n + 3
        u1, u2 : float
            KR controls.
        check : bool
            As in :meth:`commands`.

        Returns
        -------
        v1, v2 : float
        """
        try:
            z = [float(v) for v in zeta]
            w1, w2 = float(u1), float(u2)
            if len(z) != self.dimension or not all(math.isfinite(v) for v in z) or not (
                    math.isfinite(w1) and math.isfinite(w2)) or not max(
                    abs(v) for v in z[2:]) <= MAX_MAGNITUDE:
                raise ValueError
            atoms = _float_atoms(z[2:])
            values = self.functions.core(atoms)
            if not all(math.isfinite(v) for v in values):
                raise ValueError
            if check and not min(self._float_margins(atoms, values)) > 1e-12:
                raise ValueError
            nu, eta, mu = values[-3:]
            v2 = w2 / mu
            return (w1 - eta * v2) / nu, v2
        except (ArithmeticError, ValueError, TypeError):
            v1, v2 = self.commands(np.asarray(zeta, dtype=float), u1, u2, check=check)
            return float(v1), float(v2)

    def _float_margins(self, atoms: Sequence[float], values: Sequence[float]) -> list[float]:
        """:meth:`_margins_from` of one configuration, in plain floats (raises at a pole)."""
        raw = self._raw_margins(atoms, values[self.trailers + 1:],
                                lambda v: (v > 0.0) - (v < 0.0), math.hypot)
        return [r * (-1.0) ** m for r, m in zip(raw, self.sheets)]

    def psi(self, x: ArrayLike) -> np.ndarray:
        """Evaluate the inverse chart ζ = ψ(x) on this chart's sheets (closed form).

        Parameters
        ----------
        x : array_like, shape (..., n + 3)
            Any KR point: ψ is defined on all of ℝ^{n+3}.

        Returns
        -------
        numpy.ndarray, shape (..., n + 3)
            The unique preimage in the chart; angles on the base point's sheets.

        Raises
        ------
        ConfigurationError
            ``x`` is malformed or not finite, or so large that ψ overflows (a
            non-finite configuration).
        """
        xs = self._check(x, name='KR coordinates')
        zeta = None
        if xs.ndim == 1:
            try:
                out = self.functions.psi_raw([float(v) for v in xs], self.sheets, _MathScalars)
                zeta = np.array(out, dtype=float)
            except (ZeroDivisionError, ValueError, OverflowError):
                zeta = self._psi_array(xs[None, :])[0]
        else:
            zeta = self._psi_array(xs)
        if not all_finite(zeta):
            raise ConfigurationError('KR coordinates too large: psi overflows to a non-finite '
                                     'configuration')
        return zeta

    def psi_feedback(self, x: np.ndarray, margins: bool = True
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                np.ndarray | None]:
        """Evaluate ψ, the feedback and the margins at a batch of KR points in one pass.

        The fast path of the planner's checks along a path: the inverse chart's angle
        solves already evaluate the feedback levels below the car, so finishing the top
        level there costs much less than :meth:`psi` followed by :meth:`feedback`.

        Parameters
        ----------
        x : numpy.ndarray, shape (m, n + 3)
            Finite KR points (not checked).
        margins : bool
            Whether to compute the margins (else None is returned for them).

        Returns
        -------
        zeta : numpy.ndarray, shape (m, n + 3)
            ψ(x) on this chart's sheets.
        nu, eta, mu : numpy.ndarray, shape (m,)
            The feedback ν_n, η_n, μ_n at ζ (infinite or NaN on the boundary).
        margins : numpy.ndarray, shape (m, n + 1), or None
            As :meth:`margins` of ζ (None unless ``margins``).

        Raises
        ------
        ConfigurationError
            ψ overflows to a non-finite configuration.
        """
        n, dim = self.trailers, self.dimension
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            out = self.functions.psi_levels()([x[:, k] for k in range(dim)], self.sheets,
                                              _MathArrays)
            zeta = np.stack(np.broadcast_arrays(*out[:dim]), axis=-1)
            if not all_finite(zeta):
                raise ConfigurationError('KR coordinates too large: psi overflows to a '
                                         'non-finite configuration')
            levels = out[dim:dim + 3 * (n + 1)]
            values = self._margins_of_levels(out[dim + 3 * (n + 1):], levels) \
                if margins else None
            shape = zeta.shape[:-1]
            nu, eta, mu = (np.broadcast_to(v, shape) * 1.0 for v in levels[-3:])
        return zeta, nu, eta, mu, values

    def _psi_array(self, xs: np.ndarray) -> np.ndarray:
        cols = [xs[..., k] for k in range(self.dimension)]
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            out = self.functions.psi_raw(cols, self.sheets, _MathArrays)
        return np.stack(np.broadcast_arrays(*out), axis=-1)

    def kappa(self, x: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate the matching Kumpera–Ruiz normal form (κ1, κ2) at KR points x.

        Its prolongation sequence is the pattern's joints: R_0 at a regular joint, S at a
        singular one (ieee-regular-prolongation, ieee-singular-prolongation).
        """
        return kr_fields(self.pattern.singular, self._check(x, name='KR coordinates'))

    def jacobian(self, zeta: ArrayLike, check: bool = True) -> np.ndarray:
        """Evaluate the exact Jacobian Dφ(ζ), shape (..., n + 3, n + 3) (row: x_k, column: ζ_j)."""
        z = self._check(zeta)
        if check:
            self._require_inside(z, self._atoms(z), self._evaluate(z))
        n = self.trailers
        derivs = self._theta_derivatives(z)
        jac = np.zeros(z.shape[:-1] + (n + 3, n + 3))
        if self.pattern.branch == 'tan':
            jac[..., 0, 0] = jac[..., 1, 1] = 1.0
        else:
            jac[..., 0, 1] = jac[..., 1, 0] = 1.0
        jac[..., 2:, 2:] = derivs[..., :n + 1, :]
        return jac

    def feedback_gradient(self, zeta: ArrayLike) -> np.ndarray:
        """Evaluate the exact ∂(ν, η, μ)/∂ζ, shape (..., 3, n + 3) (zero in the ξ columns)."""
        return self.jacobian_and_feedback_gradient(zeta)[1]

    def jacobian_and_feedback_gradient(self, zeta: ArrayLike
                                       ) -> tuple[np.ndarray, np.ndarray]:
        """Evaluate Dφ(ζ), shape (..., n + 3, n + 3), and ∂(ν, η, μ)/∂ζ, shape (..., 3, n + 3).

        One evaluation of the compiled derivatives; no domain check.
        """
        z = self._check(zeta)
        n = self.trailers
        derivs = self._theta_derivatives(z)
        jac = np.zeros(z.shape[:-1] + (n + 3, n + 3))
        if self.pattern.branch == 'tan':
            jac[..., 0, 0] = jac[..., 1, 1] = 1.0
        else:
            jac[..., 0, 1] = jac[..., 1, 0] = 1.0
        jac[..., 2:, 2:] = derivs[..., :n + 1, :]
        grad = np.zeros(z.shape[:-1] + (3, n + 3))
        grad[..., :, 2:] = derivs[..., n + 1:, :]
        return jac, grad

    def _theta_derivatives(self, z: np.ndarray) -> np.ndarray:
        n = self.trailers
        function = self.functions.theta_derivatives()
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            try:
                flat = function(*self._atoms(z))  # type: ignore[operator]
            except ZeroDivisionError:
                # A pole at this point (float path): evaluate as a batch of one (inf/nan).
                return self._theta_derivatives(z[None, :])[0]
        arr = np.stack(np.broadcast_arrays(*[np.asarray(v, dtype=float) for v in flat]),
                       axis=-1) if z.ndim > 1 else np.array(flat, dtype=float)
        return arr.reshape(z.shape[:-1] + (n + 4, n + 1))


def psi_feedback_many(charts: Sequence[Chart], xs: Sequence[np.ndarray]
                      ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None]:
    """Evaluate ψ and the top feedback level for several charts of one pattern in one pass.

    The compiled formulas cost about a microsecond per operation whatever the number of
    points (for five trailers some 5000 operations), so the points of many segments are
    evaluated together: :meth:`Chart.psi_feedback` (without margins) on the
    concatenation, each point on its own chart's sheets. The values equal those of
    :meth:`Chart.psi_feedback` chart by chart.

    Parameters
    ----------
    charts : sequence of Chart
        Charts of one pattern (any base points).
    xs : sequence of numpy.ndarray, shape (m_k, n + 3)
        Finite KR points of each chart (not checked).

    Returns
    -------
    list
        Per chart (zeta, nu, eta, mu) as :meth:`Chart.psi_feedback` returns them, or None
        where ψ overflows to a non-finite configuration (that chart's own
        :meth:`Chart.psi_feedback` raises the error).

    Raises
    ------
    PatternError
        The charts do not share one pattern.
    ConfigurationError
        ``xs`` and ``charts`` differ in length.
    """
    if len(xs) != len(charts):
        raise ConfigurationError(f'psi_feedback_many needs one array of KR points per chart, '
                                 f'got {len(xs)} for {len(charts)} charts')
    if not charts:
        return []
    first = charts[0]
    if any(chart.pattern != first.pattern for chart in charts):
        raise PatternError('psi_feedback_many needs charts of one pattern, got '
                           + ', '.join(sorted({str(chart.pattern) for chart in charts})))
    n, dim = first.trailers, first.dimension
    sizes = [len(x) for x in xs]
    x = np.concatenate(xs)
    sheets: Sequence = first.sheets
    if any(chart.sheets != first.sheets for chart in charts):
        # Each point on its own chart's sheets: the generated code only adds m[i] π.
        sheets = [np.repeat(np.array([chart.sheets[i] for chart in charts], dtype=float),
                            sizes) for i in range(n + 1)]
    # The generated code keeps every intermediate array alive until it returns (about
    # 5000 of them for five trailers): chunks of at most _BATCH_VALUES values in all.
    psi_levels = first.functions.psi_levels()
    chunk = max(64, _BATCH_VALUES // max(1, first.functions.graph_size))
    zetas, tops = [], []
    for lo in range(0, len(x), chunk):
        part_sheets = sheets if isinstance(sheets, tuple) else [m[lo:lo + chunk]
                                                                for m in sheets]
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            columns = [x[lo:lo + chunk, k] for k in range(dim)]
            out = psi_levels(columns, part_sheets, _MathArrays)
            # (column by column into fresh arrays: constants broadcast, nothing aliases
            # the generated code's intermediates)
            part = np.empty((len(columns[0]), dim))
            for k in range(dim):
                part[:, k] = out[k]
            zetas.append(part)
            top = np.empty((3, len(columns[0])))
            for k in range(3):
                top[k] = out[dim + 3 * n + k]
            tops.append(top)
        del out
    zeta = (zetas[0] if len(zetas) == 1 else np.concatenate(zetas)) if zetas \
        else np.zeros((0, dim))
    top = (tops[0] if len(tops) == 1 else np.concatenate(tops, axis=1)) if tops \
        else np.zeros((3, 0))
    results: list = []
    for lo, hi in zip(np.cumsum([0] + sizes[:-1]), np.cumsum(sizes)):
        part = zeta[lo:hi]
        results.append((part, top[0][lo:hi], top[1][lo:hi], top[2][lo:hi])
                       if all_finite(part) else None)
    return results


def compile_charts(trailers: int) -> float:
    """Compile, once per process, the formulas of every chart pattern of up to n trailers.

    A warm-up, like a trajectory optimiser's solver build: the planner compiles a
    pattern's formulas on its first use in a process (or loads them from the disk
    cache, :mod:`.chart_cache`), and chart selection scores patterns joint by joint, so
    it meets patterns of fewer joints too. For n trailers every pattern of 0..n joints
    is built, with ψ's feedback levels and the θ derivatives of the n-joint ones.

    Parameters
    ----------
    trailers : int
        n ≥ 0 (at most :data:`.pattern.MAX_TRAILERS`).

    Returns
    -------
    float
        Wall time spent in this call (s; about 0 when everything was in memory).

    Raises
    ------
    PatternError
        ``trailers`` is not an integer in range.
    """
    if not isinstance(trailers, (int, np.integer)) or isinstance(trailers, bool) \
            or not 0 <= trailers <= MAX_TRAILERS:
        raise PatternError(f'trailers must be an integer from 0 to {MAX_TRAILERS}, got '
                           f'{trailers!r}')
    before = clock.now()
    for joints in range(int(trailers) + 1):
        for branch in ('tan', 'cot'):
            for flags in itertools.product((False, True), repeat=joints):
                functions = chart_functions(Pattern(branch, flags))
                if joints == trailers:
                    functions.psi_levels()
                    functions.theta_derivatives()
    return clock.now() - before


def _joint_name(joint: int) -> str:
    if joint == 0:
        return 'joint 0 (theta_0 at the pole of the base branch)'
    return f'joint {joint} (theta_{joint} - theta_{joint - 1})'


def universal_configuration(singular: Sequence[bool], y: ArrayLike) -> np.ndarray:
    """Construct p with φ(p) = y for a KR point y (universality theorem, §3).

    Follows the proof of (ieee-thm-trailer-universal) with NOTES.md item 2: the axle at
    (y1, y2), θ0 = arctan y3; at a singular coordinate θ_i = θ_{i−1} + π/2, at a regular
    one θ_i = θ_{i−1} + arctan((μ_{i−1} y_{i+3} − η_{i−1}) / ν_{i−1}).

    Parameters
    ----------
    singular : sequence of bool, length n
        Which coordinates y_4..y_{n+3} are singular (KR prolongation S).
    y : array_like, shape (n + 3,)
        KR point; singular coordinates must be 0 (the KR theorem's normalisation).

    Returns
    -------
    numpy.ndarray, shape (n + 3,)
        p, whose paper pattern :meth:`Pattern.at` is ('tan', singular).

    Raises
    ------
    PatternError
        ``singular`` is not a sequence of bools, or longer than
        :data:`.pattern.MAX_TRAILERS`.
    ConfigurationError
        ``y`` is malformed (see :func:`.pattern.validate_configuration`), a singular
        coordinate is not 0, or the construction overflows.
    """
    flags = normalize_singular(singular)
    point = validate_configuration(y, trailers=len(flags), name='KR point')
    for i, flag in enumerate(flags):
        if flag and point[i + 3] != 0.0:
            raise ConfigurationError(
                f'KR coordinate y_{i + 4} is singular and must be 0, got {point[i + 3]!r}')
    functions = chart_functions(Pattern('tan', flags))
    n = len(flags)
    theta = [math.atan(point[2])]
    for i in range(1, n + 1):
        # Evaluate the level i−1 feedback at the angles known so far; later angles do
        # not enter it (they are set to 0.5 rad hitches, any value would do).
        th = np.array(theta + [theta[-1] + 0.5 * k for k in range(1, n + 2 - len(theta))])
        hitch = np.diff(th)
        atoms = ([np.sin(th[:1]), np.cos(th[:1])] + [np.sin(hitch[k:k + 1]) for k in range(n)]
                 + [np.cos(hitch[k:k + 1]) for k in range(n)])
        with np.errstate(divide='ignore', invalid='ignore', over='ignore'):
            values = functions.core(atoms)
            nu, eta, mu = (float(np.asarray(v).reshape(-1)[0])
                           for v in values[n + 1 + 3 * (i - 1): n + 1 + 3 * i])
            if flags[i - 1]:
                theta.append(theta[-1] + math.pi / 2)
            elif nu != 0.0:
                theta.append(theta[-1] + math.atan((mu * point[i + 2] - eta) / nu))
            else:
                theta.append(math.nan)
    if not all(math.isfinite(angle) for angle in theta):
        raise ConfigurationError('KR point too large: constructing its configuration '
                                 'overflows double precision')
    return np.array([point[0], point[1]] + theta)
