"""Divert maps (issue 14): 10 000 sites in one batched call, against one-by-one solves.

Measures, in one run, on this machine:

* **energy**: the report's energy guidance (nominal lunar case, §3.4: 200 m up, (5, -5, 5)
  m/s, 523.5 kg, 54 s, central gravity, vertical touchdown) to 10 000 sites of a 100 x 100
  grid, +-500 m around the nominal site (``softlanding.lunar.divert.divert_map``, chunks of
  256 over the host devices, ``lax.map`` inside a chunk); feasibility against the 2000 N
  engine and the propellant carried;
* **fuel**: the constrained fuel-optimal guidance with active constraints (thrust in
  [212.5, 2125] N, 60 deg pointing cone, 5 deg glide slope; 30 s fixed flight time, uniform
  gravity) to 10 000 sites, +-800 m;
* for each: compile time apart, time per site, the same sites solved one by one in a Python
  loop (the single-solve call of each guidance: ``solve_guidance``; ``solve_descent`` and its
  compiled solve alone), and the ``jax.vmap`` layout of a chunk on a subset (the batching
  option ``"vmap"``), so that the choice of ``"map"`` as the CPU default is measured.

Run: ``python benchmarks/bench_divert.py [--sites 10000]``; writes the ``divert`` section of
docs/benchmarks.md. Targets (issue 14): energy <= 10 s, fuel <= 60 s for 10 000 sites.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine_line, update_section  # noqa: E402

import softlanding  # noqa: E402

softlanding.configure()  # before any computation: float64 and XLA set-up (docs/performance.md)

import jax  # noqa: E402

from softlanding.lunar.cases import LUNAR  # noqa: E402
from softlanding.lunar.descent import solve_descent  # noqa: E402
from softlanding.lunar.divert import DivertSpec, divert_map  # noqa: E402
from softlanding.lunar.guidance import solve_guidance  # noqa: E402
from softlanding.lunar.model import make_params  # noqa: E402

X0 = (0.0, 0.0, 200.0, 5.0, -5.0, 5.0, 523.5)
SITE = (100.0, 20.0, 0.0)


def grid(n_sites: int, half_width_m: float) -> np.ndarray:
    """A square grid of about ``n_sites`` sites (k x k, k = round(sqrt(n))) around SITE."""
    k = max(int(round(n_sites**0.5)), 1)
    g = np.linspace(-half_width_m, half_width_m, k)
    xx, yy = np.meshgrid(SITE[0] + g, SITE[1] + g)
    return np.stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)], axis=1)


def _loop_s(calls) -> float:
    """Mean time [s] of the zero-argument ``calls`` in a Python loop, after one to compile."""
    calls[0]()
    t0 = time.perf_counter()
    for c in calls:
        c()
    return (time.perf_counter() - t0) / len(calls)


def _layouts(spec: DivertSpec, sub: np.ndarray, chunk: int) -> dict:
    """Time per site [s] of ``sub`` in the vmap and the lax.map layout of a chunk."""
    vm = divert_map(spec, sub, chunk_size=chunk, batching="vmap")
    mp = divert_map(spec, sub, chunk_size=chunk, batching="map")
    return {"vmap_s": vm.solve_s / len(sub), "map_sub_s": mp.solve_s / len(sub), "sub": len(sub)}


def energy_case(n: int) -> dict:
    params = make_params(315.0, "central")
    spec = DivertSpec(x0=X0, flight_time_s=54.0, lander=tuple(float(v) for v in params))
    sites = grid(n, 500.0)
    m = divert_map(spec, sites, chunk_size=256)
    sample = sites[np.linspace(0, len(sites) - 1, 50).astype(int)]
    loop = _loop_s(
        [lambda s=s: solve_guidance(np.array(X0), s, 2.0, 54.0, 100, params) for s in sample]
    )
    return {
        "name": "energy (report guidance, 54 s)",
        "map": m,
        "loop_s": loop,
        "loop_core_s": None,
        **_layouts(spec, sites[:512], 256),
    }


def fuel_case(n: int) -> dict:
    params = make_params(LUNAR.isp_s, "uniform", LUNAR.body, LUNAR.gravity_mps2)
    kw = dict(
        thrust_min_N=LUNAR.thrust_min_N,
        thrust_max_N=LUNAR.thrust_max_N,
        dry_mass_kg=LUNAR.dry_mass_kg,
        pointing_limit_deg=60.0,
        glide_slope_deg=5.0,
    )
    spec = DivertSpec(
        x0=X0, flight_time_s=30.0, lander=tuple(float(v) for v in params), constrained=True,
        objective="fuel", **kw,
    )  # fmt: skip
    sites = grid(n, 800.0)
    m = divert_map(spec, sites, chunk_size=256)
    sample = sites[np.linspace(0, len(sites) - 1, 40).astype(int)]

    def single(s, **extra):
        return solve_descent(np.array(X0), s, 2.0, 30.0, 100, params, objective="fuel",
                             diagnose=False, **kw, **extra)  # fmt: skip

    loop = _loop_s([lambda s=s: single(s) for s in sample])
    core = _loop_s([single(s, compiled_call=True) for s in sample])
    return {
        "name": "fuel, thrust bounds + pointing + glide slope (30 s)",
        "map": m,
        "loop_s": loop,
        "loop_core_s": core,
        **_layouts(spec, sites[np.linspace(0, len(sites) - 1, 64).astype(int)], 64),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sites", type=int, default=10_000)
    args = ap.parse_args()
    rows = []
    load0 = os.getloadavg()[0]
    for case, target in ((energy_case, 10.0), (fuel_case, 60.0)):
        r = case(args.sites)
        m = r["map"]
        n = m.sites
        t = m.table
        status = ", ".join(f"{k} {v}" for k, v in t["status"].value_counts().items())
        per = m.solve_s / n
        core = "" if r["loop_core_s"] is None else f" ({1e3 * r['loop_core_s']:.2f} compiled)"
        rows.append(
            f"| {r['name']} | {n} | {m.compile_s:.1f} | **{m.solve_s:.2f}** "
            f"({'met' if m.solve_s <= target else 'missed'} {target:g}) | {1e3 * per:.3f} | "
            f"{1e3 * r['loop_s']:.2f}{core} | {r['loop_s'] / per:.1f}x | "
            f"{1e3 * r['vmap_s']:.3f} / {1e3 * r['map_sub_s']:.3f} ({r['sub']} sites) | "
            f"{100 * t['feasible'].mean():.1f} % ({status}) |"
        )
        print(rows[-1], flush=True)
    body = [
        "## Divert maps (issue 14)",
        "",
        f"Command: `python benchmarks/bench_divert.py --sites {args.sites}` — {machine_line()}; "
        f"{len(jax.devices())} host devices; load average {load0:.2f} at the start.",
        "",
        "Whole maps with `softlanding.lunar.divert.divert_map` (chunks of 256 sites, split over "
        "the host devices, `lax.map` inside a chunk); compilation apart. The one-by-one column "
        "is the same guidance's single-solve call in a Python loop on a sample of the sites "
        "(the constrained guidance: `solve_descent` whole call, and its compiled solve alone "
        "in parentheses); `speed-up` is one-by-one (whole call) over the map's time per site. "
        "The vmap column is a chunk of the same sites in the `jax.vmap` layout (`batching = "
        '"vmap"`) against `lax.map`, per site.',
        "",
        "| case | sites | compile [s] | map [s] (target) | per site [ms] | one by one [ms] | "
        "speed-up | vmap / map per site [ms] | reachable |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Reading: a site of the map costs what its solve costs inside one compiled program, "
        "without the Python call, argument checks and result conversion of a single solve; "
        "the two host devices each take half of a chunk. In the `jax.vmap` layout every lane "
        "runs until the slowest lane of its chunk is done, at every level of the solve's "
        "nested loops: the energy solves all take the same 2 iterations and pay little for "
        "it, the constrained solves' outer iterations, dual Newton steps and line searches "
        "differ from site to site (an infeasible site ends at once on its weak-duality "
        "certificate, a boundary site takes the most). The measured gap of the constrained "
        "solve is larger than that alone explains and was not profiled further; `lax.map` is "
        "the CPU default (docs/divert.md).",
    ]
    path = update_section("divert", "\n".join(body))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
