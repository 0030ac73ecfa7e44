"""Euler 1-2-3 rotations of the report (section 2.1): ``R_t`` and ``R_r``, defined once.

Conventions (z up, body x forward, y left):

* Angles ``eul = [phi, theta, psi]`` = roll, pitch, yaw [rad], sequence 1-2-3 (x, then y', then
  z''), i.e. ``R_t = Rx(phi) @ Ry(theta) @ Rz(psi)``.
* ``R_t`` maps **body** components to **inertial** components: ``v_I = R_t @ v_B``. It equals
  the report's matrix element by element (checked in ``tests/core/test_rotations.py``).
* ``R_r`` maps **Euler-angle rates to body rates**: ``Omega_B = R_r @ eul_dot``. This was
  determined by deriving the body angular velocity of ``R_t`` (the report does not say which way
  it maps); ``det R_r = cos(theta)``, so it is singular only at ``theta = +-90 deg``.

Everything here is traceable by JAX (``jit``/``vmap``/``grad``). Sines and cosines come from
:func:`softlanding.core.trig.sincos` (vectorisable by XLA CPU, within 2 ulp of the C library),
one call on the whole angle vector per matrix. Calls on the same angles are merged by XLA's
common-subexpression elimination: passing one ``sincos`` result to all matrices of a plant
evaluation halved the reductions in the lowered Monte Carlo chunk program (38 to 20) and left
the compiled one unchanged (78 reductions, same flop count), so the simple form is kept.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from softlanding.core.trig import sincos


def rot_x(a: jax.Array) -> jax.Array:
    """Active rotation about x by ``a`` [rad], shape (3, 3)."""
    s, c = sincos(a)
    return jnp.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: jax.Array) -> jax.Array:
    """Active rotation about y by ``a`` [rad], shape (3, 3)."""
    s, c = sincos(a)
    return jnp.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: jax.Array) -> jax.Array:
    """Active rotation about z by ``a`` [rad], shape (3, 3)."""
    s, c = sincos(a)
    return jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def R_t(eul: jax.Array) -> jax.Array:
    """Body-to-inertial rotation of the report, eq. (2.1) [-], shape (3, 3).

    Parameters
    ----------
    eul : array, shape (3,)
        ``[phi, theta, psi]`` [rad], Euler 1-2-3.
    """
    s, c = sincos(eul)
    sf, st, sp = s[0], s[1], s[2]
    cf, ct, cp = c[0], c[1], c[2]
    return jnp.array(
        [
            [ct * cp, -ct * sp, st],
            [sf * st * cp + cf * sp, -sf * st * sp + cf * cp, -sf * ct],
            [-cf * st * cp + sf * sp, cf * st * sp + sf * cp, cf * ct],
        ]
    )


def R_r(eul: jax.Array) -> jax.Array:
    """Euler-rate-to-body-rate matrix of the report, ``Omega_B = R_r @ eul_dot``, shape (3, 3)."""
    s, c = sincos(eul)
    st, sp, ct, cp = s[1], s[2], c[1], c[2]
    return jnp.array([[cp * ct, sp, 0.0], [-sp * ct, cp, 0.0], [st, 0.0, 1.0]])


def R_r_inv(eul: jax.Array) -> jax.Array:
    """Closed-form inverse of :func:`R_r` (body rates to Euler rates); singular at cos(theta)=0.

    ``R_r = Rz(psi)^T B(theta)`` with ``B = [[c_th, 0, 0], [0, 1, 0], [s_th, 0, 1]]``, hence
    ``R_r^{-1} = B^{-1} Rz(psi)``.
    """
    s, c = sincos(eul)
    st, sp, ct, cp = s[1], s[2], c[1], c[2]
    return jnp.array([[cp / ct, -sp / ct, 0.0], [sp, cp, 0.0], [-st * cp / ct, st * sp / ct, 1.0]])


def R_r_dot(eul: jax.Array, eul_dot: jax.Array) -> jax.Array:
    """Time derivative of ``R_r`` along ``eul_dot``, i.e. ``dR_r/dtheta th' + dR_r/dpsi psi'``.

    Computed by forward-mode autodiff (``jax.jvp``), never by hand.
    """
    return jax.jvp(R_r, (eul,), (eul_dot,))[1]


def body_rates(eul: jax.Array, eul_dot: jax.Array) -> jax.Array:
    """Body angular velocity ``[p, q, r]`` [rad/s] from Euler angles and rates."""
    return R_r(eul) @ eul_dot


def tilt_angle(eul: jax.Array) -> jax.Array:
    """Angle between body z and inertial z [rad]: ``acos(cos(phi) cos(theta))``."""
    c = sincos(eul)[1]
    return jnp.arccos(jnp.clip(c[0] * c[1], -1.0, 1.0))


def euler_from_matrix(R: jax.Array) -> jax.Array:
    """Euler 1-2-3 angles of a body-to-inertial matrix ``R = Rx Ry Rz`` (inverse of :func:`R_t`).

    Valid away from ``theta = +-90 deg``; ``theta`` in (-90, 90) deg.
    """
    th = jnp.arcsin(jnp.clip(R[0, 2], -1.0, 1.0))
    phi = jnp.arctan2(-R[1, 2], R[2, 2])
    psi = jnp.arctan2(-R[0, 1], R[0, 0])
    return jnp.array([phi, th, psi])


# --- quaternion reference (scalar first, Hamilton product), used to cross-check the above -----


def quat_mul(a: jax.Array, b: jax.Array) -> jax.Array:
    """Hamilton product ``a * b`` of quaternions ``[w, x, y, z]``."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return jnp.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def quat_from_euler(eul: jax.Array) -> jax.Array:
    """Unit quaternion of ``R_t(eul)``: ``q = q_x(phi) q_y(theta) q_z(psi)``."""
    s, c = sincos(0.5 * eul)
    qx = jnp.array([c[0], s[0], 0.0, 0.0])
    qy = jnp.array([c[1], 0.0, s[1], 0.0])
    qz = jnp.array([c[2], 0.0, 0.0, s[2]])
    return quat_mul(quat_mul(qx, qy), qz)


def quat_to_matrix(q: jax.Array) -> jax.Array:
    """Rotation matrix (body to inertial) of a unit quaternion ``[w, x, y, z]``."""
    w, x, y, z = q / jnp.linalg.norm(q)
    return jnp.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_derivative(q: jax.Array, omega_body: jax.Array) -> jax.Array:
    """Quaternion kinematics ``q_dot = 0.5 q * [0, Omega_B]`` (body rates)."""
    return 0.5 * quat_mul(q, jnp.concatenate([jnp.zeros(1), omega_body]))
