"""`softlanding lunar` with the constrained guidance of issue 13: keys, summary, errors."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from softlanding.cli import app

runner = CliRunner()
FUEL = (
    "guidance.objective=fuel",
    "guidance.flight_time_s=30.0",
    "guidance.gravity=uniform",
    "vehicle.min_thrust_N=212.5",
    "vehicle.max_thrust_N=2125",
    "guidance.pointing_limit_deg=60",
    "guidance.glide_slope_deg=5",
    "guidance.max_speed_mps=40",
)


def _run(tmp_path, *sets, name="run"):
    out = tmp_path / name
    args = ["lunar", "--out", str(out), "--set", "guidance.timing_repeats=1"]
    for s in sets:
        args += ["--set", s]
    return runner.invoke(app, args), out


def test_fuel_run_writes_objective_flight_time_and_violations(tmp_path):
    res, out = _run(tmp_path, *FUEL)
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["objective"] == "fuel" and s["flight_time_s"] == pytest.approx(30.0)
    assert s["min_thrust_N"] == 212.5 and s["converged"] is True
    cv = s["constraint_violation"]
    assert set(cv) >= {"min_thrust_N", "max_thrust_N", "pointing_deg", "glide_slope_m",
                       "speed_mps", "propellant_kg"}  # fmt: skip
    assert all(v <= 1e-6 * 2125 for k, v in cv.items() if k.endswith("_N"))
    # fuel-optimal at 30 s is below the report's energy surrogate at 54 s (14.03 kg)
    assert 6.8 < s["fuel_used_kg"] < 9.0
    assert (out / "figures" / "fig3_7_thrust.png").exists()
    _cone_drawn_under_the_flown_path(out, gamma_deg=5.0)


def _cone_drawn_under_the_flown_path(out, gamma_deg):
    """The report's 3-D scene draws the glide-slope cone of this run: apex at the site, the
    configured angle, tall enough to reach the start, and the flown path above it (the run's
    own glide-slope violation is ~0)."""
    import numpy as np

    from softlanding.report import read_run
    from softlanding.report.lunar import figure_3d

    run = read_run(out)
    fig = figure_3d([("", run)])
    cones = [t for t in fig.data if (t.name or "").startswith("glide slope")]
    assert len(cones) == 1 and cones[0].name == f"glide slope {gamma_deg:g} deg"
    cone = cones[0]
    x, y, z = (np.asarray(a, float) for a in (cone.x, cone.y, cone.z))
    site = np.asarray(run.summary["site_m"], float)
    rho = np.hypot(x - site[0], y - site[1])
    np.testing.assert_allclose(z - site[2], np.tan(np.radians(gamma_deg)) * rho, atol=1e-9)
    assert rho.min() == 0.0  # apex at the site
    path = [t for t in fig.data if t.name == "powered descent"][0]
    px, py, pz = (np.asarray(a, float) for a in (path.x, path.y, path.z))
    assert z.max() >= pz.max() - site[2] - 1e-9  # the cone reaches the start height
    above = (pz - site[2]) - np.tan(np.radians(gamma_deg)) * np.hypot(px - site[0], py - site[1])
    assert above.min() >= -1e-3 * (pz.max() - site[2])
    assert "glide slope 5 deg" in (out / "report.html").read_text()


def test_default_summary_gains_the_new_keys(tmp_path):
    res, out = _run(tmp_path, "guidance.steps=20")
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["objective"] == "energy" and s["min_thrust_N"] == 0.0
    assert s["constraint_violation"]["max_thrust_N"] == 0.0


@pytest.mark.parametrize(
    ("sets", "field"),
    [(("vehicle.min_thrust_N=3000",), "vehicle.min_thrust_N"),
     (("guidance.flight_time_s=soon",), "guidance.flight_time_s"),
     (("guidance.objective=time",), "guidance.objective"),
     (("guidance.pointing_limit_deg=0",), "guidance.pointing_limit_deg"),
     (("guidance.glide_slope_deg=95",), "guidance.glide_slope_deg"),
     (("guidance.max_speed_mps=-3",), "guidance.max_speed_mps"),
     (("body.name=venus",), "body.name"),
     (("guidance.thrust_margin=0.6",), "guidance.thrust_margin"),
     (("guidance.objective=fuel", "guidance.closed_loop=true", "vehicle.min_thrust_N=1500",
       "guidance.thrust_margin=0.3"), "guidance.thrust_margin"),
     (("guidance.objective=fuel", "guidance.closed_loop=true", "body.name=mars"), "body.name")],
)  # fmt: skip
def test_bad_new_keys_exit_2_naming_the_field(tmp_path, sets, field):
    res, out = _run(tmp_path, *sets)
    assert res.exit_code == 2, res.output
    assert field in res.output and not out.exists()


def test_infeasible_thrust_exits_2_naming_max_thrust(tmp_path):
    res, out = _run(tmp_path, *FUEL[:-3], "vehicle.max_thrust_N=700", "vehicle.min_thrust_N=70",
                    "guidance.flight_time_s=15")  # fmt: skip
    assert res.exit_code == 2, res.output
    assert "vehicle.max_thrust_N" in res.output and "infeasible" in res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith("error: vehicle.max_thrust_N: infeasible")
    assert not out.exists()


CLOSED = (
    "guidance.closed_loop=true",
    "guidance.objective=fuel",
    "guidance.flight_time_s=free",
    "guidance.gravity=uniform",
    "guidance.steps=40",
    "guidance.closed_loop_steps=40",
    "vehicle.min_thrust_N=212.5",
    "vehicle.max_thrust_N=2125",
)


def test_fuel_closed_loop_with_free_flight_time_runs_end_to_end(tmp_path):
    res, out = _run(tmp_path, *CLOSED)
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["objective"] == "fuel" and s["min_thrust_N"] == 212.5 and s["converged"] is True
    assert s["flight_time_mode"] == "free" and 23.5 < s["flight_time_s"] < 25.0
    assert s["flight_time_s"] == round(s["reference_flight_time_s"], 2)
    cl = s["closed_loop"]
    assert cl["status"] == "landed" and cl["all_converged"] and cl["infeasible_solves"] == 0
    cv = s["constraint_violation"]
    assert set(cv) >= {"min_thrust_N", "max_thrust_N", "propellant_kg", "altitude_m"}
    assert cv["max_thrust_N"] <= 1e-9 * 2125 and cv["min_thrust_N"] <= 1e-9 * 2125  # rounding
    assert 6.8 < s["fuel_used_kg"] < 7.1 and s["success"] is True
    assert s["terminal_position_error_m"] < 1e-3
    assert (out / "figures" / "fig3_7_thrust.png").exists()


def test_retargeting_with_the_fuel_closed_loop_lands_at_the_new_site(tmp_path):
    res, out = _run(tmp_path, *CLOSED, "retarget.time_s=6", "retarget.site_m=[90, 30, 0]")
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    assert s["closed_loop"]["retargeted"] is True and s["closed_loop"]["status"] == "landed"
    assert s["site_m"] == [90.0, 30.0, 0.0] and s["touchdown_position_error_m"] < 0.01


def test_a_retarget_after_the_chosen_flight_times_last_resolve_exits_2(tmp_path):
    res, out = _run(tmp_path, *CLOSED, "retarget.time_s=30", "retarget.site_m=[90, 30, 0]")
    assert res.exit_code == 2, res.output
    errors = [ln for ln in res.output.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and errors[0].startswith("error: retarget.time_s")
    assert "chosen free flight time" in errors[0] and not out.exists()
