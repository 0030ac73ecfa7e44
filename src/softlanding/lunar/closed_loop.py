r"""Closed-loop lunar landing: G-MPSP re-solved at a guidance rate on a truth model (pure JAX).

Contract (for Monte Carlo campaigns)
------------------------------------
``simulate_closed_loop(params, key=None, settings=ClosedLoopSettings()) -> Outcomes``

* ``params`` : :class:`Dispersion`, a pytree (NamedTuple) of float64 scalars/arrays, one
  landing. Every field is a *truth* value or an error; :func:`nominal_dispersion` gives the
  no-error case (the report's nominal landing, §3.4). Batch it by stacking fields
  (``jax.tree.map(lambda *a: jnp.stack(a), *list_of_params)``) and use ``jax.vmap``.
* ``key`` : a JAX PRNG key for the navigation noise (one per landing under ``vmap``), or
  ``None`` for no noise (then the noise standard deviations are ignored).
* ``settings`` : :class:`ClosedLoopSettings`, hashable and *static* (fixed per compilation:
  grid size, rates, tolerances, gravity model). Bind it with ``functools.partial`` before
  ``jax.jit``; :func:`make_closed_loop` does that and :func:`batch_closed_loop` runs a batch.
* returns :class:`Outcomes`, a pytree of scalars (batched under ``vmap``).

``jax.vmap(jax.jit(simulate_closed_loop))(params_batch, keys)`` works; so does
``jax.jit(jax.vmap(...))``.

Guidance scheme
---------------
Guidance cycles ``j = 0 .. J-1`` at ``t_j = j P`` (``P`` = ``guidance_period_s``, default 1 s,
i.e. 1 Hz) form a ``lax.scan``. At each cycle the G-MPSP problem is re-solved from the
navigated state (truth + bias + noise) to the site in force, on a shrinking horizon with a
**fixed** number ``N`` of intervals: the first interval is exactly one guidance period,
``[t_j, t_j + P]``, the other ``N - 1`` are equal and end at cut-off ``T_f``. The solve is warm
started from the previous plan, linearly re-interpolated at the new interval mid-times. The
truth model then integrates the first interval with ``truth_substeps`` RK4 steps, so the
commanded control is exactly the plan's zero-order-hold control. ``J = floor((T_f -
hold_time_s) / P)``: in the last ``hold_time_s`` seconds or so (the horizon is too short to
re-plan usefully) a final plan on a uniform ``N``-interval grid from ``t_J`` to ``T_f`` is solved
once and then held (flown open loop). If a re-solve does not converge, the previous plan is
kept (re-interpolated) and the failure counted.

Re-targeting (§3.1): from the first cycle with ``t_j >= retarget_time_s`` the guidance aims at
``retarget_site_m``. Events later than the last re-solve ``t_J`` cannot be honoured and are
ignored (``Outcomes.retargeted`` is then False). The *site in force* is the one targeted by the
last solve.

Truth model
-----------
State ``(r, v, m, m_est)``: truth position, velocity, mass and the on-board mass estimate.
The engine is commanded ``F_cmd = m_est a_cmd`` (the thrust-acceleration command converted with
the on-board mass estimate, which is propagated with the nominal Isp). The truth force is
``F = s Rot(theta) F_cmd`` (``s`` = ``thrust_scale``, ``theta`` = small misalignment rotation
vector), limited to ``max_thrust_N``; ``v' = g(r) + F / m``, ``m' = -|F| / (Isp_truth g0)``.
The engine flames out when the truth mass reaches ``dry_mass_kg`` (no propellant left): from
then on ``F = 0`` (checked at every RK4 stage, so the mass may undershoot the dry mass by at
most one substep's consumption) and the lander coasts. After cut-off the lander falls freely
to the surface plane ``z = site_z`` (closed form, see :func:`softlanding.lunar.model.free_fall`).

Status codes (:class:`LandingStatus`): ``0`` landed with every solve converged, ``1`` landed
but at least one solve did not converge (a previous plan was flown), ``2`` non-finite values,
``3`` no touchdown (surface not reached after cut-off, or cut-off below the surface), ``4``
propellant depleted (the truth mass reached ``dry_mass_kg`` before cut-off; whatever
touchdown follows is not a powered landing), ``5`` guidance infeasible (constrained guidance
only: the first solve to a site, at t = 0 or the first after the re-targeting decision,
reported ``infeasible``: no plan exists for that landing). Priority: ``2`` > ``4`` > ``5`` >
``3`` > ``1`` > ``0``.

Constrained guidance (issue 13)
-------------------------------
With ``settings.descent`` (:class:`~softlanding.lunar.descent_loop.DescentGuidance`) each
solve is the constrained G-MPSP problem of :mod:`softlanding.lunar.descent` (fuel or energy,
thrust bounds, pointing, path limits) on the same grid, warm started from the hover thrust
acceleration at the first cycle; solve statuses are then
:class:`~softlanding.gmpsp.constrained.CStatus` codes (``0`` converged as for the energy
solver). The truth engine's thrust magnitude is kept in ``[min_thrust_N, max_thrust_N]``
while propellant remains. A free flight time is chosen before flight (the horizon is static):
see :mod:`softlanding.lunar.descent_loop` and :func:`softlanding.lunar.config.
closed_loop_flight_time`. With ``descent = None`` the energy guidance runs bit for bit as
before.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.core.integrators import rk4_step
from softlanding.core.runtime import require_x64
from softlanding.gmpsp import Status
from softlanding.gmpsp.constrained import CStatus
from softlanding.lunar.descent_loop import DescentGuidance, hover_guess, make_descent_plan
from softlanding.lunar.guidance import control_weight_diag, make_guidance_solve, target_output
from softlanding.lunar.model import (
    G0_MPS2,
    LanderParams,
    free_fall,
    gravity,
    make_params,
    safe_norm,
    tilt_deg,
)


class LandingStatus(IntEnum):
    """Closed-loop outcome codes (see module docstring)."""

    LANDED = 0
    GUIDANCE_FAILURE = 1
    NONFINITE = 2
    NO_TOUCHDOWN = 3
    PROPELLANT_DEPLETED = 4
    GUIDANCE_INFEASIBLE = 5


class Dispersion(NamedTuple):
    """Truth values and errors of one closed-loop landing (all float64, SI units).

    Attributes
    ----------
    position_m : (3,) initial truth position, landing-site frame [m].
    velocity_mps : (3,) initial truth velocity [m/s].
    mass_kg : initial truth mass [kg].
    isp_s : truth specific impulse [s] (guidance assumes ``settings.isp_s``).
    thrust_scale : truth thrust / commanded thrust magnitude (1 = no error).
    misalignment_rad : (3,) rotation vector [rad] from commanded to truth thrust direction.
    nav_position_bias_m, nav_velocity_bias_mps : (3,) constant navigation biases.
    nav_position_noise_m, nav_velocity_noise_mps : per-axis 1-sigma white noise added to the
        navigated state at each guidance cycle (drawn from ``key``; ignored when key is None).
    mass_estimate_bias_kg : error of the on-board initial mass estimate [kg].
    site_m : (3,) initial landing site [m].
    retarget_time_s : time of the re-targeting decision [s] (``inf``: none).
    retarget_site_m : (3,) new landing site [m].
    """

    position_m: Any
    velocity_mps: Any
    mass_kg: Any
    isp_s: Any
    thrust_scale: Any
    misalignment_rad: Any
    nav_position_bias_m: Any
    nav_velocity_bias_mps: Any
    nav_position_noise_m: Any
    nav_velocity_noise_mps: Any
    mass_estimate_bias_kg: Any
    site_m: Any
    retarget_time_s: Any
    retarget_site_m: Any


def nominal_dispersion(**overrides: Any) -> Dispersion:
    """The report's nominal landing (§3.4) without any error; keyword overrides allowed."""
    base = {
        "position_m": [0.0, 0.0, 200.0],
        "velocity_mps": [5.0, -5.0, 5.0],
        "mass_kg": 523.5,
        "isp_s": 315.0,
        "thrust_scale": 1.0,
        "misalignment_rad": [0.0, 0.0, 0.0],
        "nav_position_bias_m": [0.0, 0.0, 0.0],
        "nav_velocity_bias_mps": [0.0, 0.0, 0.0],
        "nav_position_noise_m": 0.0,
        "nav_velocity_noise_mps": 0.0,
        "mass_estimate_bias_kg": 0.0,
        "site_m": [100.0, 20.0, 0.0],
        "retarget_time_s": math.inf,
        "retarget_site_m": [100.0, 20.0, 0.0],
    }
    unknown = set(overrides) - set(base)
    if unknown:
        raise TypeError(f"unknown Dispersion fields: {sorted(unknown)}")
    base.update(overrides)
    if "retarget_site_m" not in overrides and "site_m" in overrides:
        base["retarget_site_m"] = base["site_m"]
    return Dispersion(**{k: jnp.asarray(v, dtype=jnp.float64) for k, v in base.items()})


@dataclass(frozen=True)
class ClosedLoopSettings:
    """Static settings of the closed loop (hashable; one compilation per distinct value).

    Attributes
    ----------
    flight_time_s : powered flight time to cut-off ``T_f`` [s].
    steps : guidance intervals ``N`` per solve (fixed).
    guidance_period_s : re-solve period ``P`` [s] (1 Hz default).
    hold_time_s : no re-solve once ``T_f - t`` would drop below this [s].
    truth_substeps : RK4 truth steps per guidance period.
    hold_substeps : RK4 truth steps per plan interval while holding the last plan.
    cutoff_altitude_m : engine cut-off height above the site [m].
    isp_s : specific impulse assumed by the on-board mass estimate [s].
    gravity : ``"central"`` or ``"uniform"`` (guidance and truth).
    vertical_touchdown, vertical_weight, vertical_time_s : weight law of
        :func:`softlanding.lunar.guidance.control_weight`.
    max_iterations : G-MPSP iterations per solve.
    position_tol_m, velocity_tol_mps : G-MPSP terminal tolerances.
    max_thrust_N : truth thrust limit [N] (``inf``: none).
    dry_mass_kg : truth mass [kg] at which the engine flames out (0: never).
    min_thrust_N : lowest truth thrust of the lit engine [N] (0: none); the truth thrust
        magnitude is raised to it while propellant remains.
    descent : the constrained guidance (:class:`~softlanding.lunar.descent_loop.
        DescentGuidance`) flown instead of the report's energy guidance; ``None``: energy.
        With it the vertical-touchdown weight keys and ``max_iterations`` are unused (the
        solver's own ``COptions`` apply).
    """

    flight_time_s: float = 54.0
    steps: int = 40
    guidance_period_s: float = 1.0
    hold_time_s: float = 4.0
    truth_substeps: int = 10
    hold_substeps: int = 4
    cutoff_altitude_m: float = 2.0
    isp_s: float = 315.0
    gravity: str = "central"
    vertical_touchdown: bool = True
    vertical_weight: float = 1000.0
    vertical_time_s: float = 2.0
    max_iterations: int = 10
    position_tol_m: float = 1e-6
    velocity_tol_mps: float = 1e-6
    max_thrust_N: float = math.inf
    dry_mass_kg: float = 0.0
    min_thrust_N: float = 0.0
    descent: DescentGuidance | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_thrust_N < self.max_thrust_N:
            raise ValueError("need 0 <= min_thrust_N < max_thrust_N")
        if not self.flight_time_s > 0:
            raise ValueError("flight_time_s must be > 0")
        if int(self.steps) < 2:
            raise ValueError("steps must be >= 2")
        if not self.guidance_period_s > 0:
            raise ValueError("guidance_period_s must be > 0")
        if not 0 <= self.hold_time_s < self.flight_time_s:
            raise ValueError("hold_time_s must be in [0, flight_time_s)")
        if self.n_cycles * self.guidance_period_s >= self.flight_time_s:
            raise ValueError("hold_time_s too small: the final plan would have no horizon")

    @property
    def n_cycles(self) -> int:
        """Number ``J`` of re-solve-and-fly-one-period cycles before the held final plan."""
        J = math.floor((self.flight_time_s - self.hold_time_s) / self.guidance_period_s + 1e-9)
        if J * self.guidance_period_s >= self.flight_time_s - 1e-9:
            J -= 1
        return max(J, 0)


class Outcomes(NamedTuple):
    """Scalar results of one closed-loop landing (batched under ``vmap``).

    Attributes
    ----------
    status : int32 :class:`LandingStatus`.
    all_converged : every G-MPSP solve converged.
    first_converged : the first (t = 0) solve converged.
    n_failed_solves : number of solves that did not converge.
    n_infeasible_solves : number of solves that reported ``infeasible`` (constrained guidance
        only; 0 for the energy guidance).
    iterations_total : G-MPSP iterations summed over all solves.
    retargeted : the re-targeting event was honoured.
    site_m : (3,) the site in force (targeted by the last solve) [m].
    cutoff_time_s, touchdown_time_s : [s] (touchdown quantities are NaN when the lander did not
        reach the surface after cut-off: status ``NO_TOUCHDOWN`` or a cut-off below it).
    cutoff_position_error_m, cutoff_velocity_error_mps : truth cut-off state vs target
        (Euclidean norms) [m], [m/s].
    cutoff_tilt_deg : thrust tilt from the vertical during the last interval [deg].
    touchdown_position_error_m : horizontal distance touchdown - site [m].
    touchdown_vertical_speed_mps, touchdown_horizontal_speed_mps : [m/s].
    fuel_used_kg, final_mass_kg : truth propellant used and mass at cut-off [kg].
    peak_thrust_N : largest truth thrust sampled by the integrator [N].
    """

    status: Any
    all_converged: Any
    first_converged: Any
    n_failed_solves: Any
    iterations_total: Any
    retargeted: Any
    site_m: Any
    cutoff_time_s: Any
    touchdown_time_s: Any
    cutoff_position_error_m: Any
    cutoff_velocity_error_mps: Any
    cutoff_tilt_deg: Any
    touchdown_position_error_m: Any
    touchdown_vertical_speed_mps: Any
    touchdown_horizontal_speed_mps: Any
    fuel_used_kg: Any
    final_mass_kg: Any
    peak_thrust_N: Any
    n_infeasible_solves: Any


class Trace(NamedTuple):
    """Truth time history of a closed-loop landing (powered phase).

    Attributes
    ----------
    t : (K,) [s]; x : (K, 8) truth ``(r, v, m, m_est)``; thrust : (K, 3) truth thrust force
    [N] applied from ``t[i]`` on (last row repeats); solve_t : (J + 1,) re-solve times [s];
    solve_status : (J + 1,) G-MPSP status of each solve; solve_iterations : (J + 1,);
    site : (J + 1, 3) site targeted at each solve [m].
    """

    t: Any
    x: Any
    thrust: Any
    solve_t: Any
    solve_status: Any
    solve_iterations: Any
    site: Any


def _rotation(theta: jax.Array) -> jax.Array:
    """Rotation matrix of rotation vector ``theta`` (Rodrigues, safe at 0)."""
    ang = safe_norm(theta)
    K = jnp.array(
        [[0.0, -theta[2], theta[1]], [theta[2], 0.0, -theta[0]], [-theta[1], theta[0], 0.0]]
    )
    small = ang < 1e-8
    a_safe = jnp.where(small, 1.0, ang)
    s = jnp.where(small, 1.0 - ang**2 / 6.0, jnp.sin(a_safe) / a_safe)
    c = jnp.where(small, 0.5 - ang**2 / 24.0, (1.0 - jnp.cos(a_safe)) / a_safe**2)
    return jnp.eye(3) + s * K + c * (K @ K)


class _Truth(NamedTuple):
    lp: LanderParams
    isp_nom: Any
    scale: Any
    rot: Any
    tmax: Any
    m_dry: Any
    tmin: Any = None  # None: no lower limit (static)


def _truth_force(z: jax.Array, a_cmd: jax.Array, tp: _Truth) -> tuple[jax.Array, jax.Array]:
    F_cmd = z[7] * a_cmd
    F = tp.scale * (tp.rot @ F_cmd)
    nF = safe_norm(F)
    F = F * jnp.minimum(1.0, tp.tmax / jnp.where(nF > 0, nF, 1.0))
    if tp.tmin is not None:  # a lit engine cannot throttle below T_min
        F = F * jnp.maximum(1.0, tp.tmin / jnp.where(nF > 0, nF, tp.tmin))
    F = jnp.where(z[6] > tp.m_dry, F, 0.0)  # flame-out: no propellant left
    return F, F_cmd


def _truth_dynamics(t: Any, z: jax.Array, a_cmd: jax.Array, tp: _Truth) -> jax.Array:
    del t
    F, F_cmd = _truth_force(z, a_cmd, tp)
    vdot = gravity(z[0:3], tp.lp) + F / z[6]
    mdot = -safe_norm(F) / (tp.lp.isp_s * G0_MPS2)
    mest_dot = -safe_norm(F_cmd) / (tp.isp_nom * G0_MPS2)
    return jnp.concatenate([z[3:6], vdot, mdot[None], mest_dot[None]])


def _fly(z0, t0, dt, a_cmd, tp, substeps):
    """Integrate the truth over ``[t0, t0 + dt]`` with constant command; returns the states
    and forces at the substep starts and the end state."""
    h = dt / substeps

    def sub(c, _):
        z, t = c
        F, _ = _truth_force(z, a_cmd, tp)
        return (rk4_step(_truth_dynamics, t, z, a_cmd, tp, h), t + h), (t, z, F)

    (z1, _), (ts, zs, Fs) = jax.lax.scan(sub, (z0, t0), None, length=substeps)
    return z1, ts, zs, Fs


def _trace_times(s: ClosedLoopSettings, J: int) -> np.ndarray:
    """Times [s] of the trace samples, each computed from its integer sample index (one
    rounding, so that ``0.3`` prints as ``0.3``, not ``0.30000000000000004`` as an accumulated
    ``t + h`` does): ``k / (substeps / P)`` over the re-solve cycles, then
    ``t_J + m (T_f - t_J) / (N hs)`` over the held final plan (its grid is uniform,
    :func:`_simulate`'s ``grid``), then ``T_f``. The dynamics do not depend on time, so these
    label the same states as the integrator's own clock."""
    P, Tf, N = float(s.guidance_period_s), float(s.flight_time_s), int(s.steps)
    sub, hs = int(s.truth_substeps), int(s.hold_substeps)
    per_s = sub / P
    if abs(per_s - round(per_s)) <= 1e-9 * per_s:
        per_s = float(round(per_s))
    cycles = np.arange(J * sub, dtype=np.float64) / per_s
    tJ = J * P
    m = np.arange(N * hs, dtype=np.float64)
    hold = (tJ * (N * hs) + m * (Tf - tJ)) / (N * hs)
    return np.concatenate([cycles, hold, [Tf]])


def _interp_plan(t_old: jax.Array, u_old: jax.Array, t_new: jax.Array) -> jax.Array:
    """Re-interpolate a ZOH plan at the mid-times of a new grid (linear in the mid-times,
    constant extrapolation)."""
    mo = 0.5 * (t_old[1:] + t_old[:-1])
    mn = 0.5 * (t_new[1:] + t_new[:-1])
    return jax.vmap(lambda col: jnp.interp(mn, mo, col), in_axes=1, out_axes=1)(u_old)


def navigated_state(params: Dispersion, key: Any, z: jax.Array, j: Any) -> jax.Array:
    """The guidance's state ``(r [m], v [m/s], m_est [kg])`` at cycle ``j`` (a float64 cycle
    number, as the loop counts them) from the truth ``z`` (8,): truth plus the navigation
    biases, plus the cycle's white noise drawn from ``fold_in(key, j)`` when ``key`` is given,
    and the on-board mass estimate."""
    r = z[0:3] + params.nav_position_bias_m
    v = z[3:6] + params.nav_velocity_bias_mps
    if key is not None:
        k = jax.random.fold_in(key, j)
        n = jax.random.normal(k, (6,), dtype=jnp.float64)
        r = r + params.nav_position_noise_m * n[0:3]
        v = v + params.nav_velocity_noise_mps * n[3:6]
    return jnp.concatenate([r, v, z[7:8]])


def decision_cycle(settings: ClosedLoopSettings, time_s: Any) -> tuple[Any, Any]:
    """The guidance cycle that first honours a decision at ``time_s`` [s] (the first re-solve
    with ``t_j >= time_s``, ``j = 0 .. J``, ``J`` the final held plan) and whether there is one
    (traceable in ``time_s``). Returns ``(j as float64, valid)``."""
    J = settings.n_cycles
    js = jnp.arange(J + 1, dtype=jnp.float64)
    t = jnp.concatenate([js[:J] * float(settings.guidance_period_s),
                         jnp.array([J * float(settings.guidance_period_s)])])  # fmt: skip
    hit = t >= time_s
    return jnp.argmax(hit).astype(jnp.float64), jnp.any(hit)


def decision_state(
    params: Dispersion, key: Any, settings: ClosedLoopSettings, trace: Trace, j: Any
) -> tuple[jax.Array, jax.Array]:
    """Navigated state (7,) and time [s] at guidance cycle ``j`` (float64, from
    :func:`decision_cycle`) of a traced flight (:func:`simulate_closed_loop_trace`): the
    truth at the start of that cycle, through :func:`navigated_state`. Traceable."""
    sub = int(settings.truth_substeps)
    z = jnp.asarray(trace.x)[(j * sub).astype(jnp.int32)]
    J = settings.n_cycles
    P = float(settings.guidance_period_s)
    t = jnp.where(j >= J, J * P, j * P)
    return navigated_state(params, key, z, j), t


def _simulate(params: Dispersion, key: Any, settings: ClosedLoopSettings):
    require_x64("softlanding.lunar.closed_loop")
    s = settings
    N = int(s.steps)
    P = float(s.guidance_period_s)
    Tf = float(s.flight_time_s)
    J = s.n_cycles
    lp_nom = make_params(s.isp_s, s.gravity)
    if s.descent is None:
        solve = make_guidance_solve(int(s.max_iterations))
    else:
        dplan = make_descent_plan(s.descent, lp_nom, float(s.dry_mass_kg), Tf)
    lp_true = lp_nom._replace(isp_s=jnp.asarray(params.isp_s, dtype=jnp.float64))
    tp = _Truth(
        lp=lp_true,
        isp_nom=jnp.float64(s.isp_s),
        scale=jnp.asarray(params.thrust_scale, dtype=jnp.float64),
        rot=_rotation(jnp.asarray(params.misalignment_rad, dtype=jnp.float64)),
        tmax=jnp.float64(s.max_thrust_N),
        m_dry=jnp.float64(s.dry_mass_kg),
        tmin=jnp.float64(s.min_thrust_N) if s.min_thrust_N > 0 else None,
    )
    tol = jnp.array([s.position_tol_m] * 3 + [s.velocity_tol_mps] * 3)
    site0 = jnp.asarray(params.site_m, dtype=jnp.float64)
    site1 = jnp.asarray(params.retarget_site_m, dtype=jnp.float64)
    t_rt = jnp.asarray(params.retarget_time_s, dtype=jnp.float64)
    m0 = jnp.asarray(params.mass_kg, dtype=jnp.float64)
    z0 = jnp.concatenate(
        [
            jnp.asarray(params.position_m, dtype=jnp.float64),
            jnp.asarray(params.velocity_mps, dtype=jnp.float64),
            m0[None],
            (m0 + params.mass_estimate_bias_kg)[None],
        ]
    )

    def navigate(z, j):
        return navigated_state(params, key, z, j)

    def grid(t0, first):
        rest = jnp.linspace(0.0, 1.0, N) * (Tf - t0 - first)
        return jnp.concatenate([t0[None], t0 + first + rest])

    def plan(z, j, t0, first, t_prev, u_prev):
        tg = grid(t0, first)
        site = jnp.where(t0 >= t_rt, site1, site0)
        u_ws = _interp_plan(t_prev, u_prev, tg)
        if s.descent is not None:
            y_t = target_output(site, s.cutoff_altitude_m)
            u_new, st, it = dplan(tg, navigate(z, j), u_ws, site, y_t, tol)
            u = jnp.where(st == CStatus.CONVERGED, u_new, u_ws)
            return tg, u, st, it, site
        R = control_weight_diag(tg, Tf, s.vertical_touchdown, s.vertical_weight, s.vertical_time_s)
        res = solve(
            tg, navigate(z, j), u_ws, target_output(site, s.cutoff_altitude_m), R, lp_nom, tol
        )
        ok = res.status == Status.CONVERGED
        u = jnp.where(ok, res.u, u_ws)
        return tg, u, res.status, res.iterations, site

    # initial guess: near-zero thrust (energy) or hover (constrained), uniform grid
    t_init = jnp.linspace(0.0, Tf, N + 1)
    if s.descent is None:
        u_init = jnp.tile(jnp.array([0.0, 0.0, 1e-6]), (N, 1))
    else:
        u_init = hover_guess(lp_nom, N)

    def cycle(carry, j):
        z, t_prev, u_prev = carry
        t0 = j * P
        tg, u, st, it, site = plan(z, j, t0, jnp.float64(P), t_prev, u_prev)
        z1, ts, zs, Fs = _fly(z, t0, P, u[0], tp, int(s.truth_substeps))
        return (z1, tg, u), (ts, zs, Fs, t0, st, it, site)

    js = jnp.arange(J, dtype=jnp.float64)
    (zJ, t_prev, u_prev), (ts, zs, Fs, solve_t, sts, its, sites) = jax.lax.scan(
        cycle, (z0, t_init, u_init), js
    )
    # final plan, held to cut-off
    tJ = jnp.float64(J * P)
    tg, u, stF, itF, siteF = plan(zJ, jnp.float64(J), tJ, (Tf - tJ) / N, t_prev, u_prev)

    def hold(z, inp):
        tk, dtk, uk = inp
        z1, tsk, zsk, Fsk = _fly(z, tk, dtk, uk, tp, int(s.hold_substeps))
        return z1, (tsk, zsk, Fsk)

    zF, (tsh, zsh, Fsh) = jax.lax.scan(hold, zJ, (tg[:-1], jnp.diff(tg), u))

    del ts, tsh  # accumulated t + h: the trace times are computed as k / rate instead
    t_all = jnp.asarray(_trace_times(s, J))
    x_all = jnp.concatenate([zs.reshape(-1, 8), zsh.reshape(-1, 8), zF[None]])
    F_all = jnp.concatenate([Fs.reshape(-1, 3), Fsh.reshape(-1, 3), Fsh[-1, -1][None]])
    statuses = jnp.concatenate([sts, stF[None]])
    iters = jnp.concatenate([its, itF[None]])
    trace = Trace(
        t=t_all,
        x=x_all,
        thrust=F_all,
        solve_t=jnp.concatenate([solve_t, tJ[None]]),
        solve_status=statuses,
        solve_iterations=iters,
        site=jnp.concatenate([sites, siteF[None]]),
    )

    target = target_output(siteF, s.cutoff_altitude_m)
    t_fall, r_td, v_td = free_fall(zF[0:3], zF[3:6], siteF[2], lp_true)
    n_failed = jnp.sum(statuses != Status.CONVERGED)
    finite = jnp.all(jnp.isfinite(x_all)) & jnp.all(jnp.isfinite(F_all))
    touched = jnp.isfinite(t_fall) & (zF[2] >= siteF[2])
    depleted = jnp.min(x_all[:, 6]) <= s.dry_mass_kg
    landed = jnp.where(n_failed > 0, LandingStatus.GUIDANCE_FAILURE, LandingStatus.LANDED)
    if s.descent is None:
        n_infeasible = jnp.int32(0)
    else:
        infeasible = statuses == CStatus.INFEASIBLE
        n_infeasible = jnp.sum(infeasible)
        # the first solve to each site: t = 0, and the first one after the re-targeting time
        solve_ts = jnp.concatenate([solve_t, tJ[None]])
        prev_ts = jnp.concatenate([jnp.full(1, -jnp.inf), solve_ts[:-1]])
        first_to_site = (solve_ts == 0.0) | ((solve_ts >= t_rt) & (prev_ts < t_rt))
        no_plan = jnp.any(infeasible & first_to_site)
    after_depletion = jnp.where(~touched, LandingStatus.NO_TOUCHDOWN, landed)
    if s.descent is not None:  # an infeasible guidance is the cause of what follows
        after_depletion = jnp.where(no_plan, LandingStatus.GUIDANCE_INFEASIBLE, after_depletion)
    status = jnp.where(
        ~finite,
        LandingStatus.NONFINITE,
        jnp.where(depleted, LandingStatus.PROPELLANT_DEPLETED, after_depletion),
    ).astype(jnp.int32)

    def nan_unless(v):  # a touchdown quantity means nothing without a touchdown
        return jnp.where(touched, v, jnp.nan)

    out = Outcomes(
        status=status,
        all_converged=n_failed == 0,
        first_converged=statuses[0] == Status.CONVERGED,
        n_failed_solves=n_failed.astype(jnp.int32),
        iterations_total=jnp.sum(iters).astype(jnp.int32),
        retargeted=t_rt <= tJ,
        site_m=siteF,
        cutoff_time_s=jnp.float64(Tf),
        touchdown_time_s=jnp.where(touched, Tf + t_fall, jnp.nan),
        cutoff_position_error_m=jnp.linalg.norm(zF[0:3] - target[0:3]),
        cutoff_velocity_error_mps=jnp.linalg.norm(zF[3:6] - target[3:6]),
        cutoff_tilt_deg=tilt_deg(Fsh[-1, -1]),
        touchdown_position_error_m=nan_unless(jnp.linalg.norm(r_td[0:2] - siteF[0:2])),
        touchdown_vertical_speed_mps=nan_unless(-v_td[2]),
        touchdown_horizontal_speed_mps=nan_unless(jnp.linalg.norm(v_td[0:2])),
        fuel_used_kg=m0 - zF[6],
        final_mass_kg=zF[6],
        peak_thrust_N=jnp.max(jnp.linalg.norm(F_all, axis=1)),
        n_infeasible_solves=jnp.asarray(n_infeasible).astype(jnp.int32),
    )
    return out, trace


def simulate_closed_loop(
    params: Dispersion, key: Any = None, settings: ClosedLoopSettings = ClosedLoopSettings()
) -> Outcomes:
    """One closed-loop landing (pure, jit/vmap-able; see the module docstring contract)."""
    return _simulate(params, key, settings)[0]


def simulate_closed_loop_trace(
    params: Dispersion, key: Any = None, settings: ClosedLoopSettings = ClosedLoopSettings()
) -> tuple[Outcomes, Trace]:
    """As :func:`simulate_closed_loop`, also returning the truth time history."""
    return _simulate(params, key, settings)


@functools.lru_cache(maxsize=16)
def make_closed_loop(
    settings: ClosedLoopSettings = ClosedLoopSettings(), trace: bool = False
) -> Callable[..., Any]:
    """Jitted ``f(params, key)`` for fixed ``settings`` (``key`` may be None)."""
    fn = simulate_closed_loop_trace if trace else simulate_closed_loop
    return jax.jit(functools.partial(fn, settings=settings))


@functools.lru_cache(maxsize=16)
def _batched(settings: ClosedLoopSettings, with_key: bool) -> Callable[..., Any]:
    f = functools.partial(simulate_closed_loop, settings=settings)
    if with_key:
        return jax.jit(jax.vmap(f))
    return jax.jit(jax.vmap(lambda p: f(p, None)))


def batch_closed_loop(
    params: Dispersion, keys: Any = None, settings: ClosedLoopSettings = ClosedLoopSettings()
) -> Outcomes:
    """Run a batch of landings; every ``params`` field carries a leading batch axis and
    ``keys`` (optional) has one key per landing."""
    if keys is None:
        return _batched(settings, False)(params)
    return _batched(settings, True)(params, keys)


def stack_dispersions(items: list[Dispersion]) -> Dispersion:
    """Stack single-landing :class:`Dispersion` values along a new leading batch axis."""
    return jax.tree.map(lambda *a: jnp.stack(a), *items)


def outcomes_to_numpy(out: Outcomes) -> dict[str, np.ndarray]:
    """Outcomes as a dict of NumPy arrays (e.g. for a DataFrame)."""
    return {k: np.asarray(v) for k, v in out._asdict().items()}
