"""Quadrotor application layer: runs and run folders (CLI backend).

``softlanding quadrotor`` calls :func:`run_quadrotor` with a
:class:`~softlanding.quadrotor.config.QuadrotorConfig` built by
:func:`softlanding.io.config.load_config`; the schema and its checks live in
:mod:`softlanding.quadrotor.config`. Everything is validated before anything is written.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax
import numpy as np

from softlanding.core.errors import InputError
from softlanding.io.run_folder import (
    RunFolder,
    RunLock,
    check_out_dir,
    is_run_folder,
    to_jsonable,
    write_json,
)
from softlanding.io.verdict import verdict_line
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
    build_from_config,
    check_config,
    criteria_detail,
    duration_warnings,
    flight_steps,
    success_criteria,
)
from softlanding.quadrotor.effects import W20_COMPARE_MPS, effects_comparison
from softlanding.quadrotor.scenarios import SCENARIOS
from softlanding.quadrotor.windsweep import SPEEDS, wind_direction, wind_limit, wind_sweep

__all__ = [
    "QuadrotorConfig",
    "build_from_config",
    "check_config",
    "flight_steps",
    "run_case",
    "run_quadrotor",
    "success_criteria",
]


#: steady wind speeds [m/s] of the ``--compare`` table (along :func:`wind_direction`)
COMPARE_WIND_MPS = (0.0, 5.0, 10.0)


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
_FLIGHT_METRICS = (
    "touchdown_position_error_m", "touchdown_vertical_speed_mps", "touchdown_tilt_deg",
    "position_rms_error_m", "attitude_rms_error_deg", "disturbance_rms_error",
    "disturbance_ekf_rms_error", "rotor_thrust_min_N", "rotor_thrust_max_N",
    "saturation_fraction", "max_abs_weight", "mean_nees", "max_tilt_deg",
    "contact_speed_mps", "bounce_height_m", "peak_leg_load_N", "slide_m", "settled",
    "tipped_over", "bounced", "slid", "touchdown_time_s",
)  # fmt: skip


def _scalarise(o: dict[str, np.ndarray]) -> dict[str, Any]:
    """Plain Python outcomes; the flight metrics of a non-finite run are NaN."""
    res: dict[str, Any] = {}
    for k, v in o.items():
        v = np.asarray(v)
        res[k] = v.tolist() if v.ndim else (int(v) if k == "status" else float(v))
    if res["status"] == NONFINITE:
        for k in _FLIGHT_METRICS:
            if k in res:
                v = res[k]
                res[k] = [math.nan] * len(v) if isinstance(v, list) else math.nan
    return res


def _fmt(value: Any, spec: str, unit: str = "") -> str:
    """``value`` formatted with ``spec`` (and ``unit``); "n/a" for None or a non-finite one."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:{spec}}" + (f" {unit}" if unit else "")


def clean_times(t: np.ndarray, rate_hz: float) -> np.ndarray:
    """Sample times ``k dt`` recomputed as ``k / rate_hz`` (one rounding: ``0.3`` prints as
    ``0.3``, not ``0.30000000000000004``); ``k`` is recovered exactly from ``t``."""
    return np.round(np.asarray(t, dtype=float) * rate_hz) / rate_hz


def _write_trajectory_csv(
    path: Path,
    h: dict[str, np.ndarray],
    rate_hz: float,
    deck_xy: tuple[float, float] = (0.0, 0.0),
) -> None:
    """``trajectory.csv``: every recorded sample of the flight, full float64 precision (with
    the deck's columns on a moving deck, centred at ``deck_xy`` [m])."""
    act = h["active"] > 0
    n = int(np.sum(act)) if np.any(act) else len(h["t"])
    cols: list[tuple[str, np.ndarray]] = [("t_s", clean_times(h["t"], rate_hz))]
    names = ["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "phi_rad", "theta_rad",
             "psi_rad", "phi_dot_radps", "theta_dot_radps", "psi_dot_radps"]  # fmt: skip
    cols += [(nm, h["x"][:, i]) for i, nm in enumerate(names)]
    for i, ax in enumerate("xyz"):
        cols.append((f"{ax}_ref_m", h["pos_ref"][:, i]))
    for i, ax in enumerate(("phi", "theta", "psi")):
        cols.append((f"{ax}_ref_rad", h["eul_ref"][:, i]))
        cols.append((f"{ax}_meas_rad", h["eul_meas"][:, i]))
        cols.append((f"{ax}_ekf_rad", h["eul_est"][:, i]))
    for i in range(4):
        cols.append((f"F{i + 1}_N", h["thrusts"][:, i]))
    for i, ax in enumerate(("roll", "pitch", "yaw")):
        cols.append((f"d_true_{ax}_radps2", h["d_true"][:, i]))
        cols.append((f"d_net_{ax}_radps2", h["d_hat"][:, i]))
        cols.append((f"d_ekf_{ax}_radps2", h["d_est"][:, i]))
    cols.append(("nees", h["nees"]))
    if "deck" in h:  # moving deck: its true pose (deck centre) and the controller's view of it
        d = h["deck"]
        n_rows = len(h["t"])
        cols += [
            ("deck_x_m", np.full(n_rows, deck_xy[0])),
            ("deck_y_m", np.full(n_rows, deck_xy[1])),
            ("deck_z_m", d[:, 0]),
            ("deck_roll_rad", d[:, 1]),
            ("deck_pitch_rad", d[:, 2]),
            ("deck_vz_mps", d[:, 3]),
            ("deck_heave_meas_m", h["deck_meas"][:, 0]),
            ("deck_heave_est_m", h["deck_est"][:, 0]),
        ]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c[0] for c in cols])
        data = np.stack([np.asarray(c[1], float) for c in cols], axis=1)[:n]
        w.writerows(data.tolist())  # repr of each float64: full precision


def _attitude_error_deg(h: dict[str, np.ndarray]) -> np.ndarray:
    """Actual minus desired Euler angles, wrapped to (-180, 180] deg, shape (K, 3)."""
    return np.degrees(np.angle(np.exp(1j * (h["x"][:, 6:9] - h["eul_ref"]))))


def _write_comparison_history_csv(
    path: Path, hists: dict[tuple[str, bool], dict[str, np.ndarray]], rate_hz: float
) -> None:
    """``comparison_history.csv``: per case (``adaptive``, ``adaptive_noflap``, ``di``, ...),
    its roll/pitch/yaw errors [deg], altitude z and horizontal distance to the reference [m]
    against time; empty after a case has ended (touchdown or failure)."""
    n = max(int(np.sum(h["active"] > 0)) for h in hists.values())
    first = next(iter(hists.values()))
    header, cols = ["t_s"], [clean_times(first["t"], rate_hz)[:n]]
    for (ctrl, flap), h in hists.items():
        key = ctrl if flap else f"{ctrl}_noflap"
        m = int(np.sum(h["active"] > 0))
        err = _attitude_error_deg(h)
        horiz = np.linalg.norm(h["x"][:, :2] - h["pos_ref"][:, :2], axis=1)
        for name, v in (
            ("roll_error_deg", err[:, 0]), ("pitch_error_deg", err[:, 1]),
            ("yaw_error_deg", err[:, 2]), ("z_m", h["x"][:, 2]), ("horizontal_error_m", horiz),
        ):  # fmt: skip
            col = np.full(n, np.nan)
            col[: min(m, n)] = np.asarray(v, float)[: min(m, n)]
            header.append(f"{key}_{name}")
            cols.append(col)
    data = np.stack(cols, axis=1)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data.tolist():
            w.writerow(["" if math.isnan(v) else v for v in row])


def _summary(
    cfg: QuadrotorConfig, scenario: str, controller: str, res: dict[str, Any]
) -> dict[str, Any]:
    o = _scalarise(res["outcomes"])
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


def _comparison(
    cfg: QuadrotorConfig,
    scenario: str,
    echo: Callable[[str], Any],
    cache: dict[Any, Any] | None = None,
) -> tuple[list[dict[str, Any]], dict[tuple[str, bool], Any]]:
    rows: list[dict[str, Any]] = []
    hists: dict[tuple[str, bool], Any] = {}
    cache = {} if cache is None else cache
    ex, ey = wind_direction(cfg)
    for speed in COMPARE_WIND_MPS:
        for ctrl in ("adaptive", "di", "pid"):
            for flap in (True, False):
                wind = (speed * ex, speed * ey, cfg.disturbance.wind_mps[2])
                c = cfg.model_copy(
                    update={"disturbance": cfg.disturbance.model_copy(update={"wind_mps": wind})}
                )
                p, s = build_from_config(c, scenario, ctrl, blade_flapping=flap)
                res = run_case(p, s, cfg.seed, cache)
                o = _scalarise(res["outcomes"])
                crit = success_criteria(o, cfg.vehicle.thrust_max_N, scenario)
                row = {
                    "controller": ctrl,
                    "blade_flapping": flap,
                    "wind_mps": speed,
                    "success": all(crit.values()),
                    "status": STATUS[o["status"]],
                    "attitude_rms_error_deg": o["attitude_rms_error_deg"],
                    "position_rms_error_m": o["position_rms_error_m"],
                    "disturbance_rms_error_roll": o["disturbance_rms_error"][0],
                    "disturbance_rms_error_pitch": o["disturbance_rms_error"][1],
                    "disturbance_rms_error_yaw": o["disturbance_rms_error"][2],
                    "touchdown_position_error_m": o["touchdown_position_error_m"],
                    "touchdown_vertical_speed_mps": o["touchdown_vertical_speed_mps"],
                    "touchdown_tilt_deg": o["touchdown_tilt_deg"],
                    "rotor_thrust_min_N": o["rotor_thrust_min_N"],
                    "rotor_thrust_max_N": o["rotor_thrust_max_N"],
                    "saturation_fraction": o["saturation_fraction"],
                }
                rows.append(row)
                if speed == COMPARE_WIND_MPS[0]:
                    hists[(ctrl, flap)] = res["history"]
                echo(
                    f"  wind {speed:4.1f} m/s {ctrl:8s} flapping={'on ' if flap else 'off'} "
                    f"status={row['status']:9s} success={row['success']!s:5s} "
                    f"attitude RMS {_fmt(row['attitude_rms_error_deg'], '.3f', 'deg')}, "
                    f"position RMS {_fmt(row['position_rms_error_m'], '.3f', 'm')}"
                )
    return rows, hists


def _markdown_table(rows: list[dict[str, Any]]) -> str:
    keys = list(rows[0].keys())
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _sweep_markdown(cfg: QuadrotorConfig, scenario: str, sweep: dict[str, list]) -> str:
    ex, ey = wind_direction(cfg)
    lines = [
        f"# Landing criteria against steady wind, scenario {scenario}, seed {cfg.seed}",
        "",
        f"Wind direction ({ex:.3g}, {ey:.3g}) in the horizontal plane. Lowest failing speed:",
        "",
    ]
    for c, r in sweep.items():
        lim = wind_limit(r)
        lines.append(f"- {c}: " + (f"{lim:g} m/s" if lim is not None else "none in the sweep"))
    lines += [
        "",
        _markdown_table([{"controller": c, **row} for c, r in sweep.items() for row in r]),
    ]
    return "\n".join(lines)


def run_quadrotor(
    cfg: QuadrotorConfig,
    out: Path | str,
    *,
    scenario: str = "landing",
    controller: str = "adaptive",
    compare: bool = False,
    echo: Callable[[str], Any] = print,
) -> dict[str, Any]:
    """Run one scenario (or the comparison) and write the run folder ``out``.

    Writes ``summary.json``, ``trajectory.csv`` and ``figures/`` (report Figs. 2.2-2.14); with
    ``compare``, also ``comparison.md``, ``comparison.csv`` (adaptive/di/pid x flapping on/off x
    steady wind :data:`COMPARE_WIND_MPS`), ``comparison_history.csv`` (attitude errors, altitude
    and horizontal error of every case against time, wind 0), ``figures/comparison.png``
    (wind 0), ``wind_sweep.md`` (success against wind speed, lowest failing speed per
    controller) and ``last_metre.md`` / ``last_metre.csv`` (every controller with the landing
    gear, ground effect and Dryden turbulence on and off, :mod:`softlanding.quadrotor.effects`).
    Returns the summary dict as written to ``summary.json`` (``success`` = landing criteria
    hold; a metric that does not apply, NaN, is None: null in the JSON, e.g. every flight
    metric of a run that ended non-finite).
    """
    if scenario not in SCENARIOS:
        raise InputError(
            "--scenario", "must be one of " + ", ".join(f"'{x}'" for x in SCENARIOS), got=scenario
        )
    if controller not in ("adaptive", "di", "pid"):
        raise InputError("--controller", "must be one of 'adaptive', 'di', 'pid'", got=controller)
    check_config(cfg, scenario)
    check_out_dir(out)
    with RunLock(out, echo=echo):  # one run at a time in ``out``
        return _run_locked(cfg, out, scenario, controller, compare, echo)


def _run_locked(
    cfg: QuadrotorConfig,
    out: Path | str,
    scenario: str,
    controller: str,
    compare: bool,
    echo: Callable[[str], Any],
) -> dict[str, Any]:
    from softlanding.plots import quadrotor as qplots

    params, settings = build_from_config(cfg, scenario, controller)
    for warning in duration_warnings(cfg, scenario):
        echo(f"warning: {warning}")
    echo(
        f"quadrotor: scenario={scenario} controller={controller} rate={cfg.simulation.rate_hz:g} Hz"
        f" steps={settings.n_steps} rule={cfg.adaptation.rule}"
    )
    res = run_case(params, settings, cfg.seed)
    # as written to summary.json: NaN (a metric that does not apply or is not meaningful) -> None
    summary = to_jsonable(_summary(cfg, scenario, controller, res), nonfinite_as_null=True)
    rows = None
    hists = None
    sweep = None
    effects: list[dict[str, Any]] | None = None
    if compare:
        echo(
            "comparison (same seed): adaptive / di / pid, flapping on and off, steady wind "
            + ", ".join(f"{w:g}" for w in COMPARE_WIND_MPS)
            + " m/s"
        )
        cache: dict[Any, Any] = {}
        rows, hists = _comparison(cfg, scenario, echo, cache)
        echo(
            "last metre (issue 17): each controller with the landing gear, ground effect and "
            "Dryden turbulence on and off"
        )
        effects = effects_comparison(cfg, scenario, echo, cache)
        echo(f"wind sweep {SPEEDS[0]:g} ... {SPEEDS[-1]:g} m/s (flapping as configured)")
        sweep = {c: wind_sweep(cfg, scenario, c) for c in ("adaptive", "di", "pid")}
        for c, r in sweep.items():
            lim = wind_limit(r)
            echo(
                f"  {c:8s} fails the landing criteria from "
                + (f"{lim:g} m/s" if lim is not None else f"none up to {SPEEDS[-1]:g} m/s")
            )
    h = res["history"]
    figs = qplots.all_figures(h, params, title=f"{scenario}, {controller}")
    if is_run_folder(out):
        echo(f"replacing the earlier run in {Path(out).resolve()}")
    with RunFolder(out) as tmp:
        write_json(tmp / "summary.json", summary)
        write_json(tmp / "config.json", cfg.model_dump(mode="json"))
        _write_trajectory_csv(
            tmp / "trajectory.csv", h, cfg.simulation.rate_hz, cfg.target.position_m[:2]
        )
        for name, fig in figs.items():
            fig.savefig(tmp / "figures" / f"{name}.png", dpi=110)
        if rows is not None and hists is not None:
            (tmp / "comparison.md").write_text(
                f"# Comparison, scenario {scenario}, seed {cfg.seed}\n\n" + _markdown_table(rows)
            )
            with (tmp / "comparison.csv").open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
                w.writeheader()
                w.writerows(rows)
            _write_comparison_history_csv(
                tmp / "comparison_history.csv", hists, cfg.simulation.rate_hz
            )
            named = {f"{c}{'' if f else ' (no flapping)'}": hh for (c, f), hh in hists.items()}
            fig = qplots.comparison_figure(rows, named)
            fig.savefig(tmp / "figures" / "comparison.png", dpi=110)
        if sweep is not None:
            (tmp / "wind_sweep.md").write_text(_sweep_markdown(cfg, scenario, sweep))
        if effects is not None:
            (tmp / "last_metre.md").write_text(
                f"# Last metre: effects on and off, scenario {scenario}, seed {cfg.seed}\n\n"
                "Wind and blade flapping as configured; Dryden W20 = "
                f"{W20_COMPARE_MPS:g} m/s (MIL-F-8785C light); ground effect Sanchez-Cuevas "
                "(docs/quadrotor.md, Comparison with the last metre).\n\n"
                + _markdown_table(effects)
            )
            with (tmp / "last_metre.csv").open("w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=list(effects[0].keys()))
                w.writeheader()
                w.writerows(effects)
    qplots.close_all()
    sm = summary
    echo(
        f"status={sm['status']} success={sm['success']} "
        f"touchdown: horizontal error {_fmt(sm['touchdown_position_error_m'], '.4f', 'm')}, "
        f"vertical speed {_fmt(sm['touchdown_vertical_speed_mps'], '.3f', 'm/s')}, "
        f"tilt {_fmt(sm['touchdown_tilt_deg'], '.2f', 'deg')}"
    )
    thrust = (
        f"[{sm['rotor_thrust_min_N']:.2f}, {sm['rotor_thrust_max_N']:.2f}] N"
        if sm["rotor_thrust_min_N"] is not None and sm["rotor_thrust_max_N"] is not None
        else "n/a"
    )
    echo(
        f"attitude RMS {_fmt(sm['attitude_rms_error_deg'], '.3f', 'deg')}, position RMS "
        f"{_fmt(sm['position_rms_error_m'], '.4f', 'm')}, rotor thrust {thrust}; "
        f"wall {sm['wall_time_s']:.2f} s (x{sm['real_time_factor']:.0f} real time, recording the "
        "history; about 170x without, docs/quadrotor.md), "
        f"compile {sm['compile_time_s']:.1f} s"
    )
    echo(verdict_line(sm["success"], sm["criteria_detail"]))
    echo(f"wrote {Path(out).resolve()}")
    if sm["sim_time_s"] is None:
        raise InputError("simulation", "non-finite simulation time")  # pragma: no cover
    return summary
