"""``import softlanding`` changes nothing outside the package; ``configure()`` does the set-up.

Each check runs in a fresh interpreter (the suite's own process was configured by conftest),
with ``XLA_FLAGS`` and the softlanding variables removed from its environment.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import jax
import pytest

import softlanding
from softlanding.core import runtime

_CLEAN = {
    k: v
    for k, v in os.environ.items()
    if k not in ("XLA_FLAGS", "JAX_CPU_ENABLE_ASYNC_DISPATCH", "JAX_ENABLE_X64")
    and not k.startswith("SOFTLANDING_")
}

# what a user's JAX program sees: the environment, float64, dispatch mode and devices
_STATE = """
import json, os, jax
print(json.dumps({
    "flags": os.environ.get("XLA_FLAGS"),
    "x64": bool(jax.config.read("jax_enable_x64")),
    "async": bool(jax.config.read("jax_cpu_enable_async_dispatch")),
    "devices": [str(d) for d in jax.devices()],
}))
"""


def _run(code: str, env: dict[str, str] | None = None) -> str:
    res = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=_CLEAN | (env or {}),
        timeout=600,
    )
    assert res.returncode == 0, res.stderr
    return res.stdout.strip().splitlines()[-1]


def test_import_changes_nothing_outside_the_package():
    # every module of the package imported, /proc/cpuinfo watched, then the user's JAX state
    code = (
        "import builtins, importlib, pkgutil, sys\n"
        "opened = []\n"
        "_open = builtins.open\n"
        "def spy(f, *a, **k):\n"
        "    opened.append(str(f))\n"
        "    return _open(f, *a, **k)\n"
        "builtins.open = spy\n"
        "import softlanding\n"
        "assert 'jax' not in sys.modules, 'import softlanding imported jax'\n"
        "for m in pkgutil.walk_packages(softlanding.__path__, 'softlanding.'):\n"
        "    importlib.import_module(m.name)\n"
        "builtins.open = _open\n"
        "assert not any('cpuinfo' in f for f in opened), opened\n"
        "from jax._src import xla_bridge\n"
        "assert not xla_bridge.backends_are_initialized(), 'a module computed at import'\n"
        + _STATE
    )
    after = json.loads(_run(code))
    before = json.loads(_run(_STATE))
    assert after == before
    assert after["flags"] is None and not after["x64"]


def test_configure_applies_the_tuned_set_up():
    code = (
        "import softlanding\n"
        "c = softlanding.configure()\n"
        "assert softlanding.configure() is c  # idempotent\n"
        "assert c.tuned and c.x64 and c.sync_dispatch\n"
        "from softlanding.core.runtime import small_loop_supported\n"
        "assert softlanding.XLA_TUNED == small_loop_supported() and softlanding.SYNC_DISPATCH\n"
        + _STATE
    )
    got = json.loads(_run(code))
    assert got["x64"] and not got["async"]
    flags = got["flags"].split()
    small = f"--xla_backend_extra_options=xla_cpu_small_while_loop_byte_threshold={10**12}"
    assert (small in flags) == runtime.small_loop_supported()
    tested = runtime._jaxlib_version()[:2] in runtime.TESTED_JAXLIB
    assert ("--xla_cpu_experimental_ynn_fusion_type=" in flags) == tested
    assert ("--xla_cpu_prefer_vector_width=512" in flags) == (tested and runtime._cpu_has_avx512())
    if jax.default_backend() == "cpu":  # one host device per usable core
        assert len(got["devices"]) == len(os.sched_getaffinity(0))


def test_user_settings_and_opt_outs_win():
    code = "import softlanding\nsoftlanding.configure()\n" + _STATE
    # opted out: float64 only, nothing else touched
    got = json.loads(_run(code, {"SOFTLANDING_XLA_TUNING": "0"}))
    assert got["flags"] is None and got["x64"] and got["async"]
    got = json.loads(_run(code, {"JAX_CPU_ENABLE_ASYNC_DISPATCH": "1"}))
    assert got["async"]
    assert ("small_while_loop" in (got["flags"] or "")) == runtime.small_loop_supported()
    # the user's own backend options are kept, the small-loop key merged into them
    mine = (
        "--xla_backend_extra_options=xla_cpu_disable_loop_unrolling=1 "
        "--xla_cpu_prefer_vector_width=128"
    )
    got = json.loads(_run(code, {"XLA_FLAGS": mine, "SOFTLANDING_CPU_DEVICES": "1"}))
    assert got["flags"].count("xla_backend_extra_options") == 1
    merged = "xla_cpu_disable_loop_unrolling=1,xla_cpu_small_while_loop" in got["flags"]
    assert merged == runtime.small_loop_supported()
    assert "prefer_vector_width=128" in got["flags"] and "width=512" not in got["flags"]
    assert len(got["devices"]) == 1
    # JAX already running: configure() can only enable float64, and says it did not tune
    code = (
        "import jax; jax.numpy.zeros(1)\n"
        "import softlanding\n"
        "c = softlanding.configure()\n"
        "assert c.x64 and not c.tuned and not c.sync_dispatch, c\n" + _STATE
    )
    got = json.loads(_run(code))
    assert got["flags"] is None and got["x64"]


def test_float64_is_checked_not_assumed():
    code = (
        "import numpy as np, jax.numpy as jnp\n"
        "from softlanding import Float64Error\n"
        "from softlanding.gmpsp import Problem, solve\n"
        "p = Problem(lambda t, x, u, q: jnp.array([x[1], u[0]]), lambda x, q: x)\n"
        "try:\n"
        "    solve(p, np.linspace(0, 1, 5), np.zeros(2), np.zeros((4, 1)), np.ones(2), 1.0)\n"
        "except Float64Error as e:\n"
        "    print(e)\n"
    )
    msg = _run(code)
    assert "softlanding.configure()" in msg and "float64" in msg and "jax_enable_x64" in msg


def test_cli_help_does_no_xla_work():
    code = (
        "import sys\n"
        "from softlanding import cli\n"
        "sys.argv = ['softlanding', 'montecarlo', '--help']\n"
        "try:\n"
        "    cli.main()\n"
        "except SystemExit as e:\n"
        "    assert e.code == 0, e.code\n"
        "print('jax' in sys.modules)\n"
    )
    assert _run(code) == "False"


def test_the_suite_runs_configured():
    # conftest.py calls softlanding.configure() before any test module imports jax
    state = runtime.configuration()
    assert state is not None and state.x64 and state.tuned
    assert runtime.small_loop_supported() == softlanding.XLA_TUNED and softlanding.SYNC_DISPATCH
    with pytest.raises(AttributeError):
        softlanding.NOT_A_SETTING  # noqa: B018


def test_small_loop_option_only_where_it_is_safe():
    # jaxlib 0.7.0 with the small-loop option aborts (LLVM: unresolved ParallelForkJoin) on a
    # large vmapped draw; configure() leaves it off there, so this program runs on every jaxlib
    code = (
        "import softlanding\nsoftlanding.configure()\nimport jax, numpy as np\n"
        "keys = jax.vmap(lambda i: jax.random.fold_in(jax.random.key(3), i))(np.arange(20000))\n"
        "out = jax.jit(jax.vmap(lambda k: 2.0 + 0.5 * jax.random.normal(k)))(keys)\n"
        "print(float(out.mean()))\n"
    )
    assert abs(float(_run(code)) - 2.0) < 0.05
    assert runtime.small_loop_supported() == (runtime._jaxlib_version()[:3] >= (0, 7, 2))
