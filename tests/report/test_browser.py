"""Every page kind opened in headless Chromium (system package, through Playwright), offline.

Each page must load with no console error, no page error and no request outside its folder;
its headline (``#verdict``) and its interactive plots must render (DOM queries: a WebGL canvas
in the 3-D scene, an SVG in each 2-D plot), its figures must load with their captions, its
links must point at files that exist, and screenshots must not be blank. The size budget is
checked on the same pages: a lunar page under 6 MB, a campaign of 1000 runs under 10 MB.

``SOFTLANDING_UPDATE_DOCS=1 pytest tests/report/test_browser.py -k readme`` rewrites the
README's screenshot, ``docs/img/lunar_report.png``, with this same code.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
from pathlib import Path

import pytest
from typer.testing import CliRunner

from softlanding.cli import app

sys.path.insert(0, str(Path(__file__).parent))
from browser import CHROMIUM_ARGS, TIMEOUT_MS, chromium_path, image_stats, visit  # noqa: E402

runner = CliRunner()
ROOT = Path(__file__).resolve().parents[2]
README_PNG = ROOT / "docs" / "img" / "lunar_report.png"
FAST_Q = ["--set", "simulation.rate_hz=200", "--set", "simulation.record_rate_hz=50"]


def _cli(*args: str) -> None:
    res = runner.invoke(app, list(args))
    assert res.exit_code in (0, 1), res.output  # 1: a run that failed its criteria is a page too
    assert "report: " in res.output, res.output


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """One run folder of each kind, made by the CLI with small settings."""
    base = tmp_path_factory.mktemp("pages")
    out = {k: base / k for k in ("lunar", "retarget", "quad", "compare", "mc_lunar", "mc_toy")}
    _cli("lunar", "--out", str(out["lunar"]), "--set", "guidance.timing_repeats=2")
    _cli("lunar", "--out", str(out["retarget"]), "--set", "guidance.timing_repeats=1",
         "--set", "retarget.time_s=20", "--set", "retarget.site_m=[80, 45, 0]")  # fmt: skip
    _cli("quadrotor", "--out", str(out["quad"]), *FAST_Q)
    _cli("quadrotor", "--compare", "--out", str(out["compare"]), *FAST_Q)
    _cli("montecarlo", "lunar", "--runs", "1000", "--out", str(out["mc_lunar"]), "--no-progress")
    _cli("montecarlo", "toy", "--runs", "300", "--out", str(out["mc_toy"]), "--no-progress")
    res = runner.invoke(
        app, ["report", str(out["lunar"]), str(out["retarget"]), "--out", str(base / "ab.html")]
    )
    assert res.exit_code == 0, res.output
    out["ab"] = base / "ab.html"
    return out


def _page(runs: dict[str, Path], kind: str) -> Path:
    p = runs[kind]
    return p if p.suffix == ".html" else p / "report.html"


def _check_common(v, page: Path) -> None:
    assert v.console_errors == [], v.console_errors
    assert v.page_errors == [], v.page_errors
    assert v.blocked == [], v.blocked
    f = v.facts
    assert f["verdict"] is not None and f["verdictText"].strip()
    for plot in f["plots"]:
        assert plot["traces"] > 0 and plot["width"] > 300 and plot["height"] > 200, plot
        assert plot["svg"] > 0, plot
    for fig in f["figures"]:
        assert fig["loaded"], fig
        assert fig["caption"].startswith(("Figure ", "Additional figure ")), fig
    for href in f["links"]:
        assert not href.startswith(("http:", "https:")), href
        assert (page.parent / href).exists(), href


def _nonblank(png: Path, min_colors: int = 50) -> None:
    st = image_stats(png)
    assert st["std"] > 10.0 and st["colors"] > min_colors and st["nonwhite"] > 0.05, st


def _plot(facts: dict, ident: str) -> dict:
    return next(p for p in facts["plots"] if p["id"] == ident)


@pytest.mark.parametrize(
    ("kind", "page_kind", "verdict"),
    [
        ("lunar", "lunar", None),
        ("retarget", "lunar", None),
        ("quad", "quadrotor", "pass"),
        ("compare", "quadrotor_compare", None),
        ("ab", "compare", "compare"),
    ],
)
def test_trajectory_pages_render(runs, tmp_path, kind, page_kind, verdict):
    page = _page(runs, kind)
    shot = tmp_path / "plot.png"
    v = visit(page, shot, clip_selector="#traj3d")
    _check_common(v, page)
    f = v.facts
    assert f["kind"] == page_kind
    if verdict is not None:
        assert f["verdict"] == verdict
    traj = _plot(f, "traj3d")
    assert traj["has3d"] and traj["canvases"] > 0, traj  # the WebGL scene was drawn
    _plot(f, "histories")
    _nonblank(shot)
    if kind in ("lunar", "retarget", "quad"):
        assert f["cards"] >= 8  # key numbers
        numbers = {fig["stem"][:4] for fig in f["figures"]}
        assert numbers == ({"fig3"} if kind != "quad" else {"fig2"})
    if kind == "compare":
        _plot(f, "compare-bars")
        _plot(f, "compare-errors")


def test_lunar_page_headline_and_size(runs, tmp_path):
    page = _page(runs, "lunar")
    summary = json.loads((runs["lunar"] / "summary.json").read_text())
    v = visit(page, tmp_path / "page.png")
    text = v.facts["verdictText"]
    if "criteria_detail" in summary or "criteria" in summary:
        assert v.facts["verdict"] in ("pass", "fail")
    else:
        assert v.facts["verdict"] == "none" and "No verdict recorded" in text
    assert "converged in" in text
    _nonblank(tmp_path / "page.png")
    assert page.stat().st_size < 6_000_000  # budget: a lunar page under 6 MB
    assert _page(runs, "retarget").stat().st_size < 6_000_000


def test_campaign_pages_render_and_size(runs, tmp_path):
    for kind, n in (("mc_lunar", 1000), ("mc_toy", 300)):
        page = _page(runs, kind)
        shot = tmp_path / f"{kind}.png"
        v = visit(page, shot, clip_selector="#scatter")
        _check_common(v, page)
        f = v.facts
        assert f["kind"] == "montecarlo" and f["verdict"] == "campaign"
        assert f"of {n} runs" in f["verdictText"]
        dists = [p for p in f["plots"] if p["id"].startswith("dist-")]
        assert len(dists) >= 3
        _nonblank(shot)
        assert (runs[kind] / "campaign.toml").is_file()
    assert _page(runs, "mc_lunar").stat().st_size < 10_000_000  # budget: 1000 runs under 10 MB
    html = _page(runs, "mc_toy").read_text()
    assert "--config" in html and "campaign.toml --replay" in html


def test_readme_screenshot(runs, tmp_path):
    """The README's screenshot is this page, taken by this code (1280 x 900 viewport)."""
    shot = tmp_path / "lunar_report.png"
    visit(_page(runs, "lunar"), shot)
    _nonblank(shot)
    if os.environ.get("SOFTLANDING_UPDATE_DOCS") == "1":
        README_PNG.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shot, README_PNG)
    assert README_PNG.is_file(), "run with SOFTLANDING_UPDATE_DOCS=1 to create it"
    got, want = image_stats(shot), image_stats(README_PNG)
    assert (got["width"], got["height"]) == (want["width"], want["height"])
    assert "docs/img/lunar_report.png" in (ROOT / "README.md").read_text()


def test_run_outputs_keep_full_precision_and_clean_times(runs):
    """trajectory.csv: time columns print cleanly (k / rate), other numbers unrounded."""
    import csv

    for kind, col in (("quad", "t_s"), ("retarget", "time_s")):
        with (runs[kind] / "trajectory.csv").open() as fh:
            rows = list(csv.DictReader(fh))
        times = [r[col] for r in rows]
        powered = times if kind == "quad" else [
            t for t, r in zip(times, rows, strict=True) if r["phase"] == "powered"
        ]  # fmt: skip
        assert all(len(t) <= 8 for t in powered), max(powered, key=len)
        digits = max(len(r["x_m"].split(".")[-1]) for r in rows)
        assert digits > 9  # not rounded to 9 decimals
    hist = runs["compare"] / "comparison_history.csv"
    with hist.open() as fh:
        header = next(csv.reader(fh))
    assert "adaptive_roll_error_deg" in header and "pid_noflap_z_m" in header


# --------------------------------------------------------------------------- divert map

#: Divert maps (energy guidance, small): a grid of 81 sites over +-1 km, part of it reachable
#: (grey cells and the reachable boundary), and an explicit list of three sites (points).
DIVERT = {
    "grid": ["--set", "divert.half_width_m=1000", "--set", "divert.spacing_m=250"],
    "list": ["--set", "divert.sites_m=[[100.0, 20.0, 0.0], [150.0, 0.0, 0.0], [60.0, -40.0, 0.0]]"],
}

#: Hover the map at (x, y) [m] and return the hover label's text (plotly's own hover code).
HOVER_JS = """async ([x, y]) => {
  const gd = document.getElementById('divert-map');
  Plotly.Fx.unhover(gd);
  await new Promise(r => setTimeout(r, 150));
  Plotly.Fx.hover(gd, {xval: x, yval: y}, 'xy');
  await new Promise(r => setTimeout(r, 150));
  return Array.from(gd.querySelectorAll('.hovertext')).map(e => e.textContent).join(' / ');
}"""


@pytest.fixture(scope="module")
def divert_runs(tmp_path_factory) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("divert_pages")
    out = {k: base / k for k in DIVERT}
    for k, sets in DIVERT.items():
        _cli("divert-map", "--out", str(out[k]), "--no-progress", *sets)
    return out


def _hover_texts(page: Path, points: list[tuple[float, float]]) -> list[str]:
    """The map's hover label at each point, in headless Chromium (as :func:`visit`)."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=chromium_path(), args=list(CHROMIUM_ARGS))
        try:
            tab = browser.new_page(viewport={"width": 1280, "height": 900})
            tab.route(re.compile(r"^(https?|wss?|ftp)://"), lambda r: r.abort())
            tab.goto(page.resolve().as_uri(), wait_until="load", timeout=TIMEOUT_MS)
            tab.wait_for_function("() => document.querySelector('#divert-map .main-svg')",
                                  timeout=TIMEOUT_MS)  # fmt: skip
            return [tab.evaluate(HOVER_JS, list(p)) for p in points]
        finally:
            browser.close()


@pytest.mark.parametrize("kind", sorted(DIVERT))
def test_divert_map_page_renders(divert_runs, tmp_path, kind):
    import pandas as pd

    page = divert_runs[kind] / "report.html"
    summary = json.loads((divert_runs[kind] / "summary.json").read_text())
    shot = tmp_path / "map.png"
    v = visit(page, shot, clip_selector="#divert-map")
    _check_common(v, page)
    f = v.facts
    assert f["kind"] == "divert_map" and f["verdict"] == "pass"
    assert f"{summary['feasible_sites']} of {summary['sites']} candidate sites" in f["verdictText"]
    plot = _plot(f, "divert-map")
    assert plot["svg"] > 0 and plot["traces"] >= 3, plot
    assert f["cards"] >= 8
    assert [fig["stem"] for fig in f["figures"]] == ["divert_map"]
    if kind == "grid":
        _nonblank(shot)  # the heat map fills the plot
    else:  # three points on white
        st = image_stats(shot)
        assert st["std"] > 10.0 and st["colors"] > 30, st
    t = pd.read_parquet(divert_runs[kind] / "divert_map.parquet")
    marked = {(summary["cheapest_site"]["x_m"], summary["cheapest_site"]["y_m"]),
              tuple(summary["target_site_m"][:2])}  # fmt: skip
    ok = next(r for r in t[t.feasible].itertuples() if (r.x_m, r.y_m) not in marked)
    points = [(float(ok.x_m), float(ok.y_m))]
    if kind == "grid":
        bad = t[~t.feasible].iloc[0]
        points.append((float(bad.x_m), float(bad.y_m)))
    texts = _hover_texts(page, points)
    assert "status converged" in texts[0], texts
    assert f"propellant {ok.fuel_kg:.4g} kg" in texts[0], texts
    assert f"peak thrust {ok.peak_thrust_N:.4g} N" in texts[0], texts
    if kind == "grid":
        assert "status infeasible" in texts[1] and "not reachable" in texts[1], texts
    assert page.stat().st_size < 6_000_000
