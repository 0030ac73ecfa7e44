"""The page of a run folder that no registered kind accepts (e.g. a folder of a newer or
third-party command, see :mod:`softlanding.report.run`): verdict, summary, figures and raw
files."""

from __future__ import annotations

from pathlib import Path

from softlanding.report.captions import figure_refs
from softlanding.report.page import (
    Page,
    details,
    figure_gallery,
    file_link,
    key_value_table,
    verdict_html,
    verdict_of,
)
from softlanding.report.run import Run


def build(run: Run, page_dir: Path) -> Page:
    """Generic page: what every run folder has."""
    page = Page(title=f"Run · {run.name}", kind="generic")
    page.add(verdict_html(verdict_of(run.summary)))
    page.section("Summary", key_value_table(run.summary, skip=("config",)), "numbers")
    figs = figure_refs(run.path)
    if figs:
        page.section("Figures", figure_gallery(figs), "report-figures")
    files = sorted(
        p for p in run.path.iterdir() if p.is_file() and not p.name.startswith(".")
        and p.name != "report.html"
    )  # fmt: skip
    links = "".join(f"<li>{file_link(page_dir, p)}</li>" for p in files)
    page.section(
        "Details",
        details("Configuration", key_value_table(run.config))
        + details("Raw files", f"<ul>{links}</ul>"),
        "details",
    )
    return page
