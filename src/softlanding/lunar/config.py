"""Configuration schema of a lunar landing run: the TOML sections and their cross-field checks.

:class:`LunarConfig` mirrors the TOML file (sections ``vehicle``, ``initial``, ``target``,
``guidance``, ``retarget``, ``criteria``); its defaults are the report's nominal case (§3.4),
see ``docs/lunar.md`` for every key. :func:`check_config` holds the checks that need no solve,
:func:`closed_loop_settings` turns a config into the closed loop's static settings, and
:func:`landing_criteria` judges a solved landing against the ``criteria`` section (the same
criteria, with the same defaults, as the lunar Monte Carlo campaign: the campaign takes its
default criteria from its nominal config's ``criteria``). The CLI app
(:mod:`softlanding.lunar.app`) and the Monte Carlo adapter (:mod:`softlanding.montecarlo.lunar`)
both import from here, so that the library never imports the application layer.

The constrained closed loop (issue 13) needs one solve before it flies when
``guidance.flight_time_s = "free"``: :func:`closed_loop_reference` solves the free-``t_f``
problem once on the nominal initial state and :func:`closed_loop_flight_time` gives the flight
time the closed loop then flies (:mod:`softlanding.lunar.descent_loop`); the timing checks of
that run (:func:`check_closed_loop`) follow it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import Field, model_validator

from softlanding.core.errors import InputError
from softlanding.io.config import StrictModel
from softlanding.lunar.closed_loop import ClosedLoopSettings
from softlanding.lunar.descent import DescentSolution, solve_descent
from softlanding.lunar.descent_loop import DescentGuidance, chosen_flight_time
from softlanding.lunar.divert import DivertSpec, site_grid
from softlanding.lunar.model import R_MOON_M

#: Lunar escape speed [m/s], 2.38 km/s (NASA Moon Fact Sheet).
LUNAR_ESCAPE_MPS = 2380.0
#: A position in the landing-site frame [m]: each component within one lunar radius
#: (R_MOON_M = 1737.4 km, NASA Moon Fact Sheet) of the site, where the site frame and its
#: central-gravity model still describe a descent.
Position = Annotated[
    list[Annotated[float, Field(ge=-R_MOON_M, le=R_MOON_M)]], Field(min_length=3, max_length=3)
]
#: A velocity [m/s]: each component below the lunar escape speed, 2.38 km/s (NASA Moon Fact
#: Sheet); a lander faster than that is not descending.
Velocity = Annotated[
    list[Annotated[float, Field(ge=-LUNAR_ESCAPE_MPS, le=LUNAR_ESCAPE_MPS)]],
    Field(min_length=3, max_length=3),
]


class VehicleConfig(StrictModel):
    """Lander: mass, engine and limits (constraints of the constrained guidance, checks of the
    report's energy guidance)."""

    mass_kg: float = Field(523.5, gt=0.0, description="initial mass [kg] (report 3.4)")
    isp_s: float = Field(315.0, gt=0.0, description="specific impulse [s] (report 3.4)")
    max_thrust_N: float = Field(2000.0, gt=0.0, description="engine limit [N] (assumption)")
    min_thrust_N: float = Field(0.0, ge=0.0, description="lowest thrust of a lit engine [N]")
    dry_mass_kg: float = Field(450.0, gt=0.0, description="mass without propellant [kg]")


class BodyConfig(StrictModel):
    """The body landed on: a preset of :data:`softlanding.lunar.model.BODIES`."""

    name: Literal["moon", "mars"] = "moon"
    surface_gravity_mps2: float | None = Field(None, gt=0.0, le=30.0)


class InitialConfig(StrictModel):
    """Initial state in the landing-site frame."""

    position_m: Position = [0.0, 0.0, 200.0]
    velocity_mps: Velocity = [5.0, -5.0, 5.0]


class TargetConfig(StrictModel):
    """Landing site and engine cut-off height."""

    site_m: Position = [100.0, 20.0, 0.0]
    cutoff_altitude_m: float = Field(2.0, ge=0.0, le=100.0)


FlightTime = Annotated[float, Field(gt=0.0, le=3600.0)] | Literal["free"]


class GuidanceConfig(StrictModel):
    """G-MPSP guidance settings."""

    flight_time_s: FlightTime = 54.0
    objective: Literal["energy", "fuel"] = "energy"
    glide_slope_deg: float | None = Field(None, ge=0.0, lt=90.0)
    pointing_limit_deg: float | None = Field(None, gt=0.0, le=180.0)
    max_speed_mps: float | None = Field(None, gt=0.0, le=LUNAR_ESCAPE_MPS)
    flight_time_bracket_s: (
        Annotated[
            list[Annotated[float, Field(gt=0.0, le=3600.0)]], Field(min_length=2, max_length=2)
        ]
        | None
    ) = None
    steps: int = Field(100, ge=10, le=5000)
    gravity: Literal["central", "uniform"] = "central"
    vertical_touchdown: bool = True
    vertical_weight: float = Field(1000.0, ge=1.0, le=1e8)
    vertical_time_s: float = Field(2.0, gt=0.0)
    max_iterations: int = Field(20, ge=1, le=500)
    position_tol_m: float = Field(1e-6, gt=0.0)
    velocity_tol_mps: float = Field(1e-6, gt=0.0)
    resim_substeps: int = Field(20, ge=1, le=1000)
    timing_repeats: int = Field(20, ge=1, le=10000)
    closed_loop: bool = False
    rate_hz: float = Field(1.0, gt=0.0, le=100.0)
    hold_time_s: float = Field(4.0, ge=0.0)
    closed_loop_steps: int = Field(40, ge=10, le=1000)
    truth_substeps: int = Field(10, ge=1, le=1000)
    thrust_margin: float = Field(
        0.05,
        ge=0.0,
        lt=0.5,
        description="fraction of max thrust the constrained closed loop holds in reserve at "
        "the start, released with the time to go (docs/assumptions.md)",
    )


class RetargetConfig(StrictModel):
    """Re-targeting event (§3.1); off when ``time_s`` is absent.

    ``policy = "fixed"`` (default): at ``time_s`` the guidance aims at ``site_m`` (both keys or
    neither). ``policy = "min_fuel_safe"`` (issue 14): at ``time_s`` the closed loop computes
    the divert map (section ``divert``: its grid or ``sites_m``) from the navigated state over
    the cells that ``hazard_map`` marks safe and aims at the cheapest reachable one; ``site_m``
    is then chosen, not given (docs/divert.md, "Hazard-aware re-targeting")."""

    time_s: float | None = Field(None, ge=0.0)
    site_m: Position | None = None
    policy: Literal["fixed", "min_fuel_safe"] = "fixed"
    hazard_map: str | None = Field(None, description="safety raster, .png or .npy")
    hazard_extent_m: (
        Annotated[
            list[Annotated[float, Field(ge=-R_MOON_M, le=R_MOON_M)]],
            Field(min_length=4, max_length=4),
        ]
        | None
    ) = Field(None, description="[x_min, x_max, y_min, y_max] of the raster [m]")
    hazard_offset_m: Annotated[
        list[Annotated[float, Field(ge=-1e5, le=1e5)]], Field(min_length=2, max_length=2)
    ] = [0.0, 0.0]
    safe_threshold: float = Field(0.5, description="a cell is safe when its value >= this")

    @model_validator(mode="after")
    def _both_or_none(self) -> RetargetConfig:
        if self.policy == "fixed":
            if (self.time_s is None) != (self.site_m is None):
                missing = "retarget.site_m" if self.site_m is None else "retarget.time_s"
                raise ValueError(f"{missing} is required when the other retarget key is given")
            if self.hazard_map is not None:
                raise ValueError(
                    "retarget.hazard_map is used by retarget.policy = 'min_fuel_safe' only"
                )
            return self
        if self.time_s is None:
            raise ValueError("retarget.policy = 'min_fuel_safe' needs retarget.time_s")
        if self.site_m is not None:
            raise ValueError(
                "retarget.site_m is chosen by retarget.policy = 'min_fuel_safe'; remove it"
            )
        if self.hazard_map is None or self.hazard_extent_m is None:
            raise ValueError(
                "retarget.policy = 'min_fuel_safe' needs retarget.hazard_map and "
                "retarget.hazard_extent_m"
            )
        x0, x1, y0, y1 = self.hazard_extent_m
        if not (x0 < x1 and y0 < y1):
            raise ValueError("retarget.hazard_extent_m must be [x_min, x_max, y_min, y_max]")
        return self

    @property
    def enabled(self) -> bool:
        """True when a re-targeting event is configured."""
        return self.time_s is not None

    @property
    def hazard_aware(self) -> bool:
        """True when the re-targeting site is chosen on a hazard map (``min_fuel_safe``)."""
        return self.policy == "min_fuel_safe"


HalfWidth = Annotated[float, Field(ge=0.0, le=1e5)]


class DivertConfig(StrictModel):
    """Divert map (``softlanding divert-map``, issue 14): the state it starts from, the grid of
    candidate sites and how the solves are batched (docs/divert.md)."""

    time_s: float = Field(
        0.0, ge=0.0, le=3600.0, description="divert time on the nominal descent [s]"
    )
    position_m: Position | None = Field(None, description="divert state given directly [m]")
    velocity_mps: Velocity | None = Field(None, description="with position_m [m/s]")
    mass_kg: float | None = Field(None, gt=0.0, description="with position_m (default: vehicle)")
    center_m: Position | None = Field(None, description="grid centre (default: target.site_m)")
    half_width_m: HalfWidth | Annotated[list[HalfWidth], Field(min_length=2, max_length=2)] = 200.0
    spacing_m: float = Field(10.0, gt=0.0, le=1e5)
    sites_m: list[Position] | None = Field(
        None, description="explicit candidate sites instead of the grid [m]"
    )
    flight_time_s: Annotated[float, Field(gt=0.0, le=3600.0)] | Literal["nominal", "free"] = (
        "nominal"
    )
    chunk_size: int = Field(256, ge=1, le=65536)
    batching: Literal["map", "vmap"] = "map"

    @model_validator(mode="after")
    def _state_keys(self) -> DivertConfig:
        if (self.position_m is None) != (self.velocity_mps is None):
            missing = "divert.velocity_mps" if self.velocity_mps is None else "divert.position_m"
            raise ValueError(f"{missing} is required when the other divert state key is given")
        if self.mass_kg is not None and self.position_m is None:
            raise ValueError("divert.mass_kg needs divert.position_m and divert.velocity_mps")
        return self


class CriteriaConfig(StrictModel):
    """Landing criteria of a solved run (a verdict, not a constraint of the solve).

    Defaults: the lunar Monte Carlo campaign's (touchdown vertical speed <= 3 m/s, horizontal
    speed <= 0.5 m/s, <= 5 m from the site in force, docs/assumptions.md) and a propellant
    margin >= 0 kg (the engine never flies below the dry mass)."""

    max_vertical_speed_mps: float = Field(
        3.0, gt=0.0, le=100.0, description="touchdown vertical speed limit (down > 0) [m/s]"
    )
    max_horizontal_speed_mps: float = Field(
        0.5, gt=0.0, le=100.0, description="touchdown horizontal speed limit [m/s]"
    )
    max_miss_distance_m: float = Field(
        5.0, gt=0.0, le=1e6, description="horizontal touchdown distance to the site limit [m]"
    )
    min_propellant_margin_kg: float = Field(
        0.0, ge=0.0, le=1e6, description="propellant left at touchdown, lower limit [kg]"
    )


class LunarConfig(StrictModel):
    """Full ``softlanding lunar`` configuration (defaults: report nominal case)."""

    body: BodyConfig = BodyConfig()
    vehicle: VehicleConfig = VehicleConfig()
    initial: InitialConfig = InitialConfig()
    target: TargetConfig = TargetConfig()
    guidance: GuidanceConfig = GuidanceConfig()
    retarget: RetargetConfig = RetargetConfig()
    criteria: CriteriaConfig = CriteriaConfig()
    divert: DivertConfig = DivertConfig()


#: Names of the landing criteria in ``summary.json`` (``criteria``, ``criteria_detail``), in
#: order; they are the lunar Monte Carlo outcomes they bound (plus ``converged``).
CRITERIA = (
    "converged",
    "touchdown_vertical_speed_mps",
    "touchdown_horizontal_speed_mps",
    "touchdown_position_error_m",
    "propellant_margin_kg",
)


def landing_criteria(
    cfg: LunarConfig,
    converged: bool,
    touchdown_velocity_mps: Any = None,
    miss_distance_m: float | None = None,
    propellant_margin_kg: float | None = None,
) -> tuple[dict[str, bool], dict[str, dict[str, Any]]]:
    """Judge a lunar landing against ``cfg.criteria``.

    Parameters
    ----------
    converged : bool
        Every G-MPSP solve converged (and a closed loop landed). When False, every criterion
        fails and every value is None: there is no solution to judge.
    touchdown_velocity_mps : array (3,), optional
        Touchdown velocity in the landing-site frame [m/s] (vertical speed is ``-v[2]``).
    miss_distance_m : float, optional
        Horizontal distance from touchdown to the site in force [m].
    propellant_margin_kg : float, optional
        Propellant left at touchdown, ``mass - fuel used - dry mass`` [kg].

    Returns
    -------
    criteria : dict
        Name (:data:`CRITERIA`) -> passed.
    detail : dict
        Name -> ``{"value", "limit", "unit", "pass"}`` (value and limit None where they do
        not apply: ``converged`` has neither). A non-finite value never passes.
    """
    c = cfg.criteria
    v = touchdown_velocity_mps
    if not converged or v is None:
        values: list[float | None] = [None, None, None, None]
    else:
        vz, vx, vy = float(-v[2]), float(v[0]), float(v[1])
        values = [vz, math.hypot(vx, vy), miss_distance_m, propellant_margin_kg]
    rows = (
        ("touchdown_vertical_speed_mps", c.max_vertical_speed_mps, "m/s", "max"),
        ("touchdown_horizontal_speed_mps", c.max_horizontal_speed_mps, "m/s", "max"),
        ("touchdown_position_error_m", c.max_miss_distance_m, "m", "max"),
        ("propellant_margin_kg", c.min_propellant_margin_kg, "kg", "min"),
    )
    detail: dict[str, dict[str, Any]] = {
        "converged": {"value": None, "limit": None, "unit": "-", "pass": bool(converged)}
    }
    for (name, limit, unit, side), value in zip(rows, values, strict=True):
        value = None if value is None or not math.isfinite(value) else float(value)
        ok = value is not None and (value <= limit if side == "max" else value >= limit)
        detail[name] = {"value": value, "limit": float(limit), "unit": unit, "pass": bool(ok)}
    return {k: d["pass"] for k, d in detail.items()}, detail


# ----------------------------------------------------------------------------- checks


def check_config(cfg: LunarConfig, closed_loop: bool = False) -> None:
    """Cross-field checks that need no solve; raises :class:`InputError`.

    ``closed_loop=True`` checks the config as a closed-loop run whatever
    ``guidance.closed_loop`` says (Monte Carlo campaigns always fly the closed loop)."""
    v, g, tg = cfg.vehicle, cfg.guidance, cfg.target
    if v.dry_mass_kg >= v.mass_kg:
        raise InputError("vehicle.dry_mass_kg", "must be < vehicle.mass_kg", got=v.dry_mass_kg)
    if v.min_thrust_N >= v.max_thrust_N:
        raise InputError(
            "vehicle.min_thrust_N", "must be < vehicle.max_thrust_N", got=v.min_thrust_N
        )
    if (
        g.flight_time_bracket_s is not None
        and not g.flight_time_bracket_s[0] < g.flight_time_bracket_s[1]
    ):
        raise InputError(
            "guidance.flight_time_bracket_s",
            "must be [low, high] with low < high",
            got=g.flight_time_bracket_s,
        )
    z0 = cfg.initial.position_m[2]
    if z0 < tg.site_m[2] + tg.cutoff_altitude_m:
        raise InputError(
            "initial.position_m",
            "z must be >= target.site_m z + target.cutoff_altitude_m "
            f"({tg.site_m[2] + tg.cutoff_altitude_m:g} m)",
            got=cfg.initial.position_m,
        )
    if cfg.body.name != "moon" and (closed_loop or g.closed_loop or cfg.retarget.enabled):
        raise InputError(
            "body.name", "the closed loop and Monte Carlo fly the Moon only", got=cfg.body.name
        )
    closed = closed_loop or g.closed_loop or cfg.retarget.enabled
    if constrained_guidance(cfg) and closed:
        top = 1.0 - v.min_thrust_N / v.max_thrust_N
        if not g.thrust_margin < top:
            raise InputError(
                "guidance.thrust_margin",
                f"must be < 1 - vehicle.min_thrust_N / vehicle.max_thrust_N ({top:g})",
                got=g.thrust_margin,
            )
    if cfg.retarget.hazard_aware:  # the raster and the candidates, before anything is computed
        from softlanding.lunar.hazard import load_hazard_map

        r = cfg.retarget
        load_hazard_map(r.hazard_map, r.hazard_extent_m, r.safe_threshold, r.hazard_offset_m)
        cands = candidate_sites(cfg)
        top = float(np.max(cands[:, 2])) + tg.cutoff_altitude_m
        if z0 < top:
            field = "divert.sites_m" if cfg.divert.sites_m is not None else "divert.center_m"
            zmax = z0 - tg.cutoff_altitude_m
            raise InputError(
                field,
                "candidate sites must lie at least target.cutoff_altitude_m below "
                f"initial.position_m (z <= {zmax:g} m)",
            )
    if cfg.retarget.enabled and cfg.retarget.site_m is not None:
        site = cfg.retarget.site_m
        if z0 < site[2] + tg.cutoff_altitude_m:
            raise InputError(
                "retarget.site_m",
                "z must be <= initial.position_m z - target.cutoff_altitude_m",
                got=site,
            )
    if closed and g.flight_time_s != "free":
        check_closed_loop(cfg, float(g.flight_time_s))


def candidate_sites(cfg: LunarConfig) -> np.ndarray:
    """Candidate sites ``(K, 3)`` [m] of the ``divert`` section: ``divert.sites_m``, or its grid
    around ``divert.center_m`` (default ``target.site_m``); :class:`InputError` naming the key
    for an empty list or a grid of more than :data:`~softlanding.lunar.divert.MAX_SITES`."""
    d = cfg.divert
    if d.sites_m is not None:
        if not d.sites_m:
            raise InputError("divert.sites_m", "must list at least one site [x, y, z] m",
                             got=d.sites_m)  # fmt: skip
        return np.asarray(d.sites_m, dtype=float).reshape(-1, 3)
    center = cfg.target.site_m if d.center_m is None else d.center_m
    try:
        return site_grid(center, d.half_width_m, d.spacing_m)
    except ValueError as exc:
        raise InputError("divert.spacing_m", str(exc), got=d.spacing_m) from None


def check_closed_loop(cfg: LunarConfig, flight_time_s: float) -> None:
    """Timing checks of a closed loop flown to cut-off at ``flight_time_s`` [s] (the
    configured flight time, or the one chosen for a free ``t_f``); raises :class:`InputError`."""
    g = cfg.guidance
    field = "guidance.flight_time_s"
    what = "" if g.flight_time_s != "free" else f" (chosen free flight time {flight_time_s:g} s)"
    period = 1.0 / g.rate_hz
    if g.hold_time_s >= flight_time_s:
        raise InputError("guidance.hold_time_s", f"must be < {field}{what}", got=g.hold_time_s)
    if flight_time_s - g.hold_time_s < period:
        raise InputError(
            field,
            "closed loop needs flight_time_s - hold_time_s >= one guidance period "
            f"({period:g} s){what}",
            got=g.flight_time_s,
        )
    if cfg.retarget.enabled:
        last = closed_loop_settings(cfg, flight_time_s).n_cycles / g.rate_hz
        if not cfg.retarget.time_s <= last:
            raise InputError(
                "retarget.time_s",
                f"must be <= {last:g} s (the last guidance re-solve; later decisions cannot "
                f"be flown){what}",
                got=cfg.retarget.time_s,
            )


def constrained_guidance(cfg: LunarConfig) -> bool:
    """True when the run needs the constrained guidance (:mod:`softlanding.lunar.descent`):
    fuel objective, free flight time, a lit-engine minimum thrust, or a pointing, glide-slope
    or speed limit. Otherwise the report's energy guidance runs, unchanged, with the vehicle
    limits checked on its plan."""
    g, v = cfg.guidance, cfg.vehicle
    return (
        g.objective == "fuel"
        or g.flight_time_s == "free"
        or v.min_thrust_N > 0.0
        or g.pointing_limit_deg is not None
        or g.glide_slope_deg is not None
        or g.max_speed_mps is not None
    )


def closed_loop_settings(
    cfg: LunarConfig, flight_time_s: float | None = None
) -> ClosedLoopSettings:
    """Closed-loop settings derived from the configuration.

    ``flight_time_s`` [s] overrides ``guidance.flight_time_s`` (required when it is
    ``"free"``: pass :func:`closed_loop_flight_time`). With the constrained guidance
    (:func:`constrained_guidance`) the settings carry a
    :class:`~softlanding.lunar.descent_loop.DescentGuidance` and the truth engine the
    vehicle's thrust range ``[min_thrust_N, max_thrust_N]``; the energy guidance's settings are
    unchanged (truth thrust unlimited, as before)."""
    g, v = cfg.guidance, cfg.vehicle
    tf = g.flight_time_s if flight_time_s is None else flight_time_s
    if tf == "free":
        raise ValueError("a free guidance.flight_time_s needs flight_time_s (the chosen one)")
    extra: dict[str, Any] = {}
    if constrained_guidance(cfg):
        extra = {
            "max_thrust_N": v.max_thrust_N,
            "min_thrust_N": v.min_thrust_N,
            "descent": DescentGuidance(
                objective=g.objective,
                thrust_min_N=v.min_thrust_N,
                thrust_max_N=v.max_thrust_N,
                thrust_margin=g.thrust_margin,
                pointing_limit_deg=g.pointing_limit_deg,
                glide_slope_deg=g.glide_slope_deg,
                max_speed_mps=g.max_speed_mps,
            ),
        }
    settings = ClosedLoopSettings(
        flight_time_s=float(tf),
        steps=g.closed_loop_steps,
        guidance_period_s=1.0 / g.rate_hz,
        hold_time_s=g.hold_time_s,
        truth_substeps=g.truth_substeps,
        cutoff_altitude_m=cfg.target.cutoff_altitude_m,
        isp_s=cfg.vehicle.isp_s,
        gravity=g.gravity,
        vertical_touchdown=g.vertical_touchdown,
        vertical_weight=g.vertical_weight,
        vertical_time_s=g.vertical_time_s,
        max_iterations=g.max_iterations,
        position_tol_m=g.position_tol_m,
        velocity_tol_mps=g.velocity_tol_mps,
        max_thrust_N=math.inf,
        dry_mass_kg=cfg.vehicle.dry_mass_kg,
    )
    return dataclasses.replace(settings, **extra) if extra else settings


def guidance_limits(cfg: LunarConfig) -> dict[str, Any]:
    """The constrained guidance's settings shared by every solve of a configuration (keyword
    arguments of :func:`~softlanding.lunar.descent.solve_descent`, and fields of
    :class:`~softlanding.lunar.divert.DivertSpec`): objective, minimum thrust, dry mass, the
    pointing, glide-slope and speed limits, the free flight-time bracket and the terminal
    tolerances. The maximum thrust and the flight time are the caller's (margins, time to go)."""
    g, v = cfg.guidance, cfg.vehicle
    return {
        "objective": g.objective,
        "thrust_min_N": v.min_thrust_N,
        "dry_mass_kg": v.dry_mass_kg,
        "pointing_limit_deg": g.pointing_limit_deg,
        "glide_slope_deg": g.glide_slope_deg,
        "max_speed_mps": g.max_speed_mps,
        "t_bracket_s": tuple(g.flight_time_bracket_s) if g.flight_time_bracket_s else None,
        "position_tol_m": g.position_tol_m,
        "velocity_tol_mps": g.velocity_tol_mps,
    }


def divert_spec(
    cfg: LunarConfig,
    x0: Any,
    t0_s: float,
    flight_time_s: float | str,
    steps: int,
    thrust_max_N: float,
    params: Any,
    constrained: bool | None = None,
) -> DivertSpec:
    """The divert-map problem (:class:`~softlanding.lunar.divert.DivertSpec`) of this
    configuration's guidance from the state ``x0`` (7,) at ``t0_s`` [s]: ``flight_time_s``
    [s] or ``"free"``, ``steps`` intervals, planning thrust limit ``thrust_max_N`` [N] and
    ``params`` (LanderParams). ``constrained`` defaults to :func:`constrained_guidance` (a free
    flight time always needs it)."""
    g = cfg.guidance
    if constrained is None:
        constrained = constrained_guidance(cfg) or flight_time_s == "free"
    limits = guidance_limits(cfg)
    if not constrained:
        limits["objective"] = "energy"
    return DivertSpec(
        x0=tuple(float(a) for a in np.asarray(x0, dtype=float)),
        t0_s=float(t0_s),
        flight_time_s=flight_time_s,
        steps=int(steps),
        cutoff_altitude_m=cfg.target.cutoff_altitude_m,
        lander=tuple(float(p) for p in params),
        constrained=constrained,
        thrust_max_N=float(thrust_max_N),
        vertical_touchdown=g.vertical_touchdown,
        vertical_weight=g.vertical_weight,
        vertical_time_s=g.vertical_time_s,
        max_iterations=g.max_iterations,
        **limits,
    )


def closed_loop_reference(cfg: LunarConfig, params: Any) -> DescentSolution:
    """The constrained closed loop's reference: the open-loop solve of its first cycle's
    problem (nominal initial state, ``guidance.steps`` intervals, thrust bounds
    ``[T_min, (1 - thrust_margin) T_max]``, the configured limits and flight time, fixed or
    free), by :func:`softlanding.lunar.descent.solve_descent` with ``params`` (LanderParams)."""
    g, v, tg = cfg.guidance, cfg.vehicle, cfg.target
    return solve_descent(
        x0=[*cfg.initial.position_m, *cfg.initial.velocity_mps, v.mass_kg],
        site_m=tg.site_m,
        cutoff_altitude_m=tg.cutoff_altitude_m,
        flight_time_s=g.flight_time_s,
        steps=g.steps,
        params=params,
        thrust_max_N=v.max_thrust_N * (1.0 - g.thrust_margin),
        **guidance_limits(cfg),
    )


def closed_loop_flight_time(cfg: LunarConfig, reference: DescentSolution | None = None) -> float:
    """Flight time [s] the closed loop flies: ``guidance.flight_time_s``, or for ``"free"``
    the reference's optimum (:func:`closed_loop_reference`) rounded to 0.01 s
    (:func:`softlanding.lunar.descent_loop.chosen_flight_time`)."""
    ft = cfg.guidance.flight_time_s
    if ft != "free":
        return float(ft)
    if reference is None:
        raise ValueError("a free flight time needs the reference solve")
    return chosen_flight_time(reference.flight_time_s)
