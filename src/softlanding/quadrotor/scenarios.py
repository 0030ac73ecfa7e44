"""Builders of :class:`~softlanding.quadrotor.closed_loop.SimParams` for the two scenarios.

:func:`build_case` turns plain keyword values (what the config holds) into the pytree and the
static settings; :func:`nominal_case` gives the defaults (nominal X-4 landing or spiral).
"""

from __future__ import annotations

import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from softlanding.quadrotor import contact, deck, deck_track, ground
from softlanding.quadrotor import turbulence as tb
from softlanding.quadrotor import vehicle as veh
from softlanding.quadrotor.aero import AeroParams
from softlanding.quadrotor.closed_loop import SimParams, SimSettings
from softlanding.quadrotor.controller import make_controller_params
from softlanding.quadrotor.plant import GroundModel, PlantParams, rotor_hubs
from softlanding.quadrotor.reference import RefParams

#: scenarios of :func:`build_case`
SCENARIOS = ("landing", "spiral", "deck")
#: deck motion sensor std ``[heave m, roll deg, pitch deg, heave' m/s, roll' deg/s, pitch'
#: deg/s]``: the order of a ship's motion reference unit (our choice, docs/assumptions.md)
DECK_SENSOR_NOISE = (0.02, 0.1, 0.1, 0.02, 0.2, 0.2)
_D = math.pi / 180.0
#: s, default horizon of the deck scenario (the landing timings, plus time to settle)
DECK_DURATION_S = 30.0

#: default scenario timings [s] and geometry
LANDING = {"t_descent": 15.0, "t_horiz": 10.0, "duration": 20.0}
SPIRAL = {
    "t_descent": 26.0,
    "t_horiz": 10.0,
    "duration": 30.0,
    "radius": 4.0,
    "omega": 1.0,
    "t_ramp": 4.0,
    "t_shrink": 18.0,
    "t_shrink_end": 24.0,
}


def aero_params(
    *,
    rotor_drag: bool = True,
    inflow: bool = True,
    body_drag: bool = True,
    rotor_drag_scale: float = 1.0,
    body_drag_area_m2: tuple[float, float, float] = veh.BODY_DRAG_AREA_M2,
) -> AeroParams:
    """X-4 :class:`~softlanding.quadrotor.aero.AeroParams` (coefficients from vehicle.py)."""
    f = jnp.asarray
    k_flap = veh.ROTOR_DRAG_FLAP * rotor_drag_scale
    k_d = k_flap + veh.ROTOR_DRAG_BLADE * rotor_drag_scale
    on = 1.0 if rotor_drag else 0.0
    return AeroParams(
        rho=f(veh.RHO_AIR),
        thrust_coeff=f(veh.THRUST_COEFF),
        k_d=f(on * k_d),
        k_d_flap=f(on * k_flap),
        inflow_on=f(1.0 if inflow else 0.0),
        k_bet=f(veh.INFLOW_K_BET),
        k_mu=f(veh.INFLOW_K_MU),
        disc_area=f(veh.DISC_AREA_M2),
        cda=f(np.asarray(body_drag_area_m2, float) * (1.0 if body_drag else 0.0)),
    )


def build_case(
    *,
    scenario: str = "landing",
    controller: str = "adaptive",
    rule: str = "robust",
    rate_hz: float = 1000.0,
    duration_s: float | None = None,
    start_m: tuple[float, float, float] = (4.0, 4.0, 10.0),
    target_m: tuple[float, float, float] = (5.0, 5.0, 0.05),
    touchdown_speed_mps: float = 0.1,
    descent_time_s: float | None = None,
    initial_attitude_deg: tuple[float, float, float] = (0.0, 0.0, 0.0),
    initial_position_error_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    mass_kg: float = veh.MASS_KG,
    inertia_kgm2: tuple[float, float, float] = veh.INERTIA_KGM2,
    model_mass_kg: float | None = None,
    model_inertia_kgm2: tuple[float, float, float] | None = None,
    arm_m: float = veh.ARM_M,
    drag_per_thrust_m: float = veh.DRAG_PER_THRUST_M,
    thrust_max_N: float = veh.THRUST_MAX_N,
    motor_tau_s: float = 0.0,
    blade_flapping: bool = True,
    flapping_scale: float = 1.0,
    rotor_height_m: float = veh.ROTOR_HEIGHT_M,
    hub_stiffness_Nm_per_rad: float = veh.K_BETA_STIFF,
    misalignment_moment_Nm: tuple[float, float, float] = (0.0, 0.0, 0.0),
    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0),
    gust_sigma_mps: float = 0.0,
    gust_tau_s: float = 2.0,
    rotor_drag: bool = True,
    inflow: bool = True,
    body_drag: bool = True,
    rotor_drag_scale: float = 1.0,
    body_drag_area_m2: tuple[float, float, float] = veh.BODY_DRAG_AREA_M2,
    attitude_noise_deg: float = 0.5,
    gyro_noise_radps: float = 0.02,
    gps_noise_m: float = 0.0,
    gps_velocity_noise_mps: float = 0.0,
    attitude_rate_hz: float | None = None,
    gyro_rate_hz: float | None = None,
    gps_rate_hz: float | None = None,
    process_noise_radps2: float = 0.0,
    spiral_radius_m: float = SPIRAL["radius"],
    spiral_omega_radps: float = SPIRAL["omega"],
    t_learn_s: float = 3.0,
    ground_effect_model: str = "none",
    rotor_radius_m: float = veh.ROTOR_RADIUS_M,
    ground_effect_z_min_ratio: float = ground.Z_MIN_RATIO,
    ground_effect_k_b: float = ground.K_B_SANCHEZ_CUEVAS,
    ground_effect_always: bool = False,
    landing_gear: bool = False,
    foot_radius_m: float = contact.R_FOOT_M,
    leg_stiffness_N_per_m: float = contact.LEG_STIFFNESS_N_PER_M,
    leg_damping_ratio: float = contact.LEG_DAMPING_RATIO,
    friction_mu: float = contact.FRICTION_MU,
    surface: deck.SurfaceParams | None = None,
    turbulence: str = "gauss_markov",
    dryden_w20_mps: float = 0.0,
    dryden_v_min_mps: float = tb.V_MIN_MPS,
    deck_sensor_noise: tuple[float, ...] = DECK_SENSOR_NOISE,
    deck_sensor_rate_hz: float | None = None,
    deck_tracking: dict[str, float] | None = None,
    record_every: int = 0,
    controller_overrides: dict[str, Any] | None = None,
) -> tuple[SimParams, SimSettings]:
    """Assemble ``(SimParams, SimSettings)`` from plain values (SI; angles in degrees where
    the name says so). Sensor rates must divide ``rate_hz`` (None = every step).

    ``descent_time_s`` (None = the scenario's, :data:`LANDING` / :data:`SPIRAL`) is when the
    reference reaches the ground.

    The aerodynamic forces of :mod:`softlanding.quadrotor.aero` are on by default
    (``rotor_drag``, ``inflow``, ``body_drag``); ``rotor_drag_scale`` multiplies k_d. The rotor
    drag uses the X-4's own C1, not ``flapping_scale`` (which scales the report's flapping
    moment only).

    The last metre: ``ground_effect_model`` in :data:`~softlanding.quadrotor.ground.GE_MODELS`
    and ``landing_gear`` (feet ``target_m[2]`` below the CoG) build ``plant.ground`` over
    ``surface`` (default: level ground at z = 0); both off leave ``plant.ground = None``, the
    report's plant, bit for bit. ``ground_effect_always`` builds the ground-effect model even
    for ``"none"`` (gain 1 exactly, selected at run time): programs that differ only in the
    model then share one compilation (the ``--compare`` last-metre block). ``turbulence`` =
    ``"gauss_markov"`` (``gust_*``) or ``"dryden"`` (``dryden_*``, MIL-F-8785C low altitude,
    W20 in m/s).

    ``scenario = "deck"``: the landing onto the moving ``surface`` (default: the
    ``"sea_state_4"`` deck of :data:`~softlanding.quadrotor.deck.DECK_MOTIONS` centred under the
    target, at rest at z = 0; ``target_m[2]`` is the CoG height above it at contact). The
    controller tracks the deck's predicted heave (:mod:`softlanding.quadrotor.deck_track`,
    ``deck_tracking`` = keyword arguments of its ``make_params``) from a deck motion sensor of
    std ``deck_sensor_noise`` ``[heave m, roll deg, pitch deg, heave' m/s, roll' deg/s, pitch'
    deg/s]`` sampled at ``deck_sensor_rate_hz`` (None = every step)."""
    if scenario not in SCENARIOS:
        raise ValueError(f"scenario must be one of {SCENARIOS}")
    f = jnp.asarray
    dt = 1.0 / rate_hz
    on_deck = scenario == "deck"
    if on_deck and surface is None:
        surface = deck.named_surface("sea_state_4", (target_m[0], target_m[1], 0.0))
    sc = SPIRAL if scenario == "spiral" else LANDING
    default = DECK_DURATION_S if on_deck else sc["duration"]
    duration = default if duration_s is None else duration_s
    ref = RefParams(
        p0=f(np.asarray(start_m, float)),
        target=f(np.asarray(target_m, float)),
        t_descent=f(sc["t_descent"] if descent_time_s is None else descent_time_s),
        v_td=f(touchdown_speed_mps),
        t_horiz=f(sc["t_horiz"]),
        spiral=f(1.0 if scenario == "spiral" else 0.0),
        radius=f(spiral_radius_m),
        omega=f(spiral_omega_radps),
        t_ramp=f(SPIRAL["t_ramp"]),
        t_shrink=f(SPIRAL["t_shrink"]),
        t_shrink_end=f(SPIRAL["t_shrink_end"]),
    )
    ctrl_kw: dict[str, Any] = {
        "att_noise_rad": math.radians(attitude_noise_deg),
        "gyro_noise_radps": gyro_noise_radps,
    }
    ctrl_kw.update(controller_overrides or {})
    cp = make_controller_params(
        dt=dt,
        mass=mass_kg if model_mass_kg is None else model_mass_kg,
        inertia=inertia_kgm2 if model_inertia_kgm2 is None else model_inertia_kgm2,
        arm=arm_m,
        kappa=drag_per_thrust_m,
        thrust_max=thrust_max_N,
        ref=ref,
        gravity=veh.G,
        deck=deck_track.make_params(dt=dt, **(deck_tracking or {})) if on_deck else None,
        **ctrl_kw,
    )
    plant = PlantParams(
        mass=f(mass_kg),
        inertia=f(np.asarray(inertia_kgm2, float)),
        arm=f(arm_m),
        kappa=f(drag_per_thrust_m),
        gravity=f(veh.G),
        flap_on=f(1.0 if blade_flapping else 0.0),
        h=f(rotor_height_m),
        c1=f(veh.C1_RAD_PER_MPS * flapping_scale),
        c2=f(veh.C2_RAD_PER_RADPS * flapping_scale),
        k_beta=f(hub_stiffness_Nm_per_rad),
        misalign=f(np.asarray(misalignment_moment_Nm, float)),
        aero=aero_params(
            rotor_drag=rotor_drag,
            inflow=inflow,
            body_drag=body_drag,
            rotor_drag_scale=rotor_drag_scale,
            body_drag_area_m2=body_drag_area_m2,
        ),
        ground=_ground_model(
            ground_effect_model,
            rotor_radius_m,
            ground_effect_z_min_ratio,
            ground_effect_k_b,
            ground_effect_always,
            landing_gear,
            foot_radius_m,
            target_m[2],
            leg_stiffness_N_per_m,
            leg_damping_ratio,
            friction_mu,
            mass_kg,
            arm_m,
            rotor_height_m,
            surface,
        ),  # fmt: skip
    )
    x0 = np.zeros(12)
    x0[:3] = np.asarray(start_m, float) + np.asarray(initial_position_error_m, float)
    x0[6:9] = np.radians(np.asarray(initial_attitude_deg, float))
    params = SimParams(
        plant=plant,
        ctrl=cp,
        thrust_max=f(thrust_max_N),
        motor_tau=f(motor_tau_s),
        x0=f(x0),
        wind=f(np.asarray(wind_mps, float)),
        gust_sigma=f(gust_sigma_mps),
        gust_tau=f(gust_tau_s),
        att_noise=f(math.radians(attitude_noise_deg)),
        gyro_noise=f(gyro_noise_radps),
        gps_pos_noise=f(gps_noise_m),
        gps_vel_noise=f(gps_velocity_noise_mps),
        proc_noise=f(process_noise_radps2),
        h_gear=f(target_m[2]),
        v_crash=f(1.0),
        tilt_crash=f(math.radians(30.0)),
        tilt_tipover=f(math.radians(80.0)),
        t_learn=f(t_learn_s),
        dryden=(
            tb.DrydenParams(
                w20=f(dryden_w20_mps),
                v_min=f(dryden_v_min_mps),
                mean_wind=f(np.asarray(wind_mps, float)),
            )
            if turbulence == "dryden"
            else None
        ),
        deck_noise=(
            f(np.asarray(deck_sensor_noise, float) * np.array([1, _D, _D, 1, _D, _D]))
            if on_deck
            else None
        ),
    )

    def every(r: float | None) -> int:
        return 1 if r is None else max(1, round(rate_hz / r))

    settings = SimSettings(
        n_steps=round(duration * rate_hz),
        controller=controller,
        rule=rule,
        att_every=every(attitude_rate_hz),
        gyro_every=every(gyro_rate_hz),
        gps_every=every(gps_rate_hz),
        record_every=record_every,
        gear=bool(landing_gear),
        turbulence=turbulence,
        deck=on_deck,
        deck_every=every(deck_sensor_rate_hz),
    )
    return params, settings


def _ground_model(
    model: str,
    radius: float,
    z_min_ratio: float,
    k_b: float,
    ge_always: bool,
    gear_on: bool,
    foot_radius: float,
    leg_length: float,
    stiffness: float,
    zeta: float,
    mu: float,
    mass: float,
    arm: float,
    rotor_height: float,
    surface: deck.SurfaceParams | None,
) -> GroundModel | None:
    if model not in ground.GE_MODELS:
        raise ValueError(f"ground_effect_model must be one of {sorted(ground.GE_MODELS)}")
    if model == "none" and not gear_on and surface is None:
        return None
    f = jnp.asarray
    eff = (
        None
        if model == "none" and not ge_always
        else ground.GroundEffectParams(
            model=f(float(ground.GE_MODELS[model])),
            radius=f(radius),
            z_min_ratio=f(z_min_ratio),
            d=f(math.sqrt(2.0) * arm),
            b=f(2.0 * arm),
            k_b=f(k_b),
        )
    )
    gear = (
        None
        if not gear_on
        else contact.GearParams(
            feet=contact.feet_plus(foot_radius, leg_length),
            stiffness=f(stiffness),
            damping=f(contact.leg_damping(stiffness, mass, zeta)),
            mu=f(mu),
            v_eps=f(contact.SLIP_EPS_MPS),
            on=f(1.0 if gear_on else 0.0),
        )
    )
    surf = deck.flat_ground(0.0) if surface is None else surface
    return GroundModel(eff, gear, surf, rotor_hubs(arm, rotor_height))


def nominal_case(
    scenario: str = "landing", controller: str = "adaptive", **kw: Any
) -> tuple[SimParams, SimSettings]:
    """Defaults of :func:`build_case` for ``scenario`` and ``controller`` (overridable)."""
    return build_case(scenario=scenario, controller=controller, **kw)
