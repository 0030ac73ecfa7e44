"""Configuration schema of a quadrotor run: TOML sections, cross-field checks, case building.

:class:`QuadrotorConfig` mirrors the TOML file (``docs/quadrotor.md`` lists every key);
:func:`check_config` holds the cross-field checks, :func:`build_from_config` turns a validated
config into the closed loop's ``(SimParams, SimSettings)``, and :func:`success_criteria` the
landing criteria. The CLI app (:mod:`softlanding.quadrotor.app`) and the Monte Carlo adapter
(:mod:`softlanding.montecarlo.quadrotor`) both import from here.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator, model_validator

from softlanding.core.errors import InputError
from softlanding.io.config import StrictModel
from softlanding.quadrotor import deck as dk
from softlanding.quadrotor import turbulence as tb
from softlanding.quadrotor import vehicle as veh
from softlanding.quadrotor.closed_loop import NONFINITE, SimParams, SimSettings
from softlanding.quadrotor.ground import sanchez_cuevas
from softlanding.quadrotor.scenarios import DECK_DURATION_S, LANDING, SPIRAL, build_case

Vec3 = tuple[float, float, float]
PosFloat = Annotated[float, Field(gt=0.0)]
PosVec3 = tuple[PosFloat, PosFloat, PosFloat]

RULE_TEXT = {
    "robust": "eq. (1.25) with the residual d_est - d_hat low-pass filtered (0.1 s), regularised "
    "pseudo-inverse in (1.23), sigma-modification and weight-norm projection (default)",
    "paper": "eq. (1.25) exactly as printed (no leakage, no projection)",
}


class SimulationSection(StrictModel):
    """Time stepping."""

    rate_hz: float = Field(1000.0, gt=0.0, le=20000.0, description="control/integration rate, Hz")
    duration_s: float | None = Field(
        None,
        gt=0.0,
        le=600.0,
        description="horizon, s; None = scenario default. At least two record periods "
        "(2/record_rate_hz, checked by check_config)",
    )
    record_rate_hz: float = Field(
        100.0,
        gt=0.0,
        description="history rate for CSV/figures, Hz; must divide rate_hz. Not given: 100 Hz, "
        "or rate_hz / ceil(rate_hz / 100) where 100 Hz does not divide rate_hz",
    )

    @model_validator(mode="before")
    @classmethod
    def _default_record_rate(cls, data: Any) -> Any:
        """The default history rate follows ``rate_hz``: the highest rate <= 100 Hz that keeps
        a sample every k-th control step (250 Hz control -> 83.3 Hz history, k = 3), so a
        reduced control rate never fails on a default the user did not choose."""
        if isinstance(data, dict) and "record_rate_hz" not in data:
            rate = data.get("rate_hz", 1000.0)
            number = isinstance(rate, int | float) and not isinstance(rate, bool)
            if number and 0 < rate < math.inf:
                data = {**data, "record_rate_hz": rate / max(1, math.ceil(rate / 100.0 - 1e-9))}
        return data


class VehicleSection(StrictModel):
    """True vehicle (defaults: X-4 Flyer, see quadrotor/vehicle.py for sources)."""

    mass_kg: float = Field(veh.MASS_KG, gt=0.0)
    inertia_kgm2: PosVec3 = veh.INERTIA_KGM2
    arm_m: float = Field(veh.ARM_M, gt=0.0)
    drag_per_thrust_m: float = Field(veh.DRAG_PER_THRUST_M, gt=0.0)
    thrust_max_N: float = Field(veh.THRUST_MAX_N, gt=0.0)
    motor_tau_s: float = Field(0.0, ge=0.0, le=1.0, description="first-order motor lag, 0 = none")


class ModelSection(StrictModel):
    """Controller's model relative to the truth (model = truth * scale)."""

    mass_scale: float = Field(1.0, gt=0.0)
    inertia_scale: float = Field(1.0, gt=0.0)


class InitialSection(StrictModel):
    """Start of the manoeuvre (hover at the reference start point)."""

    position_m: Vec3 = (4.0, 4.0, 10.0)
    position_error_m: Vec3 = (0.0, 0.0, 0.0)
    attitude_deg: Vec3 = (0.0, 0.0, 0.0)


class TargetSection(StrictModel):
    """Landing point (z = CoG height at ground contact) and touchdown sink rate."""

    position_m: Vec3 = (5.0, 5.0, 0.05)
    touchdown_speed_mps: float = Field(
        0.1,
        gt=0.0,
        le=0.2,
        description="reference sink rate at contact, m/s; at most 0.2 m/s, the landing "
        "criterion (success_criteria: vertical speed <= 0.2 m/s), so that success stays possible",
    )
    descent_time_s: float | None = Field(
        None,
        gt=0.0,
        le=600.0,
        description="time at which the reference reaches the ground, s; None = scenario "
        "default (landing 15 s, spiral 26 s). At least the horizontal transfer (10 s); spiral: "
        "after the helix has shrunk to the target (24 s)",
    )


class SpiralSection(StrictModel):
    """Descending helix about the target (scenario 'spiral')."""

    radius_m: float = Field(4.0, gt=0.0, le=20.0)
    omega_radps: float = Field(1.0, gt=0.0, le=3.0)


class DisturbanceSection(StrictModel):
    """Blade flapping (eqs. 2.3-2.6), misalignment and wind."""

    blade_flapping: bool = True
    flapping_scale: float = Field(1.0, ge=0.0, le=100.0, description="multiplies C1 and C2")
    hub_stiffness_Nm_per_rad: float = Field(veh.K_BETA_STIFF, ge=0.0)
    rotor_height_m: float = veh.ROTOR_HEIGHT_M
    misalignment_moment_Nm: Vec3 = (0.02, -0.02, 0.0)
    wind_mps: Vec3 = Field(
        (0.0, 0.0, 0.0),
        description="steady wind, inertial (x, y, z up), m/s; |wind| <= 46.3 m/s, twice the "
        "'severe' 20 ft wind W20 = 45 kt of MIL-F-8785C / MIL-HDBK-1797 (the gust bound's margin)",
    )
    gust_sigma_mps: float = Field(
        0.0,
        ge=0.0,
        le=10.0,
        description="Gauss-Markov gust intensity, 1 sigma per axis, m/s; 0 ... 10. Severe "
        "low-altitude turbulence of MIL-F-8785C / MIL-HDBK-1797 (W20 = 45 kt: sigma_w = "
        "0.1 W20 = 2.3 m/s, sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4 = 4.6 m/s "
        "at h = 5 ft) stays below 5 m/s; 10 m/s allows twice that",
    )
    gust_tau_s: float = Field(2.0, gt=0.0)

    @field_validator("wind_mps")
    @classmethod
    def _wind_bound(cls, w: Vec3) -> Vec3:
        speed = sum(c * c for c in w) ** 0.5
        if not speed <= veh.WIND_MAX_MPS:
            raise ValueError(
                f"|wind| = {speed:.4g} m/s must be <= {veh.WIND_MAX_MPS:.3g} m/s: twice the "
                "'severe' 20 ft wind (W20 = 45 kt) of MIL-F-8785C / MIL-HDBK-1797"
            )
        return w


class AerodynamicsSection(StrictModel):
    """Aerodynamic forces on the true vehicle (quadrotor/aero.py; sources in vehicle.py)."""

    rotor_drag: bool = Field(True, description="H-force -w k_d v_perp per rotor and its moment")
    inflow: bool = Field(
        True, description="axial induced drag and translational lift (blade element + momentum)"
    )
    body_drag: bool = Field(True, description="parasitic drag 1/2 rho C_D A |v| v per body axis")
    rotor_drag_scale: float = Field(
        1.0, ge=0.0, le=10.0, description="multiplies the derived k_d; 0 ... 10"
    )
    drag_area_m2: tuple[
        Annotated[float, Field(ge=0.0, le=1.0)],
        Annotated[float, Field(ge=0.0, le=1.0)],
        Annotated[float, Field(ge=0.0, le=1.0)],
    ] = Field(
        veh.BODY_DRAG_AREA_M2,
        description="C_D A per body axis, m^2; 0 ... 1 (the X-4's whole 0.63 m x 0.63 m "
        "planform is 0.4 m^2)",
    )


class GroundEffectSection(StrictModel):
    """Ground effect per rotor (quadrotor/ground.py; off by default: the report's plant)."""

    model: Literal["none", "cheeseman_bennett", "sanchez_cuevas"] = Field(
        "none",
        description="none; cheeseman_bennett: T_IGE/T_OGE = 1/(1-(R/4z)^2) (Cheeseman & Bennett "
        "1955); sanchez_cuevas: the multirotor model of Sanchez-Cuevas et al. 2017, eq. (4)",
    )
    rotor_radius_m: float = Field(
        veh.ROTOR_RADIUS_M, gt=0.0, le=2.0, description="rotor radius R, m (X-4: 0.165)"
    )
    z_min_ratio: float = Field(
        0.5,
        ge=0.3,
        le=2.0,
        description="clamp z >= z_min_ratio R (Cheeseman-Bennett is singular at z = R/4 and "
        "validated for z/R >= 0.5)",
    )
    body_lift_coefficient: float = Field(
        2.0, ge=0.0, le=5.0, description="K_b of Sanchez-Cuevas et al. 2017 (fitted: 2)"
    )


class LandingGearSection(StrictModel):
    """Legs as spring-dampers with Coulomb friction (quadrotor/contact.py; off by default).

    The feet sit ``target.position_m[2]`` below the CoG (the CoG height at contact)."""

    enabled: bool = False
    foot_radius_m: float = Field(
        0.2, gt=0.0, le=2.0, description="feet under the arms at this distance from the centre, m"
    )
    leg_stiffness_N_per_m: float = Field(2500.0, gt=0.0, le=1.0e6, description="per leg, N/m")
    damping_ratio: float = Field(
        0.3, ge=0.0, lt=1.0, description="of the vertical mode on four legs, [0, 1)"
    )
    friction_mu: float = Field(0.5, ge=0.0, le=2.0, description="Coulomb friction coefficient")


class TurbulenceSection(StrictModel):
    """Turbulence model (quadrotor/turbulence.py): today's Gauss-Markov gusts (the
    ``disturbance.gust_*`` keys) or the MIL-F-8785C / MIL-HDBK-1797 low-altitude Dryden model."""

    model: Literal["gauss_markov", "dryden"] = "gauss_markov"
    w20_mps: float = Field(
        0.0,
        ge=0.0,
        le=2.0 * tb.W20_SEVERE_MPS,
        description="Dryden: wind speed at 20 ft, m/s; sigma_w = 0.1 W20 (light 15 kt = 7.7 "
        "m/s, moderate 30 kt = 15.4 m/s, severe 45 kt = 23.2 m/s); at most twice severe",
    )
    v_min_mps: float = Field(
        tb.V_MIN_MPS,
        gt=0.0,
        le=20.0,
        description="Dryden: airspeed floor of the frozen-turbulence transform, m/s",
    )


#: the keys of ``deck.motion = "jonswap"``
_WAVE_KEYS = (
    "wave_height_m", "peak_period_s", "peak_enhancement", "wave_heading_deg",
    "wave_components", "wave_seed",
)  # fmt: skip

#: one deck motion component ``[amplitude, period s, phase rad]``
DeckComponent = tuple[
    Annotated[float, Field(ge=0.0)],
    Annotated[float, Field(ge=0.5, le=120.0)],
    Annotated[float, Field(ge=-10.0, le=10.0)],
]


class DeckSection(StrictModel):
    """Moving deck of ``--scenario deck`` (quadrotor/deck.py, quadrotor/deck_track.py).

    The deck centre sits under the target (``target.position_m`` x, y), at rest at z = 0;
    ``target.position_m[2]`` is the CoG height above it at contact."""

    motion: Literal["sea_state_4", "sea_state_6", "small_vessel", "custom", "jonswap"] = Field(
        "sea_state_4",
        description="a named deck motion (quadrotor/deck.py: carrier deck in sea state 4 or 6, "
        "a small vessel), 'custom' (the heave, roll and pitch lists) or 'jonswap' (a deck that "
        "follows a random JONSWAP sea: the wave_* keys)",
    )
    heave: list[DeckComponent] | None = Field(
        None,
        max_length=dk.N_COMPONENTS,
        description="custom: up to 3 [amplitude m (<= 5), period s (0.5 ... 120), phase rad]",
    )
    roll: list[DeckComponent] | None = Field(
        None,
        max_length=dk.N_COMPONENTS,
        description="custom: up to 3 [amplitude deg (<= 20), period s, phase rad]",
    )
    pitch: list[DeckComponent] | None = Field(
        None,
        max_length=dk.N_COMPONENTS,
        description="custom: up to 3 [amplitude deg (<= 20), period s, phase rad]",
    )
    wave_height_m: float = Field(
        0.5, gt=0.0, le=6.0, description="jonswap: significant wave height H_s, m"
    )
    peak_period_s: float = Field(
        6.0, ge=2.0, le=25.0, description="jonswap: spectral peak period T_p, s"
    )
    peak_enhancement: float = Field(
        dk.JONSWAP_GAMMA,
        ge=1.0,
        le=7.0,
        description="jonswap: peak-enhancement factor gamma (3.3 DNV-RP-C205; 1 = "
        "Pierson-Moskowitz)",
    )
    wave_heading_deg: float = Field(
        30.0, ge=-360.0, le=360.0, description="jonswap: direction the waves travel to, deg"
    )
    wave_components: int = Field(
        24, ge=4, le=64, description="jonswap: sinusoids (equal frequency bands)"
    )
    wave_seed: int = Field(0, ge=0, description="jonswap: seed of the random phases")
    size_m: float = Field(2.0, gt=0.0, le=50.0, description="side of the square deck, m")
    heave_noise_m: float = Field(0.02, ge=0.0, le=1.0)
    heave_rate_noise_mps: float = Field(0.02, ge=0.0, le=1.0)
    angle_noise_deg: float = Field(0.1, ge=0.0, le=5.0)
    angle_rate_noise_degps: float = Field(0.2, ge=0.0, le=10.0)
    sensor_rate_hz: float | None = Field(None, gt=0.0, description="None = every control step")
    prediction_s: float = Field(
        0.1, ge=0.0, le=2.0, description="the reference tracks the deck this far ahead, s"
    )
    track_height_m: float = Field(
        3.0,
        ge=0.5,
        le=20.0,
        description="tracking of the deck's heave blends in from this height above touchdown, m",
    )
    max_tracking_error_m: float = Field(
        0.3,
        ge=0.01,
        le=5.0,
        description="height error from the deck-tracking reference that ends the run with "
        "status deck_not_followed, m",
    )
    jerk_psd: float = Field(
        1.0, gt=0.0, le=1.0e4, description="heave estimator's white-jerk density, m^2/s^5"
    )

    @model_validator(mode="after")
    def _custom_lists(self) -> DeckSection:
        given = [n for n in ("heave", "roll", "pitch") if getattr(self, n) is not None]
        waves = [n for n in _WAVE_KEYS if n in self.model_fields_set]
        if self.motion != "jonswap" and waves:
            raise ValueError(
                f"deck.{waves[0]} is used only with deck.motion = 'jonswap' (got motion = "
                f"'{self.motion}')"
            )
        if self.motion != "custom" and given:
            raise ValueError(
                f"deck.{given[0]} is used only with deck.motion = 'custom' (got motion = "
                f"'{self.motion}')"
            )
        for name, cap in (("heave", 5.0), ("roll", 20.0), ("pitch", 20.0)):
            for i, c in enumerate(getattr(self, name) or []):
                if c[0] > cap:
                    unit = "m" if name == "heave" else "deg"
                    raise ValueError(
                        f"deck.{name}[{i}] amplitude {c[0]:g} {unit} must be <= {cap:g} {unit}"
                    )
        return self

    def components(self) -> tuple[list, list, list]:
        """``(heave, roll, pitch)`` components; heave in m, roll and pitch in deg."""
        if self.motion == "jonswap":
            return dk.jonswap_components(
                self.wave_height_m, self.peak_period_s, self.peak_enhancement,
                self.wave_heading_deg, self.wave_components, self.wave_seed,
            )  # fmt: skip
        if self.motion != "custom":
            return dk.DECK_MOTIONS[self.motion]
        return (list(self.heave or []), list(self.roll or []), list(self.pitch or []))

    def surface(self, target_m: tuple[float, float, float]) -> dk.SurfaceParams:
        return dk.surface_deg((target_m[0], target_m[1], 0.0), *self.components())


class SensorsSection(StrictModel):
    """White-noise standard deviations and sample rates (None = every control step)."""

    attitude_noise_deg: float = Field(0.5, ge=0.0, le=20.0)
    gyro_noise_radps: float = Field(0.02, ge=0.0, le=2.0)
    gps_noise_m: float = Field(0.0, ge=0.0, le=10.0)
    gps_velocity_noise_mps: float = Field(0.0, ge=0.0, le=10.0)
    attitude_rate_hz: float | None = Field(None, gt=0.0)
    gyro_rate_hz: float | None = Field(None, gt=0.0)
    gps_rate_hz: float | None = Field(None, gt=0.0)


class AdaptationSection(StrictModel):
    """RBF networks and weight update (1.25)."""

    rule: Literal["robust", "paper"] = "robust"
    gamma: float = Field(400.0, gt=0.0)
    sigma_mod: float = Field(0.05, ge=0.0)
    w_max: float = Field(50.0, gt=0.0)
    theta: float = Field(1.0e-3, gt=0.0)
    k_tau: float = Field(20.0, gt=0.0)


class QuadrotorConfig(StrictModel):
    """Whole quadrotor configuration; defaults = nominal case (docs/quadrotor.md lists keys)."""

    seed: int = Field(0, ge=0, lt=2**32, description="PRNG seed, [0, 2**32)")
    simulation: SimulationSection = SimulationSection()
    vehicle: VehicleSection = VehicleSection()
    model: ModelSection = ModelSection()
    initial: InitialSection = InitialSection()
    target: TargetSection = TargetSection()
    spiral: SpiralSection = SpiralSection()
    disturbance: DisturbanceSection = DisturbanceSection()
    aerodynamics: AerodynamicsSection = AerodynamicsSection()
    sensors: SensorsSection = SensorsSection()
    adaptation: AdaptationSection = AdaptationSection()
    ground_effect: GroundEffectSection = GroundEffectSection()
    landing_gear: LandingGearSection = LandingGearSection()
    turbulence: TurbulenceSection = TurbulenceSection()
    deck: DeckSection = DeckSection()


#: s, default landing horizon with ground effect or landing gear on (20 s otherwise)
LANDING_LAST_METRE_DURATION_S = 30.0
#: s, default spiral horizon with ground effect or landing gear on (30 s otherwise; the
#: reference reaches the ground at 26 s and the ground cushion delays touchdown by ~5-6 s)
SPIRAL_LAST_METRE_DURATION_S = 40.0

#: Largest decimation (control steps per sample) of a sensor or the history: the step counter
#: and ``k % every`` are int32 in the compiled loop. ``check_config`` bounds every decimation by
#: the number of control steps of the flight (at most 600 s * 20 kHz = 1.2e7), far below it.
INT32_MAX = 2**31 - 1


def descent_time(cfg: QuadrotorConfig, scenario: str = "landing") -> float:
    """Time [s] at which the reference reaches the ground: ``target.descent_time_s`` or the
    scenario default (:data:`~softlanding.quadrotor.scenarios.LANDING`, ``SPIRAL``)."""
    default = (SPIRAL if scenario == "spiral" else LANDING)["t_descent"]
    t = cfg.target.descent_time_s
    return float(default if t is None else t)


def duration_warnings(cfg: QuadrotorConfig, scenario: str = "landing") -> list[str]:
    """Warnings about a valid but doubtful config: a flight that ends before the reference
    reaches the ground (it can only end in ``timeout``)."""
    duration, _ = flight_steps(cfg, scenario)
    t_d = descent_time(cfg, scenario)
    if duration < t_d:
        return [
            f"simulation.duration_s = {duration:g} s ends before the reference reaches the "
            f"ground at {t_d:g} s (target.descent_time_s): this run can only end in 'timeout'; "
            f"give simulation.duration_s >= {t_d:g} s (e.g. {t_d + 5:g}) for a landing"
        ]
    return []


def flight_steps(cfg: QuadrotorConfig, scenario: str = "landing") -> tuple[float, int]:
    """Duration [s] (the scenario default when ``simulation.duration_s`` is None) and number of
    control steps of the flight, as :func:`~softlanding.quadrotor.scenarios.build_case` counts."""
    s = cfg.simulation
    default = (SPIRAL if scenario == "spiral" else LANDING)["duration"]
    last_metre = cfg.ground_effect.model != "none" or cfg.landing_gear.enabled
    if scenario == "deck":
        default = DECK_DURATION_S
    elif scenario == "landing" and last_metre:
        # the ground cushion delays the touchdown by ~5 s, and the gear runs on until settled
        default = LANDING_LAST_METRE_DURATION_S
    elif scenario == "spiral" and last_metre:
        default = SPIRAL_LAST_METRE_DURATION_S
    duration = default if s.duration_s is None else s.duration_s
    return duration, round(duration * s.rate_hz)


def _duration_error(duration: float, rate: float, rec: float) -> InputError:
    # The history keeps steps 0, k, 2k, ... (k = rate / rec): a flight of 2k steps, two record
    # periods, gives 2 samples (a line through 1 sample draws nothing; 0 samples crashed the
    # figures). rec <= rate, so this is also at least one (two) control step(s).
    d_min = 2.0 / rate if 2.0 / rec > 600.0 else 2.0 / min(rec, rate)
    return InputError(
        "simulation.duration_s",
        f"must lie in [{d_min:g}, 600] s: at least two record periods "
        "(2/simulation.record_rate_hz), so that trajectory.csv and the figures have >= 2 samples",
        got=duration,
    )


def check_config(cfg: QuadrotorConfig, scenario: str = "landing") -> None:
    """Cross-field checks that pydantic field constraints cannot express.

    ``scenario`` gives the default duration (landing 20 s, spiral 30 s) when
    ``simulation.duration_s`` is None; the sensor and record rates are checked against the
    number of control steps of that flight.

    Raises
    ------
    InputError
        Naming the offending field (e.g. an initial attitude at +-90 deg where (1.9) is singular).
    """
    t_d = cfg.target.descent_time_s
    if t_d is not None:
        t_min = SPIRAL["t_shrink_end"] if scenario == "spiral" else LANDING["t_horiz"]
        if t_d < t_min:
            what = (
                "the helix shrinks onto the target until 24 s"
                if scenario == "spiral"
                else "the horizontal transfer takes 10 s"
            )
            raise InputError(
                "target.descent_time_s",
                f"must be >= {t_min:g} s for scenario '{scenario}' ({what})",
                got=t_d,
            )
    att = cfg.initial.attitude_deg
    for i, name in ((0, "roll"), (1, "pitch")):
        if abs(att[i]) >= 80.0:
            raise InputError(
                f"initial.attitude_deg[{i}]",
                f"{name} must lie in (-80, 80) deg: the dynamic inversion (1.9) is singular at "
                "+-90 deg",
                got=att[i],
            )
    if cfg.target.position_m[2] <= 0.0:
        raise InputError(
            "target.position_m[2]",
            "must be > 0 (CoG height at contact)",
            got=cfg.target.position_m[2],
        )
    z0 = cfg.initial.position_m[2] + cfg.initial.position_error_m[2]
    if z0 <= cfg.target.position_m[2]:
        raise InputError("initial.position_m[2]", "must be above target.position_m[2]", got=z0)
    if scenario == "deck":
        heave = sum(c[0] for c in cfg.deck.components()[0])
        clear = z0 - cfg.target.position_m[2]
        if clear <= heave:
            raise InputError(
                "initial.position_m[2]",
                f"must start more than the deck's largest heave ({heave:.3g} m, the sum of its "
                "amplitudes) above the touchdown height target.position_m[2]",
                got=z0,
            )
    v = cfg.vehicle
    if 4.0 * v.thrust_max_N <= 1.1 * v.mass_kg * veh.G:
        raise InputError(
            "vehicle.thrust_max_N",
            "must give 4 T_max > 1.1 m g (the vehicle cannot hover with margin)",
            got=v.thrust_max_N,
        )
    rate = cfg.simulation.rate_hz
    if rate < 50.0:
        raise InputError("simulation.rate_hz", "must be >= 50", got=rate)
    lg = cfg.landing_gear
    if lg.enabled:
        # RK4 resolves the legs' vertical mode sqrt(4 k / m) when omega dt <= 0.5 (stability
        # limit 2.8; 0.5 keeps the restitution within ~1 % of the continuous one)
        k_max = 0.25 * v.mass_kg * (0.5 * rate) ** 2
        if lg.leg_stiffness_N_per_m > k_max:
            raise InputError(
                "landing_gear.leg_stiffness_N_per_m",
                f"must be <= {k_max:.4g} N/m at simulation.rate_hz = {rate:g}: the legs' "
                "vertical mode sqrt(4 k / m) must satisfy omega dt <= 0.5",
                got=lg.leg_stiffness_N_per_m,
            )
    if cfg.turbulence.model == "dryden" and cfg.disturbance.gust_sigma_mps > 0.0:
        raise InputError(
            "disturbance.gust_sigma_mps",
            "must be 0 with turbulence.model = 'dryden' (the Dryden intensity is "
            "turbulence.w20_mps); or choose turbulence.model = 'gauss_markov'",
            got=cfg.disturbance.gust_sigma_mps,
        )
    ge = cfg.ground_effect
    if ge.model == "sanchez_cuevas":
        z, r, kb = ge.z_min_ratio * ge.rotor_radius_m, ge.rotor_radius_m, ge.body_lift_coefficient
        gain = float(sanchez_cuevas(z, r, 2.0**0.5 * v.arm_m, 2.0 * v.arm_m, kb))
        if not 1.0 <= gain <= 3.0:
            raise InputError(
                "ground_effect.z_min_ratio",
                "with this rotor radius, arm and body_lift_coefficient the Sanchez-Cuevas gain "
                f"at the clamp is {gain:.3g}, outside [1, 3] (its denominator nears 0): raise "
                "z_min_ratio or lower body_lift_coefficient",
                got=ge.z_min_ratio,
            )
    rec = cfg.simulation.record_rate_hz
    duration, n = flight_steps(cfg, scenario)
    if n < 2:  # shorter than one control step, or too short for two recorded samples
        raise _duration_error(duration, rate, rec)
    # Decimation k = rate / r: a sample every k-th control step. A sensor needs 1 <= k <= n
    # (one sample in the flight), the history 1 <= k <= n // 2 (two samples). A period longer
    # than the flight (e.g. r = 1e-300 Hz: k ~ 1e303, an int32 overflow in the time loop) is
    # the rate's fault; a history period between n/2 and n steps is reported on the duration
    # below. Compared as floats first, so that round() never sees a huge or infinite k.
    rates = [
        (f"sensors.{key}", getattr(cfg.sensors, key), "a sample", n)
        for key in ("attitude_rate_hz", "gyro_rate_hz", "gps_rate_hz")
    ]
    if scenario == "deck":
        rates.append(("deck.sensor_rate_hz", cfg.deck.sensor_rate_hz, "a sample", n))
    rates.append(("simulation.record_rate_hz", rec, "the history keeps a sample", n // 2))
    for field, r, what, k_ok in rates:
        if r is None:
            continue
        k = rate / r
        k_ok = min(k_ok, INT32_MAX)
        if r > rate or not k <= min(n, INT32_MAX) or abs(k - round(k)) > 1e-9:
            raise InputError(
                field,
                f"must lie in [{rate / k_ok:g}, {rate:g}] Hz and divide simulation.rate_hz "
                f"({rate:g}): {what} every k-th control step, 1 <= k <= {k_ok} ("
                + ("one sample" if k_ok == n else "two samples")
                + f" in the {n} control steps of the {duration:g} s flight)",
                got=r,
            )
    if n < 2 * round(rate / rec):
        raise _duration_error(duration, rate, rec)


def build_from_config(
    cfg: QuadrotorConfig,
    scenario: str,
    controller: str,
    *,
    blade_flapping: bool | None = None,
    record: bool = True,
    ground_effect_always: bool = False,
) -> tuple[SimParams, SimSettings]:
    """Turn a validated config into ``(SimParams, SimSettings)`` (``ground_effect_always``:
    see :func:`~softlanding.quadrotor.scenarios.build_case`)."""
    s = cfg.simulation
    rec = max(1, round(s.rate_hz / s.record_rate_hz)) if record else 0
    d, sn, a = cfg.disturbance, cfg.sensors, cfg.adaptation
    v = cfg.vehicle
    return build_case(
        scenario=scenario,
        controller=controller,
        rule=a.rule,
        rate_hz=s.rate_hz,
        duration_s=flight_steps(cfg, scenario)[0],
        start_m=cfg.initial.position_m,
        target_m=cfg.target.position_m,
        touchdown_speed_mps=cfg.target.touchdown_speed_mps,
        descent_time_s=cfg.target.descent_time_s,
        initial_attitude_deg=cfg.initial.attitude_deg,
        initial_position_error_m=cfg.initial.position_error_m,
        mass_kg=v.mass_kg,
        inertia_kgm2=v.inertia_kgm2,
        model_mass_kg=v.mass_kg * cfg.model.mass_scale,
        model_inertia_kgm2=tuple(x * cfg.model.inertia_scale for x in v.inertia_kgm2),
        arm_m=v.arm_m,
        drag_per_thrust_m=v.drag_per_thrust_m,
        thrust_max_N=v.thrust_max_N,
        motor_tau_s=v.motor_tau_s,
        blade_flapping=d.blade_flapping if blade_flapping is None else blade_flapping,
        flapping_scale=d.flapping_scale,
        rotor_height_m=d.rotor_height_m,
        hub_stiffness_Nm_per_rad=d.hub_stiffness_Nm_per_rad,
        misalignment_moment_Nm=d.misalignment_moment_Nm,
        wind_mps=d.wind_mps,
        gust_sigma_mps=d.gust_sigma_mps,
        gust_tau_s=d.gust_tau_s,
        rotor_drag=cfg.aerodynamics.rotor_drag,
        inflow=cfg.aerodynamics.inflow,
        body_drag=cfg.aerodynamics.body_drag,
        rotor_drag_scale=cfg.aerodynamics.rotor_drag_scale,
        body_drag_area_m2=cfg.aerodynamics.drag_area_m2,
        attitude_noise_deg=sn.attitude_noise_deg,
        gyro_noise_radps=sn.gyro_noise_radps,
        gps_noise_m=sn.gps_noise_m,
        gps_velocity_noise_mps=sn.gps_velocity_noise_mps,
        attitude_rate_hz=sn.attitude_rate_hz,
        gyro_rate_hz=sn.gyro_rate_hz,
        gps_rate_hz=sn.gps_rate_hz,
        spiral_radius_m=cfg.spiral.radius_m,
        spiral_omega_radps=cfg.spiral.omega_radps,
        ground_effect_model=cfg.ground_effect.model,
        rotor_radius_m=cfg.ground_effect.rotor_radius_m,
        ground_effect_z_min_ratio=cfg.ground_effect.z_min_ratio,
        ground_effect_k_b=cfg.ground_effect.body_lift_coefficient,
        ground_effect_always=ground_effect_always,
        landing_gear=cfg.landing_gear.enabled,
        foot_radius_m=cfg.landing_gear.foot_radius_m,
        leg_stiffness_N_per_m=cfg.landing_gear.leg_stiffness_N_per_m,
        leg_damping_ratio=cfg.landing_gear.damping_ratio,
        friction_mu=cfg.landing_gear.friction_mu,
        turbulence=cfg.turbulence.model,
        dryden_w20_mps=cfg.turbulence.w20_mps,
        dryden_v_min_mps=cfg.turbulence.v_min_mps,
        **_deck_kwargs(cfg, scenario),
        record_every=rec,
        controller_overrides={
            "gamma": a.gamma,
            "sigma_mod": a.sigma_mod,
            "w_max": a.w_max,
            "theta": a.theta,
            "k_tau": a.k_tau,
        },
    )


def _deck_kwargs(cfg: QuadrotorConfig, scenario: str) -> dict[str, Any]:
    """The deck keywords of :func:`~softlanding.quadrotor.scenarios.build_case` (none off the
    deck scenario)."""
    if scenario != "deck":
        return {}
    d = cfg.deck
    return {
        "surface": d.surface(cfg.target.position_m),
        "deck_sensor_noise": (
            d.heave_noise_m,
            d.angle_noise_deg,
            d.angle_noise_deg,
            d.heave_rate_noise_mps,
            d.angle_rate_noise_degps,
            d.angle_rate_noise_degps,
        ),  # fmt: skip
        "deck_sensor_rate_hz": d.sensor_rate_hz,
        "deck_tracking": {
            "jerk_psd": d.jerk_psd,
            "heave_noise_m": d.heave_noise_m,
            "heave_rate_noise_mps": d.heave_rate_noise_mps,
            "horizon_s": d.prediction_s,
            "track_height_m": d.track_height_m,
            "max_error_m": d.max_tracking_error_m,
        },
    }


#: deck landing criteria (issue 17): speed into the deck and tilt from its normal at contact
DECK_SPEED_MAX_MPS = 0.3
DECK_TILT_MAX_DEG = 5.0


def criteria_detail(
    o: dict[str, Any], thrust_max: float, scenario: str = "landing"
) -> dict[str, dict[str, Any]]:
    """Landing criteria of the issue with their values and limits (``summary.json``'s
    ``criteria_detail``, see :mod:`softlanding.io.verdict`).

    ``scenario = "deck"``: the touchdown speed and tilt are relative to the deck (speed into it
    along its normal, tilt from its normal) and the limits are those of the deck landing,
    0.3 m/s and 5 deg; the horizontal error is from the deck centre.

    ``touchdown`` has no value or limit; ``thrust_within_limits`` shows the largest rotor
    thrust against ``T_max`` (and also requires the smallest to be >= 0 N). A non-finite value
    is None and never passes; every criterion of a run that ended non-finite fails (its
    metrics stop at the last finite state and do not describe the flight).
    """

    def num(key: str) -> float | None:
        v = float(o[key])
        return v if math.isfinite(v) else None

    nonfinite = int(o["status"]) == NONFINITE
    t_min, t_max = num("rotor_thrust_min_N"), num("rotor_thrust_max_N")
    v_td, tilt_td = num("touchdown_vertical_speed_mps"), num("touchdown_tilt_deg")
    rows: dict[str, tuple[float | None, float | None, str, bool]] = {
        "touchdown": (None, None, "-", int(o["status"]) == 1)
    }
    if scenario == "deck":
        rows["relative_vertical_speed_le_0.3"] = (v_td, DECK_SPEED_MAX_MPS, "m/s", False)
    else:
        rows["vertical_speed_le_0.2"] = (v_td, 0.2, "m/s", False)
    rows["horizontal_error_le_0.05"] = (num("touchdown_position_error_m"), 0.05, "m", False)
    if scenario == "deck":
        rows["relative_tilt_le_5deg"] = (tilt_td, DECK_TILT_MAX_DEG, "deg", False)
    else:
        rows["tilt_le_5deg"] = (tilt_td, 5.0, "deg", False)
    rows["thrust_within_limits"] = (t_max, float(thrust_max), "N", False)
    out: dict[str, dict[str, Any]] = {}
    for name, (value, limit, unit, ok) in rows.items():
        if name == "thrust_within_limits":
            ok = t_min is not None and t_max is not None and t_min >= 0.0
            ok = ok and t_max <= thrust_max + 1e-9
        elif limit is not None:
            ok = value is not None and value <= limit
        out[name] = {
            "value": value,
            "limit": limit,
            "unit": unit,
            "pass": bool(ok and not nonfinite),
        }
    settled = o.get("settled")
    if settled is not None and math.isfinite(float(settled)):  # landing gear on
        out["settled"] = {
            "value": None,
            "limit": None,
            "unit": "-",
            "pass": bool(float(settled) > 0.5 and not nonfinite),
        }
        out["not_tipped_over"] = {
            "value": None,
            "limit": None,
            "unit": "-",
            "pass": bool(float(o["tipped_over"]) < 0.5 and not nonfinite),
        }
    return out


def success_criteria(
    o: dict[str, Any], thrust_max: float, scenario: str = "landing"
) -> dict[str, bool]:
    """Landing criteria of the issue (touchdown, v <= 0.2 m/s, 5 cm, 5 deg, thrust limits):
    name -> passed (:func:`criteria_detail` gives the values and limits).

    Every criterion of a run that ended non-finite is false: its metrics stop at the last
    finite state and do not describe the flight.
    """
    return {k: d["pass"] for k, d in criteria_detail(o, thrust_max, scenario).items()}
