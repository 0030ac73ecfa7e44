"""Figure of a divert map (issue 14): propellant to each site, unreachable sites masked.

:func:`divert_map_figure` takes the map table (:data:`softlanding.lunar.divert.COLUMNS`) and
its ``summary.json`` dict and returns a stand-alone matplotlib ``Figure`` (Agg; nothing shown):

* a regular grid is drawn as a heat map of ``fuel_kg`` (cells centred on the sites), a list of
  sites as coloured points; unreachable sites are grey;
* the reachable boundary: the 0.5 contour of the feasible indicator (grids of at least 2 x 2);
* markers: the target site in force (star), the lander's ground position at the divert time
  (triangle, when inside the plotted area or near it) and the cheapest reachable site (circle);
* with a hazard mask (``hazard``: a boolean "safe" column over the rows), unsafe sites are
  hatched with a cross.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure


def grid_shape(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The unique x and y of a full row-major grid (x fastest), or None for other site sets."""
    ux, uy = np.unique(x), np.unique(y)
    if ux.size * uy.size != x.size or x.size < 2:
        return None
    if not (np.array_equal(x, np.tile(ux, uy.size)) and np.array_equal(y, np.repeat(uy, ux.size))):
        return None
    return ux, uy


def divert_map_figure(table: Any, summary: dict[str, Any], hazard: Any = None) -> Figure:
    """The divert map's figure (module docstring)."""
    x = table["x_m"].to_numpy(dtype=float)
    y = table["y_m"].to_numpy(dtype=float)
    ok = table["feasible"].to_numpy(dtype=bool)
    fuel = table["fuel_kg"].to_numpy(dtype=float)
    fig = Figure(figsize=(7.2, 6.0), layout="constrained")
    ax = fig.add_subplot()
    grid = grid_shape(x, y)
    grey = ListedColormap(["0.82"])
    vmin = float(np.nanmin(fuel)) if ok.any() else 0.0
    vmax = float(np.nanmax(fuel)) if ok.any() else 1.0
    if vmax <= vmin:
        vmax = vmin + 1e-9
    if grid is not None:
        ux, uy = grid
        shape = (uy.size, ux.size)
        F = np.ma.masked_invalid(np.where(ok, fuel, np.nan).reshape(shape))
        bad = np.ma.masked_where(ok.reshape(shape), np.ones(shape))
        ax.pcolormesh(ux, uy, bad, cmap=grey, shading="nearest", vmin=0, vmax=1)
        mesh = ax.pcolormesh(ux, uy, F, cmap="viridis", shading="nearest", vmin=vmin, vmax=vmax)
        if ux.size >= 2 and uy.size >= 2 and ok.any() and not ok.all():
            ax.contour(ux, uy, ok.reshape(shape).astype(float), levels=[0.5], colors="crimson",
                       linewidths=1.6)  # fmt: skip
            what = "safe and reachable" if hazard is not None else "reachable"
            ax.plot([], [], color="crimson", lw=1.6, label=f"{what} boundary")
        if hazard is not None and ux.size >= 2 and uy.size >= 2:
            unsafe = ~np.asarray(hazard, dtype=bool).reshape(shape)
            ax.contourf(ux, uy, unsafe.astype(float), levels=[0.5, 1.5], colors="none",
                        hatches=["xx"])  # fmt: skip
        elif hazard is not None:  # one row or column of sites: no area to hatch
            unsafe = ~np.asarray(hazard, dtype=bool)
            ax.scatter(x[unsafe], y[unsafe], marker="x", c="k", s=14, label="hazard")
    else:
        ax.scatter(x[~ok], y[~ok], c="0.7", s=18, marker="s", label="unreachable")
        mesh = ax.scatter(x[ok], y[ok], c=fuel[ok], cmap="viridis", s=24, vmin=vmin, vmax=vmax)
        if hazard is not None:
            unsafe = ~np.asarray(hazard, dtype=bool)
            ax.scatter(x[unsafe], y[unsafe], marker="x", c="k", s=14, label="hazard")
    if ok.any():
        fig.colorbar(mesh, ax=ax, label="propellant to land there [kg]")
    span = max(np.ptp(x), np.ptp(y), 1.0)

    def near(p: Any) -> bool:  # a marker far off the map would shrink the map to a strip
        return bool(x.min() - span <= p[0] <= x.max() + span) and bool(
            y.min() - span <= p[1] <= y.max() + span
        )

    site = summary.get("target_site_m")
    if site is not None and near(site):
        ax.plot(site[0], site[1], marker="*", ms=15, mfc="gold", mec="k", ls="none",
                label="target site")  # fmt: skip
    state = summary.get("divert_state") or {}
    pos = state.get("position_m")
    if pos is not None and near(pos):
        ax.plot(pos[0], pos[1], marker="^", ms=10, mfc="white", mec="k", ls="none",
                label=f"lander at t = {summary.get('divert_time_s', 0):g} s")  # fmt: skip
    best = summary.get("cheapest_site")
    if best is not None:
        ax.plot(best["x_m"], best["y_m"], marker="o", ms=9, mfc="none", mec="red", mew=2,
                ls="none", label=f"cheapest reachable ({best['fuel_kg']:.2f} kg)")  # fmt: skip
    chosen = summary.get("chosen_site")
    if chosen is not None:
        ax.plot(chosen["x_m"], chosen["y_m"], marker="P", ms=11, mfc="tab:orange", mec="k",
                ls="none", label="chosen site")  # fmt: skip
    n, k = len(ok), int(ok.sum())
    ax.set_title(
        summary.get("title")
        or f"Divert map: {k} of {n} sites reachable ({100 * k / max(n, 1):.0f} %), "
        f"{summary.get('objective', '')} objective",
        fontsize=10,
    )
    ax.set_xlabel("x [m] (landing-site frame)")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper right", fontsize=8, framealpha=0.85)
    return fig
