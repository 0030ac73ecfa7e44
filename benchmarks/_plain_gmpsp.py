"""Reference for the benchmarks: a minimal plain G-MPSP fixed-point iteration, unglobalised.

This is the update of :mod:`softlanding.gmpsp.solver` (report eq. 1.49, derived in its module
docstring) applied with full steps and no merit function, trust region, watchdog or
regularisation, and also without what the solver had before issue 12 made it robust (Jacobi
scaling of ``A_lambda``, the rank test and its statuses, the error and cost histories,
relaxation): the least an iteration can do, so the measured ratio is an upper bound on the
price of robustness. It exists only so that
``bench_lunar.py`` can measure, in the same run, what the globalisation costs on a problem
that converges with plain steps. It uses the library's own building blocks
(:func:`softlanding.gmpsp.solver.rollout`, :func:`softlanding.gmpsp.solver.sensitivities`), so
the two solves differ only in the iteration around them. Not part of the package: use
:func:`softlanding.gmpsp.solve`.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

from softlanding.core import smalllinalg
from softlanding.gmpsp.solver import Problem, rollout, sensitivities


def make_plain_solve(
    problem: Problem, max_iterations: int = 20, control_rtol: float = 1e-5,
    control_atol: float = 1e-10,
) -> Callable[..., tuple[jax.Array, jax.Array, jax.Array, jax.Array]]:  # fmt: skip
    """Pure ``solve(t, x0, u_guess, y_target, R_diag, params, tol) -> (u, xs, converged,
    iterations)`` for diagonal weights ``R_diag`` (N, m) and at most 12 outputs; the same
    convergence test as the library (terminal tolerances and a negligible update)."""

    def solve_fn(t, x0, u0, y_target, R, params, tol):
        dt = jnp.diff(t)
        Rinv = 1.0 / R

        def evaluate(u):
            xs = rollout(problem, t, x0, u, params)
            return xs, problem.output(xs[-1], params) - y_target

        def body(c):
            it, u, xs, e, _ = c
            Bs = sensitivities(problem, t, xs, u, params)  # (N, p, m)
            RiBt = Rinv[:, :, None] * jnp.swapaxes(Bs, 1, 2)
            A = jnp.einsum("kpi,kiq,k->pq", Bs, RiBt, dt)
            b = jnp.einsum("kpi,ki,k->p", Bs, u, dt)
            lam = smalllinalg.cholesky_solve(smalllinalg.cholesky(0.5 * (A + A.T)), e - b)
            u_n = -jnp.einsum("kip,p->ki", RiBt, lam)
            small = jnp.max(jnp.abs(u_n - u)) <= control_rtol * jnp.max(jnp.abs(u_n)) + control_atol
            xs_n, e_n = evaluate(u_n)
            done = small & jnp.all(jnp.abs(e_n) <= tol)
            return it + 1, u_n, xs_n, e_n, done

        def cond(c):
            return (c[0] < max_iterations) & ~c[4] & jnp.all(jnp.isfinite(c[1]))

        xs0, e0 = evaluate(u0)
        it, u, xs, _, done = jax.lax.while_loop(
            cond, body, (jnp.int32(0), u0, xs0, e0, jnp.bool_(False))
        )
        return u, xs, done, it

    return solve_fn
