r"""Classic optimal-control problems from the literature, posed for G-MPSP and for IPOPT.

Each :class:`ClassicProblem` is a fixed-final-time, control-energy problem with a hard
terminal output (the class :mod:`softlanding.gmpsp.solver` solves)::

    min  sum_k u_k^T R u_k dt      s.t.  x_{k+1} = RK4(f, x_k, u_k, dt),  x_0 given,
                                         x_N[output_index] = y*

on a uniform grid of ``steps`` intervals, one RK4 step per interval, zero-order-hold control.
The right-hand side is written once, ``rhs(x, u, p, lib)`` returning a list of expressions,
where ``lib`` supplies ``sin``/``cos``/``sqrt``: :data:`JNP` for the JAX solver and CasADi
for the IPOPT peer (:mod:`softlanding.baselines.casadi_ocp`), so both solve the same
discrete problem. ``guess`` is the naive initial control (zero or constant), held on every
interval.

Where the source poses another cost (minimum time, maximum radius) or control bounds, the
energy version here keeps the source's dynamics, parameters and boundary conditions and says
what it changes (``note``); bounds, free final time and other costs are issue 13's.

Problems (all SI unless the source is normalised):

* ``pendulum``: damped pendulum swing-up, hanging to inverted in 2 s (Kelly 2017, §2's
  pendulum family; damping 0.1 1/s as this package's solver tests).
* ``cartpole``: cart-pole swing-up, Kelly (2017) §6 / Appendix E: cart 1 kg, pole 0.3 kg,
  0.5 m, g = 9.81 m/s^2, T = 2 s, cart moves d = 1 m, N = 100; Kelly's force bound 20 N is
  dropped (energy optimum without bounds).
* ``unicycle``: unicycle with acceleration and turn-rate controls parking 1 m sideways
  (parallel parking, LaValle 2006 §13.1.2.1 and §15.5), T = 3 s, N = 100, from rest to rest.
* ``zermelo``: Zermelo's navigation in a linear shear current ``w = V y / h`` (Bryson & Ho
  1975, §2.7, problem 2.7.1's current), constant speed through the water, heading as control;
  fixed time with a minimum-steering cost ``int theta^2 dt`` instead of minimum time.
* ``orbit``: low-thrust orbit raising in polar coordinates (Bryson & Ho 1975, §2.5, normalised
  units ``mu = r_0 = 1``, t_f = 3.32); acceleration controls ``(a_r, a_theta)`` with an
  energy cost and a circular target orbit at r = 1.5 instead of a maximum radius at constant
  thrust.
* ``arm``: planar two-link arm with point masses at the link ends (Lynch & Park 2017, Modern
  Robotics §8.1.1, eq. 8.9-8.10, m = 1 kg, L = 1 m, g = 9.81 m/s^2), from hanging straight
  down to horizontal in 2 s, torque controls.
* ``dubins``: Dubins-like U-turn at constant speed 1 m/s, turn-rate control (Dubins 1957;
  LaValle 2006 §13.1.2), from heading 0 to heading pi 2 m to the left in 4 s.

References
----------
Kelly, M. (2017). An introduction to trajectory optimization: how to do your own direct
collocation. SIAM Review 59(4), 849-904.
Bryson, A. E., Ho, Y.-C. (1975). Applied Optimal Control. Hemisphere.
LaValle, S. M. (2006). Planning Algorithms. Cambridge University Press.
Lynch, K. M., Park, F. C. (2017). Modern Robotics. Cambridge University Press.
Dubins, L. E. (1957). On curves of minimal length with a constraint on average curvature.
American Journal of Mathematics 79(3), 497-516.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import jax.numpy as jnp
import numpy as np

from softlanding.gmpsp.solver import Options, Problem, Result, solve

JNP = SimpleNamespace(sin=jnp.sin, cos=jnp.cos, sqrt=jnp.sqrt)
"""The math namespace for the JAX form of a right-hand side."""


@dataclass(frozen=True, eq=False)
class ClassicProblem:
    """A fixed-time energy-optimal problem with a hard terminal output (see module docstring).

    Attributes
    ----------
    name, title, source, note : str
        Short key, one-line title, citation, what differs from the source.
    rhs : callable
        ``rhs(x, u, p, lib) -> list`` of the ``n`` state derivatives; ``lib`` has ``sin``,
        ``cos``, ``sqrt``.
    params : tuple of float
        ``p`` passed to ``rhs``.
    x0 : (n,) initial state; y_target : (p,) terminal value of ``x[output_index]``.
    output_index : tuple of int, the constrained state components.
    t_final : float, final time; steps : int, intervals ``N``.
    R : (m,) diagonal control weight; guess : (m,) constant initial control.
    tol : float, absolute terminal tolerance (state units).
    """

    name: str
    title: str
    source: str
    note: str
    rhs: Callable[..., list]
    params: tuple[float, ...]
    x0: tuple[float, ...]
    y_target: tuple[float, ...]
    output_index: tuple[int, ...]
    t_final: float
    steps: int
    R: tuple[float, ...]
    guess: tuple[float, ...]
    tol: float = 1e-8
    problem: Problem = field(init=False, repr=False)

    def __post_init__(self) -> None:
        idx = np.asarray(self.output_index)
        rhs = self.rhs

        def dynamics(t: Any, x: jnp.ndarray, u: jnp.ndarray, p: Any) -> jnp.ndarray:
            return jnp.stack(rhs(x, u, p, JNP))

        def output(x: jnp.ndarray, p: Any) -> jnp.ndarray:
            return x[idx]

        object.__setattr__(self, "problem", Problem(dynamics=dynamics, output=output))

    @property
    def n(self) -> int:
        """State dimension."""
        return len(self.x0)

    @property
    def m(self) -> int:
        """Control dimension."""
        return len(self.R)

    def grid(self) -> np.ndarray:
        """Uniform time grid ``(N + 1,)``."""
        return np.linspace(0.0, self.t_final, self.steps + 1)

    def u_guess(self) -> np.ndarray:
        """Naive initial control ``(N, m)``: ``guess`` on every interval."""
        return np.tile(np.asarray(self.guess, dtype=float), (self.steps, 1))

    def solve(self, options: Options | None = None, u_guess: Any = None) -> Result:
        """Solve with G-MPSP from the naive guess (or ``u_guess``); by default with the
        exact Hessian and at most 50 iterations (``Options(max_iterations=50,
        hessian="exact")``), which solves every problem of the suite."""
        opts = options if options is not None else Options(max_iterations=50, hessian="exact")
        return solve(
            self.problem,
            self.grid(),
            np.asarray(self.x0, dtype=float),
            self.u_guess() if u_guess is None else u_guess,
            np.asarray(self.y_target, dtype=float),
            np.asarray(self.R, dtype=float),
            jnp.asarray(self.params, dtype=jnp.float64),
            self.tol,
            opts,
        )


# ----------------------------------------------------------------------------- right-hand sides


def _pendulum(x: Any, u: Any, p: Any, lib: Any) -> list:
    g_over_l, c = p[0], p[1]
    return [x[1], -g_over_l * lib.sin(x[0]) - c * x[1] + u[0]]


def _cartpole(x: Any, u: Any, p: Any, lib: Any) -> list:
    # Kelly (2017) eqs. (6.1)-(6.2): q1 cart position, q2 pole angle (0 hanging down)
    m1, m2, ell, g = p[0], p[1], p[2], p[3]
    s, c = lib.sin(x[1]), lib.cos(x[1])
    den = m1 + m2 * (1.0 - c * c)
    q1dd = (ell * m2 * s * x[3] * x[3] + u[0] + m2 * g * c * s) / den
    q2dd = -(ell * m2 * c * s * x[3] * x[3] + u[0] * c + (m1 + m2) * g * s) / (ell * den)
    return [x[2], x[3], q1dd, q2dd]


def _unicycle(x: Any, u: Any, p: Any, lib: Any) -> list:
    # state (x, y, heading, speed), control (acceleration, turn rate)
    return [x[3] * lib.cos(x[2]), x[3] * lib.sin(x[2]), u[1], u[0]]


def _zermelo(x: Any, u: Any, p: Any, lib: Any) -> list:
    # Bryson & Ho §2.7: x' = V cos(theta) + w(y), y' = V sin(theta), w = V y / h
    V, h = p[0], p[1]
    return [V * lib.cos(u[0]) + V * x[1] / h, V * lib.sin(u[0])]


def _orbit(x: Any, u: Any, p: Any, lib: Any) -> list:
    # Bryson & Ho §2.5 in polar coordinates: r, radial velocity, tangential velocity
    mu = p[0]
    r, vr, vt = x[0], x[1], x[2]
    return [vr, vt * vt / r - mu / (r * r) + u[0], -vr * vt / r + u[1]]


def _arm(x: Any, u: Any, p: Any, lib: Any) -> list:
    # Lynch & Park (2017) eqs. (8.9)-(8.10): 2R arm, point masses at the link ends,
    # joint angles from the horizontal x axis, gravity along -y
    m1, m2, L1, L2, g = p[0], p[1], p[2], p[3], p[4]
    q1, q2, w1, w2 = x[0], x[1], x[2], x[3]
    c2, s2 = lib.cos(q2), lib.sin(q2)
    M11 = m1 * L1 * L1 + m2 * (L1 * L1 + 2.0 * L1 * L2 * c2 + L2 * L2)
    M12 = m2 * (L1 * L2 * c2 + L2 * L2)
    M22 = m2 * L2 * L2
    c1 = -m2 * L1 * L2 * s2 * (2.0 * w1 * w2 + w2 * w2)
    c2v = m2 * L1 * L2 * w1 * w1 * s2
    g1 = (m1 + m2) * L1 * g * lib.cos(q1) + m2 * g * L2 * lib.cos(q1 + q2)
    g2 = m2 * g * L2 * lib.cos(q1 + q2)
    b1 = u[0] - c1 - g1
    b2 = u[1] - c2v - g2
    det = M11 * M22 - M12 * M12
    return [w1, w2, (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det]


def _dubins(x: Any, u: Any, p: Any, lib: Any) -> list:
    V = p[0]
    return [V * lib.cos(x[2]), V * lib.sin(x[2]), u[0]]


PI = float(np.pi)

PROBLEMS: dict[str, ClassicProblem] = {
    p.name: p
    for p in (
        ClassicProblem(
            name="pendulum",
            title="pendulum swing-up",
            source="Kelly (2017), SIAM Review 59(4) (pendulum family of §2 and §6)",
            note="damped (c = 0.1 1/s), g/l = 9.81 1/s^2, no torque bound",
            rhs=_pendulum,
            params=(9.81, 0.1),
            x0=(0.0, 0.0),
            y_target=(PI, 0.0),
            output_index=(0, 1),
            t_final=2.0,
            steps=60,
            R=(1.0,),
            guess=(0.0,),
        ),
        ClassicProblem(
            name="cartpole",
            title="cart-pole swing-up",
            source="Kelly (2017), SIAM Review 59(4), §6 and Appendix E (eqs. 6.1-6.2)",
            note="Kelly's parameters and boundary conditions; force bound 20 N dropped",
            rhs=_cartpole,
            params=(1.0, 0.3, 0.5, 9.81),
            x0=(0.0, 0.0, 0.0, 0.0),
            y_target=(1.0, PI, 0.0, 0.0),
            output_index=(0, 1, 2, 3),
            t_final=2.0,
            steps=100,
            R=(1.0,),
            guess=(0.0,),
        ),
        ClassicProblem(
            name="unicycle",
            title="unicycle parking 1 m sideways",
            source="LaValle (2006), Planning Algorithms, §13.1.2.1 (second-order unicycle), "
            "§15.5 (parallel parking)",
            note="from rest to rest, heading 0 at both ends, controls acceleration and turn rate",
            rhs=_unicycle,
            params=(),
            x0=(0.0, 0.0, 0.0, 0.0),
            y_target=(0.0, 1.0, 0.0, 0.0),
            output_index=(0, 1, 2, 3),
            t_final=3.0,
            steps=100,
            R=(1.0, 1.0),
            guess=(0.0, 0.0),
        ),
        ClassicProblem(
            name="zermelo",
            title="Zermelo's navigation in a linear shear current",
            source="Bryson & Ho (1975), Applied Optimal Control, §2.7 (current w = V y / h)",
            note="V = 1 m/s, h = 1 m, reach (3, 1) m in 3 s; minimum steering "
            "int theta^2 dt instead of minimum time",
            rhs=_zermelo,
            params=(1.0, 1.0),
            x0=(0.0, 0.0),
            y_target=(3.0, 1.0),
            output_index=(0, 1),
            t_final=3.0,
            steps=100,
            R=(1.0,),
            guess=(0.0,),
        ),
        ClassicProblem(
            name="orbit",
            title="low-thrust orbit raising, polar coordinates",
            source="Bryson & Ho (1975), Applied Optimal Control, §2.5 (normalised mu = r0 = 1, "
            "t_f = 3.32)",
            note="acceleration controls with an energy cost, to a circular orbit at r = 1.5 "
            "(source: maximum radius at constant thrust)",
            rhs=_orbit,
            params=(1.0,),
            x0=(1.0, 0.0, 1.0),
            y_target=(1.5, 0.0, float(np.sqrt(1.0 / 1.5))),
            output_index=(0, 1, 2),
            t_final=3.32,
            steps=100,
            R=(1.0, 1.0),
            guess=(0.0, 0.0),
        ),
        ClassicProblem(
            name="arm",
            title="two-link arm, hanging to horizontal",
            source="Lynch & Park (2017), Modern Robotics, §8.1.1 (eqs. 8.9-8.10)",
            note="m1 = m2 = 1 kg, L1 = L2 = 1 m, g = 9.81 m/s^2, 2 s, torque controls",
            rhs=_arm,
            params=(1.0, 1.0, 1.0, 1.0, 9.81),
            x0=(-PI / 2.0, 0.0, 0.0, 0.0),
            y_target=(0.0, 0.0, 0.0, 0.0),
            output_index=(0, 1, 2, 3),
            t_final=2.0,
            steps=100,
            R=(1.0, 1.0),
            guess=(0.0, 0.0),
        ),
        ClassicProblem(
            name="dubins",
            title="Dubins-like U-turn at constant speed",
            source="Dubins (1957), Am. J. Math. 79(3); LaValle (2006), §13.1.2",
            note="V = 1 m/s, to (0, 2) m heading pi in 4 s; turn-rate energy cost instead of "
            "shortest path",
            rhs=_dubins,
            params=(1.0,),
            x0=(0.0, 0.0, 0.0),
            y_target=(0.0, 2.0, PI),
            output_index=(0, 1, 2),
            t_final=4.0,
            steps=100,
            R=(1.0,),
            guess=(0.0,),
        ),
    )
}
"""The suite, by name."""


def names() -> Sequence[str]:
    """Names of the problems in the suite."""
    return tuple(PROBLEMS)
