"""Moving deck (issue 17): surface, heave estimator, deck-relative reference, deck landings."""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from pydantic import ValidationError

from softlanding.core.errors import InputError
from softlanding.io.config import load_config
from softlanding.quadrotor import deck, deck_track
from softlanding.quadrotor.closed_loop import STATUS, outcomes, simulate
from softlanding.quadrotor.config import (
    QuadrotorConfig,
    build_from_config,
    check_config,
    flight_steps,
    success_criteria,
)
from softlanding.quadrotor.reference import ref_state
from softlanding.quadrotor.scenarios import build_case

CENTRE = (5.0, 5.0, 0.0)


def test_flat_ground_matches_a_still_deck():
    """The static fast path (FlatGround) gives what a deck with zero amplitudes gives."""
    flat = deck.flat_ground(0.3)
    still = deck.make_surface((0.0, 0.0, 0.3))
    p = jnp.array([[1.0, 2.0, 0.5], [-0.4, 0.1, 0.2]])
    t = jnp.asarray(1.7)
    for a, b in zip(deck.surface_pose(t, flat), deck.surface_pose(t, still), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-15)
    np.testing.assert_allclose(deck.height_below(p, t, flat), deck.height_below(p, t, still))
    np.testing.assert_allclose(deck.point_velocity(p, t, flat), 0.0)
    np.testing.assert_allclose(deck.deck_state(t, flat), deck.deck_state(t, still))


def test_deck_motion_derivatives_and_named_sources():
    sp = deck.named_surface("small_vessel", CENTRE)
    t = jnp.asarray(2.3)
    q, qd, qdd = deck.motion(t, sp)
    num = jax.jacfwd(lambda s: deck.motion(s, sp)[0])(t)
    np.testing.assert_allclose(qd, num, rtol=1e-12)
    np.testing.assert_allclose(qdd, jax.jacfwd(lambda s: deck.motion(s, sp)[1])(t), rtol=1e-12)
    # the carrier deck in sea state 4: 2.2274 ft of heave at 0.3491 rad/s (module docstring)
    ss4 = deck.named_surface("sea_state_4", CENTRE)
    assert float(ss4.amp[0, 0]) == pytest.approx(2.2274 * 0.3048)
    assert float(ss4.period[0, 0]) == pytest.approx(2 * math.pi / 0.3491)
    assert float(ss4.amp[1, 0]) == pytest.approx(math.radians(0.6223))
    # normal of a rolled deck: roll about x tilts it towards -y
    rolled = deck.make_surface((0.0, 0.0, 0.0), roll=[(0.1, 4.0, math.pi / 2)])
    _, n, _, _ = deck.surface_pose(jnp.asarray(0.0), rolled)
    np.testing.assert_allclose(n, [0.0, -math.sin(0.1), math.cos(0.1)], atol=1e-12)


def test_heave_estimator_tracks_a_noisy_sinusoid():
    """The white-jerk Kalman filter follows a 0.5 m, 6 s heave from noisy heave and heave-rate
    samples: its heave error is well below the sensor noise, its rate and acceleration close."""
    dt, a, w = 1e-3, 0.5, 2 * math.pi / 6.0
    dk = deck_track.make_params(dt=dt, heave_noise_m=0.05, heave_rate_noise_mps=0.05)
    n = 12000
    ts = jnp.arange(n) * dt
    noise = 0.05 * jax.random.normal(jax.random.key(3), (n, 2))
    z = jnp.stack([a * jnp.sin(w * ts), a * w * jnp.cos(w * ts)], axis=1) + noise

    def body(s, zk):
        s = deck_track.step(s, zk, jnp.ones(()), dk)
        return s, s[:3]

    _, est = jax.lax.scan(body, deck_track.init_state(dk), z)
    est = np.asarray(est)[4000:]
    t = np.asarray(ts)[4000:]
    truth = np.stack([a * np.sin(w * t), a * w * np.cos(w * t), -a * w * w * np.sin(w * t)], 1)
    rms = np.sqrt(np.mean((est - truth) ** 2, axis=0))
    assert rms[0] < 0.01  # 5 cm sensor noise -> under 1 cm
    assert rms[1] < 0.02
    assert rms[2] < 0.25 * a * w * w  # acceleration: from differentiated noisy rates
    # without samples it predicts only (no NaN from a missing or non-finite sample)
    s = deck_track.step(deck_track.init_state(dk), jnp.array([jnp.nan, 1.0]), jnp.ones(()), dk)
    assert np.all(np.isfinite(np.asarray(s)))


def test_deck_reference_adds_the_predicted_heave_and_its_derivatives():
    p, _ = build_case(scenario="deck")
    rp, dk = p.ctrl.ref, p.ctrl.deck
    s = deck_track.init_state(dk).at[:3].set(jnp.array([0.4, -0.2, 0.3]))
    tau = float(dk.horizon)
    # high up (nominal z far above touchdown + H): no deck term
    t_hi = jnp.asarray(0.5)
    pr, vr, ar, b = deck_track.reference(t_hi, rp, s, dk)
    p0, v0, a0 = ref_state(t_hi, rp)
    assert float(b) == 0.0
    np.testing.assert_allclose(pr, p0)
    # after the nominal descent the blend is 1: the whole predicted heave, its rate and accel.
    t_lo = jnp.asarray(float(rp.t_descent) + 0.5)
    pr, vr, ar, b = deck_track.reference(t_lo, rp, s, dk)
    p0, v0, a0 = ref_state(t_lo, rp)
    assert float(b) == 1.0
    h, hd, hdd = 0.4, -0.2, 0.3
    assert float(pr[2] - p0[2]) == pytest.approx(h + hd * tau + 0.5 * hdd * tau**2)
    assert float(vr[2] - v0[2]) == pytest.approx(hd + hdd * tau)
    assert float(ar[2] - a0[2]) == pytest.approx(hdd)
    np.testing.assert_allclose(pr[:2], p0[:2])
    # inside the blend the velocity is the time derivative of the position (autodiff)
    t_mid = None
    for tt in np.linspace(0.0, float(rp.t_descent), 301):
        if 0.2 < float(deck_track.reference(jnp.asarray(tt), rp, s, dk)[3]) < 0.8:
            t_mid = tt
            break
    assert t_mid is not None
    # inside the blend: v = d/ds [z_nom(s) + b(s) h_pred(s)] at s = t (the prediction is about
    # the present time), i.e. v_nom + b' h_pred + b (h' + h'' tau); b' by central differences
    eps = 1e-5
    v_mid = deck_track.reference(jnp.asarray(t_mid), rp, s, dk)[1][2]
    b_of = lambda tq: deck_track.blend(ref_state(jnp.asarray(tq), rp)[0][2], rp, dk)  # noqa: E731
    hp = h + hd * tau + 0.5 * hdd * tau**2
    db = (float(b_of(t_mid + eps)) - float(b_of(t_mid - eps))) / (2 * eps)
    v_nom = float(ref_state(jnp.asarray(t_mid), rp)[1][2])
    expect = v_nom + db * hp + float(b_of(t_mid)) * (hd + hdd * tau)
    assert float(v_mid) == pytest.approx(expect, rel=1e-6, abs=1e-9)


def _cfg(*sets: str) -> QuadrotorConfig:
    return load_config(QuadrotorConfig, None, list(sets))


def test_deck_config_checks_and_build():
    cfg = _cfg("deck.motion=custom", "deck.heave=[[0.5, 6.0, 0.0]]", "deck.roll=[[2.0, 8.0, 1.0]]")
    check_config(cfg, "deck")
    assert flight_steps(cfg, "deck")[0] == 30.0
    p, s = build_from_config(cfg, "deck", "di", record=False)
    assert s.deck and p.ctrl.deck is not None and p.deck_noise is not None
    sp = p.plant.ground.surface
    assert float(sp.amp[0, 0]) == 0.5 and float(sp.amp[1, 0]) == pytest.approx(math.radians(2.0))
    np.testing.assert_allclose(sp.centre, [5.0, 5.0, 0.0])  # under the target
    # the landing scenario never builds deck terms
    p2, s2 = build_from_config(cfg, "landing", "di", record=False)
    assert not s2.deck and p2.ctrl.deck is None and p2.plant.ground is None
    # lists with a named motion, too large an amplitude, too many components, bad period
    for sets in (
        ("deck.heave=[[0.5, 6.0, 0.0]]",),
        ("deck.motion=custom", "deck.heave=[[6.0, 6.0, 0.0]]"),
        ("deck.motion=custom", "deck.roll=[[25.0, 6.0, 0.0]]"),
        ("deck.motion=custom", "deck.heave=[[0.1,5,0],[0.1,5,0],[0.1,5,0],[0.1,5,0]]"),
        ("deck.motion=custom", "deck.heave=[[0.1, 0.1, 0.0]]"),
    ):
        with pytest.raises((InputError, ValidationError)) as e:
            _cfg(*sets)
        assert "deck" in str(e.value)
    # a start that the deck's heave could reach
    low = _cfg("deck.motion=custom", "deck.heave=[[3.0, 8.0, 0.0]]", "initial.position_m=[4,4,2.5]")
    with pytest.raises(InputError, match=r"initial\.position_m\[2\]"):
        check_config(low, "deck")
    with pytest.raises(InputError, match=r"deck\.sensor_rate_hz"):
        check_config(_cfg("deck.sensor_rate_hz=300"), "deck")


DECKS = {
    "sea_state_4": deck.named_surface("sea_state_4", CENTRE),
    "sea_state_6": deck.named_surface("sea_state_6", CENTRE),
    "small_vessel": deck.named_surface("small_vessel", CENTRE),
    # heave 0.5 m at 1 s: 19.7 m/s^2 of deck acceleration, twice what the X-4 can follow
    "too_fast": deck.make_surface(CENTRE, heave=[(0.5, 1.0, 0.0)]),
}


@pytest.fixture(scope="module")
def deck_landings():
    """Adaptive controller with the landing gear on four decks: one compiled program (the deck
    motion is a parameter)."""
    res = {}
    f = None
    for name, sp in DECKS.items():
        p, s = build_case(scenario="deck", controller="adaptive", landing_gear=True, surface=sp)
        f = f or jax.jit(lambda p_, k_, s=s: simulate(p_, k_, s))
        out = f(p, jax.random.key(0))
        res[name] = {k: np.asarray(v) for k, v in outcomes(out).items()}
    return res, float(p.thrust_max)


@pytest.mark.parametrize("name", ["sea_state_4", "sea_state_6", "small_vessel"])
def test_lands_on_three_deck_motions(deck_landings, name):
    res, tmax = deck_landings
    o = res[name]
    assert STATUS[int(o["status"])] == "touchdown"
    crit = success_criteria(o, tmax, "deck")
    assert all(crit.values()), crit
    assert set(crit) >= {"relative_vertical_speed_le_0.3", "relative_tilt_le_5deg", "settled"}
    # relative to the deck: the sink rate of the reference (0.1 m/s) plus the tracking error
    assert 0.0 < float(o["contact_speed_mps"]) <= 0.3
    assert float(o["deck_tracking_error_max_m"]) < 0.3
    assert o["settled"] == 1.0 and o["tipped_over"] == 0.0


def test_a_deck_faster_than_the_vehicle_fails_with_its_own_status(deck_landings):
    res, tmax = deck_landings
    o = res["too_fast"]
    assert STATUS[int(o["status"])] == "deck_not_followed"
    assert float(o["deck_tracking_error_max_m"]) > 0.3
    assert not success_criteria(o, tmax, "deck")["touchdown"]


# ------------------------------------------------------------------------- a random JONSWAP sea
def test_jonswap_spectrum_and_its_discretised_sea():
    """DNV-RP-C205 section 3.5.5: gamma = 1 is Pierson-Moskowitz; the spectrum carries about
    H_s^2 / 16 and peaks at 2 pi / T_p; the random-phase sea has that variance, and the same seed
    gives the same sea."""
    hs, tp = 1.2, 7.0
    wp = 2 * math.pi / tp
    w = np.linspace(0.05, 12.0, 200_001)
    pm = 5 / 16 * hs**2 * wp**4 * w**-5 * np.exp(-1.25 * (w / wp) ** -4)
    np.testing.assert_allclose(deck.jonswap_spectrum(w, hs, tp, 1.0), pm, rtol=1e-14)
    s = deck.jonswap_spectrum(w, hs, tp)
    m0 = float(np.sum(0.5 * (s[1:] + s[:-1]) * np.diff(w)))
    assert m0 == pytest.approx(hs**2 / 16, rel=0.02)  # A_gamma's normalisation is approximate
    assert w[np.argmax(s)] == pytest.approx(wp, rel=1e-3)
    assert np.max(s) / np.max(pm) == pytest.approx((1 - 0.287 * math.log(3.3)) * 3.3, rel=1e-3)
    heave, roll, pitch = deck.jonswap_components(hs, tp, n=32, seed=7)
    a = np.array([c[0] for c in heave])
    assert len(heave) == len(roll) == len(pitch) == 32
    assert 4 * math.sqrt(np.sum(a**2) / 2) == pytest.approx(hs, rel=0.01)
    assert deck.jonswap_components(hs, tp, n=32, seed=7) == (heave, roll, pitch)
    assert deck.jonswap_components(hs, tp, n=32, seed=8)[0] != heave
    with pytest.raises(ValueError, match="JONSWAP"):
        deck.jonswap_components(hs, 0.0)


def test_jonswap_deck_follows_the_sea_surface():
    """The deck heaves with the sea surface at its centre and its normal is the surface normal
    (the signs of roll and pitch against the slopes), for waves travelling at 30 deg."""
    hs, tp, heading = 0.8, 6.0, 30.0
    heave, roll, pitch = deck.jonswap_components(hs, tp, heading_deg=heading, n=24, seed=3)
    sp = deck.surface_deg(CENTRE, heave, roll, pitch)
    a = np.array([c[0] for c in heave])
    w = 2 * np.pi / np.array([c[1] for c in heave])
    ph = np.array([c[2] for c in heave])
    k = w**2 / 9.80665
    b = math.radians(heading)

    def eta(x, y, t):  # the long-crested sea, independently of the deck model
        return float(np.sum(a * np.sin(w * t - k * (x * math.cos(b) + y * math.sin(b)) + ph)))

    worst = 0.0
    for t in np.linspace(0.0, 40.0, 17):
        c, n, _, _ = (np.asarray(v) for v in deck.surface_pose(jnp.asarray(t), sp))
        assert c[2] == pytest.approx(eta(0.0, 0.0, t), abs=1e-12)
        d = 1e-5
        ex = (eta(d, 0.0, t) - eta(-d, 0.0, t)) / (2 * d)
        ey = (eta(0.0, d, t) - eta(0.0, -d, t)) / (2 * d)
        normal = np.array([-ex, -ey, 1.0]) / math.sqrt(1 + ex * ex + ey * ey)
        tilt = math.acos(normal[2])
        err = math.acos(min(1.0, float(np.dot(n, normal))))
        assert err <= 0.05 * tilt + 1e-6  # the small-angle Euler form: second order in the slope
        worst = max(worst, tilt)
    assert worst > math.radians(1.0)  # the check saw real slopes


def test_jonswap_config_keys():
    # the default sea, as docs/quadrotor.md quotes it: 0.25 m/s^2 and 1.5 deg RMS
    heave, roll, pitch = _cfg("deck.motion=jonswap").deck.components()
    a, w = (np.array([c[i] for c in heave]) for i in (0, 1))
    w = 2 * np.pi / w
    tilt = np.radians([c[0] for c in roll + pitch])
    assert math.sqrt(np.sum((a * w * w) ** 2) / 2) == pytest.approx(0.25, abs=0.01)
    assert math.degrees(math.sqrt(np.sum(tilt**2) / 2)) == pytest.approx(1.5, abs=0.05)
    cfg = _cfg("deck.motion=jonswap", "deck.wave_height_m=0.4", "deck.wave_components=16")
    check_config(cfg, "deck")
    p, _ = build_from_config(cfg, "deck", "adaptive", record=False)
    sp = p.plant.ground.surface
    assert sp.amp.shape == (3, 16)
    a = np.asarray(sp.amp[0])
    assert 4 * math.sqrt(np.sum(a**2) / 2) == pytest.approx(0.4, rel=0.02)  # 16 bands: coarse
    for sets in (
        ("deck.wave_height_m=0.4",),  # a JONSWAP key with a named motion
        ("deck.motion=jonswap", "deck.wave_height_m=0"),
        ("deck.motion=jonswap", "deck.peak_period_s=1"),
        ("deck.motion=jonswap", "deck.peak_enhancement=0.5"),
        ("deck.motion=jonswap", "deck.wave_components=2"),
    ):
        with pytest.raises((InputError, ValidationError)) as e:
            _cfg(*sets)
        assert "deck" in str(e.value) or "wave" in str(e.value) or "peak" in str(e.value)


def test_lands_on_a_jonswap_sea():
    """The default random sea (H_s 0.5 m, T_p 6 s, 24 sinusoids): the adaptive controller with
    the landing gear lands within the deck criteria."""
    cfg = _cfg("deck.motion=jonswap", "landing_gear.enabled=true")
    check_config(cfg, "deck")
    p, s = build_from_config(cfg, "deck", "adaptive", record=False)
    o = {k: np.asarray(v) for k, v in outcomes(jax.jit(partial(simulate, settings=s))(
        p, jax.random.key(0))).items()}  # fmt: skip
    assert STATUS[int(o["status"])] == "touchdown"
    crit = success_criteria(o, float(p.thrust_max), "deck")
    assert all(crit.values()), crit
