"""Convex fuel-optimal powered descent (G-FOLD style), a peer for the G-MPSP lunar guidance.

Lossless convexification of the minimum-fuel soft-landing problem after Açıkmeşe & Ploen (2007),
"Convex programming approach to powered descent guidance for Mars landing", J. Guidance Control
Dyn. 30(5), and Blackmore, Açıkmeşe & Scharf (2010), J. Guidance Control Dyn. 33(4). It solves
the *true* minimum-fuel problem (``min ∫ |T| dt`` with thrust bounds) under **uniform** gravity,
where G-MPSP in the report minimises the energy-like surrogate ``∫ |a|² dt`` (eq. 3.9); the
comparison shows how much fuel the surrogate costs.

Variables (landing-site frame, ``z`` up, SI units):
``r`` [m], ``v`` [m/s], ``w = ln m`` [ln kg], ``u = T/m`` [m/s²] and the slack ``s ≥ |u|``
[m/s²]. Dynamics ``r' = v``, ``v' = u + g``, ``w' = -s/(Isp g0)``. Thrust bounds
``T_min ≤ |T| ≤ T_max`` become, with ``w0(t) = ln(m0 - T_max t/(Isp g0))`` (the lightest mass
possible at ``t``), the second-order-cone-representable constraints
``T_min e^{-w0}(1 - (w - w0) + (w - w0)²/2) ≤ s ≤ T_max e^{-w0}(1 - (w - w0))``
(the Taylor under-estimates of ``e^{-(w - w0)}`` used by Açıkmeşe & Ploen). Minimising
``∫ s dt`` maximises the landed mass.

Transcription: ``N`` intervals, ``u`` and ``s`` piecewise linear (first-order hold), so that
``v`` and ``r`` updates are exact for that control: ``v⁺ = v + dt(u_k + u_{k+1})/2 + g dt`` and
``r⁺ = r + v dt + dt²(u_k/3 + u_{k+1}/6) + g dt²/2``; mass by the trapezoid rule. An optional
glide-slope cone keeps the vehicle above ``tan(γ)·(horizontal distance)`` from the site; an
optional pointing cone keeps the thrust within ``θ`` of the vertical, ``u_z ≥ cos(θ) s`` (the
lossless relaxation of ``n̂·T ≥ |T| cos θ``, Açıkmeşe, Carson & Blackmore 2013, IEEE TCST
21(6), eq. (34)); an optional speed limit ``|v_k| ≤ V_max`` and an optional dry-mass floor
``w_N ≥ ln m_dry`` (the same paper, eqs. (5), (12)). All are imposed at every node.

Free final time (:func:`optimal_flight_time`): fuel is unimodal in ``t_f`` on the *feasible*
flight times (Blackmore, Açıkmeşe & Scharf 2010, §IV), but infeasible times have no fuel at
all. A golden section that counts them as infinite fuel fails when the feasible window is
narrow (with pointing and speed limits on the Mars case of the 2013 paper, about 52-62 s of a
[30, 80] s bracket): both interior points can be infeasible and the bracket collapses onto a
wrong end. :func:`feasible_window` therefore scans the bracket, keeps the feasible run of
scan points with the least fuel, bisects its two edges to ``tol_s``, and only then runs the
golden section inside that window.

Requires ``cvxpy`` (the optional ``peers`` extra); imported lazily with a clear error.
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from typing import Any

import numpy as np

from softlanding.core.errors import InputError

G0 = 9.80665  # standard gravity [m/s^2], exact by definition (CGPM 1901)


@dataclasses.dataclass(frozen=True)
class GfoldProblem:
    """Minimum-fuel landing problem in the landing-site frame (``z`` up), SI units.

    Attributes
    ----------
    r0_m, v0_mps : tuple of 3 floats
        Initial position [m] and velocity [m/s].
    rf_m, vf_mps : tuple of 3 floats
        Required terminal position [m] and velocity [m/s] (hard constraints).
    m0_kg : float
        Initial mass [kg].
    isp_s : float
        Specific impulse [s].
    gravity_mps2 : tuple of 3 floats
        Uniform gravitational acceleration [m/s²], e.g. ``(0, 0, -1.6243)`` on the Moon.
    flight_time_s : float
        Fixed flight time [s].
    thrust_max_N, thrust_min_N : float
        Thrust magnitude bounds [N] (``0 ≤ T_min < T_max``).
    steps : int
        Number of transcription intervals.
    glide_slope_deg : float or None
        Minimum elevation of the vehicle seen from the site [deg]; ``None`` disables it.
    site_m : tuple of 3 floats or None
        Apex of the glide-slope cone, the landing site [m]; ``None``: ``rf_m`` (a touchdown
        at the site). With an engine cut-off above the site, ``rf_m`` is the cut-off point
        and the site lies below it.
    pointing_limit_deg : float or None
        Largest angle of the thrust from the vertical ``+z`` [deg], in ``(0, 180]``; ``None``
        disables it.
    max_speed_mps : float or None
        Speed limit at every node [m/s]; ``None`` disables it.
    dry_mass_kg : float or None
        The landed mass may not fall below it [kg]; ``None`` disables it.
    """

    r0_m: tuple[float, float, float]
    v0_mps: tuple[float, float, float]
    rf_m: tuple[float, float, float]
    vf_mps: tuple[float, float, float]
    m0_kg: float
    isp_s: float
    gravity_mps2: tuple[float, float, float]
    flight_time_s: float
    thrust_max_N: float
    thrust_min_N: float = 0.0
    steps: int = 100
    glide_slope_deg: float | None = None
    pointing_limit_deg: float | None = None
    max_speed_mps: float | None = None
    dry_mass_kg: float | None = None
    site_m: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        checks = [
            ("m0_kg", self.m0_kg > 0, "must be > 0"),
            ("isp_s", self.isp_s > 0, "must be > 0"),
            ("flight_time_s", self.flight_time_s > 0, "must be > 0"),
            ("thrust_max_N", self.thrust_max_N > 0, "must be > 0"),
            ("thrust_min_N", 0 <= self.thrust_min_N < self.thrust_max_N, "must be in [0, T_max)"),
            ("steps", self.steps >= 2, "must be >= 2"),
        ]
        optional = [
            ("glide_slope_deg", lambda x: 0 <= x < 90, "must be in [0, 90) or None"),
            ("pointing_limit_deg", lambda x: 0 < x <= 180, "must be in (0, 180] or None"),
            ("max_speed_mps", lambda x: x > 0, "must be > 0 or None"),
            ("dry_mass_kg", lambda x: 0 < x < self.m0_kg, "must be in (0, m0_kg) or None"),
            (
                "site_m",
                lambda x: len(x) == 3 and bool(np.all(np.isfinite(np.asarray(x, dtype=float)))),
                "must be 3 finite numbers or None",
            ),
        ]
        for name, ok_fn, msg in optional:
            val = getattr(self, name)
            checks.append((name, val is None or bool(ok_fn(val)), msg))
        for name, ok, msg in checks:
            if not ok:
                raise InputError(f"gfold.{name}", msg, got=getattr(self, name))
        burn = self.thrust_max_N * self.flight_time_s / (self.isp_s * G0)
        if self.dry_mass_kg is None and burn >= self.m0_kg:
            raise InputError(
                "gfold.flight_time_s",
                "full thrust for the whole flight would burn the entire mass; shorten it",
                got=self.flight_time_s,
            )


@dataclasses.dataclass(frozen=True)
class GfoldResult:
    """Solution of :class:`GfoldProblem`.

    ``status`` is cvxpy's status string; ``success`` is True only for ``"optimal"``. The arrays
    are ``None`` when the problem was infeasible or the solver failed. ``solve_time_s`` is the
    whole cvxpy call (problem build, canonicalisation and solve); ``solver_time_s`` the
    solver's own time as it reports it (Clarabel's ``solve_time``; NaN when not reported).
    """

    status: str
    success: bool
    fuel_kg: float
    t_s: np.ndarray | None
    r_m: np.ndarray | None
    v_mps: np.ndarray | None
    mass_kg: np.ndarray | None
    accel_mps2: np.ndarray | None
    thrust_N: np.ndarray | None
    solve_time_s: float
    solver_time_s: float = float("nan")


def _cvxpy() -> Any:
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - exercised only without the extra
        raise ImportError("the G-FOLD peer needs cvxpy: pip install 'softlanding[peers]'") from exc
    return cp


def solve_gfold(problem: GfoldProblem, solver: str | None = None) -> GfoldResult:
    """Solve the convexified minimum-fuel problem with cvxpy (Clarabel/ECOS by default)."""
    cp = _cvxpy()
    p = problem
    n = p.steps
    dt = p.flight_time_s / n
    alpha = 1.0 / (p.isp_s * G0)
    g = np.asarray(p.gravity_mps2, dtype=float)
    t = np.linspace(0.0, p.flight_time_s, n + 1)

    r = cp.Variable((n + 1, 3))
    v = cp.Variable((n + 1, 3))
    w = cp.Variable(n + 1)
    u = cp.Variable((n + 1, 3))
    s = cp.Variable(n + 1)

    m_low = p.m0_kg - alpha * p.thrust_max_N * t  # lightest mass possible at t
    if p.dry_mass_kg is not None:
        m_low = np.maximum(m_low, p.dry_mass_kg)
    w0 = np.log(m_low)
    mu_max = p.thrust_max_N * np.exp(-w0)
    mu_min = p.thrust_min_N * np.exp(-w0)
    dw = w - w0

    cons = [
        r[0] == np.asarray(p.r0_m),
        v[0] == np.asarray(p.v0_mps),
        w[0] == np.log(p.m0_kg),
        r[n] == np.asarray(p.rf_m),
        v[n] == np.asarray(p.vf_mps),
        v[1:] == v[:-1] + dt * (u[:-1] + u[1:]) / 2 + dt * g[None, :],
        r[1:] == r[:-1] + dt * v[:-1] + dt**2 * (u[:-1] / 3 + u[1:] / 6) + 0.5 * dt**2 * g[None, :],
        w[1:] == w[:-1] - alpha * dt * (s[:-1] + s[1:]) / 2,
        cp.norm(u, axis=1) <= s,
        s <= cp.multiply(mu_max, 1 - dw),
        w >= w0,
        w <= np.log(np.maximum(p.m0_kg - alpha * p.thrust_min_N * t, 1e-9 * p.m0_kg)),
    ]
    if p.thrust_min_N > 0:
        cons.append(cp.multiply(mu_min, 1 - dw + cp.square(dw) / 2) <= s)
    if p.glide_slope_deg is not None:
        tan_g = np.tan(np.radians(p.glide_slope_deg))
        apex = p.rf_m if p.site_m is None else p.site_m
        rel = r - np.asarray(apex, dtype=float)[None, :]
        cons.append(cp.norm(rel[:, :2], axis=1) * tan_g <= rel[:, 2])
    if p.pointing_limit_deg is not None and p.pointing_limit_deg < 180.0:
        cons.append(u[:, 2] >= np.cos(np.radians(p.pointing_limit_deg)) * s)
    if p.max_speed_mps is not None:
        cons.append(cp.norm(v, axis=1) <= p.max_speed_mps)
    if p.dry_mass_kg is not None:
        cons.append(w[n] >= np.log(p.dry_mass_kg))

    objective = cp.Maximize(w[n])
    prob = cp.Problem(objective, cons)
    start = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # inaccuracy is reported through the status
            prob.solve(solver=solver)
        status = str(prob.status)
    except cp.error.SolverError as exc:
        status = f"solver_error: {exc}"
    elapsed = time.perf_counter() - start
    own = _solver_time(prob)
    ok = status == "optimal"
    if not ok or w.value is None:
        return GfoldResult(
            status, False, float("nan"), None, None, None, None, None, None, elapsed, own
        )
    mass = np.exp(w.value)
    accel = np.asarray(u.value)
    return GfoldResult(
        status=status,
        success=True,
        fuel_kg=float(p.m0_kg - mass[-1]),
        t_s=t,
        r_m=np.asarray(r.value),
        v_mps=np.asarray(v.value),
        mass_kg=mass,
        accel_mps2=accel,
        thrust_N=mass * np.linalg.norm(accel, axis=1),
        solve_time_s=elapsed,
        solver_time_s=own,
    )


def _solver_time(prob: Any) -> float:
    """The solver's own solve time [s] as cvxpy reports it (NaN when unavailable)."""
    try:
        val = prob.solver_stats.solve_time
    except Exception:  # no stats after a solver error
        return float("nan")
    return float(val) if val is not None else float("nan")


def burnout_time_s(problem: GfoldProblem) -> float:
    """Longest flight time [s] the propellant allows even at the lowest thrust.

    ``(m0 - m_dry) / (alpha T_min)`` with the dry-mass floor (Açıkmeşe & Ploen 2007, eq. (55)
    upper bound), else the time to burn the whole mass at ``T_min`` (``inf`` when ``T_min =
    0``); full thrust for the whole flight must also leave mass, ``m0 / (alpha T_max)``."""
    alpha = 1.0 / (problem.isp_s * G0)
    m_burn = problem.m0_kg - (problem.dry_mass_kg or 0.0)
    t_min_thrust = m_burn / (alpha * problem.thrust_min_N) if problem.thrust_min_N > 0 else np.inf
    t_full = problem.m0_kg / (alpha * problem.thrust_max_N)
    if problem.dry_mass_kg is not None:
        return float(t_min_thrust)
    return float(min(t_min_thrust, t_full * (1.0 - 1e-9)))


def _solve_at(problem: GfoldProblem, tf: float, solver: str | None) -> GfoldResult:
    """Solve at flight time ``tf``; a time the vehicle cannot even burn for is infeasible."""
    alpha = 1.0 / (problem.isp_s * G0)
    if problem.dry_mass_kg is None and problem.thrust_max_N * tf * alpha >= problem.m0_kg:
        nan = float("nan")
        return GfoldResult("infeasible (burns the whole mass)", False, nan, *[None] * 6, 0.0)
    return solve_gfold(dataclasses.replace(problem, flight_time_s=tf), solver=solver)


@dataclasses.dataclass(frozen=True)
class FlightTimeSearch:
    """Outcome of :func:`optimal_flight_time`.

    ``window_s`` is the feasible flight-time window found (edges to within ``tol_s``),
    ``solves`` the number of convex solves, ``solve_time_s`` / ``solver_time_s`` their summed
    cvxpy and solver-own times, ``wall_time_s`` the whole search.
    """

    t_opt_s: float
    result: GfoldResult
    window_s: tuple[float, float]
    solves: int
    solve_time_s: float
    solver_time_s: float
    wall_time_s: float


def feasible_window(
    problem: GfoldProblem,
    t_low_s: float,
    t_high_s: float,
    tol_s: float = 0.05,
    scan: int = 16,
    solver: str | None = None,
    _log: list | None = None,
) -> tuple[float, float]:
    """Feasible flight-time window inside ``[t_low_s, t_high_s]`` (edges to ``tol_s``).

    Scans ``scan`` equally spaced flight times, takes the run of consecutive feasible ones
    with the least fuel, and bisects both of its edges against the infeasible neighbours.
    Raises :class:`InputError` (field ``gfold.flight_time_s``) when no scanned time is
    feasible: the window is then empty or narrower than the scan spacing.
    """
    if not 0 < t_low_s < t_high_s:
        raise InputError("gfold.t_low_s", "need 0 < t_low_s < t_high_s", got=(t_low_s, t_high_s))
    if int(scan) < 2:
        raise InputError("gfold.scan", "must be >= 2", got=scan)
    log = _log if _log is not None else []

    def ok(tf: float) -> tuple[bool, GfoldResult]:
        res = _solve_at(problem, tf, solver)
        log.append(res)
        return res.success, res

    grid = np.linspace(t_low_s, t_high_s, int(scan))
    flags, fuels = [], []
    for tf in grid:
        good, res = ok(float(tf))
        flags.append(good)
        fuels.append(res.fuel_kg if good else np.inf)
    if not any(flags):
        raise InputError(
            "gfold.flight_time_s",
            f"no feasible flight time found in [{t_low_s:g}, {t_high_s:g}] s on a {scan}-point "
            "scan (widen the bracket, add scan points, or relax a constraint)",
        )
    # runs of consecutive feasible scan points; keep the one with the least fuel
    runs, start = [], None
    for i, good in enumerate([*flags, False]):
        if good and start is None:
            start = i
        elif not good and start is not None:
            runs.append((start, i - 1))
            start = None
    i0, i1 = min(runs, key=lambda r: min(fuels[r[0] : r[1] + 1]))

    def edge(bad: float, good: float) -> float:
        while abs(good - bad) > tol_s:
            mid = 0.5 * (bad + good)
            if ok(mid)[0]:
                good = mid
            else:
                bad = mid
        return good

    lo = float(grid[i0]) if i0 == 0 else edge(float(grid[i0 - 1]), float(grid[i0]))
    last = len(grid) - 1
    hi = float(grid[i1]) if i1 == last else edge(float(grid[i1 + 1]), float(grid[i1]))
    return lo, hi


def optimal_flight_time(
    problem: GfoldProblem,
    t_low_s: float,
    t_high_s: float,
    tol_s: float = 0.05,
    scan: int = 16,
    solver: str | None = None,
    full: bool = False,
) -> tuple[float, GfoldResult] | FlightTimeSearch:
    """Minimum-fuel flight time in ``[t_low_s, t_high_s]`` (free-final-time G-FOLD).

    First :func:`feasible_window`, then a golden section inside the window (fuel is unimodal
    there, Blackmore et al. 2010, §IV) to ``tol_s``. ``t_high_s`` is capped at
    :func:`burnout_time_s`. Returns ``(t_opt, result at t_opt)``, or with ``full=True`` a
    :class:`FlightTimeSearch` with the window and the solve counts and times.
    """
    start = time.perf_counter()
    if not 0 < t_low_s < t_high_s:
        raise InputError("gfold.t_low_s", "need 0 < t_low_s < t_high_s", got=(t_low_s, t_high_s))
    t_high_s = min(t_high_s, burnout_time_s(problem))
    if not t_low_s < t_high_s:
        raise InputError(
            "gfold.t_low_s",
            f"must be below the burn-out time {t_high_s:g} s of the propellant",
            got=t_low_s,
        )
    log: list[GfoldResult] = []
    lo, hi = feasible_window(problem, t_low_s, t_high_s, tol_s, scan, solver, log)

    def fuel(tf: float) -> tuple[float, GfoldResult]:
        res = _solve_at(problem, tf, solver)
        log.append(res)
        return (res.fuel_kg if res.success else np.inf), res

    phi = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = lo, hi
    c, d = b - phi * (b - a), a + phi * (b - a)
    fc, rc = fuel(c)
    fd, rd = fuel(d)
    while b - a > tol_s:
        if fc <= fd:
            b, d, fd, rd = d, c, fc, rc
            c = b - phi * (b - a)
            fc, rc = fuel(c)
        else:
            a, c, fc, rc = c, d, fd, rd
            d = a + phi * (b - a)
            fd, rd = fuel(d)
    t_opt, best = (c, rc) if fc <= fd else (d, rd)
    if not full:
        return t_opt, best
    return FlightTimeSearch(
        t_opt_s=float(t_opt),
        result=best,
        window_s=(lo, hi),
        solves=len(log),
        solve_time_s=float(sum(r.solve_time_s for r in log)),
        solver_time_s=float(np.nansum([r.solver_time_s for r in log])),
        wall_time_s=time.perf_counter() - start,
    )
