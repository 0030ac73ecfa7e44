"""Where the constrained G-MPSP solve spends its work: the smoothing homotopy.

Issue 13 asks the fixed-flight-time constrained solve to run at least 10x faster than
Clarabel's own solve time. ``bench_gfold.py`` measures the default settings; this profile
shows how the work depends on the homotopy that smooths the fuel objective
(``COptions.kappa0``, ``kappa_factor``, ``kappa_factor_path``, module docstring of
:mod:`softlanding.gmpsp.constrained`): for each schedule and each case (lunar, report §3.4 with
``T in [212.5, 2125] N`` at 30 s; Mars, Açıkmeşe, Carson & Blackmore 2013, at 60 s; the same
with a 60 m/s speed limit that is active, at 58 s) the status, fuel, outer iterations, dual
Newton steps summed over them and the median time of the compiled solve, next to
Clarabel's own solve time on the same case (median of 5, cvxpy + Clarabel, the peer of
``bench_gfold.py``). A profile for choosing defaults, not a verdict: the defaults are only
changed after the descent tests pass with them.

Run: ``python benchmarks/profile_descent.py``; writes the ``profile_descent`` section of
docs/benchmarks.md.
"""

from __future__ import annotations

import dataclasses
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine_line, update_section  # noqa: E402

import softlanding  # noqa: E402

softlanding.configure()

from softlanding.gmpsp.constrained import COptions  # noqa: E402
from softlanding.lunar.cases import LUNAR, MARS  # noqa: E402
from softlanding.lunar.descent import solve_descent  # noqa: E402
from softlanding.lunar.model import make_params  # noqa: E402

SCHEDULES = (
    ("default (x0.01, x0.1 with path rows)", {}),
    ("x0.1 throughout (the former default)", {"kappa_factor": 0.1}),
    ("x0.01 throughout", {"kappa_factor_path": 0.01}),
    ("kappa0 = 0.01", {"kappa0": 0.01}),
)
CASES = (
    (LUNAR, 30.0),
    (MARS, 60.0),
    (dataclasses.replace(MARS, name="mars, V_max 60 m/s", max_speed_mps=60.0), 58.0),
)
REPEATS = 15


def _call(case, tf: float, options: COptions, **kw):
    x0 = np.array([*case.r0_m, *case.v0_mps, case.m0_kg])
    params = make_params(case.isp_s, "uniform", case.body, case.gravity_mps2)
    return solve_descent(
        x0, case.site_m, case.cutoff_altitude_m, tf, 100, params, case.thrust_min_N,
        case.thrust_max_N, case.dry_mass_kg, pointing_limit_deg=case.pointing_limit_deg,
        glide_slope_deg=case.glide_slope_deg, max_speed_mps=case.max_speed_mps,
        options=options, **kw,
    )  # fmt: skip


def main() -> None:
    from softlanding.baselines.gfold import solve_gfold

    load = os.getloadavg()
    clarabel = {}
    for case, tf in CASES:
        runs = [solve_gfold(case.gfold(tf, 100)) for _ in range(5)]
        clarabel[case.name] = (statistics.median(r.solver_time_s for r in runs), runs[-1].fuel_kg)
    rows = []
    base_fuel = {}
    for label, kw in SCHEDULES:
        opts = COptions(**kw)
        for case, tf in CASES:
            t0 = time.perf_counter()
            sol = _call(case, tf, opts)
            compile_s = time.perf_counter() - t0
            core = _call(case, tf, opts, compiled_call=True)
            core()
            times = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                core()
                times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            base_fuel.setdefault(case.name, sol.fuel_kg)
            own, peer_fuel = clarabel[case.name]
            rows.append(
                f"| {label} | {case.name} | {sol.status} | {sol.fuel_kg:.4f} | "
                f"{100 * (sol.fuel_kg / peer_fuel - 1):+.3f} | {sol.iterations} | "
                f"{sol.dual_iterations} | {1e3 * med:.2f} | {compile_s:.1f} | "
                f"{1e3 * own:.1f} | {own / med:.1f}x |"
            )
            print(rows[-1], flush=True)
    lines = [
        "## Constrained G-MPSP: work against the smoothing homotopy (profile)",
        "",
        f"Command: `python benchmarks/profile_descent.py` — {machine_line()}; load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} at the start.",
        "Fixed flight time (lunar 30 s, Mars 60 s, Mars with a 60 m/s speed limit, active over "
        "a quarter of the flight, 58 s), N = 100, fuel objective, uniform gravity; "
        "*time* is the median of "
        f"{REPEATS} runs of the compiled solve (`solve_descent(..., compiled_call=True)`) after "
        "compilation; Clarabel's own solve time "
        "is the median of 5 cvxpy + Clarabel solves of the same case; *Δ fuel* is against "
        "Clarabel's fuel. Issue 13's target: 10x Clarabel's time.",
        "",
        "| schedule | case | status | fuel [kg] | Δ fuel [%] | outer it | dual Newton steps "
        "| time [ms] | compile [s] | Clarabel [ms] | speed-up |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
        "Default: `kappa0 = 1`, `kappa_final = 1e-4`, `kappa_factor = 0.01` while no path row "
        "is in the dual and `kappa_factor_path = 0.1` once one is. All schedules reach the same "
        "fuel; the dual Newton steps, and with them the time, depend on how fast the homotopy "
        "shrinks: fast where no path constraint is active, slower where one is (the smoothing "
        "and the active set then change together).",
    ]
    path = update_section("profile_descent", "\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
