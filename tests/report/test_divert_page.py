"""The divert-map page (``softlanding divert-map``, report kind ``divert_map``) without a browser.

Run folders are real ones, written by :func:`softlanding.lunar.divert_app.run_divert_map` (and
once by the CLI) with small grids and the report's energy guidance (each map takes about a
second once compiled): a grid with every site reachable, a grid with part of it reachable, a
grid with no reachable site and an explicit list of sites (from a given divert state).
"""

from __future__ import annotations

import html
import json
import math
import re
import shutil
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from softlanding.cli import app
from softlanding.io.config import load_config
from softlanding.lunar.config import LunarConfig
from softlanding.lunar.divert import COLUMNS, STATUS_NAMES
from softlanding.lunar.divert_app import run_divert_map
from softlanding.report import PAGE_KINDS, kind_of, read_run, write_html_report
from softlanding.report import divert as page_divert
from softlanding.report.lunar import is_lunar
from softlanding.report.page import fmt_duration, fmt_len, fmt_qty

runner = CliRunner()

#: The maps: ``divert.*`` overrides (energy guidance, 25 sites or fewer, except "partial").
MAPS = {
    "all": ["divert.half_width_m=40", "divert.spacing_m=20"],
    # 81 sites over +-1 km: the far ones ask more than the engine has (infeasible)
    "partial": ["divert.half_width_m=1000", "divert.spacing_m=250"],
    "none": ["divert.center_m=[3000.0, 0.0, 0.0]", "divert.half_width_m=40",
             "divert.spacing_m=20"],
    # three sites, from a given state 10 s into the descent
    "list": ["divert.sites_m=[[100.0, 20.0, 0.0], [150.0, 0.0, 0.0], [60.0, -40.0, 0.0]]",
             "divert.position_m=[50.0, 0.0, 150.0]", "divert.velocity_mps=[2.0, 0.0, -3.0]",
             "divert.time_s=10"],
}  # fmt: skip


@pytest.fixture(scope="module")
def maps(tmp_path_factory) -> dict[str, Path]:
    """One divert-map run folder per entry of :data:`MAPS`, each with its report.html."""
    base = tmp_path_factory.mktemp("divert")
    out = {}
    for name, sets in MAPS.items():
        cfg = load_config(LunarConfig, None, sets)
        run_divert_map(cfg, base / name, echo=lambda _: None, progress=False)
        write_html_report(base / name)
        out[name] = base / name
    return out


def _summary(d: Path) -> dict:
    return json.loads((d / "summary.json").read_text())


def _page(d: Path) -> str:
    return (d / "report.html").read_text()


def _cards(page: str) -> dict[str, tuple[str, str]]:
    """``label -> (value, hint)`` of the key-number cards (text unescaped)."""
    out = {}
    for m in re.finditer(
        r'<div class="card"><div class="label">(.*?)</div><div class="value">(.*?)</div>'
        r'(?:<div class="hint">(.*?)</div>)?</div>',
        page,
    ):
        out[html.unescape(m.group(1))] = (
            html.unescape(m.group(2)),
            html.unescape(m.group(3) or ""),
        )
    return out


def _verdict(page: str) -> tuple[str, str]:
    head = r'<section class="verdict (\w+)" id="verdict" data-verdict="(\w+)">'
    m = re.search(head + r"(.*?)</section>", page, re.S)
    assert m, "no verdict section"
    assert m.group(1) == m.group(2)
    return m.group(1), html.unescape(re.sub(r"<[^>]+>", " ", m.group(3)))


def _plot_json(page: str) -> str:
    """The plotly call of the map (its traces and layout, as JSON text)."""
    start = page.index('<div class="plot" data-plot="divert-map">')
    return page[start : page.index("</script>", start)]


def test_kind_is_divert_map_not_lunar(maps):
    assert list(PAGE_KINDS).index("divert_map") < list(PAGE_KINDS).index("lunar")
    for d in maps.values():
        run = read_run(d)
        assert is_lunar(run)  # its config.json has the lunar sections ...
        assert kind_of(run) == "divert_map"  # ... but the map's own kind wins
        assert 'data-page-kind="divert_map"' in _page(d)
    # without the summary's report_kind, detection (divert_map.parquet) still wins
    d = maps["all"]
    s = _summary(d)
    del s["report_kind"]
    (d / "summary.json").write_text(json.dumps(s))
    try:
        assert kind_of(read_run(d)) == "divert_map"
    finally:
        (d / "summary.json").write_text(json.dumps({"report_kind": "divert_map", **s}))


def test_cards_and_verdict_match_the_summary(maps):
    for name in ("all", "partial", "list"):
        d = maps[name]
        s, page = _summary(d), _page(d)
        t = pd.read_parquet(d / "divert_map.parquet")
        cards = _cards(page)
        assert cards["candidate sites"][0] == str(s["sites"]) == str(len(t))
        k, n = s["feasible_sites"], s["sites"]
        assert cards["reachable"][1] == f"{k} of {n} sites"
        state, text = _verdict(page)
        assert state == "pass" and f"{k} of {n} candidate sites reachable" in text
        best = s["cheapest_site"]
        assert best["fuel_kg"] == pytest.approx(t.loc[t.feasible, "fuel_kg"].min(), rel=1e-12)
        assert cards["propellant, cheapest"][0] == fmt_qty(best["fuel_kg"], "kg")
        assert cards["cheapest site"][0].startswith(f"({best['x_m']:g}, {best['y_m']:g})")
        assert cards["time per site"][0] == fmt_duration(s["time_per_site_s"])
        assert cards["compile time"][0] == fmt_duration(s["compile_time_s"])
        cell = s["target_site_cell"]
        assert cards["propellant, target site"][0] == fmt_qty(cell["fuel_kg"], "kg")
        lo, hi = s["fuel_kg"]["min"], s["fuel_kg"]["max"]
        assert cards["propellant range"][0] == f"{fmt_qty(lo, '')}–{fmt_qty(hi, 'kg')}"
        assert f"{fmt_qty(best['fuel_kg'], 'kg')} of propellant" in text
    assert "grid 5 × 5, spacing 20 m" in _cards(_page(maps["all"]))["candidate sites"][1]
    assert "list of sites" in _cards(_page(maps["list"]))["candidate sites"][1]


def test_status_table_counts(maps):
    for d in maps.values():
        s, page = _summary(d), _page(d)
        tab = page[page.index('id="status-counts"') :]
        tab = tab[: tab.index("</table>")]
        for status, count in s["status_counts"].items():
            assert re.search(rf"<td>{status}</td><td class=\"num[^\"]*\">{count}</td>", tab), (
                status,
                count,
            )
    assert "infeasible" in _summary(maps["partial"])["status_counts"]


def test_no_reachable_site_says_so(maps):
    d = maps["none"]
    s, page = _summary(d), _page(d)
    assert s["feasible_sites"] == 0 and s["cheapest_site"] is None
    state, text = _verdict(page)
    assert state == "fail"
    assert "No reachable site: none of the 25 candidate sites can be reached" in text
    assert "infeasible 25" in text and "not reachable" in text
    cards = _cards(page)
    assert cards["cheapest site"] == ("none", "no site is reachable")
    assert cards["reachable"][0] == "0 %"
    assert cards["propellant, target site"][0].startswith("unreachable")
    cell, site = s["target_site_cell"], s["target_site_m"]
    far = fmt_len(math.hypot(cell["x_m"] - site[0], cell["y_m"] - site[1]))
    assert cards["propellant, target site"][1] == f"nearest map site, {far} from the target"
    assert "No site is reachable." in page
    assert '"type":"heatmap"' in _plot_json(page)
    # the target site and the lander lie far off this map: listed, not drawn
    assert "Off the map (not drawn): target site (100, 20) m" in page


def _traces(d: Path) -> dict[str, object]:
    """The map figure's traces by name (from the same code that wrote the page)."""
    fig, _ = page_divert.figure_map(page_divert._Map(read_run(d)))
    return {t.name: t for t in fig.data}


def test_map_plot_grid_and_list(maps):
    grid = _traces(maps["partial"])
    t = pd.read_parquet(maps["partial"] / "divert_map.parquet")
    assert grid["reachable"].type == "heatmap" and grid["infeasible"].type == "heatmap"
    assert grid["reachable boundary"].type == "scatter"
    z = grid["reachable"].z  # rows: y, columns: x, NaN where not reachable
    assert z.shape == (9, 9)
    assert (~pd.isna(z)).sum() == t.feasible.sum()
    ux, uy = sorted(t.x_m.unique()), sorted(t.y_m.unique())
    row = t.iloc[int(t.fuel_kg.idxmin())]
    assert z[uy.index(row.y_m), ux.index(row.x_m)] == row.fuel_kg
    for mark in ("target site", "cheapest reachable site", "lander at t = 0 s (ground position)"):
        assert grid[mark].type == "scatter"
    assert f"infeasible ({(~t.feasible).sum()})" in grid  # its legend entry
    page = _plot_json(_page(maps["partial"]))
    assert "propellant %{customdata[0]:.4~g} kg" in page and "peak thrust" in page
    assert "status infeasible" in page
    lst = _traces(maps["list"])
    assert lst["reachable (3)"].type == "scatter" and len(lst["reachable (3)"].x) == 3
    assert not any(tr.type == "heatmap" for tr in lst.values())
    assert "reachable boundary" not in lst


def test_boundary_follows_the_cell_edges():
    import numpy as np

    ok = np.array([[False, False, False], [False, True, True], [False, True, True]])
    xs, ys = page_divert.boundary(np.array([0.0, 10.0, 20.0]), np.array([0.0, 10.0, 20.0]), ok)
    segs = {
        ((xs[k], ys[k]), (xs[k + 1], ys[k + 1])) for k in range(0, len(xs), 3)
    }  # every third entry is the None gap
    assert xs[2::3] == [None] * len(segs) and len(segs) == 4
    assert segs == {
        ((5.0, 5.0), (5.0, 15.0)), ((5.0, 15.0), (5.0, 25.0)),  # x = 5 (left of column 1)
        ((5.0, 5.0), (15.0, 5.0)), ((15.0, 5.0), (25.0, 5.0)),  # y = 5 (below row 1)
    }  # fmt: skip


def test_page_is_offline_and_links_the_raw_files(maps):
    page = _page(maps["partial"])
    assert "Plotly" in page and not re.search(r"<script[^>]+src=", page)
    for name in ("divert_map.parquet", "summary.json", "config.json"):
        assert f'href="{name}"' in page
    for col in COLUMNS:
        assert f"<td>{col}</td>" in page
    assert 'data-figure="divert_map"' in page and "data:image/png;base64," in page
    assert 'id="divert-state"' in page and "nominal descent" in page
    assert 'id="cheapest-sites"' in page
    assert page.count("<tr>", page.index('id="cheapest-sites"')) >= page_divert.N_CHEAPEST
    assert (maps["partial"] / "report.html").stat().st_size < 6_000_000


def test_meanings_cover_the_table_and_statuses():
    assert set(COLUMNS) <= set(page_divert.COLUMN_MEANING)
    assert set(STATUS_NAMES) <= set(page_divert.STATUS_MEANING)
    assert set(STATUS_NAMES) - {"converged"} <= set(page_divert._GREYS)


def test_large_grid_is_strided(maps, monkeypatch, tmp_path):
    monkeypatch.setattr(page_divert, "MAX_CELLS", 10)
    d = tmp_path / "big"
    shutil.copytree(maps["partial"], d)
    page = write_html_report(d).read_text()
    assert "One site in 3 along x and along y is drawn (9 of 81)" in page


def test_hazard_column_and_chosen_site(maps, tmp_path):
    """Optional content: a ``safe`` column and ``summary["chosen_site"]``."""
    d = tmp_path / "hazard"
    shutil.copytree(maps["partial"], d)
    t = pd.read_parquet(d / "divert_map.parquet")
    t["safe"] = t["x_m"] >= 0.0
    far = (t["x_m"] < 0.0) & ~t["feasible"]  # unreachable anyway: say a hazard ruled them out
    assert far.any()
    t.loc[far, "status"] = "unsafe"
    t.to_parquet(d / "divert_map.parquet", index=False)
    s = _summary(d)
    s["status_counts"] = {str(k): int(v) for k, v in t["status"].value_counts().items()}
    best = s["cheapest_site"]
    s["chosen_site"] = dict(best)
    (d / "summary.json").write_text(json.dumps(s))
    page = write_html_report(d).read_text()
    safe_ok = int((t.feasible & t.safe).sum())
    assert f"{safe_ok} of the reachable sites are safe on the hazard map" in page
    assert f'"name":"unsafe ({int((~t.safe).sum())})"' in page
    assert '"name":"chosen site"' in page and "Chosen site" in page
    assert "<th>safe</th>" in page
    assert f"{int(far.sum())} of the 81 sites lie on hazards (unsafe) and were not solved" in page
    assert "<td>unsafe</td>" in page and page_divert.STATUS_MEANING["unsafe"] in page


def test_missing_table_is_one_line_exit_2(maps, tmp_path):
    d = tmp_path / "broken"
    shutil.copytree(maps["all"], d)
    (d / "divert_map.parquet").unlink()
    res = runner.invoke(app, ["report", str(d)])
    assert res.exit_code == 2, res.output
    assert "divert_map.parquet is missing" in res.output


def test_cli_writes_the_page(tmp_path):
    out = tmp_path / "cli"
    sets = ["-s", "divert.half_width_m=40", "-s", "divert.spacing_m=20"]
    res = runner.invoke(app, ["divert-map", "--out", str(out), "--no-progress", *sets])
    assert res.exit_code == 0, res.output
    assert "report: " in res.output
    page = (out / "report.html").read_text()
    assert 'data-page-kind="divert_map"' in page and 'data-verdict="pass"' in page
    assert "25 of 25 candidate sites reachable (100 %)" in page


def test_numbers_row_for_side_by_side_pages(maps):
    s = _summary(maps["partial"])
    row = page_divert.numbers_row(read_run(maps["partial"]))
    assert row["sites"] == (81, "-")
    assert row["reachable fraction"] == (pytest.approx(100 * s["feasible_fraction"]), "%")
    assert row["propellant, cheapest site"] == (s["cheapest_site"]["fuel_kg"], "kg")
    none = page_divert.numbers_row(read_run(maps["none"]))
    assert none["propellant, cheapest site"] == (None, "kg")


def test_divert_state_section(maps):
    page = html.unescape(_page(maps["list"]))
    state = page[page.index('id="divert-state"') :]
    state = re.sub(r"<[^>]+>", " ", state[: state.index("</table>")])
    assert "given by divert.position_m, divert.velocity_mps and divert.mass_kg at t = 10 s" in state
    assert "(50, 0, 150) m" in state and "|v| = 3.606 m/s" in state
    assert "44 s (guidance.flight_time_s − divert.time_s)" in state
    nominal = html.unescape(_page(maps["all"]))
    assert "on the nominal descent at t = 0 s" in nominal
    assert "54 s (the nominal descent's time to go)" in nominal
