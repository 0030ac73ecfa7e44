"""Lunar adapter: dispersed closed-loop G-MPSP landings (issue #4 section 1, lunar list).

Maps the campaign's scalar parameters onto
:class:`softlanding.lunar.closed_loop.Dispersion` and flies
:func:`softlanding.lunar.closed_loop.simulate_closed_loop_trace` (guidance re-solved at its
rate on the truth model). The nominal vehicle config is the lunar
:class:`softlanding.lunar.config.LunarConfig` (section ``[nominal]``); its closed-loop settings
come from :func:`softlanding.lunar.config.closed_loop_settings`, with the truth thrust limited to
``nominal.vehicle.max_thrust_N`` (a dispersed run may saturate the engine).

With the constrained guidance (issue 13: ``nominal.guidance.objective = "fuel"``, a minimum
thrust, a free flight time or a pointing/glide-slope/speed limit) every run re-solves the
constrained problem (:mod:`softlanding.lunar.descent_loop`) and the truth engine is held in
``[min_thrust_N, max_thrust_N]``. A free flight time is chosen once for the campaign, by the
open-loop solve on the *nominal* initial state
(:func:`softlanding.lunar.config.closed_loop_reference`), and every dispersed run flies it;
an infeasible nominal is refused when the campaign is loaded (naming ``nominal.<field>``). A
run whose guidance reports ``infeasible`` at its first solve to a site (t = 0, or the first
solve after its re-targeting decision) has status ``guidance_infeasible``, which is never a
success.

Parameters (defaults and their sources: ``docs/assumptions.md``)
--------------------------------------------------------------------------
initial state ``r0_{x,y,z}_m``, ``v0_{x,y,z}_mps``; ``m0_kg``; truth ``isp_s``;
``thrust_scale`` (truth / commanded magnitude); ``misalign_{x,y,z}_rad`` (rotation vector
from commanded to truth thrust direction); navigation errors on the state guidance sees:
biases ``nav_r_bias_{x,y,z}_m``, ``nav_v_bias_{x,y,z}_mps``, white-noise levels
``nav_r_noise_m``, ``nav_v_noise_mps`` (per axis, per guidance cycle), on-board mass estimate
error ``m_est_bias_kg``; re-targeting at ``retarget_time_s`` to the site shifted by
``retarget_d{x,y}_m`` from the original one. With no re-targeting in ``[nominal.retarget]``
the nominal event time is ``inf`` (never), so ``dist = "fixed"`` switches the event off.

Outcomes are those of :class:`softlanding.lunar.closed_loop.Outcomes`, plus the signed
touchdown error components (east, north) relative to the site in force, recomputed from the
cut-off state with the same closed-form free fall, and the truth propellant margin
``m0_kg - fuel_used_kg - nominal.vehicle.dry_mass_kg``.

Criteria: the campaign's default criteria are its nominal config's ``[nominal.criteria]``
(:class:`softlanding.lunar.config.CriteriaConfig`, the criteria of a single ``softlanding
lunar`` run, so a single run and a campaign judge a landing alike); a ``[criteria.<outcome>]``
table of the campaign overrides them per outcome.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import jax
import jax.numpy as jnp

from softlanding.core.errors import InputError
from softlanding.lunar.closed_loop import (
    Dispersion,
    LandingStatus,
    decision_cycle,
    decision_state,
    simulate_closed_loop_trace,
)
from softlanding.lunar.config import (
    LunarConfig,
    check_closed_loop,
    check_config,
    closed_loop_flight_time,
    closed_loop_reference,
    closed_loop_settings,
    constrained_guidance,
)
from softlanding.lunar.descent import infeasible_input_error
from softlanding.lunar.hazard_retarget import hazard_of, make_safe_choice
from softlanding.lunar.model import free_fall, make_params
from softlanding.montecarlo.adapter import Adapter, Outcome, Parameter

_XYZ = ("x", "y", "z")

PARAMETERS = (
    *(Parameter(f"r0_{a}_m", "m", f"initial position {a}, landing-site frame") for a in "xy"),
    Parameter("r0_z_m", "m", "initial altitude above the site plane", low=0.0, low_open=True),
    *(Parameter(f"v0_{a}_mps", "m/s", f"initial velocity {a}") for a in _XYZ),
    Parameter("m0_kg", "kg", "initial truth mass", low=0.0, low_open=True),
    Parameter("isp_s", "s", "truth specific impulse", low=0.0, low_open=True),
    Parameter("thrust_scale", "-", "truth / commanded thrust magnitude", low=0.0, low_open=True),
    *(
        Parameter(f"misalign_{a}_rad", "rad", f"thrust misalignment rotation about {a}")
        for a in _XYZ
    ),
    *(Parameter(f"nav_r_bias_{a}_m", "m", f"navigation position bias {a}") for a in _XYZ),
    *(Parameter(f"nav_v_bias_{a}_mps", "m/s", f"navigation velocity bias {a}") for a in _XYZ),
    Parameter("nav_r_noise_m", "m", "navigation position white noise, 1 sigma per axis", low=0.0),
    Parameter("nav_v_noise_mps", "m/s", "navigation velocity white noise, 1 sigma", low=0.0),
    Parameter("m_est_bias_kg", "kg", "error of the on-board initial mass estimate"),
    Parameter("retarget_time_s", "s", "time of the re-targeting decision (inf: none)", low=0.0),
    Parameter("retarget_dx_m", "m", "re-targeted site minus original site, x"),
    Parameter("retarget_dy_m", "m", "re-targeted site minus original site, y"),
    Parameter("hazard_dx_m", "m", "hazard-map offset x (registration error; min_fuel_safe)"),
    Parameter("hazard_dy_m", "m", "hazard-map offset y (registration error; min_fuel_safe)"),
)


def nominal(cfg: LunarConfig) -> dict[str, float]:
    """Nominal value of every parameter for the lunar config ``cfg``."""
    r0, v0 = cfg.initial.position_m, cfg.initial.velocity_mps
    site = cfg.target.site_m
    out = {f"r0_{a}_m": float(r0[i]) for i, a in enumerate(_XYZ)}
    out |= {f"v0_{a}_mps": float(v0[i]) for i, a in enumerate(_XYZ)}
    out |= {"m0_kg": cfg.vehicle.mass_kg, "isp_s": cfg.vehicle.isp_s, "thrust_scale": 1.0}
    for a in _XYZ:
        out[f"misalign_{a}_rad"] = 0.0
        out[f"nav_r_bias_{a}_m"] = 0.0
        out[f"nav_v_bias_{a}_mps"] = 0.0
    out |= {"nav_r_noise_m": 0.0, "nav_v_noise_mps": 0.0, "m_est_bias_kg": 0.0}
    rt = cfg.retarget
    out |= {"retarget_time_s": math.inf, "retarget_dx_m": 0.0, "retarget_dy_m": 0.0}
    if rt.enabled:
        out["retarget_time_s"] = float(rt.time_s)
    if rt.site_m is not None:
        out["retarget_dx_m"] = float(rt.site_m[0] - site[0])
        out["retarget_dy_m"] = float(rt.site_m[1] - site[1])
    out["hazard_dx_m"], out["hazard_dy_m"] = (float(v) for v in rt.hazard_offset_m)
    return out


#: Nominal campaign dispersions (1-sigma or bounds; justified in docs/assumptions.md).
DEFAULT_DISPERSIONS: dict[str, dict[str, Any]] = {
    "r0_x_m": {"dist": "normal", "sigma": 10.0},
    "r0_y_m": {"dist": "normal", "sigma": 10.0},
    "r0_z_m": {"dist": "normal", "sigma": 5.0},
    "v0_x_mps": {"dist": "normal", "sigma": 0.5},
    "v0_y_mps": {"dist": "normal", "sigma": 0.5},
    "v0_z_mps": {"dist": "normal", "sigma": 0.5},
    "m0_kg": {"dist": "normal", "sigma": 2.6},
    "isp_s": {"dist": "normal", "sigma": 3.15},
    "thrust_scale": {"dist": "normal", "sigma": 0.01},
    "misalign_x_rad": {"dist": "normal", "sigma": 0.0035},
    "misalign_y_rad": {"dist": "normal", "sigma": 0.0035},
    "nav_r_bias_x_m": {"dist": "normal", "sigma": 1.0},
    "nav_r_bias_y_m": {"dist": "normal", "sigma": 1.0},
    "nav_r_bias_z_m": {"dist": "normal", "sigma": 0.1},
    "nav_v_bias_x_mps": {"dist": "normal", "sigma": 0.05},
    "nav_v_bias_y_mps": {"dist": "normal", "sigma": 0.05},
    "nav_v_bias_z_mps": {"dist": "normal", "sigma": 0.03},
    "nav_r_noise_m": {"dist": "fixed", "value": 0.1},
    "nav_v_noise_mps": {"dist": "fixed", "value": 0.02},
    "m_est_bias_kg": {"dist": "normal", "sigma": 2.6},
    "retarget_time_s": {"dist": "uniform", "low": 10.0, "high": 40.0},
    "retarget_dx_m": {"dist": "uniform", "half_width": 20.0},
    "retarget_dy_m": {"dist": "uniform", "half_width": 20.0},
}

OUTCOMES = (
    Outcome("status", "-", "LandingStatus code", dtype="int32", stats=False),
    Outcome("all_converged", "-", "every G-MPSP solve converged", dtype="bool", stats=False),
    Outcome("n_failed_solves", "-", "G-MPSP solves that did not converge", dtype="int32"),
    Outcome("iterations_total", "-", "G-MPSP iterations over all solves", dtype="int32"),
    Outcome("retargeted", "-", "re-targeting event honoured", dtype="bool", stats=False),
    Outcome("touchdown_east_error_m", "m", "touchdown x minus site x"),
    Outcome("touchdown_north_error_m", "m", "touchdown y minus site y"),
    Outcome("touchdown_position_error_m", "m", "horizontal distance touchdown to site"),
    Outcome("touchdown_vertical_speed_mps", "m/s", "vertical touchdown speed (down > 0)"),
    Outcome("touchdown_horizontal_speed_mps", "m/s", "horizontal touchdown speed"),
    Outcome("cutoff_tilt_deg", "deg", "thrust tilt from vertical at cut-off"),
    Outcome("cutoff_position_error_m", "m", "truth cut-off position vs target"),
    Outcome("cutoff_velocity_error_mps", "m/s", "truth cut-off velocity vs target"),
    Outcome("fuel_used_kg", "kg", "truth propellant used"),
    Outcome("propellant_margin_kg", "kg", "truth propellant left (m0 - fuel used - dry mass)"),
    Outcome("peak_thrust_N", "N", "largest truth thrust"),
    Outcome("touchdown_time_s", "s", "time of touchdown"),
    Outcome("site_x_m", "m", "site in force at touchdown, x (after any re-targeting)"),
    Outcome("site_y_m", "m", "site in force at touchdown, y"),
    Outcome(
        "hazard_site_found",
        "-",
        "min_fuel_safe: a safe reachable site was chosen",
        dtype="bool",
        stats=False,
    ),
    Outcome(
        "site_safe",
        "-",
        "the site in force is safe on the undispersed hazard map (True without one)",
        dtype="bool",
        stats=False,
    ),
)

STATUS_NAMES = {int(s): s.name.lower() for s in LandingStatus}


def settings_of(cfg: LunarConfig):
    """Closed-loop settings of the nominal config (truth thrust limited to the engine's; a
    free flight time chosen by the reference solve on the nominal initial state)."""
    try:
        check_config(cfg, closed_loop=True)  # campaigns always fly the closed loop
        if not constrained_guidance(cfg):
            return dataclasses.replace(
                closed_loop_settings(cfg), max_thrust_N=cfg.vehicle.max_thrust_N
            )
        tf = cfg.guidance.flight_time_s
        if tf == "free":
            ref = _reference(cfg.model_dump_json())
            if ref.status == "infeasible":
                raise infeasible_input_error(ref)
            if not ref.converged:
                raise InputError(
                    "guidance.flight_time_s", f"the free flight time solve: {ref.message}"
                )
            tf = closed_loop_flight_time(cfg, ref)
        check_closed_loop(cfg, float(tf))
        return closed_loop_settings(cfg, float(tf))
    except InputError as err:
        raise InputError(f"nominal.{err.field}", err.message, got=err.got) from None


@functools.lru_cache(maxsize=8)
def _reference(cfg_json: str):
    """:func:`closed_loop_reference` once per nominal config (validation and build share it)."""
    cfg = LunarConfig.model_validate_json(cfg_json)
    return closed_loop_reference(cfg, make_params(cfg.vehicle.isp_s, cfg.guidance.gravity))


def build(cfg: LunarConfig):
    """Batched simulate function for the nominal lunar config ``cfg``."""
    settings = settings_of(cfg)
    site = jnp.asarray(cfg.target.site_m, dtype=jnp.float64)
    re_z = float(cfg.retarget.site_m[2]) if cfg.retarget.site_m is not None else float(site[2])
    dry = jnp.float64(cfg.vehicle.dry_mass_kg)
    lp = make_params(settings.isp_s, settings.gravity)
    hazard = hazard_of(cfg) if cfg.retarget.hazard_aware else None
    choose = None if hazard is None else make_safe_choice(cfg, settings, hazard)
    true_offset = jnp.asarray(cfg.retarget.hazard_offset_m, dtype=jnp.float64)

    def one(s: dict[str, jax.Array], key: jax.Array) -> dict[str, jax.Array]:
        vec = lambda f: jnp.stack([s[f.format(a)] for a in _XYZ])  # noqa: E731
        params = Dispersion(
            position_m=vec("r0_{}_m"),
            velocity_mps=vec("v0_{}_mps"),
            mass_kg=s["m0_kg"],
            isp_s=s["isp_s"],
            thrust_scale=s["thrust_scale"],
            misalignment_rad=vec("misalign_{}_rad"),
            nav_position_bias_m=vec("nav_r_bias_{}_m"),
            nav_velocity_bias_mps=vec("nav_v_bias_{}_mps"),
            nav_position_noise_m=s["nav_r_noise_m"],
            nav_velocity_noise_mps=s["nav_v_noise_mps"],
            mass_estimate_bias_kg=s["m_est_bias_kg"],
            site_m=site,
            retarget_time_s=s["retarget_time_s"],
            retarget_site_m=jnp.stack(
                [site[0] + s["retarget_dx_m"], site[1] + s["retarget_dy_m"], jnp.float64(re_z)]
            ),
        )
        found = jnp.bool_(False)
        if choose is not None:  # fly to the decision, choose on the dispersed map, fly again
            first = params._replace(retarget_time_s=jnp.float64(jnp.inf))
            _, tr0 = simulate_closed_loop_trace(first, key, settings)
            j, valid = decision_cycle(settings, s["retarget_time_s"])
            x_nav, t_j = decision_state(first, key, settings, tr0, j)
            offset = jnp.stack([s["hazard_dx_m"], s["hazard_dy_m"]])
            ok, chosen, _ = choose(x_nav, t_j, offset)
            found = ok & valid
            params = params._replace(
                retarget_time_s=jnp.where(found, s["retarget_time_s"], jnp.inf),
                retarget_site_m=jnp.where(found, chosen, params.retarget_site_m),
            )
        out, trace = simulate_closed_loop_trace(params, key, settings)
        zF = trace.x[-1]
        _, r_td, _ = free_fall(zF[0:3], zF[3:6], out.site_m[2], lp)
        res = {o.name: getattr(out, o.name) for o in OUTCOMES if hasattr(out, o.name)}
        touched = jnp.isfinite(out.touchdown_time_s)  # NaN without a touchdown
        res["touchdown_east_error_m"] = jnp.where(touched, r_td[0] - out.site_m[0], jnp.nan)
        res["touchdown_north_error_m"] = jnp.where(touched, r_td[1] - out.site_m[1], jnp.nan)
        res["propellant_margin_kg"] = s["m0_kg"] - out.fuel_used_kg - dry
        res["site_x_m"], res["site_y_m"] = out.site_m[0], out.site_m[1]
        res["hazard_site_found"] = found
        res["site_safe"] = (
            jnp.bool_(True)
            if hazard is None
            else hazard.is_safe_jax(out.site_m[0], out.site_m[1], true_offset)
        )
        return res

    return jax.vmap(one)


def nominal_criteria(cfg: LunarConfig) -> dict[str, dict[str, float]]:
    """The campaign's default criteria: those of the nominal single run (``cfg.criteria``)."""
    c = cfg.criteria
    return {
        "touchdown_vertical_speed_mps": {"max": c.max_vertical_speed_mps},
        "touchdown_horizontal_speed_mps": {"max": c.max_horizontal_speed_mps},
        "touchdown_position_error_m": {"max": c.max_miss_distance_m},
        "propellant_margin_kg": {"min": c.min_propellant_margin_kg},
    }


ADAPTER = Adapter(
    name="lunar",
    version="3",
    config_model=LunarConfig,
    parameters=PARAMETERS,
    nominal=nominal,
    default_dispersions=DEFAULT_DISPERSIONS,
    build=build,
    outcomes=OUTCOMES,
    status_names=STATUS_NAMES,
    ok_status=(int(LandingStatus.LANDED), int(LandingStatus.GUIDANCE_FAILURE)),
    default_criteria=nominal_criteria(LunarConfig()),
    nominal_criteria=nominal_criteria,
    scatter=("touchdown_east_error_m", "touchdown_north_error_m"),
    radius_outcome="touchdown_position_error_m",
    histograms=("fuel_used_kg", "touchdown_vertical_speed_mps", "touchdown_horizontal_speed_mps"),
    validate=settings_of,
    source_packages=("softlanding.lunar", "softlanding.gmpsp"),
)
