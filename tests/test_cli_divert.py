"""`softlanding divert-map`: the run folder, its summary, and bad input (exit 2, one line,
nothing written)."""

from __future__ import annotations

import json

import pandas as pd
import pytest
from typer.testing import CliRunner

from softlanding.cli import app

runner = CliRunner()
SMALL = ("divert.half_width_m=40.0", "divert.spacing_m=20.0")


def _run(tmp_path, *sets, name="map"):
    out = tmp_path / name
    args = ["divert-map", "--out", str(out), "--no-progress"]
    for s in sets:
        args += ["--set", s]
    return runner.invoke(app, args), out


def test_map_folder_summary_and_table_agree(tmp_path):
    res, out = _run(tmp_path, *SMALL, "divert.time_s=10.0")
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    t = pd.read_parquet(out / "divert_map.parquet")
    assert s["report_kind"] == "divert_map" and s["sites"] == len(t) == 25
    assert s["feasible_sites"] == int(t["feasible"].sum())
    assert s["fuel_kg"]["min"] == pytest.approx(t["fuel_kg"].min())
    assert s["divert_time_s"] == 10.0 and s["divert_state"]["source"] == "nominal descent"
    assert s["map_flight_time_s"] == pytest.approx(44.0)  # the nominal 54 s, 10 s flown
    assert s["divert_state"]["mass_kg"] < 523.5  # 10 s of burn (the state: test_divert.py)
    best = t.loc[t["fuel_kg"].idxmin()]
    assert (s["cheapest_site"]["x_m"], s["cheapest_site"]["y_m"]) == (best["x_m"], best["y_m"])
    for f in ("figures/divert_map.png", "report.html", "config.json"):
        assert (out / f).is_file(), f
    assert "reachable" in res.output and "ms per site" in res.output


def test_no_reachable_site_exits_3_with_the_folder_written(tmp_path):
    res, out = _run(tmp_path, "divert.center_m=[3000.0, 0.0, 0.0]", "divert.half_width_m=0.0")
    assert res.exit_code == 3, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["success"] is False and s["feasible_sites"] == 0 and s["cheapest_site"] is None
    assert s["status_counts"] == {"infeasible": 1}


def test_a_given_state_and_a_site_list(tmp_path):
    res, out = _run(
        tmp_path,
        "divert.position_m=[20.0, 0.0, 150.0]",
        "divert.velocity_mps=[2.0, 0.0, -5.0]",
        "divert.time_s=14.0",
        "divert.sites_m=[[100.0, 20.0, 0.0], [60.0, -10.0, 0.0]]",
    )
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["divert_state"]["source"] == "given" and s["divert_state"]["mass_kg"] == 523.5
    assert s["map_flight_time_s"] == pytest.approx(40.0) and s["sites"] == 2


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        (("divert.sites_m=[]",), "divert.sites_m"),
        (("divert.position_m=[0.0, 0.0, nan]", "divert.velocity_mps=[0.0, 0.0, 0.0]"),
         "divert.position_m"),
        (("divert.position_m=[0.0, 0.0, 100.0]",), "divert"),
        (("divert.spacing_m=0.0",), "divert.spacing_m"),
        (("divert.spacing_m=0.001", "divert.half_width_m=10000.0"), "divert.spacing_m"),
        (("divert.time_s=53.5",), "divert.time_s"),
        (("divert.center_m=[0.0, 0.0, 199.0]",), "divert.center_m"),
        (("divert.batching=pmap",), "divert.batching"),
    ],
)  # fmt: skip
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path, sets, field):
    res, out = _run(tmp_path, *sets)
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error")]
    assert len(errors) == 1 and field in errors[0], res.output
    assert "Traceback" not in res.output
    assert not out.exists()
