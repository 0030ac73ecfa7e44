r"""Constrained G-MPSP: control bounds, fuel objective and free final time (jit-compiled).

Vehicle-agnostic, like :mod:`softlanding.gmpsp.solver`, whose building blocks it reuses
(:class:`~softlanding.gmpsp.solver.Problem`, :func:`~softlanding.gmpsp.solver.rollout`,
:func:`~softlanding.gmpsp.solver.sensitivities`). A user supplies, besides the dynamics and the
terminal output of the unconstrained problem,

* control-magnitude bounds ``lo(t, x, params) <= |u| <= hi(t, x, params)`` at each interval
  (``lo > 0`` is the non-convex annulus of an engine that cannot throttle to zero; the bounds
  may depend on the state, e.g. ``T_min / m`` and ``T_max / m`` for a thrust acceleration);
* optionally a pointing cone ``a . u >= |u| cos(theta_max)`` about a fixed unit axis ``a``;
* optionally state path constraints ``c(t, x, params) >= 0`` (one vector per node), whose
  largest violation over the nodes is reported (see "Path constraints" below).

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
solving bang-bang optimal control problems", Optim. Control Appl. Meth. 23). The smoothing
adds at most ``kappa_final / 2`` of relative fuel (``|u| <= u_ref``), 5e-5 by default. For
the energy objective ``rho = clip(s / (2 r_k), lo, hi)``; without bounds and cone this is the
unconstrained update ``u_k = -R_k^{-1} Bs_k^T lambda`` up to the factor 2 in ``lambda``.

``grad g(lambda) = e + sum_k Bs_k (u_k(lambda) - u^p_k) dt_k`` is the linearised terminal
error of the minimiser, and its Jacobian ``H = sum_k Bs_k (du_k/dp_k) Bs_k^T dt_k`` is
negative semi-definite (``u_k(p)`` is the gradient of the concave ``min_u [l + p.u]``). The
``p x p`` dual is maximised by damped Newton steps ``(-H + delta D) dlambda = grad g`` (``D``
the diagonal of ``-H``, ``delta`` grows when a step fails), with a backtracking line search on
``g``; ``H`` comes from forward-mode autodiff of ``grad g`` (``p`` directions, cheap: the
minimiser is pointwise). This is the "small dense QP" of the issue: a ``p x p`` system per
Newton step whatever ``N``. The dual solution gives the primal minimiser of (P) when the
dual optimum is attained; when (P) is infeasible ``g`` is unbounded above, ``grad g`` stays away
from zero and the dual iterations end with the linearised terminal constraint unmet.

Outer loop: the update is repeated from the rollout of the new control (bounds, ``Bs`` and
``e`` re-evaluated), warm-starting ``lambda``, as in the unconstrained solver. The solve is
*converged* when ``kappa`` has reached ``kappa_final``, every ``|e_j| <= tol_j``, and the
last update changed the control by at most ``control_rtol max|u| + control_atol``. It is
*infeasible* when the linearised problem (P) was infeasible at two consecutive outer
iterations (the first linearisation is about a guess, so one failure is not enough).

Path constraints
----------------
``c(t, x, params) >= 0`` is evaluated at every node of the final rollout and its largest
violation ``max_k max(0, -c_k)`` reported per component. They are **not** enforced by this
update (enforcing them needs the node-to-node state sensitivities in (P) and a dual of
dimension ``p + N q``); a caller that needs them must check ``path_violation``, as the lander
layer does. This is a documented limitation, not a silent one.

Free final time
---------------
:func:`make_free_time_solve` treats ``t_f`` by time scaling (the grid is
``t_0 + tau t_f``, ``tau`` uniform on [0, 1]) and a search on ``t_f``: fuel is unimodal in
``t_f`` on the feasible flight times (Blackmore, Açıkmeşe & Scharf 2010, §IV), but infeasible
times have no fuel and a golden section that counts them as infinite breaks when the feasible
window is narrow. The search therefore evaluates ``scan`` flight times per round (``lax.map``),
geometrically spaced over the bracket (a derived bracket, e.g. Açıkmeşe & Ploen 2007 eq. (55),
spans two decades while the optimum sits near its short end), keeps the best *converged* one
and the window of converged scan points, then refines on ``scan`` equally spaced points between
the neighbours of the best point, ``refinements`` times (each round after the first shrinks the
bracket by ``2 / (scan - 1)``; infeasible points lose, converged ones compete).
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
import numpy as np

from softlanding.core import smalllinalg
from softlanding.gmpsp.solver import Problem, rollout, sensitivities

Bounds = Callable[[Any, jax.Array, Any], tuple[jax.Array, jax.Array]]
PathConstraints = Callable[[Any, jax.Array, Any], jax.Array]

OBJECTIVES = ("fuel", "energy")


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
        ``(t, x, params) -> c`` shape ``(q,)``, required ``c >= 0`` at every node (reported).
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
    kappa_factor: float = 0.1
    control_rtol: float = 1e-4
    control_atol: float = 1e-9
    unroll: int = 1

    def __post_init__(self) -> None:
        for name in ("max_iterations", "dual_iterations", "line_search_steps", "unroll"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or int(v) < 1:
                raise ValueError(f"{name} must be an integer >= 1 (got {v!r})")
        if not 0 < self.kappa_final <= self.kappa0:
            raise ValueError("need 0 < kappa_final <= kappa0")
        if not 0 < self.kappa_factor < 1:
            raise ValueError("kappa_factor must be in (0, 1)")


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


def make_constrained_solve(
    cproblem: ConstrainedProblem, options: COptions = COptions()
) -> Callable[..., CResult]:
    """Build the pure constrained solve (jit/vmap-able).

    Signature::

        solve(t, x0, u_guess, y_target, weight, params, tol, cos_pointing) -> CResult

    ``t`` (N + 1,) grid; ``x0`` (n,); ``u_guess`` (N, m); ``y_target`` (p,); ``weight`` (N,)
    energy weights ``r_k > 0`` (ignored by the fuel objective); ``tol`` (p,) absolute
    terminal tolerances; ``cos_pointing`` the cosine of the cone half angle (``-1``: off).
    """
    prob = cproblem.problem
    K = int(options.max_iterations)
    axis = None if cproblem.pointing_axis is None else np.asarray(cproblem.pointing_axis)
    fuel = cproblem.objective == "fuel"
    opt = options

    def bounds_of(t, xs, params, N):
        if cproblem.control_bounds is None:
            return jnp.zeros(N), jnp.full(N, jnp.inf)
        lo, hi = jax.vmap(lambda tk, xk: cproblem.control_bounds(tk, xk, params))(t[:-1], xs[:-1])
        return jnp.broadcast_to(lo, (N,)), jnp.broadcast_to(hi, (N,))

    def cost_of(u, weight, dt):
        nu = _norm(u)
        return jnp.sum(nu * dt) if fuel else jnp.sum(weight * nu**2 * dt)

    def solve_fn(t, x0, u_guess, y_target, weight, params, tol, cos_pointing):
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

        def evaluate(u):
            xs = rollout(prob, t, x0, u, params, opt.unroll)
            return xs, prob.output(xs[-1], params) - y_target

        def primal(lam, Bs, lo, hi, kappa, uref):
            q = -jnp.einsum("kpm,p->km", Bs, lam)
            d, s = _direction(q, axis, cosp)
            rho = uref * (s - 1.0) / kappa if fuel else s / (2.0 * weight)
            rho = jnp.clip(rho, lo, hi)
            return rho[:, None] * d

        def dual_value(lam, u_new, Bs, u, e, kappa, uref):
            nu = _norm(u_new)
            ell = nu + 0.5 * kappa * nu**2 / uref if fuel else weight * nu**2
            pk = jnp.einsum("kpm,p->km", Bs, lam)
            return jnp.sum((ell + jnp.sum(pk * (u_new - u), axis=1)) * dt) + lam @ e

        def dual_solve(lam0, Bs, u, e, lo, hi, kappa, uref):
            def resid(lam):
                un = primal(lam, Bs, lo, hi, kappa, uref)
                return e + jnp.einsum("kpm,km,k->p", Bs, un - u, dt), un

            def gval(lam):
                un = primal(lam, Bs, lo, hi, kappa, uref)
                return dual_value(lam, un, Bs, u, e, kappa, uref)

            def small(r):
                return jnp.all(jnp.abs(r) <= 0.1 * tol)

            # metric of the damping: the Gram matrix of the sensitivities, scaled like -H
            # (du/dp ~ u_ref / kappa for fuel, 1 / (2 r) for energy); always positive definite
            A = jnp.einsum("kpm,kqm,k->pq", Bs, Bs, dt)
            gain = uref / kappa if fuel else jnp.mean(1.0 / (2.0 * weight))
            Abar = 0.5 * (A + A.T) * gain
            dA = jnp.sqrt(jnp.abs(jnp.diag(Abar))) + 1e-300
            Abar_s = Abar / dA[:, None] / dA[None, :] + 1e-12 * jnp.eye(p)
            # first update: start from the unconstrained energy multiplier, scaled so that
            # the largest projected primer is 1.5 (some intervals at full thrust)
            b = jnp.einsum("kpm,km,k->p", Bs, u, dt)
            LA = smalllinalg.cholesky(Abar_s) if p <= 12 else jnp.linalg.cholesky(Abar_s)
            lam_e = (smalllinalg.cholesky_solve(LA, (e - b) / dA) / dA) * gain
            if fuel:
                s_e = _norm(jnp.einsum("kpm,p->km", Bs, lam_e))
                lam_e = lam_e * 1.5 / jnp.maximum(jnp.max(s_e), 1e-300)
            lam_e = jnp.where(jnp.all(jnp.isfinite(lam_e)), lam_e, 0.0)
            lam0 = jnp.where(jnp.all(lam0 == 0.0), lam_e, lam0)

            r0, _ = resid(lam0)
            c0 = (jnp.int32(0), lam0, r0, gval(lam0), jnp.float64(1e-6), ~small(r0))

            def cond(c):
                return (c[0] < opt.dual_iterations) & c[5]

            def body(c):
                it, lam, r, g, delta, _ = c
                H = jax.jacfwd(lambda lm: resid(lm)[0])(lam)
                M = -0.5 * (H + H.T)
                Ms = M / dA[:, None] / dA[None, :]
                Md = Ms + delta * Abar_s
                L = smalllinalg.cholesky(Md) if p <= 12 else jnp.linalg.cholesky(Md)
                ok_l = jnp.all(jnp.isfinite(L))
                step = smalllinalg.cholesky_solve(jnp.where(ok_l, L, jnp.eye(p)), r / dA) / dA
                step = jnp.where(ok_l, step, r / (dA * dA * (1.0 + delta)))
                slope = r @ step

                def ls_cond(lc):
                    j, a, gn, _ = lc
                    return (j < opt.line_search_steps) & ~(gn >= g + 1e-4 * a * slope)

                def ls_body(lc):
                    j, a, _, _ = lc
                    a = 0.5 * a
                    lam_t = lam + a * step
                    return j + 1, a, gval(lam_t), lam_t

                lam1 = lam + step
                j, a, g1, lam_t = jax.lax.while_loop(
                    ls_cond, ls_body, (jnp.int32(0), jnp.float64(1.0), gval(lam1), lam1)
                )
                accepted = (g1 >= g + 1e-4 * a * slope) & jnp.isfinite(g1)
                lam_n = jnp.where(accepted, lam_t, lam)
                r_n, _ = resid(lam_n)
                g_n = jnp.where(accepted, g1, g)
                delta_n = jnp.where(accepted & (j == 0), delta * 0.1, delta * 10.0)
                delta_n = jnp.clip(delta_n, 1e-10, 1e12)
                go = ~small(r_n) & jnp.all(jnp.isfinite(lam_n)) & (delta_n < 1e12)
                return it + 1, lam_n, r_n, g_n, delta_n, go

            it, lam, r, _, _, _ = jax.lax.while_loop(cond, body, c0)
            _, un = resid(lam)
            feasible = jnp.all(jnp.abs(r) <= tol)
            return lam, un, feasible, it

        def kappa_at(i):
            return jnp.maximum(opt.kappa_final, opt.kappa0 * opt.kappa_factor**i)

        xs0, e0 = evaluate(u0)
        fin0 = jnp.all(jnp.isfinite(xs0))
        st0 = jnp.where(fin0, CStatus.RUNNING, CStatus.NONFINITE).astype(jnp.int32)
        carry0 = (jnp.int32(0), u0, xs0, e0, jnp.zeros(p), st0, jnp.int32(0), jnp.bool_(True))

        def cond(c):
            return c[5] == CStatus.RUNNING

        def body(c):
            it, u, xs, e, lam, _, nd, prev_ok = c
            lo, hi = bounds_of(t, xs, params, N)
            uref = jnp.max(jnp.where(jnp.isfinite(hi), hi, 0.0))
            uref = jnp.where(uref > 0, uref, 1.0)
            kappa = kappa_at(it.astype(jnp.float64))
            Bs = sensitivities(prob, t, xs, u, params, opt.unroll)
            lam_n, u_new, feas, nit = dual_solve(lam, Bs, u, e, lo, hi, kappa, uref)
            du = jnp.max(jnp.abs(u_new - u))
            small = du <= opt.control_rtol * jnp.max(jnp.abs(u_new)) + opt.control_atol
            xs_n, e_n = evaluate(u_new)
            finite = jnp.all(jnp.isfinite(xs_n)) & jnp.all(jnp.isfinite(u_new))
            it_n = it + 1
            at_final = kappa <= opt.kappa_final * (1 + 1e-12)
            conv = finite & feas & small & at_final & jnp.all(jnp.abs(e_n) <= tol)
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
                status,
                nd + nit,
                feas,
            )

        it, u, xs, e, lam, status, nd, _ = jax.lax.while_loop(cond, body, carry0)
        lo, hi = bounds_of(t, xs, params, N)
        nu = _norm(u)
        bviol = jnp.stack([jnp.max(jnp.maximum(lo - nu, 0.0)), jnp.max(jnp.maximum(nu - hi, 0.0))])
        if axis is None:
            pviol = jnp.float64(0.0)
        else:
            cosang = jnp.clip((u @ jnp.asarray(axis)) / jnp.where(nu > 0, nu, 1.0), -1.0, 1.0)
            ang = jnp.where(nu > 0, jnp.arccos(cosang), 0.0)
            pviol = jnp.max(jnp.maximum(ang - jnp.arccos(jnp.clip(cosp, -1.0, 1.0)), 0.0))
        if cproblem.path_constraints is None:
            path = jnp.zeros((0,))
        else:
            cs = jax.vmap(lambda tk, xk: cproblem.path_constraints(tk, xk, params))(t, xs)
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
    refinements: int = 4,
) -> Callable[..., FreeTimeResult]:
    """Pure free-final-time solve (see the module docstring).

    Signature::

        solve(t0, t_low, t_high, x0, y_target, weight, params, tol, cos_pointing, u_hover)
            -> FreeTimeResult

    on a uniform grid of ``steps`` intervals from ``t0`` to ``t0 + t_f``, ``t_f`` searched in
    ``[t_low, t_high]``; ``u_hover`` (m,) is the constant initial control guess of every
    solve; ``weight`` a scalar energy weight.
    """
    if int(scan) < 3 or int(refinements) < 0:
        raise ValueError("need scan >= 3 and refinements >= 0")
    solve = make_constrained_solve(cproblem, options)
    N = int(steps)
    S = int(scan)

    def one(tf, t0, x0, y_target, weight, params, tol, cosp, u_hover):
        t = t0 + jnp.linspace(0.0, 1.0, N + 1) * tf
        ug = jnp.broadcast_to(u_hover, (N, u_hover.shape[0]))
        res = solve(t, x0, ug, y_target, jnp.full(N, weight), params, tol, cosp)
        c = jnp.where(res.status == CStatus.CONVERGED, res.cost, jnp.inf)
        return c, res

    def fn(t0, t_low, t_high, x0, y_target, weight, params, tol, cos_pointing, u_hover):
        args = (t0, x0, y_target, weight, params, tol, cos_pointing, u_hover)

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
            grid = jnp.linspace(lo, hi, S)
            c, r = batch(grid)
            j = jnp.argmin(c)
            better = c[j] < best_c
            best_t = jnp.where(better, grid[j], best_t)
            best_r = jax.tree.map(functools.partial(_pick, better=better, j=j), r, best_r)
            best_c = jnp.where(better, c[j], best_c)
            h = (hi - lo) / (S - 1)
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
