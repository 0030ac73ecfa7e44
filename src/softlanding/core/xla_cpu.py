"""Low-latency calls of small jitted functions on XLA CPU.

A jitted call of a small solver (a G-MPSP solve is a few hundred microseconds of arithmetic)
can spend as long again in fixed costs that scale with the number of arguments, results and
top-level kernels: each argument and result is a separate buffer, and when a computation has
more than 8 top-level kernels ("thunks") the XLA CPU runtime schedules them on its thread pool
instead of running them in line, which costs tens of microseconds on a small machine.

:class:`PackedFunction` removes both costs for a pure function ``fn(*args) -> pytree``:

* every argument leaf is packed on the host into one float64 vector, and every result leaf
  into one float64 vector that is unpacked on the host (NumPy) after the call: one buffer in,
  one out. Real and boolean dtypes only; integers and booleans round-trip exactly below
  2**53 in magnitude (an argument that does not fit its compiled dtype is refused; integer
  results must stay below 2**53);
* the body runs inside a ``lax.while_loop`` whose trip count (1) is not known at compile time
  and whose carry holds the inputs, so that XLA neither removes the loop nor hoists work out of
  it, and, with the small-loop threshold set by ``import softlanding``
  (``softlanding/__init__.py``), compiles the whole computation as one function.

The result is the same computation (the same operations on the same values), returned as
NumPy arrays; use it at the edge where Python calls a solver repeatedly (timing, a guidance
loop run from Python). Inside traced code call the plain function instead.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np


def _single_call(f: Callable[[jax.Array], jax.Array]) -> Callable[[jax.Array], jax.Array]:
    """Run ``f(z)`` as the body of a while loop with an opaque trip count of one."""

    def g(z: jax.Array) -> jax.Array:
        out0 = jax.eval_shape(f, z)
        # one trip; two only if z[0] is NaN, which recomputes the same value
        trips = jnp.where(z[0] != z[0], 2, 1) if z.shape[0] else jnp.int32(1)

        def body(c):
            i, zz, _ = c
            out = f(zz)
            # loop-variant carry (never true at run time) so XLA keeps the work in the loop
            zz = jnp.where(i < 0, zz + 1.0, zz)
            return i + 1, zz, out

        init = (jnp.int32(0), z, jnp.zeros(out0.shape, out0.dtype))
        return jax.lax.while_loop(lambda c: c[0] < trips, body, init)[2]

    return g


class PackedFunction:
    """``fn`` compiled for one fixed signature, called with packed float64 input and output.

    Parameters
    ----------
    fn : callable
        Pure function ``fn(*args) -> pytree of arrays`` (traceable by JAX).
    *example_args
        Arguments that fix the signature: the pytree structure, shapes and dtypes every call
        must match (values are not used).

    Calling the object with arguments of that signature returns ``fn``'s result pytree with
    NumPy leaves.
    """

    def __init__(self, fn: Callable[..., Any], *example_args: Any) -> None:
        leaves, self._in_tree = jax.tree.flatten(example_args)
        self._in_specs = [(np.shape(v), np.result_type(v)) for v in leaves]
        out = jax.eval_shape(fn, *example_args)
        out_leaves, self._out_tree = jax.tree.flatten(out)
        self._out_specs = [(tuple(s.shape), np.dtype(s.dtype)) for s in out_leaves]
        for where, specs in (("argument", self._in_specs), ("result", self._out_specs)):
            for _, dtype in specs:
                if dtype.kind not in "biuf":
                    raise TypeError(f"PackedFunction: {where} dtype {dtype} is not real or bool")
        in_specs, in_tree = self._in_specs, self._in_tree

        def packed(z: jax.Array) -> jax.Array:
            parts, o = [], 0
            for shape, dtype in in_specs:
                n = int(np.prod(shape, dtype=np.int64))
                parts.append(z[o : o + n].reshape(shape).astype(dtype))
                o += n
            res = fn(*jax.tree.unflatten(in_tree, parts))
            flat = [jnp.ravel(v).astype(jnp.float64) for v in jax.tree.leaves(res)]
            return jnp.concatenate(flat) if flat else jnp.zeros(0)

        self._out_slices, o = [], 0
        for shape, dtype in self._out_specs:
            n = int(np.prod(shape, dtype=np.int64))
            self._out_slices.append((slice(o, o + n), shape, dtype))
            o += n
        self._size = sum(int(np.prod(s, dtype=np.int64)) for s, _ in self._in_specs)
        self._call = jax.jit(_single_call(packed))

    def pack(self, *args: Any) -> np.ndarray:
        """The packed float64 input vector for ``args`` (checked against the signature)."""
        leaves, tree = jax.tree.flatten(args)
        if tree != self._in_tree:
            raise ValueError(f"arguments do not match the compiled signature: {tree}")
        parts = []
        for v, (shape, dtype) in zip(leaves, self._in_specs, strict=True):
            raw = v if type(v) is np.ndarray else np.asarray(v)
            if raw.dtype.kind not in "biuf":
                raise ValueError(f"argument dtype {raw.dtype} is not real or bool")
            if raw.shape != shape:
                raise ValueError(f"argument shape {raw.shape} does not match the compiled {shape}")
            # a fraction for an integer leaf, 0.5 for a bool, or an integer beyond 2**53 (a
            # leaf already of a <= 32-bit compiled dtype always fits float64: not checked)
            checked = dtype.kind in "biu" and (raw.dtype != dtype or dtype.itemsize > 4)
            if checked and not np.array_equal(raw.astype(np.float64).astype(dtype), raw):
                raise ValueError(f"argument values do not fit the compiled dtype {dtype}")
            parts.append(raw.reshape(-1))
        if not parts:
            return np.zeros(0)
        return np.concatenate(parts, dtype=np.float64)

    def call_packed(self, z: Any) -> jax.Array:
        """Run on a packed input vector (from :meth:`pack`); returns the packed output."""
        return self._call(z)

    def unpack(self, out: Any) -> Any:
        """The result pytree (NumPy leaves) from a packed output vector."""
        flat = np.array(out, dtype=np.float64)  # one writable host copy; leaves are views
        leaves = []
        for sl, shape, dtype in self._out_slices:
            v = flat[sl].reshape(shape)
            leaves.append(v if dtype == np.float64 else v.astype(dtype))
        return self._out_tree.unflatten(leaves)

    def __call__(self, *args: Any) -> Any:
        return self.unpack(self._call(self.pack(*args)))

    def lower(self, *args: Any) -> Any:
        """``jax.jit(...).lower`` of the packed call for ``args`` (to inspect or time compile)."""
        return self._call.lower(self.pack(*args))
