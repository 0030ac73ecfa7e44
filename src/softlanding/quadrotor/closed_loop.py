"""Pure-JAX closed-loop quadrotor simulation: ``simulate(params, key, settings)``.

Contract (for Monte Carlo campaigns and the CLI)
------------------------------------------------
* ``params`` : :class:`SimParams`, a pytree (NamedTuple) of float64 JAX arrays only. Every field
  may be dispersed and the function ``jax.vmap``-ed over a leading batch axis of any subset of
  fields (use ``jax.tree.map`` to stack). Truth and controller model are separate:
  ``params.plant`` is the true vehicle (mass, inertia, flapping ``c1, c2, k_beta``,
  misalignment), ``params.ctrl`` is what the controller believes (its mass/inertia, gains,
  reference, EKF noise model).
* ``key`` : a JAX PRNG key. The noise of block ``b`` of :data:`NOISE_BLOCK` steps is drawn from
  ``fold_in(key, b)``, so the same key gives the same run bit for bit, whatever the batch and
  whether or not a history is recorded.
* ``settings`` : :class:`SimSettings`, static and hashable (controller kind, weight-update rule,
  number of steps, sensor decimations, history decimation). Pass it with
  ``jax.jit(simulate, static_argnums=2)`` or use :func:`make_simulator`.
* Output: :class:`SimOutput` (scalars + optional decimated history). :func:`outcomes` returns
  the scalar outcome dict (status code, touchdown horizontal error, vertical speed, tilt,
  position/attitude RMS errors, rotor thrust min/max, ...).

Time loop: ``settings.n_steps`` steps (period ``params.ctrl.dt``) in blocks of
:data:`NOISE_BLOCK`; touchdown (CoG height <= ``params.h_gear``) is an event: the state is
frozen from then on (masking) and the touchdown values are recorded. Status codes are in
:data:`STATUS`. With a history (``record_every > 0``) the blocks are one ``lax.scan`` of fixed
length; without one they are a ``lax.while_loop`` that stops after the block in which the run
ended (under ``vmap``: when every lane has ended), which gives the same outputs.

Per step: sensors (noise from the key) -> :func:`~softlanding.quadrotor.controller.controller_step`
-> optional first-order motor lag (exact discretisation) -> one RK4 step of the plant with the
wind (steady + first-order Gauss-Markov gusts, :func:`~softlanding.quadrotor.aero.wind_at`)
-> event checks -> running metrics.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from softlanding.core.rotations import R_r, R_t, tilt_angle
from softlanding.core.runtime import require_x64
from softlanding.core.smalllinalg import mv
from softlanding.quadrotor import deck, ekf, turbulence
from softlanding.quadrotor.aero import wind_at
from softlanding.quadrotor.contact import CLEARANCE_MARGIN_M, clearance
from softlanding.quadrotor.controller import (
    ControllerParams,
    ControllerSettings,
    ControllerState,
    Measurement,
    controller_step,
    init_state,
)
from softlanding.quadrotor.plant import (
    ATT,
    POS,
    RATE,
    VEL,
    PlantParams,
    dynamics,
    euler_accel,
    gear_state,
)

#: status codes (``SimOutput.status``)
STATUS = {
    0: "running",
    1: "touchdown",
    2: "crash",
    3: "upset",
    4: "non_finite",
    5: "timeout",
    6: "tipped_over",
    7: "deck_not_followed",
}
RUNNING, TOUCHDOWN, CRASH, UPSET, NONFINITE, TIMEOUT, TIPPED_OVER, DECK_NOT_FOLLOWED = range(8)
#: former name of ``UPSET`` (tilt beyond ``tilt_tipover`` in flight: an unrecoverable upset)
TIPOVER = UPSET
#: landing gear: a vehicle is settled when every foot carries load and its speed relative to the
#: surface stays below these for ``SETTLE_TIME_S`` (our definition, docs/assumptions.md)
SETTLE_SPEED_MPS = 0.02
SETTLE_RATE_RADPS = 0.05
SETTLE_TIME_S = 0.2
#: s, the run ends this long after the first foot contact at the latest (settled or not)
POST_CONTACT_S = 3.0
#: m, a bounce (all feet off the surface) or a slide (CoG travel along the surface after the
#: first contact) above these is reported as ``bounced`` / ``slid``
BOUNCE_FLAG_M = 0.005
SLIDE_FLAG_M = 0.05


class SimParams(NamedTuple):
    """Everything a run depends on except the static settings and the PRNG key (SI units).

    Attributes
    ----------
    plant : PlantParams, true vehicle and disturbances.
    ctrl : ControllerParams, controller model, gains, reference.
    thrust_max : N, true per-rotor limit.  motor_tau : s, first-order motor lag (0 = none).
    x0 : (12,) initial true state (position error = ``x0[:3] - ctrl.ref.p0``).
    wind : (3,) m/s steady wind.  gust_sigma : m/s, gust_tau : s (Gauss-Markov gusts).
    att_noise : rad, gyro_noise : rad/s, gps_pos_noise : m, gps_vel_noise : m/s (std).
    proc_noise : rad/s^2, white angular-acceleration noise on the plant (for EKF checks).
    h_gear : m, CoG height at ground contact.  v_crash : m/s, tilt_crash : rad, tilt_tipover :
    rad, event thresholds.  t_learn : s, metrics of the disturbance estimate start there.
    dryden : DrydenParams or None, Dryden turbulence (used when ``settings.turbulence ==
    "dryden"``).
    deck_noise : (6,) or None, std of the deck motion sensor ``[heave m, roll rad, pitch rad,
    heave' m/s, roll' rad/s, pitch' rad/s]`` (moving deck, ``settings.deck``).
    """

    plant: PlantParams
    ctrl: ControllerParams
    thrust_max: jax.Array
    motor_tau: jax.Array
    x0: jax.Array
    wind: jax.Array
    gust_sigma: jax.Array
    gust_tau: jax.Array
    att_noise: jax.Array
    gyro_noise: jax.Array
    gps_pos_noise: jax.Array
    gps_vel_noise: jax.Array
    proc_noise: jax.Array
    h_gear: jax.Array
    v_crash: jax.Array
    tilt_crash: jax.Array
    tilt_tipover: jax.Array
    t_learn: jax.Array
    dryden: turbulence.DrydenParams | None = None
    deck_noise: jax.Array | None = None


class SimSettings(NamedTuple):
    """Static settings. ``record_every = 0`` keeps no history (campaigns); otherwise every
    ``record_every``-th step is kept (the full-rate history is built first, then decimated).

    ``diagnostics = False`` skips the estimator and learning diagnostics: the true disturbance
    ``d(X)``, the NEES, saturation counts and the weight-norm maximum. The flight is the same
    bit for bit (none of them feeds back); their outcomes (``disturbance_rms_error``,
    ``disturbance_ekf_rms_error``, ``mean_nees``, ``saturation_fraction``,
    ``max_abs_weight``) are then NaN and their history entries NaN. Campaigns that do not
    report them use it: XLA does not remove unused quantities carried through the time loop.

    ``gear = True`` (needs ``params.plant.ground``): touchdown is the first contact of a foot
    (the contact forces of :mod:`softlanding.quadrotor.contact` act from then on), the motors
    are cut at that contact, and the run goes on until the vehicle has settled (status
    ``touchdown``, or ``crash`` when the contact itself was too fast or too tilted), tipped over
    (``tipped_over``: tilt beyond the gear's static tip angle) or ``POST_CONTACT_S`` have passed.
    ``gear = False``: the report's event, the CoG reaching ``h_gear`` freezes the state.

    ``turbulence``: ``"gauss_markov"`` (first-order gusts of ``gust_sigma, gust_tau``) or
    ``"dryden"`` (MIL-F-8785C low-altitude Dryden filters of ``params.dryden``,
    :mod:`softlanding.quadrotor.turbulence`).

    ``deck = True`` (moving deck, needs ``params.plant.ground``, ``params.deck_noise`` and
    ``params.ctrl.deck``): the deck motion sensor is sampled every ``deck_every`` steps, the
    touchdown values are relative to the surface (speed into it along its normal, tilt from its
    normal; without the gear model, contact is the CoG reaching ``h_gear`` above the surface),
    and a vehicle that strays more than ``ctrl.deck.max_error`` from the deck-tracking reference
    before contact ends with ``deck_not_followed`` (:mod:`softlanding.quadrotor.deck_track`).
    """

    n_steps: int
    controller: str = "adaptive"
    rule: str = "robust"
    att_every: int = 1
    gyro_every: int = 1
    gps_every: int = 1
    record_every: int = 0
    diagnostics: bool = True
    gear: bool = False
    turbulence: str = "gauss_markov"
    deck: bool = False
    deck_every: int = 1

    def controller_settings(self) -> ControllerSettings:
        return ControllerSettings(
            self.controller, self.rule, self.att_every, self.gyro_every, self.gps_every
        )


class _Metrics(NamedTuple):
    n: jax.Array
    n_learn: jax.Array
    pos_sq: jax.Array
    att_sq: jax.Array
    dist_sq: jax.Array  # (3,)
    dist_est_sq: jax.Array  # (3,) EKF-derived estimate vs truth
    thrust_min: jax.Array
    thrust_max: jax.Array
    n_sat: jax.Array
    w_norm_max: jax.Array
    nees_sum: jax.Array
    max_tilt: jax.Array
    deck_err: jax.Array  # m, largest |z - z_ref| while tracking the deck (0 without a deck)


class SimOutput(NamedTuple):
    """Result of :func:`simulate` (all arrays; batched under ``vmap``).

    status : int code (:data:`STATUS`).  t_end : s, touchdown/freeze time (or horizon).
    x_end : (12,) final (frozen) state.  td_horizontal_error : m.  td_vertical_speed : m/s
    (positive downwards).  td_tilt : rad.  metrics : running sums.  history : dict of (K, ...)
    arrays every ``record_every`` steps, or None.
    """

    status: jax.Array
    t_end: jax.Array
    x_end: jax.Array
    td_horizontal_error: jax.Array
    td_vertical_speed: jax.Array
    td_tilt: jax.Array
    metrics: _Metrics
    history: dict[str, jax.Array] | None
    gear: jax.Array | None = None


#: slots of the landing-gear record (``SimOutput.gear``, (11,))
G_T_TD, G_BOUNCE, G_LOAD, G_STILL, G_X_TD, G_Y_TD, G_V_TD, G_CODE, G_SLIDE, G_SETTLED, G_TIPPED = (
    range(11)
)


class _Carry(NamedTuple):
    x: jax.Array
    f_act: jax.Array
    cs: ControllerState
    gust: jax.Array
    status: jax.Array
    t_end: jax.Array
    td: jax.Array  # (3,) horizontal error, vertical speed, tilt
    m: _Metrics
    k: jax.Array
    gear: jax.Array  # (11,) landing-gear record, see G_*


def true_disturbance(x: jax.Array, u: jax.Array, p: SimParams, tau_model: jax.Array) -> jax.Array:
    """True ``d(X)`` [rad/s^2] as the controller's model sees it, eq. (1.3):

    the plant's Euler acceleration minus the nominal ``f0 + g tau`` (controller inertia, torque
    it believes it applied). Includes flapping, misalignment and model errors.
    """
    xdot = dynamics(0.0, x, u, p.plant)
    return xdot[RATE] - euler_accel(x[ATT], x[RATE], tau_model, p.ctrl.inertia)


NOISE_BLOCK = 50  # steps whose noise is drawn in one call (block b uses fold_in(key, b))
#: fold_in index of the Dryden filters' initial draw (above any block index)
TURB_INIT = 2**31 - 1
#: steps per iteration of the inner ``lax.scan`` (fewer loop trips and cross-step fusion on CPU)
UNROLL = 2


def _noise_block(key: jax.Array, b: jax.Array, length: int, width: int = 18) -> jax.Array:
    return jax.random.normal(jax.random.fold_in(key, b), (length, width))


def _noise_width(st: SimSettings) -> int:
    """Normals per step: 18 (sensors 12, gusts 3, process 3), + 2 for the Dryden filters,
    + 6 for the deck motion sensor (after the Dryden ones)."""
    dryden = turbulence.N_NOISE - 3 if st.turbulence == "dryden" else 0
    return 18 + dryden + (6 if st.deck else 0)


def _measure(x: jax.Array, p: SimParams, k: jax.Array, n: jax.Array, st: SimSettings):
    att = x[ATT] + p.att_noise * n[0:3]
    gyro = mv(R_r(x[ATT]), x[RATE]) + p.gyro_noise * n[3:6]
    pos = x[POS] + p.gps_pos_noise * n[6:9]
    vel = x[VEL] + p.gps_vel_noise * n[9:12]
    ok = lambda every: (k % every == 0).astype(x.dtype)  # noqa: E731
    deck_m, deck_ok = None, None
    if st.deck:
        i0 = _noise_width(st) - 6
        t = k * p.ctrl.dt
        deck_full = deck.deck_state(t, p.plant.ground.surface) + p.deck_noise * n[i0 : i0 + 6]
        deck_m, deck_ok = deck_full[jnp.array([0, 3])], ok(st.deck_every)
    meas = Measurement(
        att, gyro, pos, vel, ok(st.att_every), ok(st.gyro_every), ok(st.gps_every), deck_m, deck_ok
    )
    return meas, n[12:15], n[15:18]


def _rk4_with_k1(x: jax.Array, u: jax.Array, p: PlantParams, dt: jax.Array, t=0.0):
    """One RK4 step of the plant from time ``t``; also returns ``k1 = f(x, u)``."""
    k1 = dynamics(t, x, u, p)
    k2 = dynamics(t + 0.5 * dt, x + 0.5 * dt * k1, u, p)
    k3 = dynamics(t + 0.5 * dt, x + 0.5 * dt * k2, u, p)
    k4 = dynamics(t + dt, x + dt * k3, u, p)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), k1


def _step_active(carry: _Carry, noise: jax.Array, p: SimParams, st: SimSettings):
    dt = p.ctrl.dt
    x = carry.x
    t = carry.k * dt
    active = carry.status == RUNNING
    meas, n_gust, n_proc = _measure(x, p, carry.k, noise, st)
    thrusts, cs_new, info = controller_step(p.ctrl, st.controller_settings(), carry.cs, meas, t)
    touched = jnp.asarray(False)
    if st.gear:
        touched = jnp.isfinite(carry.gear[G_T_TD])  # a foot has touched
        thrusts = jnp.where(touched, 0.0, thrusts)  # motors cut at the first foot contact
    # motor lag (exact first-order discretisation; tau = 0 -> no lag)
    alpha = jnp.where(p.motor_tau > 0, -jnp.expm1(-dt / jnp.maximum(p.motor_tau, 1e-12)), 1.0)
    f_act = carry.f_act + alpha * (thrusts - carry.f_act)
    f_act = jnp.clip(f_act, 0.0, p.thrust_max)
    if st.turbulence == "dryden":
        # wind: steady + Dryden turbulence (quadrotor/turbulence.py), height above the surface
        z_surf = 0.0 if p.plant.ground is None else p.plant.ground.surface.centre[2]
        n_turb = jnp.concatenate([n_gust, noise[18:20]])
        gust, w_turb = turbulence.step(carry.gust, x[VEL], x[2] - z_surf, dt, p.dryden, n_turb)
        u = jnp.concatenate([f_act, wind_at(t, x[POS], p.wind, w_turb)])
    else:
        # wind: steady + Gauss-Markov gust, at the vehicle (aero.wind_at), held over the step
        a = jnp.exp(-dt / p.gust_tau)
        gust = a * carry.gust + p.gust_sigma * jnp.sqrt(1.0 - a * a) * n_gust
        u = jnp.concatenate([f_act, wind_at(t, x[POS], p.wind, gust)])
    x_new, xdot = _rk4_with_k1(x, u, p.plant, dt, t if st.gear else 0.0)
    x_new = x_new.at[RATE].add(dt * p.proc_noise * n_proc)
    # events
    tilt = tilt_angle(x_new[ATT])
    finite = jnp.all(jnp.isfinite(x_new)) & jnp.all(jnp.isfinite(thrusts))
    if st.deck and not st.gear:  # relative to the moving surface (the gear model has its own)
        surf = p.plant.ground.surface
        _, n_s, _, _ = deck.surface_pose(t + dt, surf)
        contact = deck.height_below(x_new[None, POS], t + dt, surf)[0] <= p.h_gear
        v_rel = x_new[VEL] - deck.point_velocity(x_new[None, POS], t + dt, surf)[0]
        v_down = -jnp.sum(v_rel * n_s)
        tilt_td = jnp.arccos(jnp.clip(jnp.sum(R_t(x_new[ATT])[:, 2] * n_s), -1.0, 1.0))
    else:
        contact = x_new[2] <= p.h_gear
        v_down = -x_new[5]
        tilt_td = tilt
    herr = jnp.sqrt(jnp.sum((x_new[:2] - p.ctrl.ref.target[:2]) ** 2))
    crash = (v_down > p.v_crash) | (tilt_td > p.tilt_crash)
    airborne = jnp.where(tilt > p.tilt_tipover, UPSET, RUNNING)
    deck_err = jnp.zeros(())
    if st.deck:  # the deck moves faster than the vehicle can follow (quadrotor/deck_track.py)
        tracking = info["deck_blend"] > 0.0
        deck_err = jnp.where(tracking, jnp.abs(x[2] - info["pos_ref"][2]), 0.0)
        lost = tracking & (deck_err > p.ctrl.deck.max_error)
        airborne = jnp.where(lost & (airborne == RUNNING), DECK_NOT_FOLLOWED, airborne)
    status = jnp.where(
        ~finite,
        NONFINITE,
        jnp.where(contact, jnp.where(crash, CRASH, TOUCHDOWN), airborne),
    )
    gear = carry.gear
    if st.gear:
        status, contact, gear, v_down, tilt_rel = _gear_events(
            x_new, t + dt, dt, p, carry, finite, crash, airborne, st.deck
        )
        if st.deck:
            tilt_td = tilt_rel
        x_next = jnp.where(active & finite, x_new, x)
        contact = contact & ~touched  # the touchdown values are those of the first contact
    else:
        x_frozen = x_new if st.deck else x_new.at[2].set(jnp.maximum(x_new[2], p.h_gear))
        x_next = jnp.where(active & finite, x_frozen, x)
    status = jnp.where(active, status, carry.status)
    if st.gear:
        gear = jnp.where(active, gear, carry.gear)
    td = jnp.where(active & contact, jnp.array([herr, v_down, tilt_td]), carry.td)
    t_end = jnp.where(active, t + dt, carry.t_end)
    # metrics while flying (before the first foot contact, with the gear model)
    m = carry.m
    flying = (active & ~touched) if st.gear else active
    fa = flying.astype(x.dtype)
    learn = fa * (t >= p.t_learn)
    pos_sq = jnp.sum((x[POS] - info["pos_ref"]) ** 2)
    att_err = ekf.wrap_angle(x[ATT] - info["eul_ref"])
    m = m._replace(
        n=m.n + fa,
        pos_sq=m.pos_sq + fa * pos_sq,
        att_sq=m.att_sq + fa * jnp.sum(att_err**2),
        thrust_min=jnp.where(flying, jnp.minimum(m.thrust_min, jnp.min(f_act)), m.thrust_min),
        thrust_max=jnp.where(flying, jnp.maximum(m.thrust_max, jnp.max(f_act)), m.thrust_max),
        max_tilt=jnp.where(flying, jnp.maximum(m.max_tilt, tilt_angle(x[ATT])), m.max_tilt),
        deck_err=jnp.where(flying, jnp.maximum(m.deck_err, deck_err), m.deck_err),
    )
    if st.diagnostics:
        # true d(X), eq. (1.3): plant Euler acceleration minus the controller's nominal model
        d_true = xdot[RATE] - euler_accel(x[ATT], x[RATE], info["tau_achieved"], p.ctrl.inertia)
        err = jnp.concatenate(
            [ekf.wrap_angle(info["eul_est"] - x[ATT]), info["rate_est"] - x[RATE]]
        )
        nees_k = ekf.nees(err, info["P"])
        thr_raw = info["thrusts_raw"]
        sat = jnp.any((thr_raw < 0.0) | (thr_raw > p.ctrl.thrust_max))
        m = m._replace(
            n_learn=m.n_learn + learn,
            dist_sq=m.dist_sq + learn * (info["d_hat"] - d_true) ** 2,
            dist_est_sq=m.dist_est_sq + learn * (info["d_est"] - d_true) ** 2,
            n_sat=m.n_sat + fa * sat,
            w_norm_max=jnp.where(
                active, jnp.maximum(m.w_norm_max, jnp.max(jnp.abs(cs_new.W))), m.w_norm_max
            ),
            nees_sum=m.nees_sum + fa * nees_k,
        )
    else:
        d_true = jnp.full(3, jnp.nan)
        nees_k = jnp.asarray(jnp.nan)
    cs_next = jax.tree.map(lambda a_, b_: jnp.where(active, a_, b_), cs_new, carry.cs)
    new = _Carry(x_next, f_act, cs_next, gust, status, t_end, td, m, carry.k + 1, gear)
    rec = {
        "t": t,
        "x": x,
        "thrusts": f_act,
        "eul_meas": meas.att,
        "eul_est": info["eul_est"],
        "rate_est": info["rate_est"],
        "eul_ref": info["eul_ref"],
        "eul_cmd": info["eul_cmd"],
        "pos_ref": info["pos_ref"],
        "xa": info["xa"],
        "d_true": d_true,
        "d_hat": info["d_hat"],
        "d_est": info["d_est"],
        "W": cs_new.W,
        "nees": nees_k,
        "P_diag": info["P_diag"],
        "active": fa,
    }
    if st.deck:
        rec["deck"] = deck.deck_state(t, p.plant.ground.surface)
        rec["deck_meas"] = meas.deck
        rec["deck_est"] = info["deck_est"]
    return new, rec


def _gear_events(
    x_new, t_new, dt, p: SimParams, carry: _Carry, finite, crash, airborne,
    on_deck=False,
):  # fmt: skip
    """Status and landing-gear record after a step with the contact model (see SimSettings).

    ``airborne``: the status before any contact (running, upset, deck_not_followed). ``crash``
    (the caller's, from the vertical speed and the tilt) judges the first contact; on a deck
    (``on_deck``) the speed into the surface and the tilt from its normal do.

    Before the first contact, while no foot can reach the surface (``contact.clearance``), the
    outcome is known without the contact model: no contact, the record unchanged and the
    airborne status (``lax.cond``; a select under ``jax.vmap``). Returns the status, whether
    this step is the first contact, the record, the speed into the surface and the tilt from
    its normal (the last two only meaningful at the first contact)."""
    g = p.plant.ground
    pose = deck.surface_pose(t_new, g.surface)  # once for the contact and what follows
    far = ~jnp.isfinite(carry.gear[G_T_TD]) & (
        clearance(x_new[POS], g.gear, pose) > CLEARANCE_MARGIN_M
    )

    def clear():
        status = jnp.where(~finite, NONFINITE, airborne).astype(carry.status.dtype)
        zero = jnp.zeros((), x_new.dtype)
        return status, jnp.bool_(False), carry.gear, zero, zero

    def near():
        return _gear_contact_events(
            x_new, t_new, dt, p, carry, finite, crash, airborne, on_deck, pose
        )

    return jax.lax.cond(far, clear, near)


def _gear_contact_events(
    x_new, t_new, dt, p: SimParams, carry: _Carry, finite, crash, airborne, on_deck, pose
):  # fmt: skip
    """:func:`_gear_events` with the contact model evaluated (``pose`` of the surface)."""
    g = p.plant.ground
    gear = carry.gear
    touched = jnp.isfinite(gear[G_T_TD])
    R = R_t(x_new[ATT])
    cs = gear_state(t_new, x_new, g, R, pose)
    first = ~touched & jnp.any(cs.gap < 0.0)
    # speed of the CoG relative to the surface point below it, along the surface normal
    c, n, c_dot, om_s = pose
    v_surf = c_dot + jnp.cross(om_s, x_new[POS] - c)  # deck.point_velocity at the CoG
    v_rel = x_new[VEL] - v_surf
    v_in = -jnp.sum(v_rel * n)
    now = touched | first
    feet = g.gear.feet
    tip_angle = jnp.arctan2(jnp.mean(jnp.sqrt(jnp.sum(feet[:, :2] ** 2, 1))), -jnp.mean(feet[:, 2]))
    # tilt relative to the surface normal
    zb = R[:, 2]
    tilt_rel = jnp.arccos(jnp.clip(jnp.sum(zb * n), -1.0, 1.0))
    om_b = mv(R_r(x_new[ATT]), x_new[RATE])
    om_rel = mv(R, om_b) - om_s
    still = (
        jnp.all(cs.load > 0.0)
        & (jnp.sqrt(jnp.sum(v_rel**2)) < SETTLE_SPEED_MPS)
        & (jnp.sqrt(jnp.sum(om_rel**2)) < SETTLE_RATE_RADPS)
    )
    still_t = jnp.where(now & still, gear[G_STILL] + dt, 0.0)
    settled = still_t >= SETTLE_TIME_S
    tipped = now & (tilt_rel > tip_angle)
    if on_deck:
        crash = (v_in > p.v_crash) | (tilt_rel > p.tilt_crash)
    td_code = jnp.where(first, jnp.where(crash, CRASH, TOUCHDOWN), gear[G_CODE])
    t_td = jnp.where(first, t_new, gear[G_T_TD])
    x_td = jnp.where(first, x_new[0], gear[G_X_TD])
    y_td = jnp.where(first, x_new[1], gear[G_Y_TD])
    slide = jnp.where(now, jnp.sqrt((x_new[0] - x_td) ** 2 + (x_new[1] - y_td) ** 2), 0.0)
    bounce = jnp.where(touched & jnp.all(cs.gap > 0.0), jnp.min(cs.gap), 0.0)
    new_gear = jnp.array(
        [
            t_td,
            jnp.maximum(gear[G_BOUNCE], bounce),
            jnp.maximum(gear[G_LOAD], jnp.max(cs.load)),
            still_t,
            x_td,
            y_td,
            jnp.where(first, v_in, gear[G_V_TD]),
            td_code,
            jnp.maximum(gear[G_SLIDE], slide),
            jnp.where(settled, 1.0, gear[G_SETTLED]),
            jnp.where(tipped, 1.0, gear[G_TIPPED]),
        ]
    )
    late = now & (t_new - t_td >= POST_CONTACT_S)
    td_int = td_code.astype(carry.status.dtype)
    status = jnp.where(
        ~finite,
        NONFINITE,
        jnp.where(
            tipped,
            TIPPED_OVER,
            jnp.where(
                settled | late,
                td_int,
                jnp.where(~now, airborne, RUNNING),
            ),
        ),
    )
    return status.astype(carry.status.dtype), first, new_gear, v_in, tilt_rel


def _step(carry: _Carry, noise: jax.Array, p: SimParams, st: SimSettings):
    """One step; after an event (status != running) only the clock advances (``lax.cond``:
    skipped work for single runs, a select under ``vmap``). The state stays frozen."""
    shapes = jax.eval_shape(partial(_step_active, p=p, st=st), carry, noise)[1]

    def frozen(c):
        rec = {k: jnp.zeros(v.shape, v.dtype) for k, v in shapes.items()}
        rec["t"] = (c.k * p.ctrl.dt).astype(rec["t"].dtype)
        rec["x"] = c.x
        return c._replace(k=c.k + 1), rec

    return jax.lax.cond(
        carry.status == RUNNING, lambda c: _step_active(c, noise, p, st), frozen, carry
    )


def initial_carry(
    p: SimParams, key: jax.Array | None = None, st: SimSettings | None = None
) -> _Carry:
    """Scan carry at ``t = 0`` (hover thrust on each rotor, controller initialised on ``x0``).

    With Dryden turbulence (``st.turbulence == "dryden"``) the filter states are drawn from
    their stationary distribution with ``fold_in(key, TURB_INIT)``."""
    x0 = p.x0
    cs = init_state(p.ctrl, x0[ATT], x0[RATE], x0[POS], x0[VEL])
    hover = p.plant.mass * p.plant.gravity / 4.0 * jnp.ones(4)
    z = jnp.zeros(())
    m = _Metrics(
        z, z, z, z, jnp.zeros(3), jnp.zeros(3), jnp.array(jnp.inf), jnp.array(-jnp.inf), z, z, z, z,
        z,
    )  # fmt: skip
    nan = jnp.nan
    gear = jnp.array([nan, 0.0, 0.0, 0.0, nan, nan, nan, 0.0, 0.0, 0.0, 0.0])
    gust = jnp.zeros(3)
    if st is not None and st.turbulence == "dryden":
        z_surf = 0.0 if p.plant.ground is None else p.plant.ground.surface.centre[2]
        k0 = jax.random.fold_in(key, TURB_INIT)
        gust = turbulence.initial_state(k0, x0[2] - z_surf, p.dryden)
    return _Carry(
        x0, hover, cs, gust, jnp.array(RUNNING), z, jnp.full(3, jnp.nan), m, jnp.array(0),
        gear,
    )  # fmt: skip


def simulate(params: SimParams, key: jax.Array, settings: SimSettings) -> SimOutput:
    """Run the closed loop for ``settings.n_steps`` steps (see module docstring).

    Traceable: ``jax.jit(simulate, static_argnums=2)`` and ``jax.vmap(simulate, (0, 0, None))``.
    Needs float64 (:func:`softlanding.configure`).
    """
    require_x64("softlanding.quadrotor.closed_loop.simulate")
    step = partial(_step, p=params, st=settings)
    carry = initial_carry(params, key, settings)
    rec_every = settings.record_every
    n_blocks = settings.n_steps // NOISE_BLOCK
    rest = settings.n_steps - n_blocks * NOISE_BLOCK

    def block(c, b):
        nb = _noise_block(key, b, NOISE_BLOCK, _noise_width(settings))
        c, recs = jax.lax.scan(step, c, nb, unroll=UNROLL)
        return c, (recs if rec_every > 0 else None)

    history = None
    if rec_every > 0:
        carry, recs = jax.lax.scan(block, carry, jnp.arange(n_blocks))
        history = jax.tree.map(lambda r: r.reshape((-1,) + r.shape[2:]), recs)
    else:
        # No history: stop after the block in which the run ended. Every later step would be
        # frozen (only the clock advances), so the outputs are the same bit for bit; under
        # ``vmap`` the loop runs until the last lane of the batch has ended.
        def more(s):
            c, b = s
            return (b < n_blocks) & (c.status == RUNNING)

        def next_block(s):
            c, b = s
            return block(c, b)[0], b + 1

        carry, _ = jax.lax.while_loop(more, next_block, (carry, jnp.asarray(0)))
        carry = carry._replace(k=jnp.asarray(n_blocks * NOISE_BLOCK, carry.k.dtype))
    if rest:
        noise = _noise_block(key, jnp.asarray(n_blocks), NOISE_BLOCK, _noise_width(settings))
        noise = noise[:rest]
        carry, recs_rest = jax.lax.scan(step, carry, noise)
        if history is not None:
            history = jax.tree.map(lambda a, b: jnp.concatenate([a, b], axis=0), history, recs_rest)
    if history is not None:
        history = jax.tree.map(lambda r: r[::rec_every], history)
    status = jnp.where(carry.status == RUNNING, TIMEOUT, carry.status)
    if settings.gear:  # touched down but still moving at the horizon: the touchdown status
        touched = jnp.isfinite(carry.gear[G_T_TD])
        status = jnp.where((carry.status == RUNNING) & touched, carry.gear[G_CODE], status)
        status = status.astype(carry.status.dtype)
    metrics = carry.m
    if not settings.deck:  # no deck: no tracking error (NaN, not a 0 that reads as perfect)
        metrics = metrics._replace(deck_err=jnp.asarray(jnp.nan))
    if not settings.diagnostics:  # not computed: NaN, never zeros that look like results
        nan = jnp.asarray(jnp.nan)
        metrics = metrics._replace(
            dist_sq=jnp.full(3, nan),
            dist_est_sq=jnp.full(3, nan),
            n_sat=nan,
            w_norm_max=nan,
            nees_sum=nan,
        )
    return SimOutput(
        status=status,
        t_end=carry.t_end,
        x_end=carry.x,
        td_horizontal_error=carry.td[0],
        td_vertical_speed=carry.td[1],
        td_tilt=carry.td[2],
        metrics=metrics,
        history=history,
        gear=carry.gear if settings.gear else None,
    )


def make_simulator(settings: SimSettings, batched: bool = False):
    """Jitted ``f(params, key) -> SimOutput`` (vmapped over a leading axis if ``batched``)."""
    f = partial(simulate, settings=settings)
    if batched:
        f = jax.vmap(f)
    return jax.jit(f)


def outcomes(out: SimOutput) -> dict[str, Any]:
    """Scalar outcomes of a run (works batched: every entry then has the batch shape).

    Keys: ``status`` (int code), ``touchdown_position_error_m`` (horizontal),
    ``touchdown_vertical_speed_mps``, ``touchdown_tilt_deg``, ``position_rms_error_m``,
    ``attitude_rms_error_deg`` (roll, pitch, yaw together), ``disturbance_rms_error`` (3,)
    [rad/s^2] network vs truth after ``t_learn``, ``disturbance_ekf_rms_error`` (3,),
    ``rotor_thrust_min_N``, ``rotor_thrust_max_N``, ``saturation_fraction``,
    ``max_abs_weight``, ``mean_nees``, ``max_tilt_deg``, ``sim_time_s``,
    ``deck_tracking_error_max_m`` (largest height error from the deck-tracking reference before
    contact; NaN off the deck scenario). On a deck the touchdown speed and tilt are relative to
    the deck (speed into it along its normal, tilt from its normal).

    Landing gear (NaN without the contact model): ``contact_speed_mps`` (CoG speed into the
    surface at the first foot contact, relative to the surface), ``bounce_height_m`` (highest
    lowest-foot height after the first contact), ``peak_leg_load_N``, ``slide_m`` (CoG travel
    along the surface after the first contact), ``settled``, ``tipped_over``, ``bounced``,
    ``slid`` (1.0 / 0.0), ``touchdown_time_s``.
    """
    m = out.metrics
    n = jnp.maximum(m.n, 1.0)
    nl = jnp.maximum(m.n_learn, 1.0)[..., None]
    return {
        "status": out.status,
        "touchdown_position_error_m": out.td_horizontal_error,
        "touchdown_vertical_speed_mps": out.td_vertical_speed,
        "touchdown_tilt_deg": jnp.degrees(out.td_tilt),
        "position_rms_error_m": jnp.sqrt(m.pos_sq / n),
        "attitude_rms_error_deg": jnp.degrees(jnp.sqrt(m.att_sq / n)),
        "disturbance_rms_error": jnp.sqrt(m.dist_sq / nl),
        "disturbance_ekf_rms_error": jnp.sqrt(m.dist_est_sq / nl),
        "rotor_thrust_min_N": m.thrust_min,
        "rotor_thrust_max_N": m.thrust_max,
        "saturation_fraction": m.n_sat / n,
        "max_abs_weight": m.w_norm_max,
        "mean_nees": m.nees_sum / n,
        "max_tilt_deg": jnp.degrees(m.max_tilt),
        "sim_time_s": out.t_end,
        "deck_tracking_error_max_m": m.deck_err,
        **_gear_outcomes(out),
    }


def _gear_outcomes(out: SimOutput) -> dict[str, Any]:
    if out.gear is None:
        nan = jnp.full(out.status.shape, jnp.nan)
        return {k: nan for k in GEAR_OUTCOMES}
    g = out.gear
    return {
        "contact_speed_mps": g[..., G_V_TD],
        "bounce_height_m": g[..., G_BOUNCE],
        "peak_leg_load_N": g[..., G_LOAD],
        "slide_m": g[..., G_SLIDE],
        "settled": g[..., G_SETTLED],
        "tipped_over": g[..., G_TIPPED],
        "bounced": (g[..., G_BOUNCE] > BOUNCE_FLAG_M).astype(g.dtype),
        "slid": (g[..., G_SLIDE] > SLIDE_FLAG_M).astype(g.dtype),
        "touchdown_time_s": g[..., G_T_TD],
    }


#: outcome keys of the landing gear (NaN without the contact model)
GEAR_OUTCOMES = (
    "contact_speed_mps", "bounce_height_m", "peak_leg_load_N", "slide_m", "settled",
    "tipped_over", "bounced", "slid", "touchdown_time_s",
)  # fmt: skip
