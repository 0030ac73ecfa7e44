r"""Constrained powered-descent guidance for the lander (issue 13), on constrained G-MPSP.

The lander's guidance problem of :mod:`softlanding.lunar.guidance` (state ``(r, v, m)``,
control = thrust acceleration ``a``, terminal output ``(r, v)`` at cut-off) handed to
:mod:`softlanding.gmpsp.constrained` with

* thrust bounds ``T_min <= m |a| <= T_max``, i.e. ``|a| in [T_min / m, T_max / m]`` with the
  mass of the rollout at the start of each interval (``T_min > 0``: the engine cannot be
  throttled off);
* a pointing cone: thrust within ``pointing_limit_deg`` of the local vertical ``+z``;
* path constraints at every node, enforced by the solver at the interior nodes (working set of
  linearised rows, see "Path constraints" in :mod:`softlanding.gmpsp.constrained`) to
  ``position_tol_m`` / ``velocity_tol_mps``: altitude above the site ``z - z_site >= 0``,
  glide slope ``z - z_site >= tan(gamma) |r_h - site_h|`` [m below the cone; the apex is the
  site, not the cut-off point above it], speed ``|v| <= V_max``. As a last guard, a converged
  plan that still breaks one by more than 0.5 % of its scale is reported ``infeasible``;
* the propellant: the plan may not burn more than ``m_0 - m_dry``. For the fuel objective
  this is exact: the fuel-optimal plan uses the least propellant of any plan, so if it needs
  more than is carried no plan exists (``infeasible``). For the energy objective it is a check.

Objective ``"fuel"`` minimises ``sum |a_k| dt_k``: with ``m' = -m |a| / (Isp g0)``, ``ln m_N =
ln m_0 - sum |a_k| dt_k / (Isp g0)`` exactly for the zero-order-hold control, so this maximises
the landed mass (``int |T| dt = Isp g0 (m_0 - m_N)``). ``"energy"`` is the report's eq. (3.9)
with ``R = I`` (the vertical-touchdown weight law is not used with constraints).

Infeasible inputs give the status ``"infeasible"`` and a one-line ``message`` naming the binding
quantity, found by relaxing one limit at a time and re-solving: glide slope off, speed limit
off, minimum thrust 0, pointing cone off, maximum thrust x100 (in that order; the first
relaxation that makes the problem feasible is named).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.core.errors import InputError
from softlanding.gmpsp import Problem
from softlanding.gmpsp.constrained import (
    ConstrainedProblem,
    COptions,
    CStatus,
    jitted_constrained,
    jitted_free_time,
)
from softlanding.lunar.model import G0_MPS2, LanderParams, dynamics, safe_norm

#: Default solver settings.
DEFAULT_OPTIONS = COptions()
#: Relative tolerance of a path constraint (0.5 % of its scale, issue 13's verification).
PATH_RTOL = 5e-3


class DescentParams(NamedTuple):
    """Runtime parameters of the constrained lander problem (a pytree of float64)."""

    lander: LanderParams
    thrust_min_N: Any
    thrust_max_N: Any
    site_m: Any
    tan_glide: Any
    max_speed_mps: Any


def _dynamics(t: Any, x: jax.Array, u: jax.Array, p: DescentParams) -> jax.Array:
    return dynamics(t, x, u, p.lander)


def _output(x: jax.Array, p: DescentParams) -> jax.Array:
    del p
    return x[:6]


def _bounds(t: Any, x: jax.Array, p: DescentParams) -> tuple[jax.Array, jax.Array]:
    del t
    return p.thrust_min_N / x[6], p.thrust_max_N / x[6]


def _path(t: Any, x: jax.Array, p: DescentParams) -> jax.Array:
    del t
    rel = x[:3] - p.site_m
    h = rel[2]
    return jnp.stack([h, h - p.tan_glide * safe_norm(rel[:2]), p.max_speed_mps - safe_norm(x[3:6])])


PATH_NAMES = ("altitude_m", "glide_slope_m", "speed_mps")


@functools.lru_cache(maxsize=4)
def descent_problem(objective: str) -> ConstrainedProblem:
    """The lander's constrained problem for ``objective`` (cached, one per objective)."""
    return ConstrainedProblem(
        # batch-last: the model broadcasts over trailing axes, so the Jacobian pass runs on the
        # whole trajectory at once (softlanding.gmpsp.solver, docs/performance.md item 5)
        problem=Problem(dynamics=_dynamics, output=_output, substeps=1, batch_last=True),
        control_bounds=_bounds,
        pointing_axis=(0.0, 0.0, 1.0),
        path_constraints=_path,
        objective=objective,
    )


@dataclass(frozen=True)
class DescentSolution:
    """Outcome of :func:`solve_descent` (NumPy arrays, SI units).

    ``converged`` is True only for a solution (status ``"converged"``); otherwise the arrays
    are the last iterate, for diagnosis, and ``message`` says why (for ``"infeasible"``, the
    binding quantity). ``constraint_violation`` maps each active constraint to its largest
    violation over the nodes (N, degrees, m, m/s, kg; 0 when satisfied). ``iterations`` are
    the outer (linearisation) updates and ``dual_iterations`` the Newton steps of the dual
    summed over them, of the chosen solve when the flight time is free.
    """

    status: str
    converged: bool
    message: str
    objective: str
    t: np.ndarray
    accel_mps2: np.ndarray
    x: np.ndarray
    thrust_N: np.ndarray
    fuel_kg: float
    flight_time_s: float
    cost: float
    iterations: int
    constraint_violation: dict[str, float]
    window_s: tuple[float, float] | None = None
    solves: int = 1
    dual_iterations: int = 0
    extra: dict[str, Any] = field(default_factory=dict)


def flight_time_bracket(
    x0: Any, m_dry: float, thrust_min_N: float, thrust_max_N: float, isp_s: float
) -> tuple[float, float]:
    """Derived flight-time bracket [s]: from ``m_dry |v0| / T_max`` (the speed cannot be
    removed faster) to the burn-out time ``(m0 - m_dry) / (alpha T_min)``, after Açıkmeşe &
    Ploen (2007), eq. (55); at least 1 s wide."""
    x0 = np.asarray(x0, dtype=float)
    alpha = 1.0 / (isp_s * G0_MPS2)
    lo = max(m_dry * float(np.linalg.norm(x0[3:6])) / thrust_max_N, 1.0)
    hi = (x0[6] - m_dry) / (alpha * thrust_min_N) if thrust_min_N > 0 else 600.0
    return lo, max(hi, lo + 1.0)


def solve_descent(
    x0: Any,
    site_m: Any,
    cutoff_altitude_m: float,
    flight_time_s: float | str,
    steps: int,
    params: LanderParams,
    thrust_min_N: float,
    thrust_max_N: float,
    dry_mass_kg: float,
    objective: str = "fuel",
    pointing_limit_deg: float | None = None,
    glide_slope_deg: float | None = None,
    max_speed_mps: float | None = None,
    t_bracket_s: tuple[float, float] | None = None,
    position_tol_m: float = 1e-6,
    velocity_tol_mps: float = 1e-6,
    t0: float = 0.0,
    options: COptions = DEFAULT_OPTIONS,
    scan: int = 9,
    refinements: int = 3,
    diagnose: bool = True,
    compiled_call: bool = False,
) -> DescentSolution | Any:
    """Solve the constrained guidance problem once (open loop), jit-compiled.

    ``flight_time_s`` is a number [s] or ``"free"`` (searched in ``t_bracket_s``, default
    :func:`flight_time_bracket`). Limits set to ``None`` are off. Returns a
    :class:`DescentSolution`; check ``converged``. With ``compiled_call=True`` (benchmarks)
    it returns instead a zero-argument callable that runs the compiled solve alone, on
    arguments already on the device, and waits for it: the time of the solver without the
    Python-side preparation and checks around it.
    """
    x0 = np.asarray(x0, dtype=float)
    site = np.asarray(site_m, dtype=float)
    if objective not in ("fuel", "energy"):
        raise ValueError(f"objective must be 'fuel' or 'energy' (got {objective!r})")
    if not 0.0 <= thrust_min_N < thrust_max_N:
        raise ValueError("need 0 <= thrust_min_N < thrust_max_N")
    if not 0.0 < dry_mass_kg < x0[6]:
        raise ValueError("need 0 < dry_mass_kg < x0[6] (mass)")
    free = isinstance(flight_time_s, str)
    if free and flight_time_s != "free":
        raise ValueError(f"flight_time_s must be a number or 'free' (got {flight_time_s!r})")
    N = int(steps)
    y_target = np.concatenate([site + np.array([0.0, 0.0, cutoff_altitude_m]), np.zeros(3)])
    tol = np.array([position_tol_m] * 3 + [velocity_tol_mps] * 3)
    cosp = -1.0 if pointing_limit_deg is None else math.cos(math.radians(pointing_limit_deg))
    g_hover = float(params.surface_gravity_mps2)
    u_hover = np.array([0.0, 0.0, g_hover])
    cp = descent_problem(objective)

    def dparams(tmin: float, tmax: float, glide: bool, speed: bool) -> DescentParams:
        return DescentParams(
            lander=LanderParams(*(np.float64(v) for v in params)),
            thrust_min_N=np.float64(tmin),
            thrust_max_N=np.float64(tmax),
            site_m=site,
            tan_glide=np.float64(
                0.0
                if glide_slope_deg is None or not glide
                else math.tan(math.radians(glide_slope_deg))
            ),
            max_speed_mps=np.float64(
                np.inf if max_speed_mps is None or not speed else max_speed_mps
            ),
        )

    path_tol = np.array([position_tol_m, position_tol_m, velocity_tol_mps])

    if free:
        bracket = t_bracket_s or flight_time_bracket(
            x0, dry_mass_kg, thrust_min_N, thrust_max_N, float(params.isp_s)
        )
        fn = jitted_free_time(cp, options, N, int(scan), int(refinements))

        def run(tmin: float, tmax: float, c: float, glide: bool = True, speed: bool = True):
            out = fn(np.float64(t0), np.float64(bracket[0]), np.float64(bracket[1]), x0,
                     y_target, np.float64(1.0), dparams(tmin, tmax, glide, speed), tol,
                     np.float64(c), u_hover, path_tol)  # fmt: skip
            out = jax.device_get(out)
            return out.result, out

    else:
        fn1 = jitted_constrained(cp, options)
        t_grid = t0 + np.linspace(0.0, 1.0, N + 1) * float(flight_time_s)
        u_guess = np.tile(u_hover, (N, 1))

        def run(tmin: float, tmax: float, c: float, glide: bool = True, speed: bool = True):
            res = fn1(t_grid, x0, u_guess, y_target, np.ones(N),
                      dparams(tmin, tmax, glide, speed), tol, np.float64(c),
                      path_tol)  # fmt: skip
            return jax.device_get(res), None

    if compiled_call:
        if free:
            args = (np.float64(t0), np.float64(bracket[0]), np.float64(bracket[1]), x0, y_target,
                    np.float64(1.0), dparams(thrust_min_N, thrust_max_N, True, True), tol,
                    np.float64(cosp), u_hover, path_tol)  # fmt: skip
            call = fn
        else:
            args = (t_grid, x0, u_guess, y_target, np.ones(N),
                    dparams(thrust_min_N, thrust_max_N, True, True), tol, np.float64(cosp),
                    path_tol)  # fmt: skip
            call = fn1
        dev = jax.device_put(args)
        return lambda: jax.block_until_ready(call(*dev))
    res, extra = run(thrust_min_N, thrust_max_N, cosp)
    status = CStatus(int(res.status)).name.lower()
    xs = np.asarray(res.x)
    u = np.asarray(res.u)
    thrust = u * xs[:-1, 6:7]
    fuel = float(x0[6] - xs[-1, 6])
    tf = float(res.flight_time)
    viol = {
        "min_thrust_N": float(
            np.max(np.maximum(thrust_min_N - np.linalg.norm(thrust, axis=1), 0.0))
        ),
        "max_thrust_N": float(
            np.max(np.maximum(np.linalg.norm(thrust, axis=1) - thrust_max_N, 0.0))
        ),
        "propellant_kg": max(fuel - (x0[6] - dry_mass_kg), 0.0),
    }
    if pointing_limit_deg is not None:
        viol["pointing_deg"] = float(np.degrees(res.pointing_violation))
    path = np.asarray(res.path_violation)
    viol["altitude_m"] = float(path[0])
    if glide_slope_deg is not None:
        viol["glide_slope_m"] = float(path[1])
    if max_speed_mps is not None:
        viol["speed_mps"] = float(path[2])
    message = ""
    if status == "converged":
        scale_h = max(float(x0[2] - site[2]), 1.0)
        problems = []
        if viol["propellant_kg"] > 0:
            problems.append(
                f"vehicle.dry_mass_kg: the fuel-optimal plan needs {fuel:.2f} kg of propellant "
                f"> {x0[6] - dry_mass_kg:.2f} kg carried"
            )
        if viol["altitude_m"] > PATH_RTOL * scale_h:
            problems.append(
                f"target.site_m: the plan passes {viol['altitude_m']:.2f} m below the site"
            )
        if viol.get("glide_slope_m", 0.0) > PATH_RTOL * scale_h:
            problems.append(
                f"guidance.glide_slope_deg = {glide_slope_deg:g}: the plan passes "
                f"{viol['glide_slope_m']:.2f} m below the glide-slope cone"
            )
        if viol.get("speed_mps", 0.0) > PATH_RTOL * (max_speed_mps or 1.0):
            problems.append(
                f"guidance.max_speed_mps = {max_speed_mps:g}: the plan flies "
                f"{viol['speed_mps']:.2f} m/s faster"
            )
        if problems:
            status, message = "infeasible", problems[0]
    elif status == "infeasible" and diagnose:
        message = _diagnose(run, thrust_min_N, thrust_max_N, cosp, pointing_limit_deg,
                            glide_slope_deg, max_speed_mps, flight_time_s,
                            bracket if free else None)  # fmt: skip
    else:
        message = f"the solve ended with status {status}"
    window = None
    solves = 1
    if extra is not None:
        w = np.asarray(extra.window)
        window = None if np.any(np.isnan(w)) else (float(w[0]), float(w[1]))
        solves = int(extra.solves)
    return DescentSolution(
        status=status,
        converged=status == "converged",
        message=message,
        objective=objective,
        t=np.asarray(res.t),
        accel_mps2=u,
        x=xs,
        thrust_N=thrust,
        fuel_kg=fuel,
        flight_time_s=tf,
        cost=float(res.cost),
        iterations=int(res.iterations),
        dual_iterations=int(res.dual_iterations),
        constraint_violation=viol,
        window_s=window,
        solves=solves,
    )


def infeasible_input_error(sol: DescentSolution) -> InputError:
    """The :class:`~softlanding.core.errors.InputError` of an infeasible solve: the field its
    message names first (``guidance.flight_time_s`` when it names none) and the rest."""
    field, _, rest = sol.message.partition(" ")
    field = field.rstrip(":")
    if "." not in field or not field.replace("_", "").replace(".", "").isalnum():
        field, rest = "guidance.flight_time_s", sol.message
    return InputError(field, f"infeasible: {rest.lstrip('= ').strip()}")


def _diagnose(
    run, tmin, tmax, cosp, pointing_deg, glide_deg, speed_max, flight_time_s, bracket
) -> str:
    """One-line message naming the binding quantity of an infeasible problem: the first limit
    whose relaxation alone makes the problem feasible, path limits first (glide slope off,
    speed limit off), then the engine (minimum thrust 0, pointing cone off, maximum thrust
    x100: more thrust eventually lands any state, so it is asked last)."""
    where = (
        f"guidance.flight_time_s = {flight_time_s:g} s"
        if not isinstance(flight_time_s, str)
        else "any flight time of the bracket"
        + (f" [{bracket[0]:g}, {bracket[1]:g}] s" if bracket else "")
    )

    def ok(a, b, c, glide=True, speed=True) -> bool:
        return int(run(a, b, c, glide, speed)[0].status) == CStatus.CONVERGED

    if glide_deg is not None and ok(tmin, tmax, cosp, glide=False):
        return f"guidance.glide_slope_deg = {glide_deg:g} deg is too steep to land in {where}"
    if speed_max is not None and ok(tmin, tmax, cosp, speed=False):
        return f"guidance.max_speed_mps = {speed_max:g} m/s is too low to land in {where}"
    if tmin > 0 and ok(0.0, tmax, cosp):
        return f"vehicle.min_thrust_N = {tmin:g} N is too high to land in {where}"
    if pointing_deg is not None and ok(tmin, tmax, -1.0):
        return f"guidance.pointing_limit_deg = {pointing_deg:g} deg is too tight to land in {where}"
    if ok(tmin, 100.0 * tmax, cosp):
        return f"vehicle.max_thrust_N = {tmax:g} N is too low to land in {where}"
    return f"no plan lands in {where} within the thrust, pointing and path limits"
