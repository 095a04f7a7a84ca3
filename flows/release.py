"""``release``: map the per-session annotation over many sessions, then export one release.

Each session is a Prefect task that runs ``dynopets annotate`` (the ``annotate_session``
flow) in a child process. One process per session bounds memory (everything a session
allocated, including Open3D / GTSAM native memory, is returned when it exits; an optional
hard cap kills it) and isolates crashes: a failed session is retried (Prefect task
retries), then reported, and the others carry on. The release is exported from the
sessions that succeeded and marked incomplete (``failed`` in the manifest) otherwise.

One Prefect API serves the whole run: the children get the release flow's API URL in
``PREFECT_API_URL`` (the URL of ``PREFECT_API_URL`` if set, else of the ephemeral server the
release flow itself started), so no session starts its own ephemeral API server (10-20 s of
fixed cost per session on a loaded 2-core machine). :func:`prefect_api` starts that server
*before* the flow and the Dask cluster, so Dask workers share it too.

Task runners: ``threads`` (default; the work is in child processes, so threads give real
parallelism), ``processes`` (Prefect's ``ProcessPoolTaskRunner``) or ``dask``
(``prefect_dask.DaskTaskRunner`` on a ``LocalCluster`` of ``workers`` single-threaded
processes, or an existing cluster at ``dask_address``; on a multi-machine cluster the
session folders, the output folder and the stage store must be on a shared filesystem).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from prefect import flow, task
from prefect.task_runners import ThreadPoolTaskRunner

ROOT = Path(__file__).resolve().parents[1]


def _tail(path: Path, n: int = 12) -> str:
    try:
        lines = [l for l in path.read_text(errors="replace").splitlines() if l.strip()]
    except OSError:
        return ""
    return "\n".join(lines[-n:])


@contextmanager
def prefect_api(timeout_s: int = 180) -> Iterator[str]:
    """One Prefect API server for a whole release run (yields its URL).

    If ``PREFECT_API_URL`` is set (a ``prefect server start`` reachable from every machine of a
    Dask cluster), it is used as is. Otherwise a local API server (Prefect's ephemeral server,
    SQLite under ``PREFECT_HOME``) is started once, ``PREFECT_API_URL`` is exported (Dask workers
    and session processes started later inherit it) and the server is stopped on exit.
    """
    url = os.environ.get("PREFECT_API_URL")
    if url:
        yield url
        return
    import tasks._env  # noqa: F401  (PREFECT_HOME etc.)
    from prefect.server.api.server import SubprocessASGIServer
    from prefect.settings import PREFECT_API_URL, temporary_settings
    from tasks import _server

    _server.seed_home()
    srv = SubprocessASGIServer()
    srv.start(timeout=timeout_s)
    _server.save_template()
    os.environ["PREFECT_API_URL"] = srv.api_url
    try:
        with temporary_settings(updates={PREFECT_API_URL: srv.api_url}):
            yield srv.api_url
    finally:
        os.environ.pop("PREFECT_API_URL", None)
        srv.stop()


def _current_api_url() -> str | None:
    """The API URL this flow run reports to (a running ephemeral server included)."""
    try:
        from prefect.client.orchestration import get_client

        with get_client(sync_client=True) as c:
            return str(c.api_url).rstrip("/")
    except Exception:  # noqa: BLE001  (no API: children fall back to their own ephemeral server)
        return None


@task(name="annotate-session", retries=1, retry_delay_seconds=0, task_run_name="annotate-{session.name}")
def annotate_task(session: Path, dest: Path, params_file: Path | None, calibration: Path | None,
                  cache_dir: Path, mem_limit_mb: float = 0.0, api_url: str | None = None,
                  workdir: Path | None = None) -> dict:
    """Annotate one session in a child process.

    ``api_url``: the Prefect API the child reports to (shared by all sessions); None: the child
    starts its own ephemeral server (slow). ``workdir``: the child's working directory (the
    release run's, so relative paths of ``params.yaml`` such as ``flow.cache_dir`` mean the same
    on every Dask worker; it must exist there, i.e. be on the shared filesystem).

    Returns ``{"session", "artifact", "wall_s", "flow_s", "overhead_s", "peak_rss_mb", "n_frames"}``:
    ``flow_s`` is the flow's own wall time (``report.json`` timing), ``overhead_s = wall_s - flow_s``
    the fixed cost of the session process (interpreter, imports, flow run creation, export).

    Raises
    ------
    RuntimeError
        Naming the session, the exit code and the last lines of its log (``<dest>.log``).
    """
    import psutil

    dest.parent.mkdir(parents=True, exist_ok=True)
    log = dest.parent / f"{dest.name}.log"
    cmd = [sys.executable, "-m", "dynopets", "annotate", str(session), "--out", str(dest)]
    if params_file is not None:
        cmd += ["--params", str(params_file)]
    if calibration is not None:
        cmd += ["--calibration", str(calibration)]
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["DYNOPETS_CACHE_DIR"] = str(cache_dir)
    # one Prefect home per session: if a child does start an ephemeral server, it must not share a SQLite file
    env["PREFECT_HOME"] = str(cache_dir / "prefect-home" / f"release-{session.name}")
    if api_url:
        env["PREFECT_API_URL"] = api_url
    else:
        env.pop("PREFECT_API_URL", None)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    t0, peak, killed = time.perf_counter(), 0.0, False
    with open(log, "wb") as fh:
        cwd = Path(workdir) if workdir is not None else Path.cwd()
        if not cwd.is_dir():
            raise RuntimeError(f"{session}: working directory {cwd} of the release run does not exist on this worker; "
                               "run the release from a folder on the shared filesystem")
        proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT, env=env, cwd=cwd)
        ps = psutil.Process(proc.pid)
        while proc.poll() is None:
            try:
                rss = sum(p.memory_info().rss for p in [ps, *ps.children(recursive=True)]) / 2**20
            except psutil.Error:
                rss = 0.0
            peak = max(peak, rss)
            if mem_limit_mb > 0 and rss > mem_limit_mb:
                killed = True
                for p in [*ps.children(recursive=True), ps]:
                    try:
                        p.kill()
                    except psutil.Error:
                        pass
            time.sleep(0.25)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        why = f"memory {peak:.0f} MB > limit {mem_limit_mb:.0f} MB" if killed else f"exit code {proc.returncode}"
        raise RuntimeError(f"{session}: annotate failed ({why}); log {log}:\n{_tail(log)}")
    flow_s, n_frames = None, None
    try:
        rep = json.loads((dest / "report.json").read_text())
        flow_s = rep.get("timing", {}).get("total", {}).get("wall_s")
        n_frames = rep.get("n_frames")
    except (OSError, ValueError, AttributeError):
        pass
    over = None if flow_s is None else round(wall - float(flow_s), 2)
    return {"session": session.name, "artifact": str(dest), "wall_s": round(wall, 2), "flow_s": flow_s,
            "overhead_s": over, "peak_rss_mb": round(peak, 1), "n_frames": n_frames}


def make_task_runner(runner: str = "threads", workers: int = 2, dask_address: str | None = None):
    """The task runner for ``release``: ``threads`` | ``processes`` | ``dask``."""
    if runner == "threads":
        return ThreadPoolTaskRunner(max_workers=workers)
    if runner == "processes":
        from prefect.task_runners import ProcessPoolTaskRunner

        return ProcessPoolTaskRunner(max_workers=workers)
    if runner == "dask":
        from prefect_dask import DaskTaskRunner

        if dask_address:
            return DaskTaskRunner(address=dask_address)
        return DaskTaskRunner(cluster_class="distributed.LocalCluster",
                              cluster_kwargs={"n_workers": workers, "threads_per_worker": 1, "processes": True,
                                              "dashboard_address": ":0"})
    raise ValueError(f"unknown task runner {runner!r}: use threads, processes or dask")


@flow(name="release", log_prints=True)
def release(sessions: list[Path], out: Path, params_file: Path | None = None, calibration: Path | None = None,
            mem_limit_mb: float = 0.0, export: bool = True) -> dict:
    """Annotate ``sessions`` in parallel, then export ``<out>/release``.

    Parameters
    ----------
    sessions : list of Path
        Capture session folders.
    out : Path
        ``<out>/annotations/<name>/`` per session and ``<out>/release/``.
    params_file : Path, optional
    calibration : Path, optional
        Hand-eye result (enables ``T_o2m`` and camera poses in the release).
    mem_limit_mb : float
        Kill (and fail) a session whose process tree exceeds this RSS; 0 = no cap.
    export : bool
        Also export the release.

    Returns
    -------
    summary : dict
        ``{"sessions": {name: {...}}, "failed": {name: reason}, "release": path or None, "status"}``.
    """
    from dynopets.config import load_params

    P = load_params(params_file)
    out = Path(out).resolve()
    cache = Path(os.environ.get("DYNOPETS_CACHE_DIR", P.flow.cache_dir)).resolve()
    pf = None if params_file is None else Path(params_file).resolve()
    cal = None if calibration is None else Path(calibration).resolve()
    api = os.environ.get("PREFECT_API_URL") or _current_api_url()
    futs = {Path(s).name: annotate_task.submit(Path(s).resolve(), out / "annotations" / Path(s).name, pf, cal, cache,
                                               mem_limit_mb, api, Path.cwd())
            for s in sessions}
    done, failed = {}, {}
    for name, f in futs.items():
        r = f.result(raise_on_failure=False)
        if isinstance(r, BaseException):
            failed[name] = f"annotate: {r}"
            print(f"FAILED {name}: {r}")
        else:
            done[name] = r
    summary = {"sessions": done, "failed": failed, "release": None, "status": "complete" if not failed else "incomplete"}
    if export:
        man = export_release_from_artifacts([Path(s).resolve() for s in sessions if Path(s).name in done],
                                            out / "annotations", out / "release", P, failed)
        summary["release"] = str(out / "release")
        summary["status"] = man["status"]
        summary["failed"] = {f["sequence"]: f["reason"] for f in man["failed"]}
    return summary


def export_release_from_artifacts(sessions: list[Path], annotations: Path, dest: Path, P, failed: dict[str, str]) -> dict:
    """Export the annotated sessions (model and poses from their artifact folders); ``failed`` marks it incomplete."""
    from dynopets.dataset.reports import session_metrics
    from dynopets.dataset.spec import camera_poses_tum
    from dynopets.io.atomic import atomic_write_text
    from dynopets.release.export import export_release
    from dynopets.release.inputs import sequence_from_files

    seqs, metrics, failed = [], {}, dict(failed)
    for s in sessions:
        art = annotations / s.name
        try:
            cam = camera_poses_tum(art)
            cam_file = None
            if cam is not None:
                cam_file = art.parent / f"{s.name}.T_c2m.tum"
                atomic_write_text(cam_file, cam)
            seqs.append(sequence_from_files(s, art / "trajectories" / "fused_T_o2c.tum", art / "model", P.release, cam_file))
            metrics[seqs[-1].seq_name] = session_metrics(art)
        except (ValueError, OSError) as e:
            failed[s.name] = f"export input: {e}"
    return export_release(seqs, dest, P.release, all_params=P, metrics=metrics, failed=failed)
