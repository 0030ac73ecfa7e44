"""Fuel and speed: G-MPSP energy-optimal guidance against the convex minimum-fuel peer (G-FOLD).

The report minimises ``∫|a|² dt`` (eq. 3.9) at a fixed flight time and calls it fuel-optimal.
This benchmark measures, in one run, on the nominal case of report §3.4 with uniform gravity
(the convex peer needs it) and the lander's assumed thrust limit:

* G-MPSP (uniform gravity, constant R) at the default 54 s: fuel and solve time;
* the closed-form energy optimum (ZEM/ZEV) fuel at 54 s, as a cross-check of G-MPSP;
* G-FOLD minimum fuel at the same 54 s and at its own optimal flight time (golden section).

and, for issue 13, the *constrained* G-MPSP solve (:mod:`softlanding.gmpsp.constrained`:
thrust bounds, pointing cone, fuel objective) against the same peer on the lunar case
(``T in [212.5, 2125] N``) and the Mars case of Açıkmeşe, Carson & Blackmore (2013), at a fixed
flight time and with the flight time free (the whole search on both sides): G-MPSP median
solve time after compilation, Clarabel's own solve time and the cvxpy total, and the fuel.

Run: ``python benchmarks/bench_gfold.py``; writes the ``gfold`` and ``gfold_constrained``
sections of docs/benchmarks.md.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine_line, update_section  # noqa: E402

import softlanding  # noqa: E402
from softlanding.baselines.gfold import GfoldProblem, optimal_flight_time, solve_gfold  # noqa: E402
from softlanding.baselines.zem_zev import energy_optimal  # noqa: E402
from softlanding.lunar.config import LunarConfig  # noqa: E402
from softlanding.lunar.guidance import resimulate, solve_guidance  # noqa: E402
from softlanding.lunar.model import G0_MPS2, G_SURFACE_MPS2, make_params  # noqa: E402

softlanding.configure()  # before any computation: float64 and XLA set-up (docs/performance.md)


def main() -> None:
    """Run the comparison and write the markdown section."""
    cfg = LunarConfig()
    v, ini, tgt, gd = cfg.vehicle, cfg.initial, cfg.target, cfg.guidance
    steps, tf = 100, gd.flight_time_s
    rf = np.asarray(tgt.site_m) + np.array([0.0, 0.0, tgt.cutoff_altitude_m])
    x0 = np.concatenate([ini.position_m, ini.velocity_mps, [v.mass_kg]])
    params = make_params(isp_s=v.isp_s, gravity="uniform")

    def gmpsp():
        return solve_guidance(
            x0, tgt.site_m, tgt.cutoff_altitude_m, tf, steps, params, vertical_touchdown=False
        )

    t0 = time.perf_counter()
    res = gmpsp()  # a Result of NumPy arrays: the solve has finished when it returns
    compile_s = time.perf_counter() - t0
    times = []
    for _ in range(20):
        t0 = time.perf_counter()
        gmpsp()
        times.append(time.perf_counter() - t0)
    assert res.converged, res.status_name
    xs = np.asarray(resimulate(res.t, x0, res.u, params))
    fuel_gmpsp = v.mass_kg - xs[-1, 6]

    law = energy_optimal(ini.position_m, ini.velocity_mps, rf, np.zeros(3), tf)
    tt = np.linspace(0.0, tf, 20001)
    dv = np.trapezoid(np.linalg.norm(law(tt), axis=1), tt)
    fuel_zem = v.mass_kg * (1.0 - np.exp(-dv / (v.isp_s * G0_MPS2)))

    prob = GfoldProblem(
        r0_m=tuple(ini.position_m),
        v0_mps=tuple(ini.velocity_mps),
        rf_m=tuple(rf),
        vf_mps=(0.0, 0.0, 0.0),
        m0_kg=v.mass_kg,
        isp_s=v.isp_s,
        gravity_mps2=(0.0, 0.0, -G_SURFACE_MPS2),
        flight_time_s=tf,
        thrust_max_N=v.max_thrust_N,
        steps=steps,
    )
    gf_times = []
    for _ in range(5):
        gf = solve_gfold(prob)
        gf_times.append(gf.solve_time_s)
    assert gf.success, gf.status
    t0 = time.perf_counter()
    t_opt, best = optimal_flight_time(prob, 5.0, 120.0, tol_s=0.05)
    search_s = time.perf_counter() - t0

    rows = [
        (
            "G-MPSP, energy optimal (eq. 3.9), uniform g",
            f"{tf:.1f}",
            f"{fuel_gmpsp:.4f}",
            f"{1e3 * statistics.median(times):.2f} (compile {compile_s:.2f} s)",
            f"{int(res.iterations)} iterations",
        ),
        (
            "closed form ZEM/ZEV energy optimum (continuous)",
            f"{tf:.1f}",
            f"{fuel_zem:.4f}",
            "—",
            "cross-check of G-MPSP",
        ),
        (
            "G-FOLD minimum fuel, same flight time",
            f"{tf:.1f}",
            f"{gf.fuel_kg:.4f}",
            f"{1e3 * statistics.median(gf_times):.1f}",
            f"cvxpy {gf.status}",
        ),
        (
            "G-FOLD minimum fuel, free flight time",
            f"{t_opt:.2f}",
            f"{best.fuel_kg:.4f}",
            f"{1e3 * search_s:.0f} (whole search)",
            "feasible window, then golden section, over [5, 120] s",
        ),
    ]
    body = [
        "## Energy-optimal G-MPSP against convex minimum fuel (G-FOLD)",
        "",
        f"Command: `python benchmarks/bench_gfold.py` — {machine_line()}.",
        f"Nominal case of report §3.4, uniform gravity {G_SURFACE_MPS2:.4f} m/s², "
        f"N = {steps}, thrust limit {v.max_thrust_N:.0f} N (G-FOLD only).",
        "",
        "| method | flight time [s] | fuel [kg] | solve time [ms] | note |",
        "|---|---|---|---|---|",
        *["| " + " | ".join(r) + " |" for r in rows],
        "",
        f"At the fixed 54 s the energy surrogate costs {fuel_gmpsp - gf.fuel_kg:+.3f} kg "
        f"({100 * (fuel_gmpsp / gf.fuel_kg - 1):+.2f} %) against true minimum fuel; leaving "
        f"the flight time free saves {fuel_gmpsp - best.fuel_kg:.2f} kg — the report's "
        "choice of a fixed, long flight time, not the energy surrogate, dominates its fuel.",
    ]
    print("\n".join(body))
    update_section("gfold", "\n".join(body))
    constrained()


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def constrained(steps: int = 100) -> None:
    """Constrained G-MPSP against cvxpy + Clarabel, fixed and free flight time."""
    import dataclasses
    import os

    from softlanding.lunar.cases import LUNAR, MARS
    from softlanding.lunar.descent import solve_descent

    rows = []
    load = os.getloadavg()
    speed_case = dataclasses.replace(MARS, name="mars, V_max 60 m/s", max_speed_mps=60.0)
    cases = ((LUNAR, 30.0, True), (MARS, 60.0, True), (speed_case, 58.0, False))
    for case, tf_fixed, with_free in cases:
        x0 = np.array([*case.r0_m, *case.v0_mps, case.m0_kg])
        params = make_params(case.isp_s, "uniform", case.body, case.gravity_mps2)

        def gm(tf, case=case, x0=x0, params=params, **kw):
            return solve_descent(
                x0, case.site_m, case.cutoff_altitude_m, tf, steps, params, case.thrust_min_N,
                case.thrust_max_N, case.dry_mass_kg, pointing_limit_deg=case.pointing_limit_deg,
                glide_slope_deg=case.glide_slope_deg, max_speed_mps=case.max_speed_mps,
                t_bracket_s=case.t_bracket_s, **kw,
            )  # fmt: skip

        t0 = time.perf_counter()
        fixed = gm(tf_fixed)
        c_fixed = time.perf_counter() - t0
        assert fixed.converged, fixed.message
        t_fixed = _median_time(lambda gm=gm, tf=tf_fixed: gm(tf), 15)
        core = gm(tf_fixed, compiled_call=True)
        core()
        t_core = _median_time(core, 30)
        peers = [solve_gfold(case.gfold(tf_fixed, steps)) for _ in range(5)]
        assert peers[-1].success
        own = statistics.median(r.solver_time_s for r in peers)
        total = statistics.median(r.solve_time_s for r in peers)
        pf = peers[-1].fuel_kg
        rows.append((case.name, "fixed", f"{tf_fixed:.2f}", f"{fixed.fuel_kg:.3f}",
                     f"{pf:.3f}", f"{100 * (fixed.fuel_kg / pf - 1):+.3f}",
                     f"{fixed.iterations} / {fixed.dual_iterations}",
                     f"{1e3 * t_core:.2f}", f"{1e3 * t_fixed:.2f} (compile {c_fixed:.1f} s)",
                     f"{1e3 * own:.1f}", f"{1e3 * total:.1f}",
                     f"{own / t_core:.1f}x / {own / t_fixed:.1f}x"))  # fmt: skip
        if not with_free:
            continue
        t0 = time.perf_counter()
        free = gm("free")
        c_free = time.perf_counter() - t0
        assert free.converged, free.message
        t_free = _median_time(lambda gm=gm: gm("free"), 5)
        core = gm("free", compiled_call=True)
        core()
        t_free_core = _median_time(core, 5)
        search = optimal_flight_time(case.gfold(tf_fixed, steps), *case.t_bracket_s, tol_s=0.05,
                                     full=True)  # fmt: skip
        pf = search.result.fuel_kg
        rows.append((case.name, f"free (G-MPSP {free.solves} solves, peer {search.solves})",
                     f"{free.flight_time_s:.2f} / {search.t_opt_s:.2f}", f"{free.fuel_kg:.3f}",
                     f"{pf:.3f}", f"{100 * (free.fuel_kg / pf - 1):+.3f}", "",
                     f"{1e3 * t_free_core:.1f}",
                     f"{1e3 * t_free:.1f} (compile {c_free:.1f} s)",
                     f"{1e3 * search.solver_time_s:.0f}", f"{1e3 * search.wall_time_s:.0f}",
                     f"{search.solver_time_s / t_free_core:.1f}x / "
                     f"{search.solver_time_s / t_free:.1f}x"))  # fmt: skip
    body = [
        "## Constrained G-MPSP (fuel, thrust bounds, pointing, path limits) against cvxpy + "
        "Clarabel",
        "",
        f"Command: `python benchmarks/bench_gfold.py` — {machine_line()}; load average "
        f"{load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} at the start (shared machine: timings "
        "are noisy).",
        f"N = {steps}, uniform gravity. Lunar: report §3.4 case, T in [212.5, 2125] N. Mars: "
        "Açıkmeşe, Carson & Blackmore (2013) §IV, pointing 45°, glide slope 30°, V_max 90 m/s "
        "(both solvers enforce every limit at every node; at the optimum of these two cases the "
        "glide slope and speed limits are not active). The third case lowers V_max to 60 m/s: "
        "the speed limit is then active over about a quarter of the flight, and G-MPSP carries "
        "the path rows in its dual (module docstring of `softlanding.gmpsp.constrained`).",
        "*compiled*: median of the jit-compiled solve alone on arguments already on the device "
        "(`solve_descent(..., compiled_call=True)`), the counterpart of Clarabel's own solve "
        "time; *whole call*: median of whole `solve_descent` calls (Python-side preparation and "
        "checks included), the counterpart of the cvxpy total. The peer's times are Clarabel's "
        "own solve time and the whole cvxpy call (build + canonicalisation + solve), summed over "
        "the search for free t_f. *it*: outer iterations / dual Newton steps. Issue 13's "
        "targets: 10x Clarabel's time, fixed and free t_f.",
        "",
        "| case | t_f | t_f [s] (G-MPSP / peer) | G-MPSP fuel [kg] | peer fuel [kg] | Δ fuel [%] "
        "| it | G-MPSP compiled [ms] | G-MPSP whole call [ms] | Clarabel [ms] "
        "| cvxpy total [ms] | Clarabel / G-MPSP (compiled / whole) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
        *["| " + " | ".join(r) + " |" for r in rows],
    ]
    print("\n".join(body))
    update_section("gfold_constrained", "\n".join(body))


if __name__ == "__main__":
    main()
