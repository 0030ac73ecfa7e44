"""Reading run folders for the report, and the registry of page kinds.

A *page kind* is a pair ``(detect, build)`` registered under a name with
:func:`register_page_kind`: ``detect(run)`` says whether a :class:`Run` is of that kind,
``build(run, page_dir)`` returns its :class:`~softlanding.report.page.Page`. Kinds are tried
in registration order; the first that accepts a folder builds its page, and a folder that no
kind accepts gets the generic page (verdict, summary, figures, raw files).

Built-in kinds (:mod:`softlanding.report.build` registers them, in this order):
``divert_map`` (``divert_map.parquet``: ``softlanding divert-map``, issue 14,
:mod:`softlanding.report.divert`), ``montecarlo`` (``runs.parquet`` + ``campaign.json``),
``quadrotor_compare`` (a quadrotor run with ``comparison.csv``), ``quadrotor`` and ``lunar``.
The divert map comes before ``lunar`` because its ``config.json`` is a lunar configuration
(it has the ``guidance`` and ``target`` sections that :func:`softlanding.report.lunar.is_lunar`
looks for). A new kind plugs in the same way: ``register_page_kind(name, detect, build)``, its
page made of the building blocks of :mod:`softlanding.report.page`. A run may also name its
kind itself: ``summary.json``'s ``"report_kind"``, when it names a registered kind, wins over
detection (a divert map writes ``"report_kind": "divert_map"``).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from softlanding.core.errors import InputError

#: The file that marks a softlanding run folder (:data:`softlanding.io.run_folder.MARKER`).
MARKER = ".softlanding-run"


@dataclass(frozen=True)
class Run:
    """A run folder as the report reads it.

    Attributes
    ----------
    path : the folder, as given (relative paths stay relative: commands shown on the page
        are meant to be pasted in the same shell).
    summary : ``summary.json``.
    config : the run's configuration: ``config.json``, else ``summary["config"]``, else the
        ``config`` of ``campaign.json``; ``{}`` when none was written.
    field : the command-line name of the folder argument, for error messages.
    """

    path: Path
    summary: dict[str, Any]
    config: dict[str, Any]
    field: str = "DIR"
    _csv: dict[str, Any] = dataclasses.field(default_factory=dict, compare=False, repr=False)

    def file(self, name: str) -> Path:
        """``path / name``."""
        return self.path / name

    def has(self, name: str) -> bool:
        """Whether the folder holds the file ``name``."""
        return (self.path / name).is_file()

    def require(self, *names: str, why: str = "") -> None:
        """Raise :class:`InputError` naming the first missing file."""
        for name in names:
            if not self.has(name):
                extra = f" ({why})" if why else ""
                raise InputError(
                    self.field, f"{self.path}: {name} is missing{extra}; rerun the command"
                )

    def csv(self, name: str) -> Any:
        """``name`` read as a pandas DataFrame (cached); InputError if unreadable."""
        if name not in self._csv:
            import pandas as pd

            try:
                self._csv[name] = pd.read_csv(self.path / name)
            except (OSError, ValueError) as exc:
                raise InputError(self.field, f"{self.path / name}: cannot be read: {exc}") from None
        return self._csv[name]

    @property
    def name(self) -> str:
        """The folder's name."""
        return self.path.resolve().name


def _read_json(path: Path, field: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(field, f"{path}: cannot be read: {exc}") from None
    except json.JSONDecodeError as exc:
        raise InputError(field, f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    if not isinstance(data, dict):
        raise InputError(field, f"{path}: must hold a JSON object")
    return data


def read_run(path: Path | str, field: str = "DIR") -> Run:
    """Read the run folder ``path``.

    Raises
    ------
    InputError
        Naming ``field``: not a folder, not a softlanding run folder (no ``summary.json``),
        or an unreadable ``summary.json``/``config.json``/``campaign.json``.
    """
    p = Path(path)
    if not str(path).strip():
        raise InputError(field, "must be a run folder path, not empty")
    if not p.exists():
        raise InputError(field, f"{p}: no such folder")
    if not p.is_dir():
        raise InputError(field, f"{p}: is a file, not a run folder")
    if not (p / "summary.json").is_file():
        what = (
            "a run folder without summary.json"
            if (p / MARKER).is_file()
            else ("not a softlanding run folder (no summary.json)")
        )
        raise InputError(field, f"{p}: {what}")
    summary = _read_json(p / "summary.json", field)
    config: dict[str, Any] = {}
    if (p / "config.json").is_file():
        config = _read_json(p / "config.json", field)
    elif isinstance(summary.get("config"), dict):
        config = summary["config"]
    elif (p / "campaign.json").is_file():
        config = _read_json(p / "campaign.json", field).get("config") or {}
    return Run(path=p, summary=summary, config=config, field=field)


# --------------------------------------------------------------------------- kinds


@dataclass(frozen=True)
class PageKind:
    """A kind of run page: ``detect(run) -> bool`` and ``build(run, page_dir) -> Page``."""

    name: str
    detect: Callable[[Run], bool]
    build: Callable[[Run, Path], Any]


PAGE_KINDS: dict[str, PageKind] = {}


def register_page_kind(
    name: str, detect: Callable[[Run], bool], build: Callable[[Run, Path], Any]
) -> PageKind:
    """Register (or replace) the page kind ``name``; later kinds are tried after earlier ones."""
    kind = PageKind(name, detect, build)
    PAGE_KINDS[name] = kind
    return kind


def kind_of(run: Run) -> str:
    """The registered kind of ``run`` (``"generic"`` when none accepts it)."""
    named = run.summary.get("report_kind")
    if isinstance(named, str) and named in PAGE_KINDS:
        return named
    for kind in PAGE_KINDS.values():
        if kind.detect(run):
            return kind.name
    return "generic"


# --------------------------------------------------------------------------- helpers


def num(value: Any) -> float | None:
    """A finite float, or None (JSON null, NaN, missing, not a number)."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    v = float(value)
    return v if math.isfinite(v) else None


def dig(obj: Any, *keys: str, default: Any = None) -> Any:
    """``obj[k1][k2]...`` or ``default`` when any level is missing."""
    for k in keys:
        if not isinstance(obj, dict) or k not in obj:
            return default
        obj = obj[k]
    return obj
