"""``annotate_session``: one flow run per capture session.

check -> CAD model -> (clock sync + T_c2m, when Mocap and a calibration exist)
-> absolute (import or built-in) -> smooth -> tracks -> relative edges -> fuse
-> diagnostics (rerun + MP4) -> export (``<artifacts>/<session>/``).

Depth-to-RGB registration runs inside the stages that read depth (it is a
vectorised warp of a few ms per frame), and mask flags are read from the
session's ``masks/flags.json`` written by ``dynopets import-masks``.
"""

from __future__ import annotations

import time
from pathlib import Path

from prefect import flow
from prefect.task_runners import ThreadPoolTaskRunner

from dynopets.config import load_params, params_digest
from dynopets.session import load_meta
from tasks.absolute import absolute_stage, smooth_stage
from tasks.cache import stage_timing
from tasks.cad import cad_stage
from tasks.calib import handeye_stage, sync_stage
from tasks.fusion import fuse_stage
from tasks.relative import edges_stage, tracks_stage
from tasks.report import diagnostics_stage, export_artifacts
from tasks.session import check_stage


def _run_name() -> str:
    from prefect.runtime import flow_run

    return f"annotate-{Path(flow_run.parameters['session']).name}"


def _source(choice: str, imported: str | None, name: str) -> str:
    if choice == "auto":
        return name if imported is not None else "builtin"
    return choice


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
    meta = load_meta(session)
    if meta.object is None:
        raise ValueError(f"{session}/session.yaml: no object block; annotate needs the object and its scan")
    store = Path(P.flow.cache_dir).resolve() / "store"
    dest = Path(out) if out is not None else Path(P.flow.artifacts_dir) / meta.name
    t_start = time.perf_counter()
    timing: dict[str, dict] = {}

    def run(name: str, fut):
        t0 = time.perf_counter()
        folder = fut.result()
        compute = stage_timing(folder)
        timing[name] = {"wall_s": round(time.perf_counter() - t0, 3), "compute_s": None if compute is None else round(compute, 3)}
        return folder

    obj = meta.object
    run("check", check_stage.submit(store=store, session=session, params=P.check))
    cad_f = cad_stage.submit(store=store, scan=session / obj.scan, category=obj.category.value, name=obj.name,
                             obj_id=obj.id, units=obj.scan_units.value, params=P.cad)
    abs_src = _source(P.flow.absolute_source, meta.estimates.foundationpose, "foundationpose")
    trk_src = _source(P.flow.tracks_source, meta.estimates.cotracker, "cotracker")
    trk_f = tracks_stage.submit(store=store, session=session, source=trk_src, params=P.relative)
    sync_f = None
    if calibration is None and calibration_session is not None:
        calibration = run("handeye", handeye_stage.submit(store=store, calib_session=Path(calibration_session).resolve(), params=P.calib, seed=P.seed))
    if calibration is not None and meta.mocap is not None:
        sync_f = sync_stage.submit(store=store, session=session, calibration=Path(calibration).resolve(), params=P.calib, seed=P.seed)
    model = run("cad", cad_f)
    raw_f = absolute_stage.submit(store=store, session=session, source=abs_src, model=model if abs_src == "builtin" else None, params=P.absolute)
    tracks = run("tracks", trk_f)
    edges_f = edges_stage.submit(store=store, session=session, tracks=tracks, params=P.relative, seed=P.seed)
    raw = run("absolute", raw_f)
    refined = run("smooth", smooth_stage.submit(store=store, session=session, raw=raw, model=model, obj_id=obj.id,
                                                  params=P.absolute))
    edges = run("edges", edges_f)
    fused = run("fuse", fuse_stage.submit(store=store, session=session, refined=refined, edges=edges, model=model, obj_id=obj.id,
                                         params=P.fusion))
    diag_f = diagnostics_stage.submit(store=store, session=session, raw=raw, refined=refined, edges=edges, fused=fused,
                                      model=model, flow=P.flow, view=P.view)
    sync = run("sync", sync_f) if sync_f is not None else None
    diag = run("diagnostics", diag_f)
    timing["total"] = {"wall_s": round(time.perf_counter() - t_start, 3)}
    stages = {"raw": raw, "refined": refined, "edges": edges, "fused": fused, "model": model, "sync": sync, "diagnostics": diag}
    # the digest covers every parameter that affects results (not where caches and artifacts live)
    P_results = P.model_copy(update={"flow": P.flow.model_copy(update={"cache_dir": "", "artifacts_dir": ""})})
    return export_artifacts(dest, session, stages, timing, params_digest(P_results))


def run_annotate(session: Path, out: Path | None = None, params_file: Path | None = None, calibration: Path | None = None,
                 calibration_session: Path | None = None) -> Path:
    """:func:`annotate_session` on a task runner of ``flow.task_threads`` threads (the CLI's entry point)."""
    P = load_params(params_file)
    fl = annotate_session.with_options(task_runner=ThreadPoolTaskRunner(max_workers=P.flow.task_threads))
    return fl(session=session, out=out, params_file=params_file, calibration=calibration, calibration_session=calibration_session)

