"""Hazard maps and hazard-aware re-targeting (issue 14): raster reading, the decision of the
closed loop (safe, cheapest, reachable), the all-hazard outcome, config errors and the Monte
Carlo offset dispersion."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest
from matplotlib import image
from typer.testing import CliRunner

from softlanding.cli import app
from softlanding.core.errors import InputError
from softlanding.lunar.closed_loop import (
    ClosedLoopSettings,
    decision_cycle,
    decision_state,
    make_closed_loop,
    nominal_dispersion,
)
from softlanding.lunar.hazard import HazardMap, load_hazard_map

runner = CliRunner()
EXTENT = [-100.0, 300.0, -180.0, 220.0]  # [m] 40 x 40 cells of 10 m


def _raster() -> np.ndarray:
    """Safe (1) everywhere but a 40 m disk around the nominal site (100, 20) and a band."""
    n = 40
    xs = -100.0 + 10.0 * (np.arange(n) + 0.5)
    ys = 220.0 - 10.0 * (np.arange(n) + 0.5)  # row 0 is the north edge
    X, Y = np.meshgrid(xs, ys)
    safe = np.ones((n, n))
    safe[(X - 100.0) ** 2 + (Y - 20.0) ** 2 < 40.0**2] = 0.0
    safe[(X > 150.0) & (X < 170.0)] = 0.0
    return safe


@pytest.fixture(scope="module")
def maps(tmp_path_factory):
    d = tmp_path_factory.mktemp("hazard")
    np.save(d / "hz.npy", _raster())
    np.save(d / "all.npy", np.zeros((40, 40)))
    image.imsave(d / "hz.png", _raster(), cmap="gray", vmin=0.0, vmax=1.0)  # RGBA PNG
    return d


def test_raster_orientation_threshold_offset_and_outside(maps):
    hz = load_hazard_map(maps / "hz.npy", EXTENT)
    assert hz.safe.shape == (40, 40)
    assert not hz.is_safe(100.0, 20.0) and hz.is_safe(100.0, 100.0)  # disk, north of it
    assert not hz.is_safe(160.0, -150.0) and hz.is_safe(200.0, -150.0)  # band
    assert not hz.is_safe(-100.5, 0.0) and not hz.is_safe(0.0, 220.5)  # off the raster
    a = np.zeros((2, 4))
    a[0, 3] = 1.0  # north-east cell
    small = HazardMap(a >= 0.5, (0.0, 4.0, 0.0, 2.0))
    assert small.is_safe(3.5, 1.5) and not small.is_safe(3.5, 0.5) and not small.is_safe(0.5, 1.5)
    # the offset moves the raster: the safe cell is now one metre further east
    assert small.is_safe(4.5, 1.5, offset_m=(1.0, 0.0)) and not small.is_safe(3.5, 1.5, (1.0, 0))
    x = jnp.array([3.5, 4.5, 0.5])
    y = jnp.array([1.5, 1.5, 1.5])
    jitted = jax.jit(lambda o: small.is_safe_jax(x, y, o))
    np.testing.assert_array_equal(jitted(jnp.array([1.0, 0.0])), small.is_safe(x, y, (1.0, 0.0)))


def test_png_reads_like_the_array(maps):
    png = load_hazard_map(maps / "hz.png", EXTENT)
    npy = load_hazard_map(maps / "hz.npy", EXTENT)
    np.testing.assert_array_equal(png.safe, npy.safe)
    assert 0.8 < npy.safe_fraction < 0.95


def test_unreadable_maps_name_the_key(maps, tmp_path):
    with pytest.raises(InputError, match="retarget.hazard_map.*no such file"):
        load_hazard_map(tmp_path / "missing.npy", EXTENT)
    np.save(tmp_path / "cube.npy", np.zeros((2, 2, 2)))
    with pytest.raises(InputError, match="2-D"):
        load_hazard_map(tmp_path / "cube.npy", EXTENT)
    np.save(tmp_path / "nan.npy", np.full((2, 2), np.nan))
    with pytest.raises(InputError, match="finite"):
        load_hazard_map(tmp_path / "nan.npy", EXTENT)
    (tmp_path / "map.txt").write_text("1 0\n")
    with pytest.raises(InputError, match=r"\.png or \.npy"):
        load_hazard_map(tmp_path / "map.txt", EXTENT)
    with pytest.raises(InputError, match="hazard_extent_m"):
        load_hazard_map(maps / "hz.npy", [10.0, 0.0, 0.0, 1.0])


def test_decision_prefix_is_the_same_flight_bit_for_bit():
    s = ClosedLoopSettings()
    fly = make_closed_loop(s, trace=True)
    plain = nominal_dispersion()
    moved = nominal_dispersion(retarget_time_s=20.0, retarget_site_m=[130.0, -10.0, 0.0])
    _, a = fly(plain, None)
    _, b = fly(moved, None)
    j, valid = decision_cycle(s, 20.0)
    assert bool(valid) and float(j) == 20.0
    k = int(j) * s.truth_substeps
    np.testing.assert_array_equal(np.asarray(a.x)[: k + 1], np.asarray(b.x)[: k + 1])
    assert not np.array_equal(np.asarray(a.x)[k + 2], np.asarray(b.x)[k + 2])
    x_nav, t_j = decision_state(plain, None, s, a, j)
    assert float(t_j) == 20.0
    np.testing.assert_array_equal(np.asarray(x_nav)[:6], np.asarray(a.x)[k, :6])
    assert float(x_nav[6]) == float(np.asarray(a.x)[k, 7])  # the on-board mass estimate
    # a decision after the last re-solve is no decision
    assert not bool(decision_cycle(s, 1e6)[1])


HAZARD = (
    "retarget.time_s=20.0",
    'retarget.policy="min_fuel_safe"',
    "retarget.hazard_extent_m=[-100.0, 300.0, -180.0, 220.0]",
    "divert.half_width_m=60.0",
    "divert.spacing_m=20.0",
    "guidance.timing_repeats=1",
)


def _lunar(tmp_path, hazard_file, *sets, name="run"):
    out = tmp_path / name
    args = ["lunar", "--out", str(out), "--set", f'retarget.hazard_map="{hazard_file}"']
    for s in (*HAZARD, *sets):
        args += ["--set", s]
    return runner.invoke(app, args), out


def test_retargeting_lands_on_the_cheapest_safe_reachable_cell(maps, tmp_path):
    res, out = _lunar(tmp_path, maps / "hz.npy")
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    rt = s["closed_loop"]["retarget"]
    assert rt["status"] == "retargeted" and s["closed_loop"]["retargeted"] is True
    site = np.array(rt["site_m"])
    hz = load_hazard_map(maps / "hz.npy", EXTENT)
    assert hz.is_safe(site[0], site[1]) and not hz.is_safe(100.0, 20.0)
    np.testing.assert_allclose(s["site_m"], site)
    assert np.linalg.norm(np.array(s["touchdown_position_m"])[:2] - site[:2]) < 0.05
    t = pd.read_parquet(out / "retarget_divert_map.parquet")
    assert len(t) == 49 and rt["candidates"] == 49
    assert (t["status"] == "unsafe").sum() == (~t["safe"]).sum() == 49 - rt["safe_candidates"]
    ok = t["feasible"] & t["safe"]
    best = t[ok].sort_values("fuel_kg").iloc[0]
    np.testing.assert_allclose([best["x_m"], best["y_m"]], site[:2])
    assert rt["planned_fuel_kg"] == pytest.approx(best["fuel_kg"])
    assert (out / "figures" / "retarget_divert_map.png").is_file()
    html = (out / "report.html").read_text()
    assert "cheapest safe site" in html and 'data-figure="retarget_divert_map"' in html
    assert "Hazard-aware re-targeting: propellant" in html
    assert f"to ({site[0]:g}, {site[1]:g}, 0) m" in html


def test_an_all_hazard_map_keeps_the_target_and_says_so(maps, tmp_path):
    res, out = _lunar(tmp_path, maps / "all.npy")
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    rt = s["closed_loop"]["retarget"]
    assert rt["status"] == "no_safe_reachable_site" and rt["site_m"] is None
    assert rt["safe_candidates"] == 0 and s["closed_loop"]["retargeted"] is False
    np.testing.assert_allclose(s["site_m"], [100.0, 20.0, 0.0])
    assert "no safe reachable site (target kept)" in (out / "report.html").read_text()


@pytest.mark.parametrize(
    ("sets", "message"),
    [
        (('retarget.policy="min_fuel_safe"', "retarget.time_s=5.0"), "needs retarget.hazard_map"),
        (
            (
                'retarget.policy="min_fuel_safe"',
                "retarget.time_s=5.0",
                'retarget.hazard_map="x.npy"',
                "retarget.hazard_extent_m=[0.0, 1.0, 0.0, 1.0]",
                "retarget.site_m=[1.0, 2.0, 0.0]",
            ),
            "chosen by retarget.policy",
        ),  # fmt: skip
        (('retarget.hazard_map="x.npy"',), "min_fuel_safe' only"),
        (
            (
                'retarget.policy="min_fuel_safe"',
                "retarget.time_s=5.0",
                'retarget.hazard_map="does-not-exist.npy"',
                "retarget.hazard_extent_m=[0.0, 1.0, 0.0, 1.0]",
            ),
            "no such file",
        ),  # fmt: skip
    ],
)
def test_bad_hazard_configs_exit_2_with_one_line(tmp_path, sets, message):
    args = ["lunar", "--out", str(tmp_path / "r")]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.startswith("error")]
    assert len(lines) == 1 and message in lines[0], res.output
    assert not (tmp_path / "r").exists()


def test_campaign_disperses_the_hazard_offset(maps, tmp_path):
    out = tmp_path / "mc"
    sets = [f"nominal.{s}" for s in HAZARD if not s.startswith("guidance.timing")]
    sets += [f'nominal.retarget.hazard_map="{maps / "hz.npy"}"', "default_dispersions=false",
             'dispersions.hazard_dx_m.dist="normal"', "dispersions.hazard_dx_m.sigma=15.0",
             "chunk_size=4"]  # fmt: skip
    args = ["montecarlo", "lunar", "--runs", "4", "--out", str(out), "--no-progress"]
    for s in sets:
        args += ["--set", s]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    d = pd.read_parquet(out / "runs.parquet")
    assert d["hazard_dx_m"].std() > 0 and d["hazard_site_found"].all()
    assert (d["status"] == 0).all()
    # a run decides on its shifted map (its chosen site is safe there); the true map judges
    # where it landed (site_safe)
    hz = load_hazard_map(maps / "hz.npy", EXTENT)
    for _, row in d.iterrows():
        x, y = row["site_x_m"], row["site_y_m"]
        assert (x, y) != (100.0, 20.0)  # re-targeted away from the hazard at the site
        assert hz.is_safe(x, y, offset_m=(row["hazard_dx_m"], 0.0))
        assert bool(row["site_safe"]) == bool(hz.is_safe(x, y))
        assert row["touchdown_position_error_m"] < 5.0


def test_a_boolean_mask_is_a_raster(maps, tmp_path):
    np.save(tmp_path / "mask.npy", _raster() >= 0.5)
    a = load_hazard_map(tmp_path / "mask.npy", EXTENT)
    np.testing.assert_array_equal(a.safe, load_hazard_map(maps / "hz.npy", EXTENT).safe)


def test_one_row_of_candidates_and_candidates_above_the_lander(maps, tmp_path):
    res, out = _lunar(tmp_path, maps / "hz.npy", "divert.half_width_m=[60.0, 0.0]")
    assert res.exit_code == 0, res.output  # no area to hatch: the figure marks the hazards
    assert (out / "figures" / "retarget_divert_map.png").is_file()
    s = json.loads((out / "summary.json").read_text())
    assert s["closed_loop"]["retarget"]["candidates"] == 7
    assert s["closed_loop"]["retarget"]["decision_wall_s"] > 0
    res, out = _lunar(tmp_path, maps / "hz.npy", "divert.center_m=[100.0, 20.0, 199.0]",
                      name="high")  # fmt: skip
    assert res.exit_code == 2 and "divert.center_m" in res.output, res.output
    assert not out.exists()
