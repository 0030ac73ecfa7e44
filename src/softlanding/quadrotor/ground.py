"""Ground effect per rotor: the thrust gain ``T_IGE / T_OGE`` from each rotor's height.

The plant multiplies every rotor's thrust by the gain of its own rotor-plane height ``z_i``
above the surface (the ground, or the deck of :mod:`softlanding.quadrotor.deck`), measured
vertically below the rotor hub. Two models (``GroundParams.model``):

``1`` Cheeseman and Bennett (1955), a single rotor over a plane by the method of images::

        T_IGE / T_OGE = 1 / (1 - (R / (4 z))^2)

    Source: I. C. Cheeseman, W. E. Bennett, "The effect of the ground on a helicopter rotor in
    forward flight", ARC R&M 3021, 1955 (eqs. (1)-(2) of Sanchez-Cuevas et al. 2017).

``2`` Sanchez-Cuevas, Heredia and Ollero (2017), eq. (4), a quadrotor whose rotors see the
    images of their neighbours and whose body lifts on the fountain between the rotors::

        T_IGE / T_OGE = 1 / (1 - (R/(4z))^2 - R^2 z / (d^2 + 4 z^2)^(3/2)
                               - (R^2/2) z / (2 d^2 + 4 z^2)^(3/2)
                               - 2 R^2 K_b z / (b^2 + 4 z^2)^(3/2))

    with ``d`` the spacing of adjacent rotor axes, ``b`` the diagonal spacing (``b = sqrt(2) d``
    for a square layout) and ``K_b`` the empirical body-lift coefficient (``K_b = 2`` fitted on
    their PQUAD, R = 0.12 m). ``K_b = 0`` is their eq. (3); ``d, b -> inf`` recovers
    Cheeseman-Bennett. Source: P. J. Sanchez-Cuevas, G. Heredia, A. Ollero, "Characterization
    of the aerodynamic ground effect and its influence in multirotor control", Int. J.
    Aerospace Eng. 2017, 1823056, doi:10.1155/2017/1823056.

``0`` none (gain 1).

Clamp near ``z -> 0`` (our interpretation, docs/assumptions.md): Cheeseman-Bennett is singular
at ``z = R/4`` and was validated for ``0.5 <= z/R <= 2`` (Sanchez-Cuevas et al. 2017, Fig. 3).
Each model is evaluated at ``max(z_i, z_min_ratio R)``, default ``z_min_ratio = 0.5``: below
half a radius the gain is held at its value there (Cheeseman-Bennett 4/3; Sanchez-Cuevas with
the X-4 geometry about 1.44). A rotor below the surface (only an upset rotor can be) gets the
same held value. Eq. (4) was written for all rotors at one height; applying it per rotor with
each rotor's own height is our extension to a tilted vehicle or a tilted deck (the paper's own
partial-ground-effect experiments show the gain follows each rotor's own height).

The X-4's rotor radius is ``vehicle.ROTOR_RADIUS_M`` = 0.165 m (Pounds 2007, via
``mdl_quadrotor.m``); in the plus layout ``d = sqrt(2) arm`` and ``b = 2 arm``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

GE_NONE, GE_CHEESEMAN_BENNETT, GE_SANCHEZ_CUEVAS = 0, 1, 2
GE_MODELS = {"none": GE_NONE, "cheeseman_bennett": GE_CHEESEMAN_BENNETT,
             "sanchez_cuevas": GE_SANCHEZ_CUEVAS}  # fmt: skip
#: -, default clamp of z / R (Cheeseman-Bennett validated for z / R >= 0.5)
Z_MIN_RATIO = 0.5
#: -, body-lift coefficient of Sanchez-Cuevas et al. 2017, eq. (4) (fitted on the PQUAD)
K_B_SANCHEZ_CUEVAS = 2.0


class GroundEffectParams(NamedTuple):
    """Ground-effect model (JAX scalars so that they can be vmapped).

    model : 0 none, 1 Cheeseman-Bennett, 2 Sanchez-Cuevas (float; selected with ``where``).
    radius : m, rotor radius ``R``.  z_min_ratio : -, clamp ``z >= z_min_ratio R``.
    d : m, adjacent rotor spacing.  b : m, diagonal rotor spacing.  k_b : -, body lift.
    """

    model: jax.Array
    radius: jax.Array
    z_min_ratio: jax.Array
    d: jax.Array
    b: jax.Array
    k_b: jax.Array


def cheeseman_bennett(z: jax.Array, radius: jax.Array) -> jax.Array:
    """``T_IGE / T_OGE = 1 / (1 - (R / 4z)^2)``, unclamped (valid for ``z > R/4``)."""
    q = radius / (4.0 * z)
    return 1.0 / (1.0 - q * q)


def sanchez_cuevas(
    z: jax.Array, radius: jax.Array, d: jax.Array, b: jax.Array, k_b: jax.Array
) -> jax.Array:
    """Sanchez-Cuevas et al. 2017, eq. (4), unclamped (see module docstring)."""
    r2 = radius * radius
    z2 = 4.0 * z * z
    q = radius / (4.0 * z)

    def p15(a):  # a**1.5 as a sqrt (a hardware instruction; pow is exp(1.5 log a))
        return a * jnp.sqrt(a)

    den = (
        1.0
        - q * q
        - r2 * z / p15(d * d + z2)
        - 0.5 * r2 * z / p15(2.0 * d * d + z2)
        - 2.0 * r2 * k_b * z / p15(b * b + z2)
    )
    return 1.0 / den


def thrust_gain(z: jax.Array, gp: GroundEffectParams) -> jax.Array:
    """Per-rotor gain ``T_IGE / T_OGE`` at rotor heights ``z`` [m] (any shape), clamped."""
    zc = jnp.maximum(z, gp.z_min_ratio * gp.radius)
    cb = cheeseman_bennett(zc, gp.radius)
    sc = sanchez_cuevas(zc, gp.radius, gp.d, gp.b, gp.k_b)
    return jnp.where(gp.model == GE_SANCHEZ_CUEVAS, sc, jnp.where(gp.model == GE_NONE, 1.0, cb))
