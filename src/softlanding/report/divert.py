"""The page of a divert map (``softlanding divert-map``, issue 14; docs/divert.md).

Reads ``summary.json`` (``report_kind = "divert_map"``), ``config.json`` and
``divert_map.parquet`` (one row per candidate site, as written by
:mod:`softlanding.lunar.divert_app`). The page holds: the verdict (how many candidate sites
are reachable from the divert state, the cheapest one, the target site's cell); key numbers;
an interactive heat map of the propellant to every site (unreachable sites grey, one shade per
status; the target site, the lander's ground position at the divert time and the cheapest
site marked; hover: position, status, propellant, flight time, peak thrust); the cheapest
sites; the status counts; the divert state and the map's problem; the PNG figure; details.

A map that is a full grid (every pair of its distinct x and y once, in any order) is drawn as
a heat map, any other set of sites (``divert.sites_m``) as points. The page's size is bounded:
a grid of more than :data:`MAX_CELLS` sites is drawn every k-th site in x and y, a list of
more than :data:`MAX_POINTS` sites evenly thinned (the caption says so; the table keeps
every site). Optional content, drawn when the run has it: a boolean ``safe`` column (hazard
map: unsafe sites crossed) and ``summary["chosen_site"]`` (the site guidance picked).

:mod:`softlanding.report.build` registers the kind ``divert_map`` (:func:`is_divert_map`,
:func:`build`) before ``lunar``: a divert-map folder's ``config.json`` has the lunar sections,
and its ``summary.json`` names its kind (``report_kind``) besides.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.core.errors import InputError
from softlanding.report.captions import figure_refs
from softlanding.report.page import (
    FigureRef,
    Page,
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
    table,
)
from softlanding.report.run import Run, dig, num

#: Most grid cells drawn in the heat map (a larger grid is strided in x and y).
MAX_CELLS = 40_000
#: Most sites drawn when the sites are not a grid (evenly thinned beyond it).
MAX_POINTS = 5_000
#: Rows of the "cheapest reachable sites" table.
N_CHEAPEST = 10

#: What each status of the table means (the names of ``softlanding.lunar.divert.STATUS_NAMES``).
STATUS_MEANING = {
    "converged": "a plan that meets the terminal conditions within every vehicle limit: the "
    "site is reachable",
    "max_iterations": "the solver reached its iteration cap before meeting the terminal conditions",
    "infeasible": "no plan within the limits: thrust range, propellant carried, pointing, "
    "glide slope, speed, or a path below the site plane",
    "nonfinite": "the solve produced a non-finite number",
    "no_progress": "the energy guidance stopped improving before meeting its tolerances",
    "singular": "the solver met a singular linear system",
    "unsafe": "on a hazard (unsafe on the hazard map): not solved",
}

#: Meaning of each column of ``divert_map.parquet`` (``softlanding.lunar.divert.COLUMNS``).
COLUMN_MEANING = {
    "x_m": "site x in the landing-site frame [m]",
    "y_m": "site y [m]",
    "z_m": "site z [m]",
    "status": "solve status (converged = a feasible plan)",
    "status_code": "index of status in softlanding.lunar.divert.STATUS_NAMES",
    "feasible": "status == converged",
    "fuel_kg": "propellant of the plan [kg] (NaN unless converged)",
    "flight_time_s": "flight time to engine cut-off [s] (NaN unless converged)",
    "peak_thrust_N": "largest thrust of the plan [N] (NaN unless converged)",
    "iterations": "outer G-MPSP iterations",
    "dual_iterations": "Newton steps of the dual, summed (constrained guidance; 0 otherwise)",
    "safe": "the site is safe on the hazard map",
}

#: Grey of each unreachable status in the heat map (darker: the solver failed, not the vehicle;
#: brownish: not solved, on a hazard).
_GREYS = {
    "infeasible": "#cfcfcf",
    "max_iterations": "#a6a6a6",
    "no_progress": "#8f8f8f",
    "nonfinite": "#6e6e6e",
    "singular": "#7d7d7d",
    "unsafe": "#bcaaa4",
}
_MARKERS = {
    "target": {"symbol": "star", "size": 17, "color": "gold", "line": {"color": "black",
                                                                       "width": 1}},
    "lander": {"symbol": "triangle-up", "size": 14, "color": "white",
               "line": {"color": "black", "width": 1.5}},
    "cheapest": {"symbol": "circle-open", "size": 16, "color": "red", "line": {"width": 3}},
    "chosen": {"symbol": "cross", "size": 14, "color": "#ff7f0e",
               "line": {"color": "black", "width": 1}},
}  # fmt: skip


def is_divert_map(run: Run) -> bool:
    """A divert-map run folder (``divert_map.parquet``, or the summary names the kind)."""
    return run.has("divert_map.parquet") or run.summary.get("report_kind") == "divert_map"


# --------------------------------------------------------------------------- the map


class _Map:
    """What the page needs of a divert-map folder, read once."""

    def __init__(self, run: Run) -> None:
        run.require("divert_map.parquet", why="a divert-map run folder")
        import pandas as pd

        self.run = run
        try:
            self.df = pd.read_parquet(run.file("divert_map.parquet"))
        except (OSError, ValueError) as exc:
            raise InputError(
                run.field, f"{run.file('divert_map.parquet')}: cannot be read: {exc}"
            ) from None
        missing = [c for c in ("x_m", "y_m", "status", "feasible", "fuel_kg") if c not in self.df]
        if missing:
            raise InputError(
                run.field,
                f"{run.file('divert_map.parquet')}: lacks the column(s) {', '.join(missing)}; "
                "rerun the command",
            )
        s = run.summary
        self.s = s
        self.x = self.df["x_m"].to_numpy(dtype=float)
        self.y = self.df["y_m"].to_numpy(dtype=float)
        self.ok = self.df["feasible"].to_numpy(dtype=bool)
        self.fuel = self.df["fuel_kg"].to_numpy(dtype=float)
        self.status = self.df["status"].astype(str).to_numpy()
        self.safe = self.df["safe"].to_numpy(dtype=bool) if "safe" in self.df else None
        self.n = len(self.df)
        self.k = int(self.ok.sum())
        self.target = _xyz(s.get("target_site_m")) or _xyz(dig(run.config, "target", "site_m"))
        self.lander = _xyz(dig(s, "divert_state", "position_m"))
        self.cheapest = s.get("cheapest_site") if isinstance(s.get("cheapest_site"), dict) else None
        self.chosen = s.get("chosen_site") if isinstance(s.get("chosen_site"), dict) else None
        self.grid = grid_index(self.x, self.y)

    def column(self, name: str) -> np.ndarray:
        """A numeric column (NaN when the table lacks it)."""
        if name in self.df:
            return self.df[name].to_numpy(dtype=float)
        return np.full(self.n, np.nan)

    def spacing(self) -> float | None:
        """The grid's spacing [m] (the smallest step of x and y), None for a list of sites."""
        if self.grid is None:
            return None
        ux, uy = self.grid[0], self.grid[1]
        return float(min(np.min(np.diff(ux)), np.min(np.diff(uy))))

    def shape_text(self) -> str:
        if self.grid is None:
            return "a list of sites (divert.sites_m)" if self.n > 1 else "one site"
        ux, uy = self.grid[0], self.grid[1]
        return f"grid {ux.size} × {uy.size}, spacing {fmt_qty(self.spacing(), 'm')}"

    def target_cell(self) -> tuple[dict[str, Any] | None, float | None]:
        """``summary["target_site_cell"]`` and its horizontal distance to the target [m]."""
        cell = self.s.get("target_site_cell")
        if not isinstance(cell, dict) or self.target is None:
            return None, None
        cx, cy = num(cell.get("x_m")), num(cell.get("y_m"))
        if cx is None or cy is None:
            return cell, None
        return cell, math.hypot(cx - self.target[0], cy - self.target[1])

    def at_target(self, dist: float | None) -> bool:
        """Whether the target cell is the target site itself (to rounding)."""
        if dist is None or self.target is None:
            return False
        return dist <= 1e-6 * max(1.0, abs(self.target[0]), abs(self.target[1]))


def _xyz(v: Any) -> list[float] | None:
    if isinstance(v, list | tuple) and len(v) >= 2 and all(num(c) is not None for c in v):
        return [float(c) for c in v]
    return None


def grid_index(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``(unique x, unique y, flat cell index of every row)`` when the sites are a full grid of
    at least 2 x 2 (each pair of their distinct x and y exactly once, any order), else None."""
    ux, uy = np.unique(x), np.unique(y)
    if ux.size < 2 or uy.size < 2 or ux.size * uy.size != x.size:
        return None
    cell = np.searchsorted(uy, y) * ux.size + np.searchsorted(ux, x)
    if np.unique(cell).size != x.size:
        return None
    return ux, uy, cell


def _edges(c: np.ndarray) -> np.ndarray:
    """Cell edges of the cell centres ``c`` (sorted): midpoints, the ends half a step out."""
    mid = 0.5 * (c[1:] + c[:-1])
    return np.concatenate([[c[0] - (mid[0] - c[0])], mid, [c[-1] + (c[-1] - mid[-1])]])


def boundary(ux: np.ndarray, uy: np.ndarray, ok: np.ndarray) -> tuple[list, list]:
    """The edges between reachable and other cells of a grid (``ok`` (ny, nx) over the cell
    centres ``ux``, ``uy``) as one polyline with gaps: ``(x, y)`` lists, None between
    segments."""
    xe, ye = _edges(ux), _edges(uy)
    xs: list[float | None] = []
    ys: list[float | None] = []
    for j, i in zip(*np.nonzero(ok[:, 1:] != ok[:, :-1]), strict=True):  # vertical edges
        xs += [float(xe[i + 1]), float(xe[i + 1]), None]
        ys += [float(ye[j]), float(ye[j + 1]), None]
    for j, i in zip(*np.nonzero(ok[1:, :] != ok[:-1, :]), strict=True):  # horizontal edges
        xs += [float(xe[i]), float(xe[i + 1]), None]
        ys += [float(ye[j + 1]), float(ye[j + 1]), None]
    return xs, ys


def _xy(p: Any) -> str:
    return "(" + ", ".join(fmt_num(v) for v in p) + ") m"


def _pct(frac: Any) -> str:
    f = num(frac)
    return "n/a" if f is None else f"{fmt_num(100.0 * f, 3)} %"


def _flight_time_text(m: _Map) -> tuple[str, str]:
    """The map's flight time (value, where it comes from)."""
    ft = m.s.get("map_flight_time_s")
    choice = dig(m.run.config, "divert", "flight_time_s")
    if ft == "free":
        lo, hi = num(dig(m.s, "flight_time_s", "min")), num(dig(m.s, "flight_time_s", "max"))
        rng = f"; chosen {fmt_num(lo)}–{fmt_num(hi)} s" if lo is not None else ""
        return "free", f"each site searches its own{rng}"
    if choice == "nominal":
        if dig(m.s, "divert_state", "source") != "given":
            return fmt_qty(ft, "s"), "the nominal descent's time to go"
        if dig(m.run.config, "guidance", "flight_time_s") == "free":
            return fmt_qty(ft, "s"), "free-time optimum of the descent from the given state"
        return fmt_qty(ft, "s"), "guidance.flight_time_s − divert.time_s"
    return fmt_qty(ft, "s"), "divert.flight_time_s, every site"


# --------------------------------------------------------------------------- headline


def headline(m: _Map) -> str:
    """The verdict: reachable sites found or not, the cheapest one, the target's cell."""
    s = m.s
    n, k = m.n, m.k
    counts = s.get("status_counts") or {}
    if k:
        state = "pass"
        title = f"{k} of {n} candidate sites reachable ({_pct(k / n)})"
    else:
        state = "fail"
        title = f"No reachable site: none of the {n} candidate sites can be reached"
    notes = []
    if m.cheapest is not None:
        c = m.cheapest
        notes.append(
            f"Cheapest reachable site {_xy([c.get('x_m'), c.get('y_m')])}: "
            f"{fmt_qty(c.get('fuel_kg'), 'kg')} of propellant, flight time "
            f"{fmt_qty(c.get('flight_time_s'), 's')}."
        )
    cell, dist = m.target_cell()
    if cell is not None and m.target is not None:
        where = (
            f"target site {_xy(m.target[:2])}"
            if m.at_target(dist)
            else f"map site nearest the target site {_xy(m.target[:2])}, at "
            f"{_xy([cell.get('x_m'), cell.get('y_m')])} ({fmt_len(dist)} from it)"
        )
        fuel = num(cell.get("fuel_kg"))
        if fuel is not None:
            extra = ""
            best = num(dig(m.cheapest or {}, "fuel_kg"))
            if best is not None and fuel - best > 0:
                extra = f"; the cheapest site saves {fmt_qty(fuel - best, 'kg')}"
            notes.append(f"The {where}: reachable, {fmt_qty(fuel, 'kg')}{extra}.")
        else:
            notes.append(f"The {where}: not reachable ({cell.get('status', '?')}).")
    unsafe = int((m.status == "unsafe").sum())
    if unsafe:
        notes.append(f"{unsafe} of the {n} sites lie on hazards (unsafe) and were not solved.")
    if not k and unsafe == n:
        notes.append("Every candidate site is on a hazard: widen or move the area.")
    elif not k:
        by = ", ".join(f"{name} {cnt}" for name, cnt in counts.items()) or "none recorded"
        notes.append(
            f"No solve gave a feasible plan (statuses: {by}): from this divert state the vehicle "
            "cannot land on any candidate within its limits and the map's flight time. Widen "
            "or move the area (divert.half_width_m, divert.center_m) or let every site choose "
            'its flight time (divert.flight_time_s = "free").'
        )
    if m.safe is not None:
        both = int((m.ok & m.safe).sum())
        notes.append(f"{both} of the reachable sites are safe on the hazard map.")
    if m.chosen is not None:
        notes.append(
            f"Chosen site {_xy([m.chosen.get('x_m'), m.chosen.get('y_m')])}"
            + (
                f": {fmt_qty(m.chosen.get('fuel_kg'), 'kg')}."
                if num(m.chosen.get("fuel_kg")) is not None
                else "."
            )
        )
    body = "".join(f'<p class="note">{esc(t)}</p>' for t in notes)
    return (
        f'<section class="verdict {state}" id="verdict" data-verdict="{state}">'
        f'<p class="title">{esc(title)}</p>{body}</section>'
    )


def key_numbers(m: _Map) -> list[tuple[str, str, str]]:
    """The key-number cards of a divert map: ``(label, value, hint)``."""
    s, cfg = m.s, m.run.config
    mass = num(dig(s, "divert_state", "mass_kg"))
    dry = num(dig(cfg, "vehicle", "dry_mass_kg"))
    left = f"of {fmt_qty(mass - dry, 'kg')} left at the divert time" if (
        mass is not None and dry is not None
    ) else ""  # fmt: skip
    out = [
        ("candidate sites", fmt_num(m.n), m.shape_text()),
        ("reachable", _pct(s.get("feasible_fraction", m.k / max(m.n, 1))),
         f"{s.get('feasible_sites', m.k)} of {s.get('sites', m.n)} sites"),
    ]  # fmt: skip
    c = m.cheapest
    if c is not None:
        d = ""
        if m.target is not None and num(c.get("x_m")) is not None:
            d = f"; {fmt_len(math.hypot(c['x_m'] - m.target[0], c['y_m'] - m.target[1]))} " \
                "from the target site"  # fmt: skip
        out.append(("cheapest site", _xy([c.get("x_m"), c.get("y_m")]), f"z = "
                    f"{fmt_qty(c.get('z_m'), 'm')}{d}"))  # fmt: skip
        out.append(("propellant, cheapest", fmt_qty(c.get("fuel_kg"), "kg"), left))
    else:
        out.append(("cheapest site", "none", "no site is reachable"))
    cell, dist = m.target_cell()
    if cell is not None:
        fuel = num(cell.get("fuel_kg"))
        value = fmt_qty(fuel, "kg") if fuel is not None else f"unreachable ({cell.get('status')})"
        hint = (
            f"site {_xy(m.target[:2])}"
            if m.at_target(dist) and m.target is not None
            else f"nearest map site, {fmt_len(dist)} from the target"
        )
        out.append(("propellant, target site", value, hint))
    lo, med, hi = (num(dig(s, "fuel_kg", k)) for k in ("min", "median", "max"))
    if lo is not None:
        out.append(("propellant range", f"{fmt_num(lo)}–{fmt_qty(hi, 'kg')}",
                    f"median {fmt_qty(med, 'kg')} over the reachable sites"))  # fmt: skip
    ft, ft_hint = _flight_time_text(m)
    out.append(("flight time", ft, ft_hint))
    out.append((
        "time per site", fmt_duration(s.get("time_per_site_s")),
        f"{fmt_duration(s.get('solve_time_s'))} for {m.n} sites in {s.get('chunks', '?')} "
        f"chunk(s) of {s.get('chunk_size', '?')} ({s.get('batching', '?')}, "
        f"{s.get('devices', '?')} device(s))",
    ))  # fmt: skip
    comp = num(s.get("compile_time_s"))
    if comp:
        out.append(
            (
                "compile time",
                fmt_duration(comp),
                "ahead of time, once per map (faster from the compilation cache)",
            )
        )
    elif comp == 0:
        out.append(("compile time", "on the workers", "Dask workers compile (not timed here)"))
    else:
        out.append(("compile time", "n/a", "not recorded"))  # fmt: skip
    return out


# --------------------------------------------------------------------------- plot


def _shown(m: _Map, p: list[float] | None) -> bool:
    """Whether the point ``p`` is drawn: inside the map's area widened by its span (a marker
    far off the map would shrink the map to a dot)."""
    if p is None:
        return False
    span = max(float(np.ptp(m.x)), float(np.ptp(m.y)), 1.0)
    return bool(
        m.x.min() - span <= p[0] <= m.x.max() + span
        and m.y.min() - span <= p[1] <= m.y.max() + span
    )


def _marks(m: _Map) -> list[tuple[str, str, list[float], str]]:
    """The marked points ``(key, label, position, hover line)`` the map has."""
    t_div = fmt_num(num(m.s.get("divert_time_s")) or 0.0)
    out = []
    cell, dist = m.target_cell()
    if m.target is not None:
        info = ""
        if cell is not None and m.at_target(dist):
            fuel = num(cell.get("fuel_kg"))
            info = f"propellant {fmt_qty(fuel, 'kg')}" if fuel is not None else (
                f"not reachable ({cell.get('status', '?')})"
            )  # fmt: skip
        out.append(("target", "target site", m.target, info))
    if m.lander is not None:
        out.append(("lander", f"lander at t = {t_div} s (ground position)", m.lander,
                    f"height {fmt_qty(m.lander[2], 'm')}"))  # fmt: skip
    for key, label, site in (("cheapest", "cheapest reachable site", m.cheapest),
                             ("chosen", "chosen site", m.chosen)):  # fmt: skip
        p = None if site is None else _xyz([site.get("x_m"), site.get("y_m")])
        if p is not None:
            fuel = num(site.get("fuel_kg"))
            out.append((key, label, p, "" if fuel is None else f"propellant {fmt_qty(fuel, 'kg')}"))
    return out


def _hover_reachable() -> str:
    return (
        "x = %{x:.4~g} m, y = %{y:.4~g} m<br>status converged<br>"
        "propellant %{customdata[0]:.4~g} kg<br>flight time %{customdata[1]:.4~g} s<br>"
        "peak thrust %{customdata[2]:.4~g} N<extra></extra>"
    )


def _unreachable_hover(name: str) -> str:
    xy = "x = %{x:.4~g} m, y = %{y:.4~g} m"
    return f"{xy}<br>status {esc(name)}<br>not reachable<extra></extra>"


def _legend_square(go: Any, name: str, color: str) -> Any:
    """A legend entry for a heat-map layer (heat maps have none of their own)."""
    return go.Scatter(x=[None], y=[None], mode="markers", name=name, hoverinfo="skip",
                      marker={"symbol": "square", "size": 12, "color": color,
                              "line": {"color": "#888", "width": 1}})  # fmt: skip


def _colorbar() -> dict[str, Any]:
    return {"title": {"text": "propellant [kg]", "side": "right"}, "len": 0.85}


def figure_map(m: _Map) -> tuple[Any, str]:
    """The interactive map of propellant over x/y and its caption."""
    import plotly.graph_objects as go

    fig = go.Figure()
    peak, ft = m.column("peak_thrust_N"), m.column("flight_time_s")
    vmin = float(np.nanmin(m.fuel[m.ok])) if m.k else 0.0
    vmax = float(np.nanmax(m.fuel[m.ok])) if m.k else 1.0
    if vmax <= vmin:
        vmax = vmin + 1e-9
    statuses = [st for st in dict.fromkeys(m.status) if st != "converged"]
    note = ""
    if m.grid is not None:
        ux, uy, cell = m.grid
        stride = max(1, math.ceil(math.sqrt(ux.size * uy.size / MAX_CELLS)))
        ix, iy = cell % ux.size, cell // ux.size
        keep = (ix % stride == 0) & (iy % stride == 0)
        sx, sy = ux[::stride], uy[::stride]
        rows, cols = iy[keep] // stride, ix[keep] // stride

        def layer(values: np.ndarray) -> np.ndarray:
            z = np.full((sy.size, sx.size), np.nan)
            z[rows, cols] = values[keep]
            return z

        for st in statuses:
            sel = (m.status == st).astype(float)
            z = np.where(sel > 0, 1.0, np.nan)
            grey = _GREYS.get(st, "#bdbdbd")
            fig.add_trace(go.Heatmap(
                x=sx, y=sy, z=layer(z), colorscale=[[0, grey], [1, grey]], showscale=False,
                hoverongaps=False, hovertemplate=_unreachable_hover(st), name=st,
            ))  # fmt: skip
            fig.add_trace(_legend_square(go, f"{st} ({int((m.status == st).sum())})", grey))
        if m.k:
            fuel = np.where(m.ok, m.fuel, np.nan)
            custom = np.stack([layer(fuel), layer(ft), layer(peak)], axis=-1)
            fig.add_trace(go.Heatmap(
                x=sx, y=sy, z=layer(fuel), customdata=custom, colorscale="Viridis",
                zmin=vmin, zmax=vmax, hoverongaps=False, colorbar=_colorbar(),
                hovertemplate=_hover_reachable(), name="reachable",
            ))  # fmt: skip
            if not m.ok.all():
                bx, by = boundary(sx, sy, layer(m.ok.astype(float)) == 1.0)
                fig.add_trace(go.Scatter(
                    x=bx, y=by, mode="lines", line={"color": "crimson", "width": 2},
                    name="reachable boundary", hoverinfo="skip", connectgaps=False,
                ))  # fmt: skip
        if m.safe is not None:
            bad = keep & ~m.safe
            fig.add_trace(go.Scatter(
                x=m.x[bad], y=m.y[bad], mode="markers", name=f"unsafe ({int((~m.safe).sum())})",
                marker={"symbol": "x-thin", "size": 7, "line": {"color": "black", "width": 1}},
                hoverinfo="skip",
            ))  # fmt: skip
        shown = int(keep.sum())
        if stride > 1:
            note = (
                f" One site in {stride} along x and along y is drawn ({shown} of {m.n}); "
                "divert_map.parquet has them all."
            )
    else:
        order = np.arange(m.n)
        if m.n > MAX_POINTS:
            order = np.unique(np.linspace(0, m.n - 1, MAX_POINTS).astype(int))
            note = f" {order.size} of {m.n} sites drawn, evenly spaced; divert_map.parquet has all."
        keep = np.zeros(m.n, dtype=bool)
        keep[order] = True
        size = 16 if order.size <= 100 else (11 if order.size <= 1000 else 7)
        for st in statuses:
            sel = keep & (m.status == st)
            grey = _GREYS.get(st, "#bdbdbd")
            fig.add_trace(go.Scatter(
                x=m.x[sel], y=m.y[sel], mode="markers",
                name=f"{st} ({int((m.status == st).sum())})",
                marker={"symbol": "square", "size": size - 2, "color": grey,
                        "line": {"color": "#777", "width": 1}},
                hovertemplate=_unreachable_hover(st),
            ))  # fmt: skip
        sel = keep & m.ok
        if sel.any():
            custom = np.stack([m.fuel[sel], ft[sel], peak[sel]], axis=1)
            fig.add_trace(go.Scatter(
                x=m.x[sel], y=m.y[sel], mode="markers", name=f"reachable ({m.k})",
                customdata=custom, hovertemplate=_hover_reachable(),
                marker={"size": size, "color": m.fuel[sel], "colorscale": "Viridis",
                        "cmin": vmin, "cmax": vmax, "colorbar": _colorbar(),
                        "line": {"color": "#333", "width": 1}},
            ))  # fmt: skip
        if m.safe is not None:
            bad = keep & ~m.safe
            fig.add_trace(go.Scatter(
                x=m.x[bad], y=m.y[bad], mode="markers", name=f"unsafe ({int((~m.safe).sum())})",
                marker={"symbol": "x-thin", "size": 9, "line": {"color": "black", "width": 1.5}},
                hoverinfo="skip",
            ))  # fmt: skip
    off = []
    for key, label, p, info in _marks(m):
        if not _shown(m, p):
            off.append(f"{label} {_xy(p[:2])}")
            continue
        fig.add_trace(go.Scatter(
            x=[p[0]], y=[p[1]], mode="markers", name=label, marker=_MARKERS[key],
            hovertemplate=f"{esc(label)}<br>x = %{{x:.4~g}} m, y = %{{y:.4~g}} m"
            f"{'<br>' + esc(info) if info else ''}<extra></extra>",
        ))  # fmt: skip
    fig.update_layout(
        xaxis={"title": {"text": "x [m] (landing-site frame)"}, "constrain": "domain"},
        yaxis={"title": {"text": "y [m]"}, "scaleanchor": "x", "scaleratio": 1},
        legend={"orientation": "h", "x": 0.0, "y": -0.14, "yanchor": "top"},
        margin={"l": 60, "r": 20, "t": 20, "b": 110}, plot_bgcolor="#ffffff",
    )  # fmt: skip
    caption = (
        "Propellant to land on each candidate site from the divert state; grey sites are not "
        "reachable (one shade per status). Hover a site for its status, propellant, flight "
        "time and peak thrust; click legend entries to hide them." + note
    )
    if off:
        caption += " Off the map (not drawn): " + "; ".join(off) + "."
    return fig, caption


# --------------------------------------------------------------------------- tables


def cheapest_table(m: _Map) -> str:
    """The :data:`N_CHEAPEST` reachable sites of least propellant."""
    if not m.k:
        return "<p>No site is reachable.</p>"
    idx = np.flatnonzero(m.ok)
    idx = idx[np.argsort(m.fuel[idx], kind="stable")][:N_CHEAPEST]
    z, ft, peak = m.column("z_m"), m.column("flight_time_s"), m.column("peak_thrust_N")
    rows = []
    for rank, i in enumerate(idx, start=1):
        d = (
            fmt_len(math.hypot(m.x[i] - m.target[0], m.y[i] - m.target[1]))
            if m.target is not None
            else "n/a"
        )
        row = [str(rank), fmt_num(m.x[i]), fmt_num(m.y[i]), fmt_num(z[i]), fmt_num(m.fuel[i]),
               fmt_num(ft[i]), fmt_num(peak[i]), d]  # fmt: skip
        if m.safe is not None:
            row.append("yes" if m.safe[i] else "no")
        rows.append(row)
    header = ["rank", "x [m]", "y [m]", "z [m]", "propellant [kg]", "flight time [s]",
              "peak thrust [N]", "from target"]  # fmt: skip
    header += ["safe"] if m.safe is not None else []
    return (
        table(header, rows, numeric=[True] * 8 + [False], attrs=' id="cheapest-sites"')
        + f"<p class='note'>The {len(idx)} reachable site(s) of least propellant, of {m.k}.</p>"
    )


def status_table(m: _Map) -> str:
    """Sites per status, their share, iterations and what the status means."""
    it = m.column("iterations")
    dual = m.column("dual_iterations")
    rows, classes = [], []
    names = list(dict.fromkeys(["converged", *m.status]))
    for name in names:
        sel = m.status == name
        cnt = int(sel.sum())
        if not cnt and name == "converged":
            rows.append([name, "0", "0 %", "-", "-", STATUS_MEANING[name]])
            classes.append(["", "fail", "", "", "", ""])
            continue
        med = fmt_num(float(np.nanmedian(it[sel]))) if np.isfinite(it[sel]).any() else "n/a"
        mx = fmt_num(int(np.nanmax(it[sel]))) if np.isfinite(it[sel]).any() else "n/a"
        dmax = (
            f"; dual ≤ {int(np.nanmax(dual[sel]))}"
            if np.isfinite(dual[sel]).any() and np.nanmax(dual[sel]) > 0
            else ""
        )
        rows.append([name, str(cnt), _pct(cnt / m.n), med, mx + dmax,
                     STATUS_MEANING.get(name, "see docs/divert.md")])  # fmt: skip
        classes.append(["", "pass" if name == "converged" else "", "", "", "", ""])
    return table(
        ["status", "sites", "share", "median iterations", "max iterations", "meaning"], rows,
        numeric=[False, True, True, True, True, False], cls=classes, attrs=' id="status-counts"',
    )  # fmt: skip


def state_table(m: _Map) -> str:
    """The divert state the map starts from, and the map's problem."""
    s, cfg = m.s, m.run.config
    st = s.get("divert_state") if isinstance(s.get("divert_state"), dict) else {}
    src = str(st.get("source", "?"))
    t = num(s.get("divert_time_s"))
    how = {
        "nominal descent": f"on the nominal descent at t = {fmt_num(t)} s (the open-loop plan "
        "of softlanding lunar for this configuration, re-integrated to the divert time)",
        "given": "given by divert.position_m, divert.velocity_mps and divert.mass_kg"
        + (f" at t = {fmt_num(t)} s" if t else ""),
    }.get(src, src)
    pos, vel = _xyz(st.get("position_m")), _xyz(st.get("velocity_mps"))
    mass, dry = num(st.get("mass_kg")), num(dig(cfg, "vehicle", "dry_mass_kg"))
    rows: list[list[str]] = [["state", how]]
    if pos is not None:
        rows.append(["position", _xy(pos)])
        if m.target is not None:
            rows.append(["height above the target site", fmt_qty(pos[2] - m.target[2], "m")])
            rows.append([
                "horizontal distance to the target site",
                fmt_len(math.hypot(pos[0] - m.target[0], pos[1] - m.target[1])),
            ])  # fmt: skip
    if vel is not None:
        rows.append(["velocity", "(" + ", ".join(fmt_num(v) for v in vel) + ") m/s, |v| = "
                     + fmt_qty(float(np.linalg.norm(vel)), "m/s")])  # fmt: skip
    if mass is not None:
        rows.append(["mass", fmt_qty(mass, "kg") + (
            f" ({fmt_qty(mass - dry, 'kg')} of propellant above the dry mass)"
            if dry is not None else ""
        )])  # fmt: skip
    ft, ft_hint = _flight_time_text(m)
    rows += [
        ["guidance", f"{s.get('guidance', '?')}, {s.get('objective', '?')} objective"],
        ["map flight time", f"{ft} ({ft_hint})"],
        ["candidate sites", f"{m.n}: {m.shape_text()}"],
    ]
    g, v = cfg.get("guidance") or {}, cfg.get("vehicle") or {}
    if isinstance(g, dict) and isinstance(v, dict) and v:
        rows.append(["thrust range", f"{fmt_num(v.get('min_thrust_N'))}–"
                     f"{fmt_qty(v.get('max_thrust_N'), 'N')}"])  # fmt: skip
        limits = [
            f"{lbl} {fmt_qty(g.get(key), unit)}"
            for key, lbl, unit in (
                ("pointing_limit_deg", "pointing", "deg"),
                ("glide_slope_deg", "glide slope", "deg"),
                ("max_speed_mps", "speed", "m/s"),
            )
            if g.get(key) is not None
        ]
        rows.append(["path limits", ", ".join(limits) if limits else "none"])
        rows.append(["guidance intervals N", fmt_num(g.get("steps"))])
    return table(["quantity", "value"], rows, attrs=' id="divert-state"')


def raw_files(m: _Map, page_dir: Path) -> str:
    """Links to the raw files, and the columns of the map table."""
    run = m.run
    items = []
    for name in ("divert_map.parquet", "summary.json", "config.json"):
        if run.has(name):
            extra = ""
            if name == "divert_map.parquet":
                extra = f" — {m.n} rows (one per site), {len(m.df.columns)} columns"
            items.append(f"<li>{file_link(page_dir, run.file(name))}{extra}</li>")
    cols = table(
        ["column", "type", "meaning"],
        [[c, str(m.df[c].dtype), COLUMN_MEANING.get(c, "")] for c in m.df.columns],
    )
    return (
        f"<ul>{''.join(items)}</ul>{cols}<p>Read the table with "
        '<code>pandas.read_parquet("divert_map.parquet")</code>; docs/divert.md describes '
        "every file.</p>"
    )


# --------------------------------------------------------------------------- page


def subtitle(m: _Map) -> str:
    s = m.s
    ft, _ = _flight_time_text(m)
    parts = [
        f"{m.n} candidate sites",
        f"{s.get('guidance', '?')} guidance, {s.get('objective', '?')} objective",
        f"flight time {ft}",
        f"divert at t = {fmt_qty(s.get('divert_time_s'), 's')} from the "
        f"{dig(s, 'divert_state', 'source', default='?')} state",
        f"{s.get('chunks', '?')} chunk(s) of {s.get('chunk_size', '?')}, "
        f"{s.get('batching', '?')} on {s.get('devices', '?')} device(s)",
    ]
    return esc("; ".join(parts))


def build(run: Run, page_dir: Path) -> Page:
    """The page of one divert map."""
    m = _Map(run)
    page = Page(title=f"Divert map · {run.name}", subtitle=subtitle(m), kind="divert_map")
    page.add(headline(m))
    page.section("Key numbers", cards(key_numbers(m)), "numbers")
    fig, caption = figure_map(m)
    page.section("Propellant to each site (interactive)",
                 plotly_div(fig, "divert-map", 680, caption), "map")  # fmt: skip
    page.section("Cheapest reachable sites", cheapest_table(m), "cheapest")
    page.section("Status of the solves", status_table(m), "statuses")
    page.section("Divert state and problem", state_table(m), "state")
    figs = [
        FigureRef(f.path, f.number, _FIG_CAPTION) if f.path.stem == "divert_map" else f
        for f in figure_refs(run.path)
    ]
    if figs:
        page.section("Figures", figure_gallery(figs), "report-figures")
    page.section(
        "Details",
        details("Configuration", key_value_table(run.config))
        + details("All summary values", key_value_table(run.summary))
        + details("Raw tables and files", raw_files(m, page_dir)),
        "details",
    )
    return page


def numbers_row(run: Run) -> dict[str, tuple[float | None, str]]:
    """Comparable numbers of a divert map, for side-by-side pages: label -> (value, unit)."""
    s = run.summary
    frac = num(s.get("feasible_fraction"))
    per = num(s.get("time_per_site_s"))
    return {
        "sites": (num(s.get("sites")), "-"),
        "reachable sites": (num(s.get("feasible_sites")), "-"),
        "reachable fraction": (None if frac is None else 100.0 * frac, "%"),
        "propellant, cheapest site": (num(dig(s, "cheapest_site", "fuel_kg")), "kg"),
        "propellant, target site": (num(dig(s, "target_site_cell", "fuel_kg")), "kg"),
        "propellant, median": (num(dig(s, "fuel_kg", "median")), "kg"),
        "time per site": (None if per is None else 1e3 * per, "ms"),
        "compile time": (num(s.get("compile_time_s")), "s"),
    }


_FIG_CAPTION = (
    "Divert map: propellant to land on each candidate site (unreachable sites grey, the "
    "reachable boundary in red), with the target site (star), the lander's ground position at "
    "the divert time (triangle) and the cheapest reachable site (circle)."
)

__all__ = [
    "boundary",
    "build",
    "figure_map",
    "grid_index",
    "is_divert_map",
    "key_numbers",
    "numbers_row",
]
