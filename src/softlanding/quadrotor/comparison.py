"""The main ``--compare`` table of the quadrotor app: every controller, flapping on and off,
in steady wind (library layer; the app writes what it returns)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from softlanding.quadrotor.closed_loop import STATUS
from softlanding.quadrotor.config import QuadrotorConfig, build_from_config
from softlanding.quadrotor.outputs import fmt
from softlanding.quadrotor.runs import judged_case
from softlanding.quadrotor.windsweep import wind_direction

__all__ = ["COMPARE_WIND_MPS", "controller_comparison"]

#: steady wind speeds [m/s] of the ``--compare`` table (along :func:`wind_direction`)
COMPARE_WIND_MPS = (0.0, 5.0, 10.0)


def controller_comparison(
    cfg: QuadrotorConfig,
    scenario: str,
    echo: Callable[[str], Any],
    cache: dict[Any, Any] | None = None,
) -> tuple[list[dict[str, Any]], dict[tuple[str, bool], Any]]:
    """The main ``--compare`` table: adaptive, DI and PID, blade flapping on and off, at each
    steady wind of :data:`COMPARE_WIND_MPS` [m/s] along :func:`wind_direction`, same seed.

    Returns the rows and the recorded histories of the wind-0 cases by ``(controller,
    flapping)``. ``cache`` (compiled programs by settings) is shared with later blocks."""
    rows: list[dict[str, Any]] = []
    hists: dict[tuple[str, bool], Any] = {}
    cache = {} if cache is None else cache
    ex, ey = wind_direction(cfg)
    for speed in COMPARE_WIND_MPS:
        for ctrl in ("adaptive", "di", "pid"):
            for flap in (True, False):
                wind = (speed * ex, speed * ey, cfg.disturbance.wind_mps[2])
                c = cfg.model_copy(
                    update={"disturbance": cfg.disturbance.model_copy(update={"wind_mps": wind})}
                )
                p, s = build_from_config(c, scenario, ctrl, blade_flapping=flap)
                res, o, crit = judged_case(cfg, scenario, p, s, cache)
                row = {
                    "controller": ctrl,
                    "blade_flapping": flap,
                    "wind_mps": speed,
                    "success": all(crit.values()),
                    "status": STATUS[o["status"]],
                    "attitude_rms_error_deg": o["attitude_rms_error_deg"],
                    "position_rms_error_m": o["position_rms_error_m"],
                    "disturbance_rms_error_roll": o["disturbance_rms_error"][0],
                    "disturbance_rms_error_pitch": o["disturbance_rms_error"][1],
                    "disturbance_rms_error_yaw": o["disturbance_rms_error"][2],
                    "touchdown_position_error_m": o["touchdown_position_error_m"],
                    "touchdown_vertical_speed_mps": o["touchdown_vertical_speed_mps"],
                    "touchdown_tilt_deg": o["touchdown_tilt_deg"],
                    "rotor_thrust_min_N": o["rotor_thrust_min_N"],
                    "rotor_thrust_max_N": o["rotor_thrust_max_N"],
                    "saturation_fraction": o["saturation_fraction"],
                }
                rows.append(row)
                if speed == COMPARE_WIND_MPS[0]:
                    hists[(ctrl, flap)] = res["history"]
                echo(
                    f"  wind {speed:4.1f} m/s {ctrl:8s} flapping={'on ' if flap else 'off'} "
                    f"status={row['status']:9s} success={row['success']!s:5s} "
                    f"attitude RMS {fmt(row['attitude_rms_error_deg'], '.3f', 'deg')}, "
                    f"position RMS {fmt(row['position_rms_error_m'], '.3f', 'm')}"
                )
    return rows, hists
