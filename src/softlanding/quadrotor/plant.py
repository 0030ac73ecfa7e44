"""6-DOF quadrotor plant, eqs. (2.1)-(2.2), with blade flapping, eqs. (2.3)-(2.6).

State ``x`` (12,), inertial frame z up (slices below are the only place that names them):

==========  =========  =====================================================
slice       symbol     meaning
==========  =========  =====================================================
``POS``     xi         position [m], inertial
``VEL``     xi_dot     velocity [m/s], inertial
``ATT``     eul        Euler 1-2-3 angles [phi, theta, psi] [rad]
``RATE``    eul_dot    Euler-angle rates [rad/s] (body rates are R_r @ eul_dot)
==========  =========  =====================================================

Input ``u`` (7,): actual rotor thrusts ``F1..F4`` [N] (front +x, right -y, back -x, left +y)
followed by the wind velocity [m/s] (inertial), both held over a step.

Rotor torques (plus configuration, arm ``d``, drag per thrust ``kappa``)::

    tau_x = d (F4 - F2),  tau_y = d (F3 - F1),  tau_z = kappa (F1 - F2 + F3 - F4)

Aerodynamic forces (rotor drag, axial induced drag and translational lift, body drag) come from
:func:`softlanding.quadrotor.aero.aero_wrench` with ``PlantParams.aero`` (default: all off, the
report's plant). The thrusts ``F1..F4`` are then the rotors' static thrust ``b w^2``, i.e. the
rotor-speed commands.

The last metre (optional, ``PlantParams.ground``; ``None`` = the report's plant): every rotor's
thrust is multiplied by its ground-effect gain (:mod:`softlanding.quadrotor.ground`) at its hub's
height above the surface (:mod:`softlanding.quadrotor.deck`, the ground or a moving deck), and
the legs' contact forces and moments (:mod:`softlanding.quadrotor.contact`) are added.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from softlanding.core.rotations import R_r, R_r_dot, R_r_inv, R_t
from softlanding.core.smalllinalg import mv
from softlanding.core.trig import sin
from softlanding.quadrotor import contact as _contact
from softlanding.quadrotor import deck as _deck
from softlanding.quadrotor import ground as _ground
from softlanding.quadrotor.aero import AERO_OFF, AeroParams, aero_wrench

POS, VEL, ATT, RATE = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12)
NX = 12


class PlantParams(NamedTuple):
    """True-vehicle parameters (all SI, JAX scalars/arrays so that they can be vmapped).

    Attributes
    ----------
    mass : kg.  inertia : (3,) kg m^2 (principal, body axes).  arm : m.  kappa : m, rotor drag
    torque per newton of thrust.  gravity : m/s^2.  flap_on : 0/1 switch for blade flapping.
    h : m, rotor plane above CoG.  c1 : rad/(m/s).  c2 : rad/(rad/s).  k_beta : N m/rad.
    misalign : (3,) N m, constant body moment from propeller-axis misalignment.
    aero : AeroParams, aerodynamic forces (default :data:`~softlanding.quadrotor.aero.AERO_OFF`).
    ground : GroundModel or None, ground effect, landing gear and surface (None: none of them,
    the report's plant).
    """

    mass: jax.Array
    inertia: jax.Array
    arm: jax.Array
    kappa: jax.Array
    gravity: jax.Array
    flap_on: jax.Array
    h: jax.Array
    c1: jax.Array
    c2: jax.Array
    k_beta: jax.Array
    misalign: jax.Array
    aero: AeroParams = AERO_OFF
    ground: GroundModel | None = None


class GroundModel(NamedTuple):
    """The surface and what touches it: ``effect`` (ground effect; None = off), ``gear``
    (legs; None = off), ``surface`` (ground or deck), ``rotors`` (4, 3) m rotor hubs in body
    axes."""

    effect: _ground.GroundEffectParams | None
    gear: _contact.GearParams | None
    surface: _deck.Surface
    rotors: jax.Array


def rotor_hubs(arm: float, height: float) -> jax.Array:
    """Rotor hubs of the plus layout (front +x, right -y, back -x, left +y), (4, 3) [m] body."""
    return jnp.array(
        [[arm, 0.0, height], [0.0, -arm, height], [-arm, 0.0, height], [0.0, arm, height]]
    )


def ground_terms(
    t: jax.Array, x: jax.Array, g: GroundModel, R: jax.Array | None = None
) -> tuple[jax.Array, _contact.ContactState]:
    """Per-rotor ground-effect gains (4,) and the legs' contact state at ``(t, x)`` (``R`` =
    ``R_t(x[ATT])`` when the caller has it). A model that is off (``effect`` or ``gear`` None)
    is skipped: gains 1, no contact."""
    R = R_t(x[ATT]) if R is None else R
    pose = _deck.surface_pose(t, g.surface)  # once for both models
    return _gain(t, x, g, R, pose), gear_state(t, x, g, R, pose)


def _gain(t: jax.Array, x: jax.Array, g: GroundModel, R: jax.Array, pose: tuple) -> jax.Array:
    if g.effect is None:
        return jnp.ones(4, x.dtype)
    hubs = x[POS] + _contact.body_arms(g.rotors, R)  # positions only: no velocities needed
    return _ground.thrust_gain(_deck.height_below(hubs, t, g.surface, pose), g.effect)


def gear_state(
    t: jax.Array, x: jax.Array, g: GroundModel, R: jax.Array | None = None, pose=None
) -> _contact.ContactState:
    """The legs' contact state at ``(t, x)`` alone (gaps, loads, force, moment); with the gear
    off: infinite gaps, no loads."""
    if g.gear is None:
        z3, big = jnp.zeros(3, x.dtype), jnp.full(4, jnp.inf, x.dtype)
        return _contact.ContactState(big, jnp.zeros(4, x.dtype), z3, z3)
    pose = _deck.surface_pose(t, g.surface) if pose is None else pose
    return _contact.contact(t, x[POS], x[VEL], x[ATT], x[RATE], g.gear, g.surface, pose, R)


def ground_wrench(
    t: jax.Array, x: jax.Array, g: GroundModel, R: jax.Array
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """What the plant needs of the ground: rotor gains (4,), leg force (3,) N inertial and
    moment (3,) N m body (:func:`softlanding.quadrotor.contact.contact_wrench`: skipped while
    no foot can reach the surface)."""
    pose = _deck.surface_pose(t, g.surface)
    gain = _gain(t, x, g, R, pose)
    if g.gear is None:
        z3 = jnp.zeros(3, x.dtype)
        return gain, z3, z3
    f, m = _contact.contact_wrench(t, x[POS], x[VEL], x[ATT], x[RATE], g.gear, g.surface, pose, R)
    return gain, f, m


def allocation_matrix(arm: jax.Array, kappa: jax.Array) -> jax.Array:
    """Map rotor thrusts ``F1..F4`` [N] to ``[F_total N, tau_x, tau_y, tau_z N m]``, (4, 4)."""
    z = jnp.zeros_like(arm)
    return jnp.array(
        [
            [1.0 + z, 1.0 + z, 1.0 + z, 1.0 + z],
            [z, -arm, z, arm],
            [-arm, z, arm, z],
            [kappa, -kappa, kappa, -kappa],
        ]
    )


def flapping_angles(
    vel_air: jax.Array, eul_rate: jax.Array, c1: jax.Array, c2: jax.Array
) -> jax.Array:
    """Rotor-plane deflections ``[xi_phi, xi_theta]`` [rad], eqs. (2.5)-(2.6).

    ``xi_phi = C1 x_dot + C2 phi_dot`` and ``xi_theta = C1 y_dot + C2 theta_dot`` with the
    air-relative velocity in the inertial frame (as the report states) and Euler rates.
    """
    return jnp.array([c1 * vel_air[0] + c2 * eul_rate[0], c1 * vel_air[1] + c2 * eul_rate[1]])


def flapping_moment(
    vel_air: jax.Array,
    eul_rate: jax.Array,
    thrust_total: jax.Array,
    h: jax.Array,
    c1: jax.Array,
    c2: jax.Array,
    k_beta: jax.Array,
) -> jax.Array:
    """Blade-flapping moment in body axes [N m], eqs. (2.3)-(2.6), shape (3,).

    ``M_pitch = T h sin(xi_phi) + K_beta xi_phi`` and ``M_roll = T h sin(xi_theta) +
    K_beta xi_theta``. Axis signs (our interpretation, docs/assumptions.md): the disc
    tilts away from the relative wind, so the moment tilts the thrust against the motion: a
    positive ``x_dot`` gives a negative pitch moment (``-y`` body), a positive ``y_dot`` a
    positive roll moment (thrust tilts towards ``-y``). Yaw moment is zero.
    """
    xi = flapping_angles(vel_air, eul_rate, c1, c2)
    m = thrust_total * h * sin(xi) + k_beta * xi  # [M_pitch, M_roll]
    return jnp.array([m[1], -m[0], 0.0])


def euler_accel(
    eul: jax.Array, eul_rate: jax.Array, tau_body: jax.Array, inertia: jax.Array
) -> jax.Array:
    """Euler-angle accelerations [rad/s^2] of the rigid body, eq. (2.2) without ``d_external``.

    ``eul_ddot = R_r^{-1} ( J^{-1} (tau - Omega x J Omega) - R_r_dot eul_dot )`` with
    ``Omega = R_r eul_dot``; ``R_r_dot`` by autodiff.
    """
    om = mv(R_r(eul), eul_rate)
    om_dot = (tau_body - jnp.cross(om, inertia * om)) / inertia
    return mv(R_r_inv(eul), om_dot - mv(R_r_dot(eul, eul_rate), eul_rate))


def disturbance_moment(x: jax.Array, u: jax.Array, p: PlantParams) -> jax.Array:
    """Unmodelled body moment [N m]: blade flapping (if on) plus propeller misalignment."""
    thrust = jnp.sum(u[:4])
    vel_air = x[VEL] - u[4:7]
    m_flap = flapping_moment(vel_air, x[RATE], thrust, p.h, p.c1, p.c2, p.k_beta)
    return p.flap_on * m_flap + p.misalign


def dynamics(t: jax.Array, x: jax.Array, u: jax.Array, p: PlantParams) -> jax.Array:
    """Plant right-hand side ``x_dot = f(t, x, u, p)``, eqs. (2.1)-(2.2).

    Parameters
    ----------
    t : float
        Time [s] (used by a moving deck only; otherwise autonomous).
    x : array, shape (12,)
        State, see module docstring.
    u : array, shape (7,)
        Rotor thrusts [N] (4) and wind velocity [m/s] (3).
    p : PlantParams
        True vehicle.
    """
    f_c = jnp.zeros(3)
    m_c = jnp.zeros(3)
    eul = x[ATT]
    rt = R_t(eul)
    if p.ground is not None:
        gain, f_c, m_c = ground_wrench(t, x, p.ground, rt)
        u = jnp.concatenate([u[:4] * gain, u[4:]])
    wrench = mv(allocation_matrix(p.arm, p.kappa), u[:4])
    # aerodynamic forces on the air-relative velocity in body axes (aero.py)
    vel_air_b = mv(rt.T, x[VEL] - u[4:7])
    f_aero, m_aero = aero_wrench(
        vel_air_b, mv(R_r(eul), x[RATE]), u[:4], p.arm, p.h, p.flap_on, p.aero
    )
    acc = jnp.array([0.0, 0.0, -p.gravity]) + (rt[:, 2] * wrench[0] + mv(rt, f_aero)) / p.mass
    tau = wrench[1:] + disturbance_moment(x, u, p) + m_aero
    if p.ground is not None:
        acc = acc + f_c / p.mass
        tau = tau + m_c
    eul_dd = euler_accel(eul, x[RATE], tau, p.inertia)
    return jnp.concatenate([x[VEL], acc, x[RATE], eul_dd])
