"""The last-metre block of ``--compare``: adaptive, DI and PID with each effect on and off.

Issue 17 asks that the comparison stay honest once the plant has the physics of the last metre.
The block flies every controller on the configured scenario (wind as configured, blade flapping
as configured) with:

* ``report plant``: ground effect, landing gear and Dryden turbulence off (the ``wind`` rows of
  the main table at the configured wind);
* ``landing gear``: legs as spring-dampers with friction (touchdown = first foot contact, run
  until settled);
* ``+ ground effect``: gear and the Sanchez-Cuevas multirotor ground effect;
* ``+ Dryden``: gear and MIL-F-8785C Dryden turbulence at ``W20 = 7.7 m/s`` ("light", 15 kt);
* ``every effect``: gear, ground effect and Dryden together.

The four gear cases of one controller are one compiled program (the ground-effect model and the
Dryden intensity are run-time parameters: W20 = 0 gives no turbulence, model ``none`` a gain
of exactly 1), so the block costs two compilations per controller.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from softlanding.quadrotor.closed_loop import STATUS
from softlanding.quadrotor.config import QuadrotorConfig, build_from_config
from softlanding.quadrotor.runs import judged_case

#: Dryden intensity of the comparison, m/s (MIL-F-8785C "light" W20 = 15 kt)
W20_COMPARE_MPS = 7.7
#: ``(case name, ground effect model, Dryden W20 m/s)`` of the gear cases
GEAR_CASES = (
    ("landing gear", "none", 0.0),
    ("+ ground effect", "sanchez_cuevas", 0.0),
    ("+ Dryden", "none", W20_COMPARE_MPS),
    ("every effect", "sanchez_cuevas", W20_COMPARE_MPS),
)
CONTROLLERS = ("adaptive", "di", "pid")


def _with_effects(cfg: QuadrotorConfig, gear: bool, ge: str, w20: float) -> QuadrotorConfig:
    upd = {
        "landing_gear": cfg.landing_gear.model_copy(update={"enabled": gear}),
        "ground_effect": cfg.ground_effect.model_copy(update={"model": ge}),
        "turbulence": cfg.turbulence.model_copy(
            update={"model": "dryden" if gear else "gauss_markov", "w20_mps": w20}
        ),
        "disturbance": cfg.disturbance.model_copy(update={"gust_sigma_mps": 0.0} if gear else {}),
    }
    return cfg.model_copy(update=upd)


def effects_comparison(
    cfg: QuadrotorConfig,
    scenario: str,
    echo: Callable[[str], Any] = print,
    cache: dict[Any, Any] | None = None,
) -> list[dict[str, Any]]:
    """Rows of the last-metre block (module docstring): one per controller and case.

    ``cache`` (compiled programs by settings, :func:`softlanding.quadrotor.runs.run_case`) lets
    the ``report plant`` runs reuse the main comparison's programs."""
    rows: list[dict[str, Any]] = []
    cache = {} if cache is None else cache
    cases = [("report plant", False, "none", 0.0)] + [(n, True, g, w) for n, g, w in GEAR_CASES]
    for ctrl in CONTROLLERS:
        for name, gear, ge, w20 in cases:
            c = _with_effects(cfg, gear, ge, w20)
            # record as the main comparison does for the report plant (its programs are cached)
            p, s = build_from_config(c, scenario, ctrl, record=not gear, ground_effect_always=gear)
            _, o, crit = judged_case(cfg, scenario, p, s, cache)
            row = {
                "controller": ctrl,
                "effects": name,
                "success": all(crit.values()),
                "status": STATUS[o["status"]],
                "failed": ", ".join(k for k, v in crit.items() if not v) or "-",
                "touchdown_vertical_speed_mps": o["touchdown_vertical_speed_mps"],
                "touchdown_position_error_m": o["touchdown_position_error_m"],
                "touchdown_tilt_deg": o["touchdown_tilt_deg"],
                "position_rms_error_m": o["position_rms_error_m"],
                "attitude_rms_error_deg": o["attitude_rms_error_deg"],
                "bounce_height_m": o["bounce_height_m"],
                "touchdown_time_s": o["touchdown_time_s"] if gear else o["sim_time_s"],
            }
            rows.append(row)
            echo(
                f"  {ctrl:8s} {name:16s} status={row['status']:9s} success={row['success']!s:5s}"
                f" touchdown {row['touchdown_vertical_speed_mps']:.3f} m/s,"
                f" {row['touchdown_position_error_m']:.4f} m"
            )
    return rows
