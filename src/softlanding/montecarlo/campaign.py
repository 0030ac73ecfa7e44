"""A campaign: its validated config, its hash, and its chunks evaluated with ``jit(vmap)``.

The runner (:mod:`softlanding.montecarlo.runner`) schedules these chunks embedded or on Dask
and stores them (:mod:`softlanding.montecarlo.store`).

Execution model
---------------
Runs ``0 .. N-1`` are cut into chunks of ``chunk_size`` consecutive indices. A chunk is one
call of a jitted function of a fixed-size ``int32`` index vector (the last chunk is padded by
repeating its last index, and the padding is dropped), so the campaign compiles once. Inside,
run ``k`` gets ``run_key(seed, k)``; its dispersed inputs come from ``fold_in(key, 0)`` and
the vehicle's own noise from ``fold_in(key, 1)`` (see :mod:`.dispersions`). A run's result
thus depends on ``(config, seed, k)`` only -- and, in the last bits, on the batch shape the
compiled code sees (chunk size and device count, both in the campaign hash); embedded and
Dask execution call the same chunk function and give bit-identical tables.

Devices
-------
XLA CPU runs one jitted computation on essentially one core. :func:`softlanding.configure`
therefore asks XLA for one host CPU device per usable core (``softlanding.core.runtime``;
``SOFTLANDING_CPU_DEVICES=1`` opts out), and a chunk is split over ``D`` of them with
``shard_map`` on a 1-D mesh ``("runs",)``: each device runs the unchanged ``vmap`` chunk body
on its ``ceil(chunk_size / D)`` lanes, concurrently, without any cross-device communication.
``D`` is the config's ``devices`` (``0``: all devices of the default backend), capped at
``chunk_size``; the padded batch is ``D * ceil(chunk_size / D)`` lanes (chunk ranges do not
change). ``D`` is resolved once, in :func:`make_campaign`, and written into the config that
travels to Dask workers, so a worker computes with the same ``D`` (and refuses, naming
``devices``, if it has fewer devices) and its chunks stay bit-identical to embedded ones.

Campaign hash
-------------
:attr:`Campaign.hash` is the sha256 of what determines the numbers, namely the adapter and its
version, the nominal config, the resolved dispersions, the seed, the chunk layout (chunk size,
device count), the versions of softlanding, JAX, jaxlib and NumPy, the backend, the XLA options
in effect (:func:`softlanding.core.runtime.xla_settings`) and a fingerprint of the chunk
program itself (:func:`program_fingerprint`: the sha256 of its lowered StableHLO text, which
holds every operation and constant of the sampling, the vehicle model and the controller, and
no comment, docstring or source line). Not ``runs`` and not the criteria (neither the
campaign's nor a ``criteria`` section of the nominal config), so a campaign can be extended or
re-judged without recomputation; not the source files, so editing a docstring or a CLI message
keeps every campaign on disk, while any change to what is computed gives a new hash.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

import softlanding
from softlanding.core.errors import InputError
from softlanding.core.prng import run_key
from softlanding.core.runtime import library_versions, require_x64, xla_settings
from softlanding.montecarlo.adapter import Adapter, adapter_ref, load_adapter
from softlanding.montecarlo.config import campaign_model, criteria_of, resolve_campaign
from softlanding.montecarlo.dispersions import SAMPLE_TAG, SIMULATE_TAG, Resolved, sample_one

FORMAT_VERSION = 1


def program_fingerprint(lowered: Any) -> str:
    """sha256 of the StableHLO text of a lowered chunk function (no source locations, so
    comments, docstrings and line numbers do not enter it; every operation and constant does).
    """
    return hashlib.sha256(lowered.as_text().encode()).hexdigest()


@dataclass(frozen=True)
class Campaign:
    """A validated campaign: adapter, config and resolved dispersions.

    Build it with :func:`make_campaign`; it holds no state of a run in progress.
    """

    ref: str
    adapter: Adapter
    cfg: Any
    resolved: dict[str, Resolved]

    @property
    def runs(self) -> int:
        return int(self.cfg.runs)

    @property
    def chunk_size(self) -> int:
        return int(self.cfg.chunk_size)

    @property
    def seed(self) -> int:
        return int(self.cfg.seed)

    @property
    def devices(self) -> int:
        """Host devices each chunk is sharded over (resolved by :func:`make_campaign`)."""
        return int(self.cfg.devices)

    @property
    def padded_size(self) -> int:
        """Lanes of one chunk call: ``chunk_size`` rounded up to a multiple of ``devices``."""
        return self.devices * math.ceil(self.chunk_size / self.devices)

    @property
    def n_chunks(self) -> int:
        return math.ceil(self.runs / self.chunk_size)

    def chunk_range(self, i: int) -> tuple[int, int]:
        """Runs ``[start, stop)`` of chunk ``i``."""
        start = i * self.chunk_size
        return start, min(start + self.chunk_size, self.runs)

    def config_json(self) -> dict[str, Any]:
        """The campaign config as JSON-able data (travels to Dask workers)."""
        return self.cfg.model_dump(mode="json")

    @functools.cached_property
    def chunk_fn(self) -> Callable[[jax.Array], dict[str, jax.Array]]:
        """The jitted chunk function (built once per campaign object)."""
        return _build_chunk_fn(self)

    @functools.cached_property
    def lowered(self) -> Any:
        """The chunk function lowered for this campaign's chunk input (``jax.stages.Lowered``)."""
        return self.chunk_fn.lower(chunk_input(self, np.zeros(self.padded_size, np.int32)))

    @functools.cached_property
    def hash(self) -> str:
        """Identity of the results of every run (see the module docstring)."""
        ident = {
            "format": FORMAT_VERSION,
            "versions": library_versions(),
            "backend": jax.default_backend(),
            "xla": xla_settings(),
            "adapter": self.ref,
            "adapter_version": self.adapter.version,
            "program": program_fingerprint(self.lowered),
            "nominal": _computed_nominal(self.cfg.nominal),
            "dispersions": {k: r.as_dict() for k, r in self.resolved.items()},
            "seed": self.seed,
            "chunk_size": self.chunk_size,
            "devices": self.devices,
        }
        text = json.dumps(ident, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode()).hexdigest()

    @property
    def columns(self) -> tuple[str, ...]:
        """Table columns before the success flags: run, inputs (sorted), outcomes."""
        return ("run", *self.adapter.parameter_names, *self.adapter.columns())


def _computed_nominal(nominal: Any) -> dict[str, Any]:
    """The nominal config as it enters the campaign hash: without a ``criteria`` section,
    which only judges the runs (like the campaign's own criteria, it is applied at the end)."""
    data = nominal.model_dump(mode="json")
    data.pop("criteria", None)
    return data


def make_campaign(vehicle: str, cfg: Any) -> Campaign:
    """A :class:`Campaign` from a vehicle name (or ``module:attribute``) and a loaded config.

    ``cfg`` may be a campaign model instance or its JSON dict; it is (re)validated. Its
    ``devices`` is resolved here (``0``: all devices of the default backend; capped at
    ``chunk_size``), so the campaign, its hash and the config sent to Dask workers carry the
    actual device count.

    Raises
    ------
    InputError
        ``devices`` asks for more devices than this process has.
    """
    require_x64("softlanding.montecarlo.make_campaign")
    ref = adapter_ref(vehicle)
    adapter = load_adapter(ref)
    model = campaign_model(adapter)
    if not isinstance(cfg, model):
        cfg = model.model_validate(cfg if isinstance(cfg, dict) else cfg.model_dump())
    have = jax.device_count()
    want = int(cfg.devices) or have
    if want > have:
        raise InputError(
            "devices",
            f"this process has {have} {jax.default_backend()} device(s); on CPU start it with "
            f"SOFTLANDING_CPU_DEVICES={want} (or XLA_FLAGS=--xla_force_host_platform_device_"
            f"count={want}), or lower devices",
            got=want,
        )
    cfg = cfg.model_copy(update={"devices": max(1, min(want, int(cfg.chunk_size)))})
    return Campaign(ref, adapter, cfg, resolve_campaign(adapter, cfg))


# --------------------------------------------------------------------------- chunk evaluation


def _build_chunk_fn(c: Campaign) -> Callable[[jax.Array], dict[str, jax.Array]]:
    simulate = c.adapter.build(c.cfg.nominal)
    seed = c.seed
    resolved = c.resolved

    def chunk(indices: jax.Array) -> dict[str, jax.Array]:
        keys = jax.vmap(lambda i: run_key(seed, i))(indices)
        skeys = jax.vmap(lambda k: jax.random.fold_in(k, SAMPLE_TAG))(keys)
        mkeys = jax.vmap(lambda k: jax.random.fold_in(k, SIMULATE_TAG))(keys)
        samples = jax.vmap(lambda k: sample_one(k, resolved))(skeys)
        outcomes = simulate(samples, mkeys)
        return {**samples, **outcomes}

    if c.devices == 1:
        return jax.jit(chunk)
    # one shard of lanes per device; the body has no collective, so nothing is exchanged
    return jax.jit(
        jax.shard_map(
            chunk, mesh=_mesh(c), in_specs=P("runs"), out_specs=P("runs"), check_vma=False
        )
    )


def _mesh(c: Campaign) -> Mesh:
    return Mesh(np.array(jax.devices()[: c.devices]), ("runs",))


def chunk_input(c: Campaign, padded: np.ndarray) -> jax.Array:
    """The ``int32`` index vector of one chunk call, placed on the campaign's devices."""
    x = jnp.asarray(np.asarray(padded, dtype=np.int32))
    if c.devices == 1:
        return x
    return jax.device_put(x, NamedSharding(_mesh(c), P("runs")))


def compile_chunk(c: Campaign) -> float:
    """Compile the chunk function of ``c`` ahead of time; returns the seconds it took (the
    lowering, done for the campaign hash, is not counted)."""
    lowered = c.lowered
    t0 = time.perf_counter()
    lowered.compile()
    return time.perf_counter() - t0


_CHUNK_FNS: dict[str, Callable[[jax.Array], dict[str, jax.Array]]] = {}


def chunk_function(c: Campaign) -> Callable[[jax.Array], dict[str, jax.Array]]:
    """The jitted chunk function of ``c`` (cached per campaign hash, per process)."""
    fn = _CHUNK_FNS.get(c.hash)
    if fn is None:
        fn = _CHUNK_FNS[c.hash] = c.chunk_fn
    return fn


def evaluate_indices(c: Campaign, indices: np.ndarray) -> dict[str, np.ndarray]:
    """Evaluate runs ``indices`` (at most ``chunk_size`` of them) through the chunk function.

    Returns
    -------
    dict
        Column -> numpy array of ``len(indices)``, in :attr:`Campaign.columns` order.
    """
    indices = np.asarray(indices, dtype=np.int64)
    n = indices.size
    if not 0 < n <= c.chunk_size:
        raise ValueError(f"need 1..{c.chunk_size} indices, got {n}")
    padded = np.concatenate([indices, np.full(c.padded_size - n, indices[-1])]).astype(np.int32)
    raw = chunk_function(c)(chunk_input(c, padded))
    expected = set(c.adapter.parameter_names) | set(c.adapter.columns())
    if set(raw) != expected:
        raise TypeError(
            f"adapter {c.adapter.name!r} returned columns {sorted(set(raw) - expected)} extra, "
            f"{sorted(expected - set(raw))} missing"
        )
    out: dict[str, np.ndarray] = {"run": indices}
    for name in c.adapter.parameter_names:
        out[name] = np.asarray(raw[name], dtype=np.float64)[:n]
    for col in c.adapter.columns():
        arr = np.asarray(raw[col])
        if arr.shape != (c.padded_size,):
            raise TypeError(f"outcome {col!r} has shape {arr.shape}, expected ({c.padded_size},)")
        out[col] = arr.astype(c.adapter.column_dtype(col))[:n]
    return out


def compute_chunk(c: Campaign, i: int) -> dict[str, np.ndarray]:
    """Columns of chunk ``i``."""
    start, stop = c.chunk_range(i)
    return evaluate_indices(c, np.arange(start, stop))


def replay(c: Campaign, k: int) -> dict[str, Any]:
    """Re-run run ``k`` alone; returns its row of ``runs.parquet`` (the same values, bit for bit,
    the ``success`` columns included)."""

    from softlanding.montecarlo.stats import add_success_columns

    if not 0 <= k < c.runs:
        raise InputError("--replay", f"must be a run index in [0, {c.runs - 1}]", got=k)
    # The whole chunk of run k, with k in its own lane: the chunk program always computes
    # ``padded_size`` lanes, so this costs the same as a lone run, and it is the same program on
    # the same inputs as the campaign's (a lone run padded into lane 0 may differ in the last
    # bits where the compiler vectorises lanes differently, e.g. a scalar remainder loop).
    i = k // c.chunk_size
    start, _ = c.chunk_range(i)
    cols = compute_chunk(c, i)
    df = add_success_columns(c.adapter, pd.DataFrame(cols), criteria_of(c.adapter, c.cfg))
    return {name: df[name].iloc[k - start].item() for name in df.columns}


@functools.lru_cache(maxsize=8)
def _worker_campaign(vehicle: str, cfg_text: str) -> Campaign:
    return make_campaign(vehicle, json.loads(cfg_text))


def run_chunk_task(vehicle: str, cfg_text: str, i: int) -> tuple[int, dict[str, np.ndarray], str]:
    """Dask task: chunk ``i`` of the campaign ``(vehicle, config JSON text)``.

    Top-level and importable so workers can unpickle it; the campaign and its compiled chunk
    function are cached per worker process. Returns the worker's campaign hash too, so the
    client can refuse results computed by different code or versions.
    """
    softlanding.configure()  # a worker process has not called it (the flags it inherits)
    c = _worker_campaign(vehicle, cfg_text)
    return i, compute_chunk(c, i), c.hash


def vehicle_name(ref: str) -> str:
    """The shortest name of the adapter ``ref`` on the command line (``lunar`` for a built-in
    one, else ``module:attribute`` itself)."""
    from softlanding.montecarlo.adapter import REGISTRY

    return next((name for name, r in REGISTRY.items() if r == ref), ref)


def campaign_toml(c: Campaign) -> str:
    """The campaign's whole configuration as TOML (``campaign.toml`` of its run folder):
    ``softlanding montecarlo VEHICLE --config campaign.toml`` runs the same campaign (same
    hash) and ``--replay K`` replays its run ``K``. A disabled criterion is written as an
    empty table, so that the adapter's default does not come back."""
    from softlanding.io.config import dump_toml

    cfg = c.config_json()
    cfg["criteria"] = {k: (v or {}) for k, v in cfg.get("criteria", {}).items()}
    name = vehicle_name(c.ref)
    head = (
        f"# Configuration of a softlanding Monte Carlo campaign ({name}), as run.\n"
        f"# Replay run K: softlanding montecarlo {name} --config campaign.toml --replay K\n"
    )
    return head + dump_toml(cfg)
