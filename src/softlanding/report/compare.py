"""Two runs side by side (``softlanding report DIR_A DIR_B``).

Both runs must be of one kind (two lunar runs, two quadrotor runs, two campaigns of one
vehicle). The page shows each run's verdict, their key numbers with the difference B - A, their
trajectories in one 3-D view and one set of time histories (campaigns: their outcome CDFs
overlaid), the configuration keys that differ, and links to each run's own page.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.core.errors import InputError
from softlanding.report import divert, lunar, montecarlo, quadrotor
from softlanding.report.page import (
    Page,
    details,
    esc,
    flatten,
    fmt_num,
    fmt_value,
    plotly_div,
    table,
    verdict_html,
    verdict_of,
)
from softlanding.report.run import Run

_FAMILY = {
    "lunar": "lunar",
    "quadrotor": "quadrotor",
    "quadrotor_compare": "quadrotor",
    "montecarlo": "montecarlo",
    "divert_map": "divert_map",
    "generic": "generic",
}


def numbers_table(a: Run, b: Run, family: str) -> str:
    """Key numbers of both runs and their difference."""
    fn = {"lunar": lunar.numbers_row, "quadrotor": quadrotor.numbers_row,
          "montecarlo": montecarlo.numbers_row, "divert_map": divert.numbers_row}.get(
              family)  # fmt: skip
    if fn is None:
        return ""
    ra, rb = fn(a), fn(b)
    rows = []
    for key in list(ra) + [k for k in rb if k not in ra]:
        va, unit = ra.get(key, (None, ""))
        vb, unit_b = rb.get(key, (None, unit))
        unit = unit or unit_b
        diff = vb - va if va is not None and vb is not None else None
        u = "" if unit in ("", "-") else unit
        rows.append(
            [key, u, fmt_num(va), fmt_num(vb), fmt_num(diff) if diff is not None else "n/a"]
        )
    return table(
        ["quantity", "unit", "A", "B", "B − A"], rows,
        numeric=[False, False, True, True, True], attrs=' id="numbers-ab"',
    )  # fmt: skip


def config_diff(a: Run, b: Run) -> str:
    """The configuration keys whose values differ (flattened, dotted)."""
    fa, fb = dict(flatten(a.config)), dict(flatten(b.config))
    rows = [
        [k, fmt_value(fa.get(k, "—")), fmt_value(fb.get(k, "—"))]
        for k in sorted(set(fa) | set(fb))
        if fa.get(k) != fb.get(k)
    ]
    if not rows:
        return "<p>The two configurations are identical.</p>"
    return table(["key", "A", "B"], rows, attrs=' id="config-diff"')


def _overlay_cdfs(ca: Any, cb: Any) -> str:
    import plotly.graph_objects as go

    parts = []
    for name in ca.outcomes():
        fig = go.Figure()
        drawn = False
        for label, c, color in (("A", ca, "#1f77b4"), ("B", cb, "#d62728")):
            col = c.column(name)
            if col not in c.df:
                continue
            s = np.sort(c.df[col].to_numpy(dtype=float))
            s = s[np.isfinite(s)]
            if not s.size:
                continue
            k = np.unique(
                np.linspace(0, s.size - 1, min(s.size, montecarlo.CDF_POINTS)).astype(int)
            )
            fig.add_trace(go.Scatter(x=s[k], y=(k + 1) / s.size, mode="lines", name=label,
                                     line={"shape": "hv", "color": color}))  # fmt: skip
            drawn = True
        if drawn:
            fig.update_layout(xaxis_title=f"{name} [{ca.unit(name)}]", yaxis_title="fraction",
                              margin={"l": 60, "r": 20, "t": 20, "b": 50})  # fmt: skip
            parts.append(plotly_div(fig, f"cdf-{name}", 280, f"Empirical CDF of {name}, A and B."))
    return "".join(parts)


def _link(run: Run, page_dir: Path, label: str) -> str:
    target = run.file("report.html")
    rel = Path(os.path.relpath(run.path.resolve(), page_dir.resolve())).as_posix()
    if target.is_file():
        return f'<a href="{esc(rel)}/report.html">{esc(label)}: {esc(run.name)}</a>'
    cmd = f"softlanding report {run.path}"
    return f"{esc(label)}: {esc(run.name)} (no report.html: run <code>{esc(cmd)}</code>)"


def build(a: Run, b: Run, kind_a: str, kind_b: str, page_dir: Path) -> Page:
    """The side-by-side page of runs ``a`` and ``b``."""
    fam_a, fam_b = _FAMILY.get(kind_a, kind_a), _FAMILY.get(kind_b, kind_b)
    if fam_a != fam_b:
        raise InputError(
            "DIR_B",
            f"{b.path} is a {fam_b} run and {a.path} a {fam_a} run; compare runs of one kind",
        )
    page = Page(
        title=f"Side by side · A: {a.name} · B: {b.name}",
        subtitle=esc(f"{fam_a} runs; A = {a.path}, B = {b.path}"),
        kind="compare",
    )
    heads = []
    camps = None
    if fam_a == "montecarlo":
        ca, cb = montecarlo._Campaign(a), montecarlo._Campaign(b)
        if ca.vehicle() != cb.vehicle():
            raise InputError(
                "DIR_B", f"{b.path} is a {cb.vehicle()} campaign and {a.path} a {ca.vehicle()} one"
            )
        camps = (ca, cb)
        heads = [montecarlo.headline(ca, "verdict-a"), montecarlo.headline(cb, "verdict-b")]
    else:
        line = (
            lunar.solver_line
            if fam_a == "lunar"
            else (quadrotor.status_line if fam_a == "quadrotor" else None)
        )
        for run, ident in ((a, "verdict-a"), (b, "verdict-b")):
            extra = f'<p class="note">{esc(line(run))}</p>' if line is not None else ""
            heads.append(verdict_html(verdict_of(run.summary), extra, ident))
    page.add(
        '<section id="verdict" data-verdict="compare"><div class="cols">'
        + "".join(f"<div><h3>{'AB'[i]}: {esc(r.name)}</h3>{h}</div>"
                  for i, (r, h) in enumerate(zip((a, b), heads, strict=True)))
        + "</div></section>"
    )  # fmt: skip
    page.section("Key numbers", numbers_table(a, b, fam_a), "numbers")
    pair = [("A", a), ("B", b)]
    if fam_a == "lunar" and lunar.trajectory(a) is not None and lunar.trajectory(b) is not None:
        page.section(
            "Trajectories (interactive)",
            plotly_div(lunar.figure_3d(pair), "traj3d", 620, "A in blue, B in red.")
            + plotly_div(lunar.figure_histories(pair), "histories", 1000,
                         "Solid, dotted, dashed: the components of each quantity."),
            "trajectory",
        )  # fmt: skip
    elif fam_a == "quadrotor":
        page.section(
            "Trajectories (interactive)",
            plotly_div(quadrotor.figure_3d(pair), "traj3d", 620, "A in blue, B in red.")
            + plotly_div(quadrotor.figure_histories(pair), "histories", 1100, ""),
            "trajectory",
        )
    elif camps is not None:
        page.section("Outcome CDFs (interactive)", _overlay_cdfs(*camps), "outcomes")
    page.section(
        "Details",
        details("Configuration keys that differ", config_diff(a, b), open_=True)
        + details("Each run's own page", f"<ul><li>{_link(a, page_dir, 'A')}</li>"
                                         f"<li>{_link(b, page_dir, 'B')}</li></ul>"),
        "details",
    )  # fmt: skip
    return page
