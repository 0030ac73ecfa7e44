"""Monte Carlo throughput: batched (jit + vmap chunks) campaign vs the same runs one by one.

Measures, embedded, on this machine, with the nominal dispersions:

* ``--lunar-runs`` closed-loop lunar landings (G-MPSP re-solved at 1 Hz on the truth model);
* ``--quad-runs`` quadrotor 20 s landings at 1 kHz, one controller (adaptive) per landing as
  the issue states it (adapter ``softlanding.montecarlo.quadrotor:ADAPTIVE_ONLY``), and the
  same runs as the CLI's default campaign flies them, each case by the adaptive and the
  non-adaptive DI controller (two simulations per run; ``--quad2-runs``, 0 skips it);

each against the same runs evaluated one at a time in a Python loop (a jitted single-run
function, compiled once). The loop is timed on ``--loop-sample`` runs and extrapolated to the
full count (said so in the table). Compile time is reported apart from run time. The batched
campaign shards each chunk over ``--devices`` host CPU devices (default: all; see
docs/montecarlo.md, "Devices"); the one-by-one loop runs on one device (chunk size 1).
For the adaptive quadrotor it also reports the floating-point work of one landing (XLA cost
analysis) and the rate each path reaches, next to an arithmetic ceiling measured in the same
run (``arithmetic_ceiling``: a degree-16 polynomial over 4096 lanes).

    python benchmarks/bench_montecarlo.py                       # 1000 + 1000, writes the doc
    python benchmarks/bench_montecarlo.py --quad-runs 128       # fewer quadrotor runs
    python benchmarks/bench_montecarlo.py --lunar-runs 64 --quad-runs 16 --quad2-runs 16 \
        --loop-sample 4 --no-write                              # smoke test, prints only

Writes the ``montecarlo`` section of ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import softlanding

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
from _report import arithmetic_ceiling, machine_line, update_section  # noqa: E402

from softlanding.montecarlo import load_adapter, load_campaign, make_campaign  # noqa: E402
from softlanding.montecarlo.config import criteria_of  # noqa: E402
from softlanding.montecarlo.lunar import settings_of as lunar_settings_of  # noqa: E402
from softlanding.montecarlo.runner import (  # noqa: E402
    ChunkStore,
    compile_chunk,
    evaluate_indices,
    run_chunks,
)
from softlanding.montecarlo.stats import add_success_columns  # noqa: E402

softlanding.configure()  # before any computation: float64 and XLA set-up (docs/performance.md)

#: One controller (adaptive) per landing: the issue's "1000 quadrotor landings".
QUAD_ADAPTIVE = "softlanding.montecarlo.quadrotor:ADAPTIVE_ONLY"


def _flops(fn, *args) -> float:
    """XLA's floating-point operation count of one call of ``jax.jit(fn)(*args)``."""
    ca = jax.jit(fn).lower(*args).compile().cost_analysis()
    ca = ca[0] if isinstance(ca, list) else ca
    return float(ca.get("flops", 0.0)) + float(ca.get("transcendentals", 0.0))


def quadrotor_flops_per_run(nominal, sim_time_s: np.ndarray) -> float:
    """Floating-point operations of one adaptive landing, averaged over the campaign's runs
    (XLA cost analysis).

    XLA counts a loop body once, so this counts one control step (sensors, controller, RK4,
    events, metrics, as the campaign flies it) plus one step's share of a noise block, times
    the steps a run flies: up to the end of the noise block of its touchdown (``sim_time_s``
    from the table; the time loop stops there). Library calls (``atan2``) count as one
    operation each. Under ``vmap`` a chunk runs until its last lane has landed; the steps its
    other lanes compute meanwhile (and discard) are not counted.
    """
    import jax.numpy as jnp

    from softlanding.montecarlo.quadrotor import _case
    from softlanding.quadrotor import closed_loop as cl

    p, st = _case(nominal)
    step = _flops(lambda c, n: cl._step_active(c, n, p, st)[0], cl.initial_carry(p), jnp.zeros(18))
    noise = _flops(lambda k: cl._noise_block(k, 0, cl.NOISE_BLOCK), jax.random.key(0))
    blk = cl.NOISE_BLOCK
    flown = np.minimum(np.ceil(np.round(sim_time_s / float(p.ctrl.dt)) / blk) * blk, st.n_steps)
    return (step + noise / blk) * float(np.mean(flown))


def lunar_kernel_profile(lanes: int = 64, reps: int = 20) -> dict[str, dict[str, float]]:
    """Time [s] per landing of the nominal lunar guidance problem (the campaign's settings,
    40 intervals): one whole G-MPSP solve (``solve``, warm started from its converged plan,
    as a closed-loop re-solve is) and the two kernels of each of its iterations, the rollout
    (``rollout``, a scan over the intervals) and the sensitivity pass (``sensitivities``: the
    transition Jacobians of all intervals at once, then the backward recursion). Each for one
    landing alone (``single``) and per lane of a ``lanes``-lane batch with ``jax.vmap`` (the
    lunar chunks' layout, ``vmap``; inside each lane the Jacobian pass keeps the intervals on
    the minor axis, ``Problem(batch_last=True)``). ``reps`` calls run inside one compiled loop,
    so no dispatch is timed; best of 5, one device."""
    import jax.numpy as jnp

    from softlanding.gmpsp.solver import rollout, sensitivities
    from softlanding.lunar.config import LunarConfig
    from softlanding.lunar.guidance import PROBLEM, make_guidance_core, solve_guidance
    from softlanding.lunar.model import make_params

    cfg = LunarConfig()
    s = lunar_settings_of(cfg)
    lp = make_params(s.isp_s, s.gravity)
    x0 = np.array([*cfg.initial.position_m, *cfg.initial.velocity_mps, cfg.vehicle.mass_kg])
    res = solve_guidance(
        x0, cfg.target.site_m, s.cutoff_altitude_m, s.flight_time_s, s.steps, lp,
        max_iterations=s.max_iterations,
    )  # fmt: skip
    t = jnp.asarray(res.t)
    u, xs = jnp.asarray(res.u), jnp.asarray(res.x)
    core = make_guidance_core(s.max_iterations, s.steps)
    tol = jnp.array([s.position_tol_m] * 3 + [s.velocity_tol_mps] * 3)
    site = jnp.asarray(cfg.target.site_m, dtype=jnp.float64)

    def solve_result(u, xs):
        # warm started from the converged plan scaled by 1.001: like a closed-loop re-solve,
        # it then takes two iterations (checked below)
        return core(0.0, s.flight_time_s, xs[0], 1.001 * u, site, s.cutoff_altitude_m, lp,
                    tol, s.vertical_touchdown, s.vertical_weight, s.vertical_time_s)  # fmt: skip

    def solve(u, xs):
        return solve_result(u, xs).u

    kernels = {
        "rollout": lambda u, xs: rollout(PROBLEM, t, xs[0], u, lp),
        "sensitivities": lambda u, xs: sensitivities(PROBLEM, t, xs, u, lp),
        "solve": solve,
    }

    def repeated(f):
        def loop(u, xs):
            def body(_, acc):  # acc feeds the next call so XLA cannot hoist it
                return acc + 0.0 * jnp.sum(f(u + acc * 1e-300, xs))

            return jax.lax.fori_loop(0, reps, body, jnp.float64(0.0))

        return loop

    def best(f, *args) -> float:
        jax.block_until_ready(f(*args))
        times = []
        for _ in range(5):
            t0 = time.perf_counter()
            jax.block_until_ready(f(*args))
            times.append(time.perf_counter() - t0)
        return min(times)

    check = jax.jit(solve_result)(u, xs)
    if int(check.status) != 0 or int(check.iterations) != 2:
        raise RuntimeError(f"profile solve: status {check.status}, {check.iterations} iterations")
    U = jnp.broadcast_to(u, (lanes, *u.shape))
    XS = jnp.broadcast_to(xs, (lanes, *xs.shape))
    out = {}
    for name, f in kernels.items():
        g = repeated(f)
        out[name] = {
            "single": best(jax.jit(g), u, xs) / reps,
            "vmap": best(jax.jit(jax.vmap(g)), U, XS) / reps / lanes,
        }
    return out


def bench(vehicle: str, runs: int, chunk: int, sample: int, sets: list[str]) -> dict[str, float]:
    """Time one campaign batched and a sample of its runs one by one."""
    adapter = load_adapter(vehicle)
    chunk = min(chunk, runs)  # no padded lanes in a small smoke run
    cfg, _ = load_campaign(adapter, None, [f"runs={runs}", f"chunk_size={chunk}", *sets])
    c = make_campaign(vehicle, cfg)
    compile_s = compile_chunk(c)  # ahead of time; it fills the cache the runs then hit
    with tempfile.TemporaryDirectory() as tmp:
        store = ChunkStore(c, Path(tmp) / "chunks")
        store.open()
        t0 = time.perf_counter()
        run_chunks(c, store, progress=False)
        batched_s = time.perf_counter() - t0
        df = store.assemble().to_pandas()
    df = add_success_columns(adapter, df, criteria_of(adapter, cfg))
    one_cfg, _ = load_campaign(adapter, None, [f"runs={runs}", "chunk_size=1", *sets, "devices=1"])
    one = make_campaign(vehicle, one_cfg)
    compile1_s = compile_chunk(one)
    idx = np.linspace(0, runs - 1, sample).astype(int)
    t0 = time.perf_counter()
    for k in idx:
        jax.block_until_ready(evaluate_indices(one, np.array([k])))
    loop_per_run = (time.perf_counter() - t0) / sample
    flops = (
        quadrotor_flops_per_run(c.cfg.nominal, df["adaptive_sim_time_s"].to_numpy())
        if vehicle == QUAD_ADAPTIVE
        else None
    )
    return {
        "flops_per_run": flops,
        "runs": runs,
        "chunk": chunk,
        "devices": c.devices,
        "compile_s": compile_s,
        "batched_s": batched_s,
        "compile1_s": compile1_s,
        "loop_per_run_s": loop_per_run,
        "loop_s": loop_per_run * runs,
        "sample": sample,
        "speedup": loop_per_run * runs / batched_s,
        "success": float(df["success"].mean()),
        "success_text": f"{100 * df['success'].mean():.1f} %"
        + "".join(f" ({v} {100 * df[f'success_{v}'].mean():.1f} %)" for v in adapter.variants[1:]),
        # lunar: G-MPSP iterations per landing over the runs (lanes iterate in lockstep)
        "iterations": (
            (int(df["iterations_total"].min()), int(df["iterations_total"].max()))
            if "iterations_total" in df
            else None
        ),
        "solves": (lunar_settings_of(c.cfg.nominal).n_cycles + 1 if vehicle == "lunar" else None),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lunar-runs", type=int, default=1000)
    ap.add_argument("--quad-runs", type=int, default=1000)
    ap.add_argument("--lunar-chunk", type=int, default=64)
    ap.add_argument("--quad2-runs", type=int, default=None, help="default: --quad-runs")
    ap.add_argument("--quad-chunk", type=int, default=64)
    ap.add_argument("--loop-sample", type=int, default=20)
    ap.add_argument("--devices", type=int, default=0, help="host devices per chunk (0 = all)")
    ap.add_argument("--no-write", action="store_true", help="print only")
    args = ap.parse_args()
    quad2 = args.quad_runs if args.quad2_runs is None else args.quad2_runs
    ceiling = arithmetic_ceiling()
    print(f"arithmetic ceiling {ceiling / 1e9:.1f} Gflop/s", flush=True)
    rows = []
    # label -> (vehicle, runs, chunk, target for 1000 runs [s] or None)
    cases = {
        "lunar": ("lunar", args.lunar_runs, args.lunar_chunk, 60.0),
        "quadrotor (adaptive)": (QUAD_ADAPTIVE, args.quad_runs, args.quad_chunk, 120.0),
        "quadrotor (adaptive + DI)": ("quadrotor", quad2, args.quad_chunk, None),
    }
    for label, (vehicle, runs, chunk, target) in cases.items():
        if runs <= 0:
            continue
        r = bench(vehicle, runs, chunk, min(args.loop_sample, runs), [f"devices={args.devices}"])
        print(label, r, flush=True)
        rows.append((label, target, r))
    lines = [
        "## Monte Carlo campaigns (`benchmarks/bench_montecarlo.py`)",
        "",
        f"Command: `python benchmarks/bench_montecarlo.py --lunar-runs {args.lunar_runs} "
        f"--quad-runs {args.quad_runs} --quad2-runs {quad2} --loop-sample {args.loop_sample}"
        f"{f' --devices {args.devices}' if args.devices else ''}`  ",
        f"Machine: {machine_line()}  ",
        "Embedded runner, nominal dispersions. *Batched*: all runs through the campaign's "
        "chunk function (jit + vmap, fixed chunk size, each chunk sharded over *devices* host "
        "CPU devices that run concurrently), compile excluded (reported apart). "
        "*One by one*: the same runs through a jitted single-run function in a Python loop "
        f"on one device, timed on {args.loop_sample} runs spread over the campaign and "
        "extrapolated. *quadrotor (adaptive)*: one 20 s landing at 1 kHz per run with the "
        'adaptive controller, the issue\'s "1000 quadrotor landings" (target 120 s); '
        "*quadrotor (adaptive + DI)*: the CLI's default campaign, each case flown by both "
        "controllers, i.e. two simulations per run (no target). *1000 runs*: measured when "
        "the campaign had 1000 runs, else projected linearly from the measured batched time "
        "(proj.).",
        "",
        "| campaign | runs | chunk | devices | compile [s] | batched [s] | 1000 runs [s] | "
        "target [s] | one by one [s] (extrap.) | speed-up | target | success rate |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, target, r in rows:
        t1000 = r["batched_s"] * 1000 / r["runs"]
        met = (
            "-"
            if target is None
            else f"{target:.0f} " + ("(met)" if t1000 <= target else "(missed)")
        )
        lines.append(
            f"| {label} | {r['runs']} | {r['chunk']} | {r['devices']} | {r['compile_s']:.1f} | "
            f"{r['batched_s']:.1f} | {t1000:.1f}{'' if r['runs'] == 1000 else ' (proj.)'} | "
            f"{met} | "
            f"{r['loop_s']:.1f} ({r['loop_per_run_s'] * 1e3:.1f} ms/run) | "
            f"{r['speedup']:.1f}x | 10x {'(met)' if r['speedup'] >= 10 else '(missed)'} | "
            f"{r['success_text']} |"
        )
    per_lane = ", ".join(
        f"{label} {r['batched_s'] * r['devices'] / r['runs'] * 1e3:.1f} ms per run and device "
        f"batched vs {r['loop_per_run_s'] * 1e3:.1f} ms one by one"
        for label, _, r in rows
    )
    gains = [
        r["loop_per_run_s"] * r["runs"] / (r["batched_s"] * r["devices"])
        for label, _, r in rows
        if label.startswith("quadrotor")
    ]
    quad_gain = (
        f"{min(gains):.1f}-{max(gains):.1f}x per device" if gains else "not measured in this run"
    )
    rate_lines = []
    for label, _, r in rows:
        f = r["flops_per_run"]
        if not f:
            continue
        one_rate = f / r["loop_per_run_s"]
        dev_rate = f * r["runs"] / (r["batched_s"] * r["devices"])
        need = 10.0 * one_rate / r["devices"]
        rate_lines.append(
            f"Arithmetic rate, {label}: {f / 1e9:.2f} Gflop per landing (XLA cost analysis of "
            f"one control step and its share of the noise, times the steps a landing flies, "
            f"mean over the runs; `quadrotor_flops_per_run`). One by one: "
            f"{one_rate / 1e9:.1f} Gflop/s on one device; batched: {dev_rate / 1e9:.1f} Gflop/s "
            f"per device. A 10x speed-up on {r['devices']} devices needs {need / 1e9:.1f} "
            f"Gflop/s per device; the best rate XLA CPU reaches here on ideal vectorised "
            f"float64 work (a degree-16 polynomial over 4096 lanes, `arithmetic_ceiling`) is "
            f"{ceiling / 1e9:.1f} Gflop/s."
        )
    lines += [*(["", *rate_lines] if rate_lines else [])]
    missed = [label for label, _, r in rows if r["speedup"] < 10]
    target_text = (
        f"The 10x target is met by every campaign on {rows[0][2]['devices']} devices."
        if not missed
        else f"The 10x target is missed by {', '.join(missed)} on "
        f"{max(r['devices'] for _, _, r in rows)} devices"
        + ("; the rate line above says how far the quadrotor is from it." if rate_lines else ".")
    )
    lunar = next((r for label, _, r in rows if label == "lunar"), None)
    lunar_text = "The lunar campaign was not run."
    if lunar is not None:
        prof = lunar_kernel_profile()
        us = {k: {m: v * 1e6 for m, v in d.items()} for k, d in prof.items()}
        gain = {m: us["solve"]["single"] / us["solve"][m] for m in ("vmap",)}
        sgain = {m: us["sensitivities"]["single"] / us["sensitivities"][m] for m in gain}
        share = 2 * us["sensitivities"]["single"] / us["solve"]["single"]
        lo, hi = lunar["iterations"]
        n_s = lunar["solves"]
        lines += [
            "",
            "G-MPSP kernels, lunar (`lunar_kernel_profile`: nominal guidance problem, 40 "
            "intervals, time per landing inside one compiled loop, one device; per lane of a "
            "64-lane batch): "
            + "; ".join(
                f"{k} {d['single']:.1f} us alone, {d['vmap']:.1f} us per lane with `jax.vmap`"
                for k, d in us.items()
            )
            + f". G-MPSP iterations per landing in the campaign: {lo}-{hi} for {n_s} solves"
            + (
                f", i.e. every solve took {lo // n_s} iterations."
                if lo == hi and lo % n_s == 0
                else "."
            ),
        ]
        lunar_text = (
            f"The lunar chunks gain little per device: a warm-started solve runs "
            f"{gain['vmap']:.1f}x faster per lane in a 64-lane `jax.vmap` batch than alone, "
            f"because its two sensitivity passes, "
            f"{100 * share:.0f} % of a solve alone, are already one SIMD loop over the 40 "
            f"intervals in a single run (batch-last model) and gain {sgain['vmap']:.1f}x "
            f"from the lanes. "
            + (
                "The lanes lose nothing to lockstep: every solve of every landing took the same "
                "number of iterations (line above). "
                if lo == hi
                else "The lanes' iteration counts differ (line above); a batched solve "
                "iterates until its slowest lane has converged. "
            )
            + f"On {lunar['devices']} devices the lunar speed-up is therefore about "
            f"{lunar['devices']} x {gain['vmap']:.1f} (measured {lunar['speedup']:.1f}x); 10x "
            f"would need {10 / (lunar['devices'] * gain['vmap']):.1f} times that per-device "
            f"gain (docs/performance.md, item 11)."
        )
    lines += [
        "",
        "Reading: `softlanding.configure()` makes XLA CPU compile every `lax.scan`/`while` loop "
        "into "
        "one function (docs/performance.md), so a jitted single run pays no dispatch per "
        "kernel and per step, and batching has almost no fixed cost left to remove. "
        f"Per lane: {per_lane}. The batched path gains the concurrency of the host devices "
        "(devices column, at most the core count) and, per device, what vectorising across "
        "the lanes adds to a single run, which already runs its 3- to 16-element vectors and "
        f"small matrices with SIMD instructions. For the quadrotor that gain is {quad_gain}: "
        "the chunks put the batch on the minor axis (`softlanding.core.lanes.vmap_minor`), "
        "their sines and cosines are polynomials (`softlanding.core.trig`) instead of "
        "C-library calls, XLA uses 512-bit vectors, and a chunk stops when its last lane has "
        "landed and skips the diagnostics the table does not report (docs/performance.md, "
        "items 5, 6 and 8-10; the last item also shortens the one-by-one runs). "
        f"{lunar_text} {target_text} More cores (Dask workers) or an "
        "accelerator scale the batched path further. The machine is shared, so the loop "
        "sample and the batched campaign may not see the same load.",
    ]
    body = "\n".join(lines)
    print(body)
    if not args.no_write:
        print("wrote", update_section("montecarlo", body))


if __name__ == "__main__":
    main()
