"""Classic-problem suite: G-MPSP against CasADi + IPOPT on the same discrete problems.

Problems: :mod:`softlanding.gmpsp.problems` (pendulum and cart-pole swing-up, unicycle
parking, Zermelo, orbit raising, two-link arm, Dubins-like turn; sources in its docstring),
RK4 with one step per interval, energy cost, hard terminal state. G-MPSP starts from the
naive guess (zero control) with ``Options(max_iterations=50, hessian="exact")`` and, for
comparison, with the plain step ``Options(max_iterations=50)``; IPOPT (exact Hessian,
multiple shooting, tol 1e-10) from the same controls and their rollout, except the unicycle,
whose zero guess IPOPT does not leave (it starts from the constant control (0.1, 0.1)).
Compile/build time is reported apart from solve time; solve times are medians of repeated
calls.

Run: ``python benchmarks/bench_gmpsp_suite.py`` (writes the ``gmpsp_suite`` section of
docs/benchmarks.md).
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

import softlanding

softlanding.configure()

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine_line, update_section  # noqa: E402

from softlanding.gmpsp import Options  # noqa: E402
from softlanding.gmpsp.problems import PROBLEMS  # noqa: E402

IPOPT_GUESS = {"unicycle": (0.1, 0.1)}
REPEATS = 5
EXACT = Options(max_iterations=50, hessian="exact")
PLAIN = Options(max_iterations=50)


def _time_gmpsp(spec, opts: Options) -> dict:
    t0 = time.perf_counter()
    res = spec.solve(opts)
    first = time.perf_counter() - t0
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        res = spec.solve(opts)
        times.append(time.perf_counter() - t0)
    return {
        "status": res.status_name,
        "iterations": int(res.iterations),
        "cost": float(res.cost),
        "error": float(np.max(np.abs(np.asarray(res.error)))),
        "solve": statistics.median(times),
        "compile": max(first - statistics.median(times), 0.0),
    }


def bench_one(name: str) -> dict:
    spec = PROBLEMS[name]
    g = _time_gmpsp(spec, EXACT)
    plain = _time_gmpsp(spec, PLAIN)
    try:
        from softlanding.baselines.casadi_ocp import IpoptOCP

        ip = IpoptOCP(spec)
    except ImportError:
        return {"name": name, "g": g, "plain": plain, "ip": None}
    guess = IPOPT_GUESS.get(name)
    u0 = None if guess is None else np.tile(guess, (spec.steps, 1))
    r = ip.solve(u_guess=u0)
    ip_times = [r.solve_time_s] + [ip.solve(u_guess=u0).solve_time_s for _ in range(2)]
    return {
        "name": name,
        "g": g,
        "plain": plain,
        "ip": {
            "status": r.status,
            "iterations": r.iterations,
            "cost": r.cost,
            "solve": statistics.median(ip_times),
            "compile": r.build_time_s,
            "guess": "naive" if guess is None else f"constant {guess}",
        },
    }


def main() -> None:
    load = os.getloadavg()[0]
    rows = []
    for name in PROBLEMS:
        row = bench_one(name)
        rows.append(row)
        g, pl, ip = row["g"], row["plain"], row["ip"]
        msg = (
            f"{name}: G-MPSP exact {g['status']} {g['iterations']} it {g['solve'] * 1e3:.1f} ms"
            f", plain {pl['status']} {pl['iterations']} it"
        )
        if ip:
            msg += f", IPOPT {ip['status']} {ip['iterations']} it {ip['solve'] * 1e3:.1f} ms"
        print(msg, flush=True)
    lines = [
        "## G-MPSP classic-problem suite vs CasADi/IPOPT",
        "",
        f"Command: `python benchmarks/bench_gmpsp_suite.py`. Machine: {machine_line()}; "
        f"1-min load average at start {load:.1f} (shared machine: timings are noisy).",
        "",
        "Problems of `softlanding.gmpsp.problems` (sources there), RK4 with one step per "
        "interval, energy cost, hard terminal state (tolerance 1e-8). G-MPSP from the "
        "zero-control guess, median of "
        f"{REPEATS} jitted solves after compilation: *exact* is "
        '`Options(max_iterations=50, hessian="exact")` (second-order trust-region SQP, the '
        "robust solver of issue 12), *plain* the report's step "
        "(`Options(max_iterations=50)`, cost Hessian only, the default; globalised). "
        "IPOPT (exact Hessian, tol 1e-10, "
        "multiple shooting): from the same controls and their rollout, except where the "
        "guess column says otherwise; median of 3 solves after building the NLP. "
        "*cost diff* is (G-MPSP exact - IPOPT) / IPOPT.",
        "",
        "| problem | N | exact: status | it | solve [ms] | compile [s] | cost "
        "| plain: status | it | solve [ms] | IPOPT status "
        "| it | solve [ms] | build [s] | cost | IPOPT guess | cost diff |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        g, pl, ip = row["g"], row["plain"], row["ip"]
        spec = PROBLEMS[row["name"]]
        left = (
            f"| {row['name']} | {spec.steps} | {g['status']} | {g['iterations']} | "
            f"{g['solve'] * 1e3:.1f} | {g['compile']:.1f} | {g['cost']:.9g} | "
            f"{pl['status']} | {pl['iterations']} | {pl['solve'] * 1e3:.1f} |"
        )
        if ip:
            diff = (g["cost"] - ip["cost"]) / ip["cost"] if ip["cost"] else float("nan")
            left += (
                f" {ip['status']} | {ip['iterations']} | {ip['solve'] * 1e3:.1f} | "
                f"{ip['compile']:.2f} | {ip['cost']:.9g} | {ip['guess']} | {diff:.1e} |"
            )
        else:
            left += " (CasADi not installed) | - | - | - | - | - | - |"
        lines.append(left)
    lines += [
        "",
        "Only `converged` entries are solutions; the others report the last iterate (not a "
        "solution). Target (issue 12): every problem converged within 50 iterations to "
        "IPOPT's cost within 1e-6 relative (the *exact* columns; checked by "
        "`tests/gmpsp/test_classic_problems.py`).",
    ]
    path = update_section("gmpsp_suite", "\n".join(lines))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
