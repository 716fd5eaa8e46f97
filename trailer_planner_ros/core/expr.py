"""A small exact expression graph: derivations, common subexpressions and code generation.

The chart of paper §3 is a tower of Lie derivatives: ν_i = L_{τ1^i} x_{i+3} and
η_i = L_{τ2^i} x_{i+3}, where x_{i+3} itself contains ν_{i−1} and η_{i−1}. To keep the
feedback exact for every n without a computer-algebra dependency, the construction is
carried out once per chart pattern on an expression graph whose leaves ("atoms") are the
sines and cosines the model is made of:

* ``S0 = sin θ0``, ``C0 = cos θ0``,
* ``s<i> = sin(θi − θ_{i−1})``, ``c<i> = cos(θi − θ_{i−1})`` for i = 1..n.

Every vector field of the model acts on these atoms as a derivation (∂/∂θk maps s_k to
c_k, s_{k+1} to −c_{k+1}, …), and a derivation extends to the whole graph by the sum,
product and quotient rules. Nodes are hash-consed, so equal subexpressions are stored
once, and each node records which atoms it depends on, so that derivatives which vanish
structurally are never built. The resulting graph is emitted as straight-line Python
source that uses only ``+ − × ÷`` (so it runs on floats for one point and on numpy arrays
for many) and compiled with :func:`compile`.

Cost: building the graph is linear in its size; the size grows roughly geometrically
with n (docs/benchmarks.md, bench_chart, gives the sizes and times per n).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import re
from typing import Callable, Iterable, Sequence

__all__ = ['Graph', 'Derivation', 'compile_graph', 'compile_source', 'emit_assignments',
           'graph_source', 'reachable', 'release_dead', 'CompiledFunction']

# Node kinds.
_CONST, _ATOM, _ADD, _MUL, _DIV, _NEG = range(6)


class Graph:
    """Hash-consed expression DAG over named atoms.

    Nodes are integers. Node 0 is the constant 0 and node 1 the constant 1.
    """

    def __init__(self) -> None:
        self.kind: list[int] = []
        self.args: list[tuple] = []
        self.mask: list[int] = []
        self._index: dict[tuple, int] = {}
        self.atom_names: list[str] = []
        self._atom_bit: dict[str, int] = {}
        self.zero = self.const(0.0)
        self.one = self.const(1.0)

    # -- construction ------------------------------------------------------------------
    def _node(self, kind: int, args: tuple, mask: int) -> int:
        key = (kind,) + args
        found = self._index.get(key)
        if found is not None:
            return found
        node = len(self.kind)
        self.kind.append(kind)
        self.args.append(args)
        self.mask.append(mask)
        self._index[key] = node
        return node

    def const(self, value: float) -> int:
        """Return the node of a constant."""
        return self._node(_CONST, (float(value),), 0)

    def atom(self, name: str) -> int:
        """Return the node of a named atom, created on first use."""
        if name not in self._atom_bit:
            self._atom_bit[name] = len(self.atom_names)
            self.atom_names.append(name)
        return self._node(_ATOM, (name,), 1 << self._atom_bit[name])

    def atom_mask(self, names: Iterable[str]) -> int:
        """Return the bit mask of the given atoms (atoms not yet created are ignored)."""
        mask = 0
        for name in names:
            if name in self._atom_bit:
                mask |= 1 << self._atom_bit[name]
        return mask

    def value(self, node: int) -> float | None:
        """Return the value of a constant node, or None."""
        return self.args[node][0] if self.kind[node] == _CONST else None

    def add(self, a: int, b: int) -> int:
        """Return a + b."""
        va, vb = self.value(a), self.value(b)
        if va is not None and vb is not None:
            return self.const(va + vb)
        if va == 0.0:
            return b
        if vb == 0.0:
            return a
        if self.kind[b] == _NEG and self.args[b][0] == a:
            return self.zero
        if self.kind[a] == _NEG and self.args[a][0] == b:
            return self.zero
        if a > b:
            a, b = b, a
        return self._node(_ADD, (a, b), self.mask[a] | self.mask[b])

    def neg(self, a: int) -> int:
        """Return −a."""
        va = self.value(a)
        if va is not None:
            return self.const(-va)
        if self.kind[a] == _NEG:
            return self.args[a][0]
        return self._node(_NEG, (a,), self.mask[a])

    def sub(self, a: int, b: int) -> int:
        """Return a − b."""
        return self.add(a, self.neg(b))

    def mul(self, a: int, b: int) -> int:
        """Return a · b."""
        va, vb = self.value(a), self.value(b)
        if va is not None and vb is not None:
            return self.const(va * vb)
        if va == 0.0 or vb == 0.0:
            return self.zero
        if va == 1.0:
            return b
        if vb == 1.0:
            return a
        if va == -1.0:
            return self.neg(b)
        if vb == -1.0:
            return self.neg(a)
        # Pull signs out so that −a·b and a·(−b) share one node.
        if self.kind[a] == _NEG:
            return self.neg(self.mul(self.args[a][0], b))
        if self.kind[b] == _NEG:
            return self.neg(self.mul(a, self.args[b][0]))
        if a > b:
            a, b = b, a
        return self._node(_MUL, (a, b), self.mask[a] | self.mask[b])

    def div(self, a: int, b: int) -> int:
        """Return a / b."""
        va, vb = self.value(a), self.value(b)
        if vb == 0.0:
            raise ZeroDivisionError('structural division by zero in the chart construction')
        if va is not None and vb is not None:
            return self.const(va / vb)
        if va == 0.0:
            return self.zero
        if vb == 1.0:
            return a
        if self.kind[a] == _NEG:
            return self.neg(self.div(self.args[a][0], b))
        if self.kind[b] == _NEG:
            return self.neg(self.div(a, self.args[b][0]))
        return self._node(_DIV, (a, b), self.mask[a] | self.mask[b])

    def sum(self, terms: Iterable[int]) -> int:
        """Return the sum of ``terms``."""
        total = self.zero
        for term in terms:
            total = self.add(total, term)
        return total

    def __len__(self) -> int:
        return len(self.kind)


@dataclass
class Derivation:
    """A derivation of the graph, fixed by its value on every atom.

    Parameters
    ----------
    graph : Graph
    on_atoms : dict
        Atom name → node of the derivative of that atom. Atoms not listed map to 0.
    """

    graph: Graph
    on_atoms: dict[str, int]
    _memo: dict[int, int] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._mask = self.graph.atom_mask(name for name, node in self.on_atoms.items()
                                          if node != self.graph.zero)

    def __call__(self, node: int) -> int:
        """Return the node of the derivative of ``node`` (iterative post-order walk)."""
        g = self.graph
        memo = self._memo
        if node in memo:
            return memo[node]
        stack = [node]
        while stack:
            top = stack[-1]
            if top in memo:
                stack.pop()
                continue
            if not g.mask[top] & self._mask:
                memo[top] = g.zero
                stack.pop()
                continue
            kind, args = g.kind[top], g.args[top]
            if kind == _ATOM:
                memo[top] = self.on_atoms.get(args[0], g.zero)
                stack.pop()
                continue
            pending = [a for a in args if a not in memo]
            if pending:
                stack.extend(pending)
                continue
            stack.pop()
            if kind == _ADD:
                memo[top] = g.add(memo[args[0]], memo[args[1]])
            elif kind == _NEG:
                memo[top] = g.neg(memo[args[0]])
            elif kind == _MUL:
                a, b = args
                memo[top] = g.add(g.mul(memo[a], b), g.mul(a, memo[b]))
            else:  # _DIV: d(a/b) = (da − (a/b)·db) / b, reusing the node a/b itself.
                a, b = args
                memo[top] = g.div(g.sub(memo[a], g.mul(top, memo[b])), b)
        return memo[node]


@dataclass(frozen=True)
class CompiledFunction:
    """Straight-line code generated from a graph.

    Attributes
    ----------
    function : callable
        Takes the atom values positionally and returns a tuple; floats or arrays.
    size : int
        Number of generated assignments.
    source : str
        The generated source, for inspection.
    """

    function: Callable[..., tuple]
    size: int
    source: str


def reachable(graph: Graph, outputs: Iterable[int]) -> set[int]:
    """Return the set of nodes that ``outputs`` depend on (themselves included)."""
    needed: set[int] = set()
    stack = list(outputs)
    while stack:
        node = stack.pop()
        if node in needed:
            continue
        needed.add(node)
        if graph.kind[node] in (_ADD, _MUL, _DIV, _NEG):
            stack.extend(graph.args[node])
    return needed


def emit_assignments(graph: Graph, nodes: Iterable[int], names: dict[int, str],
                     indent: str = '    ') -> list[str]:
    """Emit ``v<id> = …`` lines for ``nodes`` in increasing id (a topological order).

    ``names`` maps already available nodes (atoms, earlier assignments) to Python
    names; it is updated in place. Constants are inlined.
    """
    lines = []
    for node in sorted(nodes):
        if node in names:
            continue
        kind, args = graph.kind[node], graph.args[node]
        if kind == _CONST:
            names[node] = repr(args[0])
            continue
        if kind == _ATOM:
            raise KeyError(f'atom {args[0]!r} is used before it is available')
        if kind == _ADD:
            expr = f'{names[args[0]]} + {names[args[1]]}'
        elif kind == _MUL:
            expr = f'{names[args[0]]} * {names[args[1]]}'
        elif kind == _DIV:
            expr = f'{names[args[0]]} / {names[args[1]]}'
        else:
            expr = f'-{names[args[0]]}'
        var = f'v{node}'
        lines.append(f'{indent}{var} = {expr}')
        names[node] = var
    return lines


#: A generated intermediate's name, and an assignment line ``<indent>v<id> = <expr>``.
_VARIABLE = re.compile(r'\bv[0-9]+\b')
_ASSIGNMENT = re.compile(r'^(\s+)(v[0-9]+) = (.*)$')


def release_dead(lines: Sequence[str]) -> list[str]:
    """Insert ``del`` statements that drop each intermediate ``v<id>`` after its last use.

    ``lines`` is the body of a straight-line function (no branches or loops), e.g. from
    :func:`emit_assignments` with a final ``return``. Python keeps every local alive
    until the function returns, so without this a pass over K points holds one array of
    K values per intermediate at once (thousands for five trailers): the working set
    leaves the CPU caches. Dropping the dead ones lets numpy reuse their memory. The
    arithmetic, and so every result, is unchanged.
    """
    last: dict[str, int] = {}
    for index, line in enumerate(lines):
        match = _ASSIGNMENT.match(line)
        for name in _VARIABLE.findall(match.group(3) if match else line):
            last[name] = index
    out = []
    for index, line in enumerate(lines):
        out.append(line)
        match = _ASSIGNMENT.match(line)
        if match is None:
            continue
        dead = sorted({name for name in _VARIABLE.findall(match.group(3))
                       if last[name] == index})
        if match.group(2) not in last:
            dead.append(match.group(2))
        if dead:
            out.append(f'{match.group(1)}del {", ".join(dead)}')
    return out


def compile_source(source: str, name: str, namespace: dict | None = None) -> Callable:
    """Compile generated source and return the function called ``name``."""
    scope: dict = dict(namespace or {})
    exec(compile(source, f'<{name}>', 'exec'), scope)  # noqa: S102 - source generated here
    return scope[name]


def graph_source(graph: Graph, inputs: Sequence[str], outputs: Sequence[int],
                 name: str = 'generated', release: bool = True) -> tuple[str, int]:
    """Return straight-line Python for ``outputs`` of the atoms ``inputs``, and its size.

    The source defines one function ``name`` whose positional arguments are the atoms
    ``inputs`` and which returns the tuple of ``outputs``; the size is its number of
    assignments. With ``release`` (the default) each intermediate is dropped after its
    last use (:func:`release_dead`); without, the same assignments keep them all, for
    comparisons. See :func:`compile_graph`.
    """
    names = {graph.atom(n): n for n in inputs}
    lines = emit_assignments(graph, reachable(graph, outputs), names)
    size = len(lines)
    ret = ', '.join(names[o] for o in outputs)
    lines.append(f'    return ({ret}{"," if len(outputs) == 1 else ""})')
    body = release_dead(lines) if release else lines
    return f'def {name}({", ".join(inputs)}):\n' + '\n'.join(body) + '\n', size


def compile_graph(graph: Graph, inputs: Sequence[str], outputs: Sequence[int],
                  name: str = 'generated') -> CompiledFunction:
    """Emit straight-line Python for ``outputs`` as functions of the atoms ``inputs``.

    The generated code uses only ``+ - * /``, so the same function evaluates floats
    (fast, for one point) and numpy arrays (element-wise, for many points).

    Parameters
    ----------
    graph : Graph
    inputs : sequence of str
        Atom names, in the positional order of the generated function's arguments.
    outputs : sequence of int
        Nodes to return, in order.
    name : str
        Function name used in the generated source (for tracebacks).
    """
    source, size = graph_source(graph, inputs, outputs, name)
    return CompiledFunction(compile_source(source, name), size, source)
