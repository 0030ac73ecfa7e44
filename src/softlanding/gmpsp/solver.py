r"""Generalized Model Predictive Static Programming (G-MPSP), discrete-time, jit-compiled.

The solver knows nothing about the Moon. A user supplies

* dynamics ``f(t, x, u, params) -> xdot`` written with ``jax.numpy`` (shape ``(n,)``),
* an output ``h(x, params) -> y`` (shape ``(p,)``) whose terminal value must equal ``y*``
  (a hard constraint),
* a time grid ``t_0 < t_1 < ... < t_N`` (need not be uniform), a control weight
  ``R_k`` (shape ``(N, m, m)``, symmetric positive definite, may vary in time), the initial
  state and an initial control guess ``u_k`` (shape ``(N, m)``, held constant on
  ``[t_k, t_{k+1})``).

It minimises the discrete control energy subject to the discrete dynamics and the terminal
output constraint (report eqs. 1.28-1.30, 1.40)::

    min_u  J = sum_k u_k^T R_k u_k dt_k          (reported without the 1/2 of eq. 1.40)
    s.t.   x_{k+1} = F_k(x_k, u_k),  x_0 given,  h(x_N) = y*

where ``F_k`` is ``substeps`` classical RK4 steps of ``f`` over ``dt_k = t_{k+1} - t_k``
(:func:`softlanding.core.integrators.rk4_step`).

Derivation of the discrete update (replaces report eqs. 1.31-1.49)
------------------------------------------------------------------
Linearise the terminal output about the current control history ``u^p`` and its rollout
``x^p``. With ``Phi_k = dF_k/dx_k`` (n x n) and ``G_k = dF_k/du_k`` (n x m), both exact
Jacobians of the discrete transition obtained by forward-mode autodiff through the RK4
step, a perturbation ``du`` gives::

    dy(N) = sum_k W_{k+1} G_k du_k,
    W_N = dh/dx (x_N)                         (discrete form of eq. 1.37)
    W_k = W_{k+1} Phi_k,  k = N-1, ..., 0     (discrete form of eq. 1.36)

The continuous ``dW/dt = -W df/dx`` of eq. (1.36) is the limit of this recursion since
``Phi_k = I + df/dx dt + O(dt^2)``. Define the sensitivity per unit time (eq. 1.39)
``Bs_k = W_{k+1} G_k / dt_k`` so that ``dy = sum_k Bs_k du_k dt_k`` (eq. 1.38).

The new control is ``u = u^p + du``. Ask that the linearised terminal output hit the target,
``e + sum_k Bs_k (u_k - u^p_k) dt_k = 0`` with ``e = h(x^p_N) - y*`` (eq. 1.30), and
minimise the cost of the *new* control, ``1/2 sum_k u_k^T R_k u_k dt_k`` (eq. 1.40 with
``U^p - dU`` read as the updated control). Stationarity of the Lagrangian gives::

    R_k u_k dt_k + Bs_k^T lambda dt_k = 0   =>   u_k = -R_k^{-1} Bs_k^T lambda.

Substituting in the constraint::

    A_lambda lambda = e - b_lambda,
    A_lambda = sum_k Bs_k R_k^{-1} Bs_k^T dt_k          (eq. 1.45, p x p)
    b_lambda = sum_k Bs_k u^p_k dt_k                   (eq. 1.46)
    u_k = -R_k^{-1} Bs_k^T A_lambda^{-1} (e - b_lambda) (eq. 1.49)

So eq. (1.49) of the report is right as printed (with ``dY = Y - Y*``), while (1.43) and
(1.48) carry a sign slip (they should read ``u = U^p - dU = -R^{-1} Bs^T lambda``). A fixed
point of the iteration with ``e = 0`` satisfies exactly the first-order (KKT) conditions of
the discrete problem above, so a converged G-MPSP solution is the discrete optimum and can
be compared with any NLP solver (CasADi/IPOPT) on the same transcription.

Globalisation: composite-step trust region on an exact penalty
--------------------------------------------------------------
The update above is a sequential quadratic programming (SQP) step whose Hessian is the cost
Hessian ``H = blockdiag(R_k dt_k)`` alone (the curvature of the terminal constraint is
ignored). With ``<a, b> = sum_k a_k^T R_k b_k dt_k``, ``C d = sum_k Bs_k d_k dt_k`` and
``d_G = u_G - u`` the plain step, split it (Byrd-Omojokun, Nocedal & Wright 2006, §18.5)::

    normal     n = -R^-1 Bs^T A_lambda^-1 e        (least <n, n> with C n = -e)
    tangential t = d_G - n = -P u                  (P: <.,.>-orthogonal projector on ker C)

``n`` and ``t`` are orthogonal, both from the same ``A_lambda`` factor. A trial step inside
a trust region of radius ``Delta`` is ``d = g_n n + g_t t`` with ``g_n = min(1, 0.8 Delta /
|n|)`` and ``g_t = min(1, sqrt(Delta^2 - |g_n n|^2) / |t|)``; ``Delta = inf`` gives the plain
G-MPSP step. Progress is measured by the exact penalty (merit) function::

    phi(u) = J(u) / 2 + mu |S e(u)|_2,     S = diag(1 / tol_j)  (1 where tol_j = 0)

which weighs the terminal error, in units of its tolerance, against the cost. Its predicted
reduction for ``d`` is ``pred = -(J(u + d) - J(u)) / 2 + mu (|S e| - |S (e + C d)|)`` (``J``
is quadratic, so only the constraint is linearised); ``mu`` is raised when needed so that
``pred >= 0.1 mu (|S e| - |S (e + C d)|)`` (Nocedal & Wright eq. 18.36), which keeps ``d``
a descent direction of ``phi`` whenever it reduces the linearised error. A trial is accepted
when ``ared / pred >= acceptance`` (``ared = phi(u) - phi(u + d)``), or when the new iterate
meets every tolerance and costs no more (a step below round-off of ``phi``). On acceptance
``Delta`` grows to ``3 |d|`` (ratio > 0.75) or shrinks to ``|d| / 2`` (ratio < 0.25); on
rejection ``Delta = |d| / 4`` and the next trial costs one rollout (the sensitivities and the
``A_lambda`` factor are reused; under ``jax.vmap``, where a ``lax.cond`` becomes a select, they are
recomputed at the same controls, with the same result). ``max_trials`` rejections in a row end
the solve with ``NO_PROGRESS``.

Full steps where they work (watchdog, Chamberlain, Powell, Lemarechal & Pedersen 1982,
Math. Prog. Study 16): the plain G-MPSP step converges on many problems although ``phi``
rises on the way (a fixed-point iteration is not a descent method). So plain steps are taken
while they are finite and ``phi`` (with the current ``mu``) drops below the best iterate's
value within ``watchdog`` steps; otherwise the solve goes back to that best iterate once and
continues with trust-region steps only (monotone, hence globally convergent to a stationary
point of ``phi`` under the usual assumptions). The radius adapts in the watchdog phase too:
after a poorly predicted step the next one may be truncated, and a truncated step must pass
the trust-region test (one that fails also ends the phase). The lunar problem converges with
two plain steps, as before.

Second order: the exact-Hessian step (``Options(hessian="exact")``)
-----------------------------------------------------------------
The plain step above is SQP with the cost Hessian ``M = blockdiag(R_k dt_k)`` alone. Write
the reduced (single-shooting) problem as ``min f(u) = J(u) / 2`` s.t. ``c(u) = h(x_N(u)) -
y* = 0`` with Lagrangian ``L = f + lambda^T c``; its Hessian is ``M + H_c``, ``H_c =
sum_j lambda_j d^2 c_j / du^2``. Where the optimum balances large multipliers against a
strongly curved constraint (swing-ups, manipulators, U-turns) ``H_c`` is of the size of
``M`` or larger and the plain step converges slowly or not at all. With
``hessian="exact"``:

* ``lambda`` is the least-squares multiplier at ``u``, ``argmin |grad f + C^T lambda|_{M^-1}
  = -A_lambda^-1 b_lambda`` (the same factor as the plain step), and ``H_c`` the exact Hessian
  of ``u -> lambda^T h(x_N(u))`` through the rollout by the second-order adjoint
  (:func:`output_hessian`; dense, ``N m`` square).
* In coordinates ``v = L^T d`` (``M = L L^T``, so the trust region ``|v| <= Delta`` is the same
  ``R dt`` metric) the model is ``q(v) = g^T v + 1/2 v^T B v`` with ``g = L^T u`` (the gradient
  of ``f``), ``B = I + L^-1 H_c L^-T``, and the linearised constraint ``e + C_v v`` with
  ``C_v = C L^-T``. The step is composite as above: the normal part ``v_n`` (the plain mode's
  ``n``), truncated to ``g_n v_n`` with ``g_n = min(1, 0.8 Delta / |v_n|)``, plus a tangential
  part ``Z w`` in the null space of ``C_v`` (``Z`` orthonormal, from a complete QR
  factorisation of ``C_v^T``). ``w`` solves the trust-region subproblem ``min a^T w + 1/2 w^T
  (Z^T B Z) w``, ``|w| <= sqrt(Delta^2 - |g_n v_n|^2)``, ``a = Z^T (g + g_n B v_n)``, exactly:
  in the eigenbasis of the reduced Hessian, with the Moré-Sorensen shift where it is
  indefinite (negative curvature along the constraint) or the Newton step does not fit (Moré
  & Sorensen 1983; Nocedal & Wright 2006 §4.3).
* The predicted reduction is ``pred = -q(v) + mu (|S e| - |S (e + C d)|)`` (the model now holds
  the curvature term ``1/2 d^T H_c d``, where the plain mode uses the exact change of ``J / 2``);
  ``mu`` is raised by the same rule with ``q(v)`` in place of that change, and ``ared``, the
  ratio test and the radius update are those of the plain mode.
* Second-order correction (Maratos effect): the penalty sees the error's curvature along a
  tangential step that the linearisation does not, so good steps score a low ratio. When a
  trial ``d_0``'s ratio is below 0.75, up to ``second_order_corrections`` (3) normal steps
  ``d <- d - M^-1 C^T A_lambda^-1 (e(u + d) - (e + C d_0))`` on the same factor (one rollout
  each) move the trial point back to the error the linearisation predicted for ``d_0``, and
  the corrected trial is kept where its ratio (against ``d_0``'s predicted reduction) is
  higher (Nocedal & Wright 2006 §15.6 and §18.3; Fletcher 1982, Math. Prog. Study 17).
* Every step passes the trust-region test (no watchdog phase); the first radius is the larger
  of ``|u_0|_M`` and the norm of a unit control ``sqrt(sum_k mean(diag R_k) dt_k)``. A *whole*
  step for the convergence test is the untruncated normal step plus the interior Newton
  tangential step (reduced Hessian positive definite), uncorrected. Near a solution that
  satisfies the second-order sufficient conditions these are SQP steps with the exact
  Hessian, hence locally quadratic.
* Cost per iteration: per-step Hessians of the transition and one ``N m x N (n + m)`` by
  ``N (n + m) x N m`` product for ``H_c``, a QR factorisation of order ``N m`` and a
  symmetric eigendecomposition of order ``N m - p``, i.e. ``O((N m)^3)``: milliseconds for
  ``N m`` of a few hundred. The plain mode stays the default (the lunar problem converges in
  two plain steps, at a fraction of the cost); under ``jax.vmap`` the
  correction's ``lax.cond`` becomes a select, so every batched trial pays for it.

Rank-deficient sensitivities
----------------------------
``A_lambda`` is Jacobi-scaled to unit diagonal and Cholesky-factored. Where its estimated
reciprocal condition number is below ``regularization`` (``rho``) the step uses
``A_s + rho I`` instead: ``lambda`` then minimises the cost plus ``1 / (2 rho)`` times the
squared (scaled) linearised terminal error, and an output row no control moves gets
``lambda_j = 0`` (its scale factor is 0) instead of a division by zero. Where ``A_lambda`` is
rank deficient (``rcond < singular_rcond``, e.g. a vehicle at rest, where a zero guess is a
stationary point of the terminal error: no first-order step moves it) the solver makes one
deterministic perturbation ``u <- u + perturbation (1 + max|u|) R^(-1/2) z`` (``z`` a fixed
unit-RMS pattern) and continues; ``SINGULAR`` is declared only if ``A_lambda`` is rank deficient
again at the perturbed controls (an output that no control can move).

Convergence and status
----------------------
The solve is *converged* at ``u^(i+1)`` when every output component satisfies
``|e_j| <= tol_j`` (absolute, in the output's own units, e.g. metres and m/s) **and** the step
that produced it was a whole (untruncated) G-MPSP step and negligible, ``max|u^(i+1) - u^(i)|
<= control_rtol * max|u^(i+1)| + control_atol``: then ``u^(i+1)`` satisfies the KKT conditions
above up to a residual of the order of that step (the sensitivities at ``u^(i)`` and
``u^(i+1)`` differ by O(step)). At least one update is always made, so a guess that happens
to meet the terminal constraint is still optimised. The returned control is the last
iterate; its rollout and terminal error are the ones reported. Other outcomes are
:class:`Status` ``MAX_ITERATIONS``, ``NO_PROGRESS`` (no acceptable trial step),
``SINGULAR`` (see above) and ``NONFINITE`` (NaN/inf in the rollout of the guess or in the
update). Only ``CONVERGED`` is a solution; the result of any other status is the last finite
iterate, for diagnosis only. Iterations count accepted updates, the perturbation and the
watchdog's return included.

The transition Jacobians ``Phi_k``, ``G_k`` of all N steps are computed at once by
forward-mode autodiff (``jax.jvp`` with the n + m basis tangents). By default the transition
is vectorised over the steps with ``jax.vmap``, which works for any dynamics. A problem whose
dynamics broadcast over trailing axes (``Problem(batch_last=True)``: ``x`` of shape
``(n, *B)``, ``u`` ``(m, *B)``, ``t`` ``(*B)``, as :func:`softlanding.lunar.model.dynamics`)
is evaluated on the whole trajectory at once with time as the last, contiguous axis, so XLA
CPU runs each operation of the step as one SIMD loop over the trajectory: about half the cost
of the ``jax.vmap`` layout (docs/performance.md, item 5).

Everything is traceable: the rollout and the backward recursion are ``lax.scan`` over
time, the iterations a ``lax.while_loop``, so :func:`make_solve` returns a pure function
that may itself be jitted, vmapped or embedded in a larger scan (see
:mod:`softlanding.lunar.closed_loop`). The problem size ``(N, n, m, p)`` is fixed per
compilation.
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
from softlanding.core.integrators import rk4_step
from softlanding.core.runtime import require_x64

Dynamics = Callable[[Any, jax.Array, jax.Array, Any], jax.Array]
Output = Callable[[jax.Array, Any], jax.Array]


def _is_int(v: Any) -> bool:
    """True for an integer value (``3``, ``np.int64(3)``, ``3.0``), False for ``2.7``, bools."""
    try:
        return not isinstance(v, bool) and float(v) == int(v)
    except (TypeError, ValueError, OverflowError):
        return False


HESSIANS = ("gauss", "exact")
"""Values of :attr:`Options.hessian`."""


class Status(IntEnum):
    """Outcome of a G-MPSP solve. Only ``CONVERGED`` is a solution."""

    CONVERGED = 0
    MAX_ITERATIONS = 1
    SINGULAR = 2
    NONFINITE = 3
    RUNNING = 4  # internal: never returned by a finished solve
    NO_PROGRESS = 5


@dataclass(frozen=True)
class Problem:
    """A terminal-output-constrained, control-energy optimal control problem.

    Parameters
    ----------
    dynamics : callable
        ``f(t, x, u, params) -> xdot``, pure ``jax.numpy``; ``x`` shape ``(n,)``, ``u`` shape
        ``(m,)``.
    output : callable
        ``h(x, params) -> y``, shape ``(p,)``; the constraint is ``h(x_N) = y*``.
    substeps : int
        RK4 steps per control interval in the discrete transition ``F_k`` (static).
    batch_last : bool
        ``dynamics`` also accepts trailing batch axes (``t`` of shape ``(*B)``, ``x``
        ``(n, *B)``, ``u`` ``(m, *B)``, returning ``(n, *B)``) with the same meaning per
        index: plain ``jnp`` code that indexes the leading axis (``x[0]``, ``x[3:6]``),
        concatenates along it and broadcasts the rest. Speed only (the Jacobian pass,
        module docstring); ``False`` (default) works for any dynamics.
    """

    dynamics: Dynamics
    output: Output
    substeps: int = 1
    batch_last: bool = False

    def __post_init__(self) -> None:
        if not _is_int(self.substeps) or int(self.substeps) < 1:
            raise ValueError(f"substeps must be an integer >= 1 (got {self.substeps!r})")

    def transition(self, t: Any, dt: Any, x: jax.Array, u: jax.Array, params: Any) -> jax.Array:
        """Discrete transition ``F_k(x, u)``: ``substeps`` RK4 steps over ``[t, t + dt]``."""
        h = dt / self.substeps
        for i in range(self.substeps):
            x = rk4_step(self.dynamics, t + i * h, x, u, params, h)
        return x


@dataclass(frozen=True)
class Options:
    """Solver settings fixed at compile time.

    Parameters
    ----------
    max_iterations : int
        Most control updates; also the length of the history arrays (``+1``).
    control_rtol, control_atol : float
        Update-size test for convergence (control units), see the module docstring.
    relaxation : float
        Fraction of the G-MPSP update applied, ``u <- u + relaxation (u_new - u)``; 1 is the
        plain G-MPSP step (use < 1 only for strongly nonlinear problems).
    singular_rcond : float
        Estimated reciprocal condition number (squared ratio of the smallest to the largest
        Cholesky pivot of the diagonally scaled ``A_lambda``) below which it is rank
        deficient: the solver then perturbs the controls once (``perturbation``) and
        declares ``SINGULAR`` only if ``A_lambda`` is still rank deficient there.
    unroll : int
        ``lax.scan`` unroll factor of the rollout and backward recursion (speed only).
    regularization : float
        Tikhonov term ``rho`` added to the unit-diagonal scaled ``A_lambda`` when its
        estimated reciprocal condition number is below ``rho`` (an ill-conditioned but not
        singular sensitivity); the step is then the minimiser of the cost plus a
        ``1/rho``-weighted penalty on the linearised terminal error. In [0, 1).
    perturbation : float
        Size of the deterministic control perturbation applied where ``A_lambda`` is rank
        deficient (a vehicle at rest, a zero guess), in control units times ``R^(1/2)``
        (RMS over the grid), scaled by ``1 + max|u|``. ``> 0``.
    max_trials : int
        Most trust-region trial steps per iteration before the solve stops with
        ``NO_PROGRESS``.
    acceptance : float
        Least ratio of actual to predicted merit reduction for a trial step to be accepted
        (the trust-region test ``eta``), in (0, 0.5).
    watchdog : int
        Plain G-MPSP steps taken without a merit decrease before the solver goes back to the
        best iterate and continues with trust-region steps (Chamberlain et al. 1982); 0 makes
        every step pass the trust-region test. Not used with ``hessian="exact"`` (every step
        is tested there).
    hessian : str
        ``"gauss"`` (default): the G-MPSP step of the report, whose Hessian is the cost's
        alone (fast, converges in a few steps on mildly nonlinear problems such as the lunar
        descent). ``"exact"``: the Hessian of the Lagrangian by autodiff (second order), a
        trust-region SQP step in the null space of the terminal constraint with second-order
        corrections (module docstring); for strongly nonlinear problems (swing-ups,
        manipulators, turns). Dense in the ``N m`` controls: ``O((N m)^3)`` per iteration.
    second_order_corrections : int
        Most second-order correction rollouts per trial step with ``hessian="exact"`` (0
        disables them).
    """

    max_iterations: int = 20
    control_rtol: float = 1e-5
    control_atol: float = 1e-10
    relaxation: float = 1.0
    singular_rcond: float = 1e-13
    unroll: int = 1
    regularization: float = 1e-10
    perturbation: float = 1e-3
    max_trials: int = 30
    acceptance: float = 1e-4
    watchdog: int = 10
    hessian: str = "gauss"
    second_order_corrections: int = 3

    def __post_init__(self) -> None:
        if not _is_int(self.max_iterations) or int(self.max_iterations) < 1:
            raise ValueError(
                f"max_iterations must be an integer >= 1 (got {self.max_iterations!r})"
            )
        if not _is_int(self.unroll) or int(self.unroll) < 1:
            raise ValueError(f"unroll must be an integer >= 1 (got {self.unroll!r})")
        if not 0.0 < float(self.relaxation) <= 1.0:
            raise ValueError(f"relaxation must be in (0, 1] (got {self.relaxation})")
        for name in ("control_rtol", "control_atol"):
            v = float(getattr(self, name))
            if not (np.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name} must be finite and >= 0 (got {v})")
        if not 0.0 < float(self.singular_rcond) < 1.0:
            raise ValueError(f"singular_rcond must be in (0, 1) (got {self.singular_rcond})")
        if not 0.0 <= float(self.regularization) < 1.0:
            raise ValueError(f"regularization must be in [0, 1) (got {self.regularization})")
        if not (np.isfinite(float(self.perturbation)) and float(self.perturbation) > 0.0):
            raise ValueError(f"perturbation must be finite and > 0 (got {self.perturbation})")
        if not _is_int(self.max_trials) or int(self.max_trials) < 1:
            raise ValueError(f"max_trials must be an integer >= 1 (got {self.max_trials!r})")
        if not _is_int(self.watchdog) or int(self.watchdog) < 0:
            raise ValueError(f"watchdog must be an integer >= 0 (got {self.watchdog!r})")
        if not 0.0 < float(self.acceptance) < 0.5:
            raise ValueError(f"acceptance must be in (0, 0.5) (got {self.acceptance})")
        if self.hessian not in HESSIANS:
            raise ValueError(f"hessian must be one of {', '.join(HESSIANS)} (got {self.hessian!r})")
        if self.hessian == "exact" and float(self.relaxation) != 1.0:
            raise ValueError(
                f"relaxation must be 1 with hessian='exact' (got {self.relaxation}): the trust "
                "region sizes the step"
            )
        soc = self.second_order_corrections
        if not _is_int(soc) or not 0 <= int(soc) <= 20:
            raise ValueError(
                f"second_order_corrections must be an integer in [0, 20] (got {soc!r})"
            )


class Result(NamedTuple):
    """Outcome of :func:`solve` (a pytree; arrays may be batched under ``vmap``).

    Attributes
    ----------
    t : (N + 1,) time grid [s].
    u : (N, m) control history (the solution when ``status == CONVERGED``).
    x : (N + 1, n) rollout of ``u``.
    y : (p,) terminal output ``h(x_N)``.
    error : (p,) terminal error ``y - y*``.
    cost : scalar, ``sum_k u_k^T R_k u_k dt_k``.
    status : int, a :class:`Status` value.
    iterations : int, number of control updates applied.
    multiplier : (p,) Lagrange multiplier ``lambda`` of the last update.
    history_error : (max_iterations + 1, p) terminal error of each iterate (NaN after the end).
    history_cost : (max_iterations + 1,) cost of each iterate (NaN after the end).
    """

    t: jax.Array
    u: jax.Array
    x: jax.Array
    y: jax.Array
    error: jax.Array
    cost: jax.Array
    status: jax.Array
    iterations: jax.Array
    multiplier: jax.Array
    history_error: jax.Array
    history_cost: jax.Array

    @property
    def converged(self) -> bool:
        """True when the (unbatched) result is a solution."""
        return int(self.status) == Status.CONVERGED

    @property
    def status_name(self) -> str:
        """Lower-case name of the (unbatched) status, e.g. ``"converged"``."""
        return Status(int(self.status)).name.lower()


# ----------------------------------------------------------------------------- building blocks


def rollout(
    problem: Problem, t: jax.Array, x0: jax.Array, u: jax.Array, params: Any, unroll: int = 1
) -> jax.Array:
    """States ``x_0 .. x_N`` (shape ``(N + 1, n)``) under the discrete transition."""

    def step(x, inp):
        tk, dtk, uk = inp
        xn = problem.transition(tk, dtk, x, uk, params)
        return xn, xn

    dt = jnp.diff(t)
    _, xs = jax.lax.scan(step, x0, (t[:-1], dt, u), unroll=unroll)
    return jnp.concatenate([x0[None, :], xs], axis=0)


def _jacobians_minor(
    problem: Problem, t: jax.Array, x: jax.Array, u: jax.Array, params: Any
) -> tuple[jax.Array, jax.Array]:
    """``dF_k/dx_k`` (n, n, N) and ``dF_k/du_k`` (n, m, N), time on the minor axis.

    Forward-mode Jacobians (``jax.jvp`` pushed along the n + m basis tangents, vectorised
    over the tangents with ``jax.vmap``). With ``problem.batch_last`` the transition runs on
    the whole trajectory at once, states ``(n, N)``: time is the contiguous axis and XLA CPU
    evaluates each operation of the step as one SIMD loop over it (about 2x faster than the
    time-leading layout of ``jax.vmap`` over the steps, the general path; docs/performance.md).
    """
    require_x64("softlanding.gmpsp")
    dt = jnp.diff(t)
    n, m = x.shape[1], u.shape[1]
    basis = jnp.eye(n + m, dtype=x.dtype)
    if problem.batch_last:
        tk, xk, uk = t[:-1], x[:-1].T, u.T  # (N,), (n, N), (m, N)

        def push(e: jax.Array) -> jax.Array:
            dx = jnp.broadcast_to(e[:n, None], xk.shape)
            du = jnp.broadcast_to(e[n:, None], uk.shape)
            f = lambda xx, uu: problem.transition(tk, dt, xx, uu, params)  # noqa: E731
            return jax.jvp(f, (xk, uk), (dx, du))[1]  # (n, N)

        J = jnp.swapaxes(jax.vmap(push)(basis), 0, 1)  # (n, n + m, N)
        return J[:, :n], J[:, n:]

    def jac(tk, dtk, xk, uk):
        f = lambda xx, uu: problem.transition(tk, dtk, xx, uu, params)  # noqa: E731
        cols = jax.vmap(lambda e: jax.jvp(f, (xk, uk), (e[:n], e[n:]))[1])(basis)
        return cols.T  # (n, n + m)

    J = jax.vmap(jac, out_axes=-1)(t[:-1], dt, x[:-1], u)  # (n, n + m, N)
    return J[:, :n], J[:, n:]


def discrete_jacobians(
    problem: Problem, t: jax.Array, x: jax.Array, u: jax.Array, params: Any
) -> tuple[jax.Array, jax.Array]:
    """Exact Jacobians of the transition along a trajectory (forward-mode autodiff).

    Returns
    -------
    Phi : (N, n, n)
        ``dF_k/dx_k``.
    G : (N, n, m)
        ``dF_k/du_k``.
    """
    Phi, G = _jacobians_minor(problem, t, x, u, params)
    return jnp.moveaxis(Phi, -1, 0), jnp.moveaxis(G, -1, 0)


def sensitivities(
    problem: Problem, t: jax.Array, x: jax.Array, u: jax.Array, params: Any, unroll: int = 1
) -> jax.Array:
    """Sensitivity ``Bs_k = W_{k+1} G_k / dt_k`` (shape ``(N, p, m)``) by the backward
    recursion ``W_N = dh/dx``, ``W_k = W_{k+1} Phi_k`` (discrete eqs. 1.36, 1.37, 1.39)."""
    Phi, G = _jacobians_minor(problem, t, x, u, params)
    WN = jax.jacfwd(problem.output)(x[-1], params)
    n = Phi.shape[0]
    # (N, n, n + m): one product per step, time leading for the scan
    J = jnp.moveaxis(jnp.concatenate([Phi, G], axis=1), -1, 0)

    def back(W, Jk):
        # W @ [Phi_k | G_k] as a broadcast multiply-sum: XLA CPU runs tiny matrix
        # products inside a loop far slower (about 10x) as dot kernels
        WJ = jnp.sum(W[:, :, None] * Jk[None, :, :], axis=1)
        return WJ[:, :n], WJ[:, n:]

    _, B = jax.lax.scan(back, WN, J, reverse=True, unroll=unroll)
    return B / jnp.diff(t)[:, None, None]


def output_hessian(
    problem: Problem,
    t: jax.Array,
    x: jax.Array,
    u: jax.Array,
    params: Any,
    weights: jax.Array,
    unroll: int = 1,
) -> jax.Array:
    """Hessian of ``u -> weights^T h(x_N(u))`` through the rollout, shape ``(N m, N m)``
    (controls flattened time-major), by the second-order adjoint.

    With the adjoint ``mu_N = (dh/dx)^T weights``, ``mu_k = Phi_k^T mu_{k+1}`` and the
    sensitivity ``S_k = d(x_k, u_k)/du`` (``X_0 = 0``, ``X_{k+1} = Phi_k X_k + G_k E_k``,
    ``E_k`` the selector of ``u_k``), the chain rule gives::

        H = sum_k S_k^T d^2(mu_{k+1}^T F_k)/d(x, u)^2 S_k + X_N^T d^2(weights^T h)/dx^2 X_N

    (the first-order terms are the adjoint's). The per-step Hessians are one forward-over-
    reverse pass of the transition vectorised over the steps, and the sum one matrix
    product: several times faster than ``jax.hessian`` of the rollout, which pushes ``N m``
    tangents through the whole scan (the test compares the two).
    """
    Phi, G = discrete_jacobians(problem, t, x, u, params)  # (N, n, n), (N, n, m)
    N, n, m = G.shape
    nm = N * m
    dt = jnp.diff(t)
    wsum = lambda xx: jnp.dot(weights, problem.output(xx, params))  # noqa: E731
    muN = jax.grad(wsum)(x[-1])

    def back(mu, Phik):
        return Phik.T @ mu, mu  # emits mu_{k+1} for step k

    _, mus = jax.lax.scan(back, muN, Phi, reverse=True, unroll=unroll)  # (N, n): mu_{k+1}

    def step_hessian(tk, dtk, xk, uk, mu):
        def hk(z):
            return jnp.dot(mu, problem.transition(tk, dtk, z[:n], z[n:], params))

        return jax.hessian(hk)(jnp.concatenate([xk, uk]))

    Hk = jax.vmap(step_hessian)(t[:-1], dt, x[:-1], u, mus)  # (N, n + m, n + m)
    sel = jnp.eye(nm).reshape(N, m, nm)  # E_k

    def fwd(X, inp):
        Phik, Gk, Ek = inp
        return Phik @ X + Gk @ Ek, X

    XN, Xs = jax.lax.scan(fwd, jnp.zeros((n, nm)), (Phi, G, sel), unroll=unroll)  # X_k
    S = jnp.concatenate([Xs, sel], axis=1)  # (N, n + m, nm)
    T = jnp.einsum("kab,kbj->kaj", Hk, S)
    H = jnp.einsum("kai,kaj->ij", S, T)
    HN = jax.hessian(wsum)(x[-1])
    H = H + XN.T @ HN @ XN
    return 0.5 * (H + H.T)


# outputs up to this size use the unrolled factorisation (no LAPACK custom call, so XLA CPU
# can compile the whole iteration loop into one function); larger ones use LAPACK
_UNROLLED_MAX_OUTPUTS = 12


def _cholesky(A: jax.Array) -> jax.Array:
    """Lower Cholesky factor (NaN entries when ``A`` is not positive definite)."""
    if A.shape[0] <= _UNROLLED_MAX_OUTPUTS:
        return smalllinalg.cholesky(A)
    return jnp.linalg.cholesky(A)


def _cholesky_solve(L: jax.Array, b: jax.Array) -> jax.Array:
    """Solve ``L L^T x = b``."""
    if L.shape[0] <= _UNROLLED_MAX_OUTPUTS:
        return smalllinalg.cholesky_solve(L, b)
    return jax.scipy.linalg.cho_solve((L, True), b)


def _cost(u: jax.Array, R: jax.Array, dt: jax.Array) -> jax.Array:
    if R.ndim == 2:  # diagonal weights (N, m)
        return jnp.sum(jnp.sum(R * u**2, axis=1) * dt)
    return jnp.sum(jnp.einsum("ki,kij,kj->k", u, R, u) * dt)


# ----------------------------------------------------------------------------- the solver


def _hnorm2(v: jax.Array, R: jax.Array, dt: jax.Array) -> jax.Array:
    """``||v||_R^2 = sum_k v_k^T R_k v_k dt_k`` (the metric of the trust region)."""
    return _cost(v, R, dt)


def _trust_region_subproblem(
    lam: jax.Array, a: jax.Array, radius: jax.Array
) -> tuple[jax.Array, jax.Array]:
    """Minimise ``a^T w + 1/2 sum_i lam_i w_i^2`` subject to ``|w| <= radius``.

    ``lam`` are the eigenvalues of the (reduced) model Hessian in ascending order, ``a`` the
    gradient in its eigenvector coordinates (Moré & Sorensen 1983 in the eigenbasis, Nocedal &
    Wright 2006 §4.3): the Newton step where the Hessian is positive definite and the step fits,
    else ``w(s) = -a / (lam + s)`` with the shift ``s > max(0, -lam_0)`` that puts it on the
    boundary (found by bisection, ``|w(s)|`` decreases in ``s``), else (the hard case, ``a``
    without a component along the lowest eigenvector) the shifted step plus that eigenvector
    up to the boundary. Returns ``(w, newton)``, ``newton`` true for the interior Newton step.
    """
    big = jnp.max(jnp.abs(lam))
    tiny = 1e-12 * jnp.maximum(1.0, big)
    radius = jnp.minimum(radius, 1e150)
    w_newton = -a / jnp.where(lam > 0.0, lam, 1.0)
    newton = (lam[0] > 0.0) & (jnp.linalg.norm(w_newton) <= radius)
    lo = jnp.maximum(0.0, -lam[0]) + tiny
    w_lo = -a / (lam + lo)
    n_lo = jnp.linalg.norm(w_lo)
    hard = n_lo <= radius
    # lengthen the lowest-eigenvector component (the same sign as w_lo's, against a_0) until
    # |w| = radius; w_lo[0] is small but, in floating point, not zero
    w0 = jnp.abs(w_lo[0])
    tau = jnp.sqrt(jnp.maximum(radius**2 - n_lo**2 + w0**2, 0.0)) - w0
    w_hard = w_lo.at[0].add(jnp.where(a[0] > 0.0, -tau, tau))
    # |w(hi)| <= |a| / (lam_0 + hi) <= radius
    hi = lo + jnp.linalg.norm(a) / radius + big + tiny

    def bisect(_, bracket):
        b_lo, b_hi = bracket
        mid = 0.5 * (b_lo + b_hi)
        outside = jnp.linalg.norm(a / (lam + mid)) > radius
        return jnp.where(outside, mid, b_lo), jnp.where(outside, b_hi, mid)

    _, hi = jax.lax.fori_loop(0, 100, bisect, (lo, hi))
    w = jnp.where(newton, w_newton, jnp.where(hard, w_hard, -a / (lam + hi)))
    return w, newton


def make_solve(problem: Problem, options: Options = Options()) -> Callable[..., Result]:
    """Build the pure (not yet jitted) G-MPSP solve for ``problem``.

    The returned function has the signature::

        solve(t, x0, u_guess, y_target, R, params, tol, max_iterations=None) -> Result

    with ``t`` (N + 1,), ``x0`` (n,), ``u_guess`` (N, m), ``y_target`` (p,), ``R`` either
    (N, m, m) or (N, m) for diagonal weights (symmetric positive definite; not checked here,
    see :func:`expand_weight`), ``tol`` (p,) absolute terminal tolerances, and
    ``max_iterations`` an optional traced cap ``<= options.max_iterations`` (0 returns the
    rollout of the guess with status ``MAX_ITERATIONS``). It can be jitted, vmapped and nested
    in other traced code.
    """
    K = int(options.max_iterations)
    exact = options.hessian == "exact"
    n_soc = int(options.second_order_corrections)
    trials = int(options.max_trials)
    eta = float(options.acceptance)
    relax = float(options.relaxation)
    rho = float(options.regularization)

    def solve_fn(t, x0, u_guess, y_target, R, params, tol, max_iterations=None):
        t = jnp.asarray(t, dtype=jnp.float64)
        x0 = jnp.asarray(x0, dtype=jnp.float64)
        u0 = jnp.asarray(u_guess, dtype=jnp.float64)
        y_target = jnp.asarray(y_target, dtype=jnp.float64)
        R = jnp.asarray(R, dtype=jnp.float64)
        tol = jnp.asarray(tol, dtype=jnp.float64)
        cap = K if max_iterations is None else jnp.minimum(max_iterations, K)
        dt = jnp.diff(t)
        # diagonal weights (N, m) stay elementwise; full (N, m, m) are inverted once
        Rinv = 1.0 / R if R.ndim == 2 else jnp.linalg.inv(R)
        Rdiag = R if R.ndim == 2 else jnp.diagonal(R, axis1=1, axis2=2)
        p = y_target.shape[0]
        # merit: terminal error in units of its tolerance (1 where a tolerance is 0)
        scale = 1.0 / jnp.where(tol > 0.0, tol, 1.0)
        # deterministic perturbation pattern (fixed seed: the same on every call), unit RMS
        z = np.random.default_rng(20150101).standard_normal(u0.shape)
        z = jnp.asarray(z / np.sqrt(np.mean(z**2)))
        pattern = options.perturbation * z / jnp.sqrt(Rdiag)
        N, m = u0.shape
        nm = N * m
        if exact:
            if nm <= p:
                raise ValueError(
                    f"hessian='exact' needs more controls than terminal outputs "
                    f"(N m = {nm}, p = {p})"
                )
            # trust-region metric M = blockdiag(R_k dt_k) = L L^T, coordinates v = L^T d
            if R.ndim == 2:
                Lk = jnp.sqrt(R * dt[:, None])  # (N, m)
                Linv = None
            else:
                Lk = jnp.linalg.cholesky(R * dt[:, None, None])  # (N, m, m), lower
                Linv = jnp.linalg.inv(Lk)
        else:
            Lk = Linv = None

        def to_v(d):
            """``L^T d`` (N, m)."""
            return Lk * d if Linv is None else jnp.einsum("kai,ka->ki", Lk, d)

        def to_d(v):
            """``L^-T v`` (N, m)."""
            return v / Lk if Linv is None else jnp.einsum("kia,ki->ka", Linv, v)

        def evaluate(u):
            xs = rollout(problem, t, x0, u, params, options.unroll)
            y = problem.output(xs[-1], params)
            return xs, y, y - y_target

        def apply_C(Bs, v):
            """Linearised output change ``sum_k Bs_k v_k dt_k`` (eq. 1.38)."""
            return jnp.einsum("kpi,ki,k->p", Bs, v, dt)

        def linear_steps(xs, u, e):
            """The full G-MPSP step, its normal part and the rank test (module docstring)."""
            Bs = sensitivities(problem, t, xs, u, params, options.unroll)  # (N, p, m)
            if Rinv.ndim == 2:
                RiBt = Rinv[:, :, None] * jnp.swapaxes(Bs, 1, 2)  # R^-1 Bs^T, (N, m, p)
            else:
                RiBt = jnp.einsum("kij,kpj->kip", Rinv, Bs)
            A = jnp.einsum("kpi,kiq,k->pq", Bs, RiBt, dt)
            A = 0.5 * (A + A.T)
            b = jnp.einsum("kpi,ki,k->p", Bs, u, dt)
            d = jnp.sqrt(jnp.abs(jnp.diag(A)))
            ok_d = jnp.all(d > 0.0)
            dinv = jnp.where(d > 0.0, 1.0 / jnp.where(d > 0.0, d, 1.0), 0.0)
            As = A * dinv[:, None] * dinv[None, :]
            # Cholesky of the scaled (unit-diagonal) matrix: fails (NaN) or has a tiny pivot
            # when A_lambda is singular; rcond ~ (min pivot / max pivot)^2
            L = _cholesky(As)
            piv = jnp.diag(L)
            rcond = (jnp.min(piv) / jnp.max(piv)) ** 2
            good = ok_d & jnp.all(jnp.isfinite(L)) & (rcond >= options.singular_rcond)
            deficient = ~good
            # ill-conditioned: Tikhonov-regularised factor (a row no control moves gets
            # lambda_j = 0 there, through dinv_j = 0)
            regularize = deficient | ~(rcond >= rho)
            L_reg = _cholesky(As + rho * jnp.eye(p))
            L_use = jnp.where(regularize, L_reg, L)
            L_use = jnp.where(jnp.all(jnp.isfinite(L_use)), L_use, jnp.eye(p))
            lam = dinv * _cholesky_solve(L_use, dinv * (e - b))
            u_gmpsp = -jnp.einsum("kip,p->ki", RiBt, lam)
            lam_n = dinv * _cholesky_solve(L_use, dinv * e)
            full = relax * (u_gmpsp - u)  # the plain (relaxed) G-MPSP step
            normal = -relax * jnp.einsum("kip,p->ki", RiBt, lam_n)
            factor = (RiBt, dinv, L_use, lam - lam_n)
            return Bs, lam, u_gmpsp, full, normal, deficient, factor

        def min_norm_step(factor, r):
            """Least ``<d, d>`` with ``C d = -r`` (the normal step for an error ``r``)."""
            RiBt, dinv, L_use, _ = factor
            return -jnp.einsum("kip,p->ki", RiBt, dinv * _cholesky_solve(L_use, dinv * r))

        def exact_terms(xs, u, Bs, normal, factor):
            """Second-order model of the exact-Hessian step (module docstring): eigenbasis
            ``E`` of the reduced Hessian, its eigenvalues and the model's coefficients."""
            # least-squares multiplier at u; H_c by the second-order adjoint
            Hc = output_hessian(problem, t, xs, u, params, factor[3], options.unroll)
            Bsd = Bs * dt[:, None, None]
            if Linv is None:
                li = (1.0 / Lk).reshape(nm)
                Bh = jnp.eye(nm) + Hc * li[:, None] * li[None, :]
                Ch = (Bsd / Lk[:, None, :]).transpose(1, 0, 2).reshape(p, nm)
            else:
                H4 = Hc.reshape(N, m, N, m)
                Bh = jnp.eye(nm) + jnp.einsum("kia,kalb,ljb->kilj", Linv, H4, Linv).reshape(nm, nm)
                Ch = jnp.einsum("kpa,kja->pkj", Bsd, Linv).reshape(p, nm)
            Bh = 0.5 * (Bh + Bh.T)
            Q, _ = jnp.linalg.qr(Ch.T, mode="complete")
            Z = Q[:, p:]  # orthonormal basis of the null space of the linearised constraint
            lam_r, Qr = jnp.linalg.eigh(Z.T @ Bh @ Z)
            E = Z @ Qr
            vn = to_v(normal).reshape(nm)
            g = to_v(u).reshape(nm)  # gradient of J / 2 in the v coordinates
            Bvn = Bh @ vn
            return (E, lam_r, E.T @ g, E.T @ Bvn, g @ vn, vn @ Bvn, vn)

        def conclude(
            step, u_t, xs_t, y_t, e_t, finite, dj, c1, pred, ratio, delta, mu_n, perturb, whole,
            trusted,
        ):  # fmt: skip
            """Accept or reject a trial (ratio test, or a trusted whole step), update the
            radius and test convergence; shared by both step kinds. ``dj`` is the change of
            ``J / 2``, ``c1`` its new value, ``whole`` an untruncated step."""
            du = jnp.max(jnp.abs(step))
            small = du <= options.control_rtol * jnp.max(jnp.abs(u_t)) + options.control_atol
            within = jnp.all(jnp.abs(e_t) <= tol)
            noise = within & ((dj <= 0.0) | small)  # feasible and no worse: past the merit
            tested = ((pred > 0.0) & (ratio >= eta)) | noise
            accept = finite & (perturb | trusted | tested)
            dnorm = jnp.sqrt(_hnorm2(step, R, dt))
            delta_n = jnp.where(
                accept,
                jnp.where(
                    (ratio > 0.75) | noise | perturb,
                    jnp.maximum(delta, 3.0 * dnorm),
                    jnp.where(ratio < 0.25, 0.5 * dnorm, delta),
                ),
                # a non-finite trial (whose step norm may be NaN) shrinks the radius
                0.25
                * jnp.where(
                    finite, dnorm, jnp.where(jnp.isfinite(dnorm), jnp.minimum(delta, dnorm), delta)
                ),
            )
            converged = accept & ~perturb & whole & small & within
            merit_n = c1 + mu_n * jnp.linalg.norm(scale * e_t)
            return (u_t, xs_t, y_t, e_t, accept, converged, delta_n, mu_n, merit_n, pred)

        def trial(u, e, Bs, u_gmpsp, full, normal, delta, mu, perturb, trusting):
            """One trust-region trial from ``u`` (or the perturbation, when ``perturb``)."""
            tang = full - normal
            nn = jnp.sqrt(_hnorm2(normal, R, dt))
            nt = jnp.sqrt(_hnorm2(tang, R, dt))
            gn = jnp.where(nn <= 0.8 * delta, 1.0, 0.8 * delta / jnp.where(nn > 0, nn, 1.0))
            rem = jnp.sqrt(jnp.maximum(delta**2 - (gn * nn) ** 2, 0.0))
            gt = jnp.where(nt <= rem, 1.0, rem / jnp.where(nt > 0, nt, 1.0))
            whole = (gn == 1.0) & (gt == 1.0)
            u_whole = u + full  # the very expression of the plain G-MPSP update
            amp = 1.0 + jnp.max(jnp.abs(u))
            u_t = jnp.where(
                perturb, u + amp * pattern, jnp.where(whole, u_whole, u + gn * normal + gt * tang)
            )
            step = u_t - u
            xs_t, y_t, e_t = evaluate(u_t)
            finite = jnp.all(jnp.isfinite(xs_t)) & jnp.all(jnp.isfinite(u_t))
            c0, c1 = 0.5 * _cost(u, R, dt), 0.5 * _cost(u_t, R, dt)
            dj = c1 - c0
            nse = jnp.linalg.norm(scale * e)
            lin = jnp.linalg.norm(scale * (e + apply_C(Bs, step)))
            vred = nse - lin
            mu_n = jnp.where(vred > 0.0, jnp.maximum(mu, dj / (0.9 * vred)), mu)
            pred = -dj + mu_n * vred
            ared = (c0 + mu_n * nse) - (c1 + mu_n * jnp.linalg.norm(scale * e_t))
            ratio = jnp.where(pred > 0.0, ared / jnp.where(pred > 0.0, pred, 1.0), -1.0)
            return conclude(
                step, u_t, xs_t, y_t, e_t, finite, dj, c1, pred, ratio, delta, mu_n, perturb,
                whole, trusting & whole,
            )  # fmt: skip

        def trial_exact(u, e, Bs, normal, factor, ex, delta, mu, perturb):
            """One trust-region trial of the exact-Hessian step (module docstring), with
            second-order corrections; the same returns as :func:`trial`."""
            E, lam_r, a0, a1, s_gn, s_nn, vn = ex
            nn = jnp.sqrt(_hnorm2(normal, R, dt))
            gn = jnp.where(nn <= 0.8 * delta, 1.0, 0.8 * delta / jnp.where(nn > 0, nn, 1.0))
            rem = jnp.sqrt(jnp.maximum(delta**2 - (gn * nn) ** 2, 0.0))
            a = a0 + gn * a1
            w, newton = _trust_region_subproblem(lam_r, a, rem)
            # model of J / 2 + lambda^T e along v = gn vn + E w (E^T B E = diag(lam_r))
            q = gn * s_gn + a @ w + 0.5 * gn**2 * s_nn + 0.5 * jnp.sum(lam_r * w**2)
            step_d = to_d((gn * vn + E @ w).reshape(N, m))
            amp = 1.0 + jnp.max(jnp.abs(u))
            u_t = jnp.where(perturb, u + amp * pattern, u + step_d)
            step = u_t - u
            xs_t, y_t, e_t = evaluate(u_t)
            c0 = 0.5 * _cost(u, R, dt)
            nse = jnp.linalg.norm(scale * e)
            e_lin = e + apply_C(Bs, step)
            vred = nse - jnp.linalg.norm(scale * e_lin)
            mu_n = jnp.where(vred > 0.0, jnp.maximum(mu, q / (0.9 * vred)), mu)
            mu_n = jnp.where(perturb | ~jnp.isfinite(mu_n), mu, mu_n)
            pred = -q + mu_n * vred

            def ratio_of(u_, e_):
                ared = (c0 + mu_n * nse) - (
                    0.5 * _cost(u_, R, dt) + mu_n * jnp.linalg.norm(scale * e_)
                )
                return jnp.where(pred > 0.0, ared / jnp.where(pred > 0.0, pred, 1.0), -1.0)

            ratio = ratio_of(u_t, e_t)
            # second-order correction (Nocedal & Wright §15.6): take the error's curvature
            # out of the trial point with normal steps on the same factor, one rollout each
            need = ~perturb & (ratio < 0.75) & (pred > 0.0) & (n_soc > 0)

            def correct(state):
                def once(_, st):
                    u_s, _xs, _y, e_s = st
                    u_s = u_s + min_norm_step(factor, e_s - e_lin)
                    return (u_s, *evaluate(u_s))

                return jax.lax.fori_loop(0, n_soc, once, state)

            state = (u_t, xs_t, y_t, e_t)
            u_s, xs_s, y_s, e_s = jax.lax.cond(need, correct, lambda st: st, state)
            ratio_s = ratio_of(u_s, e_s)
            use = need & jnp.all(jnp.isfinite(xs_s)) & jnp.all(jnp.isfinite(u_s))
            use = use & (ratio_s > ratio)
            u_t = jnp.where(use, u_s, u_t)
            xs_t = jnp.where(use, xs_s, xs_t)
            y_t = jnp.where(use, y_s, y_t)
            e_t = jnp.where(use, e_s, e_t)
            ratio = jnp.where(use, ratio_s, ratio)
            finite = jnp.all(jnp.isfinite(xs_t)) & jnp.all(jnp.isfinite(u_t))
            c1 = 0.5 * _cost(u_t, R, dt)
            whole = (gn == 1.0) & newton & ~use
            return conclude(
                u_t - u, u_t, xs_t, y_t, e_t, finite, c1 - c0, c1, pred, ratio, delta, mu_n,
                perturb, whole, jnp.bool_(False),
            )  # fmt: skip

        xs0, y0, e0 = evaluate(u0)
        hist_e = jnp.full((K + 1, p), jnp.nan).at[0].set(e0)
        hist_c = jnp.full((K + 1,), jnp.nan).at[0].set(_cost(u0, R, dt))
        status0 = jnp.where(
            jnp.all(jnp.isfinite(xs0)),
            jnp.where(cap <= 0, Status.MAX_ITERATIONS, Status.RUNNING),
            Status.NONFINITE,
        ).astype(jnp.int32)
        watch = 0 if exact else int(options.watchdog)
        # first trust radius: inf (plain G-MPSP steps); with the exact Hessian the larger of
        # the guess's norm and the norm of a unit control, sqrt(sum_k mean(diag R_k) dt_k)
        delta0 = (
            jnp.maximum(jnp.sqrt(_cost(u0, R, dt)), jnp.sqrt(jnp.sum(jnp.mean(Rdiag, 1) * dt)))
            if exact
            else jnp.float64(jnp.inf)
        )
        # watchdog checkpoint: best iterate (u, xs, y, e), its half cost and scaled error
        best0 = (u0, xs0, y0, e0, 0.5 * _cost(u0, R, dt), jnp.linalg.norm(scale * e0))
        carry0 = (
            jnp.int32(0), u0, xs0, y0, e0, jnp.zeros(p), status0, hist_e, hist_c,
            delta0, jnp.float64(0.0), jnp.bool_(False),
            jnp.bool_(watch > 0), jnp.int32(0), best0,
        )  # fmt: skip

        def cond(c):
            return c[6] == Status.RUNNING

        def linearise(xs, u, e, perturbed):
            """The G-MPSP step at ``u`` and what it means for the iteration."""
            Bs, lam, u_gmpsp, full, normal, deficient, factor = linear_steps(xs, u, e)
            singular = deficient & perturbed
            perturb = deficient & ~perturbed
            finite_upd = jnp.all(jnp.isfinite(full)) & jnp.all(jnp.isfinite(lam))
            ex = ()
            if exact:
                ex = exact_terms(xs, u, Bs, normal, factor)
                finite_upd &= jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in ex]))
            else:
                factor = ()
            finite_upd = perturb | finite_upd
            return (Bs, lam, u_gmpsp, full, normal, singular, perturb, finite_upd, factor, ex)

        def body(c, lin, k):
            """One trial of iteration ``it`` (the ``k``-th from the same linearisation).

            Returns the next carry and whether the trial ended the iteration (accepted, or no
            further trial is allowed); otherwise only the radius and penalty change and the
            next trial reuses ``lin``. While trusting there is exactly one trial: a whole step
            passes if finite, a truncated one must pass the test, and a failed one sends the
            solve back to the watchdog checkpoint."""
            it, u, xs, y, e, lam_old, _, he, hc, delta, mu, perturbed, trusting, wd, best = c
            Bs, lam, u_gmpsp, full, normal, singular, perturb, finite_upd, factor, ex = lin
            first = k == 0
            if exact:
                res = trial_exact(u, e, Bs, normal, factor, ex, delta, mu, first & perturb)
            else:
                res = trial(
                    u, e, Bs, u_gmpsp, full, normal, delta, mu, first & perturb, first & trusting
                )
            u_n, xs_n, y_n, e_n, accept, converged, delta_n, mu_n, merit_n, pred = res
            retry = (~accept) & (k + 1 < trials) & ~singular & finite_upd & ~trusting
            back_nonfinite = trusting & ~accept & ~singular & finite_upd
            # watchdog (Chamberlain et al. 1982): progress is measured against the checkpoint
            merit_best = best[4] + mu_n * best[5]
            improved = perturb | (merit_n <= merit_best - eta * jnp.maximum(pred, 0.0))
            wd_n = jnp.where(improved, 0, wd + 1)
            back = trusting & ~converged & (back_nonfinite | (accept & (wd_n >= watch)))
            u_n = jnp.where(back, best[0], u_n)
            xs_n = jnp.where(back, best[1], xs_n)
            y_n = jnp.where(back, best[2], y_n)
            e_n = jnp.where(back, best[3], e_n)
            accept = accept | back
            delta_n = jnp.where(back, jnp.inf, delta_n)
            apply = accept & ~singular & finite_upd
            it_n = jnp.where(apply, it + 1, it)
            status = jnp.where(
                retry,
                Status.RUNNING,
                jnp.where(
                    singular,
                    Status.SINGULAR,
                    jnp.where(
                        ~finite_upd,
                        Status.NONFINITE,
                        jnp.where(
                            ~apply,
                            Status.NO_PROGRESS,
                            jnp.where(
                                converged,
                                Status.CONVERGED,
                                jnp.where(it_n >= cap, Status.MAX_ITERATIONS, Status.RUNNING),
                            ),
                        ),
                    ),
                ),
            ).astype(jnp.int32)
            u_o = jnp.where(apply, u_n, u)
            xs_o = jnp.where(apply, xs_n, xs)
            y_o = jnp.where(apply, y_n, y)
            e_o = jnp.where(apply, e_n, e)
            lam_o = jnp.where(apply & ~perturb, lam, lam_old)
            he = jnp.where(apply, he.at[it_n].set(e_n), he)
            hc = jnp.where(apply, hc.at[it_n].set(_cost(u_n, R, dt)), hc)
            take = apply & improved & ~back
            best_n = jax.tree_util.tree_map(
                lambda a, b: jnp.where(take, a, b),
                (u_n, xs_n, y_n, e_n, 0.5 * _cost(u_n, R, dt), jnp.linalg.norm(scale * e_n)),
                best,
            )
            # a rejected trial carries its radius and penalty to the next one
            delta_o = jnp.where(apply | retry, delta_n, delta)
            mu_o = jnp.where(apply | retry, mu_n, mu)
            out = (
                it_n, u_o, xs_o, y_o, e_o, lam_o, status, he, hc, delta_o, mu_o,
                perturb & apply, trusting & ~back, jnp.where(apply, wd_n, wd), best_n,
            )  # fmt: skip
            return out, ~retry

        def loop_body(gc):
            # the linearisation is recomputed only after an iteration has ended
            c, lin, k, fresh = gc
            lin = jax.lax.cond(fresh, lambda: linearise(c[2], c[1], c[4], c[11]), lambda: lin)
            c_n, ended = body(c, lin, k)
            return c_n, lin, jnp.where(ended, 0, k + 1), ended

        # One flat loop, one trial per pass: XLA CPU compiles a flat loop as one function
        # (docs/performance.md), and a trial loop nested in the iteration loop, or a plain-phase
        # loop followed by a globalised one (even one that runs zero times), made the lunar
        # solve measurably slower. While the watchdog trusts plain steps every pass is one
        # linearisation and one trial, the plain G-MPSP iteration; a rejected trust-region
        # trial keeps the linearisation for the next pass (one rollout per trial). Under
        # jax.vmap the cond below becomes a select, so a batched pass always linearises: a
        # rejected trial then costs a linearisation too (the lunar guidance never rejects one).
        lin0 = jax.tree_util.tree_map(
            jnp.zeros_like, jax.eval_shape(linearise, xs0, u0, e0, jnp.bool_(False))
        )
        out = jax.lax.while_loop(
            lambda gc: cond(gc[0]), loop_body, (carry0, lin0, jnp.int32(0), jnp.bool_(True))
        )[0]
        it, u, xs, y, e, lam, status, he, hc = out[:9]
        return Result(
            t=t,
            u=u,
            x=xs,
            y=y,
            error=e,
            cost=_cost(u, R, dt),
            status=status,
            iterations=it,
            multiplier=lam,
            history_error=he,
            history_cost=hc,
        )

    return solve_fn


@functools.lru_cache(maxsize=64)
def _jitted(problem: Problem, options: Options) -> Callable[..., Result]:
    return jax.jit(make_solve(problem, options))


def solve(
    problem: Problem,
    t: Any,
    x0: Any,
    u_guess: Any,
    y_target: Any,
    R: Any,
    params: Any = None,
    tol: Any = 1e-6,
    options: Options = Options(),
) -> Result:
    """Solve a G-MPSP problem (jit-compiled once per problem, options and array shapes).

    Parameters
    ----------
    problem : Problem
        Dynamics, output and substeps.
    t : array_like, shape (N + 1,)
        Strictly increasing time grid [s].
    x0 : array_like, shape (n,)
        Initial state.
    u_guess : array_like, shape (N, m)
        Initial control history.
    y_target : array_like, shape (p,)
        Desired terminal output ``y*``.
    R : array_like, shape (N, m, m), (N, m), (m, m) or (m,)
        Control weight: per interval full or diagonal, or constant full or diagonal.
        Must be symmetric positive definite. When ``N == m`` a square array is read as one
        constant full matrix; pass per-interval diagonals as ``(N, m, m)`` there (e.g.
        ``np.stack([np.diag(r) for r in R])``).
    params : pytree, optional
        Passed to ``dynamics`` and ``output``.
    tol : float or array_like, shape (p,)
        Absolute terminal tolerance per output component (output units).
    options : Options
        Compile-time settings.

    Returns
    -------
    Result
        Check ``result.converged`` (or ``result.status``) before using ``result.u``.

    Raises
    ------
    ValueError
        On inconsistent shapes (``dynamics`` and ``output`` are traced once on the shapes of
        ``x0`` and ``u_guess`` to check them against each other and ``y_target``), a
        non-increasing grid, non-finite inputs or an ``R`` that is not symmetric positive
        definite. A dynamics function that indexes a control component beyond ``m`` is not
        detected (JAX clamps out-of-range indices).
    """
    t_np = np.asarray(t, dtype=float)
    u_np = np.asarray(u_guess, dtype=float)
    x0_np = np.asarray(x0, dtype=float)
    y_np = np.atleast_1d(np.asarray(y_target, dtype=float))
    if t_np.ndim != 1 or t_np.size < 2:
        raise ValueError(f"t must be a 1-D grid of N + 1 >= 2 times (got shape {t_np.shape})")
    if not np.all(np.diff(t_np) > 0):
        raise ValueError("t must be strictly increasing")
    N = t_np.size - 1
    if u_np.ndim != 2 or u_np.shape[0] != N:
        raise ValueError(f"u_guess must have shape (N={N}, m) (got {u_np.shape})")
    m = u_np.shape[1]
    Rm = expand_weight(R, N, m)
    _check_shapes(problem, x0_np, u_np, y_np, params)
    try:
        tol_np = np.broadcast_to(np.asarray(tol, dtype=float), y_np.shape).copy()
    except ValueError:
        raise ValueError(
            f"tol must be a scalar or have the output's shape {y_np.shape} (got {np.shape(tol)})"
        ) from None
    for name, arr in (("t", t_np), ("x0", x0_np), ("u_guess", u_np), ("y_target", y_np)):
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be finite")
    if np.any(tol_np < 0) or not np.all(np.isfinite(tol_np)):
        raise ValueError("tol must be finite and >= 0")
    return _jitted(problem, options)(t_np, x0_np, u_np, y_np, Rm, params, tol_np)


def _check_shapes(
    problem: Problem, x0: np.ndarray, u: np.ndarray, y: np.ndarray, params: Any
) -> None:
    """Trace ``dynamics`` and ``output`` on the given shapes (no computation; cached per
    problem, shapes and parameter structure); a ValueError names the argument whose shape does
    not fit."""
    if x0.ndim != 1:
        raise ValueError(f"x0 must be a 1-D state (n,) (got shape {x0.shape})")
    n, m = x0.shape[0], u.shape[1]
    leaves, treedef = jax.tree_util.tree_flatten(params)
    try:  # as the jitted solve sees them: abstract arrays of these shapes and dtypes
        avals = tuple((np.shape(leaf), np.dtype(jnp.result_type(leaf)).str) for leaf in leaves)
        shape = _model_output_shape(problem, n, m, treedef, avals)
    except TypeError:  # a leaf JAX cannot trace; the solve itself will say so
        return
    if y.shape != shape:
        raise ValueError(f"y_target must have the output's shape {shape} (got {y.shape})")


@functools.lru_cache(maxsize=256)
def _model_output_shape(
    problem: Problem, n: int, m: int, treedef: Any, avals: tuple[tuple[tuple, str], ...]
) -> tuple[int, ...]:
    """Output shape ``(p,)`` of ``problem`` for states ``(n,)``, controls ``(m,)`` and
    parameters of structure ``treedef`` and leaves ``avals``; ValueError if ``dynamics`` or
    ``output`` does not fit those shapes (errors are not cached)."""

    def first_line(exc: Exception) -> str:
        return (str(exc).strip().splitlines() or [type(exc).__name__])[0]

    f64 = jnp.float64
    ps = jax.tree_util.tree_unflatten(treedef, [jax.ShapeDtypeStruct(s, d) for s, d in avals])
    xs, us, ts = (jax.ShapeDtypeStruct(shape, f64) for shape in ((n,), (m,), ()))
    try:
        xdot = jax.eval_shape(problem.dynamics, ts, xs, us, ps)
    except Exception as exc:  # the user's function: any error is a shape/usage error here
        raise ValueError(
            f"dynamics failed for x0 of shape ({n},) and u_guess rows of shape ({m},): "
            f"{first_line(exc)}"
        ) from None
    if getattr(xdot, "shape", None) != (n,):
        raise ValueError(
            f"dynamics must return the state derivative, shape ({n},) like x0 "
            f"(got {getattr(xdot, 'shape', type(xdot).__name__)})"
        )
    try:
        yo = jax.eval_shape(problem.output, xs, ps)
    except Exception as exc:
        raise ValueError(f"output failed for x0 of shape ({n},): {first_line(exc)}") from None
    shape = getattr(yo, "shape", None)
    if shape is None or len(shape) != 1:
        raise ValueError(f"output must return a 1-D array (p,) (got shape {shape})")
    return tuple(shape)


def expand_weight(R: Any, N: int, m: int) -> np.ndarray:
    """Return the control weight per interval, validated: ``(N, m)`` when diagonal, else
    ``(N, m, m)``.

    Accepts a scalar, ``(m,)`` (constant diagonal), ``(m, m)`` (constant full), ``(N, m)``
    (diagonal per interval) or ``(N, m, m)``; shapes are matched in that order (so with
    ``N == m`` a square array is a constant full matrix). Diagonal weights are kept diagonal,
    which the solver applies elementwise (cheaper than inverting ``N`` matrices).
    """
    R = np.asarray(R, dtype=float)
    if R.ndim == 0:
        R = np.full((N, m), float(R))
    elif R.shape == (m,):
        R = np.broadcast_to(R, (N, m))
    elif R.shape == (m, m):
        R = np.broadcast_to(R, (N, m, m))
    elif R.shape not in ((N, m), (N, m, m)):
        raise ValueError(f"R must have shape (N, m, m), (N, m), (m, m) or (m,) (got {R.shape})")
    R = np.array(R)
    if not np.all(np.isfinite(R)):
        raise ValueError("R must be finite")
    if R.ndim == 2:
        if np.min(R) <= 0:
            raise ValueError("R must be positive definite at every time step")
        return R
    if not np.allclose(R, np.swapaxes(R, 1, 2), rtol=1e-12, atol=0.0):
        raise ValueError("R must be symmetric")
    if np.min(np.linalg.eigvalsh(R)) <= 0:
        raise ValueError("R must be positive definite at every time step")
    return R
