"""Run folders appear whole or not at all."""

import os
from pathlib import Path

import pytest

from softlanding.core.errors import InputError
from softlanding.io.run_folder import MARKER, RunFolder, check_out_dir


def test_success_replaces_an_earlier_run_folder(tmp_path: Path):
    out = tmp_path / "run"
    with RunFolder(out) as tmp:
        (tmp / "old.txt").write_text("old")
    assert (out / MARKER).is_file()
    with RunFolder(out) as tmp:
        (tmp / "summary.json").write_text("{}")
        (tmp / "figures" / "a.png").write_bytes(b"png")
    assert (out / "summary.json").exists()
    assert not (out / "old.txt").exists()
    assert (out / "figures" / "a.png").is_file()
    assert [p.name for p in tmp_path.iterdir()] == ["run"]


def test_run_folder_follows_the_umask(tmp_path: Path):
    mask = os.umask(0o022)
    try:
        with RunFolder(tmp_path / "run"):
            pass
    finally:
        os.umask(mask)
    assert (tmp_path / "run").stat().st_mode & 0o777 == 0o755


def test_empty_directory_is_used(tmp_path: Path):
    out = tmp_path / "empty"
    out.mkdir()
    with RunFolder(out) as tmp:
        (tmp / "summary.json").write_text("{}")
    assert (out / "summary.json").exists()
    assert not (out / "figures").exists()  # nothing drawn, no empty figures folder


def test_foreign_paths_are_refused_untouched(tmp_path: Path, monkeypatch):
    data = tmp_path / "mydata"
    data.mkdir()
    (data / "thesis.txt").write_text("precious")
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    cases = {
        str(data): "not a softlanding run folder",
        ".": "current directory",
        "": "not empty",
        str(tmp_path): "current directory or one of its parents",
        str(a_file): "is a file",
        str(a_file / "sub"): "cannot be created",
    }
    for path, words in cases.items():
        with pytest.raises(InputError) as err:
            check_out_dir(path)
        assert err.value.field == "--out"
        assert (words if words != "not empty" else "folder path") in str(err.value), path
        assert "\n" not in str(err.value)
        with pytest.raises(InputError), RunFolder(path):
            pass
    assert (data / "thesis.txt").read_text() == "precious"
    assert a_file.read_text() == "x"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "mydata", "work"]
    assert list(work.iterdir()) == []


def test_unwritable_location_is_refused(tmp_path: Path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        # root ignores permissions: then use a pseudo file system that refuses new folders
        target = ro / "run" if not os.access(ro, os.W_OK) else Path("/proc/softlanding_out")
        if not target.parent.is_dir():
            pytest.skip("no read-only location to probe on this machine")
        with pytest.raises(InputError, match="cannot be written"):
            check_out_dir(target)
    finally:
        ro.chmod(0o700)


def test_failure_leaves_nothing(tmp_path: Path):
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), RunFolder(out) as tmp:
        (tmp / "summary.json").write_text("{}")
        raise RuntimeError("boom")
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
