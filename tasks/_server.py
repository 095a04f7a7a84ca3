"""Fast start of the local Prefect API server of a ``dynopets annotate`` process.

Without ``PREFECT_API_URL`` a flow run starts Prefect's ephemeral API server: a
subprocess serving the SQLite database ``$PREFECT_HOME/prefect.db``, started
when the flow begins, after the client process has imported the whole server
package to launch it. On a fresh ``PREFECT_HOME`` the server first runs every
Alembic migration and registers the block types. Those costs were most of the
fixed start-up of ``dynopets annotate`` (figures in ``docs/flow.md``). This
module removes them without changing what the flow does or records:

1. **A migrated template database, once per machine.** The first server that
   migrates a fresh home leaves a consistent copy of it (SQLite backup API,
   taken as soon as it is healthy, before any flow run exists) at
   ``$DYNOPETS_PREFECT_TEMPLATE_DIR/prefect-<version>.db`` (default
   ``$XDG_CACHE_HOME/dynopets``, i.e. ``~/.cache/dynopets``). Every later fresh
   home is seeded from it (:func:`seed_home`, called by :func:`tasks._env.apply`),
   so its server finds the schema up to date. The copy is keyed by the installed
   Prefect version; a damaged or missing one only means Prefect migrates as
   before. Each cache folder still has its own database.
2. **Start it first, wait for it last.** :func:`start_early` (the CLI calls it
   before importing the pipeline) launches the local server exactly as Prefect's
   ephemeral mode does (``python -m uvicorn --factory
   prefect.server.api.server:create_app`` with ``PREFECT__SERVER_EPHEMERAL=1``:
   only the services an ephemeral server runs) on a free port of 127.0.0.1, and
   exports its URL as ``PREFECT_API_URL``, the documented way to point Prefect
   at an API. The server boots on the other core while this process imports the
   pipeline; :func:`wait` blocks until it answers ``/api/health``, and the flow
   run reports to it exactly as it would to an ephemeral server. It is stopped
   at exit (and, on Linux, when this process dies).

3. **No migration check on a home known to be migrated.** A home seeded from
   the template, or one whose server already migrated it, gets the marker
   ``$PREFECT_HOME/.dynopets-migrated`` holding the Prefect version. A server
   started on a marked home of the same version skips Alembic's upgrade check
   and the block-type registration (Prefect's documented settings
   ``PREFECT_API_DATABASE_MIGRATE_ON_START`` and
   ``PREFECT_API_BLOCKS_REGISTER_ON_START``): both are no-ops there, and cost
   about 1 s of the server's boot. Another Prefect version migrates as before.

Nothing here runs when ``PREFECT_API_URL`` is already set (a ``prefect server
start`` of your own, Prefect Cloud, or the release flow's shared API) or when
``PREFECT_API_DATABASE_CONNECTION_URL`` is set.
"""

from __future__ import annotations

import atexit
import os
import socket
import sqlite3
import subprocess
import sys
import time
import urllib.request
import uuid
from collections.abc import Callable, Iterable
from contextlib import closing
from importlib.metadata import version
from pathlib import Path

_unmigrated: set[Path] = set()  # fresh home databases this process found without a template
_server: dict = {}  # the early-started server: proc, url, log, db
_SERVICES_OFF = ("SCHEDULER", "LATE_RUNS", "FOREMAN", "CANCELLATION_CLEANUP", "PAUSE_EXPIRATIONS", "REPOSSESSOR",
                 "CLEANUP_RECONCILER", "TRIGGERS")  # TRIGGERS: automations, which a private per-run server never has


def _home_db() -> Path | None:
    """The SQLite file of the local server, or None when this module must not touch it."""
    if os.environ.get("PREFECT_API_URL") or os.environ.get("PREFECT_API_DATABASE_CONNECTION_URL"):
        return None
    home = os.environ.get("PREFECT_HOME")
    return Path(home) / "prefect.db" if home else None


def template_path() -> Path:
    """Where the migrated template database of the installed Prefect version lives."""
    root = os.environ.get("DYNOPETS_PREFECT_TEMPLATE_DIR")
    if not root:
        root = str(Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "dynopets")
    return Path(root) / f"prefect-{version('prefect')}.db"


def _copy_db(src: Path, dst: Path, rollback_journal: bool = False) -> None:
    """Consistent copy of a (possibly live) SQLite database, published atomically at ``dst``.

    ``rollback_journal``: store the copy in rollback-journal mode, so that reading it (seeding) leaves
    no ``-wal``/``-shm`` files next to it (Prefect switches its own database to WAL when it connects).
    """
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.name}.{uuid.uuid4().hex}.tmp")
    try:
        with closing(sqlite3.connect(f"file:{src}?mode=ro", uri=True)) as s, closing(sqlite3.connect(tmp)) as d:
            s.backup(d)
            if rollback_journal:
                d.execute("PRAGMA journal_mode=DELETE")
        os.replace(tmp, dst)
    finally:
        tmp.unlink(missing_ok=True)


def _marker(db: Path) -> Path:
    return db.parent / ".dynopets-migrated"


def _mark_migrated(db: Path) -> None:
    """Record that ``db`` holds this Prefect version's schema and block types (atomic, best effort)."""
    m = _marker(db)
    tmp = m.with_name(f"{m.name}.{uuid.uuid4().hex}.tmp")
    try:
        tmp.write_text(version("prefect") + "\n")
        os.replace(tmp, m)
    except OSError:  # read-only home: the next server only checks the migrations again
        tmp.unlink(missing_ok=True)


def is_migrated(db: Path) -> bool:
    """True if ``db`` was seeded from this version's template or migrated by a server of this version."""
    try:
        return db.exists() and _marker(db).read_text().strip() == version("prefect")
    except OSError:
        return False


def server_env(db: Path, base: dict[str, str] | None = None) -> dict[str, str]:
    """Environment of the private local server on the home database ``db``.

    UI, analytics and the services below are always off; the migration settings keep a value the user set.
    """
    env = dict(os.environ if base is None else base, PREFECT_SERVER_UI_ENABLED="false", PREFECT_SERVER_ANALYTICS_ENABLED="false",
               PREFECT_UI_ENABLED="0", PREFECT__SERVER_EPHEMERAL="1", PREFECT__SERVER_FINAL="1")  # as Prefect's ephemeral server
    # the services Prefect's ephemeral server does not run either (nothing here is scheduled, deployed,
    # paused or run by workers), and the automation triggers (no automation exists on a private server);
    # it keeps the event, task-run-recorder and log services
    env.update({f"PREFECT_SERVER_SERVICES_{name}_ENABLED": "false" for name in _SERVICES_OFF})
    if is_migrated(db):
        env.setdefault("PREFECT_API_DATABASE_MIGRATE_ON_START", "false")
        env.setdefault("PREFECT_API_BLOCKS_REGISTER_ON_START", "false")
        # with registration off, the memo check around it would still import every installed Prefect
        # collection first (prefect-dask pulls in dask.distributed): 0.6 s of the server's boot
        env.setdefault("PREFECT_SERVER_MEMOIZE_BLOCK_AUTO_REGISTRATION", "false")
    return env


def seed_home() -> bool:
    """Seed a fresh ``PREFECT_HOME`` from the template; True if it was seeded."""
    db = _home_db()
    if db is None or db.exists():
        return False
    tpl = template_path()
    if tpl.exists():
        try:
            _copy_db(tpl, db)
            _mark_migrated(db)
            return True
        except (sqlite3.Error, OSError):  # a damaged template: Prefect migrates from scratch
            pass
    _unmigrated.add(db)
    return False


def save_template(db: Path | None = None) -> None:
    """After a server migrated a fresh home (no template yet), keep a copy of it as the template.

    Only a database that was fresh when this process started is copied (it then holds the schema
    and block types, no flow runs), once per machine and Prefect version.
    """
    db = _home_db() if db is None else db
    if db is None or db not in _unmigrated or not db.exists():
        return
    tpl = template_path()
    if tpl.exists():
        return
    try:
        _copy_db(db, tpl, rollback_journal=True)
    except (sqlite3.Error, OSError):  # read-only cache folder etc.: only the speed-up is lost
        pass


def _free_port() -> int:
    with closing(socket.socket(socket.AF_INET, socket.SOCK_STREAM)) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _die_with_parent() -> None:  # pragma: no cover  (runs in the child between fork and exec)
    try:
        import ctypes
        import signal

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:  # noqa: BLE001  (not Linux: the atexit handler still stops it)
        pass


def _COMMAND(port: int) -> list[str]:
    """The command Prefect's own ephemeral server runs (``SubprocessASGIServer``): uvicorn on ``create_app``.

    ``prefect server start`` serves the same app but first imports Prefect's whole CLI (0.3-0.5 s).
    """
    import importlib.util

    spec = importlib.util.find_spec("prefect")
    app_dir = str(Path(spec.origin).parent.parent) if spec is not None and spec.origin else "."
    return [sys.executable, "-m", "uvicorn", "--app-dir", app_dir, "--factory", "prefect.server.api.server:create_app",
            "--host", "127.0.0.1", "--port", str(port), "--log-level", "error", "--lifespan", "on"]


def _launch() -> None:
    port = _free_port()
    url = f"http://127.0.0.1:{port}/api"
    env = server_env(_server["db"])
    log = Path(os.environ["PREFECT_HOME"]) / "server.log"
    with open(log, "ab") as fh:
        # its own session: a terminal's Ctrl-C goes to the foreground process group, and a server stopped by it
        # would leave the flow, interrupted too, unable to record its run as crashed (a connection-refused
        # traceback instead of the interrupt); it is stopped at exit, or when this process dies
        proc = subprocess.Popen(_COMMAND(port),
                                env=env, stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True,
                                preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
    _server.update(proc=proc, url=url, log=log, started=time.monotonic())


def _stop() -> None:
    proc = _server.get("proc")
    if proc is not None and proc.poll() is None:
        try:  # the server's own CPU time, for the record (docs/flow.md)
            import psutil

            t = psutil.Process(proc.pid).cpu_times()
            with open(_server["log"], "a") as fh:
                fh.write(f"dynopets: server CPU user {t.user:.2f} s, system {t.system:.2f} s, "
                         f"alive {time.monotonic() - _server['started']:.1f} s\n")
        except Exception:  # noqa: BLE001
            pass
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def start_early() -> bool:
    """Launch the local API server now and export ``PREFECT_API_URL``; call before importing Prefect.

    Returns False (and does nothing) when an API URL is already set, another database is
    configured, or Prefect is already imported (its settings are then fixed): the flow run then
    starts Prefect's own ephemeral server as usual.
    """
    if _server or "prefect" in sys.modules:
        return False
    import tasks  # noqa: F401  (PREFECT_HOME etc.; seeds a fresh home)

    db = _home_db()
    if db is None:
        return False
    _server["db"] = db
    _launch()
    atexit.register(_stop)
    os.environ["PREFECT_API_URL"] = _server["url"]
    return True


def wait(while_waiting: Iterable[Callable[[], object]] = ()) -> None:
    """Block until the server of :func:`start_early` is healthy (no-op if none was started).

    ``while_waiting``: steps run one by one between health polls, only as long as the server is
    not up yet (work the run needs anyway, done while this process would otherwise idle); the
    remaining ones are skipped.

    Raises
    ------
    RuntimeError
        The server exited or did not answer within ``PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS``
        (default 180 s here), with the tail of its log ``$PREFECT_HOME/server.log``.
    """
    if not _server or _server.get("healthy"):
        return
    timeout = float(os.environ.get("PREFECT_SERVER_EPHEMERAL_STARTUP_TIMEOUT_SECONDS", "180"))
    proc = _server["proc"]
    direct = urllib.request.build_opener(urllib.request.ProxyHandler({}))  # 127.0.0.1: never through a proxy
    steps = iter(while_waiting)
    while proc.poll() is None:  # (Prefect already read the URL: a server that exited is not relaunched elsewhere)
        step = next(steps, None)
        if step is not None:
            step()
        try:
            with direct.open(f"{_server['url']}/health", timeout=2) as r:
                if r.status == 200:
                    _server["healthy"] = True
                    save_template(_server["db"])
                    if not is_migrated(_server["db"]):  # it migrated the home on start (a server that fails to does not answer)
                        _mark_migrated(_server["db"])
                    return
        except OSError:
            pass
        if time.monotonic() - _server["started"] > timeout:
            break
        if step is None:
            time.sleep(0.05)
    tail = "\n".join(_server["log"].read_text(errors="replace").splitlines()[-15:])
    raise RuntimeError(f"the local Prefect API server ({_server['url']}) did not start (exit code {proc.poll()}); "
                       f"its log {_server['log']} ends with:\n{tail}")
