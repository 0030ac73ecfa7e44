"""Quadrotor closed-loop speed: landing at 1 kHz against real time, and a vmapped batch of 100.

Run directly: ``python benchmarks/bench_quadrotor.py`` (writes the ``quadrotor`` section of
docs/benchmarks.md). Compile time is reported apart from run time; run times are the best of
``REPEAT_SINGLE`` (single landings) or ``REPEAT`` (the batch) calls of the compiled function.
"""

from __future__ import annotations

import os
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

import softlanding

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
from _report import machine_line, update_section  # noqa: E402

from softlanding.quadrotor.closed_loop import outcomes, simulate  # noqa: E402
from softlanding.quadrotor.scenarios import build_case  # noqa: E402

softlanding.configure()  # before any computation: float64 and XLA set-up (docs/performance.md)

RATE_HZ = 1000.0
DURATION_S = 20.0
BATCH = 100
REPEAT = 3
#: runs of each single landing (their best is reported; the machine's noise is up to 2x)
REPEAT_SINGLE = 10


def _time(f, *args, repeat: int = REPEAT):
    t0 = time.perf_counter()
    compiled = f.lower(*args).compile()
    t_compile = time.perf_counter() - t0
    best = np.inf
    out = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return t_compile, best, out


#: every effect of issue 17 on: Sanchez-Cuevas ground effect, landing gear, Dryden turbulence
LAST_METRE = {
    "ground_effect_model": "sanchez_cuevas",
    "landing_gear": True,
    "turbulence": "dryden",
    "dryden_w20_mps": 5.0,
}
#: horizon with those effects (touchdown ~20.6 s, then settling): docs/assumptions.md
DURATION_LAST_METRE_S = 30.0


def single(controller: str, last_metre: bool = False) -> dict:
    duration = DURATION_LAST_METRE_S if last_metre else DURATION_S
    p, s = build_case(
        scenario="landing",
        controller=controller,
        rate_hz=RATE_HZ,
        duration_s=duration,
        **(LAST_METRE if last_metre else {}),
    )
    f = jax.jit(partial(simulate, settings=s))
    tc, tr, out = _time(f, p, jax.random.key(0), repeat=REPEAT_SINGLE)
    o = outcomes(out)
    return {
        "controller": controller + (" + every last-metre effect" if last_metre else ""),
        "compile_s": tc,
        "run_s": tr,
        "rtf": duration / tr,
        "us_per_step": tr / s.n_steps * 1e6,
        "status": int(o["status"]),
        "sim_s": float(o["sim_time_s"]),
    }


def batch(controller: str) -> dict:
    p, s = build_case(
        scenario="landing", controller=controller, rate_hz=RATE_HZ, duration_s=DURATION_S
    )
    pb = jax.tree.map(lambda a: jnp.broadcast_to(a, (BATCH,) + jnp.shape(a)), p)
    masses = p.plant.mass * (1.0 + 0.02 * jax.random.normal(jax.random.key(1), (BATCH,)))
    pb = pb._replace(plant=pb.plant._replace(mass=masses))
    keys = jax.random.split(jax.random.key(0), BATCH)
    f = jax.jit(jax.vmap(partial(simulate, settings=s)))
    tc, tr, out = _time(f, pb, keys)
    status = np.asarray(out.status)
    return {
        "controller": controller,
        "compile_s": tc,
        "run_s": tr,
        "runs_per_s": BATCH / tr,
        "rtf_aggregate": BATCH * DURATION_S / tr,
        "us_per_run_step": tr / BATCH / s.n_steps * 1e6,
        "touchdowns": int(np.sum(status == 1)),
    }


def main() -> None:
    load0 = os.getloadavg()[0]
    rows = [single(c) for c in ("adaptive", "di", "pid")]
    rows.append(single("adaptive", last_metre=True))
    b = batch("adaptive")
    lm = rows[-1]
    lines = [
        "## Quadrotor closed loop (`benchmarks/bench_quadrotor.py`)",
        "",
        f"Machine: {machine_line()}; 1-min load average at start {load0:.1f} (the machine is"
        " shared: numbers above ~2 mean other jobs competed for the 2 cores).",
        "",
        f"Landing scenario, {DURATION_S:g} s simulated at {RATE_HZ:g} Hz (one compiled time"
        " loop: plant RK4, sensors, EKF, three RBF networks, both loops); best of"
        f" {REPEAT_SINGLE} runs after compilation (on this shared machine one compiled landing"
        " took 0.11-0.28 s from run to run, measured 2026-12-17: the best is the least"
        " disturbed).",
        "",
        "| controller | compile [s] | run [s] | real-time factor (horizon) | us/step |"
        " simulated [s] | real-time factor (simulated) | status |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['controller']} | {r['compile_s']:.1f} | {r['run_s']:.3f} | {r['rtf']:.0f}x |"
            f" {r['us_per_step']:.1f} | {r['sim_s']:.2f} | {r['sim_s'] / r['run_s']:.0f}x |"
            f" {r['status']} |"
        )
    plain = rows[0]
    lm_rt = lm["sim_s"] / lm["run_s"]
    lines += [
        "",
        f"Batch of {BATCH} landings with `jax.vmap` (adaptive controller, masses dispersed 2 %):"
        f" compile {b['compile_s']:.1f} s, run {b['run_s']:.1f} s, {b['runs_per_s']:.2f} runs/s,"
        f" aggregate {b['rtf_aggregate']:.0f}x real time ({b['us_per_run_step']:.1f} us per"
        f" run-step), {b['touchdowns']}/{BATCH} touchdowns.",
        "",
        f"The adaptive landing touches down at {plain['sim_s']:.1f} s; the time loop stops"
        " after the noise block of the touchdown (under `jax.vmap`, after the last lane's), so"
        f" us/step is averaged over the {DURATION_S * RATE_HZ:.0f}-step horizon. *real-time"
        " factor (horizon)* is the horizon over the wall time, *(simulated)* the simulated"
        " time (to touchdown, or until settled with the gear) over the wall time, the stricter"
        " measure. Target of the issue: >= 100x real time for one landing after compilation;"
        " see docs/quadrotor.md (Performance).",
        "",
        "Last row (issue 17): Sanchez-Cuevas ground effect per rotor, landing gear (contact"
        " forces in every RK4 stage, run on until settled) and Dryden turbulence (W20 = 5 m/s),"
        f" {DURATION_LAST_METRE_S:g} s horizon (settled at {lm['sim_s']:.1f} s: the ground"
        " cushion delays the touchdown; the loop stops once settled). Issue 17's target,"
        f" >= 100x with every effect on: **{lm_rt:.0f}x of the simulated time"
        f" ({'met' if lm_rt >= 100 else 'missed'}), {lm['rtf']:.0f}x of the horizon"
        f" ({'met' if lm['rtf'] >= 100 else 'missed'})**.",
    ]
    md = "\n".join(lines)
    print(md)
    update_section("quadrotor", md)


if __name__ == "__main__":
    main()
