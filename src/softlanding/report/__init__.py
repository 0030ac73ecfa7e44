"""The pages a person reads: one self-contained ``report.html`` per run folder.

Every run command writes its folder's page; ``softlanding report DIR`` rebuilds it and
``softlanding report DIR_A DIR_B`` puts two runs side by side. A page opens with the verdict
against the run's criteria and its key numbers, then interactive plots (plotly, its
JavaScript embedded: the page needs no network), the report's figures with their numbers,
and the configuration, solver history and raw files in collapsible sections.

Page kinds (:mod:`softlanding.report.run`): single lunar run, single quadrotor run, the
quadrotor ``--compare`` run, Monte Carlo campaigns, divert maps (``softlanding divert-map``),
two runs side by side, and a generic page for any other run folder; new kinds register
themselves with :func:`register_page_kind`.
"""

from softlanding.report.build import build_page, write_comparison, write_html_report
from softlanding.report.run import PAGE_KINDS, Run, kind_of, read_run, register_page_kind

__all__ = [
    "PAGE_KINDS",
    "Run",
    "build_page",
    "kind_of",
    "read_run",
    "register_page_kind",
    "write_comparison",
    "write_html_report",
]
