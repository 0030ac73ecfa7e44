"""Quadrotor adapters: dispersed landings, several controllers and plant cases on the same cases.

Maps the campaign's scalar parameters onto the true-vehicle and environment fields of
:class:`softlanding.quadrotor.closed_loop.SimParams` and flies
:func:`softlanding.quadrotor.closed_loop.simulate` twice per run (variants ``adaptive`` and
``di``, same dispersed case, same noise key), so their success rates compare like for like.
The controller's *model* (mass, inertia, EKF noise model, gains) stays nominal: a mass error is
a truth-vs-model error, as in the report's robustness argument.

The nominal case is the quadrotor app's own config,
:class:`softlanding.quadrotor.config.QuadrotorConfig` (section ``[nominal]``; its ``seed`` is not
used: the campaign seed is), landing scenario, built by
:func:`softlanding.quadrotor.config.build_from_config`. Default criteria are the quadrotor issue's
landing criteria (:func:`softlanding.quadrotor.config.success_criteria`): touchdown, vertical speed
<= 0.2 m/s, within 0.05 m of the target, tilt <= 5 deg, rotor thrusts within [0, T_max] (of the
default vehicle).

Parameters (defaults and their sources: ``docs/assumptions.md``)
--------------------------------------------------------------------------
true ``mass_kg``, ``inertia_{x,y,z}_kgm2``; blade flapping ``c1_rad_per_mps``,
``c2_rad_per_radps``, ``k_beta_Nm_per_rad``; misalignment moment ``misalign_{x,y,z}_Nm``;
aerodynamics (quadrotor/aero.py) ``rotor_drag_kd``, ``drag_area_xy_m2``, ``drag_area_z_m2``;
sensor noise levels (1 sigma) ``att_noise_rad``, ``gyro_noise_radps``, ``gps_pos_noise_m``,
``gps_vel_noise_mps``; initial position error ``p0_err_{x,y,z}_m``; steady wind
``wind_{x,y}_mps`` and gust intensity ``gust_sigma_mps`` (first-order Gauss-Markov gusts).

Adaptive only
-------------
:data:`ADAPTIVE_ONLY` (vehicle ``softlanding.montecarlo.quadrotor:ADAPTIVE_ONLY``) is the
same campaign with one controller per landing, the adaptive one (columns ``adaptive_*``);
its runs are bit-identical to the ``adaptive_*`` columns of the default two-variant campaign
at the same seed and chunk shape. The throughput benchmark uses it ("1000 landings").

The last metre
--------------
:data:`LAST_METRE` (vehicle ``quadrotor_last_metre``, issue 17) flies adaptive, DI and PID on
every plant case of :data:`LAST_METRE_CASES`, the same dispersed vehicle and noise key in
each: ``report`` (the report plant: no landing gear, no ground effect, the campaign's
Gauss-Markov gusts), ``gear`` (spring-damper legs with friction; touchdown = first foot
contact, the run continues until the vehicle has settled, bounced, tipped over or slid),
``ge`` (gear + ground effect, Sanchez-Cuevas unless the nominal config chooses a model),
``dryden`` (gear + MIL-F-8785C Dryden turbulence at W20 = 7.7 m/s, "light", unless the
nominal config sets its own Dryden W20; it replaces the Gauss-Markov gusts, so
``gust_sigma_mps`` does not act there) and ``all`` (gear + ground effect + Dryden). Variant
``<controller>_<case>``; the variants form a grid that the summary and the report show as a
table. Fifteen landings per run, three compiled programs per controller (the cases that
differ only in the ground-effect model share one, mapped over them), so the campaign
compiles for minutes (docs/montecarlo.md).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterator, Mapping
from typing import Any

import jax
import jax.numpy as jnp

from softlanding.core.errors import InputError
from softlanding.core.lanes import vmap_minor
from softlanding.montecarlo.adapter import Adapter, Outcome, Parameter
from softlanding.quadrotor import vehicle as qv
from softlanding.quadrotor.closed_loop import STATUS, TOUCHDOWN, SimParams, outcomes, simulate
from softlanding.quadrotor.config import QuadrotorConfig, build_from_config, check_config

_XYZ = ("x", "y", "z")
VARIANTS = ("adaptive", "di")


def _case(cfg: QuadrotorConfig, controller: str = "adaptive"):
    p, st = build_from_config(cfg, "landing", controller, record=False)
    # the table has no estimator/learning diagnostics, so the runs do not compute them
    return p, st._replace(diagnostics=False)


def validate(cfg: QuadrotorConfig) -> None:
    """The quadrotor app's own cross-field checks, fields prefixed with ``nominal.``."""
    try:
        check_config(cfg)
    except InputError as err:
        raise InputError(f"nominal.{err.field}", err.message, got=err.got) from None


_POS = {"low": 0.0, "low_open": True}
PARAMETERS = (
    Parameter("mass_kg", "kg", "true vehicle mass", **_POS),
    *(
        Parameter(f"inertia_{a}_kgm2", "kg m^2", f"true principal inertia {a}", **_POS)
        for a in _XYZ
    ),
    Parameter("c1_rad_per_mps", "rad/(m/s)", "flapping per air-relative speed C1", low=0.0),
    Parameter("c2_rad_per_radps", "rad/(rad/s)", "flapping per body rate C2", low=0.0),
    Parameter("k_beta_Nm_per_rad", "N m/rad", "hub stiffness K_beta", low=0.0),
    *(Parameter(f"misalign_{a}_Nm", "N m", f"misalignment moment about {a}") for a in _XYZ),
    Parameter("att_noise_rad", "rad", "attitude sensor noise, 1 sigma", low=0.0),
    Parameter("gyro_noise_radps", "rad/s", "rate gyro noise, 1 sigma", low=0.0),
    Parameter("gps_pos_noise_m", "m", "GPS position noise, 1 sigma", low=0.0),
    Parameter("gps_vel_noise_mps", "m/s", "GPS velocity noise, 1 sigma", low=0.0),
    *(Parameter(f"p0_err_{a}_m", "m", f"initial position error {a}") for a in _XYZ),
    Parameter("rotor_drag_kd", "kg/rad", "rotor drag coefficient k_d (H-force)", low=0.0),
    Parameter("drag_area_xy_m2", "m^2", "body drag area C_D A, body x and y", low=0.0),
    Parameter("drag_area_z_m2", "m^2", "body drag area C_D A, body z", low=0.0),
    Parameter("wind_x_mps", "m/s", "steady wind x"),
    Parameter("wind_y_mps", "m/s", "steady wind y"),
    # the quadrotor config's own bound (disturbance.gust_sigma_mps <= 10 m/s, docs/assumptions.md)
    Parameter(
        "gust_sigma_mps", "m/s", "gust intensity (Gauss-Markov), 1 sigma", low=0.0, high=10.0
    ),
)


def nominal(cfg: QuadrotorConfig) -> dict[str, float]:
    """Nominal value of every parameter."""
    p, _ = _case(cfg)
    out = {"mass_kg": float(p.plant.mass)}
    for i, a in enumerate(_XYZ):
        out[f"inertia_{a}_kgm2"] = float(p.plant.inertia[i])
        out[f"misalign_{a}_Nm"] = float(p.plant.misalign[i])
        out[f"p0_err_{a}_m"] = 0.0
    out |= {
        "c1_rad_per_mps": float(p.plant.c1),
        "c2_rad_per_radps": float(p.plant.c2),
        "k_beta_Nm_per_rad": float(p.plant.k_beta),
        "att_noise_rad": float(p.att_noise),
        "gyro_noise_radps": float(p.gyro_noise),
        "gps_pos_noise_m": float(p.gps_pos_noise),
        "gps_vel_noise_mps": float(p.gps_vel_noise),
        "rotor_drag_kd": float(p.plant.aero.k_d),
        "drag_area_xy_m2": float(p.plant.aero.cda[0]),
        "drag_area_z_m2": float(p.plant.aero.cda[2]),
        "wind_x_mps": float(p.wind[0]),
        "wind_y_mps": float(p.wind[1]),
        "gust_sigma_mps": float(p.gust_sigma),
    }
    return out


def _rel(name: str, frac: float, nom: dict[str, float]) -> dict:
    return {"dist": "normal", "sigma": abs(frac * nom[name])}


def _default_dispersions() -> dict[str, dict]:
    nom = nominal(QuadrotorConfig())
    return {
        "mass_kg": _rel("mass_kg", 0.02, nom),
        "inertia_x_kgm2": _rel("inertia_x_kgm2", 0.10, nom),
        "inertia_y_kgm2": _rel("inertia_y_kgm2", 0.10, nom),
        "inertia_z_kgm2": _rel("inertia_z_kgm2", 0.10, nom),
        "c1_rad_per_mps": _rel("c1_rad_per_mps", 0.20, nom),
        "c2_rad_per_radps": _rel("c2_rad_per_radps", 0.20, nom),
        "k_beta_Nm_per_rad": _rel("k_beta_Nm_per_rad", 0.20, nom),
        "misalign_x_Nm": {"dist": "normal", "sigma": 0.02},
        "misalign_y_Nm": {"dist": "normal", "sigma": 0.02},
        "misalign_z_Nm": {"dist": "normal", "sigma": 0.005},
        "att_noise_rad": {"dist": "uniform", "half_width": 0.2 * nom["att_noise_rad"]},
        "gyro_noise_radps": {"dist": "uniform", "half_width": 0.2 * nom["gyro_noise_radps"]},
        "p0_err_x_m": {"dist": "normal", "sigma": 0.2},
        "p0_err_y_m": {"dist": "normal", "sigma": 0.2},
        "p0_err_z_m": {"dist": "normal", "sigma": 0.1},
        "rotor_drag_kd": _rel("rotor_drag_kd", 0.30, nom),
        "drag_area_xy_m2": _rel("drag_area_xy_m2", 0.30, nom),
        "drag_area_z_m2": _rel("drag_area_z_m2", 0.30, nom),
        "wind_x_mps": {"dist": "normal", "sigma": 1.0},
        "wind_y_mps": {"dist": "normal", "sigma": 1.0},
        "gust_sigma_mps": {"dist": "uniform", "low": 0.0, "high": 0.5},
    }


class _DefaultDispersions(Mapping):
    """:data:`DEFAULT_DISPERSIONS`, computed on first read: the nominal case is built with
    JAX, which must not compute (or start its backend) when the module is imported."""

    _KEYS = (
        "mass_kg", "inertia_x_kgm2", "inertia_y_kgm2", "inertia_z_kgm2", "c1_rad_per_mps",
        "c2_rad_per_radps", "k_beta_Nm_per_rad", "misalign_x_Nm", "misalign_y_Nm",
        "misalign_z_Nm", "att_noise_rad", "gyro_noise_radps", "p0_err_x_m", "p0_err_y_m",
        "p0_err_z_m", "rotor_drag_kd", "drag_area_xy_m2", "drag_area_z_m2", "wind_x_mps",
        "wind_y_mps", "gust_sigma_mps",
    )  # fmt: skip

    def __init__(self) -> None:
        self._data: dict[str, dict] | None = None

    def _values(self) -> dict[str, dict]:
        if self._data is None:
            data = _default_dispersions()
            assert tuple(data) == self._KEYS
            self._data = data
        return self._data

    def __getitem__(self, key: str) -> dict:
        if key not in self._KEYS:
            raise KeyError(key)
        return self._values()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._KEYS)

    def __len__(self) -> int:
        return len(self._KEYS)


#: Nominal campaign dispersions (justified in docs/assumptions.md). Relative sigmas
#: are evaluated on the default nominal case; they are absolute numbers in the config.
DEFAULT_DISPERSIONS: Mapping[str, dict] = _DefaultDispersions()

OUTCOMES = (
    Outcome("status", "-", "closed-loop status code", dtype="int32", stats=False),
    Outcome("touchdown_east_error_m", "m", "touchdown x minus target x"),
    Outcome("touchdown_north_error_m", "m", "touchdown y minus target y"),
    Outcome("touchdown_position_error_m", "m", "horizontal distance touchdown to target"),
    Outcome("touchdown_vertical_speed_mps", "m/s", "vertical touchdown speed (down > 0)"),
    Outcome("touchdown_tilt_deg", "deg", "tilt at touchdown"),
    Outcome("position_rms_error_m", "m", "RMS position tracking error"),
    Outcome("attitude_rms_error_deg", "deg", "RMS attitude tracking error"),
    Outcome("rotor_thrust_min_N", "N", "smallest rotor thrust"),
    Outcome("rotor_thrust_max_N", "N", "largest rotor thrust"),
    Outcome("max_tilt_deg", "deg", "largest tilt in flight"),
    Outcome("sim_time_s", "s", "time of touchdown (or end)"),
)


def _dispersed(
    base: SimParams,
    s: dict[str, jax.Array],
    start: jax.Array,
    wind_z: jax.Array,
    flap_share: float,
    gusts: bool = True,
) -> SimParams:
    """``base`` with the true vehicle and environment of one dispersed run ``s`` (the gust
    intensity only where the run flies Gauss-Markov gusts, ``gusts``)."""
    vec = lambda f: jnp.stack([s[f.format(a)] for a in _XYZ])  # noqa: E731
    plant = base.plant._replace(
        mass=s["mass_kg"],
        inertia=vec("inertia_{}_kgm2"),
        c1=s["c1_rad_per_mps"],
        c2=s["c2_rad_per_radps"],
        k_beta=s["k_beta_Nm_per_rad"],
        misalign=vec("misalign_{}_Nm"),
        aero=base.plant.aero._replace(
            k_d=s["rotor_drag_kd"],
            k_d_flap=flap_share * s["rotor_drag_kd"],
            cda=jnp.stack([s["drag_area_xy_m2"], s["drag_area_xy_m2"], s["drag_area_z_m2"]]),
        ),
    )
    return base._replace(
        plant=plant,
        x0=base.x0.at[0:3].set(start + vec("p0_err_{}_m")),
        wind=jnp.stack([s["wind_x_mps"], s["wind_y_mps"], wind_z]),
        gust_sigma=s["gust_sigma_mps"] if gusts else base.gust_sigma,
        att_noise=s["att_noise_rad"],
        gyro_noise=s["gyro_noise_radps"],
        gps_pos_noise=s["gps_pos_noise_m"],
        gps_vel_noise=s["gps_vel_noise_mps"],
    )


def _columns(v: str, out: Any, target: jax.Array, names: tuple[str, ...]) -> dict:
    """Outcome columns ``<v>_<name>`` of one simulated run ``out``."""
    o = outcomes(out)
    res: dict[str, jax.Array] = {f"{v}_status": o["status"]}
    res[f"{v}_touchdown_east_error_m"] = out.x_end[0] - target[0]
    res[f"{v}_touchdown_north_error_m"] = out.x_end[1] - target[1]
    for name in names:
        res[f"{v}_{name}"] = o[name]
    return res


_SCALAR_OUTCOMES = (
    "touchdown_position_error_m",
    "touchdown_vertical_speed_mps",
    "touchdown_tilt_deg",
    "position_rms_error_m",
    "attitude_rms_error_deg",
    "rotor_thrust_min_N",
    "rotor_thrust_max_N",
    "max_tilt_deg",
    "sim_time_s",
)


def _flap_share(base: SimParams) -> float:
    kd0 = float(base.plant.aero.k_d)
    return float(base.plant.aero.k_d_flap) / kd0 if kd0 > 0.0 else 0.0


def build(cfg: QuadrotorConfig, variants: tuple[str, ...] = VARIANTS):
    """Batched simulate function for the nominal case ``cfg`` (each of ``variants``)."""
    base, _ = _case(cfg)
    runs = {v: _case(cfg, v)[1] for v in variants}
    start = jnp.asarray(cfg.initial.position_m, dtype=jnp.float64)
    target = jnp.asarray(cfg.target.position_m, dtype=jnp.float64)
    wind_z = jnp.float64(cfg.disturbance.wind_mps[2])
    flap_share = _flap_share(base)

    def one(s: dict[str, jax.Array], key: jax.Array) -> dict[str, jax.Array]:
        p = _dispersed(base, s, start, wind_z, flap_share)
        res: dict[str, jax.Array] = {}
        for v, st in runs.items():
            res |= _columns(v, simulate(p, key, st), target, _SCALAR_OUTCOMES)
        return res

    return vmap_minor(one)


# --------------------------------------------------------------------------- the last metre

#: Controllers of the last-metre campaign (rows of its success table).
LAST_METRE_CONTROLLERS = ("adaptive", "di", "pid")
#: Plant cases of the last-metre campaign (columns): ``(name, landing gear, ground effect on,
#: turbulence model, description)``.
LAST_METRE_CASES = (
    ("report", False, False, "gauss_markov", "report plant (no gear, no ground effect; GM gusts)"),
    ("gear", True, False, "gauss_markov", "landing gear (spring-damper legs, friction)"),
    ("ge", True, True, "gauss_markov", "landing gear + ground effect"),
    ("dryden", True, False, "dryden", "landing gear + Dryden turbulence"),
    ("all", True, True, "dryden", "landing gear + ground effect + Dryden turbulence"),
)
_LM_CASE_NAMES = tuple(c[0] for c in LAST_METRE_CASES)
#: Dryden intensity of the last-metre campaign when the nominal config does not choose the
#: Dryden model itself, m/s (MIL-F-8785C "light", W20 = 15 kt; as ``--compare``).
LAST_METRE_W20_MPS = 7.7
#: Ground-effect model of the last-metre campaign when the nominal config has none.
LAST_METRE_GE_MODEL = "sanchez_cuevas"


def _last_metre_config(
    cfg: QuadrotorConfig, gear: bool, ge: bool, turbulence: str
) -> QuadrotorConfig:
    """The nominal config with one plant case of :data:`LAST_METRE_CASES` (the ground-effect
    model and the Dryden intensity are the nominal config's when it sets them)."""
    ge_model = cfg.ground_effect.model if cfg.ground_effect.model != "none" else LAST_METRE_GE_MODEL
    dry = cfg.turbulence.model == "dryden" and cfg.turbulence.w20_mps > 0.0
    w20 = cfg.turbulence.w20_mps if dry else LAST_METRE_W20_MPS
    upd = {
        "landing_gear": cfg.landing_gear.model_copy(update={"enabled": gear}),
        "ground_effect": cfg.ground_effect.model_copy(
            update={"model": ge_model if ge else "none"}
        ),
        "turbulence": cfg.turbulence.model_copy(
            update={"model": turbulence, "w20_mps": w20 if turbulence == "dryden" else 0.0}
        ),
    }
    if turbulence == "dryden":  # the Dryden filters replace the Gauss-Markov gusts
        upd["disturbance"] = cfg.disturbance.model_copy(update={"gust_sigma_mps": 0.0})
    return cfg.model_copy(update=upd)


def _stack(trees: list[Any]) -> Any:
    return jax.tree.map(lambda *a: jnp.stack(a), *trees)


def build_last_metre(
    cfg: QuadrotorConfig,
    controllers: tuple[str, ...] = LAST_METRE_CONTROLLERS,
    cases: tuple[str, ...] = _LM_CASE_NAMES,
):
    """Batched simulate function of the last-metre campaign: every controller of
    ``controllers`` on every plant case of ``cases`` (:data:`LAST_METRE_CASES`), the same
    dispersed vehicle and noise key. Variant ``<controller>_<case>``.

    Cases that differ only in the ground-effect model are one compiled program (the model is a
    run-time parameter, ``ground_effect_always``) mapped over the cases with ``lax.map``."""
    spec = {c[0]: c[1:4] for c in LAST_METRE_CASES}
    for name in cases:
        if name not in spec:
            raise ValueError(f"unknown last-metre case {name!r} (one of {_LM_CASE_NAMES})")
    start = jnp.asarray(cfg.initial.position_m, dtype=jnp.float64)
    target = jnp.asarray(cfg.target.position_m, dtype=jnp.float64)
    wind_z = jnp.float64(cfg.disturbance.wind_mps[2])
    # programs: (gear, turbulence) -> the cases flown with it
    groups: dict[tuple[bool, str], list[str]] = {}
    for name in cases:
        gear, _, turb = spec[name]
        groups.setdefault((gear, turb), []).append(name)
    plan = []  # (controller, case names, [base params], settings)
    for ctrl in controllers:
        for (gear, turb), names in groups.items():
            bases, st = [], None
            for name in names:
                c = _last_metre_config(cfg, gear, spec[name][1], turb)
                check_config(c)
                p, st = build_from_config(
                    c, "landing", ctrl, record=False, ground_effect_always=gear
                )
                bases.append(p)
            plan.append((ctrl, names, bases, st._replace(diagnostics=False)))
    flap_share = _flap_share(plan[0][2][0])

    def one(s: dict[str, jax.Array], key: jax.Array) -> dict[str, jax.Array]:
        res: dict[str, jax.Array] = {}
        for ctrl, names, bases, st in plan:
            gusts = st.turbulence == "gauss_markov"
            ps = [_dispersed(b, s, start, wind_z, flap_share, gusts) for b in bases]

            def fly(p: SimParams, st=st, ctrl=ctrl) -> dict[str, jax.Array]:
                return _columns(ctrl, simulate(p, key, st), target, _SCALAR_OUTCOMES)

            if len(ps) == 1:
                cols = [fly(ps[0])]
            else:
                stacked = jax.lax.map(fly, _stack(ps))
                cols = [jax.tree.map(lambda a, i=i: a[i], stacked) for i in range(len(ps))]
            for name, c in zip(names, cols, strict=True):
                pre = len(ctrl) + 1
                res |= {f"{ctrl}_{name}_{k[pre:]}": v for k, v in c.items()}
        return res

    return vmap_minor(one)


ADAPTER = Adapter(
    name="quadrotor",
    version="2",  # 2: aerodynamic forces in the plant (issue 18)
    config_model=QuadrotorConfig,
    parameters=PARAMETERS,
    nominal=nominal,
    default_dispersions=DEFAULT_DISPERSIONS,
    build=build,
    outcomes=OUTCOMES,
    status_names=dict(STATUS),
    ok_status=(TOUCHDOWN,),
    default_criteria={  # the quadrotor issue's landing criteria (app.success_criteria)
        "touchdown_vertical_speed_mps": {"max": 0.2},
        "touchdown_position_error_m": {"max": 0.05},
        "touchdown_tilt_deg": {"max": 5.0},
        "rotor_thrust_min_N": {"min": 0.0},
        "rotor_thrust_max_N": {"max": qv.THRUST_MAX_N + 1e-9},
    },
    variants=VARIANTS,
    nominal_criteria=lambda cfg: {"rotor_thrust_max_N": {"max": cfg.vehicle.thrust_max_N + 1e-9}},
    scatter=("touchdown_east_error_m", "touchdown_north_error_m"),
    radius_outcome="touchdown_position_error_m",
    histograms=("touchdown_vertical_speed_mps", "touchdown_position_error_m"),
    validate=validate,
    source_packages=("softlanding.quadrotor",),
)

#: One controller (adaptive) per landing; see the module docstring.
ADAPTIVE_ONLY = dataclasses.replace(
    ADAPTER,
    name="quadrotor_adaptive",
    build=functools.partial(build, variants=("adaptive",)),
    variants=("adaptive",),
)

#: The last metre (issue 17): adaptive, DI and PID, each with the report plant, the landing
#: gear, and the gear with the ground effect, with Dryden turbulence and with both
#: (:data:`LAST_METRE_CASES`), on the same dispersed cases. Vehicle ``quadrotor_last_metre``.
LAST_METRE = dataclasses.replace(
    ADAPTER,
    name="quadrotor_last_metre",
    build=build_last_metre,
    variants=tuple(f"{c}_{k}" for c in LAST_METRE_CONTROLLERS for k in _LM_CASE_NAMES),
    variant_grid=(LAST_METRE_CONTROLLERS, _LM_CASE_NAMES),
    variant_grid_labels={c[0]: c[4] for c in LAST_METRE_CASES},
)
