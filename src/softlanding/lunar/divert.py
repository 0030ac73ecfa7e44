r"""Divert and reachability maps (issue 14): the landing solved to every site of a grid.

A lander's hazard-detection system proposes candidate sites; guidance must say, quickly,
which of them it can still reach from the current state ``x0 = (r_site [m], v [m/s], m [kg])``
and at what propellant cost. :func:`divert_map` answers for an array of sites in one compiled
call per chunk: the configured landing problem (the report's energy guidance, or the
constrained fuel/energy guidance of :mod:`softlanding.lunar.descent` with thrust bounds,
pointing, glide-slope and speed limits) is solved from the same ``x0`` to each site, and each
site gets a status, the propellant, the flight time, the peak thrust and the iteration counts.

What one site's solve is
------------------------
Exactly the single solve of the same problem, so that a map cell and a one-off solve agree
(tested at sampled sites to 1e-9 relative):

* report energy guidance (no constraint active, :func:`softlanding.lunar.config.
  constrained_guidance` false): :func:`softlanding.lunar.guidance.make_guidance_core`, with the
  run's vertical-touchdown weight; a converged plan is ``infeasible`` when it asks more than the
  vehicle has (peak thrust above ``max_thrust_N``, more propellant than carried, or a path below
  the site plane: the checks of :func:`softlanding.lunar.feasibility.infeasibility`);
* constrained guidance: :func:`softlanding.gmpsp.constrained.make_constrained_solve` (fixed
  flight time) or :func:`~softlanding.gmpsp.constrained.make_free_time_solve` (free), with the
  hover initial guess and the post-checks of :func:`softlanding.lunar.descent.solve_descent`
  (propellant, path limits beyond 0.5 % of their scale).

Flight time of a map
--------------------
``flight_time_s`` is a number (every site is flown in that time) or ``"free"`` (every site
searches its own optimum, 36 fixed-time solves per site).
The CLI's default, ``divert.flight_time_s = "nominal"``, is the time to go of the nominal
descent at the divert state (:func:`softlanding.lunar.divert_app.divert_setup`), i.e. "land
there instead, in the time left".

Batching
--------
Sites go through the solver in chunks of ``chunk_size``; a chunk is one jit-compiled call,
split over the host devices with ``shard_map`` (one shard per device, no communication).
Inside a shard the sites run either one after the other inside the compiled program
(``batching="map"``, ``lax.map``) or as one ``jax.vmap`` batch (``batching="vmap"``). On the
CPU ``"map"`` is the default and the faster: a vmapped while-loop runs every lane until the
slowest lane of the batch is done, and the constrained solve nests three (outer
linearisations, dual Newton steps, line search) whose counts differ a lot between sites (7 to
115 dual steps on the lunar grid). Measured by ``benchmarks/bench_divert.py`` on the 2-core CI
machine: the vmapped constrained fuel solve 43.7 ms per site against 1.57 ms in ``lax.map``,
the energy solve 0.38 ms against 0.14 ms. On an accelerator, ``"vmap"`` is the layout that
fills the device.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh
from jax.sharding import PartitionSpec as P

from softlanding.core.runtime import library_versions
from softlanding.gmpsp import Status
from softlanding.gmpsp.constrained import (
    CStatus,
    make_constrained_solve,
    make_free_time_solve,
)
from softlanding.lunar.descent import (
    DEFAULT_OPTIONS,
    PATH_RTOL,
    DescentParams,
    descent_problem,
    flight_time_bracket,
)
from softlanding.lunar.guidance import make_guidance_core
from softlanding.lunar.model import BODIES, LanderParams

__all__ = [
    "COLUMNS",
    "DivertMap",
    "DivertSpec",
    "MAX_SITES",
    "STATUS_NAMES",
    "divert_map",
    "site_grid",
]

#: Most sites of one map (a 1001 x 1001 grid): beyond it the table and the figure are not a
#: map a person reads, and a user would split the area.
MAX_SITES = 1_002_001

#: Status codes of the table's ``status_code`` column and their names (``status``).
STATUS_NAMES = ("converged", "max_iterations", "infeasible", "nonfinite", "no_progress",
                "singular", "unsafe")  # fmt: skip
_CONVERGED, _MAX_IT, _INFEASIBLE, _NONFINITE = range(4)


def _code_table(enum: Any) -> jax.Array:
    """Table codes indexed by a solver's status value (by name; a running status, never
    returned by a finished solve, reads as nonfinite)."""
    n = max(int(s) for s in enum) + 1
    out = [STATUS_NAMES.index("nonfinite")] * n
    for s in enum:
        name = s.name.lower()
        if name in STATUS_NAMES:
            out[int(s)] = STATUS_NAMES.index(name)
    return jnp.array(out, dtype=jnp.int32)


#: Columns of the map table, in order, with their units.
COLUMNS = {
    "x_m": "site x in the landing-site frame [m]",
    "y_m": "site y [m]",
    "z_m": "site z [m]",
    "status": "solve status (converged = a feasible plan; unsafe: on a hazard, not solved)",
    "status_code": "index of status in STATUS_NAMES",
    "feasible": "status == converged",
    "fuel_kg": "propellant of the plan [kg] (NaN unless converged)",
    "flight_time_s": "flight time to engine cut-off [s] (NaN unless converged)",
    "peak_thrust_N": "largest thrust of the plan [N] (NaN unless converged)",
    "iterations": "outer G-MPSP iterations",
    "dual_iterations": "Newton steps of the dual, summed (constrained guidance; 0 otherwise)",
}


#: :class:`LanderParams` values of the default lander: Isp 315 s (report §3.4), the Moon's
#: central gravity (``make_params()``; plain floats, so that importing computes nothing).
_MOON_CENTRAL = (315.0, BODIES["moon"].mu_m3_s2, BODIES["moon"].radius_m, 0.0,
                 BODIES["moon"].surface_gravity_mps2)  # fmt: skip


@dataclass(frozen=True)
class DivertSpec:
    """Everything that defines one site's landing problem except the site (hashable).

    Units: SI (m, m/s, kg, N, s), angles in degrees; ``None`` turns a limit off.

    Attributes
    ----------
    x0 : (7,) divert state ``(r_site [m], v [m/s], m [kg])``; ``t0_s`` its time [s].
    flight_time_s : flight time from ``t0_s`` to cut-off [s], or ``"free"``.
    steps : guidance intervals N. cutoff_altitude_m : engine cut-off height above a site [m].
    lander : :class:`~softlanding.lunar.model.LanderParams` values (Isp, mu, radius, uniform
        flag, surface gravity) as floats.
    constrained : the constrained guidance (True) or the report's energy guidance (False).
    objective : ``"fuel"`` or ``"energy"`` (constrained guidance).
    thrust_min_N, thrust_max_N, dry_mass_kg : engine range and dry mass.
    pointing_limit_deg, glide_slope_deg, max_speed_mps : constrained-guidance limits.
    t_bracket_s : free flight-time bracket [s] (None: derived, as for a single solve).
    position_tol_m, velocity_tol_mps : terminal tolerances.
    vertical_touchdown, vertical_weight, vertical_time_s, max_iterations : the energy
        guidance's weight law and iteration cap.
    """

    x0: tuple[float, ...]
    flight_time_s: float | str
    steps: int = 100
    cutoff_altitude_m: float = 2.0
    lander: tuple[float, ...] = _MOON_CENTRAL
    constrained: bool = False
    objective: str = "energy"
    thrust_min_N: float = 0.0
    thrust_max_N: float = 2000.0
    dry_mass_kg: float = 450.0
    pointing_limit_deg: float | None = None
    glide_slope_deg: float | None = None
    max_speed_mps: float | None = None
    t_bracket_s: tuple[float, float] | None = None
    position_tol_m: float = 1e-6
    velocity_tol_mps: float = 1e-6
    vertical_touchdown: bool = True
    vertical_weight: float = 1000.0
    vertical_time_s: float = 2.0
    max_iterations: int = 20
    t0_s: float = 0.0

    def __post_init__(self) -> None:
        x0 = tuple(float(v) for v in self.x0)
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "lander", tuple(float(v) for v in self.lander))
        if len(x0) != 7 or not all(math.isfinite(v) for v in x0):
            raise ValueError("x0 must be 7 finite numbers (r_site [m], v [m/s], m [kg])")
        if not x0[6] > self.dry_mass_kg > 0:
            raise ValueError("need x0[6] (mass) > dry_mass_kg > 0")
        ft = self.flight_time_s
        if isinstance(ft, str):
            if ft != "free":
                raise ValueError(f"flight_time_s must be a number > 0 or 'free' (got {ft!r})")
        elif not (math.isfinite(float(ft)) and float(ft) > 0):
            raise ValueError(f"flight_time_s must be finite and > 0 s (got {ft!r})")
        if self.objective not in ("fuel", "energy"):
            raise ValueError(f"objective must be 'fuel' or 'energy' (got {self.objective!r})")
        if not 0.0 <= self.thrust_min_N < self.thrust_max_N:
            raise ValueError("need 0 <= thrust_min_N < thrust_max_N")
        if not self.constrained and (
            self.objective == "fuel" or ft == "free" or self.thrust_min_N > 0
        ):
            raise ValueError("the fuel objective, a free flight time or a minimum thrust need "
                             "constrained=True")  # fmt: skip
        if int(self.steps) != self.steps or self.steps < 2:
            raise ValueError(f"steps must be an integer >= 2 (got {self.steps!r})")

    @property
    def params(self) -> LanderParams:
        """The lander parameters as a :class:`LanderParams` of float64 scalars."""
        return LanderParams(*(np.float64(v) for v in self.lander))

    def to_json(self) -> str:
        """JSON text that :meth:`from_json` reads back to an equal spec (Dask tasks)."""
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> DivertSpec:
        """Inverse of :meth:`to_json`."""
        d = json.loads(text)
        d["x0"] = tuple(d["x0"])
        d["lander"] = tuple(d["lander"])
        if d.get("t_bracket_s") is not None:
            d["t_bracket_s"] = tuple(d["t_bracket_s"])
        return cls(**d)


def site_grid(center_m: Any, half_width_m: Any, spacing_m: float) -> np.ndarray:
    """Sites of a square-cell grid centred on ``center_m`` (3,) [m]: x and y from
    ``center - k spacing`` to ``center + k spacing`` for every ``k spacing <= half_width``
    (``half_width_m`` one number or ``(hx, hy)`` [m]); z is the centre's. Shape ``(K, 3)``,
    x varying fastest (row-major in y)."""
    c = np.asarray(center_m, dtype=float).reshape(3)
    hw = np.broadcast_to(np.asarray(half_width_m, dtype=float), (2,))
    h = float(spacing_m)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(hw)) and math.isfinite(h)):
        raise ValueError("center_m, half_width_m and spacing_m must be finite")
    if not h > 0 or np.any(hw < 0):
        raise ValueError("need spacing_m > 0 and half_width_m >= 0")
    nx, ny = (int(math.floor(w / h + 1e-9)) for w in hw)
    if (2 * nx + 1) * (2 * ny + 1) > MAX_SITES:
        raise ValueError(
            f"the grid has {(2 * nx + 1) * (2 * ny + 1)} sites > {MAX_SITES}: widen spacing_m "
            "or narrow half_width_m"
        )
    gx = c[0] + h * np.arange(-nx, nx + 1)
    gy = c[1] + h * np.arange(-ny, ny + 1)
    xx, yy = np.meshgrid(gx, gy)
    return np.stack([xx.ravel(), yy.ravel(), np.full(xx.size, c[2])], axis=1)


# ----------------------------------------------------------------------------- one site


def site_solver(spec: DivertSpec) -> Callable[..., dict[str, jax.Array]]:
    """``solve(site (3,), x0 (7,), t0, t_go, thrust_max, bracket=None) -> dict of scalars``:
    one site's landing (traceable; ``x0`` [m, m/s, kg], ``t0`` and the flight time ``t_go``
    [s], the planning thrust limit [N] and the free flight-time ``bracket`` (2,) [s] may be
    traced values, e.g. a closed loop's decision state; the rest of ``spec`` is fixed).
    ``t_go`` is ignored with a free flight time; ``bracket=None`` is the spec's (given, or
    derived from ``spec.x0`` as for a single solve). The ``code`` is
    the table's status code (:data:`STATUS_NAMES`): a converged plan the vehicle cannot fly
    is ``infeasible`` (the checks of the single solves, see the module docstring)."""
    N = int(spec.steps)
    params = spec.params
    tol = jnp.array([spec.position_tol_m] * 3 + [spec.velocity_tol_mps] * 3)
    cut = jnp.array([0.0, 0.0, spec.cutoff_altitude_m])
    dry = float(spec.dry_mass_kg)

    def table_row(site, x0, res, code, ok_extra, tf, dual, path):
        xs = res.x
        fuel = xs[0, 6] - xs[-1, 6]
        peak = jnp.max(jnp.linalg.norm(res.u, axis=1) * xs[:-1, 6])
        ok = (code == _CONVERGED) & (fuel <= x0[6] - dry) & ok_extra(fuel, peak, xs)
        code = jnp.where((code == _CONVERGED) & ~ok, _INFEASIBLE, code)
        return {
            "code": code.astype(jnp.int32),
            "fuel_kg": fuel,
            "flight_time_s": tf,
            "peak_thrust_N": peak,
            "iterations": res.iterations.astype(jnp.int32),
            "dual_iterations": dual.astype(jnp.int32),
            "path_violation": path,
        }

    if not spec.constrained:
        core = make_guidance_core(int(spec.max_iterations), N)
        ug = jnp.tile(jnp.array([0.0, 0.0, 1e-6]), (N, 1))
        codes = _code_table(Status)

        def energy(site, x0, t0, tgo, tmax, bracket=None):
            del bracket
            res = core(t0, tgo, x0, ug, site, spec.cutoff_altitude_m, params, tol,
                       spec.vertical_touchdown, spec.vertical_weight,
                       spec.vertical_time_s)  # fmt: skip

            def flyable(fuel, peak, xs):  # softlanding.lunar.feasibility.infeasibility
                return (peak <= tmax) & jnp.isfinite(fuel) & (jnp.min(xs[:, 2] - site[2]) >= -1e-6)

            code = codes[jnp.clip(res.status, 0, codes.size - 1)]
            return table_row(site, x0, res, code, flyable, jnp.asarray(tgo, jnp.float64),
                             jnp.int32(0), jnp.zeros(3))  # fmt: skip

        return energy

    cp = descent_problem(spec.objective)
    point, glide = spec.pointing_limit_deg, spec.glide_slope_deg
    cosp = -1.0 if point is None else math.cos(math.radians(point))
    tan_glide = 0.0 if glide is None else math.tan(math.radians(glide))
    vmax = math.inf if spec.max_speed_mps is None else float(spec.max_speed_mps)
    u_hover = jnp.array([0.0, 0.0, float(params.surface_gravity_mps2)])
    path_tol = jnp.array([spec.position_tol_m, spec.position_tol_m, spec.velocity_tol_mps])
    codes = _code_table(CStatus)

    def dparams(site: jax.Array, tmax: Any) -> DescentParams:
        return DescentParams(
            lander=params,
            thrust_min_N=np.float64(spec.thrust_min_N),
            thrust_max_N=jnp.asarray(tmax, jnp.float64),
            site_m=site,
            tan_glide=np.float64(tan_glide),
            max_speed_mps=np.float64(vmax),
        )

    if spec.flight_time_s == "free":
        lo, hi = spec.t_bracket_s or flight_time_bracket(
            spec.x0, spec.dry_mass_kg, spec.thrust_min_N, spec.thrust_max_N, spec.lander[0]
        )
        search = make_free_time_solve(cp, DEFAULT_OPTIONS, N)

        def solve(site, x0, t0, tgo, tmax, bracket=None):
            del tgo
            b = jnp.array([lo, hi]) if bracket is None else jnp.asarray(bracket)
            out = search(t0, b[0], b[1], x0,
                         jnp.concatenate([site + cut, jnp.zeros(3)]), np.float64(1.0),
                         dparams(site, tmax), tol, np.float64(cosp), u_hover,
                         path_tol)  # fmt: skip
            return out.result

    else:
        one = make_constrained_solve(cp, DEFAULT_OPTIONS)
        ug = jnp.tile(u_hover, (N, 1))

        def solve(site, x0, t0, tgo, tmax, bracket=None):
            del bracket
            t_grid = t0 + jnp.linspace(0.0, 1.0, N + 1) * tgo
            return one(t_grid, x0, ug, jnp.concatenate([site + cut, jnp.zeros(3)]),
                       jnp.ones(N), dparams(site, tmax), tol, np.float64(cosp),
                       path_tol)  # fmt: skip

    def constrained(site, x0, t0, tgo, tmax, bracket=None):
        res = solve(site, x0, t0, tgo, tmax, bracket)
        path = res.path_violation
        scale_h = jnp.maximum(x0[2] - site[2], 1.0)

        def within_path_limits(fuel, peak, xs):  # softlanding.lunar.descent.solve_descent
            ok = path[0] <= PATH_RTOL * scale_h
            if spec.glide_slope_deg is not None:
                ok &= path[1] <= PATH_RTOL * scale_h
            if spec.max_speed_mps is not None:
                ok &= path[2] <= PATH_RTOL * spec.max_speed_mps
            return ok

        code = codes[jnp.clip(res.status, 0, codes.size - 1)]
        return table_row(site, x0, res, code, within_path_limits, res.flight_time,
                         res.dual_iterations, path)  # fmt: skip

    return constrained


def program_key(spec: DivertSpec) -> DivertSpec:
    """``spec`` with its runtime values (state, start time, flight time, planning thrust
    limit, free flight-time bracket) set to fixed stand-in values: the key of the compiled
    chunk, so that one program serves a new state (a hazard-detection loop calling the map at every
    cycle compiles once)."""
    return dataclasses.replace(
        spec,
        x0=(0.0,) * 6 + (spec.dry_mass_kg + 1.0,),
        t0_s=0.0,
        flight_time_s="free" if spec.flight_time_s == "free" else 1.0,
        thrust_max_N=spec.thrust_min_N + 1.0,
        t_bracket_s=None,
    )


def runtime_args(spec: DivertSpec) -> tuple[np.ndarray, ...]:
    """The runtime arguments of the compiled chunk for ``spec``: ``x0`` (7,), ``t0``, the
    flight time (0 when free), the thrust limit and the free flight-time bracket (2,)."""
    free = spec.flight_time_s == "free"
    bracket = spec.t_bracket_s or (
        flight_time_bracket(spec.x0, spec.dry_mass_kg, spec.thrust_min_N, spec.thrust_max_N,
                            spec.lander[0]) if free else (0.0, 0.0)
    )  # fmt: skip
    return (
        np.asarray(spec.x0, dtype=np.float64),
        np.float64(spec.t0_s),
        np.float64(0.0 if free else spec.flight_time_s),
        np.float64(spec.thrust_max_N),
        np.asarray(bracket, dtype=np.float64),
    )


# ----------------------------------------------------------------------------- chunks


@functools.lru_cache(maxsize=16)
def chunk_function(spec: DivertSpec, batching: str, devices: int) -> Callable[..., Any]:
    """The jitted chunk call ``(sites (B, 3), *runtime_args) -> dict of (B,) arrays`` (``B`` a
    multiple of ``devices``) of a :func:`program_key` spec, cached; see "Batching" in the
    module docstring."""
    if batching not in ("map", "vmap"):
        raise ValueError(f"batching must be 'map' or 'vmap' (got {batching!r})")
    solve = site_solver(spec)

    def shard(sites: jax.Array, *runtime: jax.Array) -> dict[str, jax.Array]:
        def kernel(site: jax.Array) -> dict[str, jax.Array]:
            return solve(site, *runtime)

        if batching == "vmap":
            return jax.vmap(kernel)(sites)
        return jax.lax.map(kernel, sites)

    if devices == 1:
        return jax.jit(shard)
    mesh = Mesh(np.array(jax.devices()[:devices]), ("sites",))
    rep = (P(),) * 5  # the runtime arguments, the same on every device
    return jax.jit(
        jax.shard_map(
            shard, mesh=mesh, in_specs=(P("sites"), *rep), out_specs=P("sites"), check_vma=False
        )  # fmt: skip
    )


def _padded(sites: np.ndarray, size: int) -> np.ndarray:
    """``sites`` padded to ``size`` rows by repeating the last one."""
    n = sites.shape[0]
    return np.concatenate([sites, np.repeat(sites[-1:], size - n, axis=0)]) if size > n else sites


def solve_chunk(
    spec: DivertSpec, sites: np.ndarray, chunk_size: int, batching: str = "map", devices: int = 1
) -> dict[str, np.ndarray]:
    """Solve at most ``chunk_size`` sites (``(n, 3)`` [m]) in one compiled call; returns the
    raw per-site arrays (length n) of the kernel."""
    n = sites.shape[0]
    size = _chunk_rows(chunk_size, devices)
    if not 0 < n <= size:
        raise ValueError(f"need 1..{size} sites in a chunk, got {n}")
    fn = compiled_chunk(program_key(spec), size, batching, devices)
    raw = jax.device_get(fn(_padded(sites, size), *runtime_args(spec)))
    return {k: np.asarray(v)[:n] for k, v in raw.items()}


def _chunk_rows(chunk_size: int, devices: int) -> int:
    """Rows of a compiled chunk: ``chunk_size`` rounded up to a multiple of ``devices``."""
    return -(-int(chunk_size) // devices) * devices


@functools.lru_cache(maxsize=16)
def compiled_chunk(spec: DivertSpec, rows: int, batching: str, devices: int) -> Any:
    """The chunk call of a :func:`program_key` spec compiled ahead of time for ``rows`` sites
    (cached)."""
    f64 = jnp.float64
    example = (jax.ShapeDtypeStruct((int(rows), 3), f64), jax.ShapeDtypeStruct((7,), f64),
               *(jax.ShapeDtypeStruct((), f64),) * 3, jax.ShapeDtypeStruct((2,), f64))  # fmt: skip
    return chunk_function(spec, batching, devices).lower(*example).compile()


def compile_chunk(spec: DivertSpec, chunk_size: int, batching: str, devices: int) -> float:
    """Compile the chunk call ahead of time (if not yet); returns the seconds it took."""
    t0 = time.perf_counter()
    compiled_chunk(program_key(spec), _chunk_rows(chunk_size, devices), batching, devices)
    return time.perf_counter() - t0


def chunk_task(
    spec_json: str, sites: np.ndarray, chunk_size: int, batching: str
) -> tuple[dict[str, np.ndarray], dict[str, str]]:
    """A Dask task: one chunk on a worker (one device; the spec travels as JSON). Returns the
    raw arrays and :func:`~softlanding.core.runtime.library_versions`, so the client can
    refuse results of other code."""
    import softlanding

    softlanding.configure()  # float64 and the XLA set-up in a worker process
    spec = DivertSpec.from_json(spec_json)
    return solve_chunk(spec, np.asarray(sites), chunk_size, batching), library_versions()


# ----------------------------------------------------------------------------- the map


@dataclass(frozen=True)
class DivertMap:
    """A solved map: ``table`` (pandas DataFrame, :data:`COLUMNS`, one row per site, in the
    order of the sites given) and its timings [s]: ``compile_s`` (ahead-of-time compilation
    of the chunk call; 0 on Dask, where the workers compile), ``solve_s`` (the chunks, after
    compilation), ``chunks``."""

    spec: DivertSpec
    table: Any
    compile_s: float
    solve_s: float
    chunks: int
    chunk_size: int
    batching: str
    devices: int

    @property
    def sites(self) -> int:
        """Number of sites."""
        return len(self.table)

    def cheapest(self, mask: Any = None) -> int | None:
        """Row index of the feasible site of least propellant (among ``mask`` rows when
        given, a boolean array over the rows), or None when there is none."""
        ok = self.table["feasible"].to_numpy()
        if mask is not None:
            ok = ok & np.asarray(mask, dtype=bool)
        if not ok.any():
            return None
        fuel = np.where(ok, self.table["fuel_kg"].to_numpy(), np.inf)
        return int(np.argmin(fuel))


def _table(sites: np.ndarray, raw: dict[str, np.ndarray]) -> Any:
    import pandas as pd

    code = np.asarray(raw["code"], dtype=np.int64)
    ok = code == _CONVERGED

    def where_ok(name: str) -> np.ndarray:
        return np.where(ok, np.asarray(raw[name], dtype=float), np.nan)

    return pd.DataFrame(
        {
            "x_m": sites[:, 0],
            "y_m": sites[:, 1],
            "z_m": sites[:, 2],
            "status": np.asarray(STATUS_NAMES, dtype=object)[code],
            "status_code": code.astype(np.int32),
            "feasible": ok,
            "fuel_kg": where_ok("fuel_kg"),
            "flight_time_s": where_ok("flight_time_s"),
            "peak_thrust_N": where_ok("peak_thrust_N"),
            "iterations": np.asarray(raw["iterations"], dtype=np.int32),
            "dual_iterations": np.asarray(raw["dual_iterations"], dtype=np.int32),
        }
    )


def check_sites(sites_m: Any, spec: DivertSpec) -> np.ndarray:
    """``sites_m`` as a finite ``(K, 3)`` float array with ``1 <= K <= MAX_SITES``, each below
    the divert state by at least the cut-off height; ValueError naming the problem."""
    s = np.asarray(sites_m, dtype=float)
    if s.ndim != 2 or s.shape[1] != 3:
        raise ValueError(f"sites_m must have shape (K, 3) (got {s.shape})")
    if s.shape[0] == 0:
        raise ValueError("sites_m is empty: give at least one site")
    if s.shape[0] > MAX_SITES:
        raise ValueError(f"sites_m has {s.shape[0]} sites > {MAX_SITES}")
    if not np.all(np.isfinite(s)):
        raise ValueError("sites_m must be finite")
    top = float(np.max(s[:, 2])) + spec.cutoff_altitude_m
    if spec.x0[2] < top:
        raise ValueError(
            f"x0[2] (altitude) = {spec.x0[2]:g} m is below the highest site plus the cut-off "
            f"height ({top:g} m)"
        )
    return s


def divert_map(
    spec: DivertSpec,
    sites_m: Any,
    chunk_size: int = 256,
    batching: str = "map",
    devices: int | None = None,
    client: Any = None,
    progress: Callable[[int, int], Any] | None = None,
) -> DivertMap:
    """Solve the landing of ``spec`` to every site of ``sites_m`` ``(K, 3)`` [m, site frame].

    Parameters
    ----------
    chunk_size : sites per compiled call (rounded up to a multiple of ``devices``).
    batching : ``"map"`` (sites one after the other inside the compiled call, the CPU
        default) or ``"vmap"`` (one ``jax.vmap`` batch per device shard).
    devices : host devices a chunk is split over (default: all of them, at most
        ``chunk_size``).
    client : a ``distributed.Client``: the chunks run as Dask tasks on its workers (one
        device each) instead of in this process.
    progress : called as ``progress(sites_done, sites_total)`` after each chunk.

    Returns
    -------
    DivertMap
        The table (one row per site, in order) and timings. Sites that are not reachable have
        a status other than ``converged`` and NaN fuel; nothing is raised for them.
    """
    sites = check_sites(sites_m, spec)
    if isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
        raise ValueError(f"chunk_size must be an integer >= 1 (got {chunk_size!r})")
    if batching not in ("map", "vmap"):
        raise ValueError(f"batching must be 'map' or 'vmap' (got {batching!r})")
    K = sites.shape[0]
    # fewer sites than a chunk: the next power of two (a caller whose site count varies from
    # call to call compiles a handful of programs, not one per count)
    chunk_size = min(int(chunk_size), 1 << max(K - 1, 0).bit_length())
    n_dev = len(jax.devices())
    d = n_dev if devices is None else int(devices)
    if not 1 <= d <= n_dev:
        raise ValueError(f"devices must be in [1, {n_dev}] (got {devices!r})")
    d = min(d, chunk_size)
    starts = list(range(0, K, chunk_size))
    parts: list[dict[str, np.ndarray]] = [{}] * len(starts)
    compile_s = 0.0
    t0 = time.perf_counter()
    done = 0
    if client is None:
        compile_s = compile_chunk(spec, chunk_size, batching, d)
        t0 = time.perf_counter()
        for j, s in enumerate(starts):
            parts[j] = solve_chunk(spec, sites[s : s + chunk_size], chunk_size, batching, d)
            done += parts[j]["code"].shape[0]
            if progress is not None:
                progress(done, K)
    else:
        from distributed import as_completed

        text = spec.to_json()
        mine = library_versions()
        futures = {
            client.submit(chunk_task, text, sites[s : s + chunk_size], chunk_size, batching,
                          pure=False): j
            for j, s in enumerate(starts)
        }  # fmt: skip
        try:
            with client.as_current():
                for fut in as_completed(list(futures)):
                    j = futures[fut]
                    parts[j], theirs = fut.result()
                    if theirs != mine:
                        raise RuntimeError(
                            f"a Dask worker runs other versions ({theirs}) than this process "
                            f"({mine}); install the same versions on the workers"
                        )
                    done += parts[j]["code"].shape[0]
                    if progress is not None:
                        progress(done, K)
        finally:
            for fut in futures:
                fut.cancel()
    solve_s = time.perf_counter() - t0
    raw = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    return DivertMap(
        spec=spec,
        table=_table(sites, raw),
        compile_s=compile_s,
        solve_s=solve_s,
        chunks=len(starts),
        chunk_size=chunk_size,
        batching=batching,
        devices=d if client is None else 1,
    )
