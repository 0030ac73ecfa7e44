"""Quadrotor figures (report Figs. 2.2-2.14), one function per figure.

Each function takes the decimated history ``h`` of
:func:`softlanding.quadrotor.closed_loop.simulate` (a dict of NumPy arrays, see
``SimOutput.history``) and returns a matplotlib ``Figure``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.figure import Figure


def _subplots(*args: int, figsize: tuple[float, float], layout: str | None = None, **kw: Any):
    """``plt.subplots`` without pyplot: a stand-alone :class:`Figure` (no backend, no global
    figure list; ``savefig`` renders with Agg) and its axes."""
    fig = Figure(figsize=figsize, layout=layout)
    return fig, fig.subplots(*args, **kw)


AXES = ("roll", "pitch", "yaw")


def _active(h: dict[str, np.ndarray]) -> np.ndarray:
    act = np.asarray(h["active"]) > 0
    if not np.any(act):
        return np.ones_like(act, dtype=bool)
    last = np.nonzero(act)[0][-1]
    mask = np.zeros_like(act, dtype=bool)
    mask[: last + 1] = True
    return mask


def approximate_trajectory(h: dict[str, np.ndarray], mass: float, g: float = 9.81) -> np.ndarray:
    """Position of the approximate plant: the nominal translational model (2.1) driven by the
    observer attitude and the commanded thrust, with observer-style corrections to the GPS
    (gains 2 1/s), integrated at the history rate. Shape (K, 3)."""
    from softlanding.core.rotations import R_t

    t = h["t"]
    x = h["x"]
    eul = h["xa"][:, :3] if np.any(h["xa"]) else h["eul_est"]
    F = np.sum(h["thrusts"], axis=1)
    p = np.array(x[0, :3], float)
    v = np.array(x[0, 3:6], float)
    out = np.zeros((len(t), 3))
    for k in range(len(t)):
        out[k] = p
        if k + 1 == len(t):
            break
        dt = t[k + 1] - t[k]
        e3 = np.asarray(R_t(eul[k]))[:, 2]
        acc = -np.array([0.0, 0.0, g]) + e3 * F[k] / mass + 2.0 * (x[k, 3:6] - v)
        p = p + dt * (v + 2.0 * (x[k, :3] - p))
        v = v + dt * acc
    return out


def fig_trajectory_3d(h: dict[str, np.ndarray], mass: float, title: str = "") -> Figure:
    """Fig. 2.2 / 2.7: reference, actual and approximate (observer) trajectory in 3-D."""
    m = _active(h)
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ref, pos = h["pos_ref"][m], h["x"][m, :3]
    approx = approximate_trajectory({k: v[m] for k, v in h.items()}, mass)
    ax.plot(*ref.T, "k--", lw=1.2, label="reference")
    ax.plot(*pos.T, "b", lw=1.5, label="actual")
    ax.plot(*approx.T, "r:", lw=1.2, label="approximate (observer model)")
    ax.scatter(*pos[-1], color="b", marker="o", s=20)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title(f"Trajectory {title}")
    ax.legend(loc="upper left")
    return fig


def fig_position(h: dict[str, np.ndarray], title: str = "") -> Figure:
    """Position components and their references against time."""
    m = _active(h)
    t = h["t"][m]
    fig, axs = _subplots(3, 1, sharex=True, figsize=(8, 6))
    for i, lab in enumerate("xyz"):
        axs[i].plot(t, h["pos_ref"][m, i], "k--", label="reference")
        axs[i].plot(t, h["x"][m, i], "b", label="actual")
        axs[i].set_ylabel(f"{lab} [m]")
        axs[i].grid(alpha=0.3)
    axs[0].legend()
    axs[0].set_title(f"Position {title}")
    axs[-1].set_xlabel("t [s]")
    return fig


def fig_attitude(h: dict[str, np.ndarray], axis: int, title: str = "") -> Figure:
    """Figs. 2.3-2.5: desired, actual, measured and EKF estimate of one Euler angle."""
    m = _active(h)
    t = h["t"][m]
    fig, ax = _subplots(figsize=(8, 4))
    ax.plot(t, np.degrees(h["eul_meas"][m, axis]), color="0.7", lw=0.6, label="measured")
    ax.plot(t, np.degrees(h["eul_ref"][m, axis]), "k--", lw=1.2, label="desired")
    ax.plot(t, np.degrees(h["x"][m, 6 + axis]), "b", lw=1.2, label="actual")
    ax.plot(t, np.degrees(h["eul_est"][m, axis]), "r:", lw=1.2, label="EKF estimate")
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{AXES[axis]} [deg]")
    ax.set_title(f"{AXES[axis].capitalize()} attitude {title}")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def fig_attitude_errors(h: dict[str, np.ndarray], title: str = "") -> Figure:
    """Fig. 2.6: attitude errors (actual minus desired) [deg]."""
    m = _active(h)
    t = h["t"][m]
    err = np.degrees(np.angle(np.exp(1j * (h["x"][m, 6:9] - h["eul_ref"][m]))))
    fig, ax = _subplots(figsize=(8, 4))
    for i in range(3):
        ax.plot(t, err[:, i], lw=1.0, label=AXES[i])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("error [deg]")
    ax.set_title(f"Attitude error {title}")
    ax.grid(alpha=0.3)
    ax.legend()
    return fig


def _moving_average(y: np.ndarray, n: int) -> np.ndarray:
    """Centred ``n``-sample moving average of ``y``; non-finite samples are skipped (NaN where a
    window holds none), the windows shrink at the ends."""
    y = np.asarray(y, dtype=float)
    ok = np.isfinite(y)
    # at most len(y): np.convolve(mode="same") returns the longer of its two inputs
    k = np.ones(max(1, min(int(n), y.size)))
    num = np.convolve(np.where(ok, y, 0.0), k, mode="same")
    cnt = np.convolve(ok.astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, num / np.maximum(cnt, 1.0), np.nan)


#: Window of the moving average of the EKF-derived disturbance drawn in Figs. 2.8-2.10 [s].
EKF_AVERAGE_WINDOW_S = 1.0


def fig_disturbance(h: dict[str, np.ndarray], channel: int, title: str = "") -> Figure:
    """Figs. 2.8-2.10: actual, network and EKF-derived (2.9) disturbance in one channel.

    Upper panel: the actual and the network disturbance, scaled to those two, with the raw
    EKF-derived estimate faint behind them (white-noise dominated, it leaves the axes: clipped).
    Lower panel: the EKF-derived estimate at full scale, raw and as a moving average.
    """
    m = _active(h)
    t = h["t"][m]
    d_true, d_hat, d_ekf = (
        np.asarray(h[k][m, channel], float) for k in ("d_true", "d_hat", "d_est")
    )
    fig, (ax, ax2) = _subplots(
        2, 1, sharex=True, figsize=(9, 5.5), height_ratios=(2, 1), layout="constrained"
    )
    err = d_ekf - d_true
    err = err[np.isfinite(err)]
    rms = f"{np.sqrt(np.mean(err**2)):.3g}" if err.size else "n/a"
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1.0
    n_avg = max(1, int(round(EKF_AVERAGE_WINDOW_S / dt))) if dt > 0 else 1
    avg = _moving_average(d_ekf, n_avg)

    ax.plot(
        t,
        d_ekf,
        color="0.8",
        lw=0.35,
        zorder=1,
        label="EKF-derived (2.9), raw,\nclipped (full scale below)",
    )
    ax.plot(t, d_true, "k", lw=1.4, zorder=3, label="actual")
    ax.plot(t, d_hat, "r--", lw=1.2, zorder=4, label="network")
    # scaled to the actual and the network disturbance (the EKF-derived estimate is white-noise
    # dominated and leaves the axes; it is drawn at full scale in the lower panel)
    shown = np.concatenate([d_true, d_hat])
    shown = shown[np.isfinite(shown)]
    span = max(1e-3, float(np.max(np.abs(shown)))) if shown.size else 1.0
    ax.set_ylim(-1.5 * span, 1.5 * span)
    ax.set_ylabel(f"d_{channel + 1} [rad/s^2]")
    ax.set_title(f"Disturbance, channel {channel + 1} ({AXES[channel]}) {title}")
    ax.grid(alpha=0.3)
    # outside the axes (right), so that it covers no data
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)

    ax2.plot(
        t,
        d_ekf,
        color="0.7",
        lw=0.4,
        zorder=1,
        label=f"EKF-derived (2.9), raw\nRMS error {rms} rad/s^2",
    )
    ax2.plot(
        t,
        avg,
        color="tab:blue",
        lw=1.2,
        zorder=2,
        label=f"EKF-derived, {n_avg * dt:.3g} s\nmoving average",
    )
    ax2.plot(t, d_true, "k", lw=1.0, zorder=3, label="actual")
    ax2.set_xlabel("t [s]")
    ax2.set_ylabel(f"d_{channel + 1} [rad/s^2]")
    ax2.set_title("EKF-derived estimate (2.9), full scale", fontsize=9)
    ax2.grid(alpha=0.3)
    ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    return fig


def fig_thrusts(h: dict[str, np.ndarray], thrust_max: float, title: str = "") -> Figure:
    """Fig. 2.11: rotor thrusts F1..F4 (front, right, back, left) with the limits."""
    m = _active(h)
    t = h["t"][m]
    fig, ax = _subplots(figsize=(8, 4.4), layout="constrained")
    for i, lab in enumerate(("F1 front", "F2 right", "F3 back", "F4 left")):
        ax.plot(t, h["thrusts"][m, i], lw=0.9, label=lab)
    ax.axhline(thrust_max, color="k", ls="--", lw=1.0, label=f"T_max = {thrust_max:g} N")
    ax.axhline(0.0, color="0.45", ls="-.", lw=0.9, label="T_min = 0")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("thrust [N]")
    ax.set_title(f"Rotor thrusts {title}")
    ax.grid(alpha=0.3)
    # below the x label, outside the axes (constrained layout makes room), so that it covers
    # neither the curves nor the limit lines nor the axis label
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=6, fontsize=8)
    return fig


def fig_weights(h: dict[str, np.ndarray], channel: int, title: str = "") -> Figure:
    """Figs. 2.12-2.14: weight history of network ``channel`` (W1 roll, W2 pitch, W3 yaw)."""
    m = _active(h)
    t = h["t"][m]
    fig, ax = _subplots(figsize=(8, 4))
    ax.plot(t, h["W"][m, channel, :], lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"W{channel + 1}")
    ax.set_title(f"Weight history W{channel + 1} ({AXES[channel]}) {title}")
    ax.grid(alpha=0.3)
    return fig


def fig_deck(h: dict[str, np.ndarray], h_gear: float, title: str = "") -> Figure:
    """Moving deck: the vehicle's feet height against the deck's heave (true, measured,
    estimated) and the reference, the relative height, and the deck's roll and pitch."""
    m = _active(h)
    t = h["t"][m]
    d = h["deck"][m]
    feet = h["x"][m, 2] - h_gear
    fig, axs = _subplots(3, 1, sharex=True, figsize=(8, 7.5))
    axs[0].plot(t, h["deck_meas"][m, 0], color="0.7", lw=0.5, label="deck heave (measured)")
    axs[0].plot(t, d[:, 0], color="#795548", label="deck heave (true)")
    axs[0].plot(t, h["deck_est"][m, 0], "g:", label="deck heave (estimated)")
    axs[0].plot(t, h["pos_ref"][m, 2] - h_gear, "k--", lw=0.8, label="reference (feet)")
    axs[0].plot(t, feet, "b", label="vehicle feet")
    axs[0].set_ylabel("height [m]")
    axs[0].legend(fontsize=8, loc="upper right")
    axs[0].set_title(f"Moving deck ({title})")
    axs[1].plot(t, feet - d[:, 0], "b")
    axs[1].axhline(0.0, color="#795548", lw=0.8)
    axs[1].set_ylabel("feet above deck centre [m]")
    axs[2].plot(t, np.degrees(d[:, 1]), label="deck roll")
    axs[2].plot(t, np.degrees(d[:, 2]), label="deck pitch")
    axs[2].set_ylabel("[deg]")
    axs[2].legend(fontsize=8)
    axs[-1].set_xlabel("t [s]")
    for a in axs:
        a.grid(alpha=0.3)
    return fig


def all_figures(h: dict[str, np.ndarray], params: Any, title: str = "") -> dict[str, Figure]:
    """All run figures keyed by file stem (report numbering)."""
    mass = float(np.asarray(params.ctrl.mass))
    tmax = float(np.asarray(params.thrust_max))
    figs = {
        "fig2_02_trajectory_3d": fig_trajectory_3d(h, mass, title),
        "fig2_03_roll": fig_attitude(h, 0, title),
        "fig2_04_pitch": fig_attitude(h, 1, title),
        "fig2_05_yaw": fig_attitude(h, 2, title),
        "fig2_06_attitude_error": fig_attitude_errors(h, title),
        "fig2_07_position": fig_position(h, title),
        "fig2_08_disturbance_roll": fig_disturbance(h, 0, title),
        "fig2_09_disturbance_pitch": fig_disturbance(h, 1, title),
        "fig2_10_disturbance_yaw": fig_disturbance(h, 2, title),
        "fig2_11_thrusts": fig_thrusts(h, tmax, title),
        "fig2_12_weights_w1": fig_weights(h, 0, title),
        "fig2_13_weights_w2": fig_weights(h, 1, title),
        "fig2_14_weights_w3": fig_weights(h, 2, title),
    }
    if "deck" in h:
        figs["deck"] = fig_deck(h, float(np.asarray(params.h_gear)), title)
    return figs


def comparison_figure(rows: list[dict[str, Any]], hists: dict[str, Any]) -> Figure:
    """Attitude RMS bars per controller with/without flapping, and roll errors against time."""
    fig, (a1, a2) = _subplots(1, 2, figsize=(12, 4.5))
    ctrls = ["adaptive", "di", "pid"]
    on = [next(r for r in rows if r["controller"] == c and r["blade_flapping"]) for c in ctrls]
    off = [next(r for r in rows if r["controller"] == c and not r["blade_flapping"]) for c in ctrls]
    xs = np.arange(len(ctrls))
    a1.bar(xs - 0.2, [r["attitude_rms_error_deg"] for r in on], 0.4, label="flapping on")
    a1.bar(xs + 0.2, [r["attitude_rms_error_deg"] for r in off], 0.4, label="flapping off")
    a1.set_xticks(xs, ctrls)
    a1.set_ylabel("attitude RMS error [deg]")
    a1.legend()
    a1.grid(alpha=0.3, axis="y")
    for name, h in hists.items():
        if "no flapping" in name or h is None:
            continue
        m = _active(h)
        err = np.degrees(np.angle(np.exp(1j * (h["x"][m, 6] - h["eul_ref"][m, 0]))))
        a2.plot(h["t"][m], err, lw=0.8, label=name)
    a2.set_xlabel("t [s]")
    a2.set_ylabel("roll error [deg]")
    a2.set_title("flapping on")
    a2.legend()
    a2.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def close_all() -> None:
    """Kept for callers; the figures are stand-alone (no pyplot), nothing needs closing."""
