"""What the quadrotor app writes: ``trajectory.csv``, ``comparison_history.csv`` and the
Markdown tables of ``--compare`` (full float64 precision in the CSV files; SI units in every
column name)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from softlanding.quadrotor.config import QuadrotorConfig
from softlanding.quadrotor.windsweep import wind_direction, wind_limit

__all__ = [
    "attitude_error_deg",
    "clean_times",
    "fmt",
    "markdown_table",
    "sweep_markdown",
    "write_comparison_history_csv",
    "write_rows_csv",
    "write_trajectory_csv",
]


def fmt(value: Any, spec: str, unit: str = "") -> str:
    """``value`` formatted with ``spec`` (and ``unit``); "n/a" for None or a non-finite one."""
    if value is None or not math.isfinite(value):
        return "n/a"
    return f"{value:{spec}}" + (f" {unit}" if unit else "")


def clean_times(t: np.ndarray, rate_hz: float) -> np.ndarray:
    """Sample times ``k dt`` recomputed as ``k / rate_hz`` (one rounding: ``0.3`` prints as
    ``0.3``, not ``0.30000000000000004``); ``k`` is recovered exactly from ``t``."""
    return np.round(np.asarray(t, dtype=float) * rate_hz) / rate_hz


def write_trajectory_csv(
    path: Path,
    h: dict[str, np.ndarray],
    rate_hz: float,
    deck_xy: tuple[float, float] = (0.0, 0.0),
) -> None:
    """``trajectory.csv``: every recorded sample of the flight, full float64 precision (with
    the deck's columns on a moving deck, centred at ``deck_xy`` [m])."""
    act = h["active"] > 0
    n = int(np.sum(act)) if np.any(act) else len(h["t"])
    cols: list[tuple[str, np.ndarray]] = [("t_s", clean_times(h["t"], rate_hz))]
    names = ["x_m", "y_m", "z_m", "vx_mps", "vy_mps", "vz_mps", "phi_rad", "theta_rad",
             "psi_rad", "phi_dot_radps", "theta_dot_radps", "psi_dot_radps"]  # fmt: skip
    cols += [(nm, h["x"][:, i]) for i, nm in enumerate(names)]
    for i, ax in enumerate("xyz"):
        cols.append((f"{ax}_ref_m", h["pos_ref"][:, i]))
    for i, ax in enumerate(("phi", "theta", "psi")):
        cols.append((f"{ax}_ref_rad", h["eul_ref"][:, i]))
        cols.append((f"{ax}_meas_rad", h["eul_meas"][:, i]))
        cols.append((f"{ax}_ekf_rad", h["eul_est"][:, i]))
    for i in range(4):
        cols.append((f"F{i + 1}_N", h["thrusts"][:, i]))
    for i, ax in enumerate(("roll", "pitch", "yaw")):
        cols.append((f"d_true_{ax}_radps2", h["d_true"][:, i]))
        cols.append((f"d_net_{ax}_radps2", h["d_hat"][:, i]))
        cols.append((f"d_ekf_{ax}_radps2", h["d_est"][:, i]))
    cols.append(("nees", h["nees"]))
    if "deck" in h:  # moving deck: its true pose (deck centre) and the controller's view of it
        d = h["deck"]
        n_rows = len(h["t"])
        cols += [
            ("deck_x_m", np.full(n_rows, deck_xy[0])),
            ("deck_y_m", np.full(n_rows, deck_xy[1])),
            ("deck_z_m", d[:, 0]),
            ("deck_roll_rad", d[:, 1]),
            ("deck_pitch_rad", d[:, 2]),
            ("deck_vz_mps", d[:, 3]),
            ("deck_heave_meas_m", h["deck_meas"][:, 0]),
            ("deck_heave_est_m", h["deck_est"][:, 0]),
        ]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([c[0] for c in cols])
        data = np.stack([np.asarray(c[1], float) for c in cols], axis=1)[:n]
        w.writerows(data.tolist())  # repr of each float64: full precision


def attitude_error_deg(h: dict[str, np.ndarray]) -> np.ndarray:
    """Actual minus desired Euler angles, wrapped to (-180, 180] deg, shape (K, 3)."""
    return np.degrees(np.angle(np.exp(1j * (h["x"][:, 6:9] - h["eul_ref"]))))


def write_comparison_history_csv(
    path: Path, hists: dict[tuple[str, bool], dict[str, np.ndarray]], rate_hz: float
) -> None:
    """``comparison_history.csv``: per case (``adaptive``, ``adaptive_noflap``, ``di``, ...),
    its roll/pitch/yaw errors [deg], altitude z and horizontal distance to the reference [m]
    against time; empty after a case has ended (touchdown or failure)."""
    n = max(int(np.sum(h["active"] > 0)) for h in hists.values())
    first = next(iter(hists.values()))
    header, cols = ["t_s"], [clean_times(first["t"], rate_hz)[:n]]
    for (ctrl, flap), h in hists.items():
        key = ctrl if flap else f"{ctrl}_noflap"
        m = int(np.sum(h["active"] > 0))
        err = attitude_error_deg(h)
        horiz = np.linalg.norm(h["x"][:, :2] - h["pos_ref"][:, :2], axis=1)
        for name, v in (
            ("roll_error_deg", err[:, 0]), ("pitch_error_deg", err[:, 1]),
            ("yaw_error_deg", err[:, 2]), ("z_m", h["x"][:, 2]), ("horizontal_error_m", horiz),
        ):  # fmt: skip
            col = np.full(n, np.nan)
            col[: min(m, n)] = np.asarray(v, float)[: min(m, n)]
            header.append(f"{key}_{name}")
            cols.append(col)
    data = np.stack(cols, axis=1)
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in data.tolist():
            w.writerow(["" if math.isnan(v) else v for v in row])


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """Rows of dicts (same keys) as a Markdown table (floats to 4 significant digits)."""
    keys = list(rows[0].keys())
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for r in rows:
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in r.values()]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_rows_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """Rows of dicts (same keys) as a CSV file with a header."""
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0].keys()))
        w.writeheader()
        w.writerows(rows)


def sweep_markdown(cfg: QuadrotorConfig, scenario: str, sweep: dict[str, list]) -> str:
    """``wind_sweep.md``: the lowest failing wind speed per controller and the sweep's rows."""
    ex, ey = wind_direction(cfg)
    lines = [
        f"# Landing criteria against steady wind, scenario {scenario}, seed {cfg.seed}",
        "",
        f"Wind direction ({ex:.3g}, {ey:.3g}) in the horizontal plane. Lowest failing speed:",
        "",
    ]
    for c, r in sweep.items():
        lim = wind_limit(r)
        lines.append(f"- {c}: " + (f"{lim:g} m/s" if lim is not None else "none in the sweep"))
    lines += [
        "",
        markdown_table([{"controller": c, **row} for c, r in sweep.items() for row in r]),
    ]
    return "\n".join(lines)
