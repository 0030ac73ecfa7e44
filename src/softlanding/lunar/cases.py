"""Powered-descent test cases with thrust bounds and path constraints (issue 13), cited.

Frame: landing-site frame, ``z`` up (the papers' ``x`` up, ``y`` east, ``z`` north is mapped to
our ``(x, y, z) = (east, north, up)``), SI units. Planet rotation is neglected (see
docs/assumptions.md).

* :data:`LUNAR` — the report's nominal case (§3.4: ``r0 = (0, 0, 200) m``,
  ``v0 = (5, -5, 5) m/s``, 523.5 kg, Isp 315 s, cut-off 2 m above the site (100, 20, 0)) with
  the thrust range of issue 13, ``T in [212.5, 2125] N`` (a 10:1 throttle), uniform gravity.
* :data:`MARS` — the numerical example of Açıkmeşe, Carson & Blackmore (2013), "Lossless
  convexification of nonconvex control bound and pointing constraints of the soft landing
  optimal control problem", IEEE TCST 21(6), §IV: wet mass 2000 kg, 300 kg of propellant
  (dry 1700 kg), ``T_max = 24 kN``, ``rho_1 = 0.2 T_max``, ``rho_2 = 0.8 T_max``,
  ``alpha = 5e-4 s/m`` (so ``Isp = 1/(alpha g0) = 203.94 s``), ``g = 3.71 m/s^2``,
  ``q0 = (2400, 450, -330) m`` and ``q0' = (-10, -40, 10) m/s`` in (up, east, north),
  glide slope 30 deg, ``V_max = 90 m/s``, thrust pointing within 45 deg of the vertical
  (the value of the paper's constrained run as reimplemented in public G-FOLD codes; the
  paper also shows 90 deg, for which the cone is inactive). The lander's cut-off height is 0
  (touchdown at the site with zero velocity, as in the paper). The same vehicle and
  constraint set are the standard continuation of Açıkmeşe & Ploen (2007), JGCD 30(5).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from softlanding.baselines.gfold import G0, GfoldProblem
from softlanding.lunar.model import G_MARS_SURFACE_MPS2, G_SURFACE_MPS2


@dataclass(frozen=True)
class DescentCase:
    """A constrained powered-descent case (landing-site frame, ``z`` up, SI units).

    ``rf_m`` is the cut-off point (site + cut-off height), ``None`` limits are off;
    ``t_bracket_s`` the flight-time bracket searched when ``t_f`` is free.
    """

    name: str
    body: str
    gravity_mps2: float
    r0_m: tuple[float, float, float]
    v0_mps: tuple[float, float, float]
    site_m: tuple[float, float, float]
    cutoff_altitude_m: float
    m0_kg: float
    dry_mass_kg: float
    isp_s: float
    thrust_min_N: float
    thrust_max_N: float
    pointing_limit_deg: float | None = None
    glide_slope_deg: float | None = None
    max_speed_mps: float | None = None
    t_bracket_s: tuple[float, float] = (10.0, 80.0)

    @property
    def rf_m(self) -> tuple[float, float, float]:
        """Cut-off point: the site raised by the cut-off height [m]."""
        x, y, z = self.site_m
        return (x, y, z + self.cutoff_altitude_m)

    def without_path_limits(self) -> DescentCase:
        """The same case with pointing, glide slope and speed limits off."""
        return replace(self, pointing_limit_deg=None, glide_slope_deg=None, max_speed_mps=None)

    def gfold(self, flight_time_s: float, steps: int = 100) -> GfoldProblem:
        """The convex peer's problem for this case at ``flight_time_s``."""
        return GfoldProblem(
            r0_m=self.r0_m,
            v0_mps=self.v0_mps,
            rf_m=self.rf_m,
            vf_mps=(0.0, 0.0, 0.0),
            m0_kg=self.m0_kg,
            isp_s=self.isp_s,
            gravity_mps2=(0.0, 0.0, -self.gravity_mps2),
            flight_time_s=flight_time_s,
            thrust_max_N=self.thrust_max_N,
            thrust_min_N=self.thrust_min_N,
            steps=steps,
            glide_slope_deg=self.glide_slope_deg,
            pointing_limit_deg=self.pointing_limit_deg,
            max_speed_mps=self.max_speed_mps,
            dry_mass_kg=self.dry_mass_kg,
            site_m=self.site_m,
        )


LUNAR = DescentCase(
    name="lunar",
    body="moon",
    gravity_mps2=G_SURFACE_MPS2,
    r0_m=(0.0, 0.0, 200.0),
    v0_mps=(5.0, -5.0, 5.0),
    site_m=(100.0, 20.0, 0.0),
    cutoff_altitude_m=2.0,
    m0_kg=523.5,
    dry_mass_kg=450.0,
    isp_s=315.0,
    thrust_min_N=212.5,
    thrust_max_N=2125.0,
    t_bracket_s=(10.0, 80.0),
)
"""Report §3.4 nominal case with ``T in [212.5, 2125] N`` (issue 13)."""

MARS = DescentCase(
    name="mars",
    body="mars",
    gravity_mps2=G_MARS_SURFACE_MPS2,
    r0_m=(450.0, -330.0, 2400.0),
    v0_mps=(-40.0, 10.0, -10.0),
    site_m=(0.0, 0.0, 0.0),
    cutoff_altitude_m=0.0,
    m0_kg=2000.0,
    dry_mass_kg=1700.0,
    isp_s=1.0 / (5e-4 * G0),
    thrust_min_N=0.2 * 24000.0,
    thrust_max_N=0.8 * 24000.0,
    pointing_limit_deg=45.0,
    glide_slope_deg=30.0,
    max_speed_mps=90.0,
    t_bracket_s=(30.0, 80.0),
)
"""Açıkmeşe, Carson & Blackmore (2013, IEEE TCST 21(6), §IV) Mars example."""
