"""Constrained powered descent (issue 13): G-MPSP with thrust bounds, pointing, fuel objective
and free flight time, checked against the convex peer (cvxpy + Clarabel) and the truth model."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from softlanding.baselines.gfold import optimal_flight_time, solve_gfold
from softlanding.lunar.cases import LUNAR, MARS, DescentCase
from softlanding.lunar.descent import solve_descent
from softlanding.lunar.guidance import resimulate
from softlanding.lunar.model import make_params

N = 100


def _x0(case: DescentCase) -> np.ndarray:
    return np.array([*case.r0_m, *case.v0_mps, case.m0_kg])


def _params(case: DescentCase):
    return make_params(case.isp_s, "uniform", case.body, case.gravity_mps2)


def _solve(case: DescentCase, tf, **kw):
    return solve_descent(
        _x0(case), case.site_m, case.cutoff_altitude_m, tf, N, _params(case),
        case.thrust_min_N, case.thrust_max_N, case.dry_mass_kg,
        pointing_limit_deg=case.pointing_limit_deg, glide_slope_deg=case.glide_slope_deg,
        max_speed_mps=case.max_speed_mps, **kw,
    )  # fmt: skip


@pytest.fixture(scope="module")
def lunar_free():
    return _solve(LUNAR, "free", t_bracket_s=LUNAR.t_bracket_s)


@pytest.fixture(scope="module")
def lunar_peer_free():
    return optimal_flight_time(LUNAR.gfold(30.0, N), *LUNAR.t_bracket_s, tol_s=0.05, full=True)


def test_lunar_free_time_fuel_matches_convex_peer(lunar_free, lunar_peer_free):
    sol, peer = lunar_free, lunar_peer_free
    assert sol.converged, sol.message
    assert peer.result.success
    # issue 13: fuel within 1 % of the peer at the same N, t_f within 1 s; reference from an
    # independent lossless-convexification solve about 6.88 kg at 23.85 s
    assert abs(sol.fuel_kg - peer.result.fuel_kg) <= 0.01 * peer.result.fuel_kg
    assert abs(sol.flight_time_s - peer.t_opt_s) <= 1.0
    assert abs(sol.fuel_kg - 6.88) <= 0.01 * 6.88
    assert abs(sol.flight_time_s - 23.85) <= 1.0


def test_lunar_free_time_is_bang_bang_within_bounds(lunar_free):
    sol = lunar_free
    thrust = np.linalg.norm(sol.thrust_N, axis=1)
    assert sol.constraint_violation["min_thrust_N"] <= 1e-6 * LUNAR.thrust_max_N
    assert sol.constraint_violation["max_thrust_N"] <= 1e-6 * LUNAR.thrust_max_N
    # the bounds act on the acceleration with the mass of the previous rollout, which the last
    # update changes by at most the control tolerance (1e-4 of the control): 3e-8 measured
    assert thrust.min() >= LUNAR.thrust_min_N * (1 - 1e-6)
    assert thrust.max() <= LUNAR.thrust_max_N * (1 + 1e-6)
    _assert_max_min_max(thrust, LUNAR)


def _switching(thrust, case, frac=0.9):
    # all but a few transition intervals at a bound; the sequence of bound arcs (2 max, 1 min)
    at_max = thrust >= case.thrust_max_N * 0.995
    at_min = thrust <= case.thrust_min_N * 1.005
    assert np.mean(at_max | at_min) >= frac
    labels = np.where(at_max, 2, np.where(at_min, 1, 0))
    seq = [v for v in labels if v != 0]
    return [seq[0]] + [b for a, b in zip(seq, seq[1:], strict=False) if a != b]


def _assert_max_min_max(thrust, case, frac=0.9):
    assert _switching(thrust, case, frac) == [2, 1, 2]


def test_lunar_free_time_resimulated_on_truth_lands(lunar_free):
    sol = lunar_free
    xs = np.asarray(resimulate(sol.t, _x0(LUNAR), sol.accel_mps2, _params(LUNAR), substeps=20))
    np.testing.assert_allclose(xs[-1, :3], LUNAR.rf_m, atol=1e-3)
    np.testing.assert_allclose(xs[-1, 3:6], 0.0, atol=1e-4)
    np.testing.assert_allclose(LUNAR.m0_kg - xs[-1, 6], sol.fuel_kg, rtol=1e-6)


@pytest.mark.parametrize(
    ("r0", "v0", "tf"),
    [((0.0, 0.0, 200.0), (5.0, -5.0, 5.0), 30.0),
     ((0.0, 0.0, 200.0), (5.0, -5.0, 5.0), 54.0),
     ((-150.0, 80.0, 400.0), (10.0, 0.0, -8.0), 40.0),
     ((60.0, -40.0, 120.0), (-3.0, 6.0, -2.0), 25.0)],
)  # fmt: skip
def test_fixed_time_fuel_matches_convex_peer(r0, v0, tf):
    case = dataclasses.replace(LUNAR, r0_m=r0, v0_mps=v0)
    sol = _solve(case, tf)
    peer = solve_gfold(case.gfold(tf, N))
    assert sol.converged and peer.success, (sol.message, peer.status)
    assert abs(sol.fuel_kg - peer.fuel_kg) <= 0.01 * peer.fuel_kg
    # the work is reported: at least one linearisation and one dual Newton step
    assert sol.iterations >= 1 and sol.dual_iterations >= 1


@pytest.fixture(scope="module")
def mars_free():
    return _solve(MARS, "free", t_bracket_s=MARS.t_bracket_s)


def test_mars_free_time_matches_peer_and_holds_every_constraint(mars_free):
    sol = mars_free
    assert sol.converged, sol.message
    peer = optimal_flight_time(MARS.gfold(60.0, N), *MARS.t_bracket_s, tol_s=0.1, full=True)
    assert abs(sol.fuel_kg - peer.result.fuel_kg) <= 0.01 * peer.result.fuel_kg
    assert abs(sol.flight_time_s - peer.t_opt_s) <= 1.0
    # re-simulated on the truth model (20 RK4 steps per interval): every node within 0.5 %
    xs = np.asarray(resimulate(sol.t, _x0(MARS), sol.accel_mps2, _params(MARS), substeps=20))
    thrust = np.linalg.norm(sol.accel_mps2, axis=1) * xs[:-1, 6]
    assert np.all(thrust <= MARS.thrust_max_N * 1.005)
    assert np.all(thrust >= MARS.thrust_min_N * 0.995)
    a = sol.accel_mps2
    tilt = np.degrees(np.arctan2(np.linalg.norm(a[:, :2], axis=1), a[:, 2]))
    assert np.all(tilt <= 45.0 * 1.005)
    assert np.all(np.linalg.norm(xs[:, 3:6], axis=1) <= 90.0 * 1.005)
    h0 = MARS.r0_m[2]
    elev = xs[:, 2] - np.tan(np.radians(30.0)) * np.linalg.norm(xs[:, :2], axis=1)
    assert np.all(elev >= -0.005 * h0)
    assert np.all(xs[:, 2] >= -0.005 * h0)
    assert xs[-1, 6] >= MARS.dry_mass_kg
    np.testing.assert_allclose(xs[-1, :3], MARS.rf_m, atol=0.05)
    # max-min-max with an empty first max arc (the vehicle starts slow, 42 m/s at 2.4 km):
    # the structure of the convex peer's optimum too, with the switch at the same time
    runs = _switching(thrust, MARS, frac=0.85)
    peer_thrust = peer.result.thrust_N
    assert runs == _switching(peer_thrust, MARS, frac=0.85) and runs in ([2, 1, 2], [1, 2])
    t_sw = sol.t[np.argmax(thrust >= 0.5 * (MARS.thrust_min_N + MARS.thrust_max_N))]
    t_sw_peer = peer.result.t_s[
        np.argmax(peer_thrust >= 0.5 * (MARS.thrust_min_N + MARS.thrust_max_N))
    ]
    assert abs(t_sw - t_sw_peer) <= 1.0


def test_infeasible_thrust_is_reported_with_the_binding_quantity():
    case = dataclasses.replace(LUNAR, thrust_max_N=700.0, thrust_min_N=70.0)
    sol = _solve(case, 15.0)
    assert sol.status == "infeasible" and not sol.converged
    assert sol.message.startswith("vehicle.max_thrust_N") and "\n" not in sol.message


def test_infeasible_min_thrust_is_named():
    # a lit engine at 95 % of the lunar weight, thrust within 10 deg of the vertical: the lander
    # cannot descend 198 m in 60 s (it can with the cone off: thrust pointed down)
    case = dataclasses.replace(LUNAR, thrust_min_N=0.95 * 523.5 * 1.6242, pointing_limit_deg=10.0)
    sol = _solve(case, 60.0)
    assert sol.status == "infeasible"
    assert sol.message.startswith("vehicle.min_thrust_N"), sol.message
    assert not solve_gfold(case.gfold(60.0, N)).success


def test_min_thrust_binding_without_cone_matches_peer():
    # same engine without the cone: feasible (thrust pointed down), min thrust binding
    case = dataclasses.replace(LUNAR, thrust_min_N=0.95 * 523.5 * 1.6242)
    sol = _solve(case, 60.0)
    peer = solve_gfold(case.gfold(60.0, N))
    assert sol.converged and peer.success
    assert abs(sol.fuel_kg - peer.fuel_kg) <= 0.01 * peer.fuel_kg


def test_infeasible_propellant_is_named():
    case = dataclasses.replace(LUNAR, dry_mass_kg=520.0)
    sol = _solve(case, 30.0)
    assert sol.status == "infeasible" and sol.message.startswith("vehicle.dry_mass_kg")


# --- enforced path constraints (glide slope, speed) ------------------------------------------

#: A low, fast approach to a far site (initial elevation 26.6 deg seen from the site): a 26 deg
#: glide slope binds just after the start and costs about 0.9 % of propellant at 30 s.
GLIDE = dataclasses.replace(
    LUNAR, r0_m=(0.0, 0.0, 200.0), v0_mps=(20.0, 0.0, -15.0), site_m=(400.0, 0.0, 0.0)
)


def _elevation_margin(case: DescentCase, xs: np.ndarray) -> np.ndarray:
    rel = xs[:, :3] - np.asarray(case.site_m)
    return rel[:, 2] - np.tan(np.radians(case.glide_slope_deg)) * np.linalg.norm(rel[:, :2], axis=1)


def _resimulated(case: DescentCase, sol) -> np.ndarray:
    return np.asarray(resimulate(sol.t, _x0(case), sol.accel_mps2, _params(case), substeps=20))


@pytest.mark.parametrize("tf", [30.0, 40.0])
def test_active_glide_slope_is_enforced_and_matches_peer(tf):
    case = dataclasses.replace(GLIDE, glide_slope_deg=26.0)
    sol = _solve(case, tf)
    free = _solve(GLIDE, tf)
    peer = solve_gfold(case.gfold(tf, N))
    assert sol.converged, sol.message
    assert peer.success
    # the cone binds: the plan without it passes below, and keeping it costs propellant
    assert _elevation_margin(case, free.x).min() <= -1.0
    assert sol.fuel_kg >= free.fuel_kg * 1.005
    assert abs(sol.fuel_kg - peer.fuel_kg) <= 0.01 * peer.fuel_kg
    assert _elevation_margin(case, sol.x)[:-1].min() >= -1e-5  # every node, solver's model
    assert sol.constraint_violation["glide_slope_m"] <= 1e-5
    xs = _resimulated(case, sol)  # truth model: within 0.5 % of the 200 m height
    assert _elevation_margin(case, xs).min() >= -0.005 * 200.0


@pytest.mark.parametrize(
    ("case", "tf"),
    [
        (dataclasses.replace(LUNAR, max_speed_mps=12.0), 30.0),
        (dataclasses.replace(MARS, max_speed_mps=60.0), 58.0),
    ],
    ids=["lunar-12mps", "mars-60mps"],
)
def test_active_speed_limit_is_enforced_and_matches_peer(case, tf):
    sol = _solve(case, tf)
    free = _solve(dataclasses.replace(case, max_speed_mps=None), tf)
    peer = solve_gfold(case.gfold(tf, N))
    assert sol.converged, sol.message
    assert peer.success
    # the limit binds: the plan without it flies faster, and keeping it costs propellant
    assert np.linalg.norm(free.x[:, 3:6], axis=1).max() >= case.max_speed_mps + 1.0
    assert sol.fuel_kg > free.fuel_kg
    assert abs(sol.fuel_kg - peer.fuel_kg) <= 0.01 * peer.fuel_kg
    speed = np.linalg.norm(sol.x[:, 3:6], axis=1)
    assert speed.max() <= case.max_speed_mps + 1e-5
    assert np.sum(speed >= case.max_speed_mps - 1e-3) >= 3  # it rides the limit
    xs = _resimulated(case, sol)
    assert np.linalg.norm(xs[:, 3:6], axis=1).max() <= case.max_speed_mps * 1.005


def test_mars_free_time_with_active_speed_limit_matches_peer():
    case = dataclasses.replace(MARS, max_speed_mps=60.0)
    sol = _solve(case, "free", t_bracket_s=case.t_bracket_s)
    peer = optimal_flight_time(case.gfold(60.0, N), *case.t_bracket_s, tol_s=0.1, full=True)
    assert sol.converged, sol.message
    assert abs(sol.fuel_kg - peer.result.fuel_kg) <= 0.01 * peer.result.fuel_kg
    assert abs(sol.flight_time_s - peer.t_opt_s) <= 1.0
    assert np.linalg.norm(sol.x[:, 3:6], axis=1).max() <= 60.0 + 1e-5


def test_infeasible_glide_slope_is_named():
    # 26.8 deg: steeper than the elevation the lander can keep at 30 s (the peer agrees)
    case = dataclasses.replace(GLIDE, glide_slope_deg=26.8)
    sol = _solve(case, 30.0)
    assert sol.status == "infeasible"
    assert sol.message.startswith("guidance.glide_slope_deg = 26.8 deg"), sol.message
    assert not solve_gfold(case.gfold(30.0, N)).success


def test_infeasible_speed_limit_is_named():
    case = dataclasses.replace(LUNAR, max_speed_mps=8.0)  # the lander starts at 8.66 m/s
    sol = _solve(case, 30.0)
    assert sol.status == "infeasible"
    assert sol.message.startswith("guidance.max_speed_mps = 8 m/s"), sol.message
    assert not solve_gfold(case.gfold(30.0, N)).success
