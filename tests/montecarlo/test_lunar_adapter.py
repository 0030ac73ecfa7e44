"""Lunar adapter end to end: mapping onto the closed loop, replay, signed touchdown errors."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from softlanding.core.errors import InputError
from softlanding.core.prng import run_key
from softlanding.lunar.closed_loop import make_closed_loop, nominal_dispersion
from softlanding.lunar.config import LunarConfig, closed_loop_settings
from softlanding.montecarlo import load_adapter, load_campaign, make_campaign
from softlanding.montecarlo.dispersions import SIMULATE_TAG
from softlanding.montecarlo.runner import evaluate_indices, replay

LUNAR = load_adapter("lunar")


def campaign(*sets: str):
    cfg, _ = load_campaign(LUNAR, None, list(sets))
    return make_campaign("lunar", cfg)


def test_dispersed_runs_match_the_closed_loop_and_replay():
    c = campaign("runs=4", "chunk_size=2", "seed=21")
    a, b = evaluate_indices(c, np.arange(2)), evaluate_indices(c, np.arange(2, 4))
    rows = {k: np.concatenate([a[k], b[k]]) for k in a}
    assert set(rows["status"]) <= {0, 1}
    assert len(set(rows["m0_kg"])) == 4
    assert rows["retargeted"].all()  # default: uniform event time in [10, 40] s
    assert np.all((rows["retarget_time_s"] >= 10) & (rows["retarget_time_s"] <= 40))
    np.testing.assert_allclose(
        np.hypot(rows["touchdown_east_error_m"], rows["touchdown_north_error_m"]),
        rows["touchdown_position_error_m"],
        rtol=1e-9,
        atol=1e-9,
    )
    # the same landing flown directly through the lunar closed loop, fields mapped by hand
    settings = dataclasses.replace(closed_loop_settings(LunarConfig()), max_thrust_N=2000.0)
    fly = make_closed_loop(settings)
    site = np.array([100.0, 20.0, 0.0])
    for k in (0, 3):
        v = {name: rows[name][k] for name in LUNAR.parameter_names}
        xyz = lambda f, v=v: [v[f.format(ax)] for ax in "xyz"]  # noqa: E731
        params = nominal_dispersion(
            position_m=xyz("r0_{}_m"),
            velocity_mps=xyz("v0_{}_mps"),
            mass_kg=v["m0_kg"],
            isp_s=v["isp_s"],
            thrust_scale=v["thrust_scale"],
            misalignment_rad=xyz("misalign_{}_rad"),
            nav_position_bias_m=xyz("nav_r_bias_{}_m"),
            nav_velocity_bias_mps=xyz("nav_v_bias_{}_mps"),
            nav_position_noise_m=v["nav_r_noise_m"],
            nav_velocity_noise_mps=v["nav_v_noise_mps"],
            mass_estimate_bias_kg=v["m_est_bias_kg"],
            retarget_time_s=v["retarget_time_s"],
            retarget_site_m=site + [v["retarget_dx_m"], v["retarget_dy_m"], 0.0],
        )
        key = jax.random.fold_in(run_key(21, k), SIMULATE_TAG)
        ref = jax.device_get(fly(params, key))
        for name in (
            "touchdown_position_error_m",
            "touchdown_vertical_speed_mps",
            "touchdown_horizontal_speed_mps",
            "fuel_used_kg",
            "peak_thrust_N",
            "cutoff_tilt_deg",
        ):
            np.testing.assert_allclose(rows[name][k], getattr(ref, name), rtol=1e-9, atol=1e-9)
        assert rows["status"][k] == ref.status
        np.testing.assert_allclose(
            rows["propellant_margin_kg"][k],
            v["m0_kg"] - float(ref.fuel_used_kg) - 450.0,
            rtol=1e-12,
        )
    row = replay(c, 3)
    assert isinstance(row.pop("success"), bool)  # the table's success flag comes along
    for name in c.adapter.variants:
        assert isinstance(row.pop(f"success_{name}"), bool)
    assert set(row) == set(rows)
    for name, value in row.items():
        assert rows[name][3] == value, name
    # chunk size 1 (another program: another batch shape) gives the same table to 1e-12
    # relative (docs/montecarlo.md, "Reproducibility"); inputs and status codes exactly
    one = campaign("runs=4", "chunk_size=1", "seed=21")
    for k in range(4):
        single = evaluate_indices(one, np.array([k]))
        for name, value in single.items():
            ref = rows[name][k : k + 1]
            if name in c.adapter.parameter_names or value.dtype.kind in "iub":
                np.testing.assert_array_equal(value, ref, err_msg=name)
            else:
                np.testing.assert_allclose(value, ref, rtol=1e-12, atol=1e-12, err_msg=name)


def test_bad_nominal_is_named_before_any_run():
    with pytest.raises(InputError) as info:
        load_campaign(LUNAR, None, ["nominal.vehicle.dry_mass_kg=600"])
    assert info.value.field == "nominal.vehicle.dry_mass_kg"
    with pytest.raises(InputError, match="dispersions.m0_kg.mean"):
        load_campaign(LUNAR, None, ["dispersions.m0_kg.mean=-5"])


def test_a_lander_that_runs_out_of_propellant_is_not_a_success():
    """1 kg of propellant for a descent that needs about 12 kg: the engine flames out at the
    dry mass (450 kg) and the run is reported as such, never as a landing."""
    import pandas as pd

    from softlanding.lunar.closed_loop import LandingStatus
    from softlanding.montecarlo.config import criteria_of
    from softlanding.montecarlo.stats import add_success_columns

    c = campaign(
        "runs=2", "chunk_size=2", "dispersions.m0_kg.dist=fixed", "dispersions.m0_kg.value=451"
    )
    rows = evaluate_indices(c, np.arange(2))
    assert list(rows["status"]) == [LandingStatus.PROPELLANT_DEPLETED] * 2
    assert np.all(rows["fuel_used_kg"] <= 1.0 + 0.05)  # at most one substep past the dry mass
    df = add_success_columns(LUNAR, pd.DataFrame(rows), criteria_of(LUNAR, c.cfg))
    assert not df["success"].any()


def test_campaign_criteria_are_the_nominal_runs_criteria():
    """A campaign judges a landing as a single `softlanding lunar` run does: its default
    criteria are [nominal.criteria]; a [criteria] table overrides them; neither enters the hash
    (they judge, they do not compute)."""
    from softlanding.montecarlo.config import criteria_of

    base = campaign("runs=2")
    crit = criteria_of(LUNAR, base.cfg)
    assert crit["touchdown_vertical_speed_mps"].max == 3.0
    assert crit["touchdown_horizontal_speed_mps"].max == 0.5
    assert crit["touchdown_position_error_m"].max == 5.0
    assert crit["propellant_margin_kg"].min == 0.0
    tight = campaign(
        "runs=2",
        "nominal.criteria.max_miss_distance_m=2",
        "nominal.criteria.min_propellant_margin_kg=10",
        "criteria.touchdown_vertical_speed_mps.max=2.5",
    )
    crit = criteria_of(LUNAR, tight.cfg)
    assert crit["touchdown_position_error_m"].max == 2.0
    assert crit["propellant_margin_kg"].min == 10.0
    assert crit["touchdown_vertical_speed_mps"].max == 2.5  # the campaign's own table wins
    assert tight.hash == base.hash


def test_constrained_campaign_reports_infeasible_guidance_by_name():
    """Issue 13: a campaign on the fuel-optimal guidance (thrust in [212.5, 2125] N, free t_f
    chosen once on the nominal state). Runs that start diving faster than the engine can stop
    (v0_z down to -60 m/s at 200 m) have no plan: status guidance_infeasible, never a success,
    counted under its own name; the others land."""
    import pandas as pd

    from softlanding.lunar.closed_loop import LandingStatus
    from softlanding.montecarlo.config import criteria_of
    from softlanding.montecarlo.stats import add_success_columns, summarize, summary_markdown

    c = campaign(
        "runs=6", "chunk_size=6", "seed=5", "default_dispersions=false",
        "nominal.guidance.objective=fuel", "nominal.guidance.flight_time_s=free",
        "nominal.guidance.steps=40", "nominal.guidance.gravity=uniform",
        "nominal.vehicle.min_thrust_N=212.5", "nominal.vehicle.max_thrust_N=2125",
        "dispersions.v0_z_mps.dist=uniform", "dispersions.v0_z_mps.low=-60",
        "dispersions.v0_z_mps.high=5",
    )  # fmt: skip
    rows = evaluate_indices(c, np.arange(6))
    infeasible = rows["status"] == LandingStatus.GUIDANCE_INFEASIBLE
    assert infeasible.any() and not infeasible.all(), rows["status"]
    # the engine's net 2.4 m/s^2 stops at most ~31 m/s within 200 m: the split is physical
    np.testing.assert_array_equal(infeasible, rows["v0_z_mps"] < -25.0)
    ok = (LandingStatus.LANDED, LandingStatus.GUIDANCE_FAILURE)
    assert np.all(np.isin(rows["status"][~infeasible], ok))
    df = add_success_columns(LUNAR, pd.DataFrame(rows | {"run": np.arange(6)}),
                             criteria_of(LUNAR, c.cfg))  # fmt: skip
    assert not df["success"][infeasible].any()
    s = summarize(LUNAR, df, criteria_of(LUNAR, c.cfg), seed=5)
    assert s["status_counts"]["guidance_infeasible"] == int(infeasible.sum())
    assert "| guidance_infeasible |" in summary_markdown(LUNAR, s)


def test_constrained_campaign_with_an_infeasible_nominal_is_refused_before_any_run():
    with pytest.raises(InputError) as info:
        load_campaign(LUNAR, None, [
            "nominal.guidance.objective=fuel", "nominal.guidance.flight_time_s=free",
            "nominal.guidance.steps=40", "nominal.vehicle.min_thrust_N=50",
            "nominal.vehicle.max_thrust_N=700", "nominal.guidance.flight_time_bracket_s=[10, 20]",
        ])  # fmt: skip
    assert info.value.field.startswith("nominal.") and "infeasible" in info.value.message
