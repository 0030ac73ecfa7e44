r"""Constrained guidance in the closed loop (issue 13): fuel or energy, thrust bounds, limits.

:class:`DescentGuidance` is the optional, static ``descent`` field of
:class:`softlanding.lunar.closed_loop.ClosedLoopSettings`. When it is set, every guidance cycle
of the closed loop re-solves the constrained problem of :mod:`softlanding.lunar.descent`
(:func:`~softlanding.gmpsp.constrained.make_constrained_solve` on
:func:`~softlanding.lunar.descent.descent_problem`) instead of the report's energy problem, on
the same shrinking-horizon grid (fixed ``N``, first interval one guidance period), from the
navigated state ``(r, v, m_est)`` to the site in force, warm started from the re-interpolated
previous plan (first solve: the hover thrust acceleration ``(0, 0, g)`` on every interval),
with ``weight = 1`` on every interval and the nominal :class:`~softlanding.lunar.model.
LanderParams` (``make_params(isp_s, gravity)``) of the settings. When it is ``None`` the energy
guidance runs unchanged.

Interpretations (also in ``docs/assumptions.md``, "Constrained closed loop")
---------------------------------------------------------------------------
* **Planning bounds.** ``thrust_min_N`` and ``thrust_max_N`` here are the bounds the guidance
  *plans* with. The configuration (:func:`softlanding.lunar.config.closed_loop_settings`) sets
  them to ``[T_min, (1 - guidance.thrust_margin) T_max]``: a fuel-optimal plan rides its upper
  bound (max-min-max), so a closed loop that plans at the engine's limit has no authority left
  for a thrust shortfall; the margin keeps some. The truth engine keeps the vehicle's real
  range ``[T_min, T_max]`` (``ClosedLoopSettings.min_thrust_N``, ``max_thrust_N``).
* **Infeasible solve.** A solve counts as *infeasible* (its trace status is
  :attr:`~softlanding.gmpsp.constrained.CStatus.INFEASIBLE`) when the solver says so, or when it
  converged to a plan that :func:`~softlanding.lunar.descent.solve_descent` would report
  infeasible: a path constraint broken by more than ``PATH_RTOL`` (0.5 %) of its scale (the
  height of the navigated state above the site, at least 1 m; ``max_speed_mps``), or a plan
  that ends below ``dry_mass_kg`` (more propellant than the on-board estimate carries). Like any
  solve that is not a solution, it keeps the previous plan (re-interpolated).
* **Free flight time.** The closed loop's horizon is static; a free ``t_f`` is chosen before
  flight by :func:`chosen_flight_time` (see there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp

from softlanding.gmpsp.constrained import COptions, CStatus, make_constrained_solve
from softlanding.lunar.descent import DEFAULT_OPTIONS, PATH_RTOL, DescentParams, descent_problem


@dataclass(frozen=True)
class DescentGuidance:
    """Static settings of the constrained guidance of a closed loop (hashable).

    Attributes
    ----------
    objective : ``"fuel"`` or ``"energy"``.
    thrust_min_N, thrust_max_N : the engine's thrust range [N].
    thrust_margin : fraction of ``thrust_max_N`` held in reserve at the start, released in
        proportion to the time to go (module docstring).
    pointing_limit_deg : thrust cone half angle about ``+z`` [deg] (None: off).
    glide_slope_deg : glide-slope angle above the site's horizontal plane [deg] (None: off).
    max_speed_mps : speed limit [m/s] (None: off).
    options : :class:`~softlanding.gmpsp.constrained.COptions` of every solve.
    """

    objective: str = "fuel"
    thrust_min_N: float = 0.0
    thrust_max_N: float = 2000.0
    thrust_margin: float = 0.0
    pointing_limit_deg: float | None = None
    glide_slope_deg: float | None = None
    max_speed_mps: float | None = None
    options: COptions = DEFAULT_OPTIONS

    def __post_init__(self) -> None:
        if self.objective not in ("fuel", "energy"):
            raise ValueError(f"objective must be 'fuel' or 'energy' (got {self.objective!r})")
        if not 0.0 <= self.thrust_min_N < self.thrust_max_N < math.inf:
            raise ValueError("need 0 <= thrust_min_N < thrust_max_N < inf")
        if not 0.0 <= self.thrust_margin < 1.0 - self.thrust_min_N / self.thrust_max_N:
            raise ValueError("need 0 <= thrust_margin < 1 - thrust_min_N / thrust_max_N")
        if self.pointing_limit_deg is not None and not 0.0 < self.pointing_limit_deg <= 180.0:
            raise ValueError("pointing_limit_deg must be in (0, 180]")
        if self.glide_slope_deg is not None and not 0.0 <= self.glide_slope_deg < 90.0:
            raise ValueError("glide_slope_deg must be in [0, 90)")
        if self.max_speed_mps is not None and not self.max_speed_mps > 0.0:
            raise ValueError("max_speed_mps must be > 0")

    def planning_max_thrust_N(self, time_to_go_s: Any, flight_time_s: float) -> Any:
        """Upper thrust bound [N] of a plan made ``time_to_go_s`` before cut-off of a
        ``flight_time_s`` flight: ``T_max (1 - margin t_go / t_f)``."""
        return self.thrust_max_N * (1.0 - self.thrust_margin * time_to_go_s / flight_time_s)

    @property
    def cos_pointing(self) -> float:
        """Cosine of the cone half angle (``-1``: no cone)."""
        if self.pointing_limit_deg is None:
            return -1.0
        return math.cos(math.radians(self.pointing_limit_deg))


def make_descent_plan(d: DescentGuidance, lander: Any, dry_mass_kg: float, flight_time_s: float):
    """Pure ``plan(t, x_nav, u_guess, site, y_target, tol) -> (u, status, iterations)`` of the
    constrained guidance for a flight to cut-off at ``flight_time_s`` [s]: ``t`` (N + 1,) grid
    [s] ending there, ``x_nav`` (7,) navigated ``(r, v, m_est)``,
    ``u_guess`` (N, 3) [m/s^2], ``site`` (3,) [m]; ``status`` a ``CStatus`` code with the
    closed loop's infeasibility rules (module docstring); ``u`` is the plan (not replaced by the
    guess: the caller decides what to fly)."""
    solve = make_constrained_solve(descent_problem(d.objective), d.options)
    tan_g = 0.0 if d.glide_slope_deg is None else math.tan(math.radians(d.glide_slope_deg))
    vmax = math.inf if d.max_speed_mps is None else float(d.max_speed_mps)

    def attempt(t, x_nav, u_guess, site, y_target, tol, tmax):
        dp = DescentParams(
            lander=lander,
            thrust_min_N=jnp.float64(d.thrust_min_N),
            thrust_max_N=tmax,
            site_m=site,
            tan_glide=jnp.float64(tan_g),
            max_speed_mps=jnp.float64(vmax),
        )
        N = u_guess.shape[0]
        res = solve(t, x_nav, u_guess, y_target, jnp.ones(N), dp, tol, jnp.float64(d.cos_pointing))
        scale_h = jnp.maximum(x_nav[2] - site[2], 1.0)
        path = res.path_violation
        bad = path[0] > PATH_RTOL * scale_h
        if d.glide_slope_deg is not None:
            bad = bad | (path[1] > PATH_RTOL * scale_h)
        if d.max_speed_mps is not None:
            bad = bad | (path[2] > PATH_RTOL * vmax)
        if dry_mass_kg > 0:
            bad = bad | (res.x[-1, 6] < dry_mass_kg)
        conv = res.status == CStatus.CONVERGED
        status = jnp.where(conv & bad, CStatus.INFEASIBLE, res.status).astype(jnp.int32)
        return res.u, status, res.iterations

    def plan(t, x_nav, u_guess, site, y_target, tol):
        tmax = d.planning_max_thrust_N(flight_time_s - t[0], flight_time_s)
        return attempt(t, x_nav, u_guess, site, y_target, tol, tmax)

    return plan


def hover_guess(lander: Any, steps: int) -> jax.Array:
    """First warm start: the hover thrust acceleration ``(0, 0, g)`` [m/s^2] on every interval
    (``g`` the uniform-model surface gravity of ``lander``)."""
    g = jnp.asarray(lander.surface_gravity_mps2, dtype=jnp.float64)
    return jnp.tile(jnp.stack([jnp.float64(0.0), jnp.float64(0.0), g]), (int(steps), 1))


def chosen_flight_time(flight_time_s: float) -> float:
    """The closed loop's flight time [s] for a free-``t_f`` optimum ``flight_time_s``: rounded
    to the nearest 0.01 s (the trace and its labels stay short decimals; fuel is flat at the
    optimum, so the rounding costs nothing measurable)."""
    return round(float(flight_time_s), 2)
