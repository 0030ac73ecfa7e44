"""Finished chunks of a campaign on disk: atomic Parquet files, resumable.

Resume semantics
----------------
Chunk state lives in the sibling directory ``DIR.chunks/`` (``DIR`` itself appears only when
the campaign is complete, atomically, via :class:`~softlanding.io.run_folder.RunFolder`).
``DIR.chunks/campaign.json`` holds the campaign hash: sha256 of what determines the numbers,
namely the adapter and its version, the nominal config, the resolved dispersions, the seed,
the chunk layout (chunk size, device count), the versions of softlanding, JAX, jaxlib and
NumPy, the backend, the XLA options in effect (:func:`softlanding.core.runtime.xla_settings`)
and a fingerprint of the chunk program itself (:func:`program_fingerprint`: the sha256 of
its lowered StableHLO text, which holds every operation and constant of the sampling, the
vehicle model and the controller, and no comment, docstring or source line). Not ``runs``
and not the criteria (neither the campaign's nor a ``criteria`` section of the nominal
config), so a campaign can be extended or re-judged without recomputation; not
the source files, so editing a docstring or a CLI message keeps every campaign on disk, while
any change to what is computed gives a new hash. Each finished chunk is written to
``chunk_NNNNN.parquet.tmp`` and renamed with ``os.replace``; its Parquet metadata repeats
the hash and its run range. On start, only chunk files that read completely and whose hash
and run range match are reused; ``*.tmp`` leftovers and unreadable or mismatched chunks are
recomputed. If ``campaign.json`` names a *different* campaign, the run is refused (exit 2)
rather than deleting someone's work: remove ``DIR.chunks/`` or rerun with the same arguments.
After ``DIR`` is written the chunk directory is removed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from softlanding.core.errors import InputError
from softlanding.montecarlo.campaign import Campaign

_META_HASH = b"softlanding.campaign"
_META_RANGE = b"softlanding.runs"


def _to_table(c: Campaign, cols: dict[str, np.ndarray], meta: dict[bytes, bytes]) -> pa.Table:
    table = pa.table({name: cols[name] for name in c.columns})
    return table.replace_schema_metadata(meta)


class ChunkStore:
    """Finished chunks of one campaign in ``DIR.chunks/`` (atomic files, see module docs)."""

    def __init__(self, c: Campaign, directory: Path) -> None:
        self.c = c
        self.dir = Path(directory)

    @staticmethod
    def for_out(out: Path) -> Path:
        """The chunk directory of run folder ``out``."""
        out = Path(out).resolve()
        return out.with_name(out.name + ".chunks")

    def check(self) -> None:
        """Refuse a chunk directory that belongs to another campaign (nothing written)."""
        meta = self.dir / "campaign.json"
        if self.dir.exists() and meta.exists():
            try:
                other = json.loads(meta.read_text()).get("hash")
            except (OSError, json.JSONDecodeError):
                other = None
            if other != self.c.hash:
                raise InputError(
                    "--out",
                    f"{self.dir} holds chunks of a different campaign (config, seed, chunk "
                    "size or devices differ); rerun with the same arguments or delete that "
                    "directory",
                )
        elif self.dir.exists() and not self.dir.is_dir():
            raise InputError("--out", f"{self.dir} exists and is not a directory")
        elif self.dir.is_dir() and any(not f.name.endswith(".tmp") for f in self.dir.iterdir()):
            # not ours: the runner deletes its chunk directory at the end, so it must never
            # adopt a folder that merely has the same name (a campaign killed before its
            # campaign.json was in place leaves at most a *.tmp file)
            raise InputError(
                "--out",
                f"{self.dir} exists, is not empty and is not a chunk directory of a campaign "
                "(no campaign.json); move it away or choose another --out",
            )

    def open(self) -> None:
        """Create the directory and its ``campaign.json`` (atomically)."""
        self.check()
        self.dir.mkdir(parents=True, exist_ok=True)
        meta = self.dir / "campaign.json"
        if not meta.exists():
            tmp = meta.with_suffix(".json.tmp")
            body = {"hash": self.c.hash, "vehicle": self.c.ref, "config": self.c.config_json()}
            tmp.write_text(json.dumps(body, indent=2, sort_keys=True) + "\n")
            os.replace(tmp, meta)
        for stale in self.dir.glob("*.tmp"):
            stale.unlink(missing_ok=True)

    def path(self, i: int) -> Path:
        return self.dir / f"chunk_{i:05d}.parquet"

    def _meta(self, i: int) -> dict[bytes, bytes]:
        start, stop = self.c.chunk_range(i)
        return {_META_HASH: self.c.hash.encode(), _META_RANGE: f"{start}:{stop}".encode()}

    def read(self, i: int) -> pa.Table | None:
        """Chunk ``i`` if it exists, reads completely and belongs to this campaign, else None."""
        p = self.path(i)
        if not p.is_file():
            return None
        try:
            table = pq.read_table(p)
        except (OSError, pa.ArrowException):
            return None
        start, stop = self.c.chunk_range(i)
        meta = table.schema.metadata or {}
        if {k: meta.get(k) for k in self._meta(i)} != self._meta(i):
            return None
        if table.column_names != list(self.c.columns) or table.num_rows != stop - start:
            return None
        return table

    def done(self) -> set[int]:
        """Indices of the chunks that need no recomputation (the files present, each read and
        checked; a campaign of many chunks is not probed index by index)."""
        found: set[int] = set()
        if not self.dir.is_dir():
            return found
        for f in self.dir.glob("chunk_*.parquet"):
            digits = f.name[len("chunk_") : -len(".parquet")]
            if not digits.isdigit():
                continue
            i = int(digits)
            # f == path(i): the canonical name only (no "chunk_007.parquet" for chunk 7)
            if i < self.c.n_chunks and f == self.path(i) and self.read(i) is not None:
                found.add(i)
        return found

    def write(self, i: int, cols: dict[str, np.ndarray]) -> None:
        """Write chunk ``i`` atomically (``.tmp`` then ``os.replace``)."""
        p = self.path(i)
        tmp = p.with_name(p.name + ".tmp")
        pq.write_table(_to_table(self.c, cols, self._meta(i)), tmp)
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, p)

    def assemble(self) -> pa.Table:
        """All chunks, in run order, as one table (every chunk must be done)."""
        tables = []
        for i in range(self.c.n_chunks):
            t = self.read(i)
            if t is None:
                raise RuntimeError(f"chunk {i} is missing or invalid in {self.dir}")
            tables.append(t.replace_schema_metadata(None))
        return pa.concat_tables(tables)


def read_runs(out: Path | str) -> pd.DataFrame:
    """``out/runs.parquet`` as a DataFrame."""
    return pq.read_table(Path(out) / "runs.parquet").to_pandas()

