"""Export and diagnostics tasks: the per-session artifact folder, rerun and MP4."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from dynopets.config.flow import FlowParams
from dynopets.viz.config import ViewParams
from tasks.cache import stage_task


def load_sources(session: Path, raw: Path, refined: Path, edges: Path, fused: Path) -> dict:
    """Per-frame ``T_o2c`` of every source (N, 4, 4), NaN where a source has no pose.

    Returns
    -------
    d : dict
        ``frame_index``, ``t``, ``sources`` (raw, refined, rel, fused), ``levels`` (fusion level per
        frame), ``series`` (per-frame scores), ``flags`` (per-frame label).
    """
    import csv

    from dynopets.absolute.estimates import AbsoluteEstimates
    from dynopets.io.tum import read_tum
    from dynopets.relative.chain import chain_rel_pose
    from dynopets.relative.edges import RelativeEdges
    from dynopets.session import Session

    s = Session(session)
    fid, t = s.frame_ids, s.timestamps
    row = {int(f): k for k, f in enumerate(fid)}
    est = AbsoluteEstimates.load(raw / "raw.npz")
    T_raw = np.full((len(fid), 4, 4), np.nan)
    for f, T, ok in zip(est.frame_index, est.T_o2c, est.valid):
        if ok and int(f) in row:
            T_raw[row[int(f)]] = T
    z = np.load(refined / "refined" / "refined.npz")
    T_ref = np.full((len(fid), 4, 4), np.nan)
    for f, T in zip(z["frame_index"], z["T_o2c"]):
        T_ref[row[int(f)]] = T
    ed = RelativeEdges.load(edges / "edges.npz")
    first = int(np.flatnonzero(np.isfinite(T_ref[:, 0, 0]))[0])
    T_rel, _ = chain_rel_pose(ed, fid[first:], T_ref[first])
    T_rel_full = np.full((len(fid), 4, 4), np.nan)
    T_rel_full[first:] = T_rel
    tf, Tf = read_tum(fused / "fusion" / "fused_T_o2c.tum")
    T_fus = np.full((len(fid), 4, 4), np.nan)
    for ti, T in zip(tf, Tf):
        k = int(np.argmin(np.abs(t - ti)))
        if abs(t[k] - ti) < 1e-6:
            T_fus[k] = T
    levels, series = [""] * len(fid), {"prior_residual_mm": np.full(len(fid), np.nan), "box_jitter_px": np.full(len(fid), np.nan)}
    with open(fused / "fusion" / "fusion_frames.csv", newline="") as fh:
        for r in csv.DictReader(fh):
            k = row[int(r["index"])]
            levels[k] = "" if r["level"] == "reliable" else r["level"]
            for key, col in (("prior_residual_mm", "residual_mm"), ("box_jitter_px", "box_px")):
                if r.get(col):
                    series[key][k] = float(r[col])
            if r.get("anchor") == "used" and r.get("anchor_mm"):  # the depth anchor's correction of the fused pose
                series.setdefault("depth_anchor_mm", np.full(len(fid), np.nan))[k] = float(r["anchor_mm"])
    dc = refined / "refined" / "depth_check.csv"
    if dc.exists():  # the smoother's depth check: contradicted fraction of the posed model per frame
        series["depth_contradicted"] = np.full(len(fid), np.nan)
        with open(dc, newline="") as fh:
            for r in csv.DictReader(fh):
                if r["score"] and int(r["index"]) in row:
                    series["depth_contradicted"][row[int(r["index"])]] = float(r["score"])
    return {"frame_index": fid, "t": t, "sources": {"raw": T_raw, "refined": T_ref, "rel": T_rel_full, "fused": T_fus},
            "levels": levels, "series": series}


def box_size(model: Path) -> np.ndarray:
    """Tight canonical box size (m) from the CAD stage's ``bbox.json``."""
    doc = json.loads((model / "model" / "bbox.json").read_text())
    if "size_m" in doc:
        return np.asarray(doc["size_m"], dtype=np.float64)
    lo, hi = np.asarray(doc["min_m"]), np.asarray(doc["max_m"])
    return hi - lo


@stage_task("diagnostics", version="8")
def diagnostics_stage(out: Path, session: Path, raw: Path, refined: Path, edges: Path, fused: Path, model: Path,
                      flow: FlowParams, view: ViewParams, frames: Path | None = None) -> None:
    """``session.rrd`` (rerun) and ``overlay.mp4`` with every source's reprojected box.

    ``frames``: the check stage folder (its frame cache, if any, replaces PNG decoding of depth and masks).
    """
    from dynopets.metrics.session_eval import ground_truth_in_model_frame
    from dynopets.session import Session
    from dynopets.viz.annotate_log import write_diagnostics

    d = load_sources(session, raw, refined, edges, fused)
    size = box_size(model)
    sources = dict(d["sources"])
    src_kind = json.loads((raw / "absolute.json").read_text())["source"]
    T_s2o = np.loadtxt(model / "model" / "T_s2o.txt") if src_kind == "builtin" else None
    gt = ground_truth_in_model_frame(session, d["frame_index"], T_s2o)
    if gt is not None:
        sources["gt"] = gt
    write_diagnostics(Session(session, frames=frames), out / "session.rrd" if flow.write_rrd else None, out / "overlay.mp4" if flow.write_video else None,
                      sources, size, d["levels"], d["series"], every_nth=view.every_nth_frame, jpeg_quality=view.jpeg_quality,
                      video_preset=flow.video_preset, video_crf=flow.video_crf)


def stage_notes(stages: dict[str, Path | None]) -> dict[str, list[str]]:
    """What the stages said that a person should read: the smoother's depth-check note, the fusion's notes.

    Returns
    -------
    notes : dict
        ``{"smooth": [...], "fuse": [...]}`` (empty lists when a stage said nothing).
    """
    out: dict[str, list[str]] = {"smooth": [], "fuse": []}
    summ = stages["refined"] / "refined" / "summary.json"
    if summ.exists():
        note = json.loads(summ.read_text()).get("depth_check", {}).get("note", "")
        out["smooth"] = [note] if note else []
    fr = stages["fused"] / "fusion" / "fusion_report.json"
    if fr.exists():
        out["fuse"] = list(json.loads(fr.read_text()).get("notes", []))
    return out


def check_artifact_dest(dest: Path) -> None:
    """Refuse an artifact folder that would replace something that is not an earlier annotation.

    The export replaces ``dest`` as a whole. That is right for an earlier run's artifact folder (its
    ``report.json`` has ``session``, ``n_frames`` and ``timing``) or an empty folder, and would delete
    anything else (``--out .`` or ``--out ~/data``).

    Raises
    ------
    ValueError
        ``dest`` is a file, or a non-empty folder without an annotation's ``report.json``; the
        message names it and the fix.
    """
    from dynopets.io.atomic import replace_refusal

    def is_annotation(d: Path) -> bool:
        try:
            rep = json.loads((d / "report.json").read_text())
        except (OSError, ValueError):
            return False
        return isinstance(rep, dict) and {"session", "n_frames", "timing"} <= rep.keys()

    why = replace_refusal(dest, is_annotation)
    if why == "file":
        raise ValueError(f"{dest}: the artifact folder (--out) exists and is not a folder; choose another --out")
    if why == "foreign":
        raise ValueError(f"{dest}: the artifact folder (--out) is not empty and holds no earlier annotation (report.json); "
                         "it would be replaced as a whole: choose an empty or new folder")


def export_artifacts(dest: Path, session: Path, stages: dict[str, Path | None], timing: dict, params_digest: str) -> Path:
    """Assemble ``<artifacts>/<session>/`` atomically from the stage folders.

    Parameters
    ----------
    dest : Path
        Artifact folder of the session (replaced as a whole).
    stages : dict
        Stage name -> stage folder (``raw``, ``refined``, ``edges``, ``fused``, ``model``,
        ``sync`` (optional), ``diagnostics``).
    timing : dict
        Per-stage wall time and cache status of this run.
    params_digest : str

    Returns
    -------
    dest : Path
    """
    from dynopets.geometry.se3 import inv_T  # noqa: F401
    from dynopets.io.atomic import atomic_dir
    from dynopets.io.tum import format_tum
    from dynopets.metrics.session_eval import evaluate_sources, ground_truth_in_model_frame

    d = load_sources(session, stages["raw"], stages["refined"], stages["edges"], stages["fused"])
    fid, t = d["frame_index"], d["t"]
    src_kind = json.loads((stages["raw"] / "absolute.json").read_text())["source"]
    check_artifact_dest(dest)
    with atomic_dir(dest) as tmp:
        tr = tmp / "trajectories"
        tr.mkdir()
        for name, T in d["sources"].items():
            ok = np.isfinite(T).all(axis=(1, 2))
            (tr / f"{name}_T_o2c.tum").write_text(format_tum(t[ok], T[ok]))
        sync = stages.get("sync")
        n_mocap = 0
        if sync is not None:
            import csv

            T_c2m = np.full((len(fid), 4, 4), np.nan)
            with open(sync / "sync" / "camera_poses.csv", newline="") as fh:
                rows = {int(r["frame"]): r for r in csv.DictReader(fh)}
            from dynopets.geometry.se3 import tum_row_to_pose

            for k, f in enumerate(fid):
                r = rows.get(int(f))
                if r is not None and r["valid"] == "1":
                    T_c2m[k] = tum_row_to_pose([float(r[c]) for c in ("x", "y", "z", "qx", "qy", "qz", "qw")])
            T_o2m = T_c2m @ d["sources"]["fused"]
            ok = np.isfinite(T_o2m).all(axis=(1, 2))
            n_mocap = int(ok.sum())
            (tr / "fused_T_o2m.tum").write_text(format_tum(t[ok], T_o2m[ok]))
            shutil.copy(sync / "sync" / "sync.json", tmp / "sync.json")
        shutil.copy(stages["fused"] / "fusion" / "fusion_frames.csv", tmp / "edge_weights.csv")
        shutil.copy(stages["fused"] / "fusion" / "fusion_report.json", tmp / "fusion_report.json")
        shutil.copy(stages["refined"] / "refined" / "flags.csv", tmp / "absolute_flags.csv")
        # the canonical model the poses refer to (release export reads it from here; DVC dedups equal files)
        (tmp / "model").mkdir()
        for f in ("model.obj", "models_info.json", "T_s2o.txt", "cad.json"):
            if (stages["model"] / "model" / f).exists():
                shutil.copy(stages["model"] / "model" / f, tmp / "model" / f)
        for f in ("session.rrd", "overlay.mp4"):
            if (stages["diagnostics"] / f).exists():
                shutil.copy(stages["diagnostics"] / f, tmp / f)
        # the stages' own figures, which otherwise stay in the stage store
        plots = {"smoother_innovations.png": stages["refined"] / "refined" / "innovations.png",
                 "cad_before_after.png": stages["model"] / "model" / "before_after.png"}
        if sync is not None:
            plots["sync_profiles.png"] = sync / "sync" / "sync_profiles.png"
        for name, src in plots.items():
            if src.exists():
                (tmp / "plots").mkdir(exist_ok=True)
                shutil.copy(src, tmp / "plots" / name)
        refined_flags = [l.split(",")[2] for l in (stages["refined"] / "refined" / "flags.csv").read_text().splitlines()[1:]]
        from collections import Counter

        from dynopets.relative.edges import RelativeEdges

        ed = RelativeEdges.load(stages["edges"] / "edges.npz")
        report = {
            "session": Path(session).name,
            "n_frames": int(len(fid)),
            "absolute_source": src_kind,
            "params_digest": params_digest,
            "counts": {
                "absolute": dict(sorted(Counter(refined_flags).items())),
                "relative_edges": {"total": int(len(ed.i)), "rejected": int((~ed.accepted).sum()),
                                   "reasons": dict(sorted(Counter(r.split(":")[0] for r in ed.reason if r).items()))},
                "fusion_levels": dict(sorted(Counter(l or "reliable" for l in d["levels"]).items())),
                "frames_with_T_o2m": n_mocap,
            },
        }
        T_s2o = np.loadtxt(stages["model"] / "model" / "T_s2o.txt") if src_kind == "builtin" else None
        gt = ground_truth_in_model_frame(session, fid, T_s2o)
        if gt is not None:
            report["accuracy_vs"] = "simulator ground truth"
            from dynopets.absolute.symmetry import SymmetryGroup

            mi = stages["model"] / "model" / "models_info.json"
            sym = SymmetryGroup.from_models_info(mi) if mi.exists() else None
            report["accuracy_symmetry_aware"] = bool(sym is not None and not sym.trivial)
            report["accuracy"] = evaluate_sources(d["sources"], gt, sym)
        report["notes"] = stage_notes(stages)
        report["timing"] = timing  # wall times: the only non-deterministic part of the artifacts
        (tmp / "report.json").write_text(json.dumps(report, indent=2, sort_keys=False) + "\n")
    return dest
