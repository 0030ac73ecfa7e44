"""The page of a lunar landing run (``softlanding lunar``): verdict, key numbers, 3-D, histories.

Reads ``summary.json``, ``config.json`` and ``trajectory.csv`` of the run folder (columns and
keys as written by :mod:`softlanding.lunar.app`). Optional content is drawn when the run has
it: re-targeting (``config.retarget``), a glide-slope cone (``config.guidance.glide_slope_deg``,
issue 13; apex at the site in force, elevation ``γ`` above the surface), the engine limit
(``config.vehicle.max_thrust_N``) and the thrust floor (``config.vehicle.min_thrust_N``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.report.captions import figure_refs
from softlanding.report.page import (
    Page,
    Raw,
    cards,
    details,
    esc,
    figure_gallery,
    file_link,
    fmt_duration,
    fmt_len,
    fmt_num,
    fmt_qty,
    key_value_table,
    plotly_div,
    row_legends,
    scene_aspect,
    table,
    verdict_html,
    verdict_of,
)
from softlanding.report.run import Run, dig, num

#: Trace colours of the runs on one page (run A, run B, ...).
COLORS = ("#1f77b4", "#d62728", "#2ca02c", "#9467bd")


def is_lunar(run: Run) -> bool:
    """A lunar run folder: its config has the lunar sections (or its summary the solver keys)."""
    cfg = run.config
    if isinstance(cfg.get("guidance"), dict) and isinstance(cfg.get("target"), dict):
        return True
    return "gravity" in run.summary and "iterations" in run.summary


def trajectory(run: Run) -> Any | None:
    """``trajectory.csv`` as a DataFrame, or None for a run that wrote none (not converged)."""
    if not run.has("trajectory.csv"):
        if run.summary.get("converged") is True:
            run.require("trajectory.csv", why="summary.json says the guidance converged")
        return None
    return run.csv("trajectory.csv")


# --------------------------------------------------------------------------- headline


def new_site(run: Run) -> list[float] | None:
    """The re-targeting site: configured (``retarget.site_m``), or chosen by the hazard-aware
    policy (``summary.closed_loop.retarget.site_m``, issue 14; None when it chose none)."""
    site = dig(run.config, "retarget", "site_m")
    if site is None:
        site = dig(run.summary, "closed_loop", "retarget", "site_m")
    return site


def events(run: Run) -> list[tuple[float, str]]:
    """``(time [s], label)`` of the re-targeting decision, when one was configured."""
    t = num(dig(run.config, "retarget", "time_s"))
    decision = dig(run.summary, "closed_loop", "retarget", "status")
    if decision is not None:  # the guidance cycle that decided, at or after time_s
        t = num(dig(run.summary, "closed_loop", "retarget", "decision_time_s")) or t
    if t is not None and decision == "no_safe_reachable_site":
        return [(t, "hazard decision: no safe reachable site (target kept)")]
    site = new_site(run)
    if t is None or site is None:
        return []
    done = dig(run.summary, "closed_loop", "retargeted", default=True)
    label = "re-targeting" + ("" if done else " (not honoured)")
    if decision is not None:
        label += " (cheapest safe site)"
    return [(t, label)]


def sites(run: Run) -> list[tuple[str, list[float]]]:
    """``(label, site [m])``: the initial site and, with re-targeting, the new one."""
    first = dig(run.config, "target", "site_m") or run.summary.get("site_m")
    new = new_site(run)
    if new is not None and dig(run.config, "retarget", "time_s") is not None:
        return [("initial site", list(first)), ("new site", list(new))] if first else []
    return [("site", list(first))] if first else []


def solver_line(run: Run) -> str:
    """One sentence: the guidance's status (open loop, and closed loop when flown)."""
    s = run.summary
    it = s.get("iterations")
    status = str(s.get("status", "unknown"))
    cl = s.get("closed_loop")
    if isinstance(cl, dict):
        ok = cl.get("all_converged")
        return (
            f"Closed-loop guidance: {cl.get('status', '?')}, {cl.get('solves', '?')} G-MPSP "
            f"re-solves at {fmt_num(cl.get('guidance_rate_hz'))} Hz, "
            f"{'all converged' if ok else str(cl.get('failed_solves', '?')) + ' failed'} "
            f"({cl.get('iterations_total', '?')} iterations in all). Run status: {status}."
        )
    if s.get("converged"):
        return f"G-MPSP guidance converged in {it} iterations (open loop)."
    return (
        f"G-MPSP guidance did not converge (status {status} after {it} iterations): "
        "no trajectory was written, since an unconverged answer is not a solution."
    )


def key_numbers(run: Run) -> list[tuple[str, str, str]]:
    """The key-number cards of a lunar run: ``(label, value, hint)``."""
    s, cfg = run.summary, run.config
    v_td = s.get("touchdown_velocity_mps")
    hint_v = ""
    if isinstance(v_td, list) and len(v_td) == 3 and all(num(x) is not None for x in v_td):
        hint_v = (
            f"vertical {fmt_qty(-v_td[2], 'm/s', 3)}, horizontal "
            f"{fmt_qty(float(np.hypot(v_td[0], v_td[1])), 'm/s', 3)}"
        )
    fuel = num(s.get("fuel_used_kg"))
    avail = None
    m0, dry = num(dig(cfg, "vehicle", "mass_kg")), num(dig(cfg, "vehicle", "dry_mass_kg"))
    if m0 is not None and dry is not None:
        avail = m0 - dry
    fuel_hint = f"of {fmt_qty(avail, 'kg')} available" if avail is not None else ""
    t_td, t_f = num(s.get("touchdown_time_s")), num(s.get("flight_time_s"))
    flight_hint = ""
    if t_td is not None and t_f is not None:
        flight_hint = f"powered {fmt_qty(t_f, 's')} + free fall {fmt_qty(t_td - t_f, 's', 3)}"
    peak = num(s.get("peak_thrust_N"))
    tmax = num(dig(cfg, "vehicle", "max_thrust_N"))
    cl = s.get("closed_loop") if isinstance(s.get("closed_loop"), dict) else None
    it_hint = "open-loop solve"
    if cl is not None:
        it_hint += (
            f"; closed loop {cl.get('iterations_total', '?')} in {cl.get('solves', '?')} solves"
        )
    solve_hint = f"median of {dig(cfg, 'guidance', 'timing_repeats', default='?')} repeats"
    if num(s.get("compile_time_s")) is not None:
        solve_hint += f"; compile {fmt_duration(s.get('compile_time_s'))}"
    return [
        ("fuel used", fmt_qty(fuel, "kg"), fuel_hint),
        ("touchdown speed", fmt_qty(s.get("touchdown_speed_mps"), "m/s"), hint_v),
        (
            "miss distance",
            fmt_len(s.get("touchdown_position_error_m")),
            "horizontal, touchdown to site",
        ),
        ("flight time", fmt_qty(t_td, "s"), flight_hint),
        ("solver iterations", fmt_num(s.get("iterations")), it_hint),
        ("solve time", fmt_duration(s.get("solve_time_s")), solve_hint),
        (
            "peak thrust",
            fmt_qty(peak, "N"),
            f"engine limit {fmt_qty(tmax, 'N')}" if tmax is not None else "",
        ),
        (
            "cut-off tilt",
            fmt_qty(s.get("cutoff_thrust_tilt_deg"), "deg", 3),
            "thrust from vertical",
        ),
        (
            "cut-off error",
            fmt_qty(s.get("terminal_position_error_m"), "m", 3),
            f"velocity {fmt_qty(s.get('terminal_velocity_error_mps'), 'm/s', 3)}",
        ),
    ]


# --------------------------------------------------------------------------- 3-D


def _hover(df: Any) -> tuple[np.ndarray, str]:
    cols = ["time_s", "vx_mps", "vy_mps", "vz_mps", "speed_mps", "mass_kg", "thrust_N"]
    custom = np.stack([df[c].to_numpy(dtype=float) for c in cols], axis=1)
    tmpl = (
        "t = %{customdata[0]:.2f} s<br>"
        "r = (%{x:.2f}, %{y:.2f}, %{z:.2f}) m<br>"
        "v = (%{customdata[1]:.3f}, %{customdata[2]:.3f}, %{customdata[3]:.3f}) m/s, "
        "|v| = %{customdata[4]:.3f} m/s<br>"
        "m = %{customdata[5]:.3f} kg, |T| = %{customdata[6]:.1f} N<extra>%{fullData.name}</extra>"
    )
    return custom, tmpl


def figure_3d(runs: Sequence[tuple[str, Run]]) -> Any:
    """Plotly 3-D figure of one or more lunar runs (site frame, metres, equal scales)."""
    import plotly.graph_objects as go

    fig = go.Figure()
    extent: list[np.ndarray] = []
    z_ground = None
    for i, (label, run) in enumerate(runs):
        df = trajectory(run)
        color = COLORS[i % len(COLORS)]
        prefix = f"{label}: " if len(runs) > 1 else ""
        if df is None:
            continue
        r = df[["x_m", "y_m", "z_m"]].to_numpy()
        extent.append(r)
        custom, tmpl = _hover(df)
        powered = (df["phase"] != "free_fall") & (df["phase"] != "touchdown")
        idx = np.flatnonzero(powered.to_numpy())
        last = int(idx[-1]) if idx.size else 0
        for name, sel, dash in (
            ("powered descent", slice(0, last + 1), "solid"),
            ("free fall after cut-off", slice(last, None), "dash"),
        ):
            fig.add_trace(
                go.Scatter3d(
                    x=r[sel, 0], y=r[sel, 1], z=r[sel, 2], mode="lines",
                    line={"color": color, "width": 5 if dash == "solid" else 4, "dash": dash},
                    name=prefix + name, customdata=custom[sel], hovertemplate=tmpl,
                )
            )  # fmt: skip
        fig.add_trace(_marker(r[0], prefix + "start", "circle", "#2ca02c"))
        fig.add_trace(_marker(r[-1], prefix + "touchdown", "x", "black"))
        t = df["time_s"].to_numpy()
        for t_ev, ev in events(run):
            k = min(int(np.searchsorted(t, t_ev)), len(t) - 1)
            fig.add_trace(_marker(r[k], f"{prefix}{ev} at {fmt_num(t_ev)} s", "diamond", "#d62728"))
        for j, (name, site) in enumerate(sites(run)):
            site = np.asarray(site, float)
            z_ground = site[2] if z_ground is None else min(z_ground, site[2])
            extent.append(site[None])
            symbols = ("square-open", "diamond-open", "circle-open")
            fig.add_trace(
                _marker(
                    site, prefix + name, symbols[j % 3], ("#ff7f0e", "#9467bd", "#8c564b")[j % 3], 9
                )
            )
        gamma = num(dig(run.config, "guidance", "glide_slope_deg"))
        if gamma is not None and 0.0 < gamma < 90.0:
            site_now = np.asarray(run.summary.get("site_m") or sites(run)[-1][1], float)
            height = float(np.max(r[:, 2]) - site_now[2])
            fig.add_trace(_cone(site_now, gamma, height, prefix))
    if extent and z_ground is not None:
        fig.add_trace(_ground(np.concatenate(extent), z_ground))
    fig.update_layout(
        scene={
            "xaxis_title": "x [m]", "yaxis_title": "y [m]", "zaxis_title": "z (up) [m]",
            "camera": {"eye": {"x": 1.25, "y": -1.3, "z": 0.65}},
            **scene_aspect(np.concatenate(extent) if extent else np.zeros((1, 3))),
        },
        margin={"l": 0, "r": 0, "t": 30, "b": 0},
        legend={"x": 0.0, "y": 1.0, "bgcolor": "rgba(255,255,255,0.7)"},
        title={"text": "Trajectory in the landing-site frame (drag to rotate, scroll to zoom)",
               "font": {"size": 13}},
    )  # fmt: skip
    return fig


def _marker(p: Any, name: str, symbol: str, color: str, size: int = 6) -> Any:
    import plotly.graph_objects as go

    p = np.asarray(p, float)
    return go.Scatter3d(
        x=[p[0]], y=[p[1]], z=[p[2]], mode="markers", name=name,
        marker={"symbol": symbol, "color": color, "size": size},
        hovertemplate=f"{esc(name)}<br>(%{{x:.3f}}, %{{y:.3f}}, %{{z:.3f}}) m<extra></extra>",
    )  # fmt: skip


def _ground(points: np.ndarray, z: float) -> Any:
    import plotly.graph_objects as go

    lo, hi = points[:, :2].min(axis=0), points[:, :2].max(axis=0)
    pad = 0.1 * max(float(np.max(hi - lo)), 1.0)
    x = [lo[0] - pad, hi[0] + pad]
    y = [lo[1] - pad, hi[1] + pad]
    return go.Surface(
        x=x, y=y, z=[[z, z], [z, z]], showscale=False, opacity=0.25, name="surface",
        colorscale=[[0, "#9e9e9e"], [1, "#9e9e9e"]], hoverinfo="skip", showlegend=True,
    )  # fmt: skip


def _cone(site: np.ndarray, gamma_deg: float, height: float, prefix: str) -> Any:
    """Glide-slope cone ``z - z_s = tan(γ) ρ`` up to ``height`` above the site."""
    import plotly.graph_objects as go

    height = max(height, 1.0)
    rho = np.linspace(0.0, height / np.tan(np.radians(gamma_deg)), 12)
    th = np.linspace(0.0, 2 * np.pi, 37)
    R, TH = np.meshgrid(rho, th)
    return go.Surface(
        x=site[0] + R * np.cos(TH), y=site[1] + R * np.sin(TH),
        z=site[2] + R * np.tan(np.radians(gamma_deg)), showscale=False, opacity=0.15,
        colorscale=[[0, "#ff9800"], [1, "#ff9800"]], name=f"{prefix}glide slope {gamma_deg:g} deg",
        showlegend=True, hoverinfo="skip",
    )  # fmt: skip


# --------------------------------------------------------------------------- histories


def figure_histories(runs: Sequence[tuple[str, Run]]) -> Any:
    """Position, velocity, thrust, thrust elevation and mass against time (shared time axis)."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    rows = (
        ("position [m]", (("x_m", "x"), ("y_m", "y"), ("z_m", "z"))),
        ("velocity [m/s]",
         (("vx_mps", "u"), ("vy_mps", "v"), ("vz_mps", "w"), ("speed_mps", "|v|"))),
        ("thrust |T| [N]", (("thrust_N", "|T|"),)),
        ("thrust elevation β [deg]", (("beta_deg", "β"),)),
        ("mass [kg]", (("mass_kg", "m"),)),
    )  # fmt: skip
    fig = make_subplots(
        rows=len(rows), cols=1, shared_xaxes=True, vertical_spacing=0.03,
        subplot_titles=[r[0] for r in rows],
    )  # fmt: skip
    dashes = ("solid", "dot", "dash", "dashdot")
    palette = ("#1f77b4", "#ff7f0e", "#2ca02c", "#7f7f7f")
    for i, (label, run) in enumerate(runs):
        df = trajectory(run)
        if df is None:
            continue
        t = df["time_s"].to_numpy()
        prefix = f"{label}: " if len(runs) > 1 else ""
        for row, (_, series) in enumerate(rows, start=1):
            for j, (col, name) in enumerate(series):
                color = palette[j % 4] if len(runs) == 1 else COLORS[i % len(COLORS)]
                dash = "solid" if len(runs) == 1 else dashes[j % 4]
                fig.add_trace(
                    go.Scatter(
                        x=t, y=df[col].to_numpy(), mode="lines", name=prefix + name,
                        line={"color": color, "width": 1.6, "dash": dash},
                        legendgroup=f"{label}{row}", showlegend=True,
                        hovertemplate=f"{esc(prefix + name)} = %{{y:.4g}}<extra></extra>",
                    ),
                    row=row, col=1,
                )  # fmt: skip
        tmax = num(dig(run.config, "vehicle", "max_thrust_N"))
        tmin = num(dig(run.config, "vehicle", "min_thrust_N"))
        for lim, name in ((tmax, "T_max"), (tmin, "T_min")):
            if lim is not None and i == 0:
                fig.add_hline(
                    y=lim, line={"dash": "dash", "color": "#b00020", "width": 1}, row=3, col=1,
                    annotation_text=f"{name} = {fmt_num(lim)} N", annotation_position="top left",
                )  # fmt: skip
        if i == 0:
            cut = np.flatnonzero(df["phase"].to_numpy() == "cutoff")
            marks = [(float(t[cut[0]]), "cut-off", "#5f6368")] if cut.size else []
            marks += [(te, ev, "#d62728") for te, ev in events(run)]
            for te, ev, color in marks:
                fig.add_vline(x=te, line={"dash": "dot", "color": color, "width": 1})
                fig.add_annotation(
                    x=te, y=1.0, yref="paper", text=ev, showarrow=False, yanchor="bottom",
                    font={"size": 10, "color": color},
                )  # fmt: skip
    fig.update_xaxes(title_text="time [s]", row=len(rows), col=1)
    fig.update_layout(hovermode="x unified", margin={"l": 60, "r": 130, "t": 50, "b": 40})
    return row_legends(fig)


def figure_solver_history(runs: Sequence[tuple[str, Run]]) -> Any | None:
    """Terminal position and velocity error per G-MPSP iteration (log scale)."""
    import plotly.graph_objects as go

    fig = go.Figure()
    any_ = False
    for i, (label, run) in enumerate(runs):
        h = run.summary.get("history")
        if not isinstance(h, dict):
            continue
        prefix = f"{label}: " if len(runs) > 1 else ""
        for key, name, dash in (
            ("terminal_position_error_m", "position error [m]", "solid"),
            ("terminal_velocity_error_mps", "velocity error [m/s]", "dash"),
        ):
            y = h.get(key)
            if isinstance(y, list) and y:
                any_ = True
                fig.add_trace(
                    go.Scatter(
                        x=list(range(len(y))), y=[v if v else None for v in y],
                        mode="lines+markers", name=prefix + name,
                        line={"color": COLORS[i % len(COLORS)], "dash": dash},
                    )
                )  # fmt: skip
    if not any_:
        return None
    fig.update_layout(
        xaxis_title="iteration", yaxis_title="terminal error", yaxis_type="log",
        margin={"l": 60, "r": 20, "t": 20, "b": 40}, hovermode="x unified",
    )  # fmt: skip
    return fig


# --------------------------------------------------------------------------- page


def subtitle(run: Run) -> str:
    """What was flown, in one line."""
    g = run.config.get("guidance", {}) if isinstance(run.config.get("guidance"), dict) else {}
    s = run.summary
    parts = [
        f"G-MPSP guidance, N = {g.get('steps', s.get('steps', '?'))}",
        f"cut-off at t = {fmt_qty(g.get('flight_time_s', s.get('flight_time_s')), 's')}",
        f"{g.get('gravity', s.get('gravity', '?'))} gravity",
        "vertical touchdown "
        + ("on" if g.get("vertical_touchdown", s.get("vertical_touchdown")) else "off"),
    ]
    if isinstance(s.get("closed_loop"), dict) or g.get("closed_loop"):
        parts.append(f"closed loop at {fmt_num(g.get('rate_hz', 1.0))} Hz")
    for t, label in events(run):
        site = new_site(run)
        if site is None:
            parts.append(f"{label} at {fmt_num(t)} s")
            continue
        where = ", ".join(fmt_num(v) for v in site)
        parts.append(f"re-targeting at {fmt_num(t)} s to ({where}) m")
    return esc("; ".join(parts))


def history_table(run: Run) -> str:
    """The solver history as a table (one row per iteration)."""
    h = run.summary.get("history")
    if not isinstance(h, dict):
        return ""
    keys = [k for k, v in h.items() if isinstance(v, list)]
    n = max((len(h[k]) for k in keys), default=0)
    rows = [
        [str(i)] + [fmt_num(h[k][i], 6) if i < len(h[k]) else "" for k in keys] for i in range(n)
    ]
    return table(["iteration", *keys], rows, numeric=[True] * (len(keys) + 1))


def raw_files(run: Run, page_dir: Path, names: Sequence[str]) -> str:
    """Links to the run's raw files, with sizes and (for CSV) rows and columns."""
    items = []
    for name in names:
        if not run.has(name):
            continue
        extra = ""
        if name.endswith(".csv"):
            df = run.csv(name)
            extra = f" — {len(df)} rows; columns: " + ", ".join(
                f"<code>{esc(c)}</code>" for c in df.columns
            )
        items.append(f"<li>{file_link(page_dir, run.file(name))}{extra}</li>")
    return f"<ul>{''.join(items)}</ul>" if items else ""


def build(run: Run, page_dir: Path) -> Page:
    """The page of one lunar run."""
    page = Page(title=f"Lunar landing · {run.name}", subtitle=subtitle(run), kind="lunar")
    v = verdict_of(run.summary)
    extra = f'<p class="note">{esc(solver_line(run))}</p>'
    page.add(verdict_html(v, extra))
    page.section("Key numbers", cards(key_numbers(run)), "numbers")
    if trajectory(run) is not None:
        one = [("run", run)]
        page.section(
            "Trajectory (interactive)",
            plotly_div(figure_3d(one), "traj3d", 620,
                       "Hover a point for time and state; click legend entries to hide them.")
            + plotly_div(figure_histories(one), "histories", 1000,
                         "Time histories; dotted lines mark engine cut-off and re-targeting."),
            "trajectory",
        )  # fmt: skip
    figs = figure_refs(run.path)
    if figs:
        page.section("Figures of the report", figure_gallery(figs), "report-figures")
    solver = figure_solver_history([("run", run)])
    body = ""
    if solver is not None:
        body += plotly_div(solver, "solver-history", 300) + history_table(run)
    page.section(
        "Details",
        details("Solver convergence (open-loop solve)", body or "<p>no history recorded</p>")
        + details("Configuration", key_value_table(run.config))
        + details("All summary values", key_value_table(run.summary, skip=("history",)))
        + details(
            "Raw tables and files",
            raw_files(run, page_dir, ("trajectory.csv", "summary.json", "config.json")),
        ),
        "details",
    )
    return page


def numbers_row(run: Run) -> dict[str, tuple[float | None, str]]:
    """Comparable numbers of a lunar run, for side-by-side pages: label -> (value, unit)."""
    s = run.summary
    cl = s.get("closed_loop") if isinstance(s.get("closed_loop"), dict) else {}
    solve = num(s.get("solve_time_s"))
    return {
        "fuel used": (num(s.get("fuel_used_kg")), "kg"),
        "touchdown speed": (num(s.get("touchdown_speed_mps")), "m/s"),
        "miss distance": (num(s.get("touchdown_position_error_m")), "m"),
        "flight time (touchdown)": (num(s.get("touchdown_time_s")), "s"),
        "peak thrust": (num(s.get("peak_thrust_N")), "N"),
        "cut-off tilt": (num(s.get("cutoff_thrust_tilt_deg")), "deg"),
        "solver iterations (open loop)": (num(s.get("iterations")), "-"),
        "closed-loop iterations": (num(cl.get("iterations_total")), "-"),
        "solve time": (None if solve is None else 1e3 * solve, "ms"),
    }


__all__ = ["Raw", "build", "figure_3d", "figure_histories", "is_lunar", "numbers_row"]
