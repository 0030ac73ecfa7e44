"""One compiled quadrotor run and its outcomes as plain Python (library layer of the app).

:func:`run_case` compiles (or reuses) and runs one case and returns NumPy outcomes, history and
timings; :func:`scalarise` turns the outcomes into plain Python (NaN flight metrics for a run
that ended non-finite); :func:`case_summary` is what ``summary.json`` holds. The CLI app
(:mod:`softlanding.quadrotor.app`), the ``--compare`` blocks
(:mod:`softlanding.quadrotor.comparison`, :mod:`softlanding.quadrotor.effects`) and user code
share them.
"""

from __future__ import annotations

import math
import time
from typing import Any

import jax
import numpy as np

from softlanding.quadrotor.closed_loop import (
    NONFINITE,
    STATUS,
    SimParams,
    SimSettings,
    outcomes,
    simulate,
)
from softlanding.quadrotor.config import (
    RULE_TEXT,
    QuadrotorConfig,
    criteria_detail,
    success_criteria,
)

__all__ = ["FLIGHT_METRICS", "case_summary", "judged_case", "run_case", "scalarise"]


def run_case(
    params: SimParams, settings: SimSettings, seed: int, cache: dict[Any, Any] | None = None
) -> dict[str, Any]:
    """Compile (or reuse from ``cache``, keyed by the static settings) and run one case.

    Returns outcomes, history (NumPy) and timings (compile apart from run).
    """
    key = jax.random.key(seed)
    t0 = time.perf_counter()
    if cache is not None and settings in cache:
        compiled = cache[settings]
    else:
        compiled = jax.jit(simulate, static_argnums=2).lower(params, key, settings).compile()
        if cache is not None:
            cache[settings] = compiled
    t1 = time.perf_counter()
    out = jax.block_until_ready(compiled(params, key))
    t2 = time.perf_counter()
    o = {k: np.asarray(v) for k, v in outcomes(out).items()}
    hist = None if out.history is None else {k: np.asarray(v) for k, v in out.history.items()}
    return {"outcomes": o, "history": hist, "compile_time_s": t1 - t0, "wall_time_s": t2 - t1}


#: outcomes that describe the flight; NaN for a run that ended non-finite (null in the JSON)
#: instead of the values of its finite prefix (e.g. RMS 0 and tilt 0 after one step)
FLIGHT_METRICS = (
    "touchdown_position_error_m", "touchdown_vertical_speed_mps", "touchdown_tilt_deg",
    "position_rms_error_m", "attitude_rms_error_deg", "disturbance_rms_error",
    "disturbance_ekf_rms_error", "rotor_thrust_min_N", "rotor_thrust_max_N",
    "saturation_fraction", "max_abs_weight", "mean_nees", "max_tilt_deg",
    "contact_speed_mps", "bounce_height_m", "peak_leg_load_N", "slide_m", "settled",
    "tipped_over", "bounced", "slid", "touchdown_time_s",
)  # fmt: skip


def scalarise(o: dict[str, np.ndarray]) -> dict[str, Any]:
    """Plain Python outcomes; the flight metrics of a non-finite run are NaN."""
    res: dict[str, Any] = {}
    for k, v in o.items():
        v = np.asarray(v)
        res[k] = v.tolist() if v.ndim else (int(v) if k == "status" else float(v))
    if res["status"] == NONFINITE:
        for k in FLIGHT_METRICS:
            if k in res:
                v = res[k]
                res[k] = [math.nan] * len(v) if isinstance(v, list) else math.nan
    return res


def judged_case(
    cfg: QuadrotorConfig,
    scenario: str,
    params: SimParams,
    settings: SimSettings,
    cache: dict[Any, Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Any], dict[str, bool]]:
    """Run one comparison case with ``cfg``'s seed and judge it by the landing criteria of
    ``scenario`` (``cfg``'s thrust limit): ``(run_case result, plain outcomes, criteria)``."""
    res = run_case(params, settings, cfg.seed, cache)
    o = scalarise(res["outcomes"])
    return res, o, success_criteria(o, cfg.vehicle.thrust_max_N, scenario)


def case_summary(
    cfg: QuadrotorConfig, scenario: str, controller: str, res: dict[str, Any]
) -> dict[str, Any]:
    """What ``summary.json`` holds for one run ``res`` (of :func:`run_case`): status, landing
    criteria with their detail, every outcome (plain Python; NaN where a metric does not
    apply), timings [s], the real-time factor and the config."""
    o = scalarise(res["outcomes"])
    detail = criteria_detail(o, cfg.vehicle.thrust_max_N, scenario)
    crit = {k: d["pass"] for k, d in detail.items()}
    code = o["status"]
    return {
        "status": STATUS[code],
        "status_code": code,
        "success": all(crit.values()),
        "criteria": crit,
        "criteria_detail": detail,
        "scenario": scenario,
        "controller": controller,
        "weight_update_rule": cfg.adaptation.rule,
        "weight_update_rule_description": RULE_TEXT[cfg.adaptation.rule],
        **{k: v for k, v in o.items() if k != "status"},
        "wall_time_s": res["wall_time_s"],
        "compile_time_s": res["compile_time_s"],
        "real_time_factor": o["sim_time_s"] / max(res["wall_time_s"], 1e-12),
        "seed": cfg.seed,
        "vehicle_source": "X-4 Flyer (Pounds 2007 thesis via Corke RTB mdl_quadrotor.m)",
        "config": cfg.model_dump(),
    }
