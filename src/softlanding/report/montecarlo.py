"""The page of a Monte Carlo campaign (``softlanding montecarlo``).

Reads ``summary.json``, ``campaign.json``, ``campaign.toml`` (when present) and
``runs.parquet`` (as written by :func:`softlanding.montecarlo.runner.run_campaign`) and, for
units and descriptions, the campaign's adapter. The page holds: the success rate (with its
95 % Wilson interval) and the failures per criterion; the touchdown scatter; a histogram and
an empirical CDF of every outcome (every variant overlaid) with its criterion bounds; the
worst runs of each criterion with the exact command that replays each one; the dispersions;
the campaign's figures; details on demand.

Its size does not grow with the number of runs beyond a bound: histograms are binned here,
a CDF is drawn through at most :data:`CDF_POINTS` order statistics, and the scatter shows at
most :data:`SCATTER_POINTS` runs (every failure first).
"""

from __future__ import annotations

import math
import shlex
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.core.errors import InputError
from softlanding.report.captions import figure_refs
from softlanding.report.page import (
    Page,
    Raw,
    details,
    esc,
    figure_gallery,
    file_link,
    fmt_duration,
    fmt_num,
    fmt_qty,
    humanize,
    key_value_table,
    plotly_div,
    table,
)
from softlanding.report.run import Run, dig, num

#: Most order statistics drawn per CDF curve.
CDF_POINTS = 1000
#: Most runs drawn in the touchdown scatter (all failures first, then evenly spaced successes).
SCATTER_POINTS = 5000
#: Bins of the outcome histograms.
BINS = 40
#: Worst runs listed per criterion and variant.
N_WORST = 5
_VARIANT_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#9467bd")


def is_campaign(run: Run) -> bool:
    """A Monte Carlo run folder (``runs.parquet`` or ``campaign.json`` beside the summary)."""
    return run.has("runs.parquet") or run.has("campaign.json") or "success_rate" in run.summary


class _Campaign:
    """What the page needs of a campaign folder, read once."""

    def __init__(self, run: Run) -> None:
        run.require("runs.parquet", "campaign.json", why="a Monte Carlo run folder")
        import pandas as pd

        self.run = run
        try:
            self.df = pd.read_parquet(run.file("runs.parquet"))
        except (OSError, ValueError) as exc:
            raise InputError(
                run.field, f"{run.file('runs.parquet')}: cannot be read: {exc}"
            ) from None
        import json

        self.meta = json.loads(run.file("campaign.json").read_text())
        self.ref = str(self.meta.get("vehicle", run.summary.get("vehicle", "?")))
        self.adapter = _adapter(self.ref)
        s = run.summary
        self.variants: tuple[str, ...] = tuple(s.get("success_rate_by_variant", {}) or ())
        self.criteria: dict[str, dict[str, float]] = {
            k: v
            for k, v in (s.get("criteria") or {}).items()
            if k != "status" and isinstance(v, dict)
        }

    def column(self, outcome: str, variant: str | None = None) -> str:
        if not self.variants:
            return outcome
        return f"{variant or self.variants[0]}_{outcome}"

    def unit(self, outcome: str) -> str:
        if self.adapter is not None:
            try:
                return self.adapter.outcome(outcome).unit
            except KeyError:
                pass
        return ""

    def description(self, outcome: str) -> str:
        if self.adapter is not None:
            try:
                return self.adapter.outcome(outcome).description
            except KeyError:
                pass
        return ""

    def outcomes(self) -> list[str]:
        """Base outcome names with statistics (order of the adapter, else of the summary)."""
        if self.adapter is not None:
            return [o.name for o in self.adapter.outcomes if o.stats]
        names = []
        for col in self.run.summary.get("percentiles", {}):
            base = col
            for v in self.variants:
                if col.startswith(f"{v}_"):
                    base = col[len(v) + 1 :]
            if base not in names:
                names.append(base)
        return names

    def success(self, variant: str | None = None) -> np.ndarray:
        col = (
            "success"
            if not self.variants or variant in (None, self.variants[0])
            else (f"success_{variant}")
        )
        if col not in self.df:
            col = "success"
        return self.df[col].to_numpy(dtype=bool)

    def vehicle(self) -> str:
        from softlanding.montecarlo.runner import vehicle_name

        return vehicle_name(self.ref)

    def replay_command(self, k: int) -> str:
        """The command that replays run ``k`` (prints its table row, writes nothing)."""
        toml = self.run.file("campaign.toml")
        veh = shlex.quote(self.vehicle())
        if toml.is_file():
            return f"softlanding montecarlo {veh} --config {shlex.quote(str(toml))} --replay {k}"
        return f"softlanding montecarlo {veh} --config campaign.toml --replay {k}"


def _adapter(ref: str) -> Any | None:
    try:
        from softlanding.montecarlo.adapter import load_adapter

        return load_adapter(ref)
    except (InputError, ImportError, AttributeError):
        return None


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial proportion ``k / n``."""
    if n <= 0:
        return (math.nan, math.nan)
    p = k / n
    den = 1.0 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, mid - half), min(1.0, mid + half))


def _bound_text(b: dict[str, float], unit: str) -> str:
    parts = []
    if b.get("min") is not None:
        parts.append(f"≥ {fmt_qty(b['min'], unit)}")
    if b.get("max") is not None:
        parts.append(f"≤ {fmt_qty(b['max'], unit)}")
    return " and ".join(parts) or "no bound"


def _violates(values: np.ndarray, b: dict[str, float]) -> np.ndarray:
    v = np.asarray(values, dtype=float)
    bad = ~np.isfinite(v)
    if b.get("min") is not None:
        bad |= v < b["min"]
    if b.get("max") is not None:
        bad |= v > b["max"]
    return bad


# --------------------------------------------------------------------------- headline


def variant_grid_table(grid: dict[str, Any], runs: int) -> str:
    """Success rates of a variant grid (rows by columns, e.g. controllers by plant cases)."""
    cols = [str(x) for x in grid["columns"]]
    labels = grid.get("labels") or {}
    rows, classes = [], []
    for r, rates in zip(grid["rows"], grid["success_rate"], strict=False):
        vals = [num(x) for x in rates]
        rows.append([str(r)] + [("-" if x is None else f"{fmt_num(100 * x, 4)} %") for x in vals])
        classes.append([""] + ["pass" if x == 1.0 else ("fail" if (x or 0) < 0.9 else "")
                               for x in vals])  # fmt: skip
    tab = table(["controller"] + cols, rows, numeric=[False] + [True] * len(cols), cls=classes)
    legend = "; ".join(f"<code>{esc(c)}</code>: {esc(str(labels.get(c, c)))}" for c in cols)
    return (
        f"<p class='note'>Success rate of every controller on every plant case, the same "
        f"{runs} dispersed cases in every cell.</p>{tab}<p class='note'>{legend}.</p>"
    )


def headline(c: _Campaign, ident: str = "verdict") -> str:
    """Success rate, its interval, per-variant rates and failures per criterion."""
    s = c.run.summary
    n, k = int(s.get("runs", len(c.df))), int(s.get("successes", 0))
    rate = num(s.get("success_rate")) or 0.0
    lo, hi = wilson(k, n)
    ok_status = (s.get("criteria") or {}).get("status") or []
    state = "pass" if k == n else ("fail" if rate < 0.9 else "none")
    by = s.get("success_rate_by_variant") or {}
    lines = ""
    grid = s.get("variant_grid")
    if isinstance(grid, dict) and grid.get("rows") and grid.get("columns"):
        lines = variant_grid_table(grid, n)
    elif by:
        lines = "<p class='note'>By variant (same dispersed cases): " + esc(", ".join(
            f"{v} {fmt_num(100 * r, 4)} %" for v, r in by.items()
        )) + ".</p>"  # fmt: skip
    rows, classes = [], []
    status_col = c.column("status")
    names = c.adapter.status_names if c.adapter is not None else {}
    if status_col in c.df:
        ok_codes = [code for code, name in names.items() if name in ok_status]
        bad = int((~np.isin(c.df[status_col].to_numpy(), ok_codes)).sum()) if ok_codes else 0
        rows.append(["status", f"in {{{', '.join(ok_status)}}}", str(bad), ""])
        classes.append(["", "", "fail" if bad else "pass", ""])
    for name, b in c.criteria.items():
        col = c.column(name)
        if col not in c.df:
            continue
        vals = c.df[col].to_numpy(dtype=float)
        bad = _violates(vals, b)
        worst = ""
        if np.isfinite(vals).any():
            worst = fmt_qty(np.nanmax(vals) if b.get("max") is not None else np.nanmin(vals),
                            c.unit(name))  # fmt: skip
        rows.append([humanize(name), _bound_text(b, c.unit(name)), str(int(bad.sum())), worst])
        classes.append(["", "", "fail" if bad.any() else "pass", ""])
    tab = table(
        ["criterion", "success bound", "runs failing it", "worst value"], rows,
        numeric=[False, False, True, True], cls=classes,
    )  # fmt: skip
    primary = f" ({c.variants[0]})" if c.variants else ""
    return (
        f'<section class="verdict {state}" id="{esc(ident)}" data-verdict="campaign">'
        f'<p class="title">Success rate{esc(primary)}: {fmt_num(100 * rate, 4)} % '
        f"({k} of {n} runs)</p>"
        f'<p class="note">95 % confidence interval (Wilson) {fmt_num(100 * lo, 3)} – '
        f"{fmt_num(100 * hi, 3)} %. A run succeeds when its status is ok and it meets every "
        f"criterion below.</p>{lines}{tab}</section>"
    )


# --------------------------------------------------------------------------- plots


def figure_scatter(c: _Campaign) -> Any | None:
    """Touchdown errors of the runs (failures red), criterion circle; hover: run and replay."""
    import plotly.graph_objects as go

    if c.adapter is None or c.adapter.scatter is None:
        return None
    xcol, ycol = (c.column(n) for n in c.adapter.scatter)
    if xcol not in c.df or ycol not in c.df:
        return None
    ok = c.success()
    order = np.concatenate([np.flatnonzero(~ok), np.flatnonzero(ok)])
    n_fail = int((~ok).sum())
    if order.size > SCATTER_POINTS:
        keep_ok = max(SCATTER_POINTS - n_fail, 0)
        succ = np.flatnonzero(ok)
        pick = succ[np.linspace(0, succ.size - 1, keep_ok).astype(int)] if keep_ok else succ[:0]
        order = np.concatenate([np.flatnonzero(~ok)[:SCATTER_POINTS], pick])
    fig = go.Figure()
    runs = c.df["run"].to_numpy()
    for sel, name, color, sym in ((ok, "success", "#2ca02c", "circle"),
                                  (~ok, "failure", "#d62728", "x")):  # fmt: skip
        idx = order[sel[order]]
        fig.add_trace(go.Scattergl(
            x=c.df[xcol].to_numpy()[idx], y=c.df[ycol].to_numpy()[idx], mode="markers",
            name=f"{name} ({int(sel.sum())})", customdata=runs[idx],
            marker={"color": color, "symbol": sym, "size": 5 if name == "success" else 7},
            hovertemplate="run %{customdata}<br>(%{x:.4g}, %{y:.4g}) m<br>replay: softlanding "
            f"montecarlo {esc(c.vehicle())} --config campaign.toml --replay %{{customdata}}"
            "<extra></extra>",
        ))  # fmt: skip
    radius = dig(c.criteria, c.adapter.radius_outcome or "", "max")
    if num(radius) is not None:
        th = np.linspace(0, 2 * np.pi, 121)
        fig.add_trace(go.Scatter(
            x=radius * np.cos(th), y=radius * np.sin(th), mode="lines",
            name=f"criterion {fmt_num(radius)} m", line={"color": "black", "dash": "dash"},
            hoverinfo="skip",
        ))  # fmt: skip
    fig.update_layout(
        xaxis_title=humanize(c.adapter.scatter[0]), yaxis_title=humanize(c.adapter.scatter[1]),
        yaxis={"scaleanchor": "x", "scaleratio": 1}, margin={"l": 60, "r": 20, "t": 20, "b": 50},
    )  # fmt: skip
    return fig


def figure_outcome(c: _Campaign, name: str) -> Any | None:
    """Histogram and empirical CDF of one outcome, every variant, criterion bounds marked."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    variants = c.variants or (None,)
    data = []
    for v in variants:
        col = c.column(name, v)
        if col in c.df:
            vals = c.df[col].to_numpy(dtype=float)
            data.append((v, vals[np.isfinite(vals)], int((~np.isfinite(vals)).sum())))
    if not data or not any(d[1].size for d in data):
        return None
    unit = c.unit(name)
    fig = make_subplots(rows=1, cols=2, subplot_titles=("histogram", "empirical CDF"))
    allv = np.concatenate([d[1] for d in data])
    lo, hi = float(allv.min()), float(allv.max())
    if hi <= lo:
        lo, hi = lo - 0.5 * max(abs(lo), 1e-12), hi + 0.5 * max(abs(hi), 1e-12)
    edges = np.linspace(lo, hi, BINS + 1)
    for i, (v, vals, _) in enumerate(data):
        label = v or "runs"
        color = _VARIANT_COLORS[i % len(_VARIANT_COLORS)]
        counts, _ = np.histogram(vals, edges)
        fig.add_trace(go.Bar(
            x=0.5 * (edges[1:] + edges[:-1]), y=counts, width=np.diff(edges), name=label,
            marker_color=color, opacity=0.6 if len(data) > 1 else 0.85, legendgroup=label,
            customdata=np.stack([edges[:-1], edges[1:]], axis=1),
            hovertemplate=f"{esc(label)}: %{{y}} runs in [%{{customdata[0]:.4g}}, "
            "%{customdata[1]:.4g})<extra></extra>",
        ), row=1, col=1)  # fmt: skip
        s = np.sort(vals)
        n = s.size
        if n:
            if n > CDF_POINTS:
                k = np.unique(np.linspace(0, n - 1, CDF_POINTS).astype(int))
                xs, ys = s[k], (k + 1) / n
            else:
                xs, ys = s, np.arange(1, n + 1) / n
            fig.add_trace(go.Scatter(
                x=xs, y=ys, mode="lines", line={"shape": "hv", "color": color}, name=label,
                legendgroup=label, showlegend=False,
                hovertemplate=f"{esc(label)}: P(X ≤ %{{x:.4g}}) = %{{y:.3f}}<extra></extra>",
            ), row=1, col=2)  # fmt: skip
    b = c.criteria.get(name, {})
    for side in ("min", "max"):
        if b.get(side) is not None:
            for col in (1, 2):
                fig.add_vline(x=b[side], line={"color": "#b00020", "dash": "dash"}, row=1, col=col)
            fig.add_annotation(x=b[side], y=1.0, yref="paper", text=f"criterion {side}",
                               showarrow=False, font={"color": "#b00020", "size": 10},
                               yanchor="bottom")  # fmt: skip
    xt = f"{humanize(name)}" + (
        "" if "[" in humanize(name) or not unit or unit == "-" else f" [{unit}]"
    )
    fig.update_xaxes(title_text=xt)
    fig.update_yaxes(title_text="runs", row=1, col=1)
    fig.update_yaxes(title_text="fraction of runs", range=[0, 1.02], row=1, col=2)
    fig.update_layout(barmode="overlay", margin={"l": 60, "r": 20, "t": 40, "b": 50})
    return fig


def outcomes_table(c: _Campaign) -> str:
    """p50/p95/p99/max/mean/NaN of every outcome and variant, with units."""
    rows = []
    pct = c.run.summary.get("percentiles") or {}
    for name in c.outcomes():
        for v in c.variants or (None,):
            d = pct.get(c.column(name, v))
            if not isinstance(d, dict):
                continue
            unit = c.unit(name)
            rows.append(
                [name, v or "", unit]
                + [fmt_num(d.get(k)) for k in ("p50", "p95", "p99", "max", "mean")]
                + [str(d.get("nan", 0))]
            )
    return table(
        ["outcome", "variant", "unit", "p50", "p95", "p99", "max", "mean", "NaN"], rows,
        numeric=[False, False, False, True, True, True, True, True, True],
    )  # fmt: skip


def worst_runs(c: _Campaign) -> str:
    """The worst runs of each criterion (and variant), each with its replay command."""
    from softlanding.montecarlo.config import Bound
    from softlanding.montecarlo.stats import worst_runs as _worst

    blocks = []
    for name, b in c.criteria.items():
        bound = Bound(**{k: v for k, v in b.items() if k in ("min", "max")})
        for v in c.variants or (None,):
            col = c.column(name, v)
            if col not in c.df:
                continue
            rows, classes = [], []
            for w in _worst(c.df, col, bound, N_WORST):
                val = w["value"]
                bad = bool(_violates(np.array([np.nan if val is None else val]), b)[0])
                rows.append(
                    [
                        str(w["run"]),
                        fmt_qty(val, c.unit(name)),
                        "FAIL" if bad else "pass",
                        Raw(f'<code class="cmd">{esc(c.replay_command(w["run"]))}</code>'),
                    ]
                )
                classes.append(["", "", "fail" if bad else "pass", ""])  # fmt: skip
            title = f"{humanize(name)} {_bound_text(b, c.unit(name))}" + (f" — {v}" if v else "")
            blocks.append(f"<h3>{esc(title)}</h3>" + table(
                ["run", "value", "criterion", "replay (prints the run's row, writes nothing)"],
                rows, numeric=[True, True, False, False], cls=classes,
            ))  # fmt: skip
    note = ""
    if not c.run.has("campaign.toml"):
        note = (
            "<p class='note'>This run folder predates <code>campaign.toml</code>: save the "
            "configuration under <em>Details</em> as <code>campaign.toml</code> to replay.</p>"
        )
    return note + "".join(blocks) if blocks else "<p>No criteria set.</p>"


def dispersions_table(c: _Campaign) -> str:
    """Every dispersed input: distribution, centre, sigma or bounds, unit and meaning."""
    rows = []
    for name, d in (c.run.summary.get("dispersions") or {}).items():
        unit, desc = "", ""
        if c.adapter is not None:
            try:
                p = c.adapter.parameter(name)
                unit, desc = p.unit, p.description
            except KeyError:
                pass
        dist = str(d.get("dist"))
        spec = ""
        if dist == "normal":
            spec = f"σ = {fmt_qty(d.get('sigma'), unit)}"
            lo, hi = d.get("low"), d.get("high")
            if lo is not None or hi is not None:
                left = f"[{fmt_num(lo)}" if lo is not None else "(-∞"
                right = f"{fmt_num(hi)}]" if hi is not None else "∞)"
                spec += f", truncated to {left}, {right}"
        elif dist == "uniform":
            spec = f"[{fmt_num(d.get('low'))}, {fmt_num(d.get('high'))}] {unit}"
        rows.append([name, dist, fmt_qty(d.get("center"), unit), spec, desc])
    rows.sort(key=lambda r: (r[1] == "fixed", r[0]))
    return table(["parameter", "distribution", "centre", "spread", "meaning"], rows)


# --------------------------------------------------------------------------- page


def subtitle(c: _Campaign) -> str:
    s = c.run.summary
    t = s.get("timing") or {}
    parts = [
        f"{s.get('runs', len(c.df))} runs", f"seed {s.get('seed', '?')}",
        f"chunk size {s.get('chunk_size', '?')} on {s.get('devices', '?')} device(s)",
        f"{s.get('executor', '?')} executor",
        f"wall {fmt_duration(t.get('wall_s'))}",
        f"campaign hash {str(s.get('campaign_hash', '?'))[:12]}",
    ]  # fmt: skip
    return esc("; ".join(parts))


def build(run: Run, page_dir: Path) -> Page:
    """The page of one Monte Carlo campaign."""
    c = _Campaign(run)
    page = Page(
        title=f"Monte Carlo campaign · {c.vehicle()} · {run.name}", subtitle=subtitle(c),
        kind="montecarlo",
    )  # fmt: skip
    page.add(headline(c))
    scatter = figure_scatter(c)
    if scatter is not None:
        shown = min(len(c.df), SCATTER_POINTS)
        page.section(
            "Touchdown dispersion (interactive)",
            plotly_div(
                scatter, "scatter", 560,
                f"{shown} of {len(c.df)} runs shown (every failure first). Hover a point for its "
                "run index and the command that replays it.",
            ),
            "dispersion",
        )  # fmt: skip
    parts = []
    for name in c.outcomes():
        fig = figure_outcome(c, name)
        if fig is None:
            continue
        desc = c.description(name)
        parts.append(plotly_div(fig, f"dist-{name}", 330, f"{name}: {desc}." if desc else name))
    page.section(
        "Outcomes: distributions and CDFs",
        outcomes_table(c) + "".join(parts),
        "outcomes",
    )
    page.section("Worst runs", worst_runs(c), "worst")
    page.section("Dispersions", dispersions_table(c), "dispersions")
    figs = figure_refs(run.path)
    if figs:
        page.section("Figures", figure_gallery(figs), "report-figures")
    toml = run.file("campaign.toml")
    cfg_text = toml.read_text() if toml.is_file() else _toml_of(c)
    counts = run.summary.get("status_counts_by_variant") or {
        "": run.summary.get("status_counts") or {}
    }
    status_rows = [[v or "all", k, str(n)] for v, cnt in counts.items() for k, n in cnt.items()]
    files = "".join(
        f"<li>{file_link(page_dir, run.file(n))}</li>"
        for n in ("runs.parquet", "summary.json", "summary.md", "campaign.json", "campaign.toml")
        if run.has(n)
    )
    page.section(
        "Details",
        details("Status counts", table(["variant", "status", "runs"], status_rows,
                                       numeric=[False, False, True]))
        + details("Configuration (campaign.toml)", f"<pre>{esc(cfg_text)}</pre>")
        + details("All summary values", key_value_table(run.summary, skip=("percentiles", "worst")))
        + details(
            "Raw tables and files",
            f"<ul>{files}</ul><p>One row per run (inputs, outcomes, success flags); read it "
            "with <code>pandas.read_parquet(\"runs.parquet\")</code>.</p>",
        ),
        "details",
    )  # fmt: skip
    return page


def _toml_of(c: _Campaign) -> str:
    from softlanding.io.config import dump_toml

    cfg = dict(c.meta.get("config") or {})
    cfg["criteria"] = {k: (v or {}) for k, v in (cfg.get("criteria") or {}).items()}
    return dump_toml(cfg)


def numbers_row(run: Run) -> dict[str, tuple[float | None, str]]:
    """Comparable numbers of a campaign, for side-by-side pages."""
    s = run.summary
    out: dict[str, tuple[float | None, str]] = {
        "runs": (num(s.get("runs")), "-"),
        "success rate": (
            None if num(s.get("success_rate")) is None else 100 * s["success_rate"],
            "%",
        ),
    }
    for v, r in (s.get("success_rate_by_variant") or {}).items():
        out[f"success rate, {v}"] = (100 * r, "%")
    for col, d in (s.get("percentiles") or {}).items():
        if isinstance(d, dict):
            out[f"{col} p95"] = (num(d.get("p95")), "")
    return out
