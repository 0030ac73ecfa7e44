"""The timed open-loop G-MPSP solve of ``softlanding lunar`` (library layer of the app)."""

from __future__ import annotations

import time
from typing import Any

import jax
import numpy as np

from softlanding.lunar.config import LunarConfig
from softlanding.lunar.guidance import guidance_call

__all__ = ["timed_solves"]


def timed_solves(cfg: LunarConfig, x0: np.ndarray, params: Any, repeats: int):
    """The configured open-loop G-MPSP solve, compiled, then timed ``repeats`` times.

    Returns ``(result, median solve time s, compile time s)``."""
    g = cfg.guidance
    args = {
        "x0": x0,
        "site_m": cfg.target.site_m,
        "cutoff_altitude_m": cfg.target.cutoff_altitude_m,
        "flight_time_s": g.flight_time_s,
        "steps": g.steps,
        "params": params,
        "vertical_touchdown": g.vertical_touchdown,
        "vertical_weight": g.vertical_weight,
        "vertical_time_s": g.vertical_time_s,
        "max_iterations": g.max_iterations,
        "position_tol_m": g.position_tol_m,
        "velocity_tol_mps": g.velocity_tol_mps,
    }
    fn, call_args = guidance_call(**args)
    t0 = time.perf_counter()
    res = jax.block_until_ready(fn(*call_args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*call_args))
        times.append(time.perf_counter() - t0)
    solve_t = float(np.median(times))
    return res, solve_t, max(first - solve_t, 0.0)
