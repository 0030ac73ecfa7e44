"""Landing success against steady wind speed: where each controller stops meeting the criteria.

:func:`wind_sweep` flies one scenario of a validated
:class:`~softlanding.quadrotor.config.QuadrotorConfig` at a list of steady wind speeds (one
vmapped batch, same noise key for every speed) and judges each landing with
:func:`~softlanding.quadrotor.config.success_criteria`; :func:`wind_limit` reads off the lowest
speed that fails. The quadrotor app's ``--compare`` writes both (``wind_sweep.md``).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from softlanding.quadrotor.closed_loop import STATUS, outcomes, simulate
from softlanding.quadrotor.config import QuadrotorConfig, build_from_config, success_criteria

#: default speeds [m/s] of the sweep
SPEEDS = tuple(float(s) for s in range(0, 21))


def wind_direction(cfg: QuadrotorConfig) -> tuple[float, float]:
    """Unit horizontal direction of the configured wind (+x when it has no horizontal part)."""
    wx, wy, _ = cfg.disturbance.wind_mps
    n = math.hypot(wx, wy)
    return (1.0, 0.0) if n == 0.0 else (wx / n, wy / n)


def wind_sweep(
    cfg: QuadrotorConfig,
    scenario: str,
    controller: str,
    speeds: tuple[float, ...] = SPEEDS,
) -> list[dict[str, Any]]:
    """One row per steady horizontal wind speed [m/s] (direction: :func:`wind_direction`).

    Each row: ``wind_mps``, ``success``, ``status`` and the touchdown values the criteria
    judge (``touchdown_vertical_speed_mps``, ``touchdown_position_error_m``,
    ``touchdown_tilt_deg``), plus the first failed criterion (``failed``, "" on success).
    """
    p, st = build_from_config(cfg, scenario, controller, record=False)
    st = st._replace(diagnostics=False)
    ex, ey = wind_direction(cfg)
    sp = jnp.asarray(speeds, dtype=jnp.float64)
    wz = jnp.full_like(sp, cfg.disturbance.wind_mps[2])
    winds = jnp.stack([sp * ex, sp * ey, wz], axis=1)
    n = len(speeds)
    batch = jax.tree.map(lambda a: jnp.broadcast_to(a, (n,) + jnp.shape(a)), p)
    batch = batch._replace(wind=winds)
    key = jax.random.key(cfg.seed)
    run = jax.jit(jax.vmap(lambda q: simulate(q, key, st)))
    o = {k: np.asarray(v) for k, v in outcomes(run(batch)).items()}
    rows = []
    for i, s in enumerate(speeds):
        oi = {k: v[i] for k, v in o.items()}
        crit = success_criteria(oi, cfg.vehicle.thrust_max_N, scenario)
        failed = [k for k, ok in crit.items() if not ok]
        rows.append(
            {
                "wind_mps": float(s),
                "success": not failed,
                "status": STATUS[int(oi["status"])],
                "touchdown_vertical_speed_mps": float(oi["touchdown_vertical_speed_mps"]),
                "touchdown_position_error_m": float(oi["touchdown_position_error_m"]),
                "touchdown_tilt_deg": float(oi["touchdown_tilt_deg"]),
                "failed": failed[0] if failed else "",
            }
        )
    return rows


def wind_limit(rows: list[dict[str, Any]]) -> float | None:
    """Lowest swept wind speed [m/s] whose landing fails a criterion (None: none fails)."""
    bad = [r["wind_mps"] for r in rows if not r["success"]]
    return min(bad) if bad else None
