"""Quadrotor application layer: parse, call, write and print (CLI backend).

``softlanding quadrotor`` calls :func:`run_quadrotor` with a
:class:`~softlanding.quadrotor.config.QuadrotorConfig` built by
:func:`softlanding.io.config.load_config`; the schema and its checks live in
:mod:`softlanding.quadrotor.config`. Everything is validated before anything is written. The
computing is in the library: one run in :mod:`softlanding.quadrotor.runs`, the ``--compare``
blocks in :mod:`softlanding.quadrotor.comparison`, :mod:`softlanding.quadrotor.effects` and
:mod:`softlanding.quadrotor.windsweep`, the files in :mod:`softlanding.quadrotor.outputs`.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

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
from softlanding.quadrotor.comparison import COMPARE_WIND_MPS, controller_comparison
from softlanding.quadrotor.config import (
    QuadrotorConfig,
    build_from_config,
    check_config,
    duration_warnings,
    flight_steps,
    success_criteria,
)
from softlanding.quadrotor.effects import W20_COMPARE_MPS, effects_comparison
from softlanding.quadrotor.outputs import (
    clean_times,
    fmt,
    markdown_table,
    sweep_markdown,
    write_comparison_history_csv,
    write_rows_csv,
    write_trajectory_csv,
)
from softlanding.quadrotor.runs import case_summary, run_case
from softlanding.quadrotor.scenarios import SCENARIOS
from softlanding.quadrotor.windsweep import SPEEDS, wind_limit, wind_sweep

__all__ = [
    "COMPARE_WIND_MPS",
    "QuadrotorConfig",
    "build_from_config",
    "check_config",
    "clean_times",
    "flight_steps",
    "run_case",
    "run_quadrotor",
    "success_criteria",
]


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
    summary = to_jsonable(case_summary(cfg, scenario, controller, res), nonfinite_as_null=True)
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
        rows, hists = controller_comparison(cfg, scenario, echo, cache)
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
        write_trajectory_csv(
            tmp / "trajectory.csv", h, cfg.simulation.rate_hz, cfg.target.position_m[:2]
        )
        for name, fig in figs.items():
            fig.savefig(tmp / "figures" / f"{name}.png", dpi=110)
        if rows is not None and hists is not None:
            (tmp / "comparison.md").write_text(
                f"# Comparison, scenario {scenario}, seed {cfg.seed}\n\n" + markdown_table(rows)
            )
            write_rows_csv(tmp / "comparison.csv", rows)
            write_comparison_history_csv(
                tmp / "comparison_history.csv", hists, cfg.simulation.rate_hz
            )
            named = {f"{c}{'' if f else ' (no flapping)'}": hh for (c, f), hh in hists.items()}
            fig = qplots.comparison_figure(rows, named)
            fig.savefig(tmp / "figures" / "comparison.png", dpi=110)
        if sweep is not None:
            (tmp / "wind_sweep.md").write_text(sweep_markdown(cfg, scenario, sweep))
        if effects is not None:
            (tmp / "last_metre.md").write_text(
                f"# Last metre: effects on and off, scenario {scenario}, seed {cfg.seed}\n\n"
                "Wind and blade flapping as configured; Dryden W20 = "
                f"{W20_COMPARE_MPS:g} m/s (MIL-F-8785C light); ground effect Sanchez-Cuevas "
                "(docs/quadrotor.md, Comparison with the last metre).\n\n" + markdown_table(effects)
            )
            write_rows_csv(tmp / "last_metre.csv", effects)
    qplots.close_all()
    sm = summary
    echo(
        f"status={sm['status']} success={sm['success']} "
        f"touchdown: horizontal error {fmt(sm['touchdown_position_error_m'], '.4f', 'm')}, "
        f"vertical speed {fmt(sm['touchdown_vertical_speed_mps'], '.3f', 'm/s')}, "
        f"tilt {fmt(sm['touchdown_tilt_deg'], '.2f', 'deg')}"
    )
    thrust = (
        f"[{sm['rotor_thrust_min_N']:.2f}, {sm['rotor_thrust_max_N']:.2f}] N"
        if sm["rotor_thrust_min_N"] is not None and sm["rotor_thrust_max_N"] is not None
        else "n/a"
    )
    echo(
        f"attitude RMS {fmt(sm['attitude_rms_error_deg'], '.3f', 'deg')}, position RMS "
        f"{fmt(sm['position_rms_error_m'], '.4f', 'm')}, rotor thrust {thrust}; "
        f"wall {sm['wall_time_s']:.2f} s (x{sm['real_time_factor']:.0f} real time, recording the "
        "history; about 170x without, docs/quadrotor.md), "
        f"compile {sm['compile_time_s']:.1f} s"
    )
    echo(verdict_line(sm["success"], sm["criteria_detail"]))
    echo(f"wrote {Path(out).resolve()}")
    if sm["sim_time_s"] is None:
        raise InputError("simulation", "non-finite simulation time")  # pragma: no cover
    return summary
