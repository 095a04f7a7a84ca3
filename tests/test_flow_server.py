"""The early-started local Prefect API (tasks/_server.py): template database, seeding, lifetime."""

from __future__ import annotations

import os
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# a flow run through the CLI's path: start_early before Prefect is imported, wait, run, report
_SCRIPT = """
import os, sys
from tasks import _server
assert _server.start_early()
from prefect import flow, task

@task
def plus(x):
    return x + 1

@flow(name="server-probe")
def probe():
    return plus.submit(1).result()

calls = []

def steps():  # endless: wait() must stop running them once the server answers
    import time
    while True:
        yield lambda: (calls.append(1), time.sleep(0.01))

_server.wait(while_waiting=steps())
assert calls, "work while waiting was not run"
print("PID", _server._server["proc"].pid, "URL", os.environ["PREFECT_API_URL"], flush=True)
assert probe() == 2
if len(sys.argv) > 1:
    import time
    time.sleep(600)
"""


def _env(cache: Path, tpl: Path) -> dict:
    env = {k: v for k, v in os.environ.items() if not k.startswith("PREFECT_")}
    env.update(DYNOPETS_CACHE_DIR=str(cache), DYNOPETS_PREFECT_TEMPLATE_DIR=str(tpl), PYTHONPATH=str(ROOT))
    return env


def _rows(db: Path, table: str) -> int:
    with sqlite3.connect(db) as c:
        return int(c.execute(f"select count(*) from {table}").fetchone()[0])


def _port_open(url: str) -> bool:
    host, port = url.split("//")[1].split("/")[0].split(":")
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex((host, int(port))) == 0


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie (exited, not yet reaped by its parent) counts as gone
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def _run(cache: Path, tpl: Path) -> str:
    r = subprocess.run([sys.executable, "-c", _SCRIPT], env=_env(cache, tpl), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return next(line for line in r.stdout.splitlines() if line.startswith("PID"))


@pytest.mark.slow
def test_template_once_then_seeded_homes_and_server_stopped(tmp_path):
    tpl = tmp_path / "tpl"
    out1 = _run(tmp_path / "c1", tpl)
    templates = list(tpl.glob("prefect-*.db"))
    assert len(templates) == 1, "the first fresh home must leave a template"
    # the template holds the migrated schema and block types, but no flow run of the first process
    assert _rows(templates[0], "alembic_version") == 1
    assert _rows(templates[0], "block_type") > 0
    assert _rows(templates[0], "flow_run") == 0
    home1 = tmp_path / "c1" / "prefect-home" / "prefect.db"
    assert _rows(home1, "flow_run") == 1, "the flow run must be recorded by the local server"
    _, pid, _, url = out1.split()
    assert not _alive(int(pid)) and not _port_open(url), "the server must stop with the process"
    # a second fresh home is a copy of the template (same schema version), then records its own run
    mtime = templates[0].stat().st_mtime_ns
    _run(tmp_path / "c2", tpl)
    home2 = tmp_path / "c2" / "prefect-home" / "prefect.db"
    with sqlite3.connect(home2) as a, sqlite3.connect(templates[0]) as b:
        q = "select version_num from alembic_version"
        assert a.execute(q).fetchall() == b.execute(q).fetchall()
    assert _rows(home2, "flow_run") == 1
    assert templates[0].stat().st_mtime_ns == mtime, "the template is written once"
    assert sorted(x.name for x in tpl.iterdir()) == [templates[0].name], "seeding must not leave journal files"
    for home in (home1, home2):  # migrated by the first server, seeded from the template: both marked
        assert _server_mod().is_migrated(home)


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="parent-death signal is Linux-only")
def test_server_dies_with_a_killed_parent(tmp_path):
    proc = subprocess.Popen([sys.executable, "-c", _SCRIPT, "hang"], env=_env(tmp_path / "c", tmp_path / "tpl"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert line.startswith("PID"), proc.stderr.read()[-3000:] if proc.poll() is not None else line
        pid = int(line.split()[1])
        assert _alive(pid)
    finally:
        proc.send_signal(signal.SIGKILL)  # only the parent: atexit handlers do not run
        proc.wait()
    deadline = time.time() + 30
    while time.time() < deadline and _alive(pid):
        time.sleep(0.2)
    assert not _alive(pid), "the server outlived its parent"


def test_seed_home_copies_template_and_never_overwrites(tmp_path, monkeypatch):
    from tasks import _server

    tpl_dir, home = tmp_path / "tpl", tmp_path / "home"
    home.mkdir()
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.delenv("PREFECT_API_DATABASE_CONNECTION_URL", raising=False)
    monkeypatch.setenv("PREFECT_HOME", str(home))
    monkeypatch.setenv("DYNOPETS_PREFECT_TEMPLATE_DIR", str(tpl_dir))
    tpl = _server.template_path()
    assert not _server.seed_home(), "no template yet: nothing to seed"
    tpl.parent.mkdir(parents=True)
    with sqlite3.connect(tpl) as c:
        c.execute("create table alembic_version (version_num text)")
        c.execute("insert into alembic_version values ('abc')")
    assert _server.seed_home()
    assert _rows(home / "prefect.db", "alembic_version") == 1
    with sqlite3.connect(home / "prefect.db") as c:
        c.execute("insert into alembic_version values ('mine')")
    assert not _server.seed_home(), "an existing home database is never replaced"
    assert _rows(home / "prefect.db", "alembic_version") == 2
    # with an explicit API URL or another database nothing is touched
    (home / "prefect.db").unlink()
    monkeypatch.setenv("PREFECT_API_URL", "http://127.0.0.1:1/api")
    assert not _server.seed_home() and not (home / "prefect.db").exists()


def test_migration_check_skipped_only_on_a_marked_home_of_this_version(tmp_path, monkeypatch):
    from importlib.metadata import version

    from tasks import _server

    db = tmp_path / "home" / "prefect.db"
    db.parent.mkdir()
    flags = ("PREFECT_API_DATABASE_MIGRATE_ON_START", "PREFECT_API_BLOCKS_REGISTER_ON_START",
             "PREFECT_SERVER_MEMOIZE_BLOCK_AUTO_REGISTRATION")
    base = {"PATH": "/bin"}
    assert not any(f in _server.server_env(db, base) for f in flags), "no database yet: the server must migrate"
    db.write_bytes(b"")
    assert not any(f in _server.server_env(db, base) for f in flags), "an unmarked home must be migrated"
    (db.parent / ".dynopets-migrated").write_text("0.0.1\n")
    assert not any(f in _server.server_env(db, base) for f in flags), "a home of another Prefect version must be migrated"
    _server._mark_migrated(db)
    assert (db.parent / ".dynopets-migrated").read_text().strip() == version("prefect")
    env = _server.server_env(db, base)
    assert all(env[f] == "false" for f in flags)
    assert env["PREFECT_SERVER_UI_ENABLED"] == "false" and env["PATH"] == "/bin"
    assert _server.server_env(db, {**base, flags[0]: "true"})[flags[0]] == "true", "a user setting wins"


def _server_mod():
    from tasks import _server

    return _server
