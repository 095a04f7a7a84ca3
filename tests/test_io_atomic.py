"""Atomic folders never replace a user's folder that is not an earlier output of the same writer."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from dynopets.io.atomic import atomic_dir

ROOT = Path(__file__).resolve().parents[1]


def _build(dest: Path, replaces: tuple[str, ...], marker: str = "out.json") -> None:
    with atomic_dir(dest, replaces=replaces) as tmp:
        (tmp / marker).write_text("{}")


def test_replaces_only_missing_empty_or_earlier_outputs(tmp_path):
    _build(tmp_path / "new", ("out.json",))  # missing
    (tmp_path / "empty").mkdir()
    _build(tmp_path / "empty", ("out.json",))
    _build(tmp_path / "new", ("out.json",))  # an earlier output of the same writer
    assert sorted(p.name for p in (tmp_path / "new").iterdir()) == ["out.json"]
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    (tmp_path / "file").write_text("x")
    for bad, what in ((mine, "not empty"), (tmp_path / "file", "not a folder")):
        with pytest.raises(FileExistsError, match=what) as e:
            _build(bad, ("out.json",))
        assert str(bad) in str(e.value)
    assert (mine / "notes.txt").read_text() == "keep me"
    assert not list(tmp_path.glob(".*.partial"))  # refused before any work
    _build(mine, ())  # no names: the old behaviour, for folders this code owns (stage store, masks)
    assert sorted(p.name for p in mine.iterdir()) == ["out.json"]


def test_simulate_refuses_a_folder_of_other_files(tmp_path):
    """`dynopets simulate OUT` on a folder of other files exits 2 with the folder named and deletes nothing."""
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    r = subprocess.run([sys.executable, "-m", "dynopets", "simulate", str(mine), "--frames", "4"], capture_output=True,
                       text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 2, r.stdout[-2000:] + r.stderr[-2000:]
    text = " ".join((r.stdout + r.stderr).split())
    assert str(mine) in text and "not empty" in text and "Traceback" not in text, text[-2000:]
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
