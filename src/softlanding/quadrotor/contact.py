"""Landing gear: four legs as spring-dampers with Coulomb friction at their feet.

Foot ``i`` sits at ``b_i`` in body axes (CoG origin, z up). With ``R = R_t(eul)`` its inertial
position and velocity are ``p_i = xi + R b_i`` and ``v_i = xi' + omega_I x (R b_i)``,
``omega_I = R R_r eul'``. Against the surface of :mod:`softlanding.quadrotor.deck` (normal ``n``,
material velocity ``v_s``) the penetration is ``delta_i = -(p_i - c) . n`` and the leg force is

* normal (Kelvin-Voigt, a compression-only spring-damper)::

      N_i = max(0, k delta_i - c_d (v_i - v_s) . n)    for delta_i > 0, else 0

* tangential, Coulomb friction regularised over a slip speed ``v_eps`` (a stateless model: a foot
  creeps at the speed where ``mu N tanh``-like friction balances the tangential load; with
  ``v_eps = 1 mm/s`` that creep is below 1 mm/s, our documented simplification of stiction)::

      F_t,i = -mu N_i u / sqrt(|u|^2 + v_eps^2),   u = tangential part of (v_i - v_s)

The force on the body is ``sum_i (N_i n + F_t,i)`` and the body moment
``sum_i b_i x (R^T F_i)``. ``N_i`` is the leg load reported as ``peak_leg_load_N``.

Parameters (ASSUMPTIONS, docs/assumptions.md: Pounds 2007 does not describe the X-4's gear):

* feet under the rotor arms at ``r_foot = 0.2 m`` from the centre, ``leg_length = 0.05 m``
  below the CoG (the CoG height at contact that the landing scenario already uses, 0.05 m);
* per-leg stiffness ``k = 2500 N/m``: the 4 kg vehicle sinks ``m g / (4 k) = 3.9 mm`` at rest,
  vertical natural frequency ``sqrt(4 k / m) = 50 rad/s`` (8 Hz, the range of small-UAV
  skid/leg gear; 1 kHz RK4 resolves it with ``omega dt = 0.05``);
* damping ratio ``zeta = 0.3`` of that vertical mode, ``c_d = 2 zeta sqrt(k m / 4)``
  (a linear spring-damper held for half a cycle would rebound with ``exp(-zeta pi / sqrt(1 -
  zeta^2)) = 0.37``; compression-only legs let go where the load ``k x + c x'`` reaches zero,
  a little earlier, and rebound with 0.45 of the impact speed, about 20 % of its energy: the
  closed form is in ``tests/quadrotor/test_ground_contact.py``);
* ``mu = 0.5`` (rubber feet on a dry deck), ``v_eps = 1e-3 m/s``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from softlanding.core.rotations import R_r, R_t
from softlanding.core.smalllinalg import mv
from softlanding.quadrotor import deck

#: default gear geometry and leg properties (ASSUMPTIONS, see the module docstring)
R_FOOT_M = 0.2
LEG_LENGTH_M = 0.05
LEG_STIFFNESS_N_PER_M = 2500.0
LEG_DAMPING_RATIO = 0.3
FRICTION_MU = 0.5
SLIP_EPS_MPS = 1.0e-3


def leg_damping(stiffness: float, mass: float, zeta: float) -> float:
    """Per-leg damping [N s/m] that gives the vertical mode of 4 legs damping ratio ``zeta``."""
    return 2.0 * zeta * math.sqrt(stiffness * mass / 4.0)


def restitution(zeta: float) -> float:
    """Half-cycle decay ``exp(-zeta pi / sqrt(1 - zeta^2))`` of a linear spring-damper."""
    return math.exp(-zeta * math.pi / math.sqrt(1.0 - zeta * zeta))


def feet_plus(r_foot: float, leg_length: float) -> jax.Array:
    """Feet under the four arms of the plus layout (front, right, back, left), (4, 3) [m]."""
    return jnp.array(
        [
            [r_foot, 0.0, -leg_length],
            [0.0, -r_foot, -leg_length],
            [-r_foot, 0.0, -leg_length],
            [0.0, r_foot, -leg_length],
        ]
    )


class GearParams(NamedTuple):
    """Legs (JAX arrays): ``feet`` (4, 3) m body; ``stiffness`` N/m and ``damping`` N s/m per
    leg; ``mu`` -; ``v_eps`` m/s; ``on`` 0/1 (0: no contact forces)."""

    feet: jax.Array
    stiffness: jax.Array
    damping: jax.Array
    mu: jax.Array
    v_eps: jax.Array
    on: jax.Array


class ContactState(NamedTuple):
    """Per foot: ``gap`` (4,) m above the surface (negative = penetration), ``load`` (4,) N
    normal leg loads; ``force`` (3,) N inertial total, ``moment`` (3,) N m body."""

    gap: jax.Array
    load: jax.Array
    force: jax.Array
    moment: jax.Array


def body_arms(body_pts: jax.Array, R: jax.Array) -> jax.Array:
    """``R b_i`` for body-fixed points ``b_i`` (rows of ``body_pts``, (N, 3)) [m], written as a
    broadcast multiply-sum (XLA CPU runs a tiny ``dot`` inside the time loop as a slow kernel
    call)."""
    return jnp.sum(body_pts[:, None, :] * R[None, :, :], axis=2)


def points_and_velocities(x_pos, x_vel, eul, eul_rate, body_pts, R=None):
    """Inertial positions and velocities of body-fixed points ``body_pts`` (N, 3); ``R`` =
    ``R_t(eul)`` when the caller has it."""
    R = R_t(eul) if R is None else R
    arm = body_arms(body_pts, R)
    om = mv(R, mv(R_r(eul), eul_rate))
    return x_pos + arm, x_vel + jnp.cross(om, arm), R


#: the contact model is skipped only above this clearance [m]: the gap and the bound round
#: differently, and 1 nm is far above their rounding error and far below a leg's deflection
CLEARANCE_MARGIN_M = 1e-9


def clearance(pos: jax.Array, gp: GearParams, pose: tuple) -> jax.Array:
    """Lower bound [m] on every foot's gap: the CoG's height above the surface plane minus the
    farthest foot's distance from the CoG. Foot ``i`` is at ``pos + R b_i``, so its gap
    ``(pos - c) . n + (R b_i) . n >= (pos - c) . n - |b_i|`` whatever the attitude; a positive
    clearance means no foot touches (every leg load is exactly zero)."""
    c, n = pose[0], pose[1]
    reach = jnp.sqrt(jnp.max(jnp.sum(gp.feet * gp.feet, axis=1)))
    return jnp.sum((pos - c) * n) - reach


def contact_wrench(
    t: jax.Array,
    pos: jax.Array,
    vel: jax.Array,
    eul: jax.Array,
    eul_rate: jax.Array,
    gp: GearParams,
    sp: deck.Surface,
    pose: tuple,
    R: jax.Array | None = None,
) -> tuple[jax.Array, jax.Array]:
    """The legs' force (3,) N inertial and moment (3,) N m body, as :func:`contact`, skipped
    (``lax.cond``: zeros) while :func:`clearance` exceeds :data:`CLEARANCE_MARGIN_M`, where
    they are exactly zero.

    That is most of a landing: the plant evaluates this in every RK4 stage, and the skip makes
    the gear cost almost nothing until the feet are within reach of the surface (under
    ``jax.vmap`` the ``cond`` becomes a select and both branches run, as before)."""

    def touching():
        cs = contact(t, pos, vel, eul, eul_rate, gp, sp, pose, R)
        return cs.force, cs.moment

    def clear():
        z = jnp.zeros(3, pos.dtype)
        return z, z

    return jax.lax.cond(clearance(pos, gp, pose) > CLEARANCE_MARGIN_M, clear, touching)


def contact(
    t: jax.Array,
    pos: jax.Array,
    vel: jax.Array,
    eul: jax.Array,
    eul_rate: jax.Array,
    gp: GearParams,
    sp: deck.Surface,
    pose: tuple | None = None,
    R: jax.Array | None = None,
) -> ContactState:
    """Leg forces at time ``t`` for the rigid-body state (see module docstring); ``pose`` =
    :func:`~softlanding.quadrotor.deck.surface_pose` at ``t`` when the caller has it."""
    p, v, R = points_and_velocities(pos, vel, eul, eul_rate, gp.feet, R)
    c, n, c_dot, om_s = deck.surface_pose(t, sp) if pose is None else pose
    gap = jnp.sum((p - c) * n, axis=1)
    v_rel = v - (c_dot + jnp.cross(om_s, p - c))
    vn = jnp.sum(v_rel * n, axis=1)
    in_contact = gap < 0.0
    load = jnp.where(in_contact, jnp.maximum(0.0, -gp.stiffness * gap - gp.damping * vn), 0.0)
    load = gp.on * load
    u = v_rel - vn[:, None] * n[None, :]
    ft = -(gp.mu * load / jnp.sqrt(jnp.sum(u * u, axis=1) + gp.v_eps**2))[:, None] * u
    f = load[:, None] * n[None, :] + ft
    force = jnp.sum(f, axis=0)
    f_body = jnp.sum(f[:, :, None] * R[None, :, :], axis=1)  # R^T f_i per row (f @ R)
    moment = jnp.sum(jnp.cross(gp.feet, f_body), axis=0)
    return ContactState(gap, load, force, moment)
