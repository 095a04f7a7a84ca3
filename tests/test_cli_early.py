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
