"""The classic-problem suite (softlanding.gmpsp.problems): G-MPSP from a naive guess against
IPOPT on the same discrete problem (same RK4 transcription, CasADi multiple shooting)."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from softlanding.gmpsp import Options, Status, sensitivities
from softlanding.gmpsp.problems import PROBLEMS

# IPOPT's initial control per problem (None: the same naive guess; the unicycle's zero guess
# is a stationary point of the terminal error that IPOPT does not leave, so IPOPT starts from
# a small constant control)
IPOPT_GUESS = {name: None for name in PROBLEMS} | {"unicycle": (0.1, 0.1)}
# problems the plain (cost-Hessian, "gauss") G-MPSP step solves within 50 iterations
SOLVED = {name: IPOPT_GUESS[name] for name in ("pendulum", "zermelo", "orbit", "unicycle")}
# not within 50 iterations with the plain step; the exact Hessian solves them
NOT_YET = ("cartpole", "arm", "dubins")
EXACT = Options(max_iterations=50, hessian="exact")


def _ipopt_cost(name: str, guess) -> float:
    casadi_ocp = pytest.importorskip("softlanding.baselines.casadi_ocp")
    pytest.importorskip("casadi")
    spec = PROBLEMS[name]
    u0 = None if guess is None else np.tile(np.asarray(guess, dtype=float), (spec.steps, 1))
    res = casadi_ocp.IpoptOCP(spec).solve(u_guess=u0)
    assert res.success, res.status
    return res.cost


def test_the_suite_has_six_cited_problems_with_naive_guesses():
    assert len(PROBLEMS) >= 6
    for spec in PROBLEMS.values():
        assert spec.source and spec.note
        assert len(set(spec.guess)) == 1  # zero or constant control
        assert spec.u_guess().shape == (spec.steps, spec.m)


@pytest.mark.parametrize("name", sorted(SOLVED))
def test_gmpsp_converges_to_the_ipopt_cost(name):
    spec = PROBLEMS[name]
    res = spec.solve(Options(max_iterations=50))
    assert res.converged, res.status_name
    assert int(res.iterations) <= 50
    assert np.all(np.abs(np.asarray(res.error)) <= spec.tol)
    ref = _ipopt_cost(name, SOLVED[name])
    assert abs(float(res.cost) - ref) <= 1e-6 * abs(ref), (float(res.cost), ref)


def test_the_unicycle_at_rest_is_perturbed_not_singular():
    """Zero guess: the vehicle at rest cannot move sideways to first order (A_lambda has
    rank 3 of 4); the solver perturbs once and goes on."""
    spec = PROBLEMS["unicycle"]
    res = spec.solve(Options(max_iterations=2))
    assert res.status == Status.MAX_ITERATIONS
    assert int(res.iterations) == 2
    assert np.max(np.abs(np.asarray(res.u))) > 0.0


@pytest.fixture(scope="module")
def exact_results():
    return {name: spec.solve(EXACT) for name, spec in PROBLEMS.items()}


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_the_exact_hessian_solves_every_problem_to_the_ipopt_cost(name, exact_results):
    """Issue 12's target: every problem of the suite from its naive guess in at most 50
    iterations, to IPOPT's cost on the same discretisation within 1e-6 relative."""
    spec, res = PROBLEMS[name], exact_results[name]
    assert res.converged, res.status_name
    assert 1 <= int(res.iterations) <= 50
    assert np.all(np.abs(np.asarray(res.error)) <= spec.tol)
    ref = _ipopt_cost(name, IPOPT_GUESS[name])
    assert abs(float(res.cost) - ref) <= 1e-6 * abs(ref), (float(res.cost), ref)


@pytest.mark.parametrize("name", NOT_YET)
def test_the_exact_solution_is_a_kkt_point(name, exact_results):
    """Independent of IPOPT: at the returned controls the cost gradient lies in the span of
    the terminal constraint's gradients (R u_k + Bs_k^T lambda = 0 for one lambda), and the
    history's cost is the reported one."""
    spec, res = PROBLEMS[name], exact_results[name]
    t = spec.grid()
    Bs = np.asarray(sensitivities(spec.problem, t, res.x, res.u, jnp.asarray(spec.params)))
    dt = np.diff(t)
    R = np.asarray(spec.R)
    # gradient of J / 2 and of the output in the plain control coordinates
    g = (R[None, :] * np.asarray(res.u) * dt[:, None]).ravel()
    C = (Bs * dt[:, None, None]).transpose(1, 0, 2).reshape(len(spec.y_target), -1)
    lam, *_ = np.linalg.lstsq(C.T, -g, rcond=None)
    residual = np.linalg.norm(g + C.T @ lam) / np.linalg.norm(g)
    assert residual < 1e-6, residual
    it = int(res.iterations)
    assert float(res.history_cost[it]) == pytest.approx(float(res.cost), rel=1e-12)


@pytest.mark.parametrize("name", NOT_YET)
def test_an_unfinished_solve_is_never_reported_converged(name):
    spec = PROBLEMS[name]
    res = spec.solve(Options(max_iterations=50))
    if res.converged:  # then it must be a solution
        assert np.all(np.abs(np.asarray(res.error)) <= spec.tol)
    else:
        assert res.status in (Status.MAX_ITERATIONS, Status.NO_PROGRESS)


def test_no_progress_is_its_own_status():
    """Without the watchdog and with one trial per iteration, the pendulum's first (plain)
    G-MPSP step fails the trust-region test: the solve stops with NO_PROGRESS."""
    spec = PROBLEMS["pendulum"]
    res = spec.solve(Options(max_iterations=50, watchdog=0, max_trials=1))
    assert res.status == Status.NO_PROGRESS and res.status_name == "no_progress"
    assert not res.converged


def test_the_second_order_corrections_do_the_work_on_the_cart_pole(exact_results):
    """Without them the penalty merit rejects or shortens the tangential steps along the
    curved constraint (the Maratos effect): 50 iterations do not reach the solution."""
    res = PROBLEMS["cartpole"].solve(
        Options(max_iterations=50, hessian="exact", second_order_corrections=0)
    )
    assert not res.converged and res.status == Status.MAX_ITERATIONS
    assert exact_results["cartpole"].converged
