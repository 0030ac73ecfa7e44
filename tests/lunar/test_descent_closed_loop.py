"""Closed loop on the constrained guidance (issue 13): fuel, thrust bounds, free t_f, statuses."""

from __future__ import annotations

import dataclasses
import functools
import math

import jax
import numpy as np
import pytest

from softlanding.lunar.cases import LUNAR
from softlanding.lunar.closed_loop import (
    ClosedLoopSettings,
    LandingStatus,
    make_closed_loop,
    nominal_dispersion,
    simulate_closed_loop,
    stack_dispersions,
)
from softlanding.lunar.config import (
    LunarConfig,
    closed_loop_flight_time,
    closed_loop_reference,
    closed_loop_settings,
)
from softlanding.lunar.descent import solve_descent
from softlanding.lunar.descent_loop import DescentGuidance
from softlanding.lunar.model import make_params

STEPS = 40
# LUNAR (report §3.4 with T in [212.5, 2125] N), uniform gravity, fuel, free t_f, N = 40
CFG = LunarConfig.model_validate(
    {
        "vehicle": {"min_thrust_N": LUNAR.thrust_min_N, "max_thrust_N": LUNAR.thrust_max_N},
        "guidance": {
            "objective": "fuel",
            "flight_time_s": "free",
            "gravity": "uniform",
            "steps": STEPS,
            "closed_loop_steps": STEPS,
            "closed_loop": True,
        },
    }
)
PARAMS = make_params(LUNAR.isp_s, "uniform")
NEW_SITE = [90.0, 30.0, 0.0]


@pytest.fixture(scope="module")
def reference():
    return closed_loop_reference(CFG, PARAMS)


@pytest.fixture(scope="module")
def settings(reference):
    """The configured closed loop with the truth thrust limits off, so that the thrust the
    truth receives is the guidance's command and its bounds can be checked."""
    s = closed_loop_settings(CFG, closed_loop_flight_time(CFG, reference))
    assert s.descent is not None and s.max_thrust_N == LUNAR.thrust_max_N
    return dataclasses.replace(s, min_thrust_N=0.0, max_thrust_N=math.inf)


@pytest.fixture(scope="module")
def fly(settings):
    return make_closed_loop(settings, trace=True)


def test_free_flight_time_is_the_reference_optimum_rounded(reference, settings):
    assert reference.converged
    # the margin (5 %) lengthens the optimum a little: 23.88 s at 2125 N, 24.22 s at 2019 N
    assert 23.5 < reference.flight_time_s < 25.0
    assert settings.flight_time_s == round(reference.flight_time_s, 2)


def test_nominal_closed_loop_lands_on_the_fuel_optimum_within_the_thrust_bounds(fly, settings):
    out, tr = fly(nominal_dispersion(), None)
    assert int(out.status) == LandingStatus.LANDED and bool(out.all_converged)
    assert int(out.n_infeasible_solves) == 0
    assert float(out.cutoff_position_error_m) < 1e-3
    assert float(out.cutoff_velocity_error_mps) < 1e-3
    assert float(out.touchdown_position_error_m) < 0.01
    # the open-loop fuel optimum with the engine's full range, free t_f (about 6.88 kg)
    x0 = [*LUNAR.r0_m, *LUNAR.v0_mps, LUNAR.m0_kg]
    opt = solve_descent(x0, LUNAR.site_m, LUNAR.cutoff_altitude_m, "free", STEPS, PARAMS,
                        LUNAR.thrust_min_N, LUNAR.thrust_max_N, LUNAR.dry_mass_kg)  # fmt: skip
    assert opt.converged and 6.8 < opt.fuel_kg < 7.0
    assert abs(float(out.fuel_used_kg) / opt.fuel_kg - 1.0) < 0.02
    # truth thrust (= the command here: no truth limits, no errors) within the engine's range;
    # the command m_est(t) a_k drops by one period's mass loss within an interval (0.013 % at
    # T_min: 0.069 kg/s on 520 kg), the transcription's documented order, so 1e-3 relative
    mag = np.linalg.norm(np.asarray(tr.thrust)[:-1], axis=1)
    assert mag.min() >= LUNAR.thrust_min_N * (1 - 1e-3)
    assert mag.max() <= LUNAR.thrust_max_N * (1 + 1e-9)
    # fuel-optimal: the engine sits at its lower bound for a long coast (max-min-max)
    t = np.asarray(tr.t)
    coast = mag <= LUNAR.thrust_min_N * 1.001
    assert np.sum(np.diff(t)[coast]) / t[-1] > 0.3  # 9 s of 24.2 s
    # the first plan keeps the margin: nothing above (1 - 0.05) T_max in the first second
    t = t[:-1]
    assert mag[t < 1.0].max() <= 0.95 * LUNAR.thrust_max_N * (1 + 1e-9)
    print(f"fuel {float(out.fuel_used_kg):.4f} kg vs optimum {opt.fuel_kg:.4f} kg")


def test_retargeting_during_a_constrained_closed_loop_lands_at_the_new_site(fly):
    out, tr = fly(nominal_dispersion(retarget_time_s=6.0, retarget_site_m=NEW_SITE), None)
    assert int(out.status) == LandingStatus.LANDED and bool(out.retargeted)
    np.testing.assert_allclose(np.asarray(out.site_m), NEW_SITE)
    assert float(out.cutoff_position_error_m) < 1e-3
    assert float(out.touchdown_position_error_m) < 0.01
    np.testing.assert_allclose(np.asarray(tr.site)[-1], NEW_SITE)


def _dispersed(i):
    rng = np.random.default_rng(100 + i)
    return nominal_dispersion(
        position_m=[rng.normal(0, 5), rng.normal(0, 5), 200 + rng.normal(0, 2)],
        velocity_mps=[5 + rng.normal(0, 0.3), -5 + rng.normal(0, 0.3), 5 + rng.normal(0, 0.3)],
        mass_kg=523.5 + rng.normal(0, 2),
        isp_s=315 + rng.normal(0, 3),
        thrust_scale=1 + rng.normal(0, 0.01),
        misalignment_rad=rng.normal(0, 0.003, 3),
        nav_position_noise_m=0.05,
        nav_velocity_noise_mps=0.005,
        mass_estimate_bias_kg=rng.normal(0, 2),
        site_m=LUNAR.site_m,
    )


def test_vmap_of_dispersed_constrained_landings_equals_single_runs(fly, settings):
    B = 3
    items = [_dispersed(i) for i in range(B)]
    keys = jax.random.split(jax.random.key(3), B)
    f = jax.vmap(jax.jit(functools.partial(simulate_closed_loop, settings=settings)))
    out = jax.device_get(f(stack_dispersions(items), keys))
    # runs 0 and 1 land; run 2's engine is 1.9 % weak: the last re-solves of the final
    # max-thrust burn find no plan within the planning bound (previous plan flown) and it ends
    # below the surface at cut-off (a known limitation, docs/assumptions.md)
    landed, missed = LandingStatus.LANDED, LandingStatus.NO_TOUCHDOWN
    np.testing.assert_array_equal(out.status, [landed, landed, missed])
    np.testing.assert_array_equal(out.n_infeasible_solves, [0, 0, 3])
    assert np.all(out.touchdown_position_error_m[:2] < 0.5)
    for i in range(B):
        single = jax.device_get(fly(items[i], keys[i])[0])
        assert int(single.status) == int(out.status[i])
        # two compiled programs of an iterative solve: equal to its tolerances, not to rounding
        np.testing.assert_allclose(single.fuel_used_kg, out.fuel_used_kg[i], rtol=1e-6)
        np.testing.assert_allclose(
            single.cutoff_position_error_m, out.cutoff_position_error_m[i], atol=1e-5
        )


def test_a_dive_the_engine_cannot_stop_is_guidance_infeasible(fly):
    """40 m/s down at 200 m: stopping needs about 333 m at the net 2.4 m/s^2 the engine gives
    (2125 N on 523.5 kg against lunar gravity), so no plan exists from the start."""
    out, tr = fly(nominal_dispersion(velocity_mps=[5.0, -5.0, -40.0]), None)
    assert int(out.status) == LandingStatus.GUIDANCE_INFEASIBLE
    assert int(np.asarray(tr.solve_status)[0]) == 2  # CStatus.INFEASIBLE
    assert int(out.n_infeasible_solves) >= 1 and not bool(out.all_converged)


def test_descent_settings_validation():
    with pytest.raises(ValueError, match="thrust_margin"):
        DescentGuidance(thrust_min_N=1000.0, thrust_max_N=2000.0, thrust_margin=0.6)
    with pytest.raises(ValueError, match="objective"):
        DescentGuidance(objective="time")
    with pytest.raises(ValueError, match="min_thrust_N"):
        ClosedLoopSettings(min_thrust_N=3000.0, max_thrust_N=2000.0)
    with pytest.raises(ValueError, match="free"):
        closed_loop_settings(CFG)
