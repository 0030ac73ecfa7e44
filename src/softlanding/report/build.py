"""Building the page of a run folder (``report.html``) and the page of two runs side by side.

:func:`write_html_report` is what every run command calls after writing its folder, and
what ``softlanding report DIR`` calls to rebuild the page of an existing folder;
:func:`write_comparison` is ``softlanding report DIR_A DIR_B``.
"""

from __future__ import annotations

from pathlib import Path

from softlanding.core.errors import InputError
from softlanding.report import compare, divert, generic, lunar, montecarlo, quadrotor
from softlanding.report.page import Page
from softlanding.report.run import PAGE_KINDS, Run, kind_of, read_run, register_page_kind

# built-in kinds, most specific first (see softlanding.report.run for the contract); the divert
# map comes before "lunar": its folders' config.json has the lunar sections that "lunar" detects
register_page_kind("divert_map", divert.is_divert_map, divert.build)
register_page_kind("montecarlo", montecarlo.is_campaign, montecarlo.build)
register_page_kind("quadrotor_compare", quadrotor.is_compare, quadrotor.build_compare)
register_page_kind("quadrotor", quadrotor.is_quadrotor, quadrotor.build)
register_page_kind("lunar", lunar.is_lunar, lunar.build)


def build_page(run: Run, page_dir: Path) -> Page:
    """The page of ``run`` by its kind (the generic page when no kind accepts it)."""
    kind = kind_of(run)
    if kind == "generic":
        return generic.build(run, page_dir)
    return PAGE_KINDS[kind].build(run, page_dir)


def write_html_report(run_dir: Path | str, title: str | None = None) -> Path:
    """Write ``run_dir/report.html`` for the run folder ``run_dir`` and return its path.

    Parameters
    ----------
    run_dir : path
        A run folder written by ``softlanding lunar``/``quadrotor``/``montecarlo``.
    title : str, optional
        Page title; defaults to the kind's own ("Lunar landing · NAME", ...).

    Raises
    ------
    InputError
        ``run_dir`` is not a run folder or lacks a file its kind needs (naming ``DIR``).
    """
    run = read_run(run_dir)
    page = build_page(run, run.path)
    if title:
        page.title = title
    return page.write(run.path / "report.html")


def write_comparison(dir_a: Path | str, dir_b: Path | str, out: Path | str | None = None) -> Path:
    """Write the side-by-side page of two runs of one kind; returns its path.

    ``out`` defaults to ``compare_A_vs_B.html`` beside ``dir_a``.

    Raises
    ------
    InputError
        Either folder is not a run folder, the two are of different kinds, or ``out`` is not a
        writable file path.
    """
    a = read_run(dir_a, field="DIR_A")
    b = read_run(dir_b, field="DIR_B")
    if out is None:
        out = a.path.resolve().parent / f"compare_{a.name}_vs_{b.name}.html"
    out = Path(out)
    if out.is_dir():
        raise InputError("--out", f"{out} is a folder; give an .html file path")
    if not out.parent.exists():
        raise InputError("--out", f"{out.parent}: no such folder")
    page = compare.build(a, b, kind_of(a), kind_of(b), out.parent)
    return page.write(out)


__all__ = ["build_page", "write_comparison", "write_html_report"]
