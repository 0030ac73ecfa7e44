"""Every fenced Python and shell block of README.md and docs/*.md runs (headless), in order,
one document at a time in a fresh folder; the output files a guide lists are the files its
runs write.

Rules for the documents (checked here):

* every fence names its language (``python``, ``bash``, ``toml``, ``text``): nothing hides as
  an unlabelled block;
* ``python`` and ``bash`` blocks run, and must succeed, unless the line before the fence is
  ``<!-- docs-test: fragment: REASON -->`` (a fragment: it needs a cluster, it is the CI's own
  command, ...); a fragment without a reason is an error;
* long runs use reduced settings, stated in the block itself (``--runs 16``, 250 Hz);
* ``toml`` blocks must parse.

Runs share one persistent compilation cache (``SOFTLANDING_CACHE``) so that a program compiled
by one block is reused by the next (the quadrotor examples fly the same settings).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FENCE = re.compile(
    r"(?:^<!--\s*docs-test:\s*(?P<mark>[^\n]*?)\s*-->\n)?^```(?P<lang>[^\n`]*)\n(?P<body>.*?)^```",
    re.S | re.M,
)
LANGS = {"python", "bash", "toml", "text"}


def blocks(path: Path) -> list[tuple[str, str, str | None]]:
    """``(language, body, docs-test mark)`` of every fenced block of ``path``, in order."""
    return [
        (m.group("lang").strip(), m.group("body"), m.group("mark"))
        for m in FENCE.finditer(path.read_text())
    ]


def test_every_fence_is_labelled_and_every_fragment_says_why():
    for doc in DOCS:
        for lang, body, mark in blocks(doc):
            assert lang in LANGS, f"{doc.name}: fence '{lang}' before {body[:60]!r}"
            if mark is not None:
                assert re.fullmatch(r"fragment: \S.*", mark), f"{doc.name}: bad mark {mark!r}"
                assert lang in ("python", "bash"), f"{doc.name}: only code is a fragment"
            if lang == "toml":
                tomllib.loads(body)


def _env(cache: Path) -> dict[str, str]:
    venv_bin = str(Path(sys.executable).parent)
    return {
        **os.environ,
        "PATH": venv_bin + os.pathsep + os.environ.get("PATH", ""),
        "MPLBACKEND": "Agg",
        "SOFTLANDING_CACHE": str(cache),
        "PYTHONUNBUFFERED": "1",
    }


def _listed_outputs(doc: Path) -> set[str]:
    """File and folder names a guide's Outputs section lists first on a bullet or row."""
    text = doc.read_text()
    m = re.search(r"^## Outputs[^\n]*\n(.*?)(?=^## )", text, re.S | re.M)
    if not m:
        return set()
    names = re.findall(r"^(?:\*|\|) `([A-Za-z_./*]+)`", m.group(1), re.M)
    return {n.split("/")[0] + ("/" if "/" in n else "") for n in names}


#: the run folder whose files each guide's Outputs section describes (written by its blocks)
OUTPUT_FOLDERS = {
    "lunar.md": "runs/nominal",
    "quadrotor.md": "runs/quad",
    "montecarlo.md": "runs/mc_lunar",
    "divert.md": "runs/divert",
}


@pytest.mark.docs_run  # `make test-docs`: ~40 CPU-minutes of CLI runs, too long for `make test`
@pytest.mark.parametrize("doc", DOCS, ids=[d.name for d in DOCS])
def test_the_blocks_of_a_document_run(doc: Path, tmp_path: Path, tmp_path_factory):
    cache = tmp_path_factory.getbasetemp() / "docs_cache"
    cache.mkdir(exist_ok=True)
    work = tmp_path / "work"
    work.mkdir()
    (work / "examples").symlink_to(ROOT / "examples")
    ran = 0
    for i, (lang, body, mark) in enumerate(blocks(doc)):
        if lang not in ("python", "bash") or mark is not None:
            continue
        script = tmp_path / f"block_{i}.{'py' if lang == 'python' else 'sh'}"
        script.write_text(body if lang == "python" else "set -euo pipefail\n" + body)
        cmd = [sys.executable, str(script)] if lang == "python" else ["bash", str(script)]
        res = subprocess.run(
            cmd, cwd=work, env=_env(cache), capture_output=True, text=True, check=False
        )
        assert res.returncode == 0, (
            f"{doc.name} block {i} ({lang}) failed with {res.returncode}:\n{body}\n"
            f"--- stdout\n{res.stdout[-3000:]}\n--- stderr\n{res.stderr[-3000:]}"
        )
        ran += 1
    listed = _listed_outputs(doc)
    folder = OUTPUT_FOLDERS.get(doc.name)
    if folder is not None:
        assert listed, f"{doc.name}: no Outputs section found"
        written = {p.name + ("/" if p.is_dir() else "") for p in (work / folder).iterdir()}
        written.discard(".softlanding-run")
        assert listed == written, (
            f"{doc.name} lists {sorted(listed)}, {folder} has {sorted(written)}"
        )
    runnable = [1 for lang, _, mark in blocks(doc) if lang in ("python", "bash") and mark is None]
    assert ran == len(runnable)  # every unmarked code block ran (a doc of fragments runs none)
