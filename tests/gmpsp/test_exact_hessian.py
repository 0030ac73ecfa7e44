"""The exact-Hessian (second-order) G-MPSP step: the trust-region subproblem, statuses,
jit/vmap, full control weights and option checks (the classic suite is in
test_classic_problems.py)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from softlanding.gmpsp import Options, Problem, Status, make_solve, solve
from softlanding.gmpsp.problems import PROBLEMS
from softlanding.gmpsp.solver import _trust_region_subproblem

EXACT = Options(max_iterations=50, hessian="exact")


def _model(lam, a, w):
    return float(a @ w + 0.5 * np.sum(lam * w**2))


@pytest.mark.parametrize("seed", range(12))
def test_trust_region_subproblem_is_the_global_minimiser(seed):
    """Against the optimality conditions of the subproblem (Moré & Sorensen 1983): there is
    a shift s >= 0 with (lam + s) w = -a, lam + s >= 0 and s (radius - |w|) = 0, and no
    sampled point of the ball has a lower model value."""
    rng = np.random.default_rng(seed)
    n = 8
    lam = np.sort(rng.normal(size=n) * 3.0 + (2.0 if seed % 3 == 0 else 0.0))
    a = rng.normal(size=n)
    if seed % 4 == 1:  # the hard case: no gradient along the lowest eigenvector
        lam[0] = -abs(lam[0]) - 1.0
        a[0] = 0.0
    if seed % 4 == 3:  # near the hard case: a tiny gradient along the lowest eigenvector
        lam[0] = -abs(lam[0]) - 1.0
        a[0] = 1e-13 * (-1.0) ** seed
    radius = float(rng.uniform(0.05, 3.0))
    w, newton = _trust_region_subproblem(jnp.asarray(lam), jnp.asarray(a), jnp.asarray(radius))
    w = np.asarray(w)
    nw = np.linalg.norm(w)
    assert nw <= radius * (1 + 1e-9)
    if bool(newton):
        assert lam[0] > 0
        np.testing.assert_allclose(lam * w, -a, atol=1e-10)
    else:
        assert nw == pytest.approx(radius, rel=1e-8)
        if abs(a[0]) > 0 and seed % 4 == 3:  # the long step goes against the gradient
            assert w[0] * a[0] <= 0.0
        nz = np.abs(w) > 1e-8
        shifts = -(a[nz] + lam[nz] * w[nz]) / w[nz]
        s = np.median(shifts)
        assert s >= -1e-8
        assert np.all(lam + s >= -1e-7)
        np.testing.assert_allclose((lam + s) * w, -a, atol=1e-6)
    best = _model(lam, a, w)
    pts = rng.normal(size=(4000, n))
    pts *= (radius * rng.uniform(0, 1, size=(4000, 1)) ** (1 / n)) / np.linalg.norm(
        pts, axis=1, keepdims=True
    )
    assert min(_model(lam, a, p) for p in pts) >= best - 1e-9


def _pend(t, x, u, p):
    return jnp.array([x[1], -p[0] * jnp.sin(x[0]) - p[1] * x[1] + u[0]])


def _ident(x, p):
    return x


PEND = Problem(_pend, _ident)
PEND_P = jnp.array([9.81, 0.1])
T = np.linspace(0.0, 2.0, 41)


def test_exact_statuses_singular_nonfinite_and_max_iterations():
    def clock(t, x, u, p):  # the third output is a clock no control moves
        return jnp.array([x[1], u[0], 1.0])

    res = solve(
        Problem(clock, _ident), np.linspace(0, 1, 11), [0, 0, 0], np.zeros((10, 1)),
        [1.0, 0.0, 1.0], 1.0, None, 1e-9, EXACT,
    )  # fmt: skip
    assert res.status == Status.SINGULAR

    def sqrt_dyn(t, x, u, p):  # NaN for x < 1
        return jnp.array([jnp.sqrt(x[0] - 1.0) + u[0]])

    res = solve(
        Problem(sqrt_dyn, _ident), np.linspace(0, 1, 11), [0.0], np.zeros((10, 1)), [2.0],
        1.0, None, 1e-9, EXACT,
    )  # fmt: skip
    assert res.status == Status.NONFINITE and not res.converged

    res = solve(
        PEND, T, [0, 0], np.zeros((40, 1)), [np.pi, 0], 1.0, PEND_P, 1e-9,
        Options(max_iterations=3, hessian="exact"),
    )  # fmt: skip
    assert res.status == Status.MAX_ITERATIONS and int(res.iterations) == 3
    assert np.max(np.abs(np.asarray(res.error))) > 1e-9


def test_exact_solve_under_vmap_equals_single_solves():
    fn = jax.jit(jax.vmap(make_solve(PEND, EXACT), in_axes=(None, 0, None, None, None, None, None)))
    x0 = np.array([[0.0, 0.0], [0.3, 0.0], [0.0, -0.5]])
    args = (jnp.zeros((40, 1)), jnp.array([np.pi, 0.0]), jnp.ones((40, 1)), PEND_P)
    out = fn(jnp.asarray(T), jnp.asarray(x0), *args, jnp.full(2, 1e-9))
    for i, x in enumerate(x0):
        one = solve(PEND, T, x, np.zeros((40, 1)), [np.pi, 0.0], 1.0, PEND_P, 1e-9, EXACT)
        assert one.converged
        assert int(out.status[i]) == int(one.status)
        # batched QR/eigendecompositions round differently from single ones, which may move a
        # borderline trust-region decision by one iteration; the solution is the same
        assert abs(int(out.iterations[i]) - int(one.iterations)) <= 3
        assert float(out.cost[i]) == pytest.approx(float(one.cost), rel=1e-9)


def test_a_full_weight_gives_the_diagonal_weight_solution():
    """The (N, m, m) path (block Cholesky metric) against the elementwise (N, m) path."""
    spec = PROBLEMS["unicycle"]
    R = np.asarray(spec.R)
    full = np.broadcast_to(np.diag(R), (spec.steps, 2, 2)).copy()
    kw = dict(params=jnp.asarray(spec.params), tol=spec.tol, options=EXACT)
    args = (spec.problem, spec.grid(), np.asarray(spec.x0), spec.u_guess(), spec.y_target)
    diag = solve(*args, R, **kw)
    dense = solve(*args, full, **kw)
    assert diag.converged and dense.converged
    assert float(dense.cost) == pytest.approx(float(diag.cost), rel=1e-9)


def test_a_nondiagonal_weight_is_optimal_for_its_own_cost():
    """A coupled weight R = [[2, 0.5], [0.5, 1]] on the unicycle: the solution is a KKT point
    of sum u^T R u dt (the coupling enters the metric and the cost)."""
    from softlanding.gmpsp import sensitivities

    spec = PROBLEMS["unicycle"]
    Rm = np.array([[2.0, 0.5], [0.5, 1.0]])
    res = solve(
        spec.problem, spec.grid(), np.asarray(spec.x0), spec.u_guess(), spec.y_target, Rm,
        jnp.asarray(spec.params), spec.tol, EXACT,
    )  # fmt: skip
    assert res.converged, res.status_name
    t = spec.grid()
    dt = np.diff(t)
    Bs = np.asarray(sensitivities(spec.problem, t, res.x, res.u, jnp.asarray(spec.params)))
    g = (np.asarray(res.u) @ Rm * dt[:, None]).ravel()
    C = (Bs * dt[:, None, None]).transpose(1, 0, 2).reshape(4, -1)
    lam, *_ = np.linalg.lstsq(C.T, -g, rcond=None)
    assert np.linalg.norm(g + C.T @ lam) / np.linalg.norm(g) < 1e-6


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"hessian": "newton"}, "hessian must be one of gauss, exact"),
        ({"hessian": "exact", "relaxation": 0.5}, "relaxation must be 1"),
        ({"second_order_corrections": -1}, "second_order_corrections"),
        ({"second_order_corrections": 1.5}, "second_order_corrections"),
    ],
)
def test_bad_exact_options_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Options(**kwargs)


def test_exact_needs_more_controls_than_outputs():
    with pytest.raises(ValueError, match="more controls than terminal outputs"):
        solve(PEND, np.linspace(0, 1, 2), [0, 0], np.zeros((1, 1)), [1, 0], 1.0, PEND_P,
              1e-6, EXACT)  # fmt: skip


def test_the_lunar_descent_gives_the_plain_solution_with_the_exact_hessian():
    """On the report's lunar problem (mildly nonlinear, 300 controls) the second-order step
    reaches the plain step's optimum in as many iterations."""
    from softlanding.lunar.guidance import PROBLEM, control_weight_diag, target_output
    from softlanding.lunar.model import make_params

    x0 = np.array([0.0, 0.0, 200.0, 5.0, -5.0, 5.0, 523.5])
    site = np.array([100.0, 20.0, 0.0])
    params = make_params(315.0, "central")
    t = np.linspace(0.0, 54.0, 101)
    R = np.asarray(control_weight_diag(t, t[-1], True))
    args = (PROBLEM, t, x0, np.tile([0.0, 0.0, 1e-6], (100, 1)), target_output(site, 2.0), R,
            params, 1e-6)  # fmt: skip
    plain = solve(*args, Options(max_iterations=20))
    exact = solve(*args, Options(max_iterations=20, hessian="exact"))
    assert plain.converged and exact.converged
    assert int(exact.iterations) == int(plain.iterations)
    assert float(exact.cost) == pytest.approx(float(plain.cost), rel=1e-9)


def test_output_hessian_equals_autodiff_through_the_rollout():
    """The second-order adjoint (per-step Hessians assembled with the state sensitivities)
    against jax.hessian of the whole rollout: two RK4 substeps, a nonlinear output, a
    time-varying grid, random controls and weights; and the lunar (batch-last) problem."""
    from softlanding.gmpsp import output_hessian, rollout
    from softlanding.lunar.guidance import PROBLEM as LUNAR
    from softlanding.lunar.model import make_params

    def out(x, p):
        return jnp.array([jnp.sin(x[0]) * x[1], x[0] ** 2, jnp.cos(x[1])])

    rng = np.random.default_rng(7)
    prob = Problem(_pend, out, substeps=2)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.02, 0.08, 25)])
    cases = [
        (prob, t, np.array([0.3, -0.2]), rng.normal(size=(25, 1)), PEND_P, rng.normal(size=3)),
        (LUNAR, np.linspace(0.0, 20.0, 11), np.array([0, 0, 200.0, 5, -5, 5, 523.5]),
         rng.normal(size=(10, 3)) + [0, 0, 1.6], make_params(315.0, "central"),
         rng.normal(size=6)),
    ]  # fmt: skip
    for problem, tt, x0, u, params, w in cases:
        tt, x0, u = jnp.asarray(tt), jnp.asarray(x0), jnp.asarray(u)
        N, m = u.shape

        def phi(uf, problem=problem, tt=tt, x0=x0, params=params, w=w, N=N, m=m):
            xs = rollout(problem, tt, x0, uf.reshape(N, m), params)
            return jnp.dot(w, problem.output(xs[-1], params))

        ref = np.asarray(jax.hessian(phi)(u.reshape(-1)))
        xs = rollout(problem, tt, x0, u, params)
        got = np.asarray(output_hessian(problem, tt, xs, u, params, jnp.asarray(w)))
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.max(np.abs(ref)))
