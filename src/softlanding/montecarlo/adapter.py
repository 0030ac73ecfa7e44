"""The vehicle adapter contract: what a vehicle must declare to be run as a Monte Carlo campaign.

The campaign machinery (:mod:`softlanding.montecarlo.runner`) knows nothing about the Moon or
rotors. A vehicle plugs in through one :class:`Adapter` value, in the spirit of scipy's
``OdeSolver`` docstring: the fields below are the whole contract. A worked, analytic example
lives in :mod:`softlanding.montecarlo.toy`; copy it as a template.

Vocabulary
----------
parameter
    One dispersible *scalar* input, named in the config as ``dispersions.<name>``. Vectors are
    split into scalars (``r0_x_m``, ``r0_y_m``, ...) so that every run is one flat table row.
outcome
    One scalar result of a run (``status``, ``miss_m``, ...). With ``variants`` (several
    controllers flown on the same dispersed case), each outcome exists once per variant and its
    column is named ``<variant>_<outcome>``.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import jax

from softlanding.core.errors import InputError
from softlanding.io.config import StrictModel

#: Batched simulation: ``(samples, keys) -> outcomes``. ``samples`` maps every parameter name
#: to a float64 array of shape ``(B,)``; ``keys`` is a typed PRNG key array of shape ``(B,)``
#: (one independent key per run, for the run's own noise: sensors, gusts, ...). The result
#: maps every outcome column (see :meth:`Adapter.columns`) to an array of shape ``(B,)``.
BatchedSimulate = Callable[[dict[str, jax.Array], jax.Array], dict[str, jax.Array]]


@dataclass(frozen=True)
class Parameter:
    """A dispersible scalar input.

    Parameters
    ----------
    name : str
        Config key, ``dispersions.<name>``; a valid Python identifier, unit suffix included
        (``m0_kg``, ``isp_s``).
    unit : str
        SI unit, for tables and docs (``"kg"``, ``"m/s"``, ``"rad"``, ``"-"``).
    description : str
        Physical meaning, one line.
    low, high : float
        Physical support. Samples are kept inside it: a normal dispersion is truncated to it
        (e.g. a mass stays > 0), a uniform one must lie within it.
    low_open, high_open : bool
        Whether the bound itself is excluded (a mass of exactly 0 kg is not a mass).
    """

    name: str
    unit: str
    description: str
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the support."""
        lo_ok = value > self.low if self.low_open else value >= self.low
        hi_ok = value < self.high if self.high_open else value <= self.high
        return lo_ok and hi_ok

    def support_text(self) -> str:
        """The support in interval notation, e.g. ``(0, inf)``."""
        left = "(" if self.low_open or math.isinf(self.low) else "["
        right = ")" if self.high_open or math.isinf(self.high) else "]"
        return f"{left}{self.low:g}, {self.high:g}{right}"


@dataclass(frozen=True)
class Outcome:
    """A scalar result of one run.

    Parameters
    ----------
    name : str
        Base column name (``vz_td_mps``); with variants the column is ``<variant>_<name>``.
    unit : str
        SI unit.
    description : str
        One line.
    dtype : str
        ``"float64"``, ``"int32"`` or ``"bool"``; the runner casts to it.
    stats : bool
        Whether summary percentiles are computed for it (False for codes and flags).
    """

    name: str
    unit: str
    description: str
    dtype: str = "float64"
    stats: bool = True


@dataclass(frozen=True)
class Adapter:
    """Everything the campaign runner needs from a vehicle (the adapter contract).

    An implementer provides, as fields of one frozen value:

    ``name`` : str
        Vehicle name used on the command line (``softlanding montecarlo <name>``).
    ``version`` : str
        Bump it whenever the vehicle model changes results; it enters the campaign hash, so
        stale chunk files of an older model are never reused.
    ``config_model`` : type[StrictModel]
        The vehicle's own nominal config model (all fields defaulted). It becomes the
        ``[nominal]`` section of the campaign config.
    ``parameters`` : tuple of :class:`Parameter`
        The dispersible inputs, in any order (sampling does not depend on the order).
    ``nominal`` : callable ``(cfg) -> dict[str, float]``
        The nominal value of every parameter for a given nominal config ``cfg``. A normal
        dispersion is centred there unless it says ``mean``; ``offset`` shifts it.
    ``default_dispersions`` : mapping name -> dict
        The default ("nominal campaign") spec of every parameter, in config form, e.g.
        ``{"m0_kg": {"dist": "normal", "sigma": 5.0}}``. Parameters absent here are fixed at
        their nominal value.
    ``build`` : callable ``(cfg) -> BatchedSimulate``
        Called once per campaign (and once per Dask worker) with the nominal config. Returns a
        pure JAX function of ``(samples, keys)`` (see :data:`BatchedSimulate`) that the runner
        wraps in ``jax.jit``; every chunk has the same batch size ``B``, so it compiles once.
        It must be deterministic given its inputs, never raise for a bad run (return a status
        code instead), and must treat each of the ``B`` lanes independently (no cross-run
        reductions), so a run gives the same result in whatever chunk it is computed.
        :func:`vmapped` turns a per-run function into this form.
    ``outcomes`` : tuple of :class:`Outcome`
        What ``build``'s function returns, per variant. One of them must be ``status``
        (``int32``).
    ``status_names`` : mapping int -> str
        Name of each status code (``{0: "landed", 1: "crashed", ...}``).
    ``ok_status`` : tuple of int
        Status codes that can count as a success (the criteria are checked on top).
    ``default_criteria`` : mapping outcome -> {"min": x, "max": y}
        Default success criteria on base outcome names; configurable under ``[criteria]``.
    ``nominal_criteria`` : callable or None
        ``f(nominal_config) -> {outcome: {"min": x, "max": y}}``: default criteria that depend
        on the nominal config (e.g. a thrust limit). They replace ``default_criteria`` for
        the outcomes the user's campaign config does not set (applied by
        :func:`softlanding.montecarlo.config.load_campaign`).
    ``variants`` : tuple of str
        Empty for one controller; else the labels of the controllers flown on each case. The
        first one is the primary variant whose success rate is ``success_rate``.
    ``variant_grid`` : (rows, columns) or None
        Variants that are a product, e.g. controllers x plant cases: variant
        ``<row>_<column>`` for every pair (and nothing else). The summary and the report then
        show the success rates as a table of rows by columns.
    ``variant_grid_labels`` : mapping column -> str
        What each column of ``variant_grid`` means (shown under the table).
    ``scatter`` : (str, str) or None
        Base outcome names of the touchdown position error components (east, north) [m] for
        the dispersion scatter figure.
    ``radius_outcome`` : str or None
        Base outcome holding the radial miss distance; its ``max`` criterion is the radius of
        the success circle drawn on the scatter.
    ``histograms`` : tuple of str
        Base outcomes drawn as histogram + CDF (fuel, touchdown speed, ...).
    ``validate`` : callable ``(cfg) -> None``, optional
        Cross-field checks of the nominal config, run when the campaign config is loaded
        (before anything runs or is written); raise ``InputError`` naming ``nominal.<field>``.
    ``source_packages`` : tuple of str
        Not used any more (kept so existing adapters still construct): the campaign hash
        fingerprints the lowered chunk program instead of source files
        (:func:`softlanding.montecarlo.campaign.program_fingerprint`), so a change to what the
        vehicle model computes gives a new hash and a docstring edit does not.
    """

    name: str
    version: str
    config_model: type[StrictModel]
    parameters: tuple[Parameter, ...]
    nominal: Callable[[Any], dict[str, float]]
    default_dispersions: Mapping[str, Mapping[str, Any]]
    build: Callable[[Any], BatchedSimulate]
    outcomes: tuple[Outcome, ...]
    status_names: Mapping[int, str]
    ok_status: tuple[int, ...]
    default_criteria: Mapping[str, Mapping[str, float]]
    variants: tuple[str, ...] = ()
    variant_grid: tuple[tuple[str, ...], tuple[str, ...]] | None = None
    variant_grid_labels: Mapping[str, str] = field(default_factory=dict)
    nominal_criteria: Callable[[Any], Mapping[str, Mapping[str, float]]] | None = None
    scatter: tuple[str, str] | None = None
    radius_outcome: str | None = None
    histograms: tuple[str, ...] = field(default_factory=tuple)
    validate: Callable[[Any], None] | None = None
    source_packages: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        names = [p.name for p in self.parameters]
        if len(set(names)) != len(names):
            raise ValueError(f"adapter {self.name!r}: duplicate parameter names")
        outs = {o.name for o in self.outcomes}
        if "status" not in outs:
            raise ValueError(f"adapter {self.name!r}: an outcome named 'status' is required")
        clash = set(names) & set(self.columns()) | {"run", "success"} & (set(names) | outs)
        if clash:
            raise ValueError(f"adapter {self.name!r}: clashing column names {sorted(clash)}")
        for key in self.default_dispersions:
            if key not in names:
                raise ValueError(f"adapter {self.name!r}: default dispersion for unknown {key!r}")
        for key in self.default_criteria:
            if key not in outs:
                raise ValueError(f"adapter {self.name!r}: criterion on unknown outcome {key!r}")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"adapter {self.name!r}: duplicate variants")
        if self.variant_grid is not None:
            rows, cols = self.variant_grid
            grid = {f"{r}_{c}" for r in rows for c in cols}
            if grid != set(self.variants) or len(grid) != len(rows) * len(cols):
                raise ValueError(
                    f"adapter {self.name!r}: variant_grid must name every variant once"
                )

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Parameter names, sorted (the column order of the inputs)."""
        return tuple(sorted(p.name for p in self.parameters))

    def parameter(self, name: str) -> Parameter:
        """The :class:`Parameter` called ``name``."""
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def outcome(self, name: str) -> Outcome:
        """The :class:`Outcome` with base name ``name``."""
        for o in self.outcomes:
            if o.name == name:
                return o
        raise KeyError(name)

    def column(self, outcome: str, variant: str | None = None) -> str:
        """Column name of base outcome ``outcome`` for ``variant`` (primary by default)."""
        if not self.variants:
            return outcome
        return f"{variant or self.variants[0]}_{outcome}"

    def columns(self) -> tuple[str, ...]:
        """All outcome columns, in table order."""
        if not self.variants:
            return tuple(o.name for o in self.outcomes)
        return tuple(f"{v}_{o.name}" for v in self.variants for o in self.outcomes)

    def split_column(self, column: str) -> tuple[str | None, str]:
        """``(variant, base outcome)`` of an outcome column (variant None without variants).

        The variant is the one whose prefix leaves an outcome name (so variants that are
        prefixes of each other, ``pid_gear`` and ``pid_gear_ge``, are told apart)."""
        if not self.variants:
            return None, column
        names = {o.name for o in self.outcomes}
        for v in sorted(self.variants, key=len, reverse=True):
            if column.startswith(f"{v}_") and column[len(v) + 1 :] in names:
                return v, column[len(v) + 1 :]
        raise KeyError(column)

    def column_dtype(self, column: str) -> str:
        """dtype of an outcome column."""
        return self.outcome(self.split_column(column)[1]).dtype


def vmapped(per_run: Callable[[dict[str, jax.Array], jax.Array], dict[str, jax.Array]]):
    """Turn a per-run ``(sample, key) -> outcomes`` function of scalars into a batched one."""
    return jax.vmap(per_run)


#: Built-in adapters: vehicle name -> "module:attribute".
REGISTRY: dict[str, str] = {
    "toy": "softlanding.montecarlo.toy:ADAPTER",
    "lunar": "softlanding.montecarlo.lunar:ADAPTER",
    "quadrotor": "softlanding.montecarlo.quadrotor:ADAPTER",
    "quadrotor_last_metre": "softlanding.montecarlo.quadrotor:LAST_METRE",
}


def adapter_ref(vehicle: str) -> str:
    """``module:attribute`` reference of a vehicle name (or of a reference itself)."""
    if vehicle in REGISTRY:
        return REGISTRY[vehicle]
    if ":" in vehicle:
        return vehicle
    allowed = ", ".join(f"'{k}'" for k in REGISTRY)
    raise InputError("VEHICLE", f"must be one of {allowed} (or module:attribute)", got=vehicle)


def load_adapter(vehicle: str) -> Adapter:
    """Import the adapter for ``vehicle`` (a registry name or ``module:attribute``).

    Raises
    ------
    InputError
        Unknown vehicle, or its adapter module cannot be imported (e.g. not yet implemented).
    """
    ref = adapter_ref(vehicle)
    module_name, _, attr = ref.partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise InputError(
            "VEHICLE", f"adapter module {module_name} cannot be imported: {exc}"
        ) from None
    adapter = getattr(module, attr, None)
    if not isinstance(adapter, Adapter):
        raise InputError("VEHICLE", f"{ref} is not a softlanding.montecarlo Adapter")
    return adapter
