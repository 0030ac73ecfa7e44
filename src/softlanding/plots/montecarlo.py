"""Monte Carlo campaign figures: touchdown scatter, outcome histograms/CDFs, variant success.

Each function takes campaign results and returns a :class:`matplotlib.figure.Figure` (built
without pyplot, so it is safe headless and in threads); :func:`campaign_figures` writes them all.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.patches import Circle, Ellipse

#: Chi-square quantile (2 dof) of the covariance ellipse drawn on the scatter: 99 %.
CHI2_2DOF_99 = 9.210340371976184


def covariance_ellipse(x: np.ndarray, y: np.ndarray, chi2: float = CHI2_2DOF_99) -> Ellipse | None:
    """Ellipse ``(p - mu)^T S^-1 (p - mu) = chi2`` of the sample covariance ``S`` (None if < 3)."""
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return None
    pts = np.stack([x[ok], y[ok]])
    mu = pts.mean(axis=1)
    cov = np.cov(pts)
    w, v = np.linalg.eigh(cov)
    w = np.clip(w, 0.0, None)
    angle = np.degrees(np.arctan2(v[1, 1], v[0, 1]))
    width, height = 2.0 * np.sqrt(chi2 * w[1]), 2.0 * np.sqrt(chi2 * w[0])
    return Ellipse(tuple(mu), width, height, angle=angle, fill=False, color="tab:blue", lw=1.5)


def touchdown_scatter(
    x: np.ndarray,
    y: np.ndarray,
    success: np.ndarray,
    radius: float | None = None,
    title: str = "Touchdown dispersion",
) -> Figure:
    """Touchdown position errors, successes and failures, the success circle, a 99 % ellipse.

    Parameters
    ----------
    x, y : array, shape (N,)
        Touchdown position error, east and north [m].
    success : array of bool, shape (N,)
    radius : float, optional
        Radius of the success circle [m] (the miss-distance criterion).
    """
    fig = Figure(figsize=(6.0, 5.6), layout="constrained")
    ax = fig.add_subplot()
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    success = np.asarray(success, dtype=bool)
    ax.scatter(x[success], y[success], s=8, c="tab:green", label=f"success ({success.sum()})")
    ax.scatter(
        x[~success],
        y[~success],
        s=14,
        c="tab:red",
        marker="x",
        label=f"failure ({(~success).sum()})",
    )
    if radius is not None:
        ax.add_patch(
            Circle((0, 0), radius, fill=False, ls="--", color="k", label=f"criterion {radius:g} m")
        )
    ell = covariance_ellipse(x, y)
    if ell is not None:
        ell.set_label("99 % covariance ellipse")
        ax.add_patch(ell)
    ax.plot([0], [0], "k+", ms=12)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.set_xlabel("east error [m]")
    ax.set_ylabel("north error [m]")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return fig


def outcome_distribution(
    values: np.ndarray,
    label: str,
    unit: str,
    bound_min: float | None = None,
    bound_max: float | None = None,
) -> Figure:
    """Histogram and empirical CDF of one outcome, with its criterion bounds marked."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    fig = Figure(figsize=(9.0, 3.6), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    if v.size:
        ax1.hist(v, bins=max(10, min(60, int(np.sqrt(v.size)) * 2)), color="tab:blue", alpha=0.8)
        s = np.sort(v)
        ax2.step(s, np.arange(1, s.size + 1) / s.size, where="post")
        # percentile levels, labelled just outside the right edge (p95 below, p99 above its
        # line: the two are close)
        for p, va in ((50, "center"), (95, "top"), (99, "bottom")):
            ax2.axhline(p / 100, color="0.7", lw=0.8)
            ax2.text(
                1.01,
                p / 100,
                f"p{p}",
                transform=ax2.get_yaxis_transform(),
                ha="left",
                va=va,
                fontsize=7,
                color="0.35",
            )
    for b, name in ((bound_min, "min"), (bound_max, "max")):
        if b is not None:
            for ax in (ax1, ax2):
                ax.axvline(b, color="tab:red", ls="--", label=f"criterion {name} {b:g}")
    ax1.set_xlabel(f"{label} [{unit}]")
    ax1.set_ylabel("runs")
    ax2.set_xlabel(f"{label} [{unit}]")
    ax2.set_ylabel("fraction of runs")
    ax2.set_ylim(0, 1.02)
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    if bound_min is not None or bound_max is not None:
        ax2.legend(loc="lower right", fontsize=8)
    fig.suptitle(f"{label}: histogram and CDF ({v.size} runs)")
    return fig


def variant_success(rates: dict[str, float], runs: int, title: str = "Success rate") -> Figure:
    """Success rates of several controllers flown on the same dispersed cases, side by side."""
    fig = Figure(figsize=(5.0, 3.8), layout="constrained")
    ax = fig.add_subplot()
    names = list(rates)
    vals = [100.0 * rates[n] for n in names]
    bars = ax.bar(
        names, vals, color=["tab:green", "tab:orange", "tab:purple", "tab:gray"][: len(names)]
    )
    for b, v in zip(bars, vals, strict=True):
        ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.1f} %", ha="center", va="bottom")
    ax.set_ylim(0, 110)
    ax.set_ylabel(f"success rate [%] of {runs} runs")
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    return fig


def grid_success(grid: dict[str, Any], runs: int, title: str = "Success rate") -> Figure:
    """Success rates of a variant grid as grouped bars: one group per column (plant case),
    one bar per row (controller)."""
    rows, cols = list(grid["rows"]), list(grid["columns"])
    rates = np.asarray(grid["success_rate"], dtype=float) * 100.0
    fig = Figure(figsize=(max(5.0, 1.3 * len(cols) + 1.5), 4.0), layout="constrained")
    ax = fig.add_subplot()
    width = 0.8 / max(len(rows), 1)
    x = np.arange(len(cols))
    for i, r in enumerate(rows):
        bars = ax.bar(x + (i - (len(rows) - 1) / 2) * width, rates[i], width, label=r)
        for b, v in zip(bars, rates[i], strict=True):
            ax.text(b.get_x() + b.get_width() / 2, v + 1, f"{v:.0f}", ha="center",
                    va="bottom", fontsize=7)  # fmt: skip
    ax.set_xticks(x, cols)
    ax.set_ylim(0, 128)  # room above the 100 % bars for the legend
    ax.set_yticks(np.arange(0, 101, 20))
    ax.set_ylabel(f"success rate [%] of {runs} runs")
    ax.set_title(title)
    ax.legend(loc="upper center", fontsize=8, ncol=len(rows), frameon=False)
    ax.grid(axis="y", alpha=0.3)
    return fig


def campaign_figures(
    adapter: Any, df: pd.DataFrame, criteria: dict[str, Any], summary: dict[str, Any], figdir: Path
) -> list[Path]:
    """Write every figure the adapter asks for into ``figdir``; returns the paths."""
    figdir = Path(figdir)
    figdir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []

    def save(fig: Figure, name: str) -> None:
        p = figdir / name
        fig.savefig(p, dpi=110)
        paths.append(p)

    variants = adapter.variants or (None,)
    if adapter.scatter is not None:
        radius = None
        if adapter.radius_outcome and adapter.radius_outcome in criteria:
            radius = criteria[adapter.radius_outcome].max
        for i, v in enumerate(variants):
            xcol, ycol = (adapter.column(n, v) for n in adapter.scatter)
            ok = df["success"] if v is None or i == 0 else df[f"success_{v}"]
            title = "Touchdown dispersion" + (f" ({v})" if v else "")
            fig = touchdown_scatter(
                df[xcol].to_numpy(), df[ycol].to_numpy(), ok.to_numpy(), radius, title
            )
            save(fig, "touchdown_scatter.png" if i == 0 else f"touchdown_scatter_{v}.png")
    for name in adapter.histograms:
        o = adapter.outcome(name)
        b = criteria.get(name)
        fig = outcome_distribution(
            df[adapter.column(name)].to_numpy(),
            adapter.column(name),
            o.unit,
            b.min if b is not None else None,
            b.max if b is not None else None,
        )
        save(fig, f"dist_{name}.png")
    if "variant_grid" in summary:
        fig = grid_success(
            summary["variant_grid"],
            summary["runs"],
            "Success rate by controller and plant case (same dispersed cases)",
        )
        save(fig, "success_by_variant.png")
    elif adapter.variants:
        fig = variant_success(
            summary["success_rate_by_variant"],
            summary["runs"],
            "Success rate by variant (same dispersed cases)",
        )
        save(fig, "success_by_variant.png")
    return paths
