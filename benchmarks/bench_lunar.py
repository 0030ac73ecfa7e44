"""Lunar guidance benchmark: G-MPSP versus CasADi + IPOPT on the same discrete problem.

Problem: the report's nominal landing (§3.4), central gravity, constant ``R = I`` (vertical
touchdown off), flight time 54 s, hard terminal position/velocity 2 m above the site; RK4
with one step per interval and zero-order-hold thrust acceleration, ``N`` = 100 and 400.
Both solvers start from zero thrust. Compile/build time is reported apart from solve time;
solve times are medians of repeated solves. Also times one batch of 100 dispersed
closed-loop landings (1 Hz re-solves) for the Monte Carlo budget.

Run: ``python benchmarks/bench_lunar.py`` (writes the ``lunar`` section of docs/benchmarks.md).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

import softlanding

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _plain_gmpsp import make_plain_solve  # noqa: E402
from _report import arithmetic_ceiling, machine_line, update_section  # noqa: E402

from softlanding.gmpsp import Options, make_solve  # noqa: E402
from softlanding.lunar.closed_loop import (  # noqa: E402
    ClosedLoopSettings,
    batch_closed_loop,
    nominal_dispersion,
    stack_dispersions,
)
from softlanding.lunar.guidance import PROBLEM, control_weight, guidance_call  # noqa: E402
from softlanding.lunar.model import make_params  # noqa: E402

softlanding.configure()  # before any computation: float64 and XLA set-up (docs/performance.md)

X0 = np.array([0.0, 0.0, 200.0, 5.0, -5.0, 5.0, 523.5])
SITE = np.array([100.0, 20.0, 0.0])
TARGET = np.array([100.0, 20.0, 2.0, 0.0, 0.0, 0.0])
TF = 54.0
REPEATS = 100
ROUNDS = 10  # the two solvers are timed in alternating blocks, so both see the same load
WARMUP = 5  # untimed calls at the start of each block


def setup_gmpsp(N: int) -> tuple:
    """The packed solve the CLI times (NumPy in, a Result of NumPy arrays out: the same
    boundary as IPOPT's call) and its first call's result and wall time."""
    fn, args = guidance_call(
        X0, SITE, 2.0, TF, N, make_params(315.0, "central"), vertical_touchdown=False,
        u_guess=np.zeros((N, 3)), max_iterations=20,
    )  # fmt: skip
    t0 = time.perf_counter()
    res = fn(*args)
    return fn, args, res, time.perf_counter() - t0


def setup_ipopt(N: int) -> Any:
    """The CasADi/IPOPT peer on the same discrete problem, or None without CasADi."""
    try:
        import casadi  # noqa: F401

        from softlanding.baselines.casadi_lunar import IpoptLander
    except ImportError:
        return None
    R = np.asarray(control_weight(jnp.linspace(0.0, TF, N + 1), TF, False))
    return IpoptLander(N, TF, R, 315.0, "central")


def bench_pair(N: int) -> tuple[dict, dict | None]:
    """Compile/build once, then ROUNDS alternating blocks of G-MPSP solves (REPEATS in all)
    and cold-start IPOPT solves (same guess each time); medians over all blocks."""
    fn, args, res, first = setup_gmpsp(N)
    lander = setup_ipopt(N)
    ip_res = lander.solve(X0, TARGET) if lander is not None else None
    g_times: list[float] = []
    ip_times: list[float] = []
    g_blocks: list[float] = []  # median of each block
    ip_blocks: list[float] = []
    ip_per_round = max(1, (REPEATS // (5 if N > 200 else 2)) // ROUNDS)
    for _ in range(ROUNDS):
        for _ in range(WARMUP):  # untimed: the other solver's threads may still be spinning
            fn(*args)
        for _ in range(REPEATS // ROUNDS):
            t0 = time.perf_counter()
            res = fn(*args)
            g_times.append(time.perf_counter() - t0)
        g_blocks.append(statistics.median(g_times[-(REPEATS // ROUNDS) :]))
        if lander is not None:
            for _ in range(WARMUP):
                lander.solve(X0, TARGET)
            for _ in range(ip_per_round):
                ip_times.append(lander.solve(X0, TARGET).solve_time_s)
            ip_blocks.append(statistics.median(ip_times[-ip_per_round:]))
    solve = statistics.median(g_times)
    g = {
        "status": res.status_name,
        "iterations": int(res.iterations),
        "fuel": float(X0[6] - np.asarray(res.x)[-1, 6]),
        "cost": float(res.cost),
        "solve": solve,
        "best_block": min(g_blocks),
        "compile": max(first - solve, 0.0),
        "u": np.asarray(res.u),
    }
    if ip_res is None:
        return g, None
    ip = {
        "status": ip_res.status,
        "iterations": ip_res.iterations,
        "fuel": ip_res.fuel_kg,
        "cost": ip_res.cost,
        "solve": statistics.median(ip_times),
        "best_block": min(ip_blocks),
        "compile": ip_res.build_time_s,
        "u": ip_res.u,
    }
    return g, ip


def bench_globalisation(N: int = 100) -> dict:
    """What issue 12's globalisation (trust region, watchdog, regularisation) costs where
    plain steps converge: the library's jitted solve against the plain fixed-point iteration
    of ``_plain_gmpsp`` (the solver before it), same problem and arguments, one process,
    ROUNDS alternating blocks of REPEATS // ROUNDS calls each; medians over all calls."""
    t = np.linspace(0.0, TF, N + 1)
    args = (
        t, X0, np.zeros((N, 3)), TARGET, np.ones((N, 3)), make_params(315.0, "central"),
        np.full(6, 1e-6),
    )  # fmt: skip
    solve = make_solve(PROBLEM, Options(max_iterations=20))

    def library(*a):  # the same four outputs as the plain solve: the same call boundary
        r = solve(*a)
        return r.u, r.x, r.status == 0, r.iterations

    lib = jax.jit(library)
    plain = jax.jit(make_plain_solve(PROBLEM, max_iterations=20))
    u_l, _, conv_l, it_l = jax.block_until_ready(lib(*args))
    u_p, _, done, it_p = jax.block_until_ready(plain(*args))
    times: dict[str, list[float]] = {"library": [], "plain": []}
    for _ in range(ROUNDS):
        for name, fn in (("library", lib), ("plain", plain)):
            for _ in range(WARMUP):
                jax.block_until_ready(fn(*args))
            for _ in range(REPEATS // ROUNDS):
                t0 = time.perf_counter()
                jax.block_until_ready(fn(*args))
                times[name].append(time.perf_counter() - t0)
    return {
        "N": N,
        "library": statistics.median(times["library"]),
        "plain": statistics.median(times["plain"]),
        "library_p10": float(np.percentile(times["library"], 10)),
        "plain_p10": float(np.percentile(times["plain"], 10)),
        "iterations": (int(it_l), int(it_p)),
        "converged": (bool(conv_l), bool(done)),
        "du": float(np.max(np.abs(np.asarray(u_l) - np.asarray(u_p)))),
    }


def bench_closed_loop(B: int = 100) -> dict:
    """Batch of B dispersed closed-loop landings (one vmapped, jitted call)."""
    rng = np.random.default_rng(0)
    items = [
        nominal_dispersion(
            position_m=[rng.normal(0, 10), rng.normal(0, 10), 200 + rng.normal(0, 5)],
            velocity_mps=[5 + rng.normal(), -5 + rng.normal(), 5 + rng.normal()],
            mass_kg=523.5 + rng.normal(0, 5),
            isp_s=315 + rng.normal(0, 3),
            thrust_scale=1 + rng.normal(0, 0.01),
            misalignment_rad=rng.normal(0, 0.005, 3),
            nav_position_bias_m=rng.normal(0, 0.05, 3),
            nav_velocity_bias_mps=rng.normal(0, 0.005, 3),
            nav_position_noise_m=0.05,
            nav_velocity_noise_mps=0.005,
            retarget_time_s=20.0 if i % 2 else math.inf,
            retarget_site_m=[80.0, 45.0, 0.0],
        )
        for i in range(B)
    ]
    params = stack_dispersions(items)
    keys = jax.random.split(jax.random.key(0), B)
    settings = ClosedLoopSettings()
    t0 = time.perf_counter()
    jax.block_until_ready(batch_closed_loop(params, keys, settings))
    first = time.perf_counter() - t0
    runs = []
    for _ in range(2):
        t0 = time.perf_counter()
        out = jax.block_until_ready(batch_closed_loop(params, keys, settings))
        runs.append(time.perf_counter() - t0)
    run = min(runs)
    return {
        "B": B,
        "run": run,
        "compile": max(first - run, 0.0),
        "landed": int(np.sum(np.asarray(out.status) == 0)),
        "solves": settings.n_cycles + 1,
        "steps": settings.steps,
    }


def main() -> None:
    ceiling = arithmetic_ceiling()
    print(f"arithmetic ceiling {ceiling / 1e9:.1f} Gflop/s", flush=True)
    rows = []
    for N in (100, 400):
        g, ip = bench_pair(N)
        rows.append((N, g, ip))
        msg = f"N={N}: G-MPSP {g['solve'] * 1e3:.3f} ms ({g['iterations']} it, {g['status']})"
        if ip:
            msg += f", IPOPT {ip['solve'] * 1e3:.2f} ms ({ip['iterations']} it)"
        print(msg, flush=True)
    gl = bench_globalisation()
    print(
        f"globalisation: library {gl['library'] * 1e3:.3f} ms, plain {gl['plain'] * 1e3:.3f} ms",
        flush=True,
    )
    cl = bench_closed_loop()
    print(f"closed loop: {cl['B']} landings in {cl['run']:.2f} s", flush=True)

    lines = [
        "## Lunar guidance: G-MPSP vs CasADi/IPOPT",
        "",
        f"Command: `python benchmarks/bench_lunar.py`. Machine: {machine_line()}; "
        f"fixed float64 kernel (`arithmetic_ceiling` in `benchmarks/_report.py`, the machine's "
        f"speed on this run) {ceiling / 1e9:.1f} Gflop/s.",
        "",
        "Same discrete problem for both: nominal landing of report §3.4 (r0 = (0, 0, 200) m, "
        "v0 = (5, -5, 5) m/s, m0 = 523.5 kg, Isp = 315 s, cut-off 2 m above (100, 20, 0) m, "
        "t_f = 54 s), central gravity, constant R = I, RK4 with one step per interval, "
        "zero-order-hold thrust acceleration, zero-thrust initial guess. G-MPSP: jit-compiled "
        "solve (tolerances 1e-6 m, 1e-6 m/s) through the packed call the CLI times (NumPy "
        "in, NumPy out, `softlanding.core.xla_cpu`), median of "
        f"{REPEATS} solves after compilation, in {ROUNDS} blocks alternating with IPOPT's "
        f"(each block after {WARMUP} untimed calls). "
        f"IPOPT (CasADi {_casadi_version()}, exact "
        "Hessian, tol 1e-10, MUMPS): multiple shooting, median wall time of repeated "
        "cold-start solves after building the NLP.",
        "",
        "| N | solver | status | iterations | solve [ms] | compile/build [s] | fuel [kg] "
        "| fuel diff vs IPOPT | max abs(u diff) [m/s²] | speed-up | best block [ms] "
        "| speed-up (best blocks) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for N, g, ip in rows:
        if ip:
            dfuel = abs(g["fuel"] - ip["fuel"]) / ip["fuel"]
            du = float(np.max(np.abs(g["u"] - ip["u"])))
            sp = ip["solve"] / g["solve"]
            spb = ip["best_block"] / g["best_block"]
            lines.append(
                f"| {N} | G-MPSP | {g['status']} | {g['iterations']} | {g['solve'] * 1e3:.3f} | "
                f"{g['compile']:.2f} | {g['fuel']:.6f} | {dfuel:.1e} | {du:.1e} | {sp:.1f}x | "
                f"{g['best_block'] * 1e3:.3f} | {spb:.1f}x |"
            )
            lines.append(
                f"| {N} | IPOPT | {ip['status']} | {ip['iterations']} | "
                f"{ip['solve'] * 1e3:.3f} | {ip['compile']:.2f} | {ip['fuel']:.6f} | - | - | 1x | "
                f"{ip['best_block'] * 1e3:.3f} | 1x |"
            )
        else:
            lines.append(
                f"| {N} | G-MPSP | {g['status']} | {g['iterations']} | {g['solve'] * 1e3:.3f} | "
                f"{g['compile']:.2f} | {g['fuel']:.6f} | (CasADi not installed) | - | - | "
                f"{g['best_block'] * 1e3:.3f} | - |"
            )
    ratio = gl["library"] / gl["plain"]
    lines += [
        "",
        f"Price of robustness (issue 12), N = {gl['N']}: the library's jitted solve (trust "
        "region on an exact penalty, watchdog, regularised sensitivities) against a minimal "
        "plain fixed-point G-MPSP iteration (`benchmarks/_plain_gmpsp.py`: the same rollout "
        "and sensitivity pass, without scaling, rank test, statuses or histories, so the ratio "
        "is an upper bound), same arguments, one process, "
        f"{ROUNDS} alternating blocks: **{gl['library'] * 1e3:.3f} ms against "
        f"{gl['plain'] * 1e3:.3f} ms, {ratio:.2f}x** on medians "
        f"({gl['library_p10'] * 1e3:.3f} / {gl['plain_p10'] * 1e3:.3f} ms at the 10th "
        f"percentile, {gl['library_p10'] / gl['plain_p10']:.2f}x); iterations "
        f"{gl['iterations'][0]} / {gl['iterations'][1]}, "
        f"{'both converged' if all(gl['converged']) else 'NOT both converged'}, "
        f"max |u difference| {gl['du']:.1e} m/s². (Both jitted, "
        "NumPy arguments in and the same four outputs out (controls, states, converged, "
        "iterations), not the packed call of the *solve* column.)",
        "",
        f"Closed loop (batch, for the Monte Carlo budget): {cl['B']} dispersed landings, "
        f"{cl['solves']} G-MPSP re-solves each (N = {cl['steps']}, 1 Hz, warm-started), truth "
        f"RK4 at 10 steps per second, one `jit(vmap)` call: **{cl['run']:.2f} s** "
        f"(compile {cl['compile']:.1f} s), {cl['landed']}/{cl['B']} landed with every solve "
        "converged.",
        "",
        "Targets (issue): G-MPSP at least 20x faster than IPOPT at N = 100, fuel equal within "
        "0.01 %. The machine is shared (2 cores); both solvers were timed in the same run, "
        "in alternating blocks. *solve* and *speed-up* use the median over all timed calls; "
        "*best block* is the lowest block median of each solver (the least disturbed "
        "stretch), shown because the load from other jobs moves the medians by up to 2x.",
    ]
    for N, g, ip in rows:
        if N == 100 and ip:
            sp, spb = ip["solve"] / g["solve"], ip["best_block"] / g["best_block"]
            fuel_ok = abs(g["fuel"] - ip["fuel"]) / ip["fuel"] <= 1e-4
            lines += [
                "",
                f"Verdict at N = 100: speed-up {sp:.1f}x on medians and {spb:.1f}x on best "
                f"blocks, so the 20x target is **{'met' if sp >= 20 else 'missed'}** on "
                f"medians ({'met' if spb >= 20 else 'missed'} on best blocks); fuel equal "
                f"within 0.01 %: **{'met' if fuel_ok else 'missed'}**.",
            ]
    path = update_section("lunar", "\n".join(lines))
    print(f"wrote {path}")


def _casadi_version() -> str:
    try:
        import casadi

        return casadi.__version__
    except ImportError:
        return "not installed"


if __name__ == "__main__":
    main()
