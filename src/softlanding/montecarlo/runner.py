"""Campaign runner: chunks computed embedded or on a Dask cluster, resumable, with progress.

:func:`run_campaign` is ``softlanding montecarlo``: it computes the chunks a campaign
(:mod:`softlanding.montecarlo.campaign`) still lacks, embedded (batches of runs on the host
devices) or on a Dask scheduler (:mod:`softlanding.montecarlo.dask_connect`), keeps each
finished chunk on disk (:mod:`softlanding.montecarlo.store`, which also says how a run resumes)
and writes the run folder (table, summary, figures) when every chunk is there. The names of
those modules are re-exported here, so ``from softlanding.montecarlo.runner import ...`` keeps
working.
"""

from __future__ import annotations

import json
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from softlanding.montecarlo.campaign import (
    _CHUNK_FNS,
    FORMAT_VERSION,
    Campaign,
    campaign_toml,
    chunk_function,
    chunk_input,
    compile_chunk,
    compute_chunk,
    evaluate_indices,
    make_campaign,
    program_fingerprint,
    replay,
    run_chunk_task,
    vehicle_name,
)
from softlanding.montecarlo.config import criteria_of
from softlanding.montecarlo.dask_connect import CONNECT_TIMEOUT_S, connect, probe_scheduler
from softlanding.montecarlo.store import _META_HASH, ChunkStore, read_runs

__all__ = [
    "CONNECT_TIMEOUT_S",
    "FORMAT_VERSION",
    "Campaign",
    "ChunkStore",
    "_CHUNK_FNS",
    "campaign_toml",
    "chunk_function",
    "chunk_input",
    "compile_chunk",
    "compute_chunk",
    "connect",
    "evaluate_indices",
    "make_campaign",
    "probe_scheduler",
    "program_fingerprint",
    "read_runs",
    "replay",
    "run_campaign",
    "run_chunk_task",
    "run_chunks",
    "time_left_s",
    "vehicle_name",
]


def time_left_s(
    n: int, total: int, n_ref: int | None, t_ref: float | None, now: float
) -> float | None:
    """Seconds left at ``n`` of ``total`` runs done, from the rate since ``(n_ref, t_ref)``:
    the runs and the time counted after compilation (None until a run has been counted)."""
    if n_ref is None or t_ref is None or n <= n_ref or now <= t_ref:
        return None
    return (total - n) * (now - t_ref) / (n - n_ref)


def _fmt_s(x: float) -> str:
    if x < 90:
        return f"{x:.0f} s"
    if x < 5400:
        return f"{x / 60:.0f} min"
    return f"{x / 3600:.1f} h"


class _Progress:
    """The campaign's progress bar (stderr): a "compiling" stage first, then runs done and
    a time left estimated from the chunks computed after compilation only; the final line
    (100 %) is printed once, by ``close``."""

    def __init__(self, c: Campaign, done_runs: int, enabled: bool, file: Any = None) -> None:
        from tqdm import tqdm

        self.bar = tqdm(
            total=c.runs,
            initial=done_runs,
            unit="run",
            desc=f"montecarlo {c.adapter.name}",
            disable=not enabled,
            file=file if file is not None else sys.stderr,
            dynamic_ncols=True,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} runs "
            "[{elapsed}{postfix}]",
        )
        self.n_ref: int | None = None
        self.t_ref: float | None = None

    def stage(self, text: str) -> None:
        """Show what is happening before runs are counted (e.g. ``compiling``)."""
        self.bar.set_postfix_str(text)

    def start_clock(self) -> None:
        """Compilation is over: the time-left estimate counts from here."""
        self.n_ref, self.t_ref = self.bar.n, time.perf_counter()

    def advance(self, k: int) -> None:
        n = self.bar.n + k
        left = time_left_s(n, self.bar.total, self.n_ref, self.t_ref, time.perf_counter())
        if n >= self.bar.total:
            self.bar.set_postfix_str("done", refresh=False)
            self.bar.n = n  # no display here: close() prints the final line, once
            return
        self.bar.set_postfix_str(
            "estimating time left" if left is None else f"~{_fmt_s(left)} left", refresh=False
        )
        self.bar.update(k)

    def close(self) -> None:
        self.bar.close()


def run_chunks(
    c: Campaign,
    store: ChunkStore,
    client: Any = None,
    progress: bool = True,
    on_chunk: Callable[[int], None] | None = None,
) -> dict[str, float]:
    """Compute and store every chunk not yet done. Returns timings.

    Parameters
    ----------
    client : distributed.Client, optional
        Run the chunks as Dask tasks (one per chunk) instead of in this process.
    progress : bool
        Show a progress bar on stderr: a ``compiling`` stage (embedded: the chunk function is
        compiled ahead of time; Dask: until the first chunk arrives, the workers compile),
        then runs done and the time left, estimated from the chunks after compilation.
    on_chunk : callable, optional
        Called with the chunk index after each chunk is stored (tests use it to interrupt).
    """
    done = store.done()
    pending = [i for i in range(c.n_chunks) if i not in done]
    done_runs = sum(c.chunk_range(i)[1] - c.chunk_range(i)[0] for i in done)
    t0 = time.perf_counter()
    first: float | None = None
    compile_s = 0.0
    bar = _Progress(c, done_runs, progress)
    try:
        if client is None:
            if pending:
                bar.stage("compiling (once per campaign)")
                compile_s = compile_chunk(c)
                bar.start_clock()
            for i in pending:
                cols = compute_chunk(c, i)
                store.write(i, cols)
                if first is None:
                    first = time.perf_counter() - t0
                bar.advance(len(cols["run"]))
                if on_chunk is not None:
                    on_chunk(i)
        else:
            from distributed import as_completed

            cfg_text = json.dumps(c.config_json(), sort_keys=True)
            if pending:
                bar.stage("waiting for the first chunk (the workers compile)")
            futures = [
                client.submit(run_chunk_task, c.ref, cfg_text, i, pure=False) for i in pending
            ]
            try:
                with client.as_current():
                    for fut in as_completed(futures):
                        i, cols, worker_hash = fut.result()
                        if worker_hash != c.hash:
                            raise RuntimeError(
                                "a Dask worker computes a different campaign (other softlanding"
                                " or JAX version, or other vehicle code); install the same "
                                "versions on the workers"
                            )
                        store.write(i, cols)
                        bar.advance(len(cols["run"]))
                        if first is None:  # it carried the workers' compilation
                            first = time.perf_counter() - t0
                            bar.start_clock()
                        if on_chunk is not None:
                            on_chunk(i)
            finally:
                for fut in futures:
                    fut.cancel()
    finally:
        bar.close()
    total = time.perf_counter() - t0
    return {
        "chunks_computed": len(pending),
        "chunks_reused": len(done),
        "wall_s": total,
        "first_chunk_s": first if first is not None else 0.0,
        "compile_s": compile_s,
    }


def run_campaign(
    c: Campaign,
    out: Path | str,
    scheduler: str | None = None,
    progress: bool = True,
    on_chunk: Callable[[int], None] | None = None,
    figures: bool = True,
    keep_chunks: bool = False,
    connect_timeout_s: float | None = None,
    echo: Callable[[str], Any] | None = None,
) -> dict[str, Any]:
    """Run (or resume) campaign ``c`` and write the run folder ``out``.

    The folder is locked for the whole campaign (:class:`~softlanding.io.run_folder.RunLock`):
    a second campaign or run into ``out`` is refused while this one runs. ``scheduler`` is
    reached within ``connect_timeout_s`` (:func:`connect`). ``echo`` (optional) is told when an
    earlier run folder is replaced or a stale lock taken over.

    Writes ``out/runs.parquet``, ``out/summary.json``, ``out/summary.md``,
    ``out/campaign.json`` (the resolved config), ``out/campaign.toml`` (the same config as a
    ``--config`` file, :func:`campaign_toml`) and ``out/figures/*.png``, all at once at the
    end. Chunk state is kept in ``out.chunks/`` until then (see the module docstring).

    Raises
    ------
    InputError
        ``out`` is not a place for a run folder (:func:`~softlanding.io.run_folder.check_out_dir`),
        unreachable scheduler or an address that is not a Dask scheduler, ``out.chunks/``
        belongs to another campaign, or another run holds ``out``; raised before anything is
        written.
    """
    from softlanding.io.run_folder import RunLock, check_out_dir

    out = check_out_dir(out)
    with RunLock(out, echo=echo):
        return _run_campaign_locked(
            c, out, scheduler, progress, on_chunk, figures, keep_chunks, connect_timeout_s, echo
        )


def _run_campaign_locked(
    c: Campaign,
    out: Path,
    scheduler: str | None,
    progress: bool,
    on_chunk: Callable[[int], None] | None,
    figures: bool,
    keep_chunks: bool,
    connect_timeout_s: float | None,
    echo: Callable[[str], Any] | None,
) -> dict[str, Any]:
    from softlanding.io.run_folder import RunFolder, is_run_folder, write_json
    from softlanding.montecarlo.stats import add_success_columns, summarize, summary_markdown

    store = ChunkStore(c, ChunkStore.for_out(out))
    store.check()
    client = connect(scheduler, connect_timeout_s) if scheduler else None
    try:
        store.open()
        timing = run_chunks(c, store, client=client, progress=progress, on_chunk=on_chunk)
    finally:
        if client is not None:
            client.close()
    table = store.assemble()
    criteria = criteria_of(c.adapter, c.cfg)
    df = add_success_columns(c.adapter, table.to_pandas(), criteria)
    extra = {
        "campaign_hash": c.hash,
        "chunk_size": c.chunk_size,
        "devices": c.devices,
        "executor": f"dask {scheduler}" if scheduler else "embedded",
        "dispersions": {k: r.as_dict() for k, r in c.resolved.items()},
        "timing": timing,
    }
    summary = summarize(c.adapter, df, criteria, c.seed, extra)
    final = pa.Table.from_pandas(df, preserve_index=False).replace_schema_metadata(
        {_META_HASH: c.hash.encode(), b"softlanding.seed": str(c.seed).encode()}
    )
    if echo is not None and is_run_folder(out):
        echo(f"replacing the earlier run in {out}")
    with RunFolder(out) as tmp:
        pq.write_table(final, tmp / "runs.parquet")
        write_json(tmp / "summary.json", summary)
        (tmp / "summary.md").write_text(summary_markdown(c.adapter, summary))
        write_json(tmp / "campaign.json", {"vehicle": c.ref, "config": c.config_json()})
        (tmp / "campaign.toml").write_text(campaign_toml(c))
        if figures:
            from softlanding.plots.montecarlo import campaign_figures

            campaign_figures(c.adapter, df, criteria, summary, tmp / "figures")
    if not keep_chunks:
        shutil.rmtree(store.dir, ignore_errors=True)
    return summary
