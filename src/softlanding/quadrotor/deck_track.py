"""Deck tracking for the moving-deck scenario: a heave estimator and the deck-relative reference.

The controller never sees the deck's motion law (:mod:`softlanding.quadrotor.deck`); it sees a
deck motion sensor (heave ``h`` [m] and heave rate ``h'`` [m/s] of the deck centre, with white
noise, as a ship's motion reference unit delivers them) and keeps its own estimate:

* **Estimator.** A linear Kalman filter on ``s = [h, h', h'']`` with a white-jerk (Wiener
  acceleration) model of spectral density ``q`` [m^2/s^5]: ``F = [[1, dt, dt^2/2], [0, 1, dt],
  [0, 0, 1]]``, ``Q = q [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2,
  dt]]`` (Bar-Shalom, Li & Kirubarajan, *Estimation with Applications to Tracking and
  Navigation*, 2001, sec. 6.2.3), updated with the two measurements one after the other (scalar
  updates, no matrix inverse).
* **Prediction.** ``h_pred(s) = h + h' (s - t + tau) + h'' (s - t + tau)^2 / 2`` about the
  present time ``t``, i.e. the deck ``tau`` seconds ahead (``tau`` covers the outer loop's lag).
* **Reference.** The nominal landing reference (:mod:`softlanding.quadrotor.reference`, heights
  above the deck at rest) plus ``b(s) h_pred(s)`` on the vertical axis, where the blend
  ``b = smoothstep((z_td + H - z_nom(s)) / (H / 2))`` rises from 0, when the nominal reference is
  ``H`` above the touchdown height ``z_td``, to 1 when it is ``H / 2`` above it. Velocity and
  acceleration of the whole reference come from forward-mode autodiff in ``s`` (as
  :func:`~softlanding.quadrotor.reference.ref_state`), so the outer loop gets the deck's heave
  rate and acceleration as feed-forward. After the nominal descent the reference sinks at
  ``v_td`` relative to the predicted deck, so the contact speed relative to the deck is ``v_td``
  plus the tracking error.

The deck's roll and pitch are not tracked (a quadrotor cannot tilt without accelerating
sideways): the relative tilt at contact is the deck's own tilt plus the vehicle's, and the
landing criteria bound it (docs/assumptions.md, moving deck).

The closed loop ends a deck landing with status ``deck_not_followed`` when, once the blend has
started and before the first contact, the vehicle's height is more than ``max_error`` from this
reference: the deck moves faster than the vehicle can follow.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from softlanding.quadrotor.reference import RefParams, position, smoothstep

#: length of the flat estimator state: s (3) and P (3 x 3, row major)
STATE_SIZE = 12


class DeckTrackParams(NamedTuple):
    """Deck tracking (JAX arrays, SI).

    F, Q : (3, 3) transition and process noise per control period.  r : (2,) measurement
    variances ``[m^2, (m/s)^2]``.  p0 : (3,) initial variances.  horizon : s, prediction
    ``tau``.  track_height : m, ``H``.  max_error : m, height error that ends the run with
    ``deck_not_followed``.
    """

    F: jax.Array
    Q: jax.Array
    r: jax.Array
    p0: jax.Array
    horizon: jax.Array
    track_height: jax.Array
    max_error: jax.Array


def make_params(
    *,
    dt: float,
    jerk_psd: float = 1.0,
    heave_noise_m: float = 0.02,
    heave_rate_noise_mps: float = 0.02,
    horizon_s: float = 0.1,
    track_height_m: float = 3.0,
    max_error_m: float = 0.3,
) -> DeckTrackParams:
    """:class:`DeckTrackParams` for control period ``dt`` [s] (see the module docstring)."""
    f = jnp.asarray
    F = jnp.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = jerk_psd * jnp.array(
        [
            [dt**5 / 20.0, dt**4 / 8.0, dt**3 / 6.0],
            [dt**4 / 8.0, dt**3 / 3.0, dt**2 / 2.0],
            [dt**3 / 6.0, dt**2 / 2.0, dt],
        ]
    )
    r = jnp.array([max(heave_noise_m, 1e-4) ** 2, max(heave_rate_noise_mps, 1e-4) ** 2])
    p0 = jnp.array([r[0] + 0.25, r[1] + 0.25, 1.0])  # deck state unknown before the first fix
    return DeckTrackParams(F, Q, r, p0, f(horizon_s), f(track_height_m), f(max_error_m))


def init_state(dk: DeckTrackParams) -> jax.Array:
    """Flat estimator state (``STATE_SIZE``,): deck at rest, the initial variances."""
    return jnp.concatenate([jnp.zeros(3), jnp.diag(dk.p0).reshape(-1)])


def step(s_flat: jax.Array, z: jax.Array, ok: jax.Array, dk: DeckTrackParams) -> jax.Array:
    """One period: predict, then update with ``z = [h, h']`` when ``ok`` (1.0) and finite."""
    s, P = s_flat[:3], s_flat[3:].reshape(3, 3)
    s = dk.F @ s
    P = dk.F @ P @ dk.F.T + dk.Q
    use = (ok > 0) & jnp.all(jnp.isfinite(z))
    zz = jnp.where(use, z, 0.0)
    for j in range(2):
        S = P[j, j] + dk.r[j]
        K = P[:, j] / S
        s_u = s + K * (zz[j] - s[j])
        P_u = P - jnp.outer(K, P[j, :])
        s = jnp.where(use, s_u, s)
        P = jnp.where(use, P_u, P)
    P = 0.5 * (P + P.T)
    return jnp.concatenate([s, P.reshape(-1)])


def blend(z_nom: jax.Array, rp: RefParams, dk: DeckTrackParams) -> jax.Array:
    """Weight ``b`` in [0, 1] of the predicted heave at nominal reference height ``z_nom`` [m]."""
    h = dk.track_height
    return smoothstep((rp.target[2] + h - z_nom) / (0.5 * h))


def reference(
    t: jax.Array, rp: RefParams, s_flat: jax.Array, dk: DeckTrackParams
) -> tuple[jax.Array, jax.Array, jax.Array, jax.Array]:
    """Deck-relative reference position [m], velocity [m/s], acceleration [m/s^2] at ``t``
    [s], and the blend ``b`` (module docstring)."""
    h, hd, hdd = s_flat[0], s_flat[1], s_flat[2]

    def pos(sv):
        p = position(sv, rp)
        d = sv - t + dk.horizon
        return p.at[2].add(blend(p[2], rp, dk) * (h + hd * d + 0.5 * hdd * d * d))

    def vel(sv):
        return jax.jvp(pos, (sv,), (jnp.ones_like(sv),))

    (p, v), (_, a) = jax.jvp(vel, (t,), (jnp.ones_like(t),))
    return p, v, a, blend(position(t, rp)[2], rp, dk)
