"""General G-MPSP optimal-control solver (report section 1.2); see :mod:`.solver`."""

from softlanding.gmpsp.solver import (
    Options,
    Problem,
    Result,
    Status,
    discrete_jacobians,
    expand_weight,
    make_solve,
    output_hessian,
    rollout,
    sensitivities,
    solve,
)

__all__ = [
    "Options",
    "Problem",
    "Result",
    "Status",
    "discrete_jacobians",
    "expand_weight",
    "make_solve",
    "output_hessian",
    "rollout",
    "sensitivities",
    "solve",
]
