"""Constrained G-MPSP (softlanding.gmpsp.constrained): limiting cases and input checks."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from softlanding.gmpsp import Options, Problem, solve
from softlanding.gmpsp.constrained import (
    ConstrainedProblem,
    COptions,
    CStatus,
    jitted_constrained,
)
from softlanding.lunar.model import dynamics, make_params, position_velocity

PROBLEM = Problem(dynamics=dynamics, output=position_velocity, substeps=1)
X0 = np.array([0.0, 0.0, 200.0, 5.0, -5.0, 5.0, 523.5])
Y = np.array([100.0, 20.0, 2.0, 0.0, 0.0, 0.0])
N = 60
T = np.linspace(0.0, 54.0, N + 1)
U0 = np.tile([0.0, 0.0, 1e-6], (N, 1))
TOL = np.full(6, 1e-7)


def _loose(t, x, p):
    return 0.0, 1e6  # bounds far outside the optimum: inactive


@pytest.mark.parametrize("gravity", ["uniform", "central"])
@pytest.mark.parametrize("bounds", [None, _loose])
def test_energy_without_active_limits_reduces_to_unconstrained_solver(gravity, bounds):
    params = make_params(315.0, gravity)
    ref = solve(PROBLEM, T, X0, U0, Y, np.ones(3), params, tol=1e-7, options=Options())
    assert ref.converged
    cp = ConstrainedProblem(PROBLEM, control_bounds=bounds, pointing_axis=(0.0, 0.0, 1.0),
                            objective="energy")  # fmt: skip
    res = jitted_constrained(cp, COptions())(T, X0, U0, Y, np.ones(N), params, TOL, -1.0)
    assert int(res.status) == CStatus.CONVERGED
    np.testing.assert_allclose(np.asarray(res.u), np.asarray(ref.u), atol=1e-6)
    np.testing.assert_allclose(float(res.cost), float(ref.cost), rtol=1e-8)
    assert float(res.pointing_violation) == 0.0


def test_inactive_pointing_cone_changes_nothing():
    params = make_params(315.0, "uniform")
    cp = ConstrainedProblem(PROBLEM, pointing_axis=(0.0, 0.0, 2.0), objective="energy")
    f = jitted_constrained(cp, COptions())
    free = f(T, X0, U0, Y, np.ones(N), params, TOL, -1.0)
    wide = f(T, X0, U0, Y, np.ones(N), params, TOL, np.cos(np.radians(60.0)))
    np.testing.assert_allclose(np.asarray(wide.u), np.asarray(free.u), atol=1e-9)
    # a tight cone binds: the energy grows and the tilt stays within the cone
    tight = f(T, X0, U0, Y, np.ones(N), params, TOL, np.cos(np.radians(15.0)))
    assert int(tight.status) == CStatus.CONVERGED
    u = np.asarray(tight.u)
    tilt = np.degrees(np.arctan2(np.linalg.norm(u[:, :2], axis=1), u[:, 2]))
    assert tilt.max() <= 15.0 + 1e-6 and float(tight.cost) > float(free.cost)


def test_problem_checks():
    with pytest.raises(ValueError, match="objective"):
        ConstrainedProblem(PROBLEM, objective="time")
    with pytest.raises(ValueError, match="control bounds"):
        ConstrainedProblem(PROBLEM, objective="fuel")
    with pytest.raises(ValueError, match="pointing_axis"):
        ConstrainedProblem(PROBLEM, pointing_axis=(0.0, 0.0, 0.0), objective="energy")
    with pytest.raises(ValueError, match="kappa"):
        COptions(kappa_final=2.0)


# --- enforced path constraints ---------------------------------------------------------------


def _dint(t, x, u, p):
    """Double integrator, x = (position [m], velocity [m/s]), u = acceleration [m/s^2]."""
    del t, p
    return jnp.stack([x[1], u[0]])


def _dint_out(x, p):
    del p
    return x


def _speed_limit(t, x, p):
    del t
    return jnp.stack([p - x[1]])


DINT = ConstrainedProblem(
    Problem(dynamics=_dint, output=_dint_out, substeps=1),
    path_constraints=_speed_limit,
    objective="energy",
)


def _slsqp_reference(t, vmax):
    """The same discrete problem by SciPy's SLSQP (an independent solver): the ZOH double
    integrator is linear in the controls, minimise sum u_k^2 dt_k to (1, 0) with v_k <= vmax."""
    from scipy.optimize import minimize

    dt = np.diff(t)
    n = dt.size

    # x_{k+1} = A_k x_k + b_k u_k, exact for the ZOH double integrator
    def states(u):
        x = np.zeros((n + 1, 2))
        for k in range(n):
            x[k + 1] = [x[k, 0] + x[k, 1] * dt[k] + 0.5 * u[k] * dt[k] ** 2, x[k, 1] + u[k] * dt[k]]
        return x

    cons = [
        {"type": "eq", "fun": lambda u: states(u)[-1] - np.array([1.0, 0.0])},
        {"type": "ineq", "fun": lambda u: vmax - states(u)[1:-1, 1]},
    ]
    res = minimize(lambda u: np.sum(u**2 * dt), np.zeros(n), constraints=cons, method="SLSQP",
                   options={"ftol": 1e-14, "maxiter": 500})  # fmt: skip
    assert res.success, res.message
    return res.x, states(res.x)


@pytest.mark.parametrize("vmax", [1.2, 1.05])
def test_speed_limit_is_enforced_and_matches_an_independent_solver(vmax):
    # rest to rest over 1 m in 1 s: the unconstrained energy optimum peaks at 1.5 m/s
    n = 24
    t = np.linspace(0.0, 1.0, n + 1)
    f = jitted_constrained(DINT, COptions())
    x0, y = np.zeros(2), np.array([1.0, 0.0])
    res = f(t, x0, np.zeros((n, 1)), y, np.ones(n), np.float64(vmax), np.full(2, 1e-9), -1.0,
            np.array([1e-9]))  # fmt: skip
    assert int(res.status) == CStatus.CONVERGED
    free = f(t, x0, np.zeros((n, 1)), y, np.ones(n), np.float64(10.0), np.full(2, 1e-9), -1.0)
    assert float(free.cost) < float(res.cost)  # the limit binds
    u_ref, x_ref = _slsqp_reference(t, vmax)
    v = np.asarray(res.x)[:, 1]
    assert v.max() <= vmax + 1e-8 and v.max() >= vmax - 1e-8
    assert float(res.path_violation[0]) <= 1e-8
    np.testing.assert_allclose(np.asarray(res.u)[:, 0], u_ref, atol=1e-4)
    np.testing.assert_allclose(float(res.cost), np.sum(u_ref**2 * np.diff(t)), rtol=1e-6)


def test_path_rows_zero_only_reports_the_violation():
    n = 24
    t = np.linspace(0.0, 1.0, n + 1)
    f = jitted_constrained(DINT, COptions(path_rows=0))
    res = f(t, np.zeros(2), np.zeros((n, 1)), np.array([1.0, 0.0]), np.ones(n), np.float64(1.2),
            np.full(2, 1e-9), -1.0)  # fmt: skip
    assert int(res.status) == CStatus.CONVERGED
    assert float(res.path_violation[0]) == pytest.approx(0.3, abs=0.02)  # 1.5 - 1.2 m/s


def test_infeasible_path_limit_is_reported():
    # 1 m in 1 s needs a mean speed of 1 m/s: a 0.9 m/s limit admits no plan
    n = 24
    t = np.linspace(0.0, 1.0, n + 1)
    f = jitted_constrained(DINT, COptions())
    res = f(t, np.zeros(2), np.zeros((n, 1)), np.array([1.0, 0.0]), np.ones(n), np.float64(0.9),
            np.full(2, 1e-9), -1.0)  # fmt: skip
    assert int(res.status) == CStatus.INFEASIBLE


def test_path_rows_option_is_checked():
    with pytest.raises(ValueError, match="path_rows"):
        COptions(path_rows=-1)


@pytest.mark.parametrize("n", [1, 2, 3, 64, 100, 301])
def test_tree_sum_is_the_sum_over_the_leading_axis(n):
    from softlanding.gmpsp.constrained import _tree_sum

    x = np.random.default_rng(n).normal(size=(n, 6, 3))
    np.testing.assert_allclose(np.asarray(_tree_sum(jnp.asarray(x))), x.sum(axis=0), rtol=1e-13,
                               atol=1e-13)  # fmt: skip
