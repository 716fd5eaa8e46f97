"""Tests of the Kumpera–Ruiz chart (paper §3) for n = 0..5, every pattern and branch."""

import itertools
import math
import re
import zlib

import numpy as np
import pytest

from trailer_planner_ros.core import (Chart, ChartDomainError, ConfigurationError, Pattern,
                                      PatternError, chart_functions, universal_configuration,
                                      vector_fields)
from trailer_planner_ros.core.expr import (Derivation, Graph, compile_graph, compile_source,
                                           graph_source)

CASES = [(branch, flags) for n in range(0, 6)
         for flags in itertools.product([False, True], repeat=n)
         for branch in ('tan', 'cot')]


def case_id(case):
    branch, flags = case
    return str(Pattern(branch, tuple(flags)))


def base_point(rng, branch, flags):
    """Draw a random base point whose paper pattern is (branch, flags)."""
    theta0 = rng.uniform(-1.0, 1.0) + (0.0 if branch == 'tan' else math.pi / 2)
    if branch == 'cot':
        theta0 = math.pi / 2 * rng.choice([-1, 1]) + 2 * math.pi * rng.integers(-1, 2)
    hitches = [rng.choice([-1, 1]) * math.pi / 2 if s else rng.uniform(-1.2, 1.2)
               for s in flags]
    return np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), theta0]
                    + list(theta0 + np.cumsum(hitches)))


def domain_points(rng, chart, count=50, spread=0.25):
    """Draw at least ``count`` random configurations inside ``chart`` near its base point."""
    points = []
    while sum(len(p) for p in points) < count:
        z = chart.base + rng.uniform(-spread, spread, size=(4 * count, chart.dimension))
        points.append(z[chart.contains(z)])
    return np.concatenate(points)[:count]


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_push_forward_identities(case):
    """Dφ·τ1 = ν κ1(φ) and Dφ·τ2 = η κ1(φ) + μ κ2(φ) (ieee-trailer-as-kumpera)."""
    branch, flags = case
    rng = np.random.default_rng(zlib.crc32(case_id(case).encode()))
    pattern = Pattern(branch, tuple(flags))
    chart = Chart(base_point(rng, branch, flags))
    assert chart.pattern == pattern
    z = domain_points(rng, chart)
    x = chart.phi(z)
    jac = chart.jacobian(z)
    tau1, tau2 = vector_fields(z)
    nu, eta, mu = chart.feedback(z)
    kappa1, kappa2 = chart.kappa(x)
    lhs1 = np.einsum('mij,mj->mi', jac, tau1)
    lhs2 = np.einsum('mij,mj->mi', jac, tau2)
    rhs1 = nu[:, None] * kappa1
    rhs2 = eta[:, None] * kappa1 + mu[:, None] * kappa2
    scale1 = np.abs(lhs1).max(axis=1, keepdims=True) + np.abs(rhs1).max(axis=1, keepdims=True)
    scale2 = np.abs(lhs2).max(axis=1, keepdims=True) + np.abs(rhs2).max(axis=1, keepdims=True)
    assert np.max(np.abs(lhs1 - rhs1) / scale1) <= 1e-9
    assert np.max(np.abs(lhs2 - rhs2) / scale2) <= 1e-9
    # ν_n and μ_n never vanish inside the chart.
    assert np.all(np.abs(nu) > 0) and np.all(np.abs(mu) > 0)


@pytest.mark.parametrize('n', range(0, 6))
def test_jacobian_matches_finite_differences(n):
    """The exact Jacobian agrees with central differences (step 1e-6)."""
    rng = np.random.default_rng(100 + n)
    for flags in itertools.product([False, True], repeat=n):
        chart = Chart(base_point(rng, 'tan', flags))
        z = domain_points(rng, chart, count=5, spread=0.1)
        jac = chart.jacobian(z)
        step = 1e-6
        for j in range(chart.dimension):
            e = np.zeros(chart.dimension)
            e[j] = step
            fd = (chart.phi(z + e, check=False) - chart.phi(z - e, check=False)) / (2 * step)
            scale = 1.0 + np.abs(jac[:, :, j])
            assert np.max(np.abs(fd - jac[:, :, j]) / scale) <= 1e-5


@pytest.mark.parametrize('case', CASES, ids=case_id)
def test_psi_inverts_phi(case):
    """ψ(φ(ζ)) = ζ (angles mod 2π) and φ(ψ(x)) = x to 1e-10 relative."""
    branch, flags = case
    rng = np.random.default_rng(7 + zlib.crc32(case_id(case).encode()))
    chart = Chart(base_point(rng, branch, flags))
    z = domain_points(rng, chart)
    x = chart.phi(z)
    back = chart.psi(x)
    angle_error = np.abs(np.angle(np.exp(1j * (back[:, 2:] - z[:, 2:]))))
    assert np.max(np.abs(back[:, :2] - z[:, :2])) <= 1e-10 * (1 + np.abs(z[:, :2]).max())
    assert np.max(angle_error) <= 1e-10
    # φ∘ψ = id at the KR images of another random sample of the domain.
    y = chart.phi(domain_points(rng, chart))
    zeta = chart.psi(y)
    again = chart.phi(zeta)
    assert np.max(np.abs(again - y) / (1 + np.abs(y))) <= 1e-10
    # ψ is defined on all of R^(n+3) and always lands inside the chart.
    assert np.all(chart.contains(chart.psi(rng.normal(scale=1.0, size=(50, chart.dimension)))))
    # One-point (float) path equals the batch path.
    assert np.allclose(chart.psi(y[0]), zeta[0], atol=1e-14, rtol=0)
    assert np.allclose(chart.phi(zeta[0]), again[0], atol=1e-14, rtol=1e-14)


@pytest.mark.parametrize('case', [c for c in CASES if len(c[1]) <= 4], ids=case_id)
def test_psi_feedback_is_psi_then_feedback_and_margins(case):
    """The fused pass equals ψ, then the feedback and the margins at ψ(x), to rounding."""
    branch, flags = case
    rng = np.random.default_rng(11 + zlib.crc32(case_id(case).encode()))
    chart = Chart(base_point(rng, branch, flags))
    x = chart.phi(domain_points(rng, chart, spread=0.4))
    x = np.concatenate([x, rng.normal(scale=2.0, size=(20, chart.dimension))])
    zeta, nu, eta, mu, margins = chart.psi_feedback(x)
    expected = chart.psi(x)
    assert np.max(np.abs(zeta - expected)) <= 1e-12 * (1 + np.abs(expected).max())
    assert np.max(np.abs(margins - chart.margins(expected))) <= 1e-12
    # The feedback where it is well conditioned (the sample of the domain; the random
    # KR points may land so near the boundary that rounding the hitch angles, which
    # the fused pass does not do, moves the feedback by more than 1e-10).
    inside = slice(0, x.shape[0] - 20)
    for got, want in zip((nu, eta, mu), chart.feedback(expected[inside], check=False)):
        assert np.all(np.abs(got[inside] - want) <= 1e-10 * (1 + np.abs(want)))
    assert chart.psi_feedback(x, margins=False)[4] is None
    overflowing = x[:2].copy()
    overflowing[:, 0] = np.inf  # ξ passes through ψ unchanged
    with pytest.raises(ConfigurationError, match='psi overflows'):
        chart.psi_feedback(overflowing)


@pytest.mark.parametrize('case', CASES[::3], ids=case_id)
def test_commands_at_one_configuration_equal_the_array_path(case):
    """Chart.commands_at (plain floats) = Chart.commands, values and errors."""
    branch, flags = case
    rng = np.random.default_rng(23 + zlib.crc32(case_id(case).encode()))
    chart = Chart(base_point(rng, branch, flags))
    inside = domain_points(rng, chart, count=20, spread=0.4)
    around = chart.base + rng.normal(scale=0.8, size=(40, chart.dimension))
    refused = 0
    for zeta in np.concatenate([inside, around]):
        u1, u2 = rng.normal(size=2)
        for check in (True, False):
            try:
                expected = tuple(float(v) for v in chart.commands(zeta, u1, u2, check=check))
            except ChartDomainError as exc:
                refused += 1
                with pytest.raises(ChartDomainError, match=re.escape(str(exc))):
                    chart.commands_at(zeta.tolist(), u1, u2, check=check)
                continue
            got = chart.commands_at(zeta.tolist(), u1, u2, check=check)
            assert all(isinstance(v, float) for v in got)
            np.testing.assert_allclose(got, expected, rtol=1e-14, atol=0.0)
    assert refused > 0 or not flags  # some of the wide draws leave the chart
    with pytest.raises(ConfigurationError, match='non-finite'):
        chart.commands_at([math.nan] * chart.dimension, 0.0, 1.0)
    with pytest.raises(ConfigurationError, match='must have'):
        chart.commands_at([0.0] * (chart.dimension + 1), 0.0, 1.0)


def paper_two_trailer(zeta):
    """Evaluate the explicit two-trailer chart (two-trailer-transformation)."""
    xi1, xi2, t0, t1, t2 = zeta
    a, b = t1 - t0, t2 - t1
    x5 = (math.cos(t0) ** 4 * math.cos(a) * math.cos(b)) / (
        3 * math.tan(t0) * math.tan(a) * math.sin(a) * math.cos(b)
        + (1 / math.cos(a) ** 2) * (math.sin(b) - math.sin(a) * math.cos(b)))
    return np.array([xi1, xi2, math.tan(t0), math.tan(a) / math.cos(t0) ** 3, x5])


@pytest.mark.parametrize('sign', [1, -1])
def test_two_trailer_singular_locus_matches_paper(sign):
    """On θ2 − θ1 = ±π/2 the general construction is the paper's explicit chart."""
    rng = np.random.default_rng(11 if sign > 0 else 12)
    for _ in range(50):
        t0, t1 = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2)
        base = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), t0, t0 + t1,
                         t0 + t1 + sign * math.pi / 2])
        chart = Chart(base)
        assert str(chart.pattern) == 'tan,R,S'
        for z in [base, base + rng.uniform(-0.05, 0.05, size=5)]:
            if not chart.contains(z):
                continue
            expected = paper_two_trailer(z)
            assert np.allclose(chart.phi(z), expected, rtol=1e-12, atol=1e-12)
    # κ is x1' = x5 u2, x2' = x5 x3 u2, x3' = x5 x4 u2, x4' = u2, x5' = u1.
    x = rng.normal(size=(20, 5))
    k1, k2 = Chart(base).kappa(x)
    x1, x2, x3, x4, x5 = x.T
    assert np.allclose(k1, np.tile([0, 0, 0, 0, 1.0], (20, 1)))
    assert np.allclose(k2, np.stack([x5, x5 * x3, x5 * x4, np.ones(20), np.zeros(20)], axis=1))


def trailer_field_graph(graph, n):
    """Build τ1^n, τ2^n as graph nodes over the atoms (components 0..n+2)."""
    tau1 = [graph.zero] * (n + 3)
    tau1[n + 2] = graph.one
    tau2 = [graph.zero] * (n + 3)
    product = graph.one
    for k in range(n, 0, -1):
        tau2[2 + k - 1] = graph.mul(graph.atom(f's{k}'), product)
        product = graph.mul(product, graph.atom(f'c{k}'))
    tau2[0] = graph.mul(product, graph.atom('C0'))
    tau2[1] = graph.mul(product, graph.atom('S0'))
    return tau1, tau2


def partial_theta(graph, n, k):
    on = {}
    if k == 0:
        on['S0'], on['C0'] = graph.atom('C0'), graph.neg(graph.atom('S0'))
    else:
        on[f's{k}'], on[f'c{k}'] = graph.atom(f'c{k}'), graph.neg(graph.atom(f's{k}'))
    if k + 1 <= n:
        on[f's{k + 1}'], on[f'c{k + 1}'] = graph.neg(graph.atom(f'c{k + 1}')), \
            graph.atom(f's{k + 1}')
    return Derivation(graph, on)


@pytest.mark.parametrize('n', range(0, 4))
def test_derived_flag_is_goursat(n):
    """Check dim D^(i) = i + 2 for i = 0..n + 1 at random points (exact symbolic brackets)."""
    graph = Graph()
    atoms = ['S0', 'C0'] + [f's{i}' for i in range(1, n + 1)] + [f'c{i}' for i in range(1, n + 1)]
    for a in atoms:
        graph.atom(a)
    partials = [None, None] + [partial_theta(graph, n, k) for k in range(n + 1)]

    def bracket(f, g):
        out = []
        for comp in range(n + 3):
            terms = []
            for j in range(2, n + 3):  # no component depends on ξ
                terms.append(graph.mul(f[j], partials[j](g[comp])))
                terms.append(graph.neg(graph.mul(g[j], partials[j](f[comp]))))
            out.append(graph.sum(terms))
        return out

    rng = np.random.default_rng(50 + n)
    theta = rng.uniform(-math.pi, math.pi, size=(10, n + 1))
    hitch = np.diff(theta, axis=1)
    values = ([np.sin(theta[:, 0]), np.cos(theta[:, 0])] + [np.sin(hitch[:, k]) for k in range(n)]
              + [np.cos(hitch[:, k]) for k in range(n)])

    def evaluate(fields):
        nodes = [c for f in fields for c in f]
        fn = compile_graph(graph, atoms, nodes).function
        out = [np.broadcast_to(np.asarray(v, float), (10,)) for v in fn(*values)]
        return np.stack(out, axis=1).reshape(10, len(fields), n + 3)

    frame = list(trailer_field_graph(graph, n))
    for i in range(0, n + 2):
        ranks = [np.linalg.matrix_rank(m, tol=1e-9) for m in evaluate(frame)]
        assert ranks == [i + 2] * 10
        if i == n + 1:
            break
        # D^(i+1) = D^(i) + [D^(i), D^(i)]: add the brackets of the frame, keep a frame.
        candidates = [bracket(f, g) for f, g in itertools.combinations(frame, 2)]
        values_all = evaluate(frame + candidates)
        ranks_all = [np.linalg.matrix_rank(m, tol=1e-9) for m in values_all]
        assert ranks_all == [i + 3] * 10
        for cand in candidates:
            trial = evaluate(frame + [cand])
            if all(np.linalg.matrix_rank(m, tol=1e-9) == i + 3 for m in trial):
                frame.append(cand)
                break
        else:  # pragma: no cover - would mean the rank grew by a combination only
            pytest.fail('no single bracket extends the frame')


@pytest.mark.parametrize('n', range(0, 5))
def test_universality_construction(n):
    """For a KR point y with a pattern there is a trailer point p with φ(p) = y."""
    rng = np.random.default_rng(300 + n)
    for flags in itertools.product([False, True], repeat=n):
        for _ in range(5):
            y = rng.normal(scale=1.0, size=n + 3)
            for i, flag in enumerate(flags):
                if flag:
                    y[i + 3] = 0.0
            p = universal_configuration(flags, y)
            assert Pattern.at(p) == Pattern('tan', tuple(flags))
            assert np.allclose(Chart(p).phi(p), y, rtol=1e-9, atol=1e-9)


def test_universality_rejects_nonzero_singular_coordinate():
    with pytest.raises(ConfigurationError, match=r'y_5 is singular and must be 0'):
        universal_configuration((False, True), [0, 0, 0, 0, 0.3])


def test_margins_are_signed_distances():
    chart = Chart([0, 0, 0, 0, math.pi / 2])
    # Regular joint 1: margin |cos(θ1 − θ0)|, negative on the other sheet.
    m = chart.margins([0, 0, 0, 0.5, 0.5 + math.pi / 2])
    assert m[1] == pytest.approx(math.cos(0.5))
    assert chart.margins([0, 0, 0, math.pi - 0.5, math.pi])[1] < 0
    assert m[0] == pytest.approx(1.0)
    with pytest.raises(ChartDomainError, match=r'joint 1 \(theta_1 - theta_0\)') as info:
        chart.phi([0, 0, 0, math.pi - 0.5, math.pi])
    assert info.value.joint == 1
    with pytest.raises(ChartDomainError, match=r'joint 0'):
        chart.phi([0, 0, math.pi / 2 + 0.1, math.pi / 2 + 0.1, math.pi])
    assert chart.min_margin(chart.base).margin > 0


def test_bad_inputs_raise_documented_errors():
    with pytest.raises(ConfigurationError, match='at least 3 entries'):
        Chart([0.0, 1.0])
    with pytest.raises(ConfigurationError, match='non-finite'):
        Chart([0.0, math.nan, 0.0])
    with pytest.raises(ConfigurationError, match='one-dimensional'):
        Chart(np.zeros((2, 3)))
    with pytest.raises(PatternError, match="pattern 'tan,R' has 1 joints, expected 2"):
        Chart([0, 0, 0, 0, 0], pattern='tan,R')
    with pytest.raises(PatternError, match="branch must be 'tan' or 'cot'"):
        Pattern('sin', ())
    with pytest.raises(PatternError, match="joint 2 must be 'R' or 'S'"):
        Pattern.parse('tan,R,X')
    with pytest.raises(ChartDomainError, match='base point lies on the boundary'):
        Chart([0, 0, 0, math.pi / 2, math.pi / 2], pattern='tan,R,R')
    with pytest.raises(ChartDomainError, match='base point lies on the boundary'):
        Chart([0, 0, math.pi / 2, math.pi / 2, math.pi / 2], pattern='tan,R,R')
    chart = Chart([0, 0, 0, 0, 0])
    with pytest.raises(ConfigurationError, match='must have 5 entries'):
        chart.phi([0, 0, 0, 0])
    with pytest.raises(ConfigurationError, match='non-finite'):
        chart.phi([0, 0, 0, math.inf, 0])
    with pytest.raises(ConfigurationError, match='non-finite'):
        chart.psi([0, 0, math.nan, 0, 0])
    with pytest.raises(ConfigurationError, match='number of trailers must be >= 0'):
        from trailer_planner_ros.core import validate_configuration
        validate_configuration([0, 0, 0], trailers=-1)


def test_chart_functions_are_cached():
    pattern = Pattern('tan', (False, True, False))
    assert chart_functions(pattern) is chart_functions(Pattern.parse('tan,R,S,R'))


def _live_peak(lines):
    """Most intermediates v<id> bound at once in straight-line code with dels."""
    live, peak = set(), 0
    for line in lines:
        text = line.strip()
        if text.startswith('del '):
            live -= set(text[4:].split(', '))
        elif re.match(r'v[0-9]+ = ', text):
            live.add(text.split(' = ')[0])
        peak = max(peak, len(live))
    return peak


@pytest.mark.parametrize('n', [1, 3, 5])
def test_released_intermediates_give_the_same_values_and_a_small_working_set(n):
    # φ and the feedback of an all-singular chart, emitted with and without the dels.
    from trailer_planner_ros.core.chart import _atom_names, _chart_graph
    graph, outputs, _ = _chart_graph(Pattern('tan', (True,) * n))
    kept_source, _ = graph_source(graph, _atom_names(n), outputs, 'f', release=False)
    released_source, _ = graph_source(graph, _atom_names(n), outputs, 'f')
    plain, released = compile_source(kept_source, 'f'), compile_source(released_source, 'f')
    body, released_lines = kept_source.splitlines(), released_source.splitlines()
    rng = np.random.default_rng(n)
    angles = rng.uniform(-1.2, 1.2, size=(n + 1, 64))
    atoms = [np.sin(angles[0]), np.cos(angles[0])] + [np.sin(a) for a in angles[1:]] \
        + [np.cos(a) for a in angles[1:]]
    for want, got in zip(plain(*atoms), released(*atoms)):
        assert np.array_equal(np.asarray(want), np.asarray(got))
    # Every intermediate is released once, after its last use; far fewer stay bound
    # (the outputs stay to the end, so the share falls with n).
    deleted = [name for line in released_lines if line.strip().startswith('del ')
               for name in line.strip()[4:].split(', ')]
    assert len(deleted) == len(set(deleted))
    assert _live_peak(released_lines) < _live_peak(body) / (4 if n >= 3 else 2)
