"""``dynopets annotate`` launches the local Prefect API before the CLI's imports (dynopets/__main__.py)."""

from __future__ import annotations

import yaml

from dynopets.__main__ import start_server_early


def test_early_start_only_for_annotate_with_a_readable_params_file(tmp_path, monkeypatch):
    from tasks import _server

    calls = []
    monkeypatch.setattr(_server, "start_early", lambda: calls.append(1) or True)
    monkeypatch.delenv("DYNOPETS_CACHE_DIR", raising=False)
    pf = tmp_path / "p.yaml"
    pf.write_text(yaml.safe_dump({"flow": {"cache_dir": str(tmp_path / "c")}}))
    for argv in (["dynopets"], ["dynopets", "check", "S"], ["dynopets", "annotate", "S", "--help"],
                 ["dynopets", "annotate", "S", "--params", str(tmp_path / "missing.yaml")]):
        assert not start_server_early(argv), argv
    bad = tmp_path / "bad.yaml"
    bad.write_text("flow: [unclosed")
    assert not start_server_early(["dynopets", "annotate", "S", "--params", str(bad)])
    assert not calls
    assert start_server_early(["dynopets", "annotate", "S", "--params", str(pf)])
    import os

    assert os.environ["DYNOPETS_CACHE_DIR"] == str((tmp_path / "c").resolve()) and calls == [1]
    monkeypatch.delenv("DYNOPETS_CACHE_DIR")
    assert start_server_early(["dynopets", "annotate", f"--params={pf}", "S"]) and calls == [1, 1]


def test_annotate_exit_codes_and_messages_of_the_fast_exit(tmp_path):
    """`annotate` leaves through os._exit after every exit handler: a bad session still exits 2 with the
    message (no flow run, no traceback), and the local server it started is stopped."""
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    doc = yaml.safe_load((root / "params.yaml").read_text())
    doc["flow"]["cache_dir"] = str(tmp_path / "cache")
    pf = tmp_path / "p.yaml"
    pf.write_text(yaml.safe_dump(doc, sort_keys=False))
    r = subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(tmp_path / "nothing"), "--params", str(pf)],
                       capture_output=True, text=True, timeout=300, cwd=root)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "session.yaml: not found" in r.stderr and "Traceback" not in r.stderr, r.stderr[-2000:]
    log = next((tmp_path / "cache").rglob("server.log"), None)
    if log is not None:  # the server was up: its CPU line is written by the stop handler, which ran before the exit
        assert "dynopets: server CPU" in log.read_text()


def test_a_defective_frame_is_reported_once_without_prefect_tracebacks(tmp_path):
    """A stage that fails on a user error (an unreadable frame) exits 2 with the one-line message; Prefect's
    console does not repeat it with its tracebacks (its API handler still gets them)."""
    import subprocess
    import sys
    from pathlib import Path

    from dynopets.config import load_params
    from dynopets.sim.simulate import simulate_session

    root = Path(__file__).resolve().parents[1]
    sess = simulate_session(tmp_path / "s", load_params().sim.model_copy(update={"width": 160, "height": 120}), frames=6, seed=4,
                            object_name="mug")
    bad = sorted((sess / "rgb").iterdir())[3]
    bad.write_bytes(bad.read_bytes()[:100])
    doc = yaml.safe_load((root / "params.yaml").read_text())
    doc["flow"]["cache_dir"] = str(tmp_path / "cache")
    pf = tmp_path / "p.yaml"
    pf.write_text(yaml.safe_dump(doc, sort_keys=False))
    r = subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(sess), "--params", str(pf), "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=600, cwd=root)
    assert r.returncode == 2, r.stderr[-3000:]
    assert f"{bad.name}: frame 3: RGB image unreadable" in r.stderr, r.stderr[-3000:]
    assert "Traceback" not in r.stderr and "Task run" not in r.stderr, r.stderr[-3000:]
    assert r.stderr.count("RGB image unreadable") == 1
    assert not (tmp_path / "out").exists()  # no partial artifact folder


def test_annotate_defaults_to_one_openblas_thread_and_keeps_a_users_setting(monkeypatch):
    """Set before numpy's import (dynopets/__main__.py), for annotate only, and never over the user's value."""
    import os

    from dynopets.__main__ import blas_threads_default

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    blas_threads_default(["dynopets", "check", "S"])
    assert "OPENBLAS_NUM_THREADS" not in os.environ
    blas_threads_default(["dynopets", "annotate", "S"])
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    blas_threads_default(["dynopets", "annotate", "S"])
    assert os.environ["OPENBLAS_NUM_THREADS"] == "2"


def test_artifact_folder_is_replaced_only_if_it_is_an_earlier_annotation(tmp_path):
    """The export replaces --out as a whole: a missing or empty folder, or an earlier run's artifact folder,
    is fine; a file, or a folder holding anything else, is refused before any stage runs."""
    import json

    import pytest

    from tasks.report import check_artifact_dest

    check_artifact_dest(tmp_path / "new")
    (tmp_path / "empty").mkdir()
    check_artifact_dest(tmp_path / "empty")
    earlier = tmp_path / "earlier"
    (earlier / "trajectories").mkdir(parents=True)
    (earlier / "report.json").write_text(json.dumps({"session": "s", "n_frames": 3, "timing": {}}))
    check_artifact_dest(earlier)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    (tmp_path / "file").write_text("x")
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "report.json").write_text(json.dumps({"title": "my own report"}))
    for bad, what in ((mine, "not empty"), (tmp_path / "file", "not a folder"), (foreign, "not empty")):
        with pytest.raises(ValueError, match=what) as e:
            check_artifact_dest(bad)
        assert str(bad) in str(e.value)


def test_annotate_refuses_an_out_folder_it_would_wipe(tmp_path):
    """`annotate --out DIR` on a folder of other files exits 2 with the message and leaves the files alone."""
    import subprocess
    import sys
    from pathlib import Path

    from dynopets.config import load_params
    from dynopets.sim.simulate import simulate_session

    root = Path(__file__).resolve().parents[1]
    sess = simulate_session(tmp_path / "s", load_params().sim.model_copy(update={"width": 160, "height": 120}), frames=6, seed=4,
                            object_name="mug")
    doc = yaml.safe_load((root / "params.yaml").read_text())
    doc["flow"]["cache_dir"] = str(tmp_path / "cache")
    pf = tmp_path / "p.yaml"
    pf.write_text(yaml.safe_dump(doc, sort_keys=False))
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    r = subprocess.run([sys.executable, "-m", "dynopets", "annotate", str(sess), "--params", str(pf), "--out", str(mine)],
                       capture_output=True, text=True, timeout=600, cwd=root)
    assert r.returncode == 2, r.stderr[-3000:]
    assert "holds no earlier annotation" in " ".join(r.stderr.split()) and "Traceback" not in r.stderr, r.stderr[-3000:]
    assert (mine / "notes.txt").read_text() == "keep me" and sorted(p.name for p in mine.iterdir()) == ["notes.txt"]
    assert not (tmp_path / "cache" / "store").exists()  # refused before any stage ran
