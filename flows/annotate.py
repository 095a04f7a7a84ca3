"""``annotate_session``: one flow run per capture session.

check -> CAD model -> (clock sync + T_c2m, when Mocap and a calibration exist)
-> absolute (import or built-in) -> smooth -> tracks -> relative edges -> fuse
-> diagnostics (rerun + MP4) -> export (``<artifacts>/<session>/``).

Depth-to-RGB registration runs inside the stages that read depth (it is a
vectorised warp of a few ms per frame), and mask flags are read from the
session's ``masks/flags.json`` written by ``dynopets import-masks``.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any, Callable

from prefect import flow
from prefect.futures import as_completed
from prefect.logging.handlers import PrefectConsoleHandler
from prefect.task_runners import ThreadPoolTaskRunner

from dynopets.config import load_params, params_digest
from dynopets.session import load_meta
from tasks.absolute import absolute_stage, smooth_stage
from tasks.cache import stage_timing
from tasks.cad import cad_stage
from tasks.calib import handeye_stage, sync_stage
from tasks.fusion import fuse_stage
from tasks.relative import edges_stage, tracks_stage
from tasks.report import check_artifact_dest, diagnostics_stage, export_artifacts
from tasks.session import check_stage

log = logging.getLogger(__name__)


def _run_name() -> str:
    from prefect.runtime import flow_run

    return f"annotate-{Path(flow_run.parameters['session']).name}"


def _since_process_start() -> float | None:
    """Seconds from this process's creation to now (interpreter, imports, Prefect start-up), or None."""
    try:
        import psutil

        return round(time.time() - psutil.Process().create_time(), 3)
    except Exception:  # noqa: BLE001  (only a figure of the timing block)
        return None


def _source(choice: str, imported: str | None, name: str) -> str:
    if choice == "auto":
        return name if imported is not None else "builtin"
    return choice


#: called as ``listener(stage, folder)`` each time a stage of a run is done (the CLI prints its progress lines)
STAGE_DONE: list[Callable[[str, Path], None]] = []


@flow(name="annotate_session", flow_run_name=_run_name, task_runner=ThreadPoolTaskRunner(max_workers=2), log_prints=True)
def annotate_session(session: Path, out: Path | None = None, params_file: Path | None = None, calibration: Path | None = None,
                     calibration_session: Path | None = None) -> Path:
    """Annotate one capture session; returns its artifact folder.

    Parameters
    ----------
    session : Path
        Session folder.
    out : Path, optional
        Artifact folder (default ``<flow.artifacts_dir>/<session name>``).
    params_file : Path, optional
        ``params.yaml`` (default: the project's).
    calibration : Path, optional
        Hand-eye result (``dynopets calibrate session``); without it no ``T_o2m`` is produced.
    calibration_session : Path, optional
        A calibration session of the same rig: the hand-eye is computed (cached) by the flow.
    """
    session = Path(session).resolve()
    P = load_params(params_file)
    meta = _annotatable_meta(session)
    first = first_stages(session, P, meta)
    store = first["check"]["store"]
    dest = _artifact_dest(out, P, meta)
    check_artifact_dest(dest)  # before any stage runs: the export replaces it as a whole
    t_start = time.perf_counter()
    since_process_start = _since_process_start()
    timing: dict[str, dict] = {}

    def record(name: str, fut, t0: float) -> Path:
        folder = fut.result()
        compute = stage_timing(folder)
        timing[name] = {"wall_s": round(time.perf_counter() - t0, 3), "compute_s": None if compute is None else round(compute, 3)}
        for listener in STAGE_DONE:
            listener(name, folder)
        return folder

    def run(name: str, fut) -> Path:
        return record(name, fut, time.perf_counter())

    obj = meta.object
    abs_src, trk_src = _sources(P, meta)
    check_f = check_stage.submit(**first["check"])
    # the CAD stage reads only the scan, so it overlaps the check (which decodes every frame), and so do
    # the imports of poses and tracks (they read no frame); the built-in estimator and tracker, and
    # everything else that reads the session's frames, wait for the check to pass
    cad_f = cad_stage.submit(**first["cad"])
    trk_f = tracks_stage.submit(**first["tracks"]) if "tracks" in first else None
    raw_f = absolute_stage.submit(**first["absolute"]) if "absolute" in first else None  # the built-in one needs CAD
    frames = run("check", check_f)  # its folder holds the decoded frame cache (check.frame_cache)
    if trk_f is None:
        trk_f = tracks_stage.submit(store=store, session=session, source=trk_src, params=P.relative)
    sync_f = None
    if calibration is None and calibration_session is not None:
        calibration = run("handeye", handeye_stage.submit(store=store, calib_session=Path(calibration_session).resolve(), params=P.calib, seed=P.seed))
    if calibration is not None and meta.mocap is not None:
        sync_f = sync_stage.submit(store=store, session=session, calibration=Path(calibration).resolve(), params=P.calib, seed=P.seed)
    # event-driven until fusion: each stage is submitted as soon as its inputs are there
    # (e.g. edges right after the tracks, while CAD -> absolute -> smooth is still running)
    futs = {"cad": cad_f, "tracks": trk_f}
    if raw_f is not None:
        futs["absolute"] = raw_f
    done: dict[str, Path] = {}
    t0 = time.perf_counter()
    while futs:
        f = next(as_completed(list(futs.values())))
        name = next(k for k, v in futs.items() if v is f)
        del futs[name]
        done[name] = record(name, f, t0)  # waited: since the previous stage of this loop finished
        t0 = time.perf_counter()
        if name == "cad" and abs_src == "builtin":
            futs["absolute"] = absolute_stage.submit(store=store, session=session, source=abs_src, model=done["cad"], params=P.absolute)
        if name == "tracks":
            futs["edges"] = edges_stage.submit(store=store, session=session, tracks=done["tracks"], params=P.relative, seed=P.seed,
                                               frames=frames)
        if name in ("cad", "absolute") and "cad" in done and "absolute" in done:
            futs["smooth"] = smooth_stage.submit(store=store, session=session, raw=done["absolute"], model=done["cad"], obj_id=obj.id,
                                                 params=P.absolute, frames=frames)
    model, raw, refined, edges = done["cad"], done["absolute"], done["smooth"], done["edges"]
    fused = run("fuse", fuse_stage.submit(store=store, session=session, refined=refined, edges=edges, model=model, obj_id=obj.id,
                                         params=P.fusion, frames=frames))
    diag_f = diagnostics_stage.submit(store=store, session=session, raw=raw, refined=refined, edges=edges, fused=fused,
                                      model=model, flow=P.flow, view=P.view, frames=frames)
    sync = run("sync", sync_f) if sync_f is not None else None
    diag = run("diagnostics", diag_f)
    timing["total"] = {"wall_s": round(time.perf_counter() - t_start, 3), "flow_started_after_s": since_process_start}
    stages = {"raw": raw, "refined": refined, "edges": edges, "fused": fused, "model": model, "sync": sync, "diagnostics": diag}
    # the digest covers every parameter that affects results (not where caches and artifacts live, nor the frame cache)
    P_results = P.model_copy(update={"flow": P.flow.model_copy(update={"cache_dir": "", "artifacts_dir": ""}),
                                     "check": P.check.model_copy(update={"frame_cache": True})})
    return export_artifacts(dest, session, stages, timing, params_digest(P_results))


def _annotatable_meta(session: Path) -> Any:
    """The session's meta (:func:`load_meta`), which must have the object block annotate needs."""
    meta = load_meta(session)
    if meta.object is None:
        raise ValueError(f"{session}/session.yaml: no object block; annotate needs the object and its scan")
    return meta


def _artifact_dest(out: Path | None, P: Any, meta: Any) -> Path:
    """The run's artifact folder: ``out``, else ``<flow.artifacts_dir>/<session name>``."""
    return Path(out) if out is not None else Path(P.flow.artifacts_dir) / meta.name


def _sources(P: Any, meta: Any) -> tuple[str, str]:
    """The absolute-pose and track sources of this run (``flow.*_source`` against what the session has)."""
    return (_source(P.flow.absolute_source, meta.estimates.foundationpose, "foundationpose"),
            _source(P.flow.tracks_source, meta.estimates.cotracker, "cotracker"))


def first_stages(session: Path, P: Any, meta: Any) -> dict[str, dict[str, Any]]:
    """Task arguments of the stages that need nothing but the session and read none of its frames:
    ``check``, ``cad``, and ``tracks`` / ``absolute`` when they are imports.

    Parameters
    ----------
    session : Path
        Resolved session folder.
    P : Params
    meta : SessionMeta
        With an object block.

    Returns
    -------
    kwargs : dict
        Stage name -> keyword arguments of its task (``store`` included).
    """
    store = Path(P.flow.cache_dir).resolve() / "store"
    obj = meta.object
    out = {"check": dict(store=store, session=session, params=P.check),
           "cad": dict(store=store, scan=session / obj.scan, category=obj.category.value, name=obj.name, obj_id=obj.id,
                       units=obj.scan_units.value, params=P.cad)}
    abs_src, trk_src = _sources(P, meta)
    if trk_src != "builtin":
        out["tracks"] = dict(store=store, session=session, source=trk_src, params=P.relative)
    if abs_src != "builtin":
        out["absolute"] = dict(store=store, session=session, source=abs_src, model=None, params=P.absolute)
    return out


def _prebuild(session: Path, P: Any) -> threading.Thread | None:
    """Build the check stage's folder (then the imports of tracks and poses, 0.3 s) on a daemon thread
    while the local server boots.

    The check decodes every frame (its folder keeps them: the frame cache), about 3 s on a 500-frame
    640x480 session, the longest stage before the graph fans out, and the server's boot leaves a
    core idle for about that long. The folder lands in the same content-addressed store under the
    key the flow computes, so the flow's task finds it complete (or waits for it:
    :func:`tasks.cache.stage_task` builds a folder once per process) and shows as cached; its
    compute time is still the one recorded in the folder. Pre-building the CAD stage as well was
    no faster (it slowed the server's boot as much as it saved). Any error is left to the flow's
    own task, which runs the check again and reports it.

    Returns
    -------
    thread : Thread or None
        None when the session cannot even be read (the flow reports why).
    """
    try:
        first = first_stages(session, P, _annotatable_meta(session))
    except Exception:  # noqa: BLE001  (the flow reports a bad session)
        return None

    def build() -> None:
        for name, task in (("check", check_stage), ("tracks", tracks_stage), ("absolute", absolute_stage)):
            if name in first:
                try:
                    task.fn(**first[name])
                except Exception as e:  # noqa: BLE001  (the flow's task runs the stage again and fails with it)
                    log.debug("pre-building %s failed (%s); the flow runs it", name, e)
                    return

    th = threading.Thread(target=build, name="prebuild", daemon=True)
    th.start()
    return th


def _warm_up() -> list:
    """Imports the run needs anyway, to do while the local Prefect server boots (this thread idles then).

    The stages' heavier libraries, in the order the critical path needs them, so that later stages
    do not import on the critical path.
    """
    import importlib

    mods = ["dynopets.relative.build", "dynopets.relative.parallel", "dynopets.fusion.run",
            "dynopets.viz.annotate_log", "imageio.v2", "dynopets.absolute.smoother", "dynopets.absolute.outputs",
            "dynopets.cad.canonicalize", "matplotlib.pyplot"]
    return [lambda m=m: importlib.import_module(m) for m in mods]


class _RunErrors(logging.Filter):
    """Passes every record but the ERROR ones of Prefect's flow- and task-run loggers."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not (record.levelno >= logging.ERROR and record.name.startswith(("prefect.flow_runs", "prefect.task_runs")))


def quiet_run_errors_on_the_console() -> None:
    """Drop the ERROR records of Prefect's flow- and task-run loggers from its console handler.

    A failing stage made Prefect print the same exception three times with two full tracebacks (about
    90 lines for one unreadable frame) before the command's own one-line ``error:`` message. The
    command reports every error itself: a user error (``ValueError`` and friends) as that message,
    anything else as the exception's traceback when it leaves the command. Prefect's API handler
    is untouched, so a Prefect UI still shows the failed run with its traceback.
    """
    for handler in logging.getLogger().handlers:
        if isinstance(handler, PrefectConsoleHandler) and not any(isinstance(f, _RunErrors) for f in handler.filters):
            handler.addFilter(_RunErrors())


def run_annotate(session: Path, out: Path | None = None, params_file: Path | None = None, calibration: Path | None = None,
                 calibration_session: Path | None = None) -> Path:
    """:func:`annotate_session` on a task runner of ``flow.task_threads`` threads (the CLI's entry point).

    Joins the local Prefect server start the CLI began early (:mod:`tasks._server`), if any, and
    meanwhile pre-builds the first stages (:func:`_prebuild`) and imports the later ones' libraries.
    """
    from tasks import _server

    quiet_run_errors_on_the_console()
    P = load_params(params_file)
    root = Path(session).resolve()
    meta = _annotatable_meta(root)  # a session that cannot be read fails here, not in a flow run
    check_artifact_dest(_artifact_dest(out, P, meta))  # and so does a bad --out
    _prebuild(root, P)
    _server.wait(while_waiting=_warm_up())
    fl = annotate_session.with_options(task_runner=ThreadPoolTaskRunner(max_workers=P.flow.task_threads))
    return fl(session=session, out=out, params_file=params_file, calibration=calibration, calibration_session=calibration_session)

