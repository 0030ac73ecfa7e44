r"""Sine and cosine that XLA CPU can vectorise: :func:`sincos`, :func:`sin`, :func:`cos`.

Why
---
XLA CPU evaluates ``jnp.sin``/``jnp.cos`` of float64 arrays by calling the C library once per
element. A call inside a fused loop stops LLVM from vectorising that loop, and each call costs
about 8-16 ns. In a batch of 256 quadrotor landings these calls were about 40 % of the run
time (``perf`` profile, docs/performance.md, item 8, "Transcendental library calls").
The functions here compute both values from one argument reduction and two short polynomials,
i.e. plain multiply-adds and selects that vectorise like any other elementwise arithmetic.

Algorithm (float64)
-------------------
1. Argument reduction by pi/2 in four parts (Cody and Waite): ``k = round(2 x / pi)``,
   ``r = (((x - k P1) - k P2) - k P3) - k P4`` with ``P1 + P2 + P3 + P4 = pi/2`` to about
   1e-47; ``P1``, ``P2``, ``P3`` have 33 significant bits, so their products with ``k`` are
   exact for ``|k| < 2**20``, and near a multiple of pi/2 the subtractions cancel exactly.
   The split and the polynomial coefficients below are those of fdlibm (Sun Microsystems,
   1993; ``e_rem_pio2.c``, ``k_sin.c``, ``k_cos.c``), published constants.
2. On ``|r| <= pi/4``: ``sin r = r + r^3 S(r^2)`` (degree-13 odd minimax polynomial) and
   ``cos r = 1 - r^2/2 + r^4 C(r^2)`` (degree 14), the latter with the usual compensation of the
   rounding of ``1 - r^2/2``.
3. Quadrant ``k mod 4`` picks ``(+-sin r, +-cos r)`` or their swap.

Accuracy: within 2 ulp of the C library's correctly rounded-in-practice ``sin``/``cos`` for
``|x| <= 1e6`` rad (tested on random and on near-multiple-of-pi/2 arguments); for larger ``|x|``
the reduction error grows like ``|x| * 2**-53``, i.e. the representation error of ``x`` itself.
Arguments with ``|x| >= 2**50`` (where one ulp of ``x`` exceeds 0.1 rad and no angle is
meaningful) and non-finite arguments give NaN.

Isolation
---------
The argument and the two results pass through ``lax.optimization_barrier``. XLA therefore
evaluates the polynomials once, in a fusion of their own: it neither copies them into every
consumer's fusion (elementwise arithmetic counts as cheap to duplicate, and a rotation matrix
has many consumers) nor contracts their multiply-adds into FMAs differently depending on what
surrounds them, so a run gives the same bits whatever else the program computes (e.g. with or
without a recorded history).

Derivatives
-----------
:func:`sincos` has a custom JVP, ``d(sin, cos) = (cos, -sin) dx``, so forward and reverse mode
reuse the primal values (no polynomial is differentiated).

Other dtypes (float32, complex, integers) fall back to ``jnp.sin``/``jnp.cos``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["sincos", "sin", "cos"]

# pi/2 = P1 + P2 + P3 + P3T; P1, P2, P3 have 33 significant bits (fdlibm e_rem_pio2.c)
_P1 = 1.57079632673412561417e00
_P2 = 6.07710050630396597660e-11
_P3 = 2.02226624871116645580e-21
_P3T = 8.47842766036889956997e-32
_TWO_OVER_PI = 6.36619772367581382433e-01
# minimax coefficients on [-pi/4, pi/4] (fdlibm k_sin.c, k_cos.c)
_S = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_C = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)
#: |x| from which the result is NaN (one ulp of x is then >= 0.125 rad)
HUGE = 2.0**50


def _horner(z: jax.Array, coeffs: tuple[float, ...]) -> jax.Array:
    acc = jnp.full_like(z, coeffs[-1])
    for c in coeffs[-2::-1]:
        acc = c + z * acc
    return acc


def _sincos_f64(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    x = jax.lax.optimization_barrier(x)
    k = jnp.round(x * _TWO_OVER_PI)
    r = (((x - k * _P1) - k * _P2) - k * _P3) - k * _P3T
    z = r * r
    s = r + r * z * _horner(z, _S)
    hz = 0.5 * z
    w = 1.0 - hz
    c = w + (((1.0 - w) - hz) + z * z * _horner(z, _C))
    q = k - 4.0 * jnp.floor(0.25 * k)  # k mod 4 in {0, 1, 2, 3}, exact for |k| < 2**52
    swap = (q == 1.0) | (q == 3.0)
    sin_r = jnp.where(swap, c, s)
    cos_r = jnp.where(swap, s, c)
    sin_x = jnp.where(q >= 2.0, -sin_r, sin_r)
    cos_x = jnp.where((q == 1.0) | (q == 2.0), -cos_r, cos_r)
    bad = ~(jnp.abs(x) < HUGE)  # also NaN and +-inf
    sin_x = jnp.where(bad, jnp.nan, jnp.where(x == 0.0, x, sin_x))  # sin(-0) = -0
    cos_x = jnp.where(bad, jnp.nan, cos_x)
    return jax.lax.optimization_barrier((sin_x, cos_x))


@jax.custom_jvp
def _sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    return _sincos_f64(x)


@_sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = _sincos(x)
    return (s, c), (c * dx, -s * dx)


def sincos(x: jax.Array) -> tuple[jax.Array, jax.Array]:
    """``(sin x, cos x)`` elementwise, ``x`` in rad (see the module docstring for accuracy)."""
    x = jnp.asarray(x)
    if x.dtype != jnp.float64:
        return jnp.sin(x), jnp.cos(x)
    return _sincos(x)


def sin(x: jax.Array) -> jax.Array:
    """``sin x`` elementwise, ``x`` in rad (shares its work with :func:`cos` of the same ``x``)."""
    return sincos(x)[0]


def cos(x: jax.Array) -> jax.Array:
    """``cos x`` elementwise, ``x`` in rad."""
    return sincos(x)[1]
