"""Divert maps (issue 14): map cells equal single solves, the reachable boundary agrees with the
convex peer, and bad input is refused."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np
import pytest

from softlanding.baselines.gfold import solve_gfold
from softlanding.lunar.cases import LUNAR
from softlanding.lunar.descent import solve_descent
from softlanding.lunar.divert import DivertSpec, divert_map, site_grid
from softlanding.lunar.guidance import solve_guidance
from softlanding.lunar.model import make_params

X0 = (0.0, 0.0, 200.0, 5.0, -5.0, 5.0, 523.5)
TF = 30.0  # [s] fixed flight time of the constrained maps


def _lunar_params():
    return make_params(LUNAR.isp_s, "uniform", LUNAR.body, LUNAR.gravity_mps2)


def _fuel_spec(**kw) -> DivertSpec:
    base = dict(
        x0=tuple(LUNAR.r0_m) + tuple(LUNAR.v0_mps) + (LUNAR.m0_kg,),
        flight_time_s=TF,
        steps=100,
        cutoff_altitude_m=LUNAR.cutoff_altitude_m,
        lander=tuple(float(v) for v in _lunar_params()),
        constrained=True,
        objective="fuel",
        thrust_min_N=LUNAR.thrust_min_N,
        thrust_max_N=LUNAR.thrust_max_N,
        dry_mass_kg=LUNAR.dry_mass_kg,
        pointing_limit_deg=LUNAR.pointing_limit_deg,
    )
    base.update(kw)
    return DivertSpec(**base)


@pytest.fixture(scope="module")
def fuel_map():
    spec = _fuel_spec()
    sites = site_grid(LUNAR.site_m, 800.0, 80.0)
    return divert_map(spec, sites, chunk_size=128)


def test_site_grid_is_row_major_and_centred():
    s = site_grid([10.0, -5.0, 3.0], [20.0, 10.0], 10.0)
    assert s.shape == (5 * 3, 3)
    assert np.allclose(s[:5, 0], [-10, 0, 10, 20, 30]) and np.allclose(s[:5, 1], -15.0)
    assert np.allclose(s[:, 2], 3.0)
    assert np.allclose(s.mean(axis=0), [10.0, -5.0, 3.0])
    with pytest.raises(ValueError, match="spacing_m"):
        site_grid([0, 0, 0], 10.0, 0.0)
    with pytest.raises(ValueError, match="sites"):
        site_grid([0, 0, 0], 1e5, 0.01)


def test_energy_map_cells_equal_single_solves():
    params = make_params(315.0, "central")
    spec = DivertSpec(x0=X0, flight_time_s=54.0, lander=tuple(float(v) for v in params))
    sites = np.array([[100.0, 20.0, 0.0], [-300.0, 250.0, 0.0], [900.0, -40.0, 0.0],
                      [3000.0, 0.0, 0.0]])  # fmt: skip
    m = divert_map(spec, sites, chunk_size=3)  # two chunks, the second padded
    t = m.table
    assert m.chunks == 2 and list(t["x_m"]) == list(sites[:, 0])
    for k, site in enumerate(sites):
        res = solve_guidance(np.array(X0), site, 2.0, 54.0, 100, params)
        assert res.converged
        x = np.asarray(res.x)
        fuel = x[0, 6] - x[-1, 6]
        peak = float(np.max(np.linalg.norm(np.asarray(res.u), axis=1) * x[:-1, 6]))
        feasible = peak <= 2000.0 and fuel <= 523.5 - 450.0
        assert bool(t["feasible"].iat[k]) == feasible
        assert t["iterations"].iat[k] == int(res.iterations)
        if feasible:
            assert t["fuel_kg"].iat[k] == pytest.approx(fuel, rel=1e-9)
            assert t["peak_thrust_N"].iat[k] == pytest.approx(peak, rel=1e-9)
        else:
            assert t["status"].iat[k] == "infeasible" and np.isnan(t["fuel_kg"].iat[k])
    # the far sites need more thrust than the engine has: the map says so
    assert not t["feasible"].iat[3] and t["feasible"].iat[0]


def test_fuel_map_cells_equal_single_solves(fuel_map):
    t = fuel_map.table
    assert {"converged", "infeasible"} <= set(t["status"])
    rng = np.random.default_rng(3)
    picks = list(rng.choice(np.flatnonzero(t["feasible"]), 3, replace=False))
    picks += list(rng.choice(np.flatnonzero(~t["feasible"]), 2, replace=False))
    for k in picks:
        site = t[["x_m", "y_m", "z_m"]].to_numpy()[k]
        sol = solve_descent(np.array(fuel_map.spec.x0), site, LUNAR.cutoff_altitude_m, TF, 100,
                            _lunar_params(), LUNAR.thrust_min_N, LUNAR.thrust_max_N,
                            LUNAR.dry_mass_kg, pointing_limit_deg=LUNAR.pointing_limit_deg,
                            diagnose=False)  # fmt: skip
        assert t["status"].iat[k] == sol.status, (site, sol.message)
        assert t["iterations"].iat[k] == sol.iterations
        if sol.converged:
            assert t["fuel_kg"].iat[k] == pytest.approx(sol.fuel_kg, rel=1e-9)
            assert t["flight_time_s"].iat[k] == pytest.approx(TF, rel=1e-12)
            peak = float(np.max(np.linalg.norm(sol.thrust_N, axis=1)))
            assert t["peak_thrust_N"].iat[k] == pytest.approx(peak, rel=1e-9)


def test_map_is_the_same_whatever_the_chunking_and_devices(fuel_map):
    sites = fuel_map.table[["x_m", "y_m", "z_m"]].to_numpy()[::7]
    a = divert_map(fuel_map.spec, sites, chunk_size=16, devices=1)  # the fixture: 128 on 2
    ref = fuel_map.table.iloc[::7].reset_index(drop=True)
    assert a.chunks == -(-len(sites) // 16) and a.devices == 1
    assert fuel_map.devices == min(2, len(jax.devices()))
    assert list(a.table["status"]) == list(ref["status"])
    np.testing.assert_allclose(a.table["fuel_kg"], ref["fuel_kg"], rtol=1e-9)


def _neighbours(k: int, nx: int, ny: int) -> list[int]:
    i, j = k % nx, k // nx
    return [jj * nx + ii for jj in range(j - 1, j + 2) for ii in range(i - 1, i + 2)
            if 0 <= ii < nx and 0 <= jj < ny]  # fmt: skip


def test_reachable_boundary_agrees_with_convex_peer(fuel_map):
    t = fuel_map.table
    nx = ny = 21
    ok = t["feasible"].to_numpy().reshape(ny, nx)
    # sites next to the boundary: a 4-neighbour with the other verdict
    edge = np.zeros_like(ok)
    edge[:, 1:] |= ok[:, 1:] != ok[:, :-1]
    edge[:, :-1] |= ok[:, 1:] != ok[:, :-1]
    edge[1:, :] |= ok[1:, :] != ok[:-1, :]
    edge[:-1, :] |= ok[1:, :] != ok[:-1, :]
    cells = np.flatnonzero(edge.ravel())
    assert cells.size >= 16, "the map has a boundary inside the grid"
    picks = cells[np.linspace(0, cells.size - 1, 16).astype(int)]
    flat = ok.ravel()
    xyz = t[["x_m", "y_m", "z_m"]].to_numpy()

    def peer_reaches(k: int):
        peer = solve_gfold(dataclasses.replace(LUNAR, site_m=tuple(xyz[k])).gfold(TF, 100))
        return bool(peer.success), peer

    agree = 0
    for k in picks:
        reachable, peer = peer_reaches(int(k))
        agree += reachable == flat[k]
        if reachable and flat[k]:  # both land there: same fuel (issue 13's 1 %)
            assert t["fuel_kg"].iat[k] == pytest.approx(peer.fuel_kg, rel=0.01)
        if reachable != flat[k]:
            # the boundaries are within one cell of each other: one cell further into the
            # map's side of its boundary, the peer agrees with the map again
            inside = [n for n in _neighbours(int(k), nx, ny) if n != k and flat[n] == flat[k]]
            assert any(peer_reaches(n)[0] == flat[n] for n in inside), (xyz[k], peer.status)
    assert agree >= 12  # most boundary cells agree exactly


def test_free_flight_time_map_equals_single_free_solves():
    spec = _fuel_spec(flight_time_s="free", steps=30, t_bracket_s=(10.0, 60.0))
    sites = np.array([[100.0, 20.0, 0.0], [160.0, -40.0, 0.0]])
    t = divert_map(spec, sites).table
    for k, site in enumerate(sites):
        sol = solve_descent(np.array(spec.x0), site, LUNAR.cutoff_altitude_m, "free", 30,
                            _lunar_params(), LUNAR.thrust_min_N, LUNAR.thrust_max_N,
                            LUNAR.dry_mass_kg, pointing_limit_deg=LUNAR.pointing_limit_deg,
                            t_bracket_s=(10.0, 60.0), diagnose=False)  # fmt: skip
        assert sol.converged and t["status"].iat[k] == "converged"
        assert t["fuel_kg"].iat[k] == pytest.approx(sol.fuel_kg, rel=1e-9)
        assert t["flight_time_s"].iat[k] == pytest.approx(sol.flight_time_s, rel=1e-12)


def test_bad_input_is_refused_with_the_argument_named():
    with pytest.raises(ValueError, match="x0"):
        DivertSpec(x0=(0.0, 0.0, np.nan, 0.0, 0.0, 0.0, 500.0), flight_time_s=30.0)
    with pytest.raises(ValueError, match="flight_time_s"):
        DivertSpec(x0=X0, flight_time_s=-1.0)
    with pytest.raises(ValueError, match="constrained"):
        DivertSpec(x0=X0, flight_time_s="free")
    spec = DivertSpec(x0=X0, flight_time_s=54.0)
    with pytest.raises(ValueError, match="empty"):
        divert_map(spec, np.zeros((0, 3)))
    with pytest.raises(ValueError, match="finite"):
        divert_map(spec, [[np.inf, 0.0, 0.0]])
    with pytest.raises(ValueError, match="below"):
        divert_map(spec, [[0.0, 0.0, 199.0]])
    with pytest.raises(ValueError, match="batching"):
        divert_map(spec, [[0.0, 0.0, 0.0]], batching="pmap")


def test_spec_round_trips_through_json():
    spec = _fuel_spec(t_bracket_s=(10.0, 60.0), glide_slope_deg=5.0)
    assert DivertSpec.from_json(spec.to_json()) == spec


def test_state_on_plan_matches_an_independent_integration():
    from scipy.integrate import solve_ivp

    from softlanding.lunar.divert_app import state_on_plan
    from softlanding.lunar.model import dynamics

    params = make_params(315.0, "central")
    res = solve_guidance(np.array(X0), [100.0, 20.0, 0.0], 2.0, 54.0, 100, params)
    t, u = np.asarray(res.t), np.asarray(res.u)
    f = jax.jit(lambda x, uk: dynamics(0.0, x, uk, params))
    times = (10.0, 12.27, 54.0)
    stops = np.unique(np.concatenate([t, times]))
    xr, ref = np.array(X0), {}
    for a, b in zip(stops[:-1], stops[1:], strict=True):  # one piece per ZOH interval
        uk = u[min(int(np.searchsorted(t, a, side="right")) - 1, len(u) - 1)]
        xr = solve_ivp(lambda _, x, uk=uk: np.asarray(f(x, uk)), (a, b), xr, rtol=1e-11,
                       atol=1e-9, method="DOP853").y[:, -1]  # fmt: skip
        ref[float(b)] = xr
    np.testing.assert_array_equal(state_on_plan(t, X0, u, params, 0.0), X0)
    for time_s in times:
        x = state_on_plan(t, X0, u, params, time_s)
        np.testing.assert_allclose(x, ref[time_s], rtol=0, atol=1e-5)  # [m, m/s, kg]


def test_a_new_state_reuses_the_compiled_program():
    from softlanding.lunar.divert import compiled_chunk

    params = make_params(315.0, "central")
    lander = tuple(float(v) for v in params)
    sites = np.array([[100.0, 20.0, 0.0], [40.0, -60.0, 0.0]])
    divert_map(DivertSpec(x0=X0, flight_time_s=54.0, lander=lander), sites)
    before = compiled_chunk.cache_info()
    x1 = (10.0, -5.0, 180.0, 3.0, -2.0, -4.0, 520.0)
    t = divert_map(DivertSpec(x0=x1, flight_time_s=40.0, t0_s=14.0, lander=lander), sites).table
    after = compiled_chunk.cache_info()
    assert after.misses == before.misses and after.hits > before.hits  # no new program
    for k, site in enumerate(sites):
        res = solve_guidance(np.array(x1), site, 2.0, 40.0, 100, params, t0=14.0)
        x = np.asarray(res.x)
        assert t["feasible"].iat[k]
        assert t["fuel_kg"].iat[k] == pytest.approx(x[0, 6] - x[-1, 6], rel=1e-9)


def test_a_varying_site_count_compiles_a_power_of_two_program():
    from softlanding.lunar.divert import compiled_chunk

    spec = DivertSpec(x0=X0, flight_time_s=54.0)
    sites = site_grid([100.0, 20.0, 0.0], 40.0, 20.0)  # 25 sites
    a = divert_map(spec, sites[:5])  # 8 rows
    misses = compiled_chunk.cache_info().misses
    b = divert_map(spec, sites[:7])  # 8 rows again: no new program
    assert compiled_chunk.cache_info().misses == misses
    assert a.chunk_size == b.chunk_size == 8 and len(b.table) == 7
    np.testing.assert_array_equal(a.table["fuel_kg"], b.table["fuel_kg"][:5])
