"""Stand-alone quadrotor controller: outer LQR loop, inner (adaptive) dynamic inversion, PID.

Contract (like a controller template): the controller is three pure functions,

* :func:`make_controller_params` (host side, builds gains from Riccati solutions),
* :func:`init_state` ``(cp, eul0, rate0, pos0, vel0) -> ControllerState``,
* :func:`controller_step` ``(cp, settings, state, meas, t) -> (thrusts (4,), state, info)``,

so it can fly against any plant (see ``examples/quadrotor_standalone.py``). Everything it uses
comes from the measurement (:class:`Measurement`) and its own state: it never sees the truth.

Per step (period ``cp.dt``):

1. EKF predict with last step's achieved torque, then update with the available measurements.
2. EKF disturbance estimate, eq. (2.9): ``d_est = d/dt(eul_dot_est) - f0 - g tau``.
3. Outer loop ``xi'' = w``, ``w = a_ref - K_pos [int e; e; e']`` with ``e = xi - xi_ref`` (LQR
   gains; the integral term is our addition so a mass error does not bias the descent),
   ``U = M (w + G)``, ``F = |U|``, ``phi_d = atan2(-U2, U3)``, ``theta_d = atan2(U1, sqrt(U2^2 +
   U3^2))`` (the report's sgn/acos formulas; its theta_d sign is a typo, see docs), ``psi_d = 0``.
   The commanded tilt is limited to ``tilt_max``.
4. A second-order command filter gives smooth ``eul_ref, eul_ref', eul_ref''``.
5. Inner loop, by ``settings.controller``:

   * ``"adaptive"``: modified state observer (1.5)/(1.6) ``X_a = [eul_a, w_a]`` with
     ``eul_a' = w_a + k_tau_att (eul_est - eul_a)``, ``w_a' = f0 + g tau + d_hat + k_tau (w_est -
     w_a)``; synthetic control ``v = eul_ref'' - K_in [eul_a - eul_ref; w_a - eul_ref']`` (1.8)
     and inversion (1.9)/(2.8): ``tau = J (R_r nu + R_r' w) + Omega x J Omega`` with
     ``nu = v - d_hat - k_tau (w_est - w_a)``; RBF networks ``d_hat = W Phi`` updated by (1.25).
   * ``"di"``: the same inversion with ``nu = v`` from the EKF state, no observer, no networks.
   * ``"pid"``: ``tau = J (eul_ref'' - Kp e - Ki int e - Kd e')`` on Euler-angle errors
     (no inversion), position loop PID as well (gains from LQR with integral action).

6. Allocation to ``F1..F4`` (front, right, back, left) with prioritised saturation to
   ``[0, T_max]`` (thrust, then roll/pitch, then yaw, :func:`allocate`); the observer and the
   EKF use the *achieved* torque.
7. Guard (:func:`_guard`): with finite measurements the returned thrusts are finite and within
   ``[0, T_max]`` and the returned state is finite, whatever the state (inverted, at gimbal
   lock, networks saturated); ``info["fallback"]`` says when it had to step in. Checked with
   hypothesis over the whole measurement space in ``tests/quadrotor/test_controller_robust.py``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.core.lqr import lqr
from softlanding.core.rotations import R_r, R_r_dot
from softlanding.core.runtime import require_x64
from softlanding.core.smalllinalg import mv
from softlanding.quadrotor import deck_track, ekf, rbf
from softlanding.quadrotor.plant import allocation_matrix, euler_accel
from softlanding.quadrotor.reference import RefParams, ref_state

CONTROLLERS = ("adaptive", "di", "pid")
RULES = ("robust", "paper")


class ControllerSettings(NamedTuple):
    """Static (hashable) choices: ``controller`` in CONTROLLERS, ``rule`` in RULES, and the
    sensor decimations (a sensor is sampled every ``*_every`` controller steps)."""

    controller: str = "adaptive"
    rule: str = "robust"
    att_every: int = 1
    gyro_every: int = 1
    gps_every: int = 1


class ControllerParams(NamedTuple):
    """Controller parameters (pytree of JAX arrays; the controller's *model* of the vehicle).

    Attributes
    ----------
    dt : s.  mass : kg.  inertia : (3,) kg m^2.  arm, kappa : m.  gravity : m/s^2.
    thrust_max : N per rotor.  k_pos : (3,) outer LQR ``[k_p, k_i, k_d]`` (integral action on
    the position error, clipped at ``int_pos_max`` [m s]).  k_att : (2, 3) inner LQR
    ``[k_p; k_d]`` per axis (roll, pitch, yaw).  k_pid_pos : (3,), k_pid_att : (3, 3)
    ``[k_p; k_i; k_d]`` (per axis for the attitude).  k_tau, k_tau_att : (3,) observer gains
    [1/s].  filt_wn : rad/s, filt_zeta : -, command filter.  tilt_max : rad.  tau_res : s,
    low-pass time constant of the residual ``d_est - d_hat`` (robust rule).
    rbf : RBFParams.  ekf : EKFParams.  p0_diag : (6,) initial EKF variances.  ref : RefParams.
    """

    dt: jax.Array
    mass: jax.Array
    inertia: jax.Array
    arm: jax.Array
    kappa: jax.Array
    gravity: jax.Array
    thrust_max: jax.Array
    k_pos: jax.Array
    int_pos_max: jax.Array
    k_att: jax.Array
    k_pid_pos: jax.Array
    k_pid_att: jax.Array
    k_tau: jax.Array
    k_tau_att: jax.Array
    filt_wn: jax.Array
    filt_zeta: jax.Array
    tilt_max: jax.Array
    tau_res: jax.Array
    rbf: rbf.RBFParams
    ekf: ekf.EKFParams
    p0_diag: jax.Array
    ref: RefParams
    deck: deck_track.DeckTrackParams | None = None


class Measurement(NamedTuple):
    """One sample of the sensors (``*_ok`` = 1 when that sensor delivered this step).

    A sensor's sample is used only when it is flagged and every component of it is finite: a
    non-finite sample (a glitch, a dropped packet written as NaN) is treated as not delivered,
    so it never reaches the EKF, the observer or the networks.

    att : (3,) rad, Euler 1-2-3.  gyro : (3,) rad/s, body rates.  pos : (3,) m, vel : (3,) m/s,
    GPS, inertial. deck : (2,) ``[m, m/s]`` heave and heave rate of the deck centre (moving
    deck only, :mod:`softlanding.quadrotor.deck_track`; None = no deck sensor), ``deck_ok``.
    """

    att: jax.Array
    gyro: jax.Array
    pos: jax.Array
    vel: jax.Array
    att_ok: jax.Array
    gyro_ok: jax.Array
    gps_ok: jax.Array
    deck: jax.Array | None = None
    deck_ok: jax.Array | None = None


class ControllerState(NamedTuple):
    """Internal state (all arrays). ``x_est, P``: EKF; ``xa``: observer; ``W``: (3, p) weights;
    ``G_prev``: last ``dPhi/dz``; ``rate_prev``: last EKF rates; ``tau_prev``: last achieved
    torque; ``filt``: command filter ``[eul_c, eul_c']``; ``int_pos, int_att``: PID integrators;
    ``pos, vel``: held GPS; ``resid``: low-passed ``d_est - d_hat`` (robust rule);
    ``started``: 0 before the first step; ``deck``: deck heave estimator (moving deck only,
    :func:`softlanding.quadrotor.deck_track.init_state`), None otherwise."""

    x_est: jax.Array
    P: jax.Array
    xa: jax.Array
    W: jax.Array
    G_prev: jax.Array
    rate_prev: jax.Array
    tau_prev: jax.Array
    filt: jax.Array
    int_pos: jax.Array
    int_att: jax.Array
    pos: jax.Array
    vel: jax.Array
    resid: jax.Array
    started: jax.Array
    deck: jax.Array | None = None


def _pd_gain(q: tuple[float, float], r: float) -> np.ndarray:
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    return lqr(A, B, np.diag(q), np.array([[r]]))[0][0]


def _pid_gain(q: tuple[float, float, float], r: float) -> np.ndarray:
    """LQR on ``[int e, e, e']`` of a double integrator -> ``[k_p, k_i, k_d]``."""
    A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    B = np.array([[0.0], [0.0], [1.0]])
    k = lqr(A, B, np.diag(q), np.array([[r]]))[0][0]
    return np.array([k[1], k[0], k[2]])


def make_controller_params(
    *,
    dt: float,
    mass: float,
    inertia: tuple[float, float, float],
    arm: float,
    kappa: float,
    thrust_max: float,
    ref: RefParams,
    gravity: float = 9.81,
    q_pos: tuple[float, float, float] = (0.5, 4.0, 1.0),
    int_pos_max: float = 2.0,
    q_att: tuple[float, float] = (1.0e4, 100.0),
    q_att_yaw: tuple[float, float] = (100.0, 10.0),
    q_pid_pos: tuple[float, float, float] = (1.0, 4.0, 1.0),
    q_pid_att: tuple[float, float, float] = (2.0e5, 1.0e4, 100.0),
    q_pid_att_yaw: tuple[float, float, float] = (500.0, 100.0, 10.0),
    k_tau: float = 20.0,
    k_tau_yaw: float = 5.0,
    k_tau_att: float = 20.0,
    filt_wn: float = 25.0,
    tilt_max_deg: float = 35.0,
    tau_res: float = 0.1,
    rbf_levels: int = 2,
    rbf_width: float = 1.0,
    rbf_scale: tuple[float, float, float, float] = (5.0, 5.0, 1.0, 1.0),
    gamma: float = 400.0,
    beta: tuple[float, float, float] = (1.0, 1.0, 1.0),
    theta: float = 1.0e-3,
    sigma_mod: float = 0.05,
    w_max: float = 50.0,
    delta: float = 0.05,
    att_noise_rad: float = 0.0087,
    gyro_noise_radps: float = 0.02,
    q_acc: float = 50.0,
    deck: deck_track.DeckTrackParams | None = None,
) -> ControllerParams:
    """Build :class:`ControllerParams`; LQR gains come from :func:`softlanding.core.lqr.lqr`.

    ``q_*`` are LQR state weights (control weight 1), per axis, for the double integrators
    ``xi'' = w`` (outer, augmented with the integral of the error: ``q_pos`` weighs
    ``[int e, e, e']``) and ``eul'' = v`` (inner); yaw has its own, lower weights because the
    rotor drag arm ``kappa`` is ~40x smaller than the arm (yaw torque is expensive). The RBF
    input is ``z = [vx, vy, phi_dot, theta_dot]`` (GPS velocity, EKF rates), scaled by
    ``rbf_scale``, with ``rbf_levels**4`` centres on a grid over ``[-1, 1]^4``. Needs float64
    (:func:`softlanding.configure`). ``deck`` (moving deck only) makes the outer loop track the
    deck's predicted heave (:mod:`softlanding.quadrotor.deck_track`).
    """
    require_x64("softlanding.quadrotor.controller.make_controller_params")
    centers = rbf.grid_centers(rbf_levels, 4)
    f = jnp.asarray
    rp = rbf.RBFParams(
        centers=f(centers),
        input_scale=f(np.asarray(rbf_scale, float)),
        width=f(rbf_width),
        gamma=f(gamma),
        beta=f(np.asarray(beta, float)),
        theta=f(np.full(4, theta)),
        sigma_mod=f(sigma_mod),
        w_max=f(w_max),
        delta=f(delta),
    )
    ep = ekf.EKFParams(
        q_acc=f(q_acc),
        q_att=f(1e-8),
        r_att=f(max(att_noise_rad, 1e-5)),
        r_gyro=f(max(gyro_noise_radps, 1e-5)),
    )
    p0 = np.concatenate([np.full(3, max(att_noise_rad, 1e-3) ** 2), np.full(3, 1e-2)])
    return ControllerParams(
        dt=f(dt),
        mass=f(mass),
        inertia=f(np.asarray(inertia, float)),
        arm=f(arm),
        kappa=f(kappa),
        gravity=f(gravity),
        thrust_max=f(thrust_max),
        k_pos=f(_pid_gain(q_pos, 1.0)),
        int_pos_max=f(int_pos_max),
        k_att=f(np.stack([_pd_gain(q_att, 1.0)] * 2 + [_pd_gain(q_att_yaw, 1.0)], axis=1)),
        k_pid_pos=f(_pid_gain(q_pid_pos, 1.0)),
        k_pid_att=f(
            np.stack([_pid_gain(q_pid_att, 1.0)] * 2 + [_pid_gain(q_pid_att_yaw, 1.0)], axis=1)
        ),
        k_tau=f(np.array([k_tau, k_tau, k_tau_yaw])),
        k_tau_att=f(np.full(3, k_tau_att)),
        filt_wn=f(filt_wn),
        filt_zeta=f(1.0),
        tilt_max=f(np.radians(tilt_max_deg)),
        tau_res=f(tau_res),
        rbf=rp,
        ekf=ep,
        p0_diag=f(p0),
        ref=ref,
        deck=deck,
    )


def init_state(
    cp: ControllerParams, eul0: jax.Array, rate0: jax.Array, pos0: jax.Array, vel0: jax.Array
) -> ControllerState:
    """Initial controller state from the first (or assumed) attitude/rate and GPS fix."""
    p = cp.rbf.centers.shape[0]
    s0 = jnp.concatenate([eul0, rate0])
    zero3 = jnp.zeros(3)
    return ControllerState(
        x_est=s0,
        P=jnp.diag(cp.p0_diag),
        xa=s0,
        W=jnp.zeros((3, p)),
        G_prev=jnp.zeros((p, 4)),
        rate_prev=rate0,
        tau_prev=zero3,
        filt=jnp.concatenate([eul0 * jnp.array([1.0, 1.0, 1.0]), zero3]),
        int_pos=zero3,
        int_att=zero3,
        pos=pos0,
        vel=vel0,
        resid=zero3,
        started=jnp.zeros(()),
        deck=None if cp.deck is None else deck_track.init_state(cp.deck),
    )


def invert_attitude(
    eul: jax.Array, rate: jax.Array, nu: jax.Array, inertia: jax.Array
) -> jax.Array:
    """Body torque [N m] giving Euler acceleration ``nu`` under the nominal model, eq. (2.8).

    ``tau = J (R_r nu + R_r_dot eul_dot) + Omega x J Omega`` (exact inverse of
    :func:`~softlanding.quadrotor.plant.euler_accel`).
    """
    om = mv(R_r(eul), rate)
    return inertia * (mv(R_r(eul), nu) + mv(R_r_dot(eul, rate), rate)) + jnp.cross(om, inertia * om)


def thrust_and_attitude(
    U: jax.Array,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Total thrust ``F = |U|`` [N] and ``phi_d``, ``theta_d`` [rad] with ``R_t(phi_d, theta_d,
    psi) e3 F = U`` for any ``psi`` (section 2.2; atan2 forms of the report's sgn/acos formulas,
    valid for ``U3 > 0``)."""
    F = jnp.sqrt(jnp.sum(U * U))
    phi_d = jnp.arctan2(-U[1], U[2])
    theta_d = jnp.arctan2(U[0], jnp.sqrt(U[1] ** 2 + U[2] ** 2))
    return F, phi_d, theta_d


def allocation_inverse(arm: jax.Array, kappa: jax.Array) -> jax.Array:
    """Closed-form inverse of :func:`~softlanding.quadrotor.plant.allocation_matrix`, (4, 4).

    ``F1 = F/4 - tau_y/(2d) + tau_z/(4k)``, ``F2 = F/4 - tau_x/(2d) - tau_z/(4k)``,
    ``F3 = F/4 + tau_y/(2d) + tau_z/(4k)``, ``F4 = F/4 + tau_x/(2d) - tau_z/(4k)``.
    """
    a, b, c = 0.25 + 0.0 * arm, 0.5 / arm, 0.25 / kappa
    z = 0.0 * arm
    return jnp.array([[a, z, -b, c], [a, -b, z, -c], [a, z, b, c], [a, b, z, -c]])


def allocate(F: jax.Array, tau: jax.Array, cp: ControllerParams) -> tuple[jax.Array, jax.Array]:
    """Rotor thrusts ``F1..F4`` [N] for ``[F, tau]`` with prioritised saturation to
    ``[0, T_max]``.

    Priority: total thrust (clipped to ``[0, 4 T_max]``), then roll/pitch torque (scaled by the
    largest ``alpha in [0, 1]`` that keeps every rotor feasible), then yaw torque (scaled by the
    largest feasible ``s in [0, 1]`` on what is left). Plain per-rotor clipping would let a large
    yaw demand (yaw torque costs ~40x more thrust than roll/pitch) wipe out roll/pitch control.

    Returns ``(unsaturated, saturated)``.
    """
    Binv = allocation_inverse(cp.arm, cp.kappa)
    raw = mv(Binv, jnp.concatenate([F[None], tau]))
    tmax = cp.thrust_max
    base = jnp.clip(F / 4.0, 0.0, tmax) * jnp.ones(4)
    rp = mv(Binv, jnp.concatenate([jnp.zeros(1), tau[:2], jnp.zeros(1)]))
    yaw = mv(Binv, jnp.concatenate([jnp.zeros(3), tau[2:]]))

    def feasible_scale(f0: jax.Array, d: jax.Array) -> jax.Array:
        room = jnp.where(d > 0.0, (tmax - f0) / jnp.maximum(d, 1e-12), f0 / jnp.maximum(-d, 1e-12))
        return jnp.clip(jnp.min(jnp.where(jnp.abs(d) > 1e-12, room, 1.0)), 0.0, 1.0)

    f1 = base + feasible_scale(base, rp) * rp
    f2 = f1 + feasible_scale(f1, yaw) * yaw
    return raw, jnp.clip(f2, 0.0, tmax)


def _limit_tilt(w_acc: jax.Array, g: jax.Array, tilt_max: jax.Array) -> jax.Array:
    """Scale the horizontal part of the specific-force command so that the tilt <= tilt_max."""
    vert = jnp.maximum(w_acc[2] + g, 0.2 * g)
    horiz = w_acc[:2]
    hmax = vert * jnp.tan(tilt_max)
    hn = jnp.sqrt(jnp.sum(horiz * horiz) + 1e-12)
    horiz = horiz * jnp.minimum(1.0, hmax / hn)
    return jnp.concatenate([horiz, vert[None]])


def controller_step(
    cp: ControllerParams,
    settings: ControllerSettings,
    state: ControllerState,
    meas: Measurement,
    t: jax.Array,
) -> tuple[jax.Array, ControllerState, dict[str, Any]]:
    """One control period: measurements in, four rotor thrust commands out.

    Parameters
    ----------
    cp : ControllerParams
    settings : ControllerSettings (static under ``jit``)
    state : ControllerState
    meas : Measurement
    t : float, time [s] since the start of the manoeuvre (reference time).

    Returns
    -------
    thrusts : (4,) N, saturated commands ``F1..F4`` (front, right, back, left).
    state : ControllerState, for the next call.
    info : dict of diagnostics (estimates, references, disturbance estimates, ...).
    """
    dt = cp.dt
    J = cp.inertia
    started = state.started
    # 1. EKF
    xp, Pp = ekf.predict(state.x_est, state.P, state.tau_prev, J, dt, cp.ekf)
    xp = jnp.where(started > 0, xp, state.x_est)
    Pp = jnp.where(started > 0, Pp, state.P)
    # a sample is used when flagged and finite (see Measurement): a non-finite one is replaced
    # by zeros and flagged as not delivered, so the EKF's 0 * residual stays 0
    att_fin = jnp.all(jnp.isfinite(meas.att))
    gyro_fin = jnp.all(jnp.isfinite(meas.gyro))
    z = jnp.concatenate([jnp.where(att_fin, meas.att, 0.0), jnp.where(gyro_fin, meas.gyro, 0.0)])
    att_ok = jnp.where(att_fin, meas.att_ok, 0.0)
    gyro_ok = jnp.where(gyro_fin, meas.gyro_ok, 0.0)
    avail = jnp.concatenate([jnp.full(3, att_ok), jnp.full(3, gyro_ok)])
    up = ekf.update(xp, Pp, z, avail.astype(xp.dtype), cp.ekf)
    eul, rate = up.x[:3], up.x[3:]
    # 2. disturbance estimate, eq. (2.9)
    d_est = (rate - state.rate_prev) / dt - euler_accel(eul, rate, state.tau_prev, J)
    d_est = jnp.where(started > 0, d_est, 0.0)
    # GPS hold
    gps_ok = (meas.gps_ok > 0) & jnp.all(jnp.isfinite(meas.pos)) & jnp.all(jnp.isfinite(meas.vel))
    pos = jnp.where(gps_ok, meas.pos, state.pos)
    vel = jnp.where(gps_ok, meas.vel, state.vel)
    # 3. outer loop
    deck_s = state.deck
    if cp.deck is not None:  # moving deck: track its predicted heave (quadrotor/deck_track.py)
        z_deck = jnp.full(2, jnp.nan) if meas.deck is None else meas.deck
        ok_deck = jnp.zeros(()) if meas.deck_ok is None else meas.deck_ok
        deck_s = deck_track.step(state.deck, z_deck, ok_deck, cp.deck)
        p_ref, v_ref, a_ref, deck_b = deck_track.reference(t, cp.ref, deck_s, cp.deck)
    else:
        p_ref, v_ref, a_ref = ref_state(t, cp.ref)
        deck_b = jnp.zeros(())
    e_pos, e_vel = pos - p_ref, vel - v_ref
    kp, ki, kd = cp.k_pid_pos if settings.controller == "pid" else cp.k_pos
    int_pos = jnp.clip(state.int_pos + dt * e_pos, -cp.int_pos_max, cp.int_pos_max)
    w = a_ref - kp * e_pos - ki * int_pos - kd * e_vel
    acc_cmd = _limit_tilt(w, cp.gravity, cp.tilt_max)
    U = cp.mass * acc_cmd  # = M (w + G) with G = [0, 0, g]
    F, phi_d, theta_d = thrust_and_attitude(U)
    eul_cmd = jnp.array([phi_d, theta_d, 0.0])
    # 4. command filter
    fe, fr = state.filt[:3], state.filt[3:]
    facc = cp.filt_wn**2 * (eul_cmd - fe) - 2.0 * cp.filt_zeta * cp.filt_wn * fr
    eul_ref, rate_ref, acc_ref = fe, fr, facc
    filt = jnp.concatenate([fe + dt * fr, fr + dt * facc])
    # 5. inner loop
    kp_a, kd_a = cp.k_att
    zin = jnp.array([vel[0], vel[1], rate[0], rate[1]])
    W, xa, int_att, resid = state.W, state.xa, state.int_att, state.resid
    G_prev = state.G_prev
    d_hat = jnp.zeros(3)
    e_obs = jnp.zeros(3)
    if settings.controller == "adaptive":
        phi, G = rbf.features(zin, cp.rbf)
        d_hat = mv(W, phi)
        eul_a, rate_a = xa[:3], xa[3:]
        e_obs = rate - rate_a
        v = acc_ref - kp_a * (eul_a - eul_ref) - kd_a * (rate_a - rate_ref)
        nu = v - d_hat - cp.k_tau * e_obs
        tau_cmd = invert_attitude(eul, rate, nu, J)
    elif settings.controller == "di":
        v = acc_ref - kp_a * (eul - eul_ref) - kd_a * (rate - rate_ref)
        tau_cmd = invert_attitude(eul, rate, v, J)
    else:
        kp_i, ki_i, kd_i = cp.k_pid_att
        e_att = ekf.wrap_angle(eul - eul_ref)
        int_att = int_att + dt * e_att
        tau_cmd = J * (acc_ref - kp_i * e_att - ki_i * int_att - kd_i * (rate - rate_ref))
    # 6. allocation and saturation
    raw, thrusts = allocate(F, tau_cmd, cp)
    wrench = mv(allocation_matrix(cp.arm, cp.kappa), thrusts)
    tau_ach = wrench[1:]
    if settings.controller == "adaptive":
        # observer (1.6) with the achieved torque, then weight update (1.25)
        acc_a = euler_accel(eul, rate, tau_ach, J) + d_hat + cp.k_tau * e_obs
        xa = jnp.concatenate(
            [eul_a + dt * (rate_a + cp.k_tau_att * (eul - eul_a)), rate_a + dt * acc_a]
        )
        G_dot = jnp.where(started > 0, (G - G_prev) / dt, 0.0)
        raw_res = d_est - d_hat
        if settings.rule == "paper":
            resid = raw_res
        else:
            alpha = dt / (cp.tau_res + dt)
            resid = jnp.where(started > 0, resid + alpha * (raw_res - resid), 0.0)
        W_dot = rbf.weight_rate(W, e_obs, phi, G, G_dot, resid, cp.rbf, settings.rule)
        W = W + dt * W_dot
        if settings.rule != "paper":
            W = rbf.project(W, cp.rbf.w_max)
        G_prev = G
    new_state = ControllerState(
        x_est=up.x,
        P=up.P,
        xa=xa,
        W=W,
        G_prev=G_prev,
        rate_prev=rate,
        tau_prev=tau_ach,
        filt=filt,
        int_pos=int_pos,
        int_att=int_att,
        pos=pos,
        vel=vel,
        resid=resid,
        started=jnp.ones(()),
        deck=deck_s,
    )
    # 7. finite-output guard (see :func:`_guard`): thrusts in [0, T_max], a finite state
    thrusts, new_state, fallback = _guard(cp, thrusts, F, new_state, meas)
    info = {
        "eul_est": eul,
        "rate_est": rate,
        "P_diag": jnp.diag(up.P),
        "P": up.P,
        "nu": up.nu,
        "eul_cmd": eul_cmd,
        "eul_ref": eul_ref,
        "rate_ref": rate_ref,
        "pos_ref": p_ref,
        "d_hat": d_hat,
        "d_est": d_est,
        "xa": xa,
        "thrust_total_cmd": F,
        "thrusts_raw": raw,
        "tau_achieved": tau_ach,
        "e_obs": e_obs,
        "fallback": fallback,
        "deck_blend": deck_b,
        "deck_est": jnp.zeros(3) if deck_s is None else deck_s[:3],
    }
    return thrusts, new_state, info


def _all_finite(a: jax.Array) -> jax.Array:
    return jnp.all(jnp.isfinite(a))


def _guard(
    cp: ControllerParams,
    thrusts: jax.Array,
    F: jax.Array,
    state: ControllerState,
    meas: Measurement,
) -> tuple[jax.Array, ControllerState, jax.Array]:
    """Finite thrusts within ``[0, T_max]`` and a finite state, whatever happened in the step.

    With finite measurements every intermediate quantity is finite in normal flight, but an upset
    can drive the EKF and the observer to the Euler singularity (``theta = +-90 deg``, where
    ``R_r^{-1}`` has ``1/cos(theta)``), and a state entry that once became non-finite would
    poison every later step. So, after the step:

    * a non-finite thrust command is replaced by the collective-only command ``clip(F/4, 0,
      T_max)`` on every rotor (``F = |U|`` of the outer loop, finite for finite GPS; the plant
      then keeps its attitude rate but does not receive NaN), or by 0 if ``F`` itself is not
      finite; the result is clipped to ``[0, T_max]`` (NaN-safe: the select comes first);
    * each field of the new state that holds a non-finite entry is re-initialised as by
      :func:`init_state` from this step's measurement (attitude and gyro rates when finite,
      zeros otherwise; held GPS). The other fields keep their values.

    Returns ``(thrusts, state, fallback)``, ``fallback`` = 1.0 when anything was replaced.
    """
    tmax = cp.thrust_max
    f_safe = jnp.where(jnp.isfinite(F), jnp.clip(F / 4.0, 0.0, tmax), 0.0)
    thr_ok = _all_finite(thrusts)
    out = jnp.clip(jnp.where(thr_ok, thrusts, f_safe * jnp.ones(4)), 0.0, tmax)
    att = jnp.where(_all_finite(meas.att), meas.att, 0.0)
    gyro = jnp.where(_all_finite(meas.gyro), meas.gyro, 0.0)
    pos = jnp.where(_all_finite(state.pos), state.pos, 0.0)
    vel = jnp.where(_all_finite(state.vel), state.vel, 0.0)
    # Euler rates from body rates with R_r(att)^T (the exact inverse is singular at gimbal lock;
    # this fresh value only has to be finite and close near level flight)
    rate = jnp.clip(mv(R_r(att).T, gyro), -100.0, 100.0)
    fresh = init_state(cp, att, rate, pos, vel)._replace(started=state.started)
    oks = [jnp.asarray(True) if a is None else _all_finite(a) for a in state]
    pairs = zip(oks, state, fresh, strict=True)
    fixed = ControllerState(*[a if a is None else jnp.where(ok, a, b) for ok, a, b in pairs])
    all_ok = thr_ok & jnp.all(jnp.stack(oks))
    return out, fixed, jnp.where(all_ok, 0.0, 1.0)
