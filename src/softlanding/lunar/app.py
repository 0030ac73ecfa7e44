"""``softlanding lunar``: the run that writes a run folder.

The configuration schema, :class:`~softlanding.lunar.config.LunarConfig`, and its checks live
in :mod:`softlanding.lunar.config`. :func:`run_lunar` validates, solves, re-simulates, checks
feasibility and only then writes ``summary.json``, ``trajectory.csv`` and ``figures/``
atomically. Any bad input raises :class:`~softlanding.core.errors.InputError`.

The app parses, calls, writes and prints; what it calls is library code: the timed solve
(:mod:`softlanding.lunar.runs`), the feasibility checks and the feasible flight-time search
(:mod:`softlanding.lunar.feasibility`), guidance (:mod:`softlanding.lunar.guidance`,
:mod:`softlanding.lunar.descent`) and the closed loop (:mod:`softlanding.lunar.closed_loop`).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.io.run_folder import (
    RunFolder,
    RunLock,
    check_out_dir,
    is_run_folder,
    write_json,
)
from softlanding.io.verdict import verdict_line
from softlanding.lunar.closed_loop import (
    LandingStatus,
    decision_cycle,
    decision_state,
    make_closed_loop,
    nominal_dispersion,
)
from softlanding.lunar.config import (
    LunarConfig,
    check_closed_loop,
    check_config,
    closed_loop_flight_time,
    closed_loop_reference,
    closed_loop_settings,
    constrained_guidance,
    guidance_limits,
    landing_criteria,
)
from softlanding.lunar.descent import infeasible_input_error, solve_descent
from softlanding.lunar.feasibility import check_feasible, flight_time_search
from softlanding.lunar.guidance import (
    resimulate,
)
from softlanding.lunar.guidance import target_output as _target_output
from softlanding.lunar.hazard_retarget import choose_site, hazard_of
from softlanding.lunar.model import free_fall, gravity, make_params, tilt_deg
from softlanding.lunar.runs import timed_solves
from softlanding.lunar.trajectory import LandingTrajectory, with_free_fall

__all__ = ["LunarConfig", "check_config", "closed_loop_settings", "run_lunar"]


# ----------------------------------------------------------------------------- the run


def run_lunar(cfg: LunarConfig, out: Path | str, echo: Callable[[str], Any] = print) -> dict:
    """Solve the configured landing and write the run folder ``out``.

    Returns the summary dict (also written to ``out/summary.json``). ``summary["converged"]``
    is False when any G-MPSP solve did not converge; then no trajectory or figures are
    written (an unconverged answer is not a solution). ``summary["success"]`` says whether
    the landing met ``cfg.criteria`` (``criteria`` and ``criteria_detail`` say which, see
    :func:`~softlanding.lunar.config.landing_criteria`); an unconverged run never succeeds.

    Progress lines go to ``echo``; the lines that report a result (the solve converged, the
    closed loop flew) are only printed once the run has passed its feasibility checks, so a
    run that then fails as bad input prints no success before its error.

    Raises
    ------
    InputError
        Bad or infeasible input, or ``out`` is not a place for a run folder
        (:func:`~softlanding.io.run_folder.check_out_dir`); nothing is written.
    """
    check_config(cfg)
    check_out_dir(out)
    with RunLock(out, echo=echo):  # one run at a time in ``out``
        return _run_locked(cfg, out, echo)


def _run_locked(cfg: LunarConfig, out: Path | str, echo: Callable[[str], Any]) -> dict:
    g, veh, tg = cfg.guidance, cfg.vehicle, cfg.target
    params = make_params(veh.isp_s, g.gravity, cfg.body.name, cfg.body.surface_gravity_mps2)
    if constrained_guidance(cfg):
        if g.closed_loop or cfg.retarget.enabled:
            return _run_constrained_closed(cfg, out, params, echo)
        return _run_constrained(cfg, out, params, echo)
    x0 = np.array([*cfg.initial.position_m, *cfg.initial.velocity_mps, veh.mass_kg])
    closed = g.closed_loop or cfg.retarget.enabled

    echo(
        f"G-MPSP lunar guidance: N={g.steps}, flight time {g.flight_time_s:g} s, "
        f"{g.gravity} gravity, vertical touchdown {'on' if g.vertical_touchdown else 'off'}"
    )
    res, solve_t, compile_t = timed_solves(cfg, x0, params, g.timing_repeats)
    lines: list[str] = []  # result lines, printed once the run is known to be feasible
    status = res.status_name
    converged = res.converged
    hist_err = np.asarray(res.history_error)
    n_hist = int(res.iterations) + 1
    summary: dict[str, Any] = {
        "status": status,
        "converged": converged,
        "iterations": int(res.iterations),
        "solve_time_s": solve_t,
        "compile_time_s": compile_t,
        "flight_time_s": g.flight_time_s,
        "steps": g.steps,
        "gravity": g.gravity,
        "vertical_touchdown": g.vertical_touchdown,
        "objective": "energy",
        "min_thrust_N": veh.min_thrust_N,
        "body": cfg.body.name,
        "history": {
            "terminal_position_error_m": np.linalg.norm(hist_err[:n_hist, :3], axis=1),
            "terminal_velocity_error_mps": np.linalg.norm(hist_err[:n_hist, 3:], axis=1),
            "cost": np.asarray(res.history_cost)[:n_hist],
        },
    }
    lines.append(
        f"  open-loop solve: {status} after {int(res.iterations)} iterations "
        f"(solve {solve_t * 1e3:.2f} ms, compile {compile_t:.2f} s)"
    )
    if not converged:
        summary.update(_null_solution(cfg))
        _write(out, cfg, summary, None, echo)
        _flush(echo, lines)
        echo("  not converged: no solution written (see summary.json)")
        echo(verdict_line(False, summary["criteria_detail"]))
        return summary

    target = np.asarray(_target_output(tg.site_m, tg.cutoff_altitude_m))
    t_grid = np.asarray(res.t)
    u = np.asarray(res.u)
    xf = np.asarray(resimulate(t_grid, x0, u, params, g.resim_substeps))
    m_nodes = xf[:, 6]
    thrust = u * m_nodes[:-1, None]
    thrust_nodes = np.concatenate([thrust, thrust[-1:]])
    phase = np.array(["powered"] * g.steps + ["cutoff"], dtype=object)
    events: tuple[tuple[float, str], ...] = ()
    sites: tuple[tuple[str, np.ndarray], ...] = (("site", np.asarray(tg.site_m)),)
    site_force = np.asarray(tg.site_m, dtype=float)
    ol_peak = float(np.max(np.linalg.norm(thrust, axis=1)))
    ol_fuel = float(veh.mass_kg - xf[-1, 6])
    check_feasible(
        cfg,
        ol_peak,
        ol_fuel,
        float(np.min(xf[:, 2] - tg.site_m[2])),
        flight_times=flight_time_search(cfg, x0, params),
    )

    if closed:
        settings = closed_loop_settings(cfg)
        outc, tr, summary["closed_loop"], decision = _fly_closed_loop(cfg, settings)
        xs = np.asarray(tr.x)
        site_force = np.asarray(outc.site_m)
        target = np.asarray(_target_output(site_force, tg.cutoff_altitude_m))
        n_solves = summary["closed_loop"]["solves"]
        if not _closed_loop_ok(outc):
            return _closed_loop_failed(cfg, out, summary, outc, lines, echo)
        t_nodes = np.asarray(tr.t)
        r_nodes, v_nodes, m_nodes = xs[:, 0:3], xs[:, 3:6], xs[:, 6]
        thrust_nodes = np.asarray(tr.thrust)
        phase = np.array(["powered"] * (len(t_nodes) - 1) + ["cutoff"], dtype=object)
        peak = float(np.max(np.linalg.norm(thrust_nodes, axis=1)))
        tilt = float(outc.cutoff_tilt_deg)
        events, sites = _events_and_sites(cfg, decision)
        lines.append(
            f"  closed loop: {n_solves} solves at {g.rate_hz:g} Hz, "
            f"{int(outc.iterations_total)} iterations, all converged"
        )
    else:
        t_nodes, r_nodes, v_nodes = t_grid, xf[:, 0:3], xf[:, 3:6]
        peak = ol_peak
        tilt = float(tilt_deg(u[-1]))
        decision = None

    xN = np.concatenate([r_nodes[-1], v_nodes[-1]])
    err = xN - target
    fuel = float(veh.mass_kg - m_nodes[-1])
    field = "retarget.site_m" if cfg.retarget.enabled else "target.site_m"
    if cfg.retarget.hazard_aware:  # the site was chosen, not given
        field = "retarget.policy"
    check_feasible(cfg, peak, fuel, float(np.min(r_nodes[:, 2] - site_force[2])), field)
    t_fall, r_td, v_td = (np.asarray(a) for a in free_fall(xN[:3], xN[3:], site_force[2], params))
    traj = LandingTrajectory(
        t=np.asarray(t_nodes),
        r=np.asarray(r_nodes),
        v=np.asarray(v_nodes),
        m=np.asarray(m_nodes),
        thrust=np.asarray(thrust_nodes),
        phase=phase,
        events=events,
        sites=sites,
    )
    traj = with_free_fall(traj, float(t_fall), np.asarray(gravity(jnp.asarray(xN[:3]), params)))
    miss = float(np.linalg.norm(r_td[:2] - site_force[:2]))
    margin = float(m_nodes[-1] - veh.dry_mass_kg)
    criteria, detail = landing_criteria(cfg, True, v_td, miss, margin)
    summary.update(
        {
            "fuel_used_kg": fuel,
            "final_mass_kg": float(m_nodes[-1]),
            "touchdown_time_s": g.flight_time_s + float(t_fall),
            "terminal_position_error_m": float(np.linalg.norm(err[:3])),
            "terminal_velocity_error_mps": float(np.linalg.norm(err[3:])),
            "terminal_position_error_vector_m": err[:3],
            "terminal_velocity_error_vector_mps": err[3:],
            "cutoff_thrust_tilt_deg": tilt,
            "touchdown_speed_mps": float(np.linalg.norm(v_td)),
            "touchdown_velocity_mps": v_td,
            "touchdown_position_m": r_td,
            "touchdown_position_error_m": miss,
            "touchdown_vertical_speed_mps": float(-v_td[2]),
            "touchdown_horizontal_speed_mps": float(np.linalg.norm(v_td[:2])),
            "propellant_margin_kg": margin,
            "peak_thrust_N": peak,
            "constraint_violation": {
                "max_thrust_N": max(peak - veh.max_thrust_N, 0.0),
                "propellant_kg": max(fuel - (veh.mass_kg - veh.dry_mass_kg), 0.0),
                "altitude_m": max(-float(np.min(r_nodes[:, 2] - site_force[2])), 0.0),
            },
            "cost": float(res.cost),
            "site_m": site_force,
            "resim_substeps": g.resim_substeps,
            "success": all(criteria.values()),
            "criteria": criteria,
            "criteria_detail": detail,
        }
    )
    _write(out, cfg, summary, traj, echo, decision)
    _flush(echo, lines)
    echo(
        f"  fuel {fuel:.3f} kg, terminal error {summary['terminal_position_error_m']:.2e} m / "
        f"{summary['terminal_velocity_error_mps']:.2e} m/s, cut-off tilt {tilt:.3f} deg, "
        f"touchdown {summary['touchdown_speed_mps']:.2f} m/s, peak thrust {peak:.0f} N"
    )
    echo(verdict_line(summary["success"], detail))
    echo(f"  wrote {Path(out).resolve()}")
    return summary


def _run_constrained(cfg: LunarConfig, out: Path | str, params: Any, echo) -> dict:
    """Open-loop constrained guidance (issue 13): fuel or energy, thrust bounds, pointing,
    path limits, fixed or free flight time; writes the run folder like :func:`run_lunar`."""
    g, veh, tg = cfg.guidance, cfg.vehicle, cfg.target
    x0 = np.array([*cfg.initial.position_m, *cfg.initial.velocity_mps, veh.mass_kg])
    ft = g.flight_time_s
    echo(
        f"constrained G-MPSP guidance: N={g.steps}, objective {g.objective}, flight time "
        f"{ft if ft == 'free' else f'{ft:g} s'}, thrust [{veh.min_thrust_N:g}, "
        f"{veh.max_thrust_N:g}] N, {cfg.body.name}, {g.gravity} gravity"
    )
    kw = {
        "x0": x0,
        "site_m": tg.site_m,
        "cutoff_altitude_m": tg.cutoff_altitude_m,
        "flight_time_s": ft,
        "steps": g.steps,
        "params": params,
        "thrust_max_N": veh.max_thrust_N,
        **guidance_limits(cfg),
    }
    t0 = time.perf_counter()
    sol = solve_descent(**kw)
    first = time.perf_counter() - t0
    times = []
    for _ in range(min(g.timing_repeats, 5)):
        t0 = time.perf_counter()
        solve_descent(**kw, diagnose=False)
        times.append(time.perf_counter() - t0)
    solve_t = float(np.median(times))
    _raise_if_infeasible(sol)
    summary: dict[str, Any] = {
        "status": sol.status,
        "converged": sol.converged,
        "iterations": sol.iterations,
        "solve_time_s": solve_t,
        "compile_time_s": max(first - solve_t, 0.0),
        "objective": g.objective,
        "flight_time_s": sol.flight_time_s,
        "flight_time_mode": "free" if ft == "free" else "fixed",
        "flight_time_window_s": sol.window_s,
        "min_thrust_N": veh.min_thrust_N,
        "max_thrust_N": veh.max_thrust_N,
        "body": cfg.body.name,
        "steps": g.steps,
        "gravity": g.gravity,
        "vertical_touchdown": False,
        "constraint_violation": sol.constraint_violation,
    }
    echo(
        f"  solve: {sol.status} after {sol.iterations} iterations (solve {solve_t * 1e3:.2f} ms, "
        f"compile {summary['compile_time_s']:.2f} s)"
    )
    if not sol.converged:
        summary.update(_null_solution(cfg))
        summary["message"] = sol.message
        _write(out, cfg, summary, None, echo)
        echo(f"  not converged: {sol.message}; no solution written (see summary.json)")
        echo(verdict_line(False, summary["criteria_detail"]))
        return summary
    xf = np.asarray(resimulate(sol.t, x0, sol.accel_mps2, params, g.resim_substeps))
    thrust = sol.accel_mps2 * xf[:-1, 6:7]
    thrust_nodes = np.concatenate([thrust, thrust[-1:]])
    target = np.asarray(_target_output(tg.site_m, tg.cutoff_altitude_m))
    xN = xf[-1, :6]
    err = xN - target
    fuel = float(veh.mass_kg - xf[-1, 6])
    site = np.asarray(tg.site_m, dtype=float)
    t_fall, r_td, v_td = (np.asarray(a) for a in free_fall(xN[:3], xN[3:], site[2], params))
    traj = LandingTrajectory(
        t=np.asarray(sol.t),
        r=xf[:, 0:3],
        v=xf[:, 3:6],
        m=xf[:, 6],
        thrust=thrust_nodes,
        phase=np.array(["powered"] * g.steps + ["cutoff"], dtype=object),
        sites=(("site", site),),
        thrust_bounds_N=(veh.min_thrust_N, veh.max_thrust_N),
        glide_slope_deg=g.glide_slope_deg,
    )
    traj = with_free_fall(traj, float(t_fall), np.asarray(gravity(jnp.asarray(xN[:3]), params)))
    peak = float(np.max(np.linalg.norm(thrust, axis=1)))
    miss = float(np.linalg.norm(r_td[:2] - site[:2]))
    margin = float(xf[-1, 6] - veh.dry_mass_kg)
    criteria, detail = landing_criteria(cfg, True, v_td, miss, margin)
    summary.update(
        {
            "fuel_used_kg": fuel,
            "final_mass_kg": float(xf[-1, 6]),
            "touchdown_time_s": sol.flight_time_s + float(t_fall),
            "terminal_position_error_m": float(np.linalg.norm(err[:3])),
            "terminal_velocity_error_mps": float(np.linalg.norm(err[3:])),
            "terminal_position_error_vector_m": err[:3],
            "terminal_velocity_error_vector_mps": err[3:],
            "cutoff_thrust_tilt_deg": float(tilt_deg(sol.accel_mps2[-1])),
            "touchdown_speed_mps": float(np.linalg.norm(v_td)),
            "touchdown_velocity_mps": v_td,
            "touchdown_position_m": r_td,
            "touchdown_position_error_m": miss,
            "touchdown_vertical_speed_mps": float(-v_td[2]),
            "touchdown_horizontal_speed_mps": float(np.linalg.norm(v_td[:2])),
            "propellant_margin_kg": margin,
            "peak_thrust_N": peak,
            "cost": sol.cost,
            "site_m": site,
            "resim_substeps": g.resim_substeps,
            "success": all(criteria.values()),
            "criteria": criteria,
            "criteria_detail": detail,
        }
    )
    _write(out, cfg, summary, traj, echo)
    echo(
        f"  fuel {fuel:.3f} kg at t_f = {sol.flight_time_s:.2f} s, terminal error "
        f"{summary['terminal_position_error_m']:.2e} m / "
        f"{summary['terminal_velocity_error_mps']:.2e} m/s, peak thrust {peak:.0f} N"
    )
    echo(verdict_line(summary["success"], detail))
    echo(f"  wrote {Path(out).resolve()}")
    return summary


def _fly_closed_loop(cfg: LunarConfig, settings: Any) -> tuple[Any, Any, dict[str, Any]]:
    """Fly the configured landing (nominal truth, re-targeting if enabled) in the closed loop
    of ``settings``, twice (compilation, then a timed run); returns the outcomes, the trace and
    the ``closed_loop`` block of ``summary.json``."""
    g, veh, tg = cfg.guidance, cfg.vehicle, cfg.target
    disp = nominal_dispersion(
        position_m=cfg.initial.position_m,
        velocity_mps=cfg.initial.velocity_mps,
        mass_kg=veh.mass_kg,
        isp_s=veh.isp_s,
        site_m=tg.site_m,
        retarget_time_s=cfg.retarget.time_s if cfg.retarget.enabled else math.inf,
        retarget_site_m=cfg.retarget.site_m if cfg.retarget.site_m is not None else tg.site_m,
    )
    fly = make_closed_loop(settings, trace=True)
    decision = None
    if cfg.retarget.hazard_aware:  # the flight up to the decision, then the decision itself
        disp, decision = _hazard_decision(cfg, settings, disp, fly)
    t0 = time.perf_counter()  # (with a decision, the flight function is compiled already)
    outc, tr = jax.block_until_ready(fly(disp, None))
    cl_wall = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(fly(disp, None))
    cl_run = time.perf_counter() - t0
    block = {
        "status": LandingStatus(int(outc.status)).name.lower(),
        "all_converged": bool(outc.all_converged),
        "solves": int(np.asarray(tr.solve_status).size),
        "failed_solves": int(outc.n_failed_solves),
        "iterations_total": int(outc.iterations_total),
        "guidance_rate_hz": g.rate_hz,
        "steps_per_solve": settings.steps,
        "run_time_s": cl_run,
        "compile_time_s": max(cl_wall - cl_run, 0.0),
        "retargeted": bool(outc.retargeted),
    }
    if decision is not None:
        block["retargeted"] = block["retargeted"] and decision.site_m is not None
        block["retarget"] = decision.summary()
    return outc, tr, block, decision


def _hazard_decision(cfg: LunarConfig, settings: Any, disp: Any, fly: Any) -> tuple[Any, Any]:
    """``retarget.policy = "min_fuel_safe"``: fly without re-targeting to the decision cycle,
    choose the cheapest safe reachable site from the navigated state there
    (:func:`softlanding.lunar.hazard_retarget.choose_site`), and return the flight's
    dispersion re-targeted to it (unchanged, no re-targeting, when there is none)."""
    hazard = hazard_of(cfg)
    first = disp._replace(retarget_time_s=math.inf)
    _, tr0 = fly(first, None)
    j, _ = decision_cycle(settings, cfg.retarget.time_s)
    x_nav, t_j = decision_state(first, None, settings, tr0, j)
    decision = choose_site(cfg, settings, np.asarray(x_nav), float(t_j), hazard,
                           cfg.divert.chunk_size)  # fmt: skip
    if decision.site_m is None:
        return first, decision
    return disp._replace(retarget_site_m=np.asarray(decision.site_m)), decision


def _events_and_sites(cfg: LunarConfig, decision: Any) -> tuple[tuple, tuple]:
    """Re-targeting events and the sites of a closed-loop run's figures: the configured new
    site, or the one the hazard-aware decision chose (none when it chose none)."""
    tg = cfg.target
    new = cfg.retarget.site_m if decision is None else decision.site_m
    if not cfg.retarget.enabled or new is None:
        return (), (("site", np.asarray(tg.site_m)),)
    t = float(cfg.retarget.time_s) if decision is None else decision.time_s  # the cycle's
    return (
        ((t, "re-targeting"),),
        (("initial site", np.asarray(tg.site_m)), ("new site", np.asarray(new))),
    )


def _closed_loop_ok(outc: Any) -> bool:
    """Every solve converged and the lander landed."""
    return bool(outc.all_converged) and int(outc.status) == LandingStatus.LANDED


def _closed_loop_failed(cfg, out, summary: dict, outc: Any, lines, echo) -> dict:
    """Write the summary of a failed closed loop (no solution) and say so."""
    summary["status"] = "closed_loop_" + LandingStatus(int(outc.status)).name.lower()
    summary["converged"] = False
    summary.update(_null_solution(cfg))
    _write(out, cfg, summary, None, echo)
    _flush(echo, lines)
    echo(f"  closed loop failed: {summary['status']} (see summary.json)")
    echo(verdict_line(False, summary["criteria_detail"]))
    return summary


def _raise_if_infeasible(sol: Any) -> None:
    """An infeasible constrained solve is bad input: one line naming the binding field."""
    if sol.status == "infeasible":
        raise infeasible_input_error(sol)


def _flown_violation(cfg: LunarConfig, r, v, thrust, m, site) -> dict[str, float]:
    """Largest violation of each active limit by the flown (truth) powered phase: thrust
    range while lit (samples before the last, whose row repeats), pointing from +z [deg],
    altitude, glide slope [m below the cone] and speed [m/s] at every sample, propellant [kg]."""
    g, veh = cfg.guidance, cfg.vehicle
    nT = np.linalg.norm(thrust[:-1], axis=1)
    lit = m[:-1] > veh.dry_mass_kg
    nT_lit = nT[lit] if np.any(lit) else np.zeros(1)
    rel = r - site
    h = rel[:, 2]
    viol = {
        "min_thrust_N": float(np.max(np.maximum(veh.min_thrust_N - nT_lit, 0.0))),
        "max_thrust_N": float(np.max(np.maximum(nT_lit - veh.max_thrust_N, 0.0))),
        "propellant_kg": max(float(veh.dry_mass_kg - np.min(m)), 0.0),
        "altitude_m": float(np.max(np.maximum(-h, 0.0))),
    }
    if g.pointing_limit_deg is not None:
        cosang = np.clip(thrust[:-1, 2] / np.where(nT > 0, nT, 1.0), -1.0, 1.0)
        ang = np.where(nT > 0, np.degrees(np.arccos(cosang)), 0.0)
        viol["pointing_deg"] = float(np.max(np.maximum(ang - g.pointing_limit_deg, 0.0)))
    if g.glide_slope_deg is not None:
        cone = np.tan(np.radians(g.glide_slope_deg)) * np.linalg.norm(rel[:, :2], axis=1)
        viol["glide_slope_m"] = float(np.max(np.maximum(cone - h, 0.0)))
    if g.max_speed_mps is not None:
        speed = np.linalg.norm(v, axis=1)
        viol["speed_mps"] = float(np.max(np.maximum(speed - g.max_speed_mps, 0.0)))
    return viol


def _run_constrained_closed(cfg: LunarConfig, out: Path | str, params: Any, echo) -> dict:
    """Closed loop on the constrained guidance (issue 13): the reference solve (the free
    flight time's choice), then the closed loop at the guidance rate on the truth model."""
    g, veh, tg = cfg.guidance, cfg.vehicle, cfg.target
    ft = g.flight_time_s
    echo(
        f"constrained G-MPSP closed loop: objective {g.objective}, flight time "
        f"{ft if ft == 'free' else f'{ft:g} s'}, thrust [{veh.min_thrust_N:g}, "
        f"{veh.max_thrust_N:g}] N (margin {g.thrust_margin:g}), {g.rate_hz:g} Hz, "
        f"N={g.closed_loop_steps}, {g.gravity} gravity"
    )
    t0 = time.perf_counter()
    ref = closed_loop_reference(cfg, params)
    ref_t = time.perf_counter() - t0
    _raise_if_infeasible(ref)
    lines = [
        f"  reference solve: {ref.status} after {ref.iterations} iterations, "
        f"t_f = {ref.flight_time_s:.3f} s ({ref_t:.2f} s with compilation)"
    ]
    summary: dict[str, Any] = {
        "status": ref.status,
        "converged": ref.converged,
        "iterations": ref.iterations,
        "objective": g.objective,
        "flight_time_mode": "free" if ft == "free" else "fixed",
        "flight_time_window_s": ref.window_s,
        "reference_flight_time_s": ref.flight_time_s,
        "reference_fuel_kg": ref.fuel_kg if ref.converged else None,
        "min_thrust_N": veh.min_thrust_N,
        "max_thrust_N": veh.max_thrust_N,
        "thrust_margin": g.thrust_margin,
        "body": cfg.body.name,
        "steps": g.closed_loop_steps,
        "gravity": g.gravity,
        "vertical_touchdown": False,
    }
    if not ref.converged:
        summary["flight_time_s"] = ref.flight_time_s
        summary.update(_null_solution(cfg))
        summary["message"] = ref.message
        _write(out, cfg, summary, None, echo)
        _flush(echo, lines)
        echo(f"  not converged: {ref.message}; no solution written (see summary.json)")
        echo(verdict_line(False, summary["criteria_detail"]))
        return summary
    tf = closed_loop_flight_time(cfg, ref)
    check_closed_loop(cfg, tf)
    summary["flight_time_s"] = tf
    settings = closed_loop_settings(cfg, tf)
    outc, tr, summary["closed_loop"], decision = _fly_closed_loop(cfg, settings)
    summary["closed_loop"]["infeasible_solves"] = int(outc.n_infeasible_solves)
    n_solves = summary["closed_loop"]["solves"]
    summary["solve_time_s"] = summary["closed_loop"]["run_time_s"] / n_solves
    summary["compile_time_s"] = summary["closed_loop"]["compile_time_s"]
    if not _closed_loop_ok(outc):
        return _closed_loop_failed(cfg, out, summary, outc, lines, echo)
    xs = np.asarray(tr.x)
    site = np.asarray(outc.site_m)
    target = np.asarray(_target_output(site, tg.cutoff_altitude_m))
    t_nodes = np.asarray(tr.t)
    r_nodes, v_nodes, m_nodes = xs[:, 0:3], xs[:, 3:6], xs[:, 6]
    thrust_nodes = np.asarray(tr.thrust)
    xN = np.concatenate([r_nodes[-1], v_nodes[-1]])
    err = xN - target
    fuel = float(veh.mass_kg - m_nodes[-1])
    peak = float(np.max(np.linalg.norm(thrust_nodes, axis=1)))
    events, sites = _events_and_sites(cfg, decision)
    t_fall, r_td, v_td = (np.asarray(a) for a in free_fall(xN[:3], xN[3:], site[2], params))
    traj = LandingTrajectory(
        t=t_nodes,
        r=r_nodes,
        v=v_nodes,
        m=m_nodes,
        thrust=thrust_nodes,
        phase=np.array(["powered"] * (len(t_nodes) - 1) + ["cutoff"], dtype=object),
        events=events,
        sites=sites,
        thrust_bounds_N=(veh.min_thrust_N, veh.max_thrust_N),
        glide_slope_deg=g.glide_slope_deg,
    )
    traj = with_free_fall(traj, float(t_fall), np.asarray(gravity(jnp.asarray(xN[:3]), params)))
    miss = float(np.linalg.norm(r_td[:2] - site[:2]))
    margin = float(m_nodes[-1] - veh.dry_mass_kg)
    criteria, detail = landing_criteria(cfg, True, v_td, miss, margin)
    summary.update(
        {
            "fuel_used_kg": fuel,
            "final_mass_kg": float(m_nodes[-1]),
            "touchdown_time_s": tf + float(t_fall),
            "terminal_position_error_m": float(np.linalg.norm(err[:3])),
            "terminal_velocity_error_mps": float(np.linalg.norm(err[3:])),
            "terminal_position_error_vector_m": err[:3],
            "terminal_velocity_error_vector_mps": err[3:],
            "cutoff_thrust_tilt_deg": float(outc.cutoff_tilt_deg),
            "touchdown_speed_mps": float(np.linalg.norm(v_td)),
            "touchdown_velocity_mps": v_td,
            "touchdown_position_m": r_td,
            "touchdown_position_error_m": miss,
            "touchdown_vertical_speed_mps": float(-v_td[2]),
            "touchdown_horizontal_speed_mps": float(np.linalg.norm(v_td[:2])),
            "propellant_margin_kg": margin,
            "peak_thrust_N": peak,
            "constraint_violation": _flown_violation(
                cfg, r_nodes, v_nodes, thrust_nodes, m_nodes, site
            ),
            "site_m": site,
            "success": all(criteria.values()),
            "criteria": criteria,
            "criteria_detail": detail,
        }
    )
    _write(out, cfg, summary, traj, echo, decision)
    lines.append(
        f"  closed loop: {n_solves} solves at {g.rate_hz:g} Hz, "
        f"{int(outc.iterations_total)} iterations, all converged"
    )
    _flush(echo, lines)
    echo(
        f"  fuel {fuel:.3f} kg at t_f = {tf:g} s (reference {ref.fuel_kg:.3f} kg), terminal "
        f"error {summary['terminal_position_error_m']:.2e} m / "
        f"{summary['terminal_velocity_error_mps']:.2e} m/s, peak thrust {peak:.0f} N"
    )
    echo(verdict_line(summary["success"], detail))
    echo(f"  wrote {Path(out).resolve()}")
    return summary


def _flush(echo: Callable[[str], Any], lines: list[str]) -> None:
    for line in lines:
        echo(line)
    lines.clear()


def _null_solution(cfg: LunarConfig) -> dict[str, Any]:
    """The outcome keys of a run without a solution (None), and its failed verdict."""
    criteria, detail = landing_criteria(cfg, False)
    keys = (
        "fuel_used_kg",
        "final_mass_kg",
        "touchdown_time_s",
        "terminal_position_error_m",
        "terminal_velocity_error_mps",
        "cutoff_thrust_tilt_deg",
        "touchdown_speed_mps",
        "touchdown_position_error_m",
        "touchdown_vertical_speed_mps",
        "touchdown_horizontal_speed_mps",
        "propellant_margin_kg",
        "peak_thrust_N",
    )
    return {
        **dict.fromkeys(keys),
        "success": False,
        "criteria": criteria,
        "criteria_detail": detail,
    }


def _write(
    out: Path | str,
    cfg: LunarConfig,
    summary: dict,
    traj: LandingTrajectory | None,
    echo: Callable[[str], Any],
    decision: Any = None,
) -> None:
    from softlanding.plots.lunar import FIGURES

    figs = {}
    if traj is not None:
        figs = {name: fn(traj) for name, fn in FIGURES.items()}
    if decision is not None:  # the hazard-aware re-targeting's map (issue 14)
        from softlanding.plots.divert import divert_map_figure

        dec = decision.summary()
        figs["retarget_divert_map"] = divert_map_figure(
            decision.table,
            {
                "target_site_m": list(cfg.target.site_m),
                "divert_state": {"position_m": list(decision.state[:3])},
                "divert_time_s": decision.time_s,
                "chosen_site": None
                if decision.site_m is None
                else {"x_m": decision.site_m[0], "y_m": decision.site_m[1]},
                "objective": cfg.guidance.objective,
                "title": f"Hazard-aware re-targeting at t = {decision.time_s:g} s: {dec['status']}",
            },
            hazard=decision.table["safe"].to_numpy(),
        )
    if is_run_folder(out):
        echo(f"  replacing the earlier run in {Path(out).resolve()}")
    with RunFolder(out) as tmp:  # stand-alone figures (no pyplot): nothing to close
        write_json(tmp / "summary.json", summary)
        (tmp / "config.json").write_text(json.dumps(cfg.model_dump(), indent=2) + "\n")
        if traj is not None:
            traj.to_frame().to_csv(tmp / "trajectory.csv", index=False)
        if decision is not None:
            decision.table.to_parquet(tmp / "retarget_divert_map.parquet", index=False)
        for name, fig in figs.items():
            fig.savefig(tmp / "figures" / f"{name}.png", dpi=110)
