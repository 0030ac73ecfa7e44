"""softlanding: guidance and control for autonomous vertical soft landing.

Implements the IISc 2015 report "Guidance of Autonomous Aerospace Vehicles for Vertical
Soft Landing using Nonlinear Control Theory" (R. Padhi): G-MPSP guidance for a lunar
lander and neuro-adaptive dynamic inversion for a quadrotor, plus the verification,
Monte Carlo and comparison tooling around them.

Importing the package enables JAX float64 once; every numerical routine relies on it.
"""

from __future__ import annotations

import os as _os
import sys as _sys

# XLA CPU set-up (docs/performance.md). XLA reads these flags only when JAX initialises its
# backend, so they are added here, before `import jax`, and only when JAX is not imported yet
# and the user has not set the same flag. SOFTLANDING_XLA_TUNING=0 leaves XLA_FLAGS alone.
#
# 1. Host CPU devices for the Monte Carlo runner (docs/montecarlo.md, "Devices"): XLA CPU runs
#    one jitted computation on essentially one core, so the campaign runner shards each
#    chunk's batch over several CPU devices. K = the CPUs this process may use, or
#    SOFTLANDING_CPU_DEVICES (1 opts out). Computations without explicit sharding still run on
#    device 0 with the same results; only the runner uses the other devices.
# 2. Small-loop compilation: XLA CPU runs each kernel of a loop body as a separate "thunk",
#    about 0.1 us of dispatch each, and the bodies here (an RK4 step, a 1 kHz control step)
#    are tens to hundreds of tiny kernels run thousands of times. Above its default 1 KiB,
#    `xla_cpu_small_while_loop_byte_threshold` compiles a whole `while` loop (`lax.scan`,
#    `lax.while_loop`) into one function. Measured: quadrotor landing 8.6 -> 3.7 us per step,
#    a 100-step lunar rollout 70 -> 14 us (docs/performance.md).
# 3. No YNNPACK fusions (`xla_cpu_experimental_ynn_fusion_type` empty): XLA offloads some
#    reductions to YNNPACK as custom fusions, which keeps the loop around them from being
#    compiled as one function (2.) and costs a library call per tiny reduction.
# 4. Synchronous CPU dispatch (`jax_cpu_enable_async_dispatch` off, set after `import jax`):
#    with asynchronous dispatch each call of a single-device computation is handed to a
#    worker thread and the caller waits for it; on a 2-core machine the hand-off and the
#    waiting threads cost about as much CPU as a 0.15 ms G-MPSP solve itself (measured:
#    median 0.37 -> 0.21 ms per packed solve, CPU time per call 0.45 -> 0.23 ms). Multi-device
#    computations (the Monte Carlo runner's sharded chunks) are not affected.
# 5. 512-bit vectors (`xla_cpu_prefer_vector_width=512`): XLA CPU asks LLVM for 256-bit vectors
#    by default, also on AVX-512 machines. With the batch on the minor axis (Monte Carlo
#    chunks) every elementwise loop runs over the lanes, so wider vectors do twice the work
#    per instruction: measured on the 2-core AVX-512 machine, the arithmetic ceiling of
#    benchmarks/bench_montecarlo.py went from 47 to 89-93 Gflop/s and a 64-lane quadrotor chunk
#    from 2.17-2.40 to 1.89-1.98 us per run-step; a single landing was unchanged (5.3-6.9 us
#    per step either way, ad-hoc scripts on the shared machine; docs/performance.md item 9).
#    Set only where the CPU reports avx512f, and only for the tested jaxlib releases (an
#    unknown flag aborts XLA).
_SMALL_LOOP_BYTES = 10**12


_YNN_FLAG_JAXLIB = ((0, 10),)
_VECTOR_FLAG_JAXLIB = ((0, 10),)


def _cpu_has_avx512() -> bool:
    """True when ``/proc/cpuinfo`` lists ``avx512f`` (False where it cannot be read)."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return "avx512f" in line.split()
    except OSError:
        pass
    return False


def _jaxlib_version() -> tuple[int, ...]:
    """Installed jaxlib version as integers (read from the package metadata, no import)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        parts = version("jaxlib").split(".")[:3]
        return tuple(int("".join(ch for ch in p if ch.isdigit()) or 0) for p in parts)
    except (PackageNotFoundError, ValueError):
        return ()


def _add_xla_flag(flag: str, value: str) -> None:
    flags = _os.environ.get("XLA_FLAGS", "")
    if flag not in flags:
        _os.environ["XLA_FLAGS"] = (flags + f" --{flag}={value}").strip()


def _add_backend_option(key: str, value: str) -> None:
    """Add ``key=value`` to ``--xla_backend_extra_options`` (merged into the user's own
    value if there is one; a key the user already set is left alone)."""
    tokens = _os.environ.get("XLA_FLAGS", "").split()
    for i, tok in enumerate(tokens):
        if tok.startswith("--xla_backend_extra_options="):
            if key not in tok:
                tokens[i] = f"{tok},{key}={value}"
            break
    else:
        tokens.append(f"--xla_backend_extra_options={key}={value}")
    _os.environ["XLA_FLAGS"] = " ".join(tokens)


_TUNE = "jax" not in _sys.modules and _os.environ.get("SOFTLANDING_XLA_TUNING", "1").strip() != "0"
if _TUNE:
    if "xla_force_host_platform_device_count" not in _os.environ.get("XLA_FLAGS", ""):
        _want = _os.environ.get("SOFTLANDING_CPU_DEVICES", "").strip()
        try:
            _k = int(_want) if _want else len(_os.sched_getaffinity(0))
        except (ValueError, AttributeError):
            _k = _os.cpu_count() or 1
        if _k > 1:
            _add_xla_flag("xla_force_host_platform_device_count", str(_k))
    # an unknown key inside xla_backend_extra_options is ignored by any XLA version
    _add_backend_option("xla_cpu_small_while_loop_byte_threshold", str(_SMALL_LOOP_BYTES))
    # an unknown *flag* aborts XLA at start-up, so this one is set only for the jaxlib
    # releases it was tested with (older ones have no YNNPACK fusions to turn off)
    _jaxlib = _jaxlib_version()[:2]  # read once: package metadata lookups are not free
    if _jaxlib in _YNN_FLAG_JAXLIB:
        _add_xla_flag("xla_cpu_experimental_ynn_fusion_type", "")
    if _jaxlib in _VECTOR_FLAG_JAXLIB and _cpu_has_avx512():
        _add_xla_flag("xla_cpu_prefer_vector_width", "512")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
if _TUNE:
    # read when the CPU client is created, so it must precede any computation (item 4);
    # JAX_CPU_ENABLE_ASYNC_DISPATCH=1 in the environment keeps JAX's asynchronous default
    _async = _os.environ.get("JAX_CPU_ENABLE_ASYNC_DISPATCH", "0").strip().lower()
    jax.config.update("jax_cpu_enable_async_dispatch", _async in ("1", "true", "yes", "on"))

#: The XLA CPU compilation options in effect for this process (the ``xla_cpu_*`` flags and
#: ``xla_backend_extra_options`` of ``XLA_FLAGS``; not the device count, not dump or debug
#: flags): part of the Monte Carlo campaign hash, because they may change the last bits of a
#: result.
XLA_SETTINGS = " ".join(
    sorted(
        f
        for f in _os.environ.get("XLA_FLAGS", "").split()
        if f.startswith(("--xla_cpu_", "--xla_backend_extra_options"))
    )
)
#: True when the small-loop setting above is in effect (docs/performance.md); False e.g. when
#: JAX was imported before softlanding.
XLA_TUNED = "xla_cpu_small_while_loop_byte_threshold" in XLA_SETTINGS
#: True when single-device CPU computations run synchronously in the calling thread (item 4
#: above; JAX's own default is asynchronous dispatch). Does not change any result.
SYNC_DISPATCH = not jax.config.read("jax_cpu_enable_async_dispatch")

__version__ = "0.1.0"

__all__ = ["SYNC_DISPATCH", "XLA_SETTINGS", "XLA_TUNED", "__version__"]
