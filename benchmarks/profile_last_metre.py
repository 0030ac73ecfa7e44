"""What each last-metre effect costs: the 1 kHz adaptive landing with the effects one by one.

Run directly: ``python benchmarks/profile_last_metre.py [--rounds 6]``; prints a table (writes
nothing). The cases are those of ``bench_quadrotor.py``'s last row, added one at a time, all
on a 30 s horizon: ``plain`` (the report plant), ``gear`` (landing gear), ``gear+ge``
(+ Sanchez-Cuevas ground effect), ``gear+dryden`` (+ Dryden turbulence, W20 = 5 m/s) and
``all``. Every program is compiled first; then the cases are timed in alternating rounds (3
calls each per round) so that all see the same stretch of this shared machine, and the best
call of each is reported. ``RT(sim)`` is the simulated time (until touchdown, or until
settled with the gear) over that best wall time; ``us/sim-step`` the wall time per simulated
control step.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import softlanding

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
from bench_quadrotor import LAST_METRE, RATE_HZ  # noqa: E402

from softlanding.quadrotor.closed_loop import outcomes, simulate  # noqa: E402
from softlanding.quadrotor.scenarios import build_case  # noqa: E402

softlanding.configure()

CASES = {
    "plain": {},
    "gear": {"landing_gear": True},
    "gear+ge": {"landing_gear": True, "ground_effect_model": "sanchez_cuevas"},
    "gear+dryden": {"landing_gear": True, "turbulence": "dryden", "dryden_w20_mps": 5.0},
    "all": LAST_METRE,
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=6, help="alternating timing rounds")
    args = ap.parse_args()
    compiled = {}
    for name, kw in CASES.items():
        p, s = build_case(
            scenario="landing", controller="adaptive", rate_hz=RATE_HZ, duration_s=30.0, **kw
        )
        f = jax.jit(partial(simulate, settings=s)).lower(p, jax.random.key(0)).compile()
        sim = float(outcomes(jax.block_until_ready(f(p, jax.random.key(0))))["sim_time_s"])
        compiled[name] = (f, p, sim)
        print(f"compiled {name}", flush=True)
    best = dict.fromkeys(compiled, float("inf"))
    for _ in range(args.rounds):
        for name, (f, p, _) in compiled.items():
            for _ in range(3):
                t0 = time.perf_counter()
                jax.block_until_ready(f(p, jax.random.key(0)))
                best[name] = min(best[name], time.perf_counter() - t0)
    print("| case | simulated [s] | best wall [s] | us/sim-step | RT(sim) |")
    print("|---|---|---|---|---|")
    for name, (_, _, sim) in compiled.items():
        b = best[name]
        us = b / (sim * RATE_HZ) * 1e6
        print(f"| {name} | {sim:.2f} | {b:.3f} | {us:.2f} | {sim / b:.0f}x |")


if __name__ == "__main__":
    main()
