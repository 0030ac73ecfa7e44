"""Single-layer RBF networks and their weight update, eqs. (1.7), (1.12)-(1.27).

One network per inner-loop channel (roll, pitch, yaw), all sharing one input vector ``z`` and one
set of ``p`` centres, so ``Phi`` (p,) and ``G = dPhi/dz`` (p, n) are computed once per step (``G``
by forward-mode autodiff). Weights ``W`` have shape (3, p): ``d_hat = W @ Phi`` (eq. 1.12).

Basis, eq. (1.7) with its sign typo fixed (the report prints a positive exponent, which grows
without bound and is not a radial basis)::

    Phi_j(z) = exp( -|S^{-1} z - c_j|^2 / (2 sigma^2) )

Weight update, eq. (1.25), derived in docs/assumptions.md::

    W_dot_i = A^{-1} ( beta_i e_i Phi + G_dot Theta G^T W_tilde_i ),
    A = I_p / gamma + G Theta G^T,     W_tilde_i = Phi (d_est_i - d_hat_i) / (Phi^T Phi)   (1.23)

``A^{-1}`` is never formed: by the Woodbury identity
``A^{-1} X = gamma X - gamma^2 G (Theta^{-1} + gamma G^T G)^{-1} G^T X`` (n x n solve, n = dim z).

Rules (static ``rule``):

* ``"paper"``: exactly (1.25). Ill-posed where ``Phi^T Phi -> 0`` (input far from all centres:
  ``|W_tilde|`` grows like ``1/|Phi|``) and it has no leakage, so noise drifts the weights; the
  failure is shown in ``tests/quadrotor/test_rbf.py``.
* ``"robust"`` (default): (1.25) with the residual ``d_est - d_hat`` low-pass filtered (time
  constant ``tau_res``; the raw EKF-derived ``d_est`` is white-noise dominated, and its product with
  the equally noisy ``G_dot`` has a non-zero mean that drives the weights, shown in the tests),
  a regularised pseudo-inverse ``Phi/(Phi^T Phi + delta)``, a
  sigma-modification leakage ``-sigma W`` inside the bracket, and projection of each channel's
  weights onto the ball ``|W_i| <= w_max`` after each step.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.core.smalllinalg import mm, spd_solve


class RBFParams(NamedTuple):
    """Network and update parameters.

    Attributes
    ----------
    centers : (p, n) centres in scaled input units.  input_scale : (n,) physical scale of each
    input (z is divided by it).  width : sigma of the Gaussians (scaled units).  gamma : learning
    rate.  beta : (3,) error weights.  theta : (n,) diagonal of Theta (directional learning).
    sigma_mod : leakage [1/s] (robust rule).  w_max : weight-norm bound (robust rule).
    delta : pseudo-inverse regularisation (robust rule).
    """

    centers: jax.Array
    input_scale: jax.Array
    width: jax.Array
    gamma: jax.Array
    beta: jax.Array
    theta: jax.Array
    sigma_mod: jax.Array
    w_max: jax.Array
    delta: jax.Array


def grid_centers(levels: int, n: int, half_span: float = 1.0) -> np.ndarray:
    """Centres on a regular grid of ``levels`` points per input in ``[-half_span, half_span]``."""
    axis = np.linspace(-half_span, half_span, levels)
    mesh = np.meshgrid(*([axis] * n), indexing="ij")
    return np.stack([m.ravel() for m in mesh], axis=1)


def basis(z: jax.Array, rp: RBFParams) -> jax.Array:
    """RBF basis ``Phi(z)`` (p,), eq. (1.7) with the negative exponent."""
    diff = z / rp.input_scale - rp.centers
    return jnp.exp(-jnp.sum(diff * diff, axis=1) / (2.0 * rp.width**2))


def features(z: jax.Array, rp: RBFParams) -> tuple[jax.Array, jax.Array]:
    """``Phi`` (p,) and ``G = dPhi/dz`` (p, n) by forward-mode autodiff (n tangents)."""

    def f(zz):
        phi = basis(zz, rp)
        return phi, phi

    jac, phi = jax.jacfwd(f, has_aux=True)(z)
    return phi, jac


def woodbury_apply(G: jax.Array, theta: jax.Array, gamma: jax.Array, X: jax.Array) -> jax.Array:
    """``(I_p/gamma + G diag(theta) G^T)^{-1} X`` via the Woodbury identity.

    Parameters
    ----------
    G : (p, n).  theta : (n,) > 0.  gamma : > 0.  X : (p, k).

    Only an n x n system is solved:
    ``gamma X - gamma^2 G (diag(1/theta) + gamma G^T G)^{-1} G^T X``.
    """
    small = jnp.diag(1.0 / theta) + gamma * mm(G.T, G)
    return gamma * X - gamma**2 * mm(G, spd_solve(small, mm(G.T, X)))


def weight_rate(
    W: jax.Array,
    e: jax.Array,
    phi: jax.Array,
    G: jax.Array,
    G_dot: jax.Array,
    resid: jax.Array,
    rp: RBFParams,
    rule: str = "robust",
) -> jax.Array:
    """Weight derivative ``W_dot`` (3, p), eq. (1.25) (``rule='paper'``) or its robust variant.

    Parameters
    ----------
    W : (3, p) current weights.  e : (3,) observer errors ``e_i = x_i - x_a,i`` (eq. 1.10) in the
    rate channels [rad/s].  phi : (p,).  G, G_dot : (p, n) ``dPhi/dz`` and its time derivative.
    resid : (3,) ``d_est - d_hat`` [rad/s^2] with ``d_est`` the EKF-derived estimate, eq. (2.9)
    (the robust rule passes it low-pass filtered, see the controller).
    """
    pp = jnp.sum(phi * phi)
    denom = pp if rule == "paper" else pp + rp.delta
    W_tilde = resid[:, None] * phi[None, :] / denom  # (3, p), eq. (1.23)
    directional = mm(G_dot, rp.theta[:, None] * mm(G.T, W_tilde.T)).T  # (3, p)
    bracket = (rp.beta * e)[:, None] * phi[None, :] + directional
    W_dot = woodbury_apply(G, rp.theta, rp.gamma, bracket.T).T
    if rule != "paper":
        W_dot = W_dot - rp.sigma_mod * W
    return W_dot


def project(W: jax.Array, w_max: jax.Array) -> jax.Array:
    """Radial projection of each row of ``W`` onto ``|W_i| <= w_max``."""
    norm = jnp.sqrt(jnp.sum(W * W, axis=1, keepdims=True) + 1e-300)
    return W * jnp.minimum(1.0, w_max / norm)
