"""``softlanding divert-map``: the divert map of a lunar configuration, as a run folder.

:func:`divert_setup` turns a :class:`~softlanding.lunar.config.LunarConfig` into the map's
problem (:class:`~softlanding.lunar.divert.DivertSpec`) and its candidate sites;
:func:`run_divert_map` solves it (:func:`softlanding.lunar.divert.divert_map`) and writes

* ``divert_map.parquet``: one row per site (:data:`softlanding.lunar.divert.COLUMNS`);
* ``summary.json``: site count, feasible fraction, min/median/max fuel, time per site,
  compile time, the divert state and the cheapest site (``report_kind = "divert_map"``);
* ``figures/divert_map.png``: the fuel heat map (:mod:`softlanding.plots.divert`);
* ``config.json``; the CLI adds the HTML report.

The divert state (docs/divert.md): ``divert.position_m`` / ``velocity_mps`` / ``mass_kg`` when
given (at time ``divert.time_s``), else the nominal descent at ``divert.time_s``: the open-loop
plan of ``softlanding lunar`` for the configuration (report energy guidance, or the constrained
guidance when the configuration asks for it), re-integrated with ``guidance.resim_substeps``
RK4 steps per interval from the initial state to ``divert.time_s`` under its zero-order-hold
thrust. The map's flight
time ``"nominal"`` is that descent's time to go, ``t_f - divert.time_s``.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.core.errors import InputError
from softlanding.io.run_folder import RunFolder, RunLock, check_out_dir, is_run_folder, write_json
from softlanding.lunar.config import (
    LunarConfig,
    candidate_sites,
    check_config,
    constrained_guidance,
    divert_spec,
    guidance_limits,
)
from softlanding.lunar.descent import infeasible_input_error, solve_descent
from softlanding.lunar.divert import DivertMap, DivertSpec, divert_map
from softlanding.lunar.guidance import resimulate, solve_guidance
from softlanding.lunar.model import make_params

__all__ = ["divert_setup", "nominal_plan", "run_divert_map", "state_on_plan"]

#: Shortest time to go a divert map accepts [s]: below it the guidance does not re-plan
#: (the closed loop holds its last plan for guidance.hold_time_s, 4 s by default).
MIN_TIME_TO_GO_S = 1.0


def _params(cfg: LunarConfig) -> Any:
    return make_params(cfg.vehicle.isp_s, cfg.guidance.gravity, cfg.body.name,
                       cfg.body.surface_gravity_mps2)  # fmt: skip


def nominal_plan(cfg: LunarConfig, x0: np.ndarray, t0: float = 0.0) -> tuple[Any, Any, float]:
    """The open-loop plan of ``softlanding lunar`` from ``x0`` (7,) at ``t0`` [s] to
    ``target.site_m``: ``(t (N+1,) [s], u (N, 3) [m/s^2], flight time [s])``. Raises
    :class:`InputError` when it has no solution."""
    g, v, tg = cfg.guidance, cfg.vehicle, cfg.target
    params = _params(cfg)
    if constrained_guidance(cfg):
        ft = g.flight_time_s if g.flight_time_s == "free" else float(g.flight_time_s) - t0
        sol = solve_descent(
            x0=x0, site_m=tg.site_m, cutoff_altitude_m=tg.cutoff_altitude_m, flight_time_s=ft,
            steps=g.steps, params=params, thrust_max_N=v.max_thrust_N, t0=t0,
            **guidance_limits(cfg),
        )  # fmt: skip
        if sol.status == "infeasible":
            raise infeasible_input_error(sol)
        if not sol.converged:
            raise InputError("guidance", f"the nominal descent did not converge ({sol.status})")
        return sol.t, sol.accel_mps2, sol.flight_time_s
    tf = float(g.flight_time_s) - t0
    res = solve_guidance(
        x0, tg.site_m, tg.cutoff_altitude_m, tf, g.steps, params,
        vertical_touchdown=g.vertical_touchdown, vertical_weight=g.vertical_weight,
        vertical_time_s=g.vertical_time_s, max_iterations=g.max_iterations,
        position_tol_m=g.position_tol_m, velocity_tol_mps=g.velocity_tol_mps, t0=t0,
    )  # fmt: skip
    if not res.converged:
        raise InputError("guidance", f"the nominal descent did not converge ({res.status_name})")
    return np.asarray(res.t), np.asarray(res.u), tf


def state_on_plan(
    t: Any, x0: Any, u: Any, params: Any, time_s: float, substeps: int = 20
) -> np.ndarray:
    """State (7,) at ``time_s`` [s] of the plan ``(t, u)`` flown from ``x0`` at ``t[0]``: the
    zero-order-hold thrust integrated with ``substeps`` RK4 steps per interval (the last,
    partial interval too)."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if not t[0] <= time_s <= t[-1]:
        raise ValueError(f"time_s must lie in [{t[0]:g}, {t[-1]:g}] s (got {time_s:g})")
    k = min(int(np.searchsorted(t, time_s, side="right")) - 1, len(u) - 1)
    xs = np.asarray(resimulate(t[: k + 1], x0, u[:k], params, substeps)) if k > 0 else None
    xk = np.asarray(x0, dtype=float) if xs is None else xs[-1]
    if time_s == t[k]:
        return xk
    part = np.asarray(resimulate(np.array([t[k], time_s]), xk, u[k : k + 1], params, substeps))
    return part[-1]


def divert_setup(cfg: LunarConfig) -> tuple[DivertSpec, np.ndarray, dict[str, Any]]:
    """The map's problem, its sites ``(K, 3)`` [m] and what the summary says of where they
    come from. Raises :class:`InputError` naming the field."""
    check_config(cfg)
    d, g, v, tg = cfg.divert, cfg.guidance, cfg.vehicle, cfg.target
    params = _params(cfg)
    t0 = float(d.time_s)
    x_init = np.array([*cfg.initial.position_m, *cfg.initial.velocity_mps, v.mass_kg])
    if d.position_m is not None:
        mass = v.mass_kg if d.mass_kg is None else d.mass_kg
        x0 = np.array([*d.position_m, *d.velocity_mps, mass])
        source = "given"
        if not mass > v.dry_mass_kg:
            raise InputError(
                "divert.mass_kg", f"must be > vehicle.dry_mass_kg ({v.dry_mass_kg:g} kg)", got=mass
            )
        if d.flight_time_s == "nominal":
            if g.flight_time_s == "free":
                tgo = nominal_plan(cfg, x0, t0)[2]
            else:
                tgo = float(g.flight_time_s) - t0
        else:
            tgo = d.flight_time_s
    else:
        t, u, tf = nominal_plan(cfg, x_init)
        if not t0 <= tf - MIN_TIME_TO_GO_S:
            raise InputError(
                "divert.time_s",
                f"must be <= the nominal flight time - {MIN_TIME_TO_GO_S:g} s "
                f"({tf - MIN_TIME_TO_GO_S:.2f} s)",
                got=t0,
            )
        x0 = state_on_plan(t, x_init, u, params, t0, g.resim_substeps)
        source = "nominal descent"
        tgo = tf - t0 if d.flight_time_s == "nominal" else d.flight_time_s
    if tgo != "free" and not tgo >= MIN_TIME_TO_GO_S:
        given = d.flight_time_s not in ("nominal", "free")
        raise InputError(
            "divert.flight_time_s" if given else "divert.time_s",
            f"must be >= {MIN_TIME_TO_GO_S:g} s"
            if given
            else f"leaves {tgo:.2f} s to go (< {MIN_TIME_TO_GO_S:g} s)",
            got=d.flight_time_s if given else t0,
        )
    if not np.all(np.isfinite(x0)):
        raise InputError("divert", "the divert state is not finite", got=x0.tolist())
    sites = candidate_sites(cfg)
    top = float(np.max(sites[:, 2])) + tg.cutoff_altitude_m
    if x0[2] < top:
        field = "divert.sites_m" if d.sites_m is not None else "divert.center_m"
        raise InputError(field, f"sites must lie at least target.cutoff_altitude_m below the "
                         f"divert state (z <= {x0[2] - tg.cutoff_altitude_m:.2f} m)")  # fmt: skip
    spec = divert_spec(cfg, x0, t0, tgo, g.steps, v.max_thrust_N, params)
    info = {"state_source": source, "initial_state": x_init.tolist()}
    return spec, sites, info


def _describe(values: np.ndarray) -> dict[str, float | None]:
    ok = values[np.isfinite(values)]
    if ok.size == 0:
        return {"min": None, "median": None, "max": None}
    return {"min": float(ok.min()), "median": float(np.median(ok)), "max": float(ok.max())}


def map_summary(cfg: LunarConfig, m: DivertMap, info: dict[str, Any]) -> dict[str, Any]:
    """``summary.json`` of a divert map."""
    t = m.table
    spec = m.spec
    counts = {str(k): int(c) for k, c in t["status"].value_counts().items()}
    best = m.cheapest()
    site = np.asarray(cfg.target.site_m, dtype=float)
    d2 = (t["x_m"] - site[0]) ** 2 + (t["y_m"] - site[1]) ** 2
    near = int(np.argmin(d2.to_numpy()))
    n = len(t)
    return {
        "report_kind": "divert_map",
        "success": bool(t["feasible"].any()),
        "sites": n,
        "feasible_sites": int(t["feasible"].sum()),
        "feasible_fraction": float(t["feasible"].mean()),
        "status_counts": counts,
        "fuel_kg": _describe(t["fuel_kg"].to_numpy()),
        "flight_time_s": _describe(t["flight_time_s"].to_numpy()),
        "time_per_site_s": m.solve_s / n,
        "solve_time_s": m.solve_s,
        "compile_time_s": m.compile_s,
        "chunks": m.chunks,
        "chunk_size": m.chunk_size,
        "batching": m.batching,
        "devices": m.devices,
        "guidance": "constrained" if spec.constrained else "energy (report)",
        "objective": spec.objective,
        "map_flight_time_s": spec.flight_time_s,
        "divert_time_s": spec.t0_s,
        "divert_state": {
            "source": info["state_source"],
            "position_m": list(spec.x0[:3]),
            "velocity_mps": list(spec.x0[3:6]),
            "mass_kg": spec.x0[6],
        },
        "target_site_m": site.tolist(),
        "target_site_cell": {
            "distance_m": float(np.sqrt(d2.iat[near])),
            "x_m": float(t["x_m"].iat[near]),
            "y_m": float(t["y_m"].iat[near]),
            "status": str(t["status"].iat[near]),
            "fuel_kg": _num(t["fuel_kg"].iat[near]),
        },
        "cheapest_site": None
        if best is None
        else {
            "x_m": float(t["x_m"].iat[best]),
            "y_m": float(t["y_m"].iat[best]),
            "z_m": float(t["z_m"].iat[best]),
            "fuel_kg": float(t["fuel_kg"].iat[best]),
            "flight_time_s": float(t["flight_time_s"].iat[best]),
        },
    }


def _num(x: Any) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


class _Bar:
    """Progress of the map on stderr (tqdm): a compiling stage, then sites done."""

    def __init__(self, total: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.bar = tqdm(total=total, unit="site", desc="divert map", disable=not enabled,
                        file=sys.stderr, dynamic_ncols=True)  # fmt: skip
        self.bar.set_postfix_str("compiling")

    def __call__(self, done: int, total: int) -> None:
        self.bar.set_postfix_str("solving" if done < total else "done", refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        self.bar.close()


def run_divert_map(
    cfg: LunarConfig,
    out: Path | str,
    echo: Callable[[str], Any] = print,
    client: Any = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Compute the configured divert map and write the run folder ``out`` (module docstring).

    Returns the summary. Raises :class:`InputError` on bad input (nothing written)."""
    check_out_dir(out)
    spec, sites, info = divert_setup(cfg)
    with RunLock(out, echo=echo):
        ft = spec.flight_time_s
        echo(
            f"divert map: {len(sites)} sites, {info['state_source']} state at t = "
            f"{spec.t0_s:g} s, {'constrained ' + spec.objective if spec.constrained else 'energy'}"
            f" guidance, flight time {ft if ft == 'free' else f'{ft:.2f} s'}"
        )
        bar = _Bar(len(sites), progress)
        try:
            m = divert_map(spec, sites, chunk_size=cfg.divert.chunk_size,
                           batching=cfg.divert.batching, client=client, progress=bar)  # fmt: skip
        finally:
            bar.close()
        summary = map_summary(cfg, m, info)
        write_map_folder(out, cfg, m, summary, echo)
        best = summary["cheapest_site"]
        echo(
            f"  {summary['feasible_sites']} of {summary['sites']} sites reachable "
            f"({100 * summary['feasible_fraction']:.1f} %), "
            f"{1e3 * summary['time_per_site_s']:.3f} ms per site "
            f"(compile {summary['compile_time_s']:.1f} s)"
        )
        if best is not None:
            echo(f"  cheapest: ({best['x_m']:g}, {best['y_m']:g}) m, {best['fuel_kg']:.3f} kg")
        echo(f"  wrote {Path(out).resolve()}")
        return summary


def write_map_folder(
    out: Path | str,
    cfg: LunarConfig,
    m: DivertMap,
    summary: dict[str, Any],
    echo: Callable[[str], Any] = print,
    hazard: Any = None,
) -> None:
    """Write the map's files into the run folder ``out`` atomically."""
    from softlanding.plots.divert import divert_map_figure

    fig = divert_map_figure(m.table, summary, hazard=hazard)
    if is_run_folder(out):
        echo(f"  replacing the earlier run in {Path(out).resolve()}")
    with RunFolder(out) as tmp:
        m.table.to_parquet(tmp / "divert_map.parquet", index=False)
        write_json(tmp / "summary.json", summary)
        (tmp / "config.json").write_text(json.dumps(cfg.model_dump(), indent=2) + "\n")
        fig.savefig(tmp / "figures" / "divert_map.png", dpi=110)
