r"""The explicit JAX/XLA set-up of softlanding: :func:`configure` and the float64 check.

``import softlanding`` changes nothing outside the package: no ``XLA_FLAGS``, no device count,
no float64 switch, no dispatch mode, no ``/proc/cpuinfo``. The tuned set-up is this module's
:func:`configure`, which the CLI, the benchmarks and the test suite call first. A program that
embeds softlanding calls it too, once, before its first JAX computation (or enables float64
itself and lives with the slower defaults, see ``docs/performance.md``, "What configure()
does").

What :func:`configure` does (each item can be left out, see its parameters)
---------------------------------------------------------------------------
1. float64: ``jax.config.update("jax_enable_x64", True)``. Every numerical routine of the
   package needs it; they check it (:func:`require_x64`) and raise :class:`Float64Error`
   instead of silently computing in float32.
2. Host CPU devices for the Monte Carlo runner (``docs/montecarlo.md``, "Devices"): one per
   usable core, or ``cpu_devices`` / ``SOFTLANDING_CPU_DEVICES``, through the XLA flag
   ``--xla_force_host_platform_device_count`` (the one JAX's sharding documentation uses; it
   is inherited by child processes such as local Dask workers, unlike the newer
   ``jax_num_cpu_devices`` option). CPU only; a GPU backend is not touched.
3. Small-loop compilation (``xla_cpu_small_while_loop_byte_threshold`` in
   ``--xla_backend_extra_options``): XLA CPU compiles a whole ``lax.scan``/``while_loop`` into
   one function instead of dispatching each kernel of its body (item 1 of docs/performance.md).
   A key XLA does not know inside ``xla_backend_extra_options`` is ignored, so this degrades to
   the default (slower, same results) on an XLA that drops it. It is set only from jaxlib
   :data:`SMALL_LOOP_MIN_JAXLIB` on: jaxlib 0.7.0 with it aborts the process on a large
   vmapped PRNG draw (``LLVM ERROR: Program used external function
   '__xla_cpu_runtime_ParallelForkJoin' which could not be resolved``, found by running the
   whole suite on the lowest supported JAX); 0.7.2, 0.8.0, 0.9.0 and 0.10.x ran the same
   program with it.
4. No YNNPACK fusions (``--xla_cpu_experimental_ynn_fusion_type=``) and, on AVX-512 CPUs,
   512-bit vectors (``--xla_cpu_prefer_vector_width=512``): private XLA *flags*, which abort
   XLA at start-up when unknown, so they are set only for the jaxlib releases they were tested
   with (:data:`TESTED_JAXLIB`); any other release runs without them (slower, same results).
5. Synchronous CPU dispatch (``jax_cpu_enable_async_dispatch`` off; a public JAX option,
   skipped where this JAX does not have it): item 4 of docs/performance.md.

Items 2-5 act only while JAX's backends are not yet initialised (XLA reads its flags, and JAX
its device count and dispatch mode, when it creates the CPU client); after that
:func:`configure` still enables float64 and reports ``tuned=False``. ``XLA_FLAGS`` is written
to ``os.environ`` because that is XLA's only channel; processes started afterwards (local Dask
workers) inherit it. ``SOFTLANDING_XLA_TUNING=0`` in the environment keeps items 2-5 off.
"""

from __future__ import annotations

import dataclasses
import os
import sys
from dataclasses import dataclass

__all__ = [
    "Configuration",
    "Float64Error",
    "SMALL_LOOP_MIN_JAXLIB",
    "TESTED_JAXLIB",
    "configure",
    "configuration",
    "require_x64",
    "x64_enabled",
    "xla_settings",
]

#: ``xla_cpu_small_while_loop_byte_threshold``: loops with up to this many bytes of state are
#: compiled into one function (XLA's default is 1 KiB).
SMALL_LOOP_BYTES = 10**12
#: Oldest jaxlib release the small-loop option (item 3) is set for (0.7.0 aborts with it).
SMALL_LOOP_MIN_JAXLIB: tuple[int, int, int] = (0, 7, 2)
#: jaxlib ``(major, minor)`` releases the private XLA flags of item 4 were tested with.
TESTED_JAXLIB: tuple[tuple[int, int], ...] = ((0, 10),)


class Float64Error(RuntimeError):
    """A softlanding routine was called while JAX computes in float32."""


@dataclass(frozen=True)
class Configuration:
    """What :func:`configure` found and did.

    Attributes
    ----------
    x64 : float64 is enabled.
    tuned : the XLA CPU settings (items 2-5) were applied before JAX started its backend.
    xla_flags : the flags this process added to ``XLA_FLAGS`` (empty if none).
    cpu_devices : host CPU devices requested (``None``: not set by softlanding).
    sync_dispatch : synchronous CPU dispatch was requested.
    """

    x64: bool
    tuned: bool
    xla_flags: tuple[str, ...]
    cpu_devices: int | None
    sync_dispatch: bool


_STATE: Configuration | None = None


def _jaxlib_version() -> tuple[int, ...]:
    """Installed jaxlib version as integers (package metadata; no import)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        parts = version("jaxlib").split(".")[:3]
        return tuple(int("".join(ch for ch in p if ch.isdigit()) or 0) for p in parts)
    except (PackageNotFoundError, ValueError):
        return ()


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


def _backends_started() -> bool:
    """True when JAX has (or may have) created its backends already."""
    if "jax" not in sys.modules:
        return False
    try:  # not public API; an unknown answer counts as "started" (nothing is changed then)
        from jax._src import xla_bridge

        return bool(xla_bridge.backends_are_initialized())
    except (ImportError, AttributeError):
        return True


def _add_flag(tokens: list[str], flag: str, value: str, added: list[str]) -> None:
    if not any(t.startswith(f"--{flag}=") or t == f"--{flag}" for t in tokens):
        tokens.append(f"--{flag}={value}")
        added.append(tokens[-1])


def _add_backend_option(tokens: list[str], key: str, value: str, added: list[str]) -> None:
    """Add ``key=value`` to ``--xla_backend_extra_options`` (merged into the user's own value;
    a key the user already set is left alone)."""
    for i, tok in enumerate(tokens):
        if tok.startswith("--xla_backend_extra_options="):
            if key not in tok:
                tokens[i] = f"{tok},{key}={value}"
                added.append(f"{key}={value}")
            return
    tokens.append(f"--xla_backend_extra_options={key}={value}")
    added.append(tokens[-1])


def small_loop_supported() -> bool:
    """Whether this jaxlib gets the small-loop option (item 3 of the module docstring)."""
    return _jaxlib_version()[:3] >= SMALL_LOOP_MIN_JAXLIB


def _device_count(cpu_devices: int | None) -> int:
    if cpu_devices is not None:
        return int(cpu_devices)
    want = os.environ.get("SOFTLANDING_CPU_DEVICES", "").strip()
    try:
        return int(want) if want else len(os.sched_getaffinity(0))
    except (ValueError, AttributeError):
        return os.cpu_count() or 1


def configure(
    *,
    x64: bool = True,
    cpu_devices: int | None = None,
    xla_tuning: bool | None = None,
    sync_dispatch: bool | None = None,
) -> Configuration:
    """Set up JAX and XLA CPU for softlanding (see the module docstring); idempotent.

    Call it once, before the first JAX computation of the process (``import jax`` before it
    is fine). Later calls return the first call's :class:`Configuration`.

    Parameters
    ----------
    x64 : bool
        Enable float64 (the package needs it; ``False`` leaves JAX's setting alone).
    cpu_devices : int, optional
        Host CPU devices (default: ``SOFTLANDING_CPU_DEVICES``, else the usable cores). One
        device per core lets the Monte Carlo runner use every core; computations that are not
        sharded run on device 0 either way.
    xla_tuning : bool, optional
        Apply the XLA CPU settings, items 2-4 (default: on unless ``SOFTLANDING_XLA_TUNING=0``).
    sync_dispatch : bool, optional
        Synchronous CPU dispatch, item 5 (default: with ``xla_tuning``, unless
        ``JAX_CPU_ENABLE_ASYNC_DISPATCH=1``).

    Returns
    -------
    Configuration
        What was applied; ``tuned`` is False when JAX's backend had already started.
    """
    global _STATE
    if _STATE is not None:
        if x64 and not _STATE.x64:
            import jax

            jax.config.update("jax_enable_x64", True)
            _STATE = dataclasses.replace(_STATE, x64=x64_enabled())
        return _STATE
    if xla_tuning is None:
        xla_tuning = os.environ.get("SOFTLANDING_XLA_TUNING", "1").strip() != "0"
    if sync_dispatch is None:
        env = os.environ.get("JAX_CPU_ENABLE_ASYNC_DISPATCH", "0").strip().lower()
        sync_dispatch = bool(xla_tuning) and env not in ("1", "true", "yes", "on")
    started = _backends_started()
    added: list[str] = []
    devices: int | None = None
    if xla_tuning and not started:
        tokens = os.environ.get("XLA_FLAGS", "").split()
        k = _device_count(cpu_devices)
        if k > 1 and not any("xla_force_host_platform_device_count" in t for t in tokens):
            # the XLA flag (documented by JAX for host devices) rather than the newer
            # jax_num_cpu_devices option: it travels to child processes (local Dask workers)
            _add_flag(tokens, "xla_force_host_platform_device_count", str(k), added)
            devices = k
        if small_loop_supported():
            _add_backend_option(
                tokens, "xla_cpu_small_while_loop_byte_threshold", str(SMALL_LOOP_BYTES), added
            )
        if _jaxlib_version()[:2] in TESTED_JAXLIB:
            _add_flag(tokens, "xla_cpu_experimental_ynn_fusion_type", "", added)
            if _cpu_has_avx512():
                _add_flag(tokens, "xla_cpu_prefer_vector_width", "512", added)
        if added:
            os.environ["XLA_FLAGS"] = " ".join(tokens)
    import jax

    if x64:
        jax.config.update("jax_enable_x64", True)
    sync = False
    if not started and xla_tuning:
        try:  # read when the CPU client is created
            jax.config.update("jax_cpu_enable_async_dispatch", not sync_dispatch)
            sync = bool(sync_dispatch)
        except (AttributeError, KeyError, ValueError):
            sync = False
    _STATE = Configuration(
        x64=x64_enabled(),
        tuned=bool(xla_tuning) and not started,
        xla_flags=tuple(added),
        cpu_devices=devices,
        sync_dispatch=sync,
    )
    return _STATE


def configuration() -> Configuration | None:
    """The :class:`Configuration` of this process's :func:`configure` call (None if none)."""
    return _STATE


def x64_enabled() -> bool:
    """True when JAX computes in float64 (no computation, no backend start)."""
    import jax
    import numpy as np

    return jax.dtypes.canonicalize_dtype(np.float64) == np.float64


def require_x64(where: str) -> None:
    """Raise :class:`Float64Error` naming ``where`` unless float64 is enabled."""
    if not x64_enabled():
        raise Float64Error(
            f"{where} computes in float64, but JAX is in float32 mode: call "
            "softlanding.configure() at the start of the program (or "
            "jax.config.update('jax_enable_x64', True)) before using softlanding"
        )


def xla_settings() -> str:
    """The XLA CPU compilation options in ``XLA_FLAGS`` now (the ``xla_cpu_*`` flags and
    ``xla_backend_extra_options``; not the device count, not dump or debug flags), sorted.

    Part of the Monte Carlo campaign hash: they may change the last bits of a result.
    """
    return " ".join(
        sorted(
            f
            for f in os.environ.get("XLA_FLAGS", "").split()
            if f.startswith(("--xla_cpu_", "--xla_backend_extra_options"))
        )
    )


def library_versions() -> dict[str, str]:
    """Versions of the libraries that compute a result (softlanding, JAX, jaxlib, which
    carries XLA, and NumPy): what a Dask worker and its client must share."""
    from importlib.metadata import PackageNotFoundError, version

    import jax

    import softlanding

    out = {"softlanding": softlanding.__version__, "jax": jax.__version__}
    for pkg in ("jaxlib", "numpy"):
        try:
            out[pkg] = version(pkg)
        except PackageNotFoundError:
            out[pkg] = "missing"
    return out
