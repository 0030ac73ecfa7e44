r"""Constrained G-MPSP: control bounds, fuel objective and free final time (jit-compiled).

Vehicle-agnostic, like :mod:`softlanding.gmpsp.solver`, whose building blocks it reuses
(:class:`~softlanding.gmpsp.solver.Problem`, :func:`~softlanding.gmpsp.solver.rollout`,
:func:`~softlanding.gmpsp.solver.sensitivities`). A user supplies, besides the dynamics and the
terminal output of the unconstrained problem,

* control-magnitude bounds ``lo(t, x, params) <= |u| <= hi(t, x, params)`` at each interval
  (``lo > 0`` is the non-convex annulus of an engine that cannot throttle to zero; the bounds
  may depend on the state, e.g. ``T_min / m`` and ``T_max / m`` for a thrust acceleration);
* optionally a pointing cone ``a . u >= |u| cos(theta_max)`` about a fixed unit axis ``a``;
* optionally state path constraints ``c(t, x, params) >= 0`` (one vector per node), enforced
  at every interior node, their largest violation over the nodes reported (see "Path
  constraints" below).

Problem (discrete, ``N`` intervals, control held on each)::

    min_u  J = sum_k l(u_k) dt_k
    s.t.   x_{k+1} = F_k(x_k, u_k),  x_0 given,  h(x_N) = y*,  u_k in U_k

with ``l(u) = |u|`` (**fuel**: for a thrust acceleration ``u = T/m`` and ``m' = -|T|/c``,
``ln m_N = ln m_0 - (1/c) sum |u_k| dt_k``, so minimising ``J`` maximises the landed mass
exactly, and ``int |T| dt = c (m_0 - m_N)``) or ``l(u) = r_k |u|^2`` (**energy**, the report's
eq. 3.9 surrogate, with a scalar weight ``r_k`` per interval).

Derivation: the static-programming update with a set constraint
-----------------------------------------------------------------
As in :mod:`softlanding.gmpsp.solver`, linearise the terminal output about the current iterate
``u^p`` (rollout ``x^p``): ``h(x_N) - y* ~ e + sum_k Bs_k (u_k - u^p_k) dt_k`` with the exact
discrete sensitivities ``Bs_k`` (discrete eqs. 1.36-1.39 of the report). The G-MPSP update
minimises the cost of the *new* control subject to the linearised terminal constraint; here
``u_k`` must also lie in ``U_k`` (bounds evaluated on ``x^p``)::

    min_u sum_k l(u_k) dt_k   s.t.  e + sum_k Bs_k (u_k - u^p_k) dt_k = 0,  u_k in U_k.   (P)

(P) separates over the nodes once the ``p`` terminal equations are dualised (Lagrangian
relaxation; Bertsekas, *Nonlinear Programming*, 3rd ed., §6.1). With ``lambda`` (p,) and
``p_k = Bs_k^T lambda`` the dual function is

    g(lambda) = lambda^T e + sum_k dt_k min_{u in U_k} [ l(u) + p_k^T (u - u^p_k) ],

concave whatever ``U_k`` is. Its pointwise minimiser has a closed form for the annulus-cone
set (Pontryagin's primer-vector structure, Lawden 1963; Açıkmeşe & Ploen 2007, §III): with
``q = -p_k`` the thrust points along the unit vector ``d`` in the cone closest to ``q``::

    d = q / |q|                                      if a.q >= |q| cos(theta)
    d = cos(theta) a + sin(theta) q_t / |q_t|        otherwise (q_t = q - (a.q) a)
    s = q . d   (the projected primer magnitude)

and its magnitude minimises ``l(rho) - s rho`` over ``[lo, hi]``. For the fuel objective that
is bang-bang, ``rho = hi`` when ``s > 1`` and ``lo`` when ``s < 1`` (max-min-max for a
soft landing: Meditch 1964; Açıkmeşe & Ploen 2007). The dual is then piecewise linear and
Newton's method stalls, so the objective is smoothed to
``l_kappa(u) = |u| + kappa |u|^2 / (2 u_ref)`` (``u_ref`` = largest ``hi``), for which
``rho = clip(u_ref (s - 1) / kappa, lo, hi)`` is continuous in ``lambda``, and ``kappa`` is
driven from ``kappa_0`` to ``kappa_final`` over the outer iterations (a homotopy from a
near-energy to the fuel problem, as in Bertrand & Epenoy 2002, "New smoothing techniques for
solving bang-bang optimal control problems", Optim. Control Appl. Meth. 23): multiplied by
``kappa_factor`` (0.01: levels 1, 1e-2, 1e-4) per outer iteration, and by the slower
``kappa_factor_path`` (0.1) once path rows are in the dual (phase 2 below), where changing the
smoothing and the active set at once cost about twice the dual Newton steps in
``benchmarks/profile_descent.py``. The smoothing
adds at most ``kappa_final / 2`` of relative fuel (``|u| <= u_ref``), 5e-5 by default. For
the energy objective ``rho = clip(s / (2 r_k), lo, hi)``; without bounds and cone this is the
unconstrained update ``u_k = -R_k^{-1} Bs_k^T lambda`` up to the factor 2 in ``lambda``.

``grad g(lambda) = e + sum_k Bs_k (u_k(lambda) - u^p_k) dt_k`` is the linearised terminal
error of the minimiser, and its Jacobian ``H = sum_k Bs_k (du_k/dp_k) Bs_k^T dt_k`` is
negative semi-definite (``u_k(p)`` is the gradient of the concave ``min_u [l + p.u]``). The
``p x p`` dual is maximised by damped Newton steps ``(-H + delta D) dlambda = grad g`` (``D``
the diagonal of ``-H``, ``delta`` grows when a step fails), with a backtracking line search on
``g`` (Armijo, with an allowance of ``1e-13 |g|`` for rounding: without it, sound Newton
steps near the optimum were rejected on noise and the dual stalled at its cap); ``-H`` is
assembled as ``sum_k dt_k Bs_k J_k Bs_k^T`` with the pointwise Jacobians ``J_k = du_k/dq_k``
from forward-mode autodiff (``m`` directions per node). This is the "small dense QP" of the
issue: a ``p x p`` system per Newton step whatever ``N``. The dual solution gives the primal
minimiser of (P) when the dual optimum is attained; when (P) is infeasible ``g`` is unbounded
above. Weak duality gives a certificate: every plan of the set costs at most
``U = sum_k dt_k max_{u in U_k} l(u)`` (``hi + kappa hi^2 / (2 u_ref)`` per unit time for
fuel, ``r_k hi^2`` for energy), so ``g(lambda) <= U`` whenever (P) is feasible, and a dual
value above ``U`` proves it infeasible and ends the dual at once (otherwise it would run to its
iteration cap).

Outer loop: the update is repeated from the rollout of the new control (bounds, ``Bs`` and
``e`` re-evaluated), warm-starting ``lambda``, as in the unconstrained solver. The solve is
*converged* when ``kappa`` has reached ``kappa_final``, every ``|e_j| <= tol_j``, and the
last update changed the control by at most ``control_rtol max|u| + control_atol``. It is
*infeasible* when the linearised problem (P) was infeasible at two consecutive outer
iterations (the first linearisation is about a guess, so one failure is not enough).

Path constraints
----------------
``c(t, x, params) >= 0`` is enforced at the interior nodes ``1 .. N-1`` by adding its
linearisation to (P): for a row ``i`` (component ``j`` at node ``n``),
``c_i + sum_{k<n} G_ik (u_k - u^p_k) dt_k >= 0`` with ``G_ik = (dc_j/dx_n) (dx_n/du_k) / dt_k``
from the same backward recursion as ``Bs`` (the row's gradient is injected when the recursion
reaches node ``n``; :func:`_stacked_sensitivities`). Dualising it with ``mu_i >= 0`` only
changes the primer: ``p_k = Bs_k^T lambda - sum_i G_ik^T mu_i``, so the pointwise minimiser
and the whole dual machinery are unchanged, with the stacked rows ``[Bs; -G]``, the stacked
error ``[e; -c]`` and the multiplier ``nu = (lambda, mu)``. The dual is maximised over
``mu >= 0`` by projected Newton steps (Bertsekas 1982, "Projected Newton methods for
optimization problems with simple constraints", SIAM J. Control Optim. 20(2)): a row at its
bound whose gradient points outwards is held there, the others take the damped Newton step,
and every trial point is projected. Convergence is measured by the projected gradient
``P(nu + grad g) - nu``, so a slack row must end with ``mu = 0`` and an active one with its
linearised constraint met to ``path_tol``.

Shapes are static under ``jit``, so the rows form a *working set* of ``COptions.path_rows``
rows (default 48), re-chosen at every outer iteration from the current rollout: rows that
carry a multiplier first, then the violated rows, most violated first (relative to
``path_tol``). The outer loop runs in two phases: the plain ``p x p`` dual while every
iterate keeps every path constraint (inactive path constraints then cost one evaluation per
outer iteration), and the dual with the working set from the first iterate that breaks one
(or touches it) to the end. (A ``lax.cond`` choosing the dual per iteration cost about 1 ms
per solve on XLA CPU even when never taken; two loops in sequence cost nothing.) A ``p + R``
dual costs ``O(N m (p + R)^2)`` per Newton step, about ten times the plain one at
``R = 48``. A constraint that is active at more than ``path_rows`` nodes
cannot be held by the working set: the solve then ends ``MAX_ITERATIONS`` (not a solution),
and a larger ``path_rows`` is needed. The terminal node is not in the working set (the
terminal output fixes its state in the problems this is for; its value is still reported in
``path_violation``). ``path_rows = 0`` switches enforcement off: the constraints are then only
evaluated and reported. A solve is converged only when every interior node satisfies every
path constraint to ``path_tol`` on the final rollout.

Free final time
---------------
:func:`make_free_time_solve` treats ``t_f`` by time scaling (the grid is
``t_0 + tau t_f``, ``tau`` uniform on [0, 1]) and a search on ``t_f``: fuel is unimodal in
``t_f`` on the feasible flight times (Blackmore, Açıkmeşe & Scharf 2010, §IV), but infeasible
times have no fuel and a golden section that counts them as infinite breaks when the feasible
window is narrow. The search therefore evaluates ``scan`` flight times per round (``lax.map``),
geometrically spaced over the bracket (a derived bracket, e.g. Açıkmeşe & Ploen 2007 eq. (55),
spans two decades while the optimum sits near its short end), keeps the best *converged* one
and the window of converged scan points, then refines on ``scan`` equally spaced points strictly
between the neighbours of the best point (the ends are already solved), ``refinements`` times
(default 3; each round after the first shrinks the bracket by ``2 / (scan + 1)``, 0.2 for 9
points, to about 0.06 s on the cases here; infeasible points lose, converged ones compete).
With no converged point the result is ``INFEASIBLE``. Everything is one jitted function.

Status: :class:`CStatus` ``CONVERGED`` (a solution), ``MAX_ITERATIONS``, ``INFEASIBLE``,
``NONFINITE``. Only ``CONVERGED`` is a solution.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy.linalg
import numpy as np

from softlanding.core import smalllinalg
from softlanding.gmpsp.solver import Problem, _jacobians_minor, rollout

Bounds = Callable[[Any, jax.Array, Any], tuple[jax.Array, jax.Array]]
PathConstraints = Callable[[Any, jax.Array, Any], jax.Array]

OBJECTIVES = ("fuel", "energy")
#: Duals with at most this many rows (the plain p x p one) use the unrolled small Cholesky
#: factorisation and the tree-summed contractions (see _tree_sum); larger ones LAPACK/einsum.
SMALL_DUAL = 12


class CStatus(IntEnum):
    """Outcome of a constrained solve. Only ``CONVERGED`` is a solution."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    INFEASIBLE = 2
    NONFINITE = 3
    RUNNING = 4  # internal


@dataclass(frozen=True)
class ConstrainedProblem:
    """A G-MPSP problem with control-set and path constraints (static, hashable).

    Parameters
    ----------
    problem : Problem
        Dynamics, terminal output and substeps (as for the unconstrained solver).
    control_bounds : callable or None
        ``(t, x, params) -> (lo, hi)`` scalar bounds on ``|u|`` on the interval starting at
        ``(t, x)``; ``None``: ``0 <= |u| < inf``.
    pointing_axis : tuple of floats or None
        Unit axis ``a`` of the pointing cone in control space (normalised here); the half
        angle is a runtime argument. ``None``: no cone.
    path_constraints : callable or None
        ``(t, x, params) -> c`` shape ``(q,)``, required ``c >= 0`` at every node (enforced at
        the interior nodes, see "Path constraints" in the module docstring; reported at all).
    objective : str
        ``"fuel"`` (``sum |u_k| dt_k``) or ``"energy"`` (``sum r_k |u_k|^2 dt_k``).
    """

    problem: Problem
    control_bounds: Bounds | None = None
    pointing_axis: tuple[float, ...] | None = None
    path_constraints: PathConstraints | None = None
    objective: str = "fuel"

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES} (got {self.objective!r})")
        if self.pointing_axis is not None:
            a = np.asarray(self.pointing_axis, dtype=float)
            if a.ndim != 1 or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
                raise ValueError("pointing_axis must be a finite non-zero vector")
            object.__setattr__(self, "pointing_axis", tuple(a / np.linalg.norm(a)))
        if self.objective == "fuel" and self.control_bounds is None:
            raise ValueError("the fuel objective needs finite control bounds (control_bounds)")


@dataclass(frozen=True)
class COptions:
    """Settings fixed at compile time (see the module docstring)."""

    max_iterations: int = 40
    dual_iterations: int = 150
    line_search_steps: int = 12
    kappa0: float = 1.0
    kappa_final: float = 1e-4
    kappa_factor: float = 0.01
    kappa_factor_path: float = 0.1
    control_rtol: float = 1e-4
    control_atol: float = 1e-9
    unroll: int = 1
    path_rows: int = 48

    def __post_init__(self) -> None:
        for name in ("max_iterations", "dual_iterations", "line_search_steps", "unroll"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or int(v) < 1:
                raise ValueError(f"{name} must be an integer >= 1 (got {v!r})")
        v = self.path_rows
        if isinstance(v, bool) or int(v) != v or int(v) < 0:
            raise ValueError(f"path_rows must be an integer >= 0 (got {v!r})")
        if not 0 < self.kappa_final <= self.kappa0:
            raise ValueError("need 0 < kappa_final <= kappa0")
        for name in ("kappa_factor", "kappa_factor_path"):
            if not 0 < getattr(self, name) < 1:
                raise ValueError(f"{name} must be in (0, 1)")


class CResult(NamedTuple):
    """Outcome of a constrained solve (pytree; batched under ``vmap``).

    Attributes
    ----------
    t : (N + 1,) grid [s]; u : (N, m) control; x : (N + 1, n) rollout; error : (p,)
    terminal error ``h(x_N) - y*``; cost : ``sum |u_k| dt_k`` (fuel) or ``sum r_k |u_k|^2 dt_k``
    (energy), unsmoothed; status : :class:`CStatus`; iterations : outer updates;
    dual_iterations : Newton steps summed; multiplier : (p,) ``lambda``;
    bound_violation : (2,) largest ``lo - |u|`` and ``|u| - hi`` over the intervals (>= 0,
    control units, bounds evaluated on the returned rollout); pointing_violation : largest
    angle beyond the cone [rad]; path_violation : (q,) largest ``-c`` per path constraint over
    the nodes (>= 0; zeros of shape (0,) without path constraints); flight_time : ``t_N - t_0``.
    """

    t: jax.Array
    u: jax.Array
    x: jax.Array
    error: jax.Array
    cost: jax.Array
    status: jax.Array
    iterations: jax.Array
    dual_iterations: jax.Array
    multiplier: jax.Array
    bound_violation: jax.Array
    pointing_violation: jax.Array
    path_violation: jax.Array
    flight_time: jax.Array

    @property
    def converged(self) -> bool:
        """True when the (unbatched) result is a solution."""
        return int(self.status) == CStatus.CONVERGED

    @property
    def status_name(self) -> str:
        """Lower-case status name, e.g. ``"infeasible"``."""
        return CStatus(int(self.status)).name.lower()


def _norm(v: jax.Array) -> jax.Array:
    """Row norms with a zero (not NaN) derivative at 0; ``v`` (..., m)."""
    n2 = jnp.sum(v * v, axis=-1)
    pos = n2 > 0
    return jnp.where(pos, jnp.sqrt(jnp.where(pos, n2, 1.0)), 0.0)


def _tree_sum(x: jax.Array) -> jax.Array:
    """Sum over the leading axis by pairwise halving (zero-padded to a power of two).

    Inside a loop that XLA CPU compiles as one function, a reduction or ``dot`` accumulates
    each output serially, one dependent add after another; for the ``p x p`` contractions
    over the ``N m`` interval components of the dual that latency chain, not the arithmetic,
    set the time of a Newton step. The halving tree is elementwise work over the outputs
    (one fused loop that vectorises) with a dependency depth of ``log2`` of the length."""
    n = x.shape[0]
    size = 1 << max(n - 1, 0).bit_length()
    if size != n:
        x = jnp.concatenate([x, jnp.zeros((size - n, *x.shape[1:]), x.dtype)], axis=0)
    while x.shape[0] > 1:
        h = x.shape[0] // 2
        x = x[:h] + x[h:]
    return x[0]


def _perpendicular(a: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to unit ``a`` (static)."""
    e = np.zeros_like(a)
    e[int(np.argmin(np.abs(a)))] = 1.0
    w = e - a * (a @ e)
    return w / np.linalg.norm(w)


def _direction(q: jax.Array, axis: np.ndarray | None, cos_max: jax.Array):
    """Unit vector ``d`` of the cone closest to each row of ``q`` (N, m) and ``s = q . d``."""
    nq = _norm(q)
    if axis is None:
        d = q / jnp.where(nq > 0, nq, 1.0)[:, None]
        return jnp.where(nq[:, None] > 0, d, 0.0), nq
    a = jnp.asarray(axis)
    qn = q @ a
    qt = q - qn[:, None] * a[None, :]
    nt = _norm(qt)
    sin_max = jnp.sqrt(jnp.maximum(1.0 - cos_max**2, 0.0))
    tdir = jnp.where(
        nt[:, None] > 0, qt / jnp.where(nt > 0, nt, 1.0)[:, None], jnp.asarray(_perpendicular(axis))
    )
    inside = qn >= cos_max * nq
    d_in = jnp.where(nq[:, None] > 0, q / jnp.where(nq > 0, nq, 1.0)[:, None], a[None, :])
    d_b = cos_max * a[None, :] + sin_max * tdir
    d = jnp.where(inside[:, None], d_in, d_b)
    s = jnp.where(inside, nq, qn * cos_max + nt * sin_max)
    return d, s


def _stacked_sensitivities(
    prob: Problem,
    t: jax.Array,
    xs: jax.Array,
    u: jax.Array,
    params: Any,
    row_grad: jax.Array,
    row_node: jax.Array,
    unroll: int,
) -> jax.Array:
    """Sensitivities of the terminal output and of ``K`` path rows, shape ``(N, p + K, m)``.

    Row ``i`` is a scalar function of the state at node ``row_node[i]`` with gradient
    ``row_grad[i]`` (K, n). One backward recursion carries both: ``W_N = [dh/dx; 0]``, the
    gradient of row ``i`` injected when the recursion reaches its node, ``W_k = W_{k+1}
    Phi_k`` and ``B_k = W_{k+1} G_k / dt_k`` (discrete eqs. 1.36-1.39 of the report; a row at
    node ``n`` has ``B_k = 0`` for ``k >= n``: the state at ``n`` does not depend on later
    controls). The first ``p`` rows equal :func:`softlanding.gmpsp.solver.sensitivities`."""
    Phi, G = _jacobians_minor(prob, t, xs, u, params)
    WN = jax.jacfwd(prob.output)(xs[-1], params)
    n = Phi.shape[0]
    N = u.shape[0]
    K = row_grad.shape[0]
    J = jnp.moveaxis(jnp.concatenate([Phi, G], axis=1), -1, 0)  # (N, n, n + m)
    # injection for step k: the rows whose node is k + 1
    at = row_node[None, :] == jnp.arange(1, N + 1)[:, None]  # (N, K)
    inj = jnp.where(at[:, :, None], row_grad[None, :, :], 0.0)  # (N, K, n)
    W0 = jnp.concatenate([WN, jnp.zeros((K, n), dtype=WN.dtype)], axis=0)
    p = WN.shape[0]

    def back(W, inp):
        Jk, ik = inp
        W = W.at[p:].add(ik)
        WJ = jnp.sum(W[:, :, None] * Jk[None, :, :], axis=1)  # see solver.sensitivities
        return WJ[:, :n], WJ[:, n:]

    _, B = jax.lax.scan(back, W0, (J, inj), reverse=True, unroll=unroll)
    return B / jnp.diff(t)[:, None, None]


def make_constrained_solve(
    cproblem: ConstrainedProblem, options: COptions = COptions()
) -> Callable[..., CResult]:
    """Build the pure constrained solve (jit/vmap-able).

    Signature::

        solve(t, x0, u_guess, y_target, weight, params, tol, cos_pointing, path_tol=None)
            -> CResult

    ``t`` (N + 1,) grid; ``x0`` (n,); ``u_guess`` (N, m); ``y_target`` (p,); ``weight`` (N,)
    energy weights ``r_k > 0`` (ignored by the fuel objective); ``tol`` (p,) absolute
    terminal tolerances; ``cos_pointing`` the cosine of the cone half angle (``-1``: off);
    ``path_tol`` (q,) absolute tolerances of the path constraints (default ``1e-6`` each,
    in the units of ``c``).
    """
    prob = cproblem.problem
    K = int(options.max_iterations)
    axis = None if cproblem.pointing_axis is None else np.asarray(cproblem.pointing_axis)
    fuel = cproblem.objective == "fuel"
    opt = options
    path_fn = cproblem.path_constraints
    enforce = path_fn is not None and int(opt.path_rows) > 0

    def bounds_of(t, xs, params, N):
        if cproblem.control_bounds is None:
            return jnp.zeros(N), jnp.full(N, jnp.inf)
        lo, hi = jax.vmap(lambda tk, xk: cproblem.control_bounds(tk, xk, params))(t[:-1], xs[:-1])
        return jnp.broadcast_to(lo, (N,)), jnp.broadcast_to(hi, (N,))

    def cost_of(u, weight, dt):
        nu = _norm(u)
        return jnp.sum(nu * dt) if fuel else jnp.sum(weight * nu**2 * dt)

    def path_values(t, xs, params):
        return jax.vmap(lambda tk, xk: path_fn(tk, xk, params))(t, xs)  # (N + 1, q)

    # Contractions over the intervals. For the plain p x p dual (phase 1: its whole loop is
    # compiled as one function by XLA CPU) as broadcast products summed over the short axes
    # and by _tree_sum over the intervals; with the path rows (phase 2: P = p + R, a loop
    # XLA dispatches kernel by kernel) as einsum, whose dot kernels are faster there.
    def rows_times(Bs, nu):
        """``sum_p Bs[k, p, :] nu[p]`` (N, m)."""
        if Bs.shape[1] <= SMALL_DUAL:
            return jnp.sum(Bs * nu[None, :, None], axis=1)
        return jnp.einsum("kpm,p->km", Bs, nu)

    def times_rows(Bs, w):
        """``sum_{k, m} Bs[k, :, m] w[k, m]`` (P,)."""
        if Bs.shape[1] <= SMALL_DUAL:
            return _tree_sum(jnp.sum(Bs * w[:, None, :], axis=2))
        return jnp.einsum("kpm,km->p", Bs, w)

    def gram(X, Y):
        """``sum_k X_k Y_k^T`` (P, P) of (N, P, m) stacks."""
        if X.shape[1] <= SMALL_DUAL:
            return _tree_sum(jnp.sum(X[:, :, None, :] * Y[:, None, :, :], axis=3))
        return jnp.einsum("kpm,kqm->pq", X, Y)

    def solve_fn(t, x0, u_guess, y_target, weight, params, tol, cos_pointing, path_tol=None):
        t = jnp.asarray(t, dtype=jnp.float64)
        x0 = jnp.asarray(x0, dtype=jnp.float64)
        u0 = jnp.asarray(u_guess, dtype=jnp.float64)
        y_target = jnp.asarray(y_target, dtype=jnp.float64)
        weight = jnp.asarray(weight, dtype=jnp.float64)
        tol = jnp.asarray(tol, dtype=jnp.float64)
        cosp = jnp.asarray(cos_pointing, dtype=jnp.float64)
        N = u0.shape[0]
        p = y_target.shape[0]
        dt = jnp.diff(t)
        if path_fn is not None:
            q = int(jax.eval_shape(lambda: path_fn(t[0], x0, params)).shape[0])
            ptol = (
                jnp.full(q, 1e-6)
                if path_tol is None
                else jnp.broadcast_to(jnp.asarray(path_tol, dtype=jnp.float64), (q,))
            )
        else:
            q = 0
            ptol = jnp.zeros(0)
        R = min(int(opt.path_rows), (N - 1) * q) if enforce else 0
        interior = (jnp.arange(N + 1) >= 1) & (jnp.arange(N + 1) <= N - 1)

        def evaluate(u):
            xs = rollout(prob, t, x0, u, params, opt.unroll)
            return xs, prob.output(xs[-1], params) - y_target

        def pointwise(qv, lo, hi, w, kappa, uref):
            """Minimiser ``u_k`` (rows) of ``l(u) - q_k . u`` over the set, ``q = -p``."""
            d, s = _direction(qv, axis, cosp)
            rho = uref * (s - 1.0) / kappa if fuel else s / (2.0 * w)
            rho = jnp.clip(rho, lo, hi)
            return rho[:, None] * d

        def primal(nu, Bs, lo, hi, kappa, uref):
            qv = -rows_times(Bs, nu)
            return pointwise(qv, lo, hi, weight, kappa, uref)

        def neg_hessian(nu, Bs, lo, hi, kappa, uref):
            """``-d grad g / d nu = sum_k dt_k Bs_k (du_k/dq_k) Bs_k^T`` (``q_k = -Bs_k^T nu``):
            the pointwise Jacobians by forward-mode autodiff (m tangents per node), then one
            matrix product, instead of pushing ``p`` tangents through the whole residual."""
            qv = -rows_times(Bs, nu)

            def one(qk, lk, hk, wk):
                f = lambda z: pointwise(z[None, :], lk, hk, wk, kappa, uref)[0]  # noqa: E731
                return jax.jacfwd(f)(qk)

            J = jax.vmap(one)(qv, lo, hi, weight)  # (N, m, m): du_k / dq_k
            Jd = J * dt[:, None, None]
            if Bs.shape[1] <= SMALL_DUAL:  # tiny products as broadcast sums, not dot kernels
                BJ = jnp.sum(Bs[:, :, :, None] * Jd[:, None, :, :], axis=2)
            else:
                BJ = jnp.einsum("kpm,kmn->kpn", Bs, Jd)
            return gram(BJ, Bs)

        def dual_value(nu, u_new, Bs, u, e, kappa, uref):
            nu_ = _norm(u_new)
            ell = nu_ + 0.5 * kappa * nu_**2 / uref if fuel else weight * nu_**2
            pk = rows_times(Bs, nu)
            return jnp.sum((ell + jnp.sum(pk * (u_new - u), axis=1)) * dt) + nu @ e

        def dual_solve(nu0, Bs, u, e, lo, hi, kappa, uref, tol_d, live):
            # maximise the concave dual over nu = (lambda, mu), mu >= 0 (the path rows),
            # by projected damped Newton (Bertsekas 1982, "Projected Newton methods for
            # optimization problems with simple constraints", SIAM J. Control Optim. 20):
            # rows at their bound whose gradient points outwards are fixed, the others take
            # the Newton step, the trial point is projected; rows not ``live`` stay at 0
            P = e.shape[0]
            bounded = jnp.arange(P) >= p  # path multipliers are >= 0

            def proj(nu):
                return jnp.where(live, jnp.where(bounded, jnp.maximum(nu, 0.0), nu), 0.0)

            def resid(nu):
                un = primal(nu, Bs, lo, hi, kappa, uref)
                return e + times_rows(Bs, (un - u) * dt[:, None]), un

            def trial(nu_t):
                """Dual value at ``nu_t`` and its pointwise minimiser."""
                un = primal(nu_t, Bs, lo, hi, kappa, uref)
                return dual_value(nu_t, un, Bs, u, e, kappa, uref), un

            def pgrad(nu, r):
                return jnp.where(live, jnp.where(bounded, jnp.maximum(nu + r, 0.0) - nu, r), 0.0)

            def small(nu, r):
                return jnp.all(jnp.abs(pgrad(nu, r)) <= 0.1 * tol_d)

            pair = live[:, None] & live[None, :]
            # metric of the damping: the Gram matrix of the sensitivities, scaled like -H
            # (du/dp ~ u_ref / kappa for fuel, 1 / (2 r) for energy); always positive definite
            A = gram(Bs * dt[:, None, None], Bs)
            gain = uref / kappa if fuel else jnp.mean(1.0 / (2.0 * weight))
            dead = jnp.diag(jnp.where(live, 0.0, 1.0))
            Abar = jnp.where(pair, 0.5 * (A + A.T) * gain, 0.0) + dead
            dA = jnp.sqrt(jnp.abs(jnp.diag(Abar))) + 1e-300
            Abar_s = Abar / dA[:, None] / dA[None, :] + 1e-12 * jnp.eye(P)
            # first update: start from the unconstrained energy multiplier, scaled so that
            # the largest projected primer is 1.5 (some intervals at full thrust)
            Bt = Bs[:, :p]
            At = Abar_s[:p, :p]
            b = times_rows(Bt, u * dt[:, None])
            LA = smalllinalg.cholesky(At) if p <= 12 else jnp.linalg.cholesky(At)
            lam_e = (smalllinalg.cholesky_solve(LA, (e[:p] - b) / dA[:p]) / dA[:p]) * gain
            if fuel:
                s_e = _norm(rows_times(Bt, lam_e))
                lam_e = lam_e * 1.5 / jnp.maximum(jnp.max(s_e), 1e-300)
            lam_e = jnp.where(jnp.all(jnp.isfinite(lam_e)), lam_e, 0.0)
            lam0 = jnp.where(jnp.all(nu0[:p] == 0.0), lam_e, nu0[:p])
            nu0 = proj(jnp.concatenate([lam0, nu0[p:]]))

            # weak duality: g(nu) <= cost of any feasible plan of (P) <= the cost of the
            # most expensive plan of the set, U; a dual value above U certifies (P) infeasible
            # (g is then unbounded above) and ends the dual at once instead of at its cap
            if fuel:
                ub = jnp.sum(dt * (hi + 0.5 * kappa * hi**2 / uref))
            else:
                ub = jnp.sum(dt * weight * hi**2)
            ub = ub + 1e-9 * jnp.abs(ub)

            r0, _ = resid(nu0)
            g0 = trial(nu0)[0]
            c0 = (jnp.int32(0), nu0, r0, g0, jnp.float64(1e-6), ~small(nu0, r0) & ~(g0 > ub))

            def cond(c):
                return (c[0] < opt.dual_iterations) & c[5]

            def body(c):
                it, nu, r, g, delta, _ = c
                M = neg_hessian(nu, Bs, lo, hi, kappa, uref)
                M = 0.5 * (M + M.T)
                Ms = M / dA[:, None] / dA[None, :]
                fixed = ~live | (bounded & (nu <= 0.0) & (r < 0.0))
                fpair = fixed[:, None] | fixed[None, :]
                pin = jnp.diag(jnp.where(fixed, 1.0, 0.0))
                Md = jnp.where(fpair, 0.0, Ms + delta * Abar_s) + pin
                rhs = jnp.where(fixed, 0.0, r / dA)
                L = smalllinalg.cholesky(Md) if P <= 12 else jnp.linalg.cholesky(Md)
                ok_l = jnp.all(jnp.isfinite(L))
                Lc = jnp.where(ok_l, L, jnp.eye(P))
                if P <= 12:
                    step = smalllinalg.cholesky_solve(Lc, rhs) / dA
                else:  # unrolled substitution grows as P^2 ops: LAPACK's is cheaper here
                    step = jax.scipy.linalg.cho_solve((Lc, True), rhs) / dA
                step = jnp.where(ok_l, step, rhs / (dA * (1.0 + delta)))

                def accept(a, nu_t, g_t):
                    # Armijo on g, blind below g's rounding: near the optimum the predicted
                    # increase is ~1e-16 |g| and a test without the allowance rejects sound
                    # Newton steps on rounding noise (seen as 150-step stalls)
                    fuzz = 1e-13 * (1.0 + jnp.abs(g))
                    return g_t >= g + 1e-4 * (r @ (nu_t - nu)) - fuzz

                def ls_cond(lc):
                    j, a, gn, _, nt = lc
                    return (j < opt.line_search_steps) & ~accept(a, nt, gn)

                def ls_body(lc):
                    j, a, _, _, _ = lc
                    a = 0.5 * a
                    nu_t = proj(nu + a * step)
                    return j + 1, a, *trial(nu_t), nu_t

                nu1 = proj(nu + step)
                j, a, g1, u_t, nu_t = jax.lax.while_loop(
                    ls_cond, ls_body, (jnp.int32(0), jnp.float64(1.0), *trial(nu1), nu1)
                )
                accepted = accept(a, nu_t, g1) & jnp.isfinite(g1)
                nu_n = jnp.where(accepted, nu_t, nu)
                # the residual at the accepted point from the trial's minimiser (no second
                # evaluation); unchanged when the step is rejected
                r_n = jnp.where(accepted, e + times_rows(Bs, (u_t - u) * dt[:, None]), r)
                g_n = jnp.where(accepted, g1, g)
                delta_n = jnp.where(accepted & (j == 0), delta * 0.1, delta * 10.0)
                delta_n = jnp.clip(delta_n, 1e-10, 1e12)
                go = ~small(nu_n, r_n) & jnp.all(jnp.isfinite(nu_n)) & (delta_n < 1e12)
                go = go & ~(g_n > ub)
                return it + 1, nu_n, r_n, g_n, delta_n, go

            it, nu, r, g, _, _ = jax.lax.while_loop(cond, body, c0)
            _, un = resid(nu)
            feasible = jnp.all(jnp.abs(pgrad(nu, r)) <= tol_d) & ~(g > ub)
            return nu, un, feasible, it

        def path_ok(xs):
            if path_fn is None or not enforce:
                return jnp.bool_(True)
            cs = path_values(t, xs, params)
            return jnp.all(jnp.where(interior[:, None], cs >= -ptol[None, :], True))

        xs0, e0 = evaluate(u0)
        fin0 = jnp.all(jnp.isfinite(xs0))
        st0 = jnp.where(fin0, CStatus.RUNNING, CStatus.NONFINITE).astype(jnp.int32)
        mu_full0 = jnp.zeros((N + 1) * q)
        carry0 = (
            jnp.int32(0), u0, xs0, e0, jnp.zeros(p), mu_full0, st0, jnp.int32(0), jnp.bool_(True),
            jnp.float64(opt.kappa0),
        )  # fmt: skip

        def select_rows(xs, mu_full):
            """Working set of the path rows: rows with a multiplier first, then the violated
            (or active) interior rows, most violated first (relative to ``path_tol``)."""
            cs = path_values(t, xs, params)  # (N + 1, q)
            score = jnp.where(interior[:, None], -cs / ptol[None, :], -jnp.inf).ravel()
            key = jnp.where(mu_full > 0, jnp.inf, jnp.where(score >= 0.0, score, -jnp.inf))
            vals, idx = jax.lax.top_k(key, R)
            live = vals > -jnp.inf
            node, comp = idx // q, idx % q
            return idx, node, comp, live, cs[node, comp]

        def row_gradients(xs, node, comp, live):
            gx = jax.vmap(
                lambda n_, c_: jax.grad(lambda xx: path_fn(t[n_], xx, params)[c_])(xs[n_])
            )(node, comp)
            return jnp.where(live[:, None], gx, 0.0)

        def make_body(rows: bool):
            """Outer iteration; ``rows``: with the path rows in the dual (static)."""

            def body(c):
                it, u, xs, e, lam, mu_full, _, nd, prev_ok, kappa = c
                lo, hi = bounds_of(t, xs, params, N)
                uref = jnp.max(jnp.where(jnp.isfinite(hi), hi, 0.0))
                uref = jnp.where(uref > 0, uref, 1.0)
                if rows:
                    idx, node, comp, live_r, c_sel = select_rows(xs, mu_full)
                    gx = row_gradients(xs, node, comp, live_r)
                    B = _stacked_sensitivities(prob, t, xs, u, params, gx, node, opt.unroll)
                    Bs = jnp.concatenate([B[:, :p], -B[:, p:]], axis=1)
                    e_d = jnp.concatenate([e, -jnp.where(live_r, c_sel, 0.0)])
                    tol_d = jnp.concatenate([tol, ptol[comp]])
                    live = jnp.concatenate([jnp.ones(p, dtype=bool), live_r])
                    nu0 = jnp.concatenate([lam, jnp.where(live_r, mu_full[idx], 0.0)])
                    nu_n, u_new, feas, nit = dual_solve(
                        nu0, Bs, u, e_d, lo, hi, kappa, uref, tol_d, live
                    )
                    lam_n = nu_n[:p]
                    mu_n = jnp.zeros_like(mu_full).at[idx].add(jnp.where(live_r, nu_n[p:], 0.0))
                else:
                    Bs = _stacked_sensitivities(
                        prob, t, xs, u, params, jnp.zeros((0, xs.shape[1])), jnp.zeros(0, int),
                        opt.unroll,
                    )  # fmt: skip
                    ones = jnp.ones(p, dtype=bool)
                    lam_n, u_new, feas, nit = dual_solve(
                        lam, Bs, u, e, lo, hi, kappa, uref, tol, ones
                    )
                    mu_n = mu_full
                du = jnp.max(jnp.abs(u_new - u))
                small = du <= opt.control_rtol * jnp.max(jnp.abs(u_new)) + opt.control_atol
                xs_n, e_n = evaluate(u_new)
                finite = jnp.all(jnp.isfinite(xs_n)) & jnp.all(jnp.isfinite(u_new))
                it_n = it + 1
                at_final = kappa <= opt.kappa_final * (1 + 1e-12)
                conv = finite & feas & small & at_final & jnp.all(jnp.abs(e_n) <= tol)
                conv = conv & path_ok(xs_n)
                infeasible = ~feas & ~prev_ok
                status = jnp.where(
                    ~finite,
                    CStatus.NONFINITE,
                    jnp.where(
                        conv,
                        CStatus.CONVERGED,
                        jnp.where(
                            infeasible,
                            CStatus.INFEASIBLE,
                            jnp.where(it_n >= K, CStatus.MAX_ITERATIONS, CStatus.RUNNING),
                        ),
                    ),
                ).astype(jnp.int32)
                keep = finite
                return (
                    it_n,
                    jnp.where(keep, u_new, u),
                    jnp.where(keep, xs_n, xs),
                    jnp.where(keep, e_n, e),
                    jnp.where(keep & feas, lam_n, lam),
                    jnp.where(keep & feas, mu_n, mu_full),
                    status,
                    nd + nit,
                    feas,
                    jnp.maximum(opt.kappa_final, kappa * factor),
                )

            factor = opt.kappa_factor_path if rows else opt.kappa_factor
            return body

        def running(c):
            return c[6] == CStatus.RUNNING

        def running_clear(c):
            # phase 1 goes on while no interior path row is violated (or exactly active)
            if R == 0:
                return running(c)
            cs = path_values(t, c[2], params)
            hit = jnp.any(interior[:, None] & (cs <= 0.0))
            return running(c) & ~hit

        # Phase 1, the plain p x p dual, while the iterates keep every path constraint; phase 2,
        # with the path rows, from the first iterate that breaks one (not entered otherwise).
        # Two loops in sequence rather than a lax.cond per iteration: a conditional around
        # the dual's while loop cost about 1 ms per solve on XLA CPU even when never taken.
        carry = jax.lax.while_loop(running_clear, make_body(False), carry0)
        if R > 0:
            carry = jax.lax.while_loop(running, make_body(True), carry)
        it, u, xs, e, lam, _, status, nd, _, _ = carry
        lo, hi = bounds_of(t, xs, params, N)
        nu = _norm(u)
        bviol = jnp.stack([jnp.max(jnp.maximum(lo - nu, 0.0)), jnp.max(jnp.maximum(nu - hi, 0.0))])
        if axis is None:
            pviol = jnp.float64(0.0)
        else:
            cosang = jnp.clip((u @ jnp.asarray(axis)) / jnp.where(nu > 0, nu, 1.0), -1.0, 1.0)
            ang = jnp.where(nu > 0, jnp.arccos(cosang), 0.0)
            pviol = jnp.max(jnp.maximum(ang - jnp.arccos(jnp.clip(cosp, -1.0, 1.0)), 0.0))
        if path_fn is None:
            path = jnp.zeros((0,))
        else:
            cs = path_values(t, xs, params)
            path = jnp.max(jnp.maximum(-cs, 0.0), axis=0)
        return CResult(
            t=t,
            u=u,
            x=xs,
            error=e,
            cost=cost_of(u, weight, dt),
            status=status,
            iterations=it,
            dual_iterations=nd,
            multiplier=lam,
            bound_violation=bviol,
            pointing_violation=pviol,
            path_violation=path,
            flight_time=t[-1] - t[0],
        )

    return solve_fn


class FreeTimeResult(NamedTuple):
    """Outcome of :func:`make_free_time_solve`: the best solve and the search record.

    Attributes
    ----------
    result : :class:`CResult` at the chosen flight time (status ``INFEASIBLE`` when no
        flight time of the scan converged).
    flight_time : chosen ``t_f`` [s]; window : (2,) first and last converged scan times [s]
        (NaN when none); scan_times, scan_cost : (scan,) first scan and its costs (inf where
        not converged); solves : number of fixed-``t_f`` solves made.
    """

    result: CResult
    flight_time: jax.Array
    window: jax.Array
    scan_times: jax.Array
    scan_cost: jax.Array
    solves: jax.Array


def make_free_time_solve(
    cproblem: ConstrainedProblem,
    options: COptions = COptions(),
    steps: int = 100,
    scan: int = 9,
    refinements: int = 3,
) -> Callable[..., FreeTimeResult]:
    """Pure free-final-time solve (see the module docstring).

    Signature::

        solve(t0, t_low, t_high, x0, y_target, weight, params, tol, cos_pointing, u_hover,
              path_tol=None) -> FreeTimeResult

    on a uniform grid of ``steps`` intervals from ``t0`` to ``t0 + t_f``, ``t_f`` searched in
    ``[t_low, t_high]``; ``u_hover`` (m,) is the constant initial control guess of every
    solve; ``weight`` a scalar energy weight.
    """
    if int(scan) < 3 or int(refinements) < 0:
        raise ValueError("need scan >= 3 and refinements >= 0")
    solve = make_constrained_solve(cproblem, options)
    N = int(steps)
    S = int(scan)

    def one(tf, t0, x0, y_target, weight, params, tol, cosp, u_hover, path_tol):
        t = t0 + jnp.linspace(0.0, 1.0, N + 1) * tf
        ug = jnp.broadcast_to(u_hover, (N, u_hover.shape[0]))
        res = solve(t, x0, ug, y_target, jnp.full(N, weight), params, tol, cosp, path_tol)
        c = jnp.where(res.status == CStatus.CONVERGED, res.cost, jnp.inf)
        return c, res

    def fn(
        t0, t_low, t_high, x0, y_target, weight, params, tol, cos_pointing, u_hover, path_tol=None
    ):
        args = (t0, x0, y_target, weight, params, tol, cos_pointing, u_hover, path_tol)

        def batch(grid):
            # sequential inside the jitted search: under vmap on CPU every lane pays for the
            # slowest lane's dual iterations (measured 6x slower per solve, docs/benchmarks.md)
            return jax.lax.map(lambda tf: one(tf, *args), grid)

        # first scan geometric: resolves short optimal times inside a wide derived bracket
        grid0 = t_low * (t_high / t_low) ** jnp.linspace(0.0, 1.0, S)
        c0, r0 = batch(grid0)
        ok0 = jnp.isfinite(c0)
        first = jnp.min(jnp.where(ok0, grid0, jnp.inf))
        last = jnp.max(jnp.where(ok0, grid0, -jnp.inf))
        win = jnp.where(jnp.any(ok0), jnp.stack([first, last]), jnp.full(2, jnp.nan))
        i = jnp.argmin(c0)
        best_t, best_c = grid0[i], c0[i]
        best_r = jax.tree.map(lambda a: a[i], r0)
        lo = grid0[jnp.maximum(i - 1, 0)]
        hi = grid0[jnp.minimum(i + 1, S - 1)]
        for _ in range(int(refinements)):
            # interior points only: the bracket's ends were solved by the previous round
            grid = jnp.linspace(lo, hi, S + 2)[1:-1]
            c, r = batch(grid)
            j = jnp.argmin(c)
            better = c[j] < best_c
            best_t = jnp.where(better, grid[j], best_t)
            best_r = jax.tree.map(functools.partial(_pick, better=better, j=j), r, best_r)
            best_c = jnp.where(better, c[j], best_c)
            h = (hi - lo) / (S + 1)
            lo = jnp.maximum(best_t - h, t_low)
            hi = jnp.minimum(best_t + h, t_high)
        none = ~jnp.isfinite(best_c)
        best_r = best_r._replace(
            status=jnp.where(none, CStatus.INFEASIBLE, best_r.status).astype(jnp.int32)
        )
        return FreeTimeResult(
            result=best_r,
            flight_time=best_t,
            window=win,
            scan_times=grid0,
            scan_cost=c0,
            solves=jnp.int32(S * (1 + int(refinements))),
        )

    return fn


def _pick(a: jax.Array, b: jax.Array, better: jax.Array, j: jax.Array) -> jax.Array:
    """``a[j]`` where ``better`` else ``b`` (one leaf of a result pytree)."""
    return jnp.where(better, a[j], b)


@functools.lru_cache(maxsize=32)
def jitted_constrained(cproblem: ConstrainedProblem, options: COptions) -> Callable[..., CResult]:
    """Jitted :func:`make_constrained_solve` (cached per problem and options)."""
    return jax.jit(make_constrained_solve(cproblem, options))


@functools.lru_cache(maxsize=32)
def jitted_free_time(
    cproblem: ConstrainedProblem, options: COptions, steps: int, scan: int, refinements: int
) -> Callable[..., FreeTimeResult]:
    """Jitted :func:`make_free_time_solve` (cached)."""
    return jax.jit(make_free_time_solve(cproblem, options, steps, scan, refinements))
