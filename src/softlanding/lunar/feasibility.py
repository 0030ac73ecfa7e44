"""Can a lunar plan be flown? Thrust, propellant and altitude checks of a solved plan, and the
feasible flight-time search that turns an infeasible request into an actionable message
(library layer of ``softlanding lunar``)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from softlanding.core.errors import InputError
from softlanding.lunar.config import LunarConfig
from softlanding.lunar.guidance import feasible_flight_times, guidance_call, plan_demands

__all__ = ["check_feasible", "flight_time_search", "infeasibility"]


def infeasibility(cfg: LunarConfig, peak_thrust: float, fuel: float, min_dz: float) -> str | None:
    """Why a plan (peak thrust N, propellant kg, lowest height above the site plane m) cannot
    be flown (the part of the message after the flight time), or None."""
    v = cfg.vehicle
    if not np.isfinite(peak_thrust) or peak_thrust > v.max_thrust_N:
        return (
            f"the optimal trajectory needs {peak_thrust:.1f} N > vehicle.max_thrust_N = "
            f"{v.max_thrust_N:g} N"
        )
    available = v.mass_kg - v.dry_mass_kg
    if not np.isfinite(fuel) or fuel > available:
        return (
            f"needs {fuel:.2f} kg of propellant > {available:.2f} kg available "
            "(vehicle.mass_kg - vehicle.dry_mass_kg)"
        )
    if not np.isfinite(min_dz) or min_dz < -1e-6:
        return f"the path passes {-min_dz:.2f} m below the landing-site plane"
    return None


def check_feasible(
    cfg: LunarConfig,
    peak_thrust: float,
    fuel: float,
    min_dz: float,
    field: str = "target.site_m",
    flight_times: Callable[[], tuple[float, float] | None] | None = None,
) -> None:
    """Raise an InputError naming ``field`` when the plan cannot be flown; with
    ``flight_times``, the message gives the feasible flight times nearest to the requested one
    (or says that none was found)."""
    why = infeasibility(cfg, peak_thrust, fuel, min_dz)
    if why is None:
        return
    ft = cfg.guidance.flight_time_s
    hint = "change the flight time or the site"
    if flight_times is not None:
        span = flight_times()
        if span is None:
            hint = (
                "no flight time in [1, 3600] s is feasible for this start, site and vehicle; "
                "change the site, the initial state or the vehicle"
            )
        else:
            lo, hi = span
            # the ends are feasible flight times; print them rounded inwards
            lo_txt, hi_txt = math.ceil(lo * 10) / 10, math.floor(hi * 10) / 10
            if lo_txt > hi_txt:
                lo_txt = hi_txt = round(lo, 3)
            side = "longer" if ft < lo else "shorter"
            hint = (
                f"feasible flight times: {lo_txt:g} to {hi_txt:g} s; set a {side} "
                "guidance.flight_time_s, or change the site"
            )
    raise InputError(
        field, f"cannot be reached in guidance.flight_time_s = {ft:g} s: {why} ({hint})"
    )


def flight_time_search(
    cfg: LunarConfig, x0: np.ndarray, params: Any
) -> Callable[[], tuple[float, float] | None]:
    """The feasible flight-time search of an infeasible open-loop plan (open-loop solves
    with the compiled solve of the run: about 60 solves of a few ms each)."""
    g, tg = cfg.guidance, cfg.target

    def feasible(tf: float) -> bool:
        fn, args = guidance_call(
            x0, tg.site_m, tg.cutoff_altitude_m, tf, g.steps, params, g.vertical_touchdown,
            g.vertical_weight, g.vertical_time_s, g.max_iterations, g.position_tol_m,
            g.velocity_tol_mps,
        )  # fmt: skip
        res = fn(*args)
        if not res.converged:
            return False
        # the solver's own rollout (one RK4 step per interval): no re-simulation per probe;
        # the run's own check re-simulates, and the printed ends are rounded inwards
        return infeasibility(cfg, *plan_demands(res.x, res.u, tg.site_m[2])) is None

    low = 1.0
    if g.closed_loop or cfg.retarget.enabled:
        low = max(low, g.hold_time_s + 1.0 / g.rate_hz)
    return lambda: feasible_flight_times(feasible, g.flight_time_s, low_s=low)
