"""Campaign statistics: success against the criteria, percentiles, worst runs, summary text."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from softlanding.montecarlo.adapter import Adapter
from softlanding.montecarlo.config import Bound

#: Percentiles reported for every outcome (linear interpolation, numpy's default).
PERCENTILES = (50, 95, 99)
#: Worst runs listed per criterion.
N_WORST = 5


def criterion_ok(values: np.ndarray, bound: Bound) -> np.ndarray:
    """Elementwise ``min <= value <= max``; NaN never passes."""
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v)
    if bound.min is not None:
        ok &= v >= bound.min
    if bound.max is not None:
        ok &= v <= bound.max
    return ok


def success_mask(
    adapter: Adapter, df: pd.DataFrame, criteria: dict[str, Bound], variant: str | None = None
) -> np.ndarray:
    """Runs of ``variant`` whose status is ok and that meet every criterion."""
    ok = np.isin(df[adapter.column("status", variant)].to_numpy(), list(adapter.ok_status))
    for name, bound in criteria.items():
        ok &= criterion_ok(df[adapter.column(name, variant)].to_numpy(), bound)
    return ok


def add_success_columns(
    adapter: Adapter, df: pd.DataFrame, criteria: dict[str, Bound]
) -> pd.DataFrame:
    """``success`` (primary variant) and, with variants, ``success_<variant>`` columns."""
    out = df.copy()
    out["success"] = success_mask(adapter, df, criteria)
    for v in adapter.variants:
        out[f"success_{v}"] = success_mask(adapter, df, criteria, v)
    return out


def _num(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def describe(values: np.ndarray) -> dict[str, Any]:
    """p50/p95/p99/max (and min, mean, std, NaN count) of one outcome, NaNs ignored."""
    v = np.asarray(values, dtype=np.float64)
    finite = v[np.isfinite(v)]
    out: dict[str, Any] = {"n": int(finite.size), "nan": int(v.size - finite.size)}
    if finite.size == 0:
        out.update({f"p{p}": None for p in PERCENTILES} | {"max": None, "min": None})
        out.update({"mean": None, "std": None})
        return out
    for p in PERCENTILES:
        out[f"p{p}"] = _num(np.percentile(finite, p))
    out["max"] = _num(finite.max())
    out["min"] = _num(finite.min())
    out["mean"] = _num(finite.mean())
    out["std"] = _num(finite.std(ddof=1)) if finite.size > 1 else None
    return out


def worst_runs(
    df: pd.DataFrame, column: str, bound: Bound, n: int = N_WORST
) -> list[dict[str, Any]]:
    """The ``n`` runs furthest on the wrong side of ``bound`` (NaN first), with their index."""
    v = df[column].to_numpy(dtype=np.float64)
    if bound.max is not None:
        score = np.where(np.isnan(v), np.inf, v)
    else:
        score = np.where(np.isnan(v), np.inf, -v)
    order = np.lexsort((df["run"].to_numpy(), -score))[:n]
    return [
        {"run": int(df["run"].iloc[i]), "value": _num(float(v[i])) if not np.isnan(v[i]) else None}
        for i in order
    ]


def summarize(
    adapter: Adapter,
    df: pd.DataFrame,
    criteria: dict[str, Bound],
    seed: int,
    extra: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The content of ``summary.json``.

    Parameters
    ----------
    adapter : Adapter
    df : DataFrame
        The runs table (with or without success columns; they are recomputed).
    criteria : dict
        Base outcome name -> :class:`Bound`.
    seed : int
    extra : dict, optional
        Merged into the result (campaign hash, timings, ...).

    Returns
    -------
    dict
        ``runs``, ``seed``, ``success_rate`` (0..1, primary variant), ``successes``,
        ``criteria``, ``status_counts``, ``percentiles`` (column -> stats), ``worst``
        (criterion -> runs), ``failed_runs`` (first 100 indices) and, with variants,
        ``success_rate_by_variant``.
    """
    ok = success_mask(adapter, df, criteria)
    n = len(df)
    status_col = adapter.column("status")
    codes, counts = np.unique(df[status_col].to_numpy(), return_counts=True)
    summary: dict[str, Any] = {
        "vehicle": adapter.name,
        "runs": n,
        "seed": seed,
        "success_rate": float(ok.mean()) if n else 0.0,
        "successes": int(ok.sum()),
        "criteria": {
            "status": [adapter.status_names.get(c, str(c)) for c in adapter.ok_status],
            **{k: b.model_dump(exclude_none=True) for k, b in criteria.items()},
        },
        "status_counts": {
            adapter.status_names.get(int(c), str(int(c))): int(k)
            for c, k in zip(codes, counts, strict=True)
        },
        "percentiles": {},
        "worst": {},
        "failed_runs": [int(r) for r in df["run"].to_numpy()[~ok][:100]],
    }
    if adapter.variants:
        summary["status_counts_by_variant"] = {}
        for v in adapter.variants:
            c_v, k_v = np.unique(df[adapter.column("status", v)].to_numpy(), return_counts=True)
            summary["status_counts_by_variant"][v] = {
                adapter.status_names.get(int(c), str(int(c))): int(k)
                for c, k in zip(c_v, k_v, strict=True)
            }
        summary["success_rate_by_variant"] = {
            v: float(success_mask(adapter, df, criteria, v).mean()) if n else 0.0
            for v in adapter.variants
        }
    if adapter.variant_grid is not None:
        rows, cols = adapter.variant_grid
        rates = summary["success_rate_by_variant"]
        summary["variant_grid"] = {
            "rows": list(rows),
            "columns": list(cols),
            "labels": {c: adapter.variant_grid_labels.get(c, c) for c in cols},
            "success_rate": [[rates[f"{r}_{c}"] for c in cols] for r in rows],
        }
    for col in adapter.columns():
        base = adapter.split_column(col)[1]
        if adapter.outcome(base).stats:
            summary["percentiles"][col] = describe(df[col].to_numpy())
    for name, bound in criteria.items():
        col = adapter.column(name)
        summary["worst"][col] = worst_runs(df, col, bound)
    summary.update(extra or {})
    return summary


def _fmt(x: Any) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def grid_markdown(grid: dict[str, Any], runs: int) -> list[str]:
    """The success rates of a variant grid as a Markdown table (rows by columns)."""
    cols = grid["columns"]
    lines = [
        f"Success rate [%] of {runs} runs, the same dispersed cases in every cell:",
        "",
        "| | " + " | ".join(f"`{c}`" for c in cols) + " |",
        "|---|" + "---:|" * len(cols),
    ]
    for r, rates in zip(grid["rows"], grid["success_rate"], strict=True):
        lines.append(f"| {r} | " + " | ".join(f"{100 * x:.1f}" for x in rates) + " |")
    lines.append("")
    lines += [f"- `{c}`: {grid['labels'].get(c, c)}" for c in cols]
    return lines


def summary_markdown(adapter: Adapter, summary: dict[str, Any]) -> str:
    """``summary.md``: the same content as ``summary.json`` for people."""
    lines = [
        f"# Monte Carlo campaign: {adapter.name}",
        "",
        f"- runs: {summary['runs']}, seed: {summary['seed']}",
        f"- success rate: **{100 * summary['success_rate']:.2f} %** "
        f"({summary['successes']} / {summary['runs']})",
    ]
    if "success_rate_by_variant" in summary:
        for v, r in summary["success_rate_by_variant"].items():
            lines.append(f"  - {v}: {100 * r:.2f} %")
    if "variant_grid" in summary:
        lines += ["", *grid_markdown(summary["variant_grid"], summary["runs"]), ""]
    if "campaign_hash" in summary:
        lines.append(f"- campaign hash: `{summary['campaign_hash'][:16]}`")
    lines += ["", "## Success criteria", ""]
    lines.append(f"- status in {{{', '.join(summary['criteria']['status'])}}}")
    for k, b in summary["criteria"].items():
        if k == "status":
            continue
        o = adapter.outcome(k)
        lines.append(f"- `{k}` {Bound(**b).text()} {o.unit} ({o.description})")
    lines += ["", "## Status counts", ""]
    if "status_counts_by_variant" in summary:
        by = summary["status_counts_by_variant"]
        names = sorted({k for counts in by.values() for k in counts})
        lines += ["| status | " + " | ".join(by) + " |", "|---|" + "---|" * len(by)]
        for name in names:
            lines.append(f"| {name} | " + " | ".join(str(by[v].get(name, 0)) for v in by) + " |")
    else:
        lines += ["| status | runs |", "|---|---|"]
        lines += [f"| {k} | {v} |" for k, v in summary["status_counts"].items()]
    lines += [
        "",
        "## Outcomes",
        "",
        "| outcome | unit | p50 | p95 | p99 | max | mean | NaN |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for col, d in summary["percentiles"].items():
        base = adapter.split_column(col)[1]
        unit = adapter.outcome(base).unit
        cells = [_fmt(d[k]) for k in ("p50", "p95", "p99", "max", "mean", "nan")]
        lines.append(f"| `{col}` | {unit} | " + " | ".join(cells) + " |")
    lines += ["", "## Worst runs (replay with `--replay K`)", ""]
    for col, rows in summary["worst"].items():
        runs = ", ".join(f"{r['run']} ({_fmt(r['value'])})" for r in rows)
        lines.append(f"- `{col}`: {runs}")
    failed = summary["failed_runs"]
    if failed:
        more = " ..." if summary["runs"] - summary["successes"] > len(failed) else ""
        lines += ["", f"Failed runs: {', '.join(map(str, failed))}{more}"]
    return "\n".join(lines) + "\n"
