"""Captions of the PNG figures a run folder holds, with the report's figure numbers.

The numbers are those of the IISc report (R. Padhi, 2015): Figs. 2.2-2.14 (quadrotor, §2.5)
and 3.2-3.8 (lunar, §3.4). Figures this project adds (comparison, Monte Carlo) have no
report number and say what they show instead. :func:`figure_refs` falls back to the file
name for a figure it does not know (a newer run folder read by an older report).
"""

from __future__ import annotations

import re
from pathlib import Path

from softlanding.report.page import FigureRef

#: file stem -> (report figure number or None, caption)
CAPTIONS: dict[str, tuple[str | None, str]] = {
    # lunar terminal descent, report §3.4
    "fig3_2_trajectory_3d": (
        "3.2",
        "Lander trajectory in the landing-site frame: start, landing site(s), re-targeting "
        "decision and touchdown (engine cut-off at the cut-off altitude, then free fall).",
    ),
    "fig3_3_position": ("3.3", "Position components x, y, z against time."),
    "fig3_4_velocity": ("3.4", "Velocity components u, v, w against time."),
    "fig3_5_speed": ("3.5", "Speed |v| against time; it approaches zero at cut-off."),
    "fig3_6_beta": (
        "3.6",
        "Thrust direction: elevation beta and azimuth phi of the thrust vector (eq. 3.7); "
        "beta near 90 deg at the end is the vertical touchdown.",
    ),
    "fig3_7_thrust": ("3.7", "Thrust magnitude |T| against time (zero after cut-off)."),
    "fig3_8_mass": ("3.8", "Total lander mass against time; the drop is the propellant used."),
    # issue 14: the hazard-aware re-targeting decision of a lunar run
    "retarget_divert_map": (
        None,
        "Hazard-aware re-targeting: propellant to land on each candidate site from the "
        "navigated state at the decision, hazards hatched (not solved), the reachable safe "
        "region outlined and the chosen site marked.",
    ),
    # quadrotor, report §2.5
    "fig2_02_trajectory_3d": (
        "2.2",
        "Quadrotor trajectory: reference, actual and approximate (observer model) in 3-D.",
    ),
    "fig2_03_roll": ("2.3", "Roll attitude: desired, actual, measured and EKF estimate."),
    "fig2_04_pitch": ("2.4", "Pitch attitude: desired, actual, measured and EKF estimate."),
    "fig2_05_yaw": ("2.5", "Yaw attitude: desired, actual, measured and EKF estimate."),
    "fig2_06_attitude_error": (
        "2.6",
        "Attitude errors (actual minus desired) in roll, pitch, yaw.",
    ),
    "fig2_07_position": (
        "2.7",
        "Reference and actual position x, y, z against time (the report's Fig. 2.7 repeats "
        "the trajectory of Fig. 2.2; here its components are shown).",
    ),
    "fig2_08_disturbance_roll": (
        "2.8",
        "Disturbance, channel 1 (roll): actual, RBF-network approximation and EKF-derived "
        "estimate (eq. 2.9).",
    ),
    "fig2_09_disturbance_pitch": (
        "2.9",
        "Disturbance, channel 2 (pitch): actual, RBF-network approximation and EKF-derived "
        "estimate (the report's caption says channel 3).",
    ),
    "fig2_10_disturbance_yaw": (
        "2.10",
        "Disturbance, channel 3 (yaw): actual, RBF-network approximation and EKF-derived estimate.",
    ),
    "fig2_11_thrusts": (
        "2.11",
        "Rotor thrusts F1-F4 (front, right, back, left) with the limits 0 and T_max.",
    ),
    "fig2_12_weights_w1": ("2.12", "Weight history of the roll network, W1 (eq. 1.25)."),
    "fig2_13_weights_w2": ("2.13", "Weight history of the pitch network, W2 (eq. 1.25)."),
    "fig2_14_weights_w3": ("2.14", "Weight history of the yaw network, W3 (eq. 1.25)."),
    "comparison": (
        None,
        "Controller comparison (this project, same seed): attitude RMS error of the adaptive, "
        "DI and PID controllers with and without blade flapping, and their roll errors.",
    ),
    # Monte Carlo campaigns (this project)
    "touchdown_scatter": (
        None,
        "Touchdown position errors of every run (successes and failures), the miss-distance "
        "criterion circle and the 99 % covariance ellipse.",
    ),
    "success_by_variant": (
        None,
        "Success rate of each controller variant flown on the same dispersed cases.",
    ),
}


def caption_of(stem: str) -> tuple[str | None, str]:
    """``(report number, caption)`` of a figure file stem."""
    if stem in CAPTIONS:
        return CAPTIONS[stem]
    m = re.match(r"touchdown_scatter_(.+)$", stem)
    if m:
        return None, f"Touchdown position errors of the '{m.group(1)}' variant (as above)."
    m = re.match(r"dist_(.+)$", stem)
    if m:
        return None, f"Distribution of {m.group(1)} over the runs: histogram and empirical CDF."
    m = re.match(r"fig(\d+)_(\d+)_(.+)$", stem)
    if m:
        return f"{int(m.group(1))}.{int(m.group(2))}", m.group(3).replace("_", " ") + "."
    return None, stem.replace("_", " ") + "."


def figure_refs(folder: Path, skip: tuple[str, ...] = ()) -> list[FigureRef]:
    """The PNGs of ``folder/figures`` in report order, captioned (stems in ``skip`` left out)."""
    figdir = Path(folder) / "figures"
    if not figdir.is_dir():
        return []
    refs = []
    for png in sorted(figdir.glob("*.png")):
        if png.stem in skip:
            continue
        number, caption = caption_of(png.stem)
        refs.append(FigureRef(png, number, caption))
    return refs
