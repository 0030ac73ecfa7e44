r"""``vmap`` with the batch as the minor (last, contiguous) axis: :func:`vmap_minor`.

Why
---
``jax.vmap`` puts the batch on the *leading* axis. For the small state vectors of this
package (a 7-state lander, a 12-state quadrotor) that is a poor memory layout on XLA CPU:
a batch of ``B`` states is stored ``(B, 7)``, so every component ``x[i]`` the model reads is
a strided column, every ``jnp.stack`` writes columns back, and XLA's loop emitter cannot use
SIMD lanes across the batch. Measured on the 2-core AVX-512 machine (see
``docs/performance.md``): the forward-mode Jacobian of the lander's RK4 step, vmapped over
the 100 points of a G-MPSP trajectory, costs several times what the same arithmetic costs
with the batch on the minor axis.

What
----
:func:`vmap_minor` has ``jax.vmap``'s meaning for evaluation (``in_axes`` as an int,
``None`` or a pytree prefix per positional argument, one int ``out_axes``; the same values,
dtypes and shapes, up to the rounding of sums taken in another order) but computes with
every batched intermediate of shape ``aval.shape + (B,)``: the batch is the contiguous
axis, so ``x[i]`` of a batch of vectors is a contiguous ``(B,)`` row and each elementwise
operation is one vectorised loop over ``B``. Unbatched arguments are passed to ``fun`` as
they are (static uses such as ``x[:n]`` work, as with ``jax.vmap``).

How
---
The function is traced once to a jaxpr for a single example, and the jaxpr is evaluated by a
small interpreter. Each equation is evaluated on the batched values with a batch-last rule:

* elementwise primitives: unbatched operands are broadcast, the primitive is bound as is;
* structural primitives (``slice``, ``squeeze``, ``reshape``, ``broadcast_in_dim``,
  ``concatenate``, ``split``, ``stack``, ``transpose``, ``pad``, reductions; ``gather``,
  ``scatter*``, ``dynamic_slice`` and ``dynamic_update_slice`` at unbatched indices): the
  batch axis is appended to the primitive's parameters;
* ``dot_general`` of small operands: a broadcast multiply and a sum over the contracted
  axes, accumulated in the output dtype (a dot kernel per tiny product is slow on CPU);
* ``jit`` and ``checkpoint`` bodies and ``custom_jvp``/``custom_vjp`` functions: evaluated
  inline (their primal computation, see *Limits*);
* control flow: ``cond`` with a batched index evaluates every branch and selects;
  ``while`` with a batched predicate runs until no lane continues and freezes finished
  lanes (as ``jax.vmap`` does); ``scan`` carries the batch on the minor axis;
* the cases above with batched indices (a gather at per-lane indices, ...) and a short list
  of known primitives (the PRNG primitives on key arrays, ``_PER_EQUATION``) are evaluated by
  ``jax.vmap`` of that one equation: correct, with the batch moved to the front and back
  around it.

Equations whose inputs are all unbatched are evaluated unbatched, once.

Safety switch
-------------
The interpreter reads JAX's internal jaxpr representation (``jax.extend.core``, primitive
names and parameters), which a JAX release may change. It therefore never guesses: a
primitive it has no rule for, or any error while interpreting (an internal API that moved),
makes :func:`vmap_minor` fall back to plain ``jax.vmap`` of the *whole* function, with a
one-time :class:`BatchLayoutWarning` that names the reason; the result is then the same up
to rounding, only slower. ``SOFTLANDING_VMAP_MINOR=0`` in the environment always uses
``jax.vmap``. Where it is used (only the quadrotor Monte Carlo chunks; the G-MPSP solver and
everything a user supplies go through public transforms only) it is tested against
``jax.vmap`` (``tests/core/test_lanes.py``, ``tests/montecarlo/test_quadrotor_adapter.py``).

Limits
------
* The interpreter evaluates; it defines no derivative rules. Differentiate *inside*
  (``vmap_minor(jax.jacfwd(f))``, as the G-MPSP sensitivity pass does). Derivatives taken
  *through* ``vmap_minor`` are those of the traced primal operations: the custom rule of a
  ``custom_jvp``/``custom_vjp`` function inside is not used, so e.g. the gradient of
  ``jax.nn.relu`` at 0 or of ``jax.nn.softplus`` at 0 differs from ``jax.vmap``'s, and a
  ``custom_vjp`` around a ``while_loop`` cannot be reverse-differentiated.
* No ``axis_name``/``axis_size``, keyword arguments or pytree ``out_axes``.
* Each loop body is traced a few times to find which carries are batched, so deeply
  nested loops take longer to trace (not to run).
* Side effects (callbacks, prints) inside are evaluated by the ``jax.vmap`` fallback.
"""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Callable, Sequence
from typing import Any

import jax
import jax.extend as jex
import jax.numpy as jnp
from jax import lax

__all__ = ["BatchLayoutWarning", "vmap_minor"]


class BatchLayoutWarning(RuntimeWarning):
    """:func:`vmap_minor` fell back to ``jax.vmap`` (same results, slower)."""


class _UnsupportedError(Exception):
    """A primitive without a batch-last rule (the whole function falls back to jax.vmap)."""


_WARNED: set[str] = set()


def _enabled() -> bool:
    return os.environ.get("SOFTLANDING_VMAP_MINOR", "1").strip() != "0"


def _warn_once(reason: str) -> None:
    if reason not in _WARNED:
        _WARNED.add(reason)
        warnings.warn(
            f"vmap_minor fell back to jax.vmap ({reason}): same results, slower",
            BatchLayoutWarning,
            stacklevel=3,
        )


# contractions up to this many multiply-adds per lane are expanded into a broadcast multiply
# and a sum; larger ones use the jax.vmap fallback (a batched dot kernel)
_DOT_EXPAND_MAX = 4096

_ELEMENTWISE_NAMES = (
    "abs acos acosh add add_any and asin asinh atan atan2 atanh cbrt ceil clamp conj cos "
    "cosh copy digamma div eq erf erf_inv erfc exp exp2 expm1 floor ge gt imag "
    "integer_pow is_finite le lgamma log log1p logistic lt max min mul ne neg nextafter not "
    "or pow real rem round rsqrt select_n sign sin sinh sqrt square sub tan tanh xor "
    "convert_element_type reduce_precision shift_left shift_right_logical "
    "shift_right_arithmetic population_count clz"
)
_ELEMENTWISE = frozenset(_ELEMENTWISE_NAMES.split(" "))
_REDUCTIONS = frozenset(
    ["reduce_sum", "reduce_max", "reduce_min", "reduce_prod", "reduce_and", "reduce_or"]
    + ["argmax", "argmin"]
)
_INLINE_CALLS = frozenset(["pjit", "jit", "closed_call", "remat2", "checkpoint"])
# known primitives evaluated by ``jax.vmap`` of the single equation (PRNG primitives on key
# arrays: a few per noise block, not worth a batch-last rule)
_PER_EQUATION = frozenset(
    ["random_bits", "random_fold_in", "random_split", "random_wrap", "random_unwrap"]
    + ["random_seed", "threefry2x32"]
)


def vmap_minor(
    fun: Callable[..., Any],
    in_axes: int | None | Sequence[Any] = 0,
    out_axes: int = 0,
) -> Callable[..., Any]:
    """Vectorise ``fun`` like ``jax.vmap(fun, in_axes, out_axes)``, computing with the batch
    as the minor axis of every intermediate (see the module docstring).

    Parameters
    ----------
    fun : function of arrays (pytrees allowed) to vectorise.
    in_axes : batch axis of each positional argument: an int, ``None`` (not batched) or, per
        argument, a pytree prefix of such values (as ``jax.vmap``).
    out_axes : axis of the batch in every output leaf (one int for all outputs).

    Returns
    -------
    The vectorised function. It is traceable: it may be jitted, vmapped again or scanned.
    """

    def wrapped(*args: Any) -> Any:
        if not _enabled():
            return jax.vmap(fun, in_axes=in_axes, out_axes=out_axes)(*args)
        try:
            return interpreted(*args)
        except _UnsupportedError as exc:
            reason = f"no batch-last rule for primitive {exc}"
        except (ValueError, TypeError) as exc:
            if str(exc).startswith("vmap_minor") or "in_axes" in str(exc):
                raise  # the caller's own error (axes, sizes), as jax.vmap would raise it
            reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        except Exception as exc:  # an internal JAX API that changed: never a wrong result
            reason = f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}"
        _warn_once(reason)
        return jax.vmap(fun, in_axes=in_axes, out_axes=out_axes)(*args)

    def interpreted(*args: Any) -> Any:
        axes = in_axes if isinstance(in_axes, list | tuple) else (in_axes,) * len(args)
        if len(axes) != len(args):
            raise ValueError(f"in_axes has {len(axes)} entries for {len(args)} arguments")
        leaves: list[Any] = []
        leaf_axes: list[int | None] = []
        treedefs = []
        for a, ax in zip(args, axes, strict=True):
            flat, tdef = jax.tree_util.tree_flatten(a)
            treedefs.append(tdef)
            ax_flat = _broadcast_prefix(ax, a, len(flat))
            leaves.extend(flat)
            leaf_axes.extend(ax_flat)
        sizes = {
            jnp.shape(x)[ax] for x, ax in zip(leaves, leaf_axes, strict=True) if ax is not None
        }
        if len(sizes) != 1:
            raise ValueError(
                "vmap_minor needs at least one batched argument and one batch size "
                f"(got sizes {sorted(sizes)})"
            )
        (size,) = sizes
        examples = []
        values = []
        pos = []
        for k, (x, ax) in enumerate(zip(leaves, leaf_axes, strict=True)):
            if ax is None:
                continue  # unbatched leaves are closed over as they are (as jax.vmap passes them)
            x = jnp.asarray(x)
            ax = ax % x.ndim
            shape = x.shape[:ax] + x.shape[ax + 1 :]
            examples.append(
                jax.ShapeDtypeStruct(shape, x.dtype, weak_type=getattr(x, "weak_type", False))
            )
            values.append((jnp.moveaxis(x, ax, -1), True))
            pos.append(k)

        counts = [t.num_leaves for t in treedefs]

        def flat_fun(*batched: Any) -> Any:
            flat = list(leaves)
            for k, v in zip(pos, batched, strict=True):
                flat[k] = v
            rebuilt = []
            i = 0
            for tdef, c in zip(treedefs, counts, strict=True):
                rebuilt.append(jax.tree_util.tree_unflatten(tdef, flat[i : i + c]))
                i += c
            return fun(*rebuilt)

        closed, out_shape = jax.make_jaxpr(flat_fun, return_shape=True)(*examples)
        out_tree = jax.tree_util.tree_structure(out_shape)
        outs = _eval_closed(closed, values, size)
        results = []
        for (v, b), aval in zip(outs, closed.out_avals, strict=True):
            if not b:
                v = _to_batched(v, aval.shape, size)
            results.append(jnp.moveaxis(v, -1, out_axes))
        return jax.tree_util.tree_unflatten(out_tree, results)

    return wrapped


def _broadcast_prefix(ax: Any, tree: Any, n: int) -> list[int | None]:
    if ax is None or isinstance(ax, int):
        return [ax] * n
    out: list[int | None] = []
    jax.tree_util.tree_map(
        lambda a, sub: out.extend([a] * len(jax.tree_util.tree_leaves(sub))),
        ax,
        tree,
        is_leaf=lambda z: z is None,
    )
    if len(out) != n:
        raise ValueError("in_axes does not match the structure of the arguments")
    return out


# ----------------------------------------------------------------------------- interpreter

Value = tuple[Any, bool]  # (array, batched); a batched array has the batch as its last axis


def _to_batched(x: Any, shape: tuple[int, ...], size: int) -> Any:
    """Broadcast an unbatched value of logical ``shape`` to ``shape + (size,)``."""
    x = jnp.asarray(x)
    return lax.broadcast_in_dim(x, tuple(shape) + (size,), tuple(range(x.ndim)))


# ``jax.extend.core.DropVar`` (an unused equation output) is absent from jax 0.7.0; there
# a dropped output is simply stored under its own, never read, variable
_DROP_VAR = getattr(jex.core, "DropVar", None)


def _eval_closed(closed: Any, args: Sequence[Value], size: int) -> list[Value]:
    consts = [(c, False) for c in closed.consts]
    return _eval_jaxpr(closed.jaxpr, consts, args, size)


def _eval_jaxpr(jaxpr: Any, consts: Sequence[Value], args: Sequence[Value], size: int):
    env: dict[Any, Value] = {}

    def read(v: Any) -> Value:
        if isinstance(v, jex.core.Literal):
            return (v.val, False)
        return env[v]

    for var, val in zip(jaxpr.constvars, consts, strict=True):
        env[var] = val
    for var, val in zip(jaxpr.invars, args, strict=True):
        env[var] = val
    for eqn in jaxpr.eqns:
        invals = [read(v) for v in eqn.invars]
        outs = _eval_eqn(eqn, invals, size)
        for var, val in zip(eqn.outvars, outs, strict=True):
            if _DROP_VAR is None or not isinstance(var, _DROP_VAR):
                env[var] = val
    return [read(v) for v in jaxpr.outvars]


def _bind_plain(eqn: Any, args: Sequence[Any]) -> list[Any]:
    bp = eqn.primitive.get_bind_params(eqn.params)
    subfuns, params = bp if isinstance(bp, tuple) else ((), bp)  # older JAX: a pair
    out = eqn.primitive.bind(*subfuns, *args, **params)
    return list(out) if eqn.primitive.multiple_results else [out]


def _eval_eqn(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    name = eqn.primitive.name
    if not any(b for _, b in invals):
        return [(o, False) for o in _bind_plain(eqn, [v for v, _ in invals])]
    rule = _RULES.get(name)
    if rule is None and name in _ELEMENTWISE:
        rule = _elementwise
    elif rule is None and name in _REDUCTIONS:
        rule = _same_params_append_none
    if rule is None and name in _PER_EQUATION:
        return _fallback(eqn, invals)
    if rule is None:
        raise _UnsupportedError(name)
    out = rule(eqn, invals, size)
    if out is not NotImplemented:
        return out
    return _fallback(eqn, invals)


def _fallback(eqn: Any, invals: Sequence[Value]) -> list[Value]:
    """``jax.vmap`` of the single equation (batch moved to the front and back)."""

    def f(*args: Any) -> list[Any]:
        return _bind_plain(eqn, args)

    axes = [-1 if b else None for _, b in invals]
    outs = jax.vmap(f, in_axes=axes, out_axes=-1)(*[v for v, _ in invals])
    return [(o, True) for o in outs]


# ----------------------------------------------------------------------------- rules


def _elementwise(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    out_shape = tuple(eqn.outvars[0].aval.shape)
    rank = len(out_shape)
    args = []
    for (v, b), var in zip(invals, eqn.invars, strict=True):
        shape = tuple(var.aval.shape)
        if not b and shape == () and eqn.primitive.name not in ("select_n", "clamp"):
            args.append(v)  # an unbatched scalar operand stays a scalar
            continue
        if shape != out_shape or not b:
            # scalars and size-1 axes broadcast (operands of equal rank align axis by axis)
            dims = tuple(range(rank - len(shape), rank))
            if b:
                dims = dims + (rank,)
            v = lax.broadcast_in_dim(jnp.asarray(v), out_shape + (size,), dims)
        args.append(v)
    return [(o, True) for o in _bind_plain(eqn, args)]


def _bitcast(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """Elementwise when the bit width does not change (else a shape change: per equation)."""
    src = eqn.invars[0].aval.dtype
    dst = eqn.outvars[0].aval.dtype
    if jnp.dtype(src).itemsize != jnp.dtype(dst).itemsize:
        return NotImplemented
    return _elementwise(eqn, invals, size)


def _batched_all(invals: Sequence[Value], invars: Sequence[Any], size: int) -> list[Any]:
    """The arrays of ``invals``, unbatched ones broadcast (``invars`` give their shapes)."""
    return [
        v if b else _to_batched(v, tuple(var.aval.shape), size)
        for (v, b), var in zip(invals, invars, strict=True)
    ]


def _same_params_append_none(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """Primitives whose parameters name leading axes only (reductions, squeeze, split,
    concatenate): the appended batch axis needs no change."""
    args = _batched_all(invals, eqn.invars, size)
    params = dict(eqn.params)
    if "out_sharding" in params:
        params["out_sharding"] = None
    out = eqn.primitive.bind(*args, **params)
    outs = list(out) if eqn.primitive.multiple_results else [out]
    return [(o, True) for o in outs]


def _slice(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    ((x, _),) = invals
    p = eqn.params
    strides = p["strides"]
    out = lax.slice(
        x,
        tuple(p["start_indices"]) + (0,),
        tuple(p["limit_indices"]) + (size,),
        None if strides is None else tuple(strides) + (1,),
    )
    return [(out, True)]


def _broadcast_in_dim(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    x, _ = invals[0]
    if len(invals) > 1:  # dynamic shapes
        return NotImplemented
    p = eqn.params
    shape = tuple(p["shape"])
    out = lax.broadcast_in_dim(x, shape + (size,), tuple(p["broadcast_dimensions"]) + (len(shape),))
    return [(out, True)]


def _reshape(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    p = eqn.params
    if p.get("dimensions") is not None or len(invals) > 1:
        return NotImplemented
    ((x, _),) = invals
    return [(lax.reshape(x, tuple(p["new_sizes"]) + (size,)), True)]


def _transpose(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    ((x, _),) = invals
    perm = tuple(eqn.params["permutation"])
    return [(lax.transpose(x, perm + (len(perm),)), True)]


def _dot_general(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """Small contractions as a broadcast multiply and a sum over the contracted axes."""
    (lhs, lb), (rhs, rb) = invals
    lshape = tuple(eqn.invars[0].aval.shape)
    rshape = tuple(eqn.invars[1].aval.shape)
    (lc, rc), (lbat, rbat) = eqn.params["dimension_numbers"]
    lc, rc, lbat, rbat = (tuple(int(a) for a in d) for d in (lc, rc, lbat, rbat))
    lfree = tuple(i for i in range(len(lshape)) if i not in lc and i not in lbat)
    rfree = tuple(i for i in range(len(rshape)) if i not in rc and i not in rbat)
    nbat, nlf, nrf, nc = len(lbat), len(lfree), len(rfree), len(lc)
    work = (
        math.prod(lshape[i] for i in lbat)
        * math.prod(lshape[i] for i in lfree)
        * math.prod(rshape[i] for i in rfree)
        * math.prod(lshape[i] for i in lc)
    )
    if work > _DOT_EXPAND_MAX:
        return NotImplemented
    out_dtype = eqn.outvars[0].aval.dtype
    dtype = jnp.float32 if out_dtype in (jnp.float16, jnp.bfloat16) else out_dtype
    full = (
        tuple(lshape[i] for i in lbat)
        + tuple(lshape[i] for i in lfree)
        + tuple(rshape[i] for i in rfree)
        + tuple(lshape[i] for i in lc)
    )

    def place(x: Any, batched: bool, bat: tuple, free: tuple, con: tuple, offset: int):
        # target position of each operand axis in ``full + (size,)``
        pos = {}
        for k, a in enumerate(bat):
            pos[a] = k
        for k, a in enumerate(free):
            pos[a] = offset + k
        for k, a in enumerate(con):
            pos[a] = nbat + nlf + nrf + k
        ndim = len(pos)
        dims = tuple(pos[a] for a in range(ndim))
        if batched:
            dims = dims + (len(full),)
        else:
            x = jnp.asarray(x)
        return lax.broadcast_in_dim(x.astype(dtype), full + (size,), dims)

    L = place(lhs, lb, lbat, lfree, lc, nbat)
    R = place(rhs, rb, rbat, rfree, rc, nbat + nlf)
    prod = L * R
    if nc:
        axes = tuple(range(nbat + nlf + nrf, nbat + nlf + nrf + nc))
        prod = (
            jnp.any(prod, axis=axes)
            if dtype == jnp.bool_
            else jnp.sum(prod, axis=axes, dtype=dtype)
        )
    return [(prod.astype(out_dtype), True)]


def _pad(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    (x, _), (pad_value, pb) = invals
    if pb:
        return NotImplemented
    config = tuple(eqn.params["padding_config"]) + ((0, 0, 0),)
    return [(lax.pad(x, jnp.asarray(pad_value, dtype=x.dtype), config), True)]


def _gather(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """Gather from a batched operand at unbatched indices: the batch is one more offset
    (window) axis, taken whole and placed last in the output."""
    (x, _), (_, ib) = invals
    if ib:
        return NotImplemented
    p = dict(eqn.params)
    dn = p["dimension_numbers"]
    out_rank = len(eqn.outvars[0].aval.shape)
    p["dimension_numbers"] = dn._replace(offset_dims=tuple(dn.offset_dims) + (out_rank,))
    p["slice_sizes"] = tuple(p["slice_sizes"]) + (size,)
    return [(eqn.primitive.bind(x, invals[1][0], **p), True)]


def _scatter(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """Scatter at unbatched indices into a batched operand: the batch is one more window
    axis of the updates (their last), mapped to the operand's last axis."""
    if invals[1][1] or len(invals) != 3:
        return NotImplemented
    operand, updates = _batched_all([invals[0], invals[2]], [eqn.invars[0], eqn.invars[2]], size)
    p = dict(eqn.params)
    dn = p["dimension_numbers"]
    rank_u = len(eqn.invars[2].aval.shape)
    p["dimension_numbers"] = dn._replace(
        update_window_dims=tuple(dn.update_window_dims) + (rank_u,)
    )
    bp = eqn.primitive.get_bind_params(p)
    subfuns, params = bp if isinstance(bp, tuple) else ((), bp)
    out = eqn.primitive.bind(*subfuns, operand, invals[1][0], updates, **params)
    return [(out, True)]


def _dynamic_slice(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    (x, _), idx = invals[0], invals[1:]
    if any(b for _, b in idx) or not idx:
        return NotImplemented
    zero = jnp.zeros((), dtype=jnp.asarray(idx[0][0]).dtype)
    sizes = tuple(eqn.params["slice_sizes"]) + (size,)
    return [(lax.dynamic_slice(x, [v for v, _ in idx] + [zero], sizes), True)]


def _dynamic_update_slice(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    idx = invals[2:]
    if any(b for _, b in idx) or not idx:
        return NotImplemented
    operand, update = _batched_all(invals[:2], eqn.invars[:2], size)
    zero = jnp.zeros((), dtype=jnp.asarray(idx[0][0]).dtype)
    return [(lax.dynamic_update_slice(operand, update, [v for v, _ in idx] + [zero]), True)]


def _inline_call(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    closed = eqn.params.get("jaxpr")
    if closed is None:
        closed = eqn.params.get("call_jaxpr")
    if closed is None:
        return NotImplemented
    if isinstance(closed, jex.core.Jaxpr):
        return _eval_jaxpr(closed, [], invals, size)
    return _eval_closed(closed, invals, size)


def _custom_call(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    closed = eqn.params.get("call_jaxpr", eqn.params.get("fun_jaxpr"))
    if closed is None:
        return NotImplemented
    n = len(closed.jaxpr.invars)
    return _eval_closed(closed, list(invals)[len(invals) - n :], size)


def _force(vals: Sequence[Value], avals: Sequence[Any], flags: Sequence[bool], size: int):
    out = []
    for (v, b), aval, f in zip(vals, avals, flags, strict=True):
        if f and not b:
            v = _to_batched(v, tuple(aval.shape), size)
        out.append((v, f or b))
    return out


def _flags(closed: Any, in_flags: Sequence[bool], size: int) -> list[bool]:
    """Which outputs of ``closed`` are batched for the given batched inputs (abstractly)."""
    args = []
    for var, f in zip(closed.jaxpr.invars, in_flags, strict=True):
        shape = tuple(var.aval.shape) + ((size,) if f else ())
        args.append((jax.ShapeDtypeStruct(shape, var.aval.dtype), f))
    result: list[bool] = []

    def probe(*arrs: Any) -> list[Any]:
        outs = _eval_closed(closed, [(a, f) for a, (_, f) in zip(arrs, args, strict=True)], size)
        result[:] = [b for _, b in outs]
        return [o for o, _ in outs]

    jax.eval_shape(probe, *[a for a, _ in args])
    return result


def _cond(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    branches = eqn.params["branches"]
    (index, ib), ops = invals[0], list(invals[1:])
    avals = [v.aval for v in eqn.outvars]
    if not ib:
        flags = [False] * len(avals)
        for br in branches:
            br_flags = _flags(br, [b for _, b in ops], size)
            flags = [a or b for a, b in zip(flags, br_flags, strict=True)]

        def make(br: Any) -> Callable[..., Any]:
            def run(*arrs: Any) -> list[Any]:
                vals = [(a, b) for a, (_, b) in zip(arrs, ops, strict=True)]
                out = _force(_eval_closed(br, vals, size), avals, flags, size)
                return [o for o, _ in out]

            return run

        outs = lax.switch(index, [make(br) for br in branches], *[v for v, _ in ops])
        return list(zip(outs, flags, strict=True))
    results = [
        _force(_eval_closed(br, ops, size), avals, [True] * len(avals), size) for br in branches
    ]
    out = []
    for k, aval in enumerate(avals):
        cases = [r[k][0] for r in results]
        shape = tuple(aval.shape)
        idx = lax.broadcast_in_dim(index, shape + (size,), (len(shape),))
        idx = idx != 0 if len(cases) == 2 else jnp.clip(idx, 0, len(cases) - 1)
        out.append((lax.select_n(idx, *cases), True))
    return out


def _fixed_point(
    body: Any, pre: Sequence[bool], carry: list[bool], post: Sequence[bool], size: int
) -> list[bool]:
    """Carry flags stable under ``body`` (inputs ``pre + carry + post``, first outputs the
    carry): a carry is batched if it starts batched or the body makes it so."""
    while True:
        out = _flags(body, list(pre) + carry + list(post), size)[: len(carry)]
        new = [a or b for a, b in zip(carry, out, strict=True)]
        if new == carry:
            return carry
        carry = new


def _while(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    p = eqn.params
    cj, bj = p["cond_jaxpr"], p["body_jaxpr"]
    nc, nb = p["cond_nconsts"], p["body_nconsts"]
    cconsts, bconsts, init = invals[:nc], invals[nc : nc + nb], list(invals[nc + nb :])
    avals = [v.aval for v in eqn.outvars]
    flags = _fixed_point(bj, [b for _, b in bconsts], [b for _, b in init], [], size)
    pred_batched = _flags(cj, [b for _, b in cconsts] + flags, size)[0]
    if pred_batched:
        flags = [True] * len(init)
    init = _force(init, avals, flags, size)

    def cond_val(carry: Sequence[Any]) -> Any:
        vals = list(cconsts) + list(zip(carry, flags, strict=True))
        ((pred, pb),) = _eval_closed(cj, vals, size)
        return pred

    def body_val(carry: Sequence[Any]) -> list[Any]:
        vals = list(bconsts) + list(zip(carry, flags, strict=True))
        out = _force(_eval_closed(bj, vals, size), avals, flags, size)
        return [o for o, _ in out]

    if not pred_batched:
        outs = lax.while_loop(cond_val, body_val, [v for v, _ in init])
        return list(zip(outs, flags, strict=True))

    def cond_any(carry: Sequence[Any]) -> Any:
        return jnp.any(cond_val(carry))

    def body_masked(carry: Sequence[Any]) -> list[Any]:
        live = cond_val(carry)
        new = body_val(carry)
        out = []
        for old, nw in zip(carry, new, strict=True):
            m = lax.broadcast_in_dim(live, jnp.shape(old), (jnp.ndim(old) - 1,))
            out.append(lax.select(m, nw, old))
        return out

    outs = lax.while_loop(cond_any, body_masked, [v for v, _ in init])
    return [(o, True) for o in outs]


def _scan(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    p = eqn.params
    body = p["jaxpr"]
    ncon, ncar = p["num_consts"], p["num_carry"]
    consts, init, xs = invals[:ncon], list(invals[ncon : ncon + ncar]), invals[ncon + ncar :]
    car_avals = [v.aval for v in eqn.outvars[:ncar]]
    x_flags = [b for _, b in xs]
    c_flags = [b for _, b in consts]
    carry_flags = _fixed_point(body, c_flags, [b for _, b in init], x_flags, size)
    y_flags = _flags(body, c_flags + carry_flags + x_flags, size)[ncar:]
    init = _force(init, car_avals, carry_flags, size)

    def step(carry: Sequence[Any], x: Sequence[Any]) -> tuple[list[Any], list[Any]]:
        vals = (
            list(consts)
            + list(zip(carry, carry_flags, strict=True))
            + list(zip(x, x_flags, strict=True))
        )
        out = _eval_closed(body, vals, size)
        y_avals = [v.aval for v in body.jaxpr.outvars[ncar:]]
        c = _force(out[:ncar], car_avals, carry_flags, size)
        y = _force(out[ncar:], y_avals, y_flags, size)
        return [v for v, _ in c], [v for v, _ in y]

    carry, ys = lax.scan(
        step,
        [v for v, _ in init],
        [v for v, _ in xs],
        length=p["length"],
        reverse=p["reverse"],
        unroll=p["unroll"],
    )
    return list(zip(carry, carry_flags, strict=True)) + list(zip(ys, y_flags, strict=True))


def _barrier(eqn: Any, invals: Sequence[Value], size: int) -> list[Value]:
    """``optimization_barrier`` is an identity on its operands: layout-agnostic."""
    del eqn, size
    outs = lax.optimization_barrier([v for v, _ in invals])
    return list(zip(outs, [b for _, b in invals], strict=True))


_RULES: dict[str, Callable[..., Any]] = {
    "bitcast_convert_type": _bitcast,
    "optimization_barrier": _barrier,
    "slice": _slice,
    "stack": _same_params_append_none,
    "pad": _pad,
    "gather": _gather,
    "scatter": _scatter,
    "scatter-add": _scatter,
    "scatter-mul": _scatter,
    "scatter-min": _scatter,
    "scatter-max": _scatter,
    "dynamic_slice": _dynamic_slice,
    "dynamic_update_slice": _dynamic_update_slice,
    "squeeze": _same_params_append_none,
    "concatenate": _same_params_append_none,
    "split": _same_params_append_none,
    "broadcast_in_dim": _broadcast_in_dim,
    "reshape": _reshape,
    "transpose": _transpose,
    "dot_general": _dot_general,
    "cond": _cond,
    "while": _while,
    "scan": _scan,
    "custom_jvp_call": _custom_call,
    "custom_vjp_call": _custom_call,
    "custom_vjp_call_jaxpr": _custom_call,
}
for _name in _INLINE_CALLS:
    _RULES[_name] = _inline_call
