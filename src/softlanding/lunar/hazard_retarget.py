"""Hazard-aware re-targeting (issue 14): at the decision time, land on the cheapest safe site.

With ``retarget.policy = "min_fuel_safe"`` the closed loop decides its new site itself. At the
first guidance cycle ``t_j >= retarget.time_s`` it takes the navigated state (what the guidance
sees, :func:`softlanding.lunar.closed_loop.decision_state`) and

1. lists the candidate sites: the ``divert`` grid (centre ``divert.center_m``, default the
   current target ``target.site_m``; ``divert.half_width_m``, ``divert.spacing_m``) or
   ``divert.sites_m``;
2. keeps those on a safe cell of the hazard map (:mod:`softlanding.lunar.hazard`, shifted by
   ``retarget.hazard_offset_m``);
3. solves the divert map over them (:func:`softlanding.lunar.divert.site_solver`): the landing
   from the decision state at ``t_j`` to each site in the time left ``T_f - t_j`` (the closed
   loop's fixed cut-off time), on ``guidance.closed_loop_steps`` uniform intervals, with the
   closed loop's own limits: the constrained guidance's planning thrust
   ``T_max (1 - margin t_go / T_f)`` (:class:`~softlanding.lunar.descent_loop.DescentGuidance`),
   or for the report's energy guidance the engine's ``vehicle.max_thrust_N`` as a check;
4. re-targets to the feasible safe site of least propellant. When there is none ("no safe
   reachable site"), the current target is kept and the outcome says so
   (``status = "no_safe_reachable_site"``).

The flight is then the ordinary re-targeting closed loop with that site and decision time; its
part before the decision is the same flight, bit for bit, as the one the decision state was
taken from (the same truth, the same noise keys).

:func:`choose_site` is the decision for one flight (NumPy tables, for the CLI run folder);
:func:`make_safe_choice` the same decision as a traceable function of the decision state and
the map offset (Monte Carlo campaigns disperse the offset and the decision time).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.lunar.closed_loop import ClosedLoopSettings
from softlanding.lunar.config import (
    LunarConfig,
    candidate_sites,
    constrained_guidance,
    divert_spec,
)
from softlanding.lunar.divert import DivertMap, DivertSpec, divert_map, site_solver
from softlanding.lunar.hazard import HazardMap, load_hazard_map
from softlanding.lunar.model import make_params

__all__ = [
    "RetargetDecision",
    "choose_site",
    "decision_spec",
    "hazard_of",
    "make_safe_choice",
]

#: Status of a decision: a safe reachable site was chosen, or none exists (target kept).
RETARGETED, NO_SAFE_SITE = "retargeted", "no_safe_reachable_site"


def hazard_of(cfg: LunarConfig) -> HazardMap:
    """The configured hazard map (``retarget.hazard_map`` and its extent, threshold and
    offset); :class:`~softlanding.core.errors.InputError` naming the key when unreadable."""
    r = cfg.retarget
    if r.hazard_map is None or r.hazard_extent_m is None:
        raise ValueError("the configuration has no hazard map")
    return load_hazard_map(r.hazard_map, r.hazard_extent_m, r.safe_threshold, r.hazard_offset_m)


def decision_spec(
    cfg: LunarConfig, settings: ClosedLoopSettings, x_nav: Any, t_j: float
) -> DivertSpec:
    """The divert problem of a decision at ``t_j`` [s] from the navigated state ``x_nav`` (7,):
    the closed loop's guidance and limits (module docstring, step 3)."""
    v = cfg.vehicle
    Tf = float(settings.flight_time_s)
    tgo = Tf - float(t_j)
    constrained = constrained_guidance(cfg)
    if constrained:
        tmax = float(settings.descent.planning_max_thrust_N(tgo, Tf))
    else:
        tmax = float(v.max_thrust_N)
    params = make_params(settings.isp_s, settings.gravity)
    return divert_spec(cfg, x_nav, t_j, tgo, settings.steps, tmax, params, constrained)


@dataclass(frozen=True)
class RetargetDecision:
    """Outcome of :func:`choose_site`.

    ``status``: :data:`RETARGETED` or :data:`NO_SAFE_SITE`; ``site_m`` the chosen site (None
    when none); ``time_s`` the decision cycle's time [s]; ``table`` the map over every
    candidate (a ``safe`` column; unsafe candidates are not solved: status ``"unsafe"``);
    ``map`` the solved :class:`~softlanding.lunar.divert.DivertMap` of the safe ones (None when
    no candidate is safe; a safe candidate the lander is already below is ``infeasible``,
    unsolved); ``wall_s`` the decision's time (the map's compilation included)."""

    status: str
    site_m: tuple[float, float, float] | None
    time_s: float
    state: tuple[float, ...]
    table: Any
    map: DivertMap | None
    safe_count: int
    reachable_safe_count: int
    wall_s: float = 0.0

    def summary(self) -> dict[str, Any]:
        """The ``retarget`` block of ``summary.json``."""
        fuel = None
        if self.site_m is not None:
            k = int(np.argmin(np.where(self.table["feasible"], self.table["fuel_kg"], np.inf)))
            fuel = float(self.table["fuel_kg"].iat[k])
        return {
            "policy": "min_fuel_safe",
            "status": self.status,
            "decision_time_s": self.time_s,
            "site_m": None if self.site_m is None else list(self.site_m),
            "planned_fuel_kg": fuel,
            "candidates": int(len(self.table)),
            "safe_candidates": self.safe_count,
            "reachable_safe_candidates": self.reachable_safe_count,
            "decision_state": list(self.state),
            "decision_wall_s": self.wall_s,
            "map_compile_s": None if self.map is None else self.map.compile_s,
            "map_solve_s": None if self.map is None else self.map.solve_s,
        }


def choose_site(
    cfg: LunarConfig,
    settings: ClosedLoopSettings,
    x_nav: Any,
    t_j: float,
    hazard: HazardMap,
    chunk_size: int = 256,
) -> RetargetDecision:
    """The decision of one flight (module docstring) from the navigated state at ``t_j``."""
    import time

    import pandas as pd

    from softlanding.lunar.divert import STATUS_NAMES

    t_start = time.perf_counter()
    cands = candidate_sites(cfg)
    safe = hazard.is_safe(cands[:, 0], cands[:, 1])
    spec = decision_spec(cfg, settings, x_nav, t_j)
    table = pd.DataFrame(
        {
            "x_m": cands[:, 0],
            "y_m": cands[:, 1],
            "z_m": cands[:, 2],
            "status": "unsafe",
            "status_code": np.int32(STATUS_NAMES.index("unsafe")),
            "feasible": False,
            "fuel_kg": np.nan,
            "flight_time_s": np.nan,
            "peak_thrust_N": np.nan,
            "iterations": np.int32(0),
            "dual_iterations": np.int32(0),
        }
    )
    # a safe site the lander is already below (plus the cut-off height) cannot be reached
    below = cands[:, 2] + spec.cutoff_altitude_m > spec.x0[2]
    table.loc[safe & below, "status"] = "infeasible"
    table.loc[safe & below, "status_code"] = np.int32(STATUS_NAMES.index("infeasible"))
    solve = safe & ~below
    m = None
    if solve.any():
        m = divert_map(spec, cands[solve], chunk_size=chunk_size)
        for col in m.table.columns:
            table.loc[solve, col] = m.table[col].to_numpy()
    table["feasible"] = table["feasible"].astype(bool)
    table["safe"] = safe
    ok = table["feasible"].to_numpy()
    site = None
    if ok.any():
        k = int(np.argmin(np.where(ok, table["fuel_kg"].to_numpy(dtype=float), np.inf)))
        site = tuple(float(a) for a in cands[k])
    return RetargetDecision(
        status=RETARGETED if site is not None else NO_SAFE_SITE,
        site_m=site,
        time_s=float(t_j),
        state=tuple(float(a) for a in np.asarray(x_nav)),
        table=table,
        map=m,
        safe_count=int(safe.sum()),
        reachable_safe_count=int(ok.sum()),
        wall_s=time.perf_counter() - t_start,
    )


def make_safe_choice(cfg: LunarConfig, settings: ClosedLoopSettings, hazard: HazardMap):
    """Traceable decision ``choose(x_nav (7,), t_j, offset (2,)) -> (found, site (3,), fuel)``:
    every candidate solved (static shapes: the dispersed offset moves the safe set), then the
    feasible site of least propellant among those safe under ``offset`` [m]."""
    cands = candidate_sites(cfg)
    x_any = np.array([*cfg.initial.position_m, *cfg.initial.velocity_mps, cfg.vehicle.mass_kg])
    base = decision_spec(cfg, settings, x_any, 0.0)
    solve = site_solver(base)
    Tf = float(settings.flight_time_s)
    c = jnp.asarray(cands)

    def choose(x_nav: jax.Array, t_j: jax.Array, offset: jax.Array):
        tgo = Tf - t_j
        if base.constrained:
            tmax = settings.descent.planning_max_thrust_N(tgo, Tf)
        else:
            tmax = jnp.float64(base.thrust_max_N)
        rows = jax.lax.map(lambda s: solve(s, x_nav, t_j, tgo, tmax), c)
        safe = hazard.is_safe_jax(c[:, 0], c[:, 1], offset)
        ok = safe & (rows["code"] == 0)
        fuel = jnp.where(ok, rows["fuel_kg"], jnp.inf)
        k = jnp.argmin(fuel)
        return jnp.any(ok), c[k], fuel[k]

    return choose


def with_site(cfg: LunarConfig, decision: RetargetDecision) -> LunarConfig:
    """``cfg`` as a fixed re-targeting to the decision's site (for the run's figures); the
    configuration written to the run folder stays the user's."""
    if decision.site_m is None:
        return cfg
    rt = cfg.retarget.model_copy(update={"site_m": list(decision.site_m)})
    return cfg.model_copy(update={"retarget": rt})
