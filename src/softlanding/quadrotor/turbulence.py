"""Dryden turbulence, MIL-F-8785C / MIL-HDBK-1797 low-altitude model, as shaping filters.

Spectra (one-sided, spatial frequency ``Omega`` [rad/m], ``int_0^inf Phi dOmega = sigma^2``),
MIL-F-8785C section 3.7.2::

    Phi_u(Omega) = sigma_u^2 (2 L_u / pi) / (1 + (L_u Omega)^2)
    Phi_v(Omega) = sigma_v^2 (L_v / pi) (1 + 3 (L_v Omega)^2) / (1 + (L_v Omega)^2)^2
    Phi_w(Omega) = sigma_w^2 (L_w / pi) (1 + 3 (L_w Omega)^2) / (1 + (L_w Omega)^2)^2

(MIL-HDBK-1797 writes ``v, w`` with ``2 L_v, 2 L_w`` and halved scales: the same spectra.)
Low altitude (``h`` in ft, 10 ft <= h <= 1000 ft; MIL-F-8785C 3.7.3.2, also the MATLAB
Aerospace Blockset "Dryden Wind Turbulence Model" documentation)::

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2                     [ft]
    sigma_w = 0.1 W20,   sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4

with ``W20`` the wind speed at 20 ft (light 15 kt, moderate 30 kt, severe 45 kt). Frozen
turbulence (Taylor): temporal frequency ``omega = V Omega``, ``Phi(omega) = Phi(Omega) / V``.

Shaping filters driven by unit white noise ``eta`` (``E[eta(t) eta(s)] = delta(t - s)``),
``lambda = V / L``::

    u:     z' = -lambda z + sqrt(2 lambda) eta,                 u = sigma_u z
    v, w:  x2' = -lambda x2 + eta,  x1' = -lambda x1 + x2,
           y = (sigma / sqrt(lambda)) (lambda^2 (1 - sqrt 3) x1 + sqrt 3 lambda x2)

i.e. ``H_u = sigma_u sqrt(2 L/(pi V)) / (1 + (L/V) s)`` and ``H_v = sigma_v sqrt(L/(pi V))
(1 + sqrt3 (L/V) s) / (1 + (L/V) s)^2`` in the standard's (1/pi) convention; the gains above make
the stationary variance exactly ``sigma^2`` (Lyapunov: ``P11 = 1/(4 lambda^3)``, ``P12 =
1/(4 lambda^2)``, ``P22 = 1/(2 lambda)``).

Discrete white noise, correctly scaled: each filter is stepped with its exact discretisation
over the step ``dt`` (zero-order hold of ``V`` and ``h``): transition ``exp(A dt)`` and the
Gaussian increment with the exact covariance ``Q_d = int_0^dt e^{A s} B B' e^{A' s} ds`` (Van
Loan), drawn as ``chol(Q_d) n`` with ``n ~ N(0, I)``. So the spectrum does not depend on the
step (a discrete white noise of variance ``1/dt`` is what the continuous ``eta`` integrates to).

Interpretation for a hovering or landing multirotor (docs/assumptions.md):

* ``V = max(|v - w_mean|, v_min)``, the airspeed over the steady wind; the frozen-field model
  degenerates as ``V -> 0``, so it is floored at ``v_min`` (default 1 m/s, the value that
  goromal/wind-dynamics fixes for small vehicles);
* ``h`` = CoG height above the ground or deck, clamped to [10, 1000] ft as the standard's
  low-altitude range;
* axes: ``u`` along the horizontal steady wind (inertial x when it is below 0.1 m/s), ``v``
  horizontal to its left, ``w`` vertical; the output is the inertial wind [m/s] that feeds the
  plant's wind input (air-relative velocity of the blade flapping and of any drag model).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

FT_M = 0.3048  # m per ft
KT_MPS = 0.514444  # m/s per knot
#: W20 of MIL-F-8785C for light / moderate / severe low-altitude turbulence [m/s]
W20_LIGHT_MPS = 15.0 * KT_MPS
W20_MODERATE_MPS = 30.0 * KT_MPS
W20_SEVERE_MPS = 45.0 * KT_MPS
H_MIN_M = 10.0 * FT_M
H_MAX_M = 1000.0 * FT_M
V_MIN_MPS = 1.0
SQRT3 = math.sqrt(3.0)
#: filter states: [u, v1, v2, w1, w2]
N_STATE = 5
#: standard normal numbers per step
N_NOISE = 5


class DrydenParams(NamedTuple):
    """``w20`` m/s (wind speed at 20 ft); ``v_min`` m/s airspeed floor; ``mean_wind`` (3,) m/s
    steady wind (direction of ``u`` and airspeed reference)."""

    w20: jax.Array
    v_min: jax.Array
    mean_wind: jax.Array


def scales(h_m: jax.Array, w20: jax.Array):
    """Low-altitude ``(L_u, L_v, L_w)`` [m] and ``(sigma_u, sigma_v, sigma_w)`` [m/s]."""
    h_ft = jnp.clip(h_m, H_MIN_M, H_MAX_M) / FT_M
    den = 0.177 + 0.000823 * h_ft
    d04 = den**0.4  # one pow (an exp and a log) for both exponents: den^1.2 = (den^0.4)^3
    l_uv = h_ft / (d04 * d04 * d04) * FT_M
    l_w = h_ft * FT_M
    s_w = 0.1 * w20
    s_uv = s_w / d04
    return jnp.stack([l_uv, l_uv, l_w]), jnp.stack([s_uv, s_uv, s_w])


def psd(omega: jax.Array, sigma: jax.Array, length: jax.Array, v: jax.Array, axis: str):
    """Analytic one-sided temporal PSD ``Phi(omega)`` [(m/s)^2 / (rad/s)] of one component."""
    om = omega / v
    lo = length * om
    if axis == "u":
        phi = sigma**2 * (2.0 * length / jnp.pi) / (1.0 + lo**2)
    else:
        phi = sigma**2 * (length / jnp.pi) * (1.0 + 3.0 * lo**2) / (1.0 + lo**2) ** 2
    return phi / v


def _series_coefficients(n: int, terms: int = 16) -> list[float]:
    """``c_k = 1 / ((n + 1)(n + 2) ... (n + 1 + k))``, k = 0 .. terms - 1 (Python floats)."""
    c, out = 1.0, []
    for k in range(terms):
        c /= n + 1 + k
        out.append(c)
    return out


def _gamma_lower(n: int, x: jax.Array) -> jax.Array:
    """``int_0^x s^n e^{-s} ds`` (n = 0, 1, 2): series for x <= 1 (no cancellation), closed
    form above.

    The series is ``e^{-x} x^{n+1} sum_k c_k x^k`` with ``c_k`` of
    :func:`_series_coefficients` (16 terms: a relative truncation error below
    ``x^16 / 16! < 5e-14`` for ``x <= 1``), evaluated by Horner's rule with constant
    coefficients (multiply-adds, no divisions in the time loop)."""
    coeffs = _series_coefficients(n)
    acc = jnp.full_like(x, coeffs[-1])
    for c in coeffs[-2::-1]:
        acc = c + x * acc
    xn = x if n == 0 else (x * x if n == 1 else x * x * x)
    series = jnp.exp(-x) * xn * acc
    if n == 0:
        closed = -jnp.expm1(-x)
    elif n == 1:
        closed = 1.0 - jnp.exp(-x) * (1.0 + x)
    else:
        closed = 2.0 - jnp.exp(-x) * (2.0 + 2.0 * x + x * x)
    return jnp.where(x <= 1.0, series, closed)


def _second_order_step(x1, x2, lam, dt, n1, n2):
    """Exact step of ``x2' = -lam x2 + eta, x1' = -lam x1 + x2`` (unit-intensity ``eta``)."""
    e = jnp.exp(-lam * dt)
    m1 = e * (x1 + dt * x2)
    m2 = e * x2
    a = 2.0 * lam
    x = a * dt
    q11 = _gamma_lower(2, x) / a**3  # int s^2 e^{-2 lam s}
    q12 = _gamma_lower(1, x) / a**2  # int s e^{-2 lam s}
    q22 = _gamma_lower(0, x) / a  # int e^{-2 lam s}
    l11 = jnp.sqrt(q11)
    l21 = q12 / l11
    l22 = jnp.sqrt(jnp.maximum(q22 - l21 * l21, 0.0))
    return m1 + l11 * n1, m2 + l21 * n1 + l22 * n2


def step(
    s: jax.Array,
    vel: jax.Array,
    h_m: jax.Array,
    dt: jax.Array,
    dp: DrydenParams,
    n: jax.Array,
) -> tuple[jax.Array, jax.Array]:
    """Advance the filter states ``s`` (5,) by ``dt`` with normals ``n`` (5,).

    ``vel`` (3,) m/s vehicle velocity (inertial), ``h_m`` m height above the surface. Returns
    ``(s_new, wind)`` with ``wind`` (3,) m/s the inertial turbulence after the step.
    """
    L, sig = scales(h_m, dp.w20)
    v_air = vel - dp.mean_wind
    V = jnp.maximum(jnp.sqrt(jnp.sum(v_air * v_air)), dp.v_min)
    lam = V / L
    a = jnp.exp(-lam[0] * dt)
    zu = a * s[0] + jnp.sqrt(-jnp.expm1(-2.0 * lam[0] * dt)) * n[0]
    v1, v2 = _second_order_step(s[1], s[2], lam[1], dt, n[1], n[2])
    w1, w2 = _second_order_step(s[3], s[4], lam[2], dt, n[3], n[4])
    s_new = jnp.stack([zu, v1, v2, w1, w2])
    return s_new, wind_of(s_new, L, sig, V, dp)


def output(y1: jax.Array, y2: jax.Array, lam: jax.Array, sigma: jax.Array) -> jax.Array:
    """Dryden v/w output of the second-order filter states (see module docstring)."""
    return sigma / jnp.sqrt(lam) * (lam * lam * (1.0 - SQRT3) * y1 + SQRT3 * lam * y2)


def wind_of(s: jax.Array, L: jax.Array, sig: jax.Array, V: jax.Array, dp: DrydenParams):
    """Inertial turbulence velocity [m/s] of the filter states (u along the steady wind)."""
    lam = V / L
    u = sig[0] * s[0]
    v = output(s[1], s[2], lam[1], sig[1])
    w = output(s[3], s[4], lam[2], sig[2])
    mw = dp.mean_wind[:2]
    nm = jnp.sqrt(jnp.sum(mw * mw))
    ex = jnp.where(nm > 0.1, mw / jnp.maximum(nm, 1e-12), jnp.array([1.0, 0.0]))
    ey = jnp.array([-ex[1], ex[0]])
    horiz = u * ex + v * ey
    return jnp.concatenate([horiz, w[None]])


def initial_state(key: jax.Array, h_m: float, dp: DrydenParams) -> jax.Array:
    """Filter states drawn from their stationary distribution at height ``h_m`` and
    airspeed ``max(|mean_wind|, v_min)`` (so a run starts in statistically steady turbulence)."""
    L, _ = scales(jnp.asarray(h_m), dp.w20)
    V = jnp.maximum(jnp.sqrt(jnp.sum(dp.mean_wind**2)), dp.v_min)
    n = jax.random.normal(key, (N_STATE,))

    def pair(lam, a, b):
        p11, p12, p22 = 1.0 / (4 * lam**3), 1.0 / (4 * lam**2), 1.0 / (2 * lam)
        l11 = jnp.sqrt(p11)
        l21 = p12 / l11
        l22 = jnp.sqrt(p22 - l21 * l21)
        return l11 * a, l21 * a + l22 * b

    lam = V / L
    v1, v2 = pair(lam[1], n[1], n[2])
    w1, w2 = pair(lam[2], n[3], n[4])
    return jnp.stack([n[0], v1, v2, w1, w2])
