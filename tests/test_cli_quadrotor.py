"""End-to-end CLI: a short run writes the documented outputs; bad input exits 2 cleanly."""

import csv
import json

import pytest
from typer.testing import CliRunner

from softlanding.cli import app

runner = CliRunner()
FAST = ["--set", "simulation.rate_hz=200", "--set", "simulation.record_rate_hz=50"]

SUMMARY_KEYS = {
    "status", "touchdown_position_error_m", "touchdown_vertical_speed_mps", "touchdown_tilt_deg",
    "position_rms_error_m", "attitude_rms_error_deg", "disturbance_rms_error",
    "rotor_thrust_min_N", "rotor_thrust_max_N", "sim_time_s", "wall_time_s", "compile_time_s",
    "success", "weight_update_rule",
}  # fmt: skip


def test_landing_run_writes_summary_csv_and_figures(tmp_path):
    out = tmp_path / "q"
    res = runner.invoke(app, ["quadrotor", "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["status"] == "touchdown" and summary["success"] is True
    assert summary["weight_update_rule"] == "robust"
    assert len(summary["disturbance_rms_error"]) == 3
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0][:4] == ["t_s", "x_m", "y_m", "z_m"] and len(rows) > 100
    figs = {p.stem for p in (out / "figures").glob("fig2_*.png")}
    assert len(figs) == 13  # Figs. 2.2-2.14


def test_spiral_compare_writes_table_and_figure(tmp_path):
    out = tmp_path / "c"
    res = runner.invoke(
        app, ["quadrotor", "--scenario", "spiral", "--compare", "--out", str(out), *FAST]
    )
    assert res.exit_code == 0, res.output
    table = (out / "comparison.md").read_text()
    for ctrl in ("adaptive", "di", "pid"):
        assert ctrl in table
    with (out / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 18  # 3 controllers x flapping on/off x wind 0, 5, 10 m/s
    assert {r["wind_mps"] for r in rows} == {"0.0", "5.0", "10.0"}
    assert (out / "figures" / "comparison.png").is_file()
    sweep = (out / "wind_sweep.md").read_text()
    assert sweep.count("| adaptive |") == 21 and "Lowest failing speed" in sweep
    # issue 17: every controller with each last-metre effect on and off
    with (out / "last_metre.csv").open() as fh:
        lm = list(csv.DictReader(fh))
    assert len(lm) == 15  # 3 controllers x (report plant, gear, +GE, +Dryden, every effect)
    assert {r["controller"] for r in lm} == {"adaptive", "di", "pid"}
    assert {r["effects"] for r in lm} == {
        "report plant", "landing gear", "+ ground effect", "+ Dryden", "every effect"
    }  # fmt: skip
    for r in lm:  # the gear cases report the foot contact; every case a real touchdown time
        assert r["status"] in {"touchdown", "crash", "tipped_over", "upset"}, r
        assert float(r["touchdown_time_s"]) > 0.0
    # the report-plant rows are the main table's wind-0 runs (same program, same seed)
    main = {r["controller"]: r for r in rows if r["wind_mps"] == "0.0" and r["blade_flapping"]
            == "True"}  # fmt: skip
    for r in lm:
        if r["effects"] == "report plant":
            assert r["position_rms_error_m"] == main[r["controller"]]["position_rms_error_m"]
    assert "Last metre" in (out / "last_metre.md").read_text()


@pytest.mark.parametrize(
    "args,field",
    [
        (["--set", "vehicle.mass_kg=-4"], "vehicle.mass_kg"),
        (["--set", "simulation.rate_hz=0"], "simulation.rate_hz"),
        (["--set", "sensors.gyro_noise_radps=nan"], "sensors.gyro_noise_radps"),
        (["--set", "vehicle.masss_kg=4"], "vehicle.masss_kg"),
        (["--set", "initial.attitude_deg=[0, 90, 0]"], "initial.attitude_deg[1]"),
        (["--set", "initial.attitude_deg=[-90, 0, 0]"], "initial.attitude_deg[0]"),
        (["--set", "vehicle.inertia_kgm2=[0.08, -0.08, 0.1]"], "vehicle.inertia_kgm2"),
        (["--set", "sensors.gps_rate_hz=300"], "sensors.gps_rate_hz"),
        (["--set", "simulation.record_rate_hz=3"], "simulation.record_rate_hz"),
        (["--set", "disturbance.wind_mps=[1000, 0, 0]"], "disturbance.wind_mps"),
        (["--set", "disturbance.wind_mps=[40, 30, 0]"], "disturbance.wind_mps"),
        (["--set", "aerodynamics.rotor_drag_scale=-1"], "aerodynamics.rotor_drag_scale"),
        (["--set", "aerodynamics.drag_area_m2=[0.03, 2, 0.06]"], "aerodynamics.drag_area_m2"),
        (["--set", "aerodynamics.body_drag=3"], "aerodynamics.body_drag"),
        (["--scenario", "hover"], "--scenario"),
        (["--scenario", "deck", "--set", "deck.motion=ocean"], "deck.motion"),
        (["--scenario", "deck", "--set", "deck.motion=custom", "--set", "deck.heave=[[9,5,0]]"],
         "deck.heave"),
        (["--scenario", "deck", "--set", "deck.sensor_rate_hz=300"], "deck.sensor_rate_hz"),
        (["--scenario", "deck", "--set", "initial.position_m=[4, 4, 0.5]", "--set",
          "deck.motion=sea_state_6"], "initial.position_m[2]"),
        (["--controller", "lqr"], "--controller"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, args, field):
    out = tmp_path / "bad"
    res = runner.invoke(app, ["quadrotor", "--out", str(out), *args])
    assert res.exit_code == 2, res.output
    text = res.output.strip()
    assert "Traceback" not in text
    assert len(text.splitlines()) == 1, text
    assert field in text
    assert not out.exists()


def test_deck_run_writes_the_deck_and_relative_criteria(tmp_path):
    """Issue 17: ``--scenario deck`` lands on a moving deck (small vessel, landing gear on) and
    writes the deck's columns, its figure and the deck-relative criteria."""
    out = tmp_path / "deck"
    res = runner.invoke(
        app,
        ["quadrotor", "--scenario", "deck", "--out", str(out), *FAST,
         "--set", "deck.motion=small_vessel", "--set", "landing_gear.enabled=true"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "deck" and summary["status"] == "touchdown"
    crit = summary["criteria_detail"]
    assert crit["relative_vertical_speed_le_0.3"]["limit"] == 0.3
    assert crit["relative_tilt_le_5deg"]["pass"] and crit["settled"]["pass"]
    assert "vertical_speed_le_0.2" not in crit
    assert 0.0 <= summary["deck_tracking_error_max_m"] < 0.3
    with (out / "trajectory.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    for col in ("deck_x_m", "deck_y_m", "deck_z_m", "deck_roll_rad", "deck_pitch_rad",
                "deck_heave_meas_m", "deck_heave_est_m"):  # fmt: skip
        assert col in rows[0]
    # the deck is under the target and heaves (small vessel: 0.3 m + 0.1 m)
    z = [float(r["deck_z_m"]) for r in rows]
    assert float(rows[0]["deck_x_m"]) == 5.0 and max(z) - min(z) > 0.3
    assert (out / "figures" / "deck.png").is_file()
    assert "deck (at touchdown)" in (out / "report.html").read_text()


def test_strong_steady_wind_now_pushes_the_vehicle_off_its_landing(tmp_path):
    """Issue 18: with 40 m/s of wind the landing used to succeed (tilt 0.02 deg); the drag now
    needs more than the 35 deg tilt limit, so the run fails its criteria (exit 1)."""
    out = tmp_path / "w"
    res = runner.invoke(
        app, ["quadrotor", "--out", str(out), "--set", "disturbance.wind_mps=[40, 0, 0]", *FAST]
    )
    assert res.exit_code == 1, res.output
    summary = json.loads((out / "summary.json").read_text())
    assert summary["success"] is False


def test_criteria_detail_carries_the_values_and_limits_of_the_criteria(tmp_path):
    """summary.json's criteria_detail (issue 19's contract with the report): one entry per
    criterion, its value is the summary's own metric and its pass flag the criterion's."""
    out = tmp_path / "q"
    res = runner.invoke(app, ["quadrotor", "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    d = s["criteria_detail"]
    assert set(d) == set(s["criteria"])
    assert all(set(v) == {"value", "limit", "unit", "pass"} for v in d.values())
    assert {k: v["pass"] for k, v in d.items()} == s["criteria"]
    assert d["touchdown"] == {"value": None, "limit": None, "unit": "-", "pass": True}
    assert d["vertical_speed_le_0.2"]["value"] == s["touchdown_vertical_speed_mps"]
    assert d["vertical_speed_le_0.2"]["limit"] == 0.2
    assert d["horizontal_error_le_0.05"]["value"] == s["touchdown_position_error_m"]
    assert d["tilt_le_5deg"]["value"] == s["touchdown_tilt_deg"]
    assert d["thrust_within_limits"]["value"] == s["rotor_thrust_max_N"]
    assert d["thrust_within_limits"]["limit"] == s["config"]["vehicle"]["thrust_max_N"]
    assert "landed: yes" in res.output


def test_criteria_detail_of_failed_and_nonfinite_runs():
    from softlanding.quadrotor.closed_loop import NONFINITE
    from softlanding.quadrotor.config import criteria_detail, success_criteria

    o = {"status": 1, "touchdown_vertical_speed_mps": 0.3, "touchdown_position_error_m": 0.01,
         "touchdown_tilt_deg": 1.0, "rotor_thrust_min_N": -0.1,
         "rotor_thrust_max_N": 10.0}  # fmt: skip
    d = criteria_detail(o, 19.62)
    assert not d["vertical_speed_le_0.2"]["pass"] and d["vertical_speed_le_0.2"]["value"] == 0.3
    assert d["horizontal_error_le_0.05"]["pass"]
    assert not d["thrust_within_limits"]["pass"]  # the smallest thrust is negative
    assert success_criteria(o, 19.62) == {k: v["pass"] for k, v in d.items()}
    nf = {**o, "status": NONFINITE, "touchdown_vertical_speed_mps": float("nan")}
    d = criteria_detail(nf, 19.62)
    assert not any(v["pass"] for v in d.values())
    assert d["vertical_speed_le_0.2"]["value"] is None


def test_documented_api_call_reproduces_the_cli_run(tmp_path):
    """docs/quadrotor.md's Python API call (build_from_config + key(cfg.seed)) gives the CLI
    run's outcomes bit for bit; the run folder also holds the config it flew (config.json)."""
    import jax

    from softlanding.io.config import load_config
    from softlanding.quadrotor.closed_loop import make_simulator, outcomes
    from softlanding.quadrotor.config import QuadrotorConfig, build_from_config

    out = tmp_path / "q"
    res = runner.invoke(app, ["quadrotor", "--out", str(out), *FAST])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    cfg = load_config(QuadrotorConfig, None, FAST[1::2])
    assert json.loads((out / "config.json").read_text()) == cfg.model_dump(mode="json")
    params, settings = build_from_config(cfg, "landing", "adaptive", record=False)
    o = outcomes(make_simulator(settings)(params, jax.random.key(cfg.seed)))
    for key in ("attitude_rms_error_deg", "position_rms_error_m", "touchdown_position_error_m"):
        assert float(o[key]) == s[key], key
