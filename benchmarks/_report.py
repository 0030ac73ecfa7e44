"""Shared helper for benchmark scripts: write one named section of ``docs/benchmarks.md``.

Each benchmark owns a section delimited by ``<!-- BEGIN name -->`` / ``<!-- END name -->``,
so scripts can be rerun independently without clobbering each other's results.
"""

from __future__ import annotations

import os
import platform
import re
from datetime import UTC, datetime
from pathlib import Path

DOC = Path(__file__).resolve().parent.parent / "docs" / "benchmarks.md"
HEADER = (
    "# Benchmarks\n\n"
    "Written by the scripts in `benchmarks/` (run `make bench`, or one script alone).\n"
    "Each section says the command that produced it, the machine and the date.\n"
)


def machine_line() -> str:
    """One line describing the machine the numbers come from."""
    import jax

    return (
        f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"Python {platform.python_version()}, JAX {jax.__version__} ({jax.default_backend()}), "
        f"{datetime.now(UTC).strftime('%Y-%m-%d %H:%M UTC')}"
    )


def update_section(name: str, body: str) -> Path:
    """Replace (or append) section ``name`` of docs/benchmarks.md with ``body`` (markdown)."""
    text = DOC.read_text() if DOC.exists() else HEADER
    block = f"<!-- BEGIN {name} -->\n{body.rstrip()}\n<!-- END {name} -->"
    pattern = re.compile(
        rf"<!-- BEGIN {re.escape(name)} -->.*?<!-- END {re.escape(name)} -->", re.S
    )
    text = (
        pattern.sub(lambda _: block, text)
        if pattern.search(text)
        else text.rstrip() + "\n\n" + block + "\n"
    )
    DOC.parent.mkdir(parents=True, exist_ok=True)
    DOC.write_text(text if text.endswith("\n") else text + "\n")
    return DOC


def arithmetic_ceiling() -> float:
    """Best float64 rate [flop/s] of XLA CPU here on ideal work: a degree-16 polynomial
    (Horner, one multiply-add per coefficient) over 4096 lanes in a compiled loop, one device.
    """
    import time

    import jax
    import jax.numpy as jnp
    import numpy as np

    coeffs = [1.0 / (k + 2) for k in range(16)]

    def body(_, x):
        acc = jnp.full_like(x, coeffs[-1])
        for c in coeffs[-2::-1]:
            acc = c + x * acc
        return 0.5 * x + 1e-3 * acc  # keeps |x| bounded, feeds the next iteration

    iters, lanes = 2000, 4096
    f = jax.jit(lambda x: jax.lax.fori_loop(0, iters, body, x))
    x = jnp.linspace(-0.5, 0.5, lanes)
    f(x).block_until_ready()
    best = np.inf
    for _ in range(5):
        t0 = time.perf_counter()
        f(x).block_until_ready()
        best = min(best, time.perf_counter() - t0)
    return (2 * 15 + 3) * lanes * iters / best
