"""XLA CPU set-up at import and the packed low-latency call."""

from __future__ import annotations

import os
import subprocess
import sys
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import softlanding
from softlanding.core import smalllinalg
from softlanding.core.xla_cpu import PackedFunction


def test_import_sets_the_small_loop_and_ynn_flags():
    # conftest imports softlanding before jax, as docs/performance.md asks of scripts
    assert softlanding.XLA_TUNED
    flags = os.environ["XLA_FLAGS"]
    assert "xla_cpu_small_while_loop_byte_threshold=" in flags
    tested_jaxlib = softlanding._jaxlib_version()[:2] in softlanding._YNN_FLAG_JAXLIB
    assert ("--xla_cpu_experimental_ynn_fusion_type=" in flags) == tested_jaxlib
    assert "xla_force_host_platform_device_count" not in softlanding.XLA_SETTINGS
    wide = tested_jaxlib and softlanding._cpu_has_avx512()
    assert ("--xla_cpu_prefer_vector_width=512" in flags) == wide
    # a width of the user's own is kept
    out = _probe({"XLA_FLAGS": "--xla_cpu_prefer_vector_width=128"})
    assert "prefer_vector_width=128" in out and "prefer_vector_width=512" not in out


def test_cpu_dispatch_is_synchronous_unless_opted_out():
    assert softlanding.SYNC_DISPATCH
    code = "import softlanding; print(softlanding.SYNC_DISPATCH)"
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    for extra, want in (
        ({}, "True"),
        ({"SOFTLANDING_XLA_TUNING": "0"}, "False"),
        ({"JAX_CPU_ENABLE_ASYNC_DISPATCH": "1"}, "False"),
    ):
        res = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=base | extra
        )
        assert res.stdout.strip() == want, (extra, res.stderr)


def _loop(x):
    return jax.lax.scan(lambda c, _: (c * 1.01 + 1.0, None), x, None, length=50)[0]


def test_a_scan_compiles_into_one_function():
    hlo = jax.jit(_loop).lower(jnp.ones(7)).compile().as_text()
    assert "xla_cpu_small_call" in hlo


def _probe(env: dict[str, str]) -> str:
    code = "import softlanding, os; print(softlanding.XLA_TUNED, os.environ.get('XLA_FLAGS', ''))"
    full = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"} | env
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=full
    ).stdout.strip()


def test_opt_out_and_user_flags_win():
    assert _probe({"SOFTLANDING_XLA_TUNING": "0"}) == "False"
    # the user's own backend options are kept and the small-loop key is merged in
    out = _probe({"XLA_FLAGS": "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling=1"})
    assert "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling=1," in out
    assert out.count("xla_backend_extra_options") == 1 and out.startswith("True")
    mine = "--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold=7"
    out = _probe({"XLA_FLAGS": mine})
    assert "threshold=7" in out and "threshold=1000" not in out
    out = _probe({"XLA_FLAGS": "--xla_cpu_experimental_ynn_fusion_type=reduce"})
    assert out.startswith("True")
    assert "ynn_fusion_type=reduce" in out and "ynn_fusion_type= " not in out + " "
    # jax imported first: nothing is changed, and softlanding says so
    code = "import jax, softlanding; print(softlanding.XLA_TUNED)"
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert res.stdout.strip() == "False"


class Out(NamedTuple):
    x: jax.Array
    n: jax.Array
    ok: jax.Array


def _fn(a, b, flag, k):
    y = _loop(a) + jnp.sum(b, axis=0) * jnp.where(flag, 1.0, -1.0)
    return Out(x=y, n=k + jnp.int32(3), ok=jnp.all(y > 0))


def test_packed_function_matches_jit_with_mixed_dtypes():
    a = np.linspace(0.1, 1.0, 7)
    b = np.arange(21.0).reshape(3, 7)
    pf = PackedFunction(_fn, a, b, np.bool_(True), np.int32(0))
    for flag, k in ((True, 4), (False, -7)):
        got = pf(a, b, np.bool_(flag), np.int32(k))
        ref = jax.jit(_fn)(a, b, flag, np.int32(k))
        assert isinstance(got, Out) and isinstance(got.x, np.ndarray)
        np.testing.assert_allclose(got.x, ref.x, rtol=1e-15, atol=0.0)
        assert got.n.dtype == np.int32 and int(got.n) == k + 3
        assert got.ok.dtype == np.bool_ and bool(got.ok) == bool(ref.ok)
    got.x[0] = 123.0  # results are writable host arrays
    with pytest.raises(ValueError, match="shape"):
        pf(a[:3], b, np.bool_(True), np.int32(0))
    with pytest.raises(ValueError, match="signature"):
        pf(a, b, np.bool_(True))
    # values that do not fit the compiled dtype are refused, not truncated
    with pytest.raises(ValueError, match="int32"):
        pf(a, b, np.bool_(True), 2.7)
    with pytest.raises(ValueError, match="bool"):
        pf(a, b, 0.5, np.int32(0))
    with pytest.raises(ValueError, match="dtype"):
        pf(a + 0j, b, np.bool_(True), np.int32(0))


def test_packed_function_refuses_complex_signatures():
    with pytest.raises(TypeError, match="complex"):
        PackedFunction(lambda x: x * 1j, np.zeros(3))


def test_small_cholesky_solve_matches_numpy():
    rng = np.random.default_rng(3)
    M = rng.normal(size=(6, 6))
    A = M @ M.T + 6 * np.eye(6)
    rhs = rng.normal(size=6)
    L = smalllinalg.cholesky(jnp.asarray(A))
    np.testing.assert_allclose(L, np.linalg.cholesky(A), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(
        smalllinalg.cholesky_solve(L, jnp.asarray(rhs)), np.linalg.solve(A, rhs), rtol=1e-11
    )
    # not positive definite: NaN pivots, which the G-MPSP solver reports as SINGULAR
    assert not np.all(np.isfinite(smalllinalg.cholesky(jnp.asarray(-A))))
