"""The landing surface: fixed ground or a moving deck (heave, roll, pitch as sums of sinusoids).

The surface is a plane through the deck centre ``c(t) = [cx, cy, z0 + heave(t)]`` (inertial, z
up) with unit normal ``n(t) = R_t([roll(t), pitch(t), 0]) e3`` (Euler 1-2-3 of
:mod:`softlanding.core.rotations`). Each motion is a sum of ``K`` sinusoids::

    heave(t) = sum_k A_k sin(2 pi t / T_k + phi_k)       [m]     (same form for roll, pitch [rad])

A deck with every amplitude 0 is the fixed ground at height ``z0``.

Deck motions used as defaults and in the tests (:data:`DECK_MOTIONS`; docs/assumptions.md):

* ``"sea_state_4"``, ``"sea_state_6"``: a carrier deck in sea states 4 and 6, the single-
  frequency amplitudes of Table 2 of "A L1 adaptive control scheme for UAV carrier landing using
  nonlinear dynamic inversion" (Int. J. Aerospace Eng. 2019, 6917393): heave 2.2274 / 5.3528 ft
  at 0.3491 rad/s, roll 0.6223 / 1.4425 deg at 0.2856 rad/s, pitch 0.5162 / 1.2374 deg at
  0.5236 rad/s (periods 18.0, 22.0 and 12.0 s);
* ``"small_vessel"``: our order-of-magnitude choice for a small boat, faster and steeper than a
  carrier (heave 0.3 m at 5 s plus 0.1 m at 3.1 s, roll 3 deg at 6 s, pitch 2 deg at 4 s); no
  source, stated as such.

A random sea (:func:`jonswap_components`): the JONSWAP spectrum of DNV-RP-C205 (Det Norske
Veritas, "Environmental conditions and environmental loads", 2010, section 3.5.5)::

    S(w) = A_g S_PM(w) g^exp(-(w - w_p)^2 / (2 s^2 w_p^2)),   A_g = 1 - 0.287 ln g
    S_PM(w) = 5/16 H_s^2 w_p^4 w^-5 exp(-5/4 (w / w_p)^-4),    w_p = 2 pi / T_p

(``g`` the peak-enhancement factor, 3.3 by default, 1 gives Pierson-Moskowitz; ``s`` = 0.07 for
``w <= w_p``, 0.09 above), cut into ``n`` equal bands over ``[0.5, 3] w_p``, one sinusoid per band
at its centre frequency with amplitude ``sqrt(2 S(w_i) dw)`` and a phase drawn uniformly from a
seeded generator (the random-phase model: the sea's variance ``sum a_i^2 / 2`` is the spectrum's
``m0 = H_s^2 / 16``). Long-crested waves travel towards ``heading`` (from the x axis, deep water:
``k_i = w_i^2 / 9.80665``). ASSUMPTION (docs/assumptions.md): the deck follows the sea surface at
its centre, i.e. a response amplitude operator of 1 in heave and in slope, which is right for a
small boat or a buoy-like platform and conservative for a ship, whose RAOs fall off above its
natural periods: heave ``= eta(0, 0, t)``, and with the deck normal ``R_t([roll, pitch, 0]) e3 ~
(pitch, -roll, 1)`` along the surface normal ``(-eta_x, -eta_y, 1)``: ``pitch = -eta_x``, ``roll =
eta_y``. The plant's contact model
(:mod:`softlanding.quadrotor.contact`) and ground effect (:mod:`softlanding.quadrotor.ground`)
read the surface through :func:`surface_pose` and :func:`height_below`; nothing else knows
whether it moves.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.core.rotations import R_r, R_t
from softlanding.core.smalllinalg import mv

#: number of sinusoids per motion (static array size)
N_COMPONENTS = 3


class SurfaceParams(NamedTuple):
    """Surface (JAX arrays).

    centre : (3,) m, deck centre at rest ``[cx, cy, z0]``.  amp : (3, K) amplitudes of
    ``[heave m; roll rad; pitch rad]``.  period : (3, K) s (> 0).  phase : (3, K) rad.
    """

    centre: jax.Array
    amp: jax.Array
    period: jax.Array
    phase: jax.Array


class FlatGround(NamedTuple):
    """A fixed, level surface: ``centre`` (3,) m, its height is ``centre[2]``.

    The functions below take it wherever they take :class:`SurfaceParams` and, knowing
    statically that it does not move, skip the motion terms (no sines per call: the contact
    and ground-effect models call them in every RK4 stage)."""

    centre: jax.Array


#: a landing surface: the moving deck or the fixed ground
Surface = SurfaceParams | FlatGround


def flat_ground(z0: float = 0.0) -> FlatGround:
    """A fixed, level ground at height ``z0`` [m]."""
    return FlatGround(centre=jnp.array([0.0, 0.0, z0]))


def make_surface(
    centre: tuple[float, float, float],
    heave: list[tuple[float, float, float]] | tuple = (),
    roll: list[tuple[float, float, float]] | tuple = (),
    pitch: list[tuple[float, float, float]] | tuple = (),
) -> SurfaceParams:
    """Surface from ``(amplitude, period s, phase rad)`` components per motion; heave amplitudes
    in m, roll and pitch in rad. The arrays hold ``max(N_COMPONENTS, longest list)`` components
    per motion (a random sea has more); missing components are zero."""
    K = max(N_COMPONENTS, len(heave), len(roll), len(pitch))
    amp = np.zeros((3, K))
    per = np.ones((3, K))
    pha = np.zeros((3, K))
    for i, comps in enumerate((heave, roll, pitch)):
        for k, (a, T, ph) in enumerate(comps):
            if not T > 0.0:
                raise ValueError("deck motion periods must be > 0 s")
            amp[i, k], per[i, k], pha[i, k] = a, T, ph
    f = jnp.asarray
    return SurfaceParams(f(np.asarray(centre, float)), f(amp), f(per), f(pha))


_FT = 0.3048  # m per ft
#: named deck motions: ``(heave, roll, pitch)`` components ``(amplitude, period s, phase rad)``,
#: heave in m, roll and pitch in deg (module docstring gives the sources)
DECK_MOTIONS: dict[str, tuple[list, list, list]] = {
    "sea_state_4": (
        [(2.2274 * _FT, 2 * math.pi / 0.3491, 0.0)],
        [(0.6223, 2 * math.pi / 0.2856, 0.0)],
        [(0.5162, 2 * math.pi / 0.5236, 0.0)],
    ),
    "sea_state_6": (
        [(5.3528 * _FT, 2 * math.pi / 0.3491, 0.0)],
        [(1.4425, 2 * math.pi / 0.2856, 0.0)],
        [(1.2374, 2 * math.pi / 0.5236, 0.0)],
    ),
    "small_vessel": (
        [(0.3, 5.0, 0.0), (0.1, 3.1, 1.0)],
        [(3.0, 6.0, 0.5)],
        [(2.0, 4.0, 2.0)],
    ),
}


def surface_deg(
    centre: tuple[float, float, float], heave: list, roll_deg: list, pitch_deg: list
) -> SurfaceParams:
    """:func:`make_surface` with roll and pitch amplitudes in degrees."""
    rad = lambda cs: [(math.radians(a), T, p) for a, T, p in cs]  # noqa: E731
    return make_surface(centre, heave, rad(roll_deg), rad(pitch_deg))


#: JONSWAP peak-enhancement factor, DNV-RP-C205 (2010) section 3.5.5.5 (the North Sea mean)
JONSWAP_GAMMA = 3.3
#: the frequency band of the discretised sea, in units of the peak frequency
JONSWAP_BAND = (0.5, 3.0)
_G_WAVES = 9.80665  # m/s^2, deep-water dispersion k = w^2 / g


def jonswap_spectrum(
    omega: np.ndarray, hs_m: float, tp_s: float, gamma: float = JONSWAP_GAMMA
) -> np.ndarray:
    """One-sided JONSWAP wave spectrum ``S(omega)`` [m^2 s / rad] at ``omega`` [rad/s] > 0 for a
    significant wave height ``hs_m`` [m] and peak period ``tp_s`` [s] (module docstring)."""
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / tp_s
    s_pm = 5.0 / 16.0 * hs_m**2 * wp**4 * w**-5 * np.exp(-1.25 * (w / wp) ** -4)
    sigma = np.where(w <= wp, 0.07, 0.09)
    peak = gamma ** np.exp(-0.5 * ((w - wp) / (sigma * wp)) ** 2)
    return (1.0 - 0.287 * math.log(gamma)) * s_pm * peak


def jonswap_components(
    hs_m: float,
    tp_s: float,
    gamma: float = JONSWAP_GAMMA,
    heading_deg: float = 0.0,
    n: int = 24,
    seed: int = 0,
) -> tuple[list, list, list]:
    """``(heave, roll, pitch)`` components of a deck on a random JONSWAP sea (module docstring):
    heave in m, roll and pitch in deg, as :data:`DECK_MOTIONS` (for :func:`surface_deg`).

    ``n`` bands over ``JONSWAP_BAND`` times the peak frequency; phases from
    ``numpy.random.default_rng(seed)`` (the same seed gives the same sea)."""
    if not (hs_m >= 0.0 and tp_s > 0.0 and gamma >= 1.0 and n >= 1):
        raise ValueError("JONSWAP needs hs_m >= 0, tp_s > 0, gamma >= 1 and n >= 1")
    wp = 2.0 * math.pi / tp_s
    lo, hi = JONSWAP_BAND[0] * wp, JONSWAP_BAND[1] * wp
    dw = (hi - lo) / n
    w = lo + dw * (np.arange(n) + 0.5)
    a = np.sqrt(2.0 * jonswap_spectrum(w, hs_m, tp_s, gamma) * dw)
    phase = np.random.default_rng(seed).uniform(0.0, 2.0 * math.pi, n)
    k = w**2 / _G_WAVES
    beta = math.radians(heading_deg)
    period = 2.0 * math.pi / w

    def slope(amp: np.ndarray, shift: float) -> list:
        # a signed amplitude becomes a positive one with the phase turned by pi
        ph = phase + shift + np.where(amp < 0.0, math.pi, 0.0)
        ph = np.mod(ph + math.pi, 2.0 * math.pi) - math.pi
        return [(math.degrees(abs(x)), T, p) for x, T, p in zip(amp, period, ph, strict=True)]

    heave = [(float(x), float(T), float(p)) for x, T, p in zip(a, period, phase, strict=True)]
    # eta = sum a sin(w t - k (x cos b + y sin b) + phase): pitch = -eta_x, roll = eta_y at 0
    pitch = slope(a * k * math.cos(beta), 0.5 * math.pi)
    roll = slope(a * k * math.sin(beta), -0.5 * math.pi)
    return heave, roll, pitch


def named_surface(name: str, centre: tuple[float, float, float]) -> SurfaceParams:
    """A deck of :data:`DECK_MOTIONS` centred at ``centre`` [m]."""
    return surface_deg(centre, *DECK_MOTIONS[name])


def motion(t: jax.Array, sp: SurfaceParams) -> tuple[jax.Array, jax.Array, jax.Array]:
    """``[heave, roll, pitch]`` (3,), their first and second time derivatives at ``t`` [s]."""
    w = 2.0 * jnp.pi / sp.period
    arg = w * t + sp.phase
    s, c = jnp.sin(arg), jnp.cos(arg)
    q = jnp.sum(sp.amp * s, axis=1)
    qd = jnp.sum(sp.amp * w * c, axis=1)
    qdd = -jnp.sum(sp.amp * w * w * s, axis=1)
    return q, qd, qdd


def surface_pose(t: jax.Array, sp: Surface):
    """Deck centre ``c`` (3,), normal ``n`` (3,), centre velocity (3,) and angular velocity
    ``omega`` (3,, inertial) [rad/s] at ``t``."""
    if isinstance(sp, FlatGround):
        z = jnp.zeros(3, sp.centre.dtype)
        return sp.centre, jnp.array([0.0, 0.0, 1.0], sp.centre.dtype), z, z
    q, qd, _ = motion(t, sp)
    eul = jnp.array([q[1], q[2], 0.0])
    eul_dot = jnp.array([qd[1], qd[2], 0.0])
    R = R_t(eul)
    c = sp.centre + jnp.array([0.0, 0.0, q[0]])
    c_dot = jnp.array([0.0, 0.0, qd[0]])
    omega = mv(R, mv(R_r(eul), eul_dot))
    return c, R[:, 2], c_dot, omega


def height_below(p: jax.Array, t: jax.Array, sp: Surface, pose=None) -> jax.Array:
    """Signed distance [m] of points ``p`` (N, 3) above the surface plane along its normal
    (``pose`` = :func:`surface_pose` at ``t``, when the caller has it)."""
    if isinstance(sp, FlatGround):
        return p[:, 2] - sp.centre[2]
    c, n, _, _ = surface_pose(t, sp) if pose is None else pose
    return jnp.sum((p - c) * n, axis=1)


def point_velocity(p: jax.Array, t: jax.Array, sp: Surface) -> jax.Array:
    """Velocity [m/s] of the deck's material points at ``p`` (N, 3)."""
    if isinstance(sp, FlatGround):
        return jnp.zeros_like(p)
    c, _, c_dot, omega = surface_pose(t, sp)
    return c_dot + jnp.cross(omega, p - c)


def deck_state(t: jax.Array, sp: Surface) -> jax.Array:
    """``[heave, roll, pitch, heave', roll', pitch']`` (6,) at ``t`` (what a deck sensor sees)."""
    if isinstance(sp, FlatGround):
        return jnp.zeros(6, sp.centre.dtype)
    q, qd, _ = motion(t, sp)
    return jnp.concatenate([q, qd])
