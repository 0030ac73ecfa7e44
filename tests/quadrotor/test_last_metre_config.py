"""Config keys of the last metre: validated like the existing keys, switches off by default."""

from __future__ import annotations

import pytest

from softlanding.core.errors import InputError
from softlanding.io.config import load_config
from softlanding.quadrotor.config import (
    LANDING_LAST_METRE_DURATION_S,
    SPIRAL_LAST_METRE_DURATION_S,
    QuadrotorConfig,
    build_from_config,
    check_config,
    flight_steps,
)


def _cfg(*sets):
    return load_config(QuadrotorConfig, None, list(sets))


def test_defaults_leave_the_report_plant():
    cfg = _cfg()
    p, s = build_from_config(cfg, "landing", "adaptive", record=False)
    assert p.plant.ground is None and p.dryden is None
    assert not s.gear and s.turbulence == "gauss_markov"
    assert flight_steps(cfg)[0] == 20.0


def test_switches_build_the_models():
    cfg = _cfg(
        "ground_effect.model=cheeseman_bennett", "landing_gear.enabled=true",
        "turbulence.model=dryden", "turbulence.w20_mps=7.7",
    )  # fmt: skip
    check_config(cfg)
    p, s = build_from_config(cfg, "landing", "di", record=False)
    assert float(p.plant.ground.effect.model) == 1.0 and float(p.plant.ground.gear.on) == 1.0
    assert float(p.dryden.w20) == pytest.approx(7.7)
    assert s.gear and s.turbulence == "dryden"
    assert flight_steps(cfg)[0] == LANDING_LAST_METRE_DURATION_S
    assert flight_steps(cfg, "spiral")[0] == SPIRAL_LAST_METRE_DURATION_S  # 26 s + cushion
    assert s.n_steps == round(LANDING_LAST_METRE_DURATION_S * cfg.simulation.rate_hz)


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        (["ground_effect.model=moon"], "ground_effect.model"),
        (["ground_effect.z_min_ratio=0.1"], "ground_effect.z_min_ratio"),
        (["landing_gear.damping_ratio=1.0"], "landing_gear.damping_ratio"),
        (["landing_gear.friction_mu=-0.1"], "landing_gear.friction_mu"),
        (["turbulence.w20_mps=100"], "turbulence.w20_mps"),
        (["turbulence.model=karman"], "turbulence.model"),
    ],
)
def test_out_of_range_values_name_their_field(sets, field):
    with pytest.raises(InputError) as e:
        check_config(_cfg(*sets))
    assert field in str(e.value)


@pytest.mark.parametrize(
    ("sets", "field"),
    [
        # legs too stiff for the step: sqrt(4 k / m) dt > 0.5
        (["landing_gear.enabled=true", "landing_gear.leg_stiffness_N_per_m=1e6"],
         "landing_gear.leg_stiffness_N_per_m"),
        # two turbulence models at once
        (["turbulence.model=dryden", "disturbance.gust_sigma_mps=1"],
         "disturbance.gust_sigma_mps"),
        # Sanchez-Cuevas denominator near zero at the clamp
        (["ground_effect.model=sanchez_cuevas", "ground_effect.z_min_ratio=0.3",
          "ground_effect.body_lift_coefficient=5", "ground_effect.rotor_radius_m=1.0"],
         "ground_effect.z_min_ratio"),
    ],
)  # fmt: skip
def test_cross_field_checks(sets, field):
    with pytest.raises(InputError) as e:
        check_config(_cfg(*sets))
    assert field in str(e.value)
