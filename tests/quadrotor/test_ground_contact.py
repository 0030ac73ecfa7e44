"""Ground effect and landing gear (issue 17, section 1), against closed forms.

* Hover thrust at ``z = R`` is ``m g / gain`` with the Cheeseman-Bennett gain 16/15, and the
  Sanchez-Cuevas gain of eq. (4); the clamp holds the gain below ``z_min_ratio R``.
* A level vehicle striking the ground without gravity leaves with the restitution of a linear
  spring-damper released at zero load (closed form + root finding, independent of the RK4 plant).
* Dropped from 0.5 m it bounces (to about ``e^2`` of the drop) and settles at the static sink.
* At a 30 deg touchdown tilt it tips over when the gear's static tip angle ``atan(r/l)`` is below
  30 deg, and rights itself when it is above (default X-4 gear, 76 deg).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

from softlanding.quadrotor import contact, deck, ground
from softlanding.quadrotor import vehicle as veh
from softlanding.quadrotor.plant import (
    GroundModel,
    PlantParams,
    dynamics,
    ground_terms,
    rotor_hubs,
)

f = jnp.asarray
MASS = veh.MASS_KG
R = veh.ROTOR_RADIUS_M
K_LEG = contact.LEG_STIFFNESS_N_PER_M
ZETA = contact.LEG_DAMPING_RATIO


def _plant(
    ge: str = "none",
    gravity: float = veh.G,
    r_foot: float = contact.R_FOOT_M,
    leg: float = contact.LEG_LENGTH_M,
    mu: float = contact.FRICTION_MU,
    gear_on: float = 1.0,
) -> PlantParams:
    gear = contact.GearParams(
        contact.feet_plus(r_foot, leg),
        f(K_LEG),
        f(contact.leg_damping(K_LEG, MASS, ZETA)),
        f(mu),
        f(contact.SLIP_EPS_MPS),
        f(gear_on),
    )
    eff = ground.GroundEffectParams(
        f(float(ground.GE_MODELS[ge])),
        f(R),
        f(ground.Z_MIN_RATIO),
        f(math.sqrt(2.0) * veh.ARM_M),
        f(2.0 * veh.ARM_M),
        f(ground.K_B_SANCHEZ_CUEVAS),
    )
    gm = GroundModel(eff, gear, deck.flat_ground(0.0), rotor_hubs(veh.ARM_M, veh.ROTOR_HEIGHT_M))
    return PlantParams(
        f(MASS), f(np.array(veh.INERTIA_KGM2)), f(veh.ARM_M), f(veh.DRAG_PER_THRUST_M),
        f(gravity), f(0.0), f(veh.ROTOR_HEIGHT_M), f(0.0), f(0.0), f(0.0), f(np.zeros(3)),
        ground=gm,
    )  # fmt: skip


def _fly(x0: np.ndarray, p: PlantParams, t_end: float, dt: float = 1e-3, thrust: float = 0.0):
    """RK4 with constant rotor thrusts; returns states, foot gaps and leg loads per step."""
    u = jnp.concatenate([jnp.full(4, thrust), jnp.zeros(3)])

    def step(x, t):
        k1 = dynamics(t, x, u, p)
        k2 = dynamics(t + dt / 2, x + dt / 2 * k1, u, p)
        k3 = dynamics(t + dt / 2, x + dt / 2 * k2, u, p)
        k4 = dynamics(t + dt, x + dt * k3, u, p)
        xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        _, cs = ground_terms(t + dt, xn, p.ground)
        return xn, (xn, cs.gap, cs.load)

    ts = jnp.arange(round(t_end / dt)) * dt
    _, out = jax.jit(lambda x: jax.lax.scan(step, x, ts))(jnp.asarray(x0))
    return [np.asarray(a) for a in out]


# ------------------------------------------------------------------------------ ground effect
@pytest.mark.parametrize("model", ["cheeseman_bennett", "sanchez_cuevas"])
def test_hover_thrust_at_one_rotor_radius_matches_the_formula(model):
    d, b, kb = math.sqrt(2.0) * veh.ARM_M, 2.0 * veh.ARM_M, ground.K_B_SANCHEZ_CUEVAS
    z = R  # rotor plane one radius above the ground
    if model == "cheeseman_bennett":
        gain = 1.0 / (1.0 - (1.0 / 4.0) ** 2)  # = 16/15
        assert gain == pytest.approx(16.0 / 15.0)
    else:
        gain = 1.0 / (
            1.0 - (R / (4 * z)) ** 2 - R**2 * z / (d**2 + 4 * z**2) ** 1.5
            - R**2 / 2 * z / (2 * d**2 + 4 * z**2) ** 1.5
            - 2 * R**2 * z * kb / (b**2 + 4 * z**2) ** 1.5
        )  # fmt: skip
        assert gain > 16.0 / 15.0  # the neighbours' images and the body lift add to it
    p = _plant(model, gear_on=0.0)
    x = np.zeros(12)
    x[2] = z - veh.ROTOR_HEIGHT_M  # CoG below the rotor plane
    hover = MASS * veh.G / 4.0 / gain
    xd = np.asarray(dynamics(0.0, jnp.asarray(x), jnp.concatenate([jnp.full(4, hover),
                                                                    jnp.zeros(3)]), p))  # fmt: skip
    assert abs(xd[5]) < 1e-12  # hovers on m g / gain
    assert np.all(np.abs(xd[9:]) < 1e-12)  # level: every rotor the same gain, no moment
    # far from the ground the same thrust sinks at about g (1 - 1/gain)
    x[2] = 500.0
    xd = np.asarray(dynamics(0.0, jnp.asarray(x), jnp.concatenate([jnp.full(4, hover),
                                                                    jnp.zeros(3)]), p))  # fmt: skip
    assert xd[5] == pytest.approx(-veh.G * (1.0 - 1.0 / gain), rel=1e-6)


def test_ground_effect_clamp_and_far_field():
    gp = ground.GroundEffectParams(f(1.0), f(R), f(0.5), f(1.0), f(1.0), f(0.0))
    z = jnp.array([0.0, 0.1 * R, 0.5 * R, 10.0 * R])
    g = np.asarray(ground.thrust_gain(z, gp))
    assert g[0] == g[1] == g[2] == pytest.approx(4.0 / 3.0)  # held at z = R/2
    assert g[3] == pytest.approx(1.0 / (1.0 - (1.0 / 40.0) ** 2))
    off = gp._replace(model=f(0.0))
    assert np.all(np.asarray(ground.thrust_gain(z, off)) == 1.0)


def test_tilted_vehicle_feels_a_ground_effect_moment():
    """Partial ground effect: the lower rotor gains more thrust and rights the vehicle."""
    p = _plant("cheeseman_bennett", gear_on=0.0)
    x = np.zeros(12)
    x[2], x[6] = 0.2, math.radians(10.0)  # positive roll: +y (rotor 4) up, -y (rotor 2) down
    hover = MASS * veh.G / 4.0
    u = jnp.concatenate([jnp.full(4, hover), jnp.zeros(3)])
    gain, _ = ground_terms(0.0, jnp.asarray(x), p.ground)
    gain = np.asarray(gain)
    assert gain[1] > gain[0] == pytest.approx(gain[2]) and gain[0] > gain[3]
    xd = np.asarray(dynamics(0.0, jnp.asarray(x), u, p))
    assert xd[9] < 0.0  # tau_x = d (F4 - F2) < 0: the ground pushes the vehicle back level


# ------------------------------------------------------------------------------ contact
def _impact_closed_form(v0: float, g: float = 0.0) -> tuple[float, float]:
    """Four linear legs, entering at ``v0`` under gravity ``g``, released when the load
    ``k x + c x'`` reaches zero: rebound speed [m/s] and penetration [m] at release.

    ``m x'' = -k x - c x' + m g``, ``x(0) = 0``, ``x'(0) = v0`` (x: penetration, down > 0)."""
    k, c = 4 * K_LEG, 4 * contact.leg_damping(K_LEG, MASS, ZETA)
    wn = math.sqrt(k / MASS)
    zeta = c / (2.0 * math.sqrt(k * MASS))
    wd = wn * math.sqrt(1.0 - zeta**2)
    xs = MASS * g / k
    A = -xs
    B = (v0 + zeta * wn * A) / wd

    def x(t):
        return xs + math.exp(-zeta * wn * t) * (A * math.cos(wd * t) + B * math.sin(wd * t))

    def xd(t):
        e = math.exp(-zeta * wn * t)
        cs, sn = math.cos(wd * t), math.sin(wd * t)
        return e * (-zeta * wn * (A * cs + B * sn) + wd * (-A * sn + B * cs))

    t_r = brentq(lambda t: k * x(t) + c * xd(t), 0.5 * math.pi / wd, math.pi / wd)
    return -xd(t_r), x(t_r)


def _restitution_closed_form(v0: float) -> float:
    return _impact_closed_form(v0)[0] / v0


def test_contact_dissipates_the_energy_the_damping_predicts():
    v0 = 0.5
    p = _plant(gravity=0.0)
    x0 = np.zeros(12)
    x0[2], x0[5] = contact.LEG_LENGTH_M + 1e-3, -v0  # feet 1 mm above the ground
    xs, gaps, loads = _fly(x0, p, 0.3, dt=1e-4)
    assert np.any(loads > 0) and np.all(loads[-1] == 0)  # hit and left
    e_sim = xs[-1, 5] / v0
    e_ref = _restitution_closed_form(v0)
    # the legs let go at zero load, before half a cycle: less is lost than over a half cycle
    assert contact.restitution(ZETA) < e_ref < 1.0
    assert e_sim == pytest.approx(e_ref, rel=2e-3)
    # kinetic energy left: e^2 of what came in; the rest went into the dampers
    assert 0.5 * MASS * xs[-1, 5] ** 2 == pytest.approx(0.5 * MASS * v0**2 * e_ref**2, rel=4e-3)


def test_dropped_from_half_a_metre_it_bounces_and_settles():
    p = _plant()
    x0 = np.zeros(12)
    x0[2] = 0.5 + contact.LEG_LENGTH_M  # feet 0.5 m above the ground
    xs, gaps, loads = _fly(x0, p, 3.0)
    first = int(np.argmax(np.any(gaps < 0, axis=1)))
    after = gaps[first:]
    bounce = float(np.max(np.where(np.all(after > 0, axis=1), after.min(axis=1), 0.0)))
    v_r, x_r = _impact_closed_form(math.sqrt(2 * veh.G * 0.5), veh.G)
    assert bounce == pytest.approx(v_r**2 / (2 * veh.G) - x_r, rel=0.02)
    sink = MASS * veh.G / (4 * K_LEG)
    assert xs[-1, 2] == pytest.approx(contact.LEG_LENGTH_M - sink, abs=2e-4)  # static sink
    assert np.linalg.norm(xs[-1, 3:6]) < 1e-3 and np.all(loads[-1] > 0)  # at rest on 4 feet
    assert np.max(loads) > MASS * veh.G  # the impact loads one leg beyond the weight


@pytest.mark.parametrize(
    ("r_foot", "leg", "tips"),
    [(0.1, 0.2, True), (0.1, 0.12, False), (contact.R_FOOT_M, contact.LEG_LENGTH_M, False)],
)
def test_touchdown_at_30_degrees_tips_over_past_the_static_tip_angle(r_foot, leg, tips):
    """Tip angle atan(r/l): 26.6 deg (tips), 39.8 deg and 76 deg (rights itself)."""
    p = _plant(r_foot=r_foot, leg=leg)
    th = math.radians(30.0)
    x0 = np.zeros(12)
    x0[6] = th
    x0[2] = 0.01 + leg * math.cos(th) + r_foot * math.sin(th)  # lowest foot 1 cm up
    x0[5] = -0.3
    xs, _, _ = _fly(x0, p, 2.0)
    tilt = np.degrees(np.arccos(np.clip(np.cos(xs[:, 6]) * np.cos(xs[:, 7]), -1, 1)))
    tip_angle = math.degrees(math.atan2(r_foot, leg))
    assert bool(tilt[-1] > tip_angle) is tips  # numpy bools are never `is True`
    if not tips:
        assert tilt[-1] < 1.0  # back on its four feet


# ------------------------------------------------------------------ the skip of the contact model
_SKIP_CASES = [
    ("flat", None, 0.0),
    ("deck", "sea_state_6", 0.7),
    ("deck", "small_vessel", 2.3),
]


@pytest.mark.parametrize(("kind", "motion", "t"), _SKIP_CASES)
def test_clearance_bounds_every_foot_gap_and_the_skipped_wrench_is_the_model(kind, motion, t):
    """``contact.clearance`` is a lower bound on every foot's gap whatever the attitude, and the
    plant's ``contact_wrench`` (which skips the model while the clearance is positive) gives
    exactly zero there and the full model's force and moment otherwise, on flat ground and on
    moving decks."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    gear = _plant().ground.gear
    surface = deck.flat_ground(0.0) if kind == "flat" else deck.named_surface(motion, (0, 0, 0))

    c_z = float(deck.surface_pose(f(t), surface)[0][2])  # heights are taken above the centre

    @jax.jit
    def evaluate(pos, vel, eul, rates):
        pose = deck.surface_pose(f(t), surface)
        cs = contact.contact(f(t), pos, vel, eul, rates, gear, surface, pose)
        wrench = contact.contact_wrench(f(t), pos, vel, eul, rates, gear, surface, pose)
        return cs, contact.clearance(pos, gear, pose), wrench

    ang = st.floats(-math.pi, math.pi)
    small = st.floats(-2.0, 2.0)
    seen = {"clear": 0, "near": 0}

    @settings(max_examples=60, deadline=None)
    @given(st.floats(-0.1, 0.6), ang, st.floats(-1.5, 1.5), ang, small, small, small)
    def check(z, phi, theta, psi, vx, vz, rate):
        cs, bound, (force, moment) = evaluate(
            f([0.1, -0.05, c_z + z]), f([vx, 0.3, vz]), f([phi, theta, psi]), f([rate, -rate, 0.5])
        )
        bound = float(bound)
        assert bound <= float(np.min(np.asarray(cs.gap))) + 1e-12
        if bound > 0.0:
            seen["clear"] += 1
            assert np.all(np.asarray(cs.load) == 0.0)
            assert np.all(np.asarray(force) == 0.0) and np.all(np.asarray(moment) == 0.0)
            assert np.all(np.asarray(cs.force) == 0.0) and np.all(np.asarray(cs.moment) == 0.0)
        else:
            seen["near"] += 1
            scale = 1.0 + float(np.max(np.abs(np.asarray(cs.force))))
            np.testing.assert_allclose(force, cs.force, rtol=1e-13, atol=1e-13 * scale)
            np.testing.assert_allclose(moment, cs.moment, rtol=1e-13, atol=1e-13 * scale)

    check()
    assert seen["clear"] > 0 and seen["near"] > 0  # both branches were exercised


def test_the_skips_leave_the_plant_and_the_touchdown_bookkeeping_unchanged():
    """With the clearance above its margin, the plant's ``ground_wrench`` gives the full model's
    gains, force and moment, and the step's gear events give what evaluating the contact model
    gives: the status, no first contact and the same record (before the first contact)."""
    from softlanding.quadrotor import closed_loop as cl
    from softlanding.quadrotor.plant import ground_wrench
    from softlanding.quadrotor.scenarios import build_case

    p, s = build_case(
        scenario="landing", controller="adaptive", landing_gear=True,
        ground_effect_model="sanchez_cuevas",
    )  # fmt: skip
    g = p.plant.ground
    carry = cl.initial_carry(p, jax.random.key(0), s)
    pose = deck.surface_pose(f(0.0), g.surface)
    rng = np.random.default_rng(5)
    seen = 0

    @jax.jit
    def both(x, airborne):
        skip = cl._gear_events(x, f(1.0), f(1e-3), p, carry, jnp.bool_(True), jnp.bool_(False),
                               airborne)  # fmt: skip
        full = cl._gear_contact_events(x, f(1.0), f(1e-3), p, carry, jnp.bool_(True),
                                       jnp.bool_(False), airborne, False, pose)  # fmt: skip
        rt = contact.R_t(x[6:9])
        gain, force, moment = ground_wrench(f(1.0), x, g, rt)
        gain_f, cs = ground_terms(f(1.0), x, g, rt)
        return skip, full, (gain, force, moment), (gain_f, cs.force, cs.moment), contact.clearance(
            x[:3], g.gear, pose)  # fmt: skip

    for _ in range(30):
        x = np.zeros(12)
        x[:3] = [rng.normal(), rng.normal(), rng.uniform(0.0, 0.6)]
        x[3:6] = rng.normal(0.0, 1.0, 3)
        x[6:9] = rng.uniform(-1.0, 1.0, 3)
        x[9:] = rng.normal(0.0, 1.0, 3)
        airborne = jnp.int32(int(rng.integers(0, 2)) * cl.UPSET)
        skip, full, wr, wr_full, clear = both(jnp.asarray(x), airborne)
        np.testing.assert_array_equal(wr[0], wr_full[0])
        if float(clear) > contact.CLEARANCE_MARGIN_M:
            seen += 1
            assert int(skip[0]) == int(full[0]) == int(airborne)
            assert not bool(skip[1]) and not bool(full[1])
            np.testing.assert_array_equal(skip[2], full[2])
            assert np.all(np.asarray(wr[1]) == 0.0) and np.all(np.asarray(wr_full[1]) == 0.0)
            assert np.all(np.asarray(wr[2]) == 0.0) and np.all(np.asarray(wr_full[2]) == 0.0)
        else:
            np.testing.assert_allclose(wr[1], wr_full[1], rtol=1e-13, atol=1e-10)
    assert 5 <= seen < 30  # both sides of the margin were tried
