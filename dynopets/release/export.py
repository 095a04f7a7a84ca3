"""Release export: sequences -> BOP scenes, DynOPETs HDF5, TUM, split lists and a manifest.

Layout of a release folder::

    RELEASE/
      manifest.json                      file hashes, params, code version, metrics, status
      bop/camera.json                    intrinsics of the first scene (BOP: for simulation only)
      bop/models/models_info.json        BOP model info (mm)
      bop/models/obj_XXXXXX.ply          canonical models (mm)
      bop/<split>/<scene_id:06d>/...     one scene per sequence (see dynopets.release.bop)
      bop/test_targets_bop19.json        every annotated image
      bop/scene_ids.json                 scene_id -> sequence name
      h5/<name>.h5                       DynOPETs-style ground truth
      tum/<name>/object_to_camera.tum    T_o2c of annotated frames (device clock)
      tum/<name>/camera_to_world.tum     T_c2m of frames with a camera pose
      splits/COPE_{train,test}set_list.txt, splits/UOPE_list.txt

:func:`export_sequence` writes one sequence's part (so a distributed release
can run it per worker); :func:`finalize_release` writes the shared files and
the manifest; :func:`export_release` does both in one atomic folder. A
sequence that fails is removed from the release, named in the manifest with
its reason, and the release is marked ``incomplete``.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dynopets.io.atomic import atomic_dir
from dynopets.io.tum import write_tum
from dynopets.release.bop import SceneSummary, bop_test_targets, export_bop_scene
from dynopets.release.bop_json import write_bop_json
from dynopets.release.config import ReleaseParams
from dynopets.release.errors import ReleaseError
from dynopets.release.h5 import build_h5_sequence, write_h5
from dynopets.release.manifest import build_manifest, write_manifest
from dynopets.release.model import ObjectModel, write_model_ply
from dynopets.release.sequence import SequenceAnnotation
from dynopets.release.splits import SplitEntry, cope_split, write_splits

FORMATS = ("bop", "h5", "tum")


@dataclass
class SequenceResult:
    """One exported sequence: its summary (for the manifest), BOP scene summary and model."""

    name: str
    summary: dict[str, Any]
    model: ObjectModel
    category: str
    scene: SceneSummary | None = None
    files: list[str] = field(default_factory=list)
    camera: dict[str, Any] = field(default_factory=dict)


def parse_formats(formats: str | list[str] | tuple[str, ...]) -> tuple[str, ...]:
    """Validate a format list (``"bop,h5,tum"`` or a sequence)."""
    items = [f.strip().lower() for f in (formats.split(",") if isinstance(formats, str) else formats) if f.strip()]
    bad = [f for f in items if f not in FORMATS]
    if bad or not items:
        raise ReleaseError(f"unknown export format(s) {bad or items}; choose from {', '.join(FORMATS)}")
    return tuple(f for f in FORMATS if f in items)


def export_sequence(
    seq: SequenceAnnotation,
    out: str | os.PathLike,
    scene_id: int,
    params: ReleaseParams,
    formats: tuple[str, ...] = FORMATS,
    progress: bool = False,
) -> SequenceResult:
    """Write one sequence's files into the release folder ``out``.

    Parameters
    ----------
    seq : SequenceAnnotation
    out : path
        Release folder.
    scene_id : int
        BOP scene id.
    params : ReleaseParams
    formats : tuple of str
        Subset of ``("bop", "h5", "tum")``.
    progress : bool

    Returns
    -------
    result : SequenceResult
    """
    out = Path(out)
    s = seq.sess
    name = seq.seq_name
    rgb = s.meta.sensor.rgb
    cam = {"cx": rgb.cx, "cy": rgb.cy, "fx": rgb.fx, "fy": rgb.fy, "height": rgb.height, "width": rgb.width}
    res = SequenceResult(name, {}, seq.model, seq.seq_category, camera=cam)
    if "bop" in formats:
        res.scene = export_bop_scene(seq, out / "bop", scene_id, params, progress)
        res.files.append(f"bop/{params.bop_split}/{scene_id:06d}")
    if "h5" in formats:
        sensor = s.meta.sensor
        h5 = build_h5_sequence(name, seq.T_o2c, seq.valid, s.timestamps, s.frame_ids, s.K_rgb,
                               (sensor.rgb.height, sensor.rgb.width), seq.T_c2m, seq.T_c2m_valid, seq.T_c2cb)
        write_h5(out / "h5" / f"{name}.h5", h5)
        res.files.append(f"h5/{name}.h5")
    if "tum" in formats:
        write_tum(out / "tum" / name / "object_to_camera.tum", s.timestamps[seq.valid], seq.T_o2c[seq.valid],
                  digits=params.tum_digits)
        if seq.T_c2m is not None and seq.T_c2m_valid.any():
            ok = seq.T_c2m_valid
            write_tum(out / "tum" / name / "camera_to_world.tum", s.timestamps[ok], seq.T_c2m[ok], digits=params.tum_digits)
        res.files.append(f"tum/{name}")
    res.summary = {
        "session": s.name,
        "category": seq.seq_category,
        "obj_id": seq.model.obj_id,
        "scene_id": scene_id if "bop" in formats else None,
        "n_frames": s.n_frames,
        "n_annotated": int(np.sum(seq.valid)),
        "n_camera_poses": int(np.sum(seq.T_c2m_valid)) if seq.T_c2m is not None else 0,
        "hand_eye": seq.T_c2cb is not None,
        "formats": list(formats),
    }
    if res.scene is not None and len(res.scene.visib_fract):
        res.summary["visib_fract_mean"] = float(np.mean(res.scene.visib_fract))
        res.summary["visib_fract_min"] = float(np.min(res.scene.visib_fract))
    return res


def _remove(out: Path, rels: list[str]) -> None:
    for rel in rels:
        p = out / rel
        if p.is_dir():
            shutil.rmtree(p)
        elif p.exists():
            p.unlink()


def _same_model(a: ObjectModel, b: ObjectModel) -> bool:
    return a.info == b.info and np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


def finalize_release(
    out: str | os.PathLike,
    results: list[SequenceResult],
    failed: dict[str, str],
    params: ReleaseParams,
    all_params: Any = None,
    metrics: dict[str, dict[str, Any]] | None = None,
    formats: tuple[str, ...] = FORMATS,
) -> dict[str, Any]:
    """Write models, targets, splits and the manifest for exported sequences.

    Parameters
    ----------
    out : path
    results : list of SequenceResult
    failed : dict
        Sequence name -> reason (updated in place with model conflicts).
    params : ReleaseParams
    all_params : Params or dict, optional
        Recorded in the manifest (default: the release section only).
    metrics : dict, optional
        Sequence name -> metrics dict, stored in the manifest.
    formats : tuple of str

    Returns
    -------
    manifest : dict
    """
    out = Path(out)
    models: dict[int, ObjectModel] = {}
    kept = []
    for r in sorted(results, key=lambda r: r.name):
        m = models.get(r.model.obj_id)
        if m is not None and not _same_model(m, r.model):
            failed[r.name] = (f"ReleaseError: obj_id {r.model.obj_id} already used by a different model "
                              f"({m.source}); give each object its own id")
            _remove(out, r.files)
            continue
        models[r.model.obj_id] = r.model
        kept.append(r)
    if "bop" in formats and kept:
        info = {}
        for oid, m in sorted(models.items()):
            write_model_ply(out / "bop" / "models" / f"obj_{oid:06d}.ply", m)
            info[oid] = m.info
        write_bop_json(out / "bop" / "models" / "models_info.json", info)
        scenes = [r.scene for r in kept if r.scene is not None]
        write_bop_json(out / "bop" / "test_targets_bop19.json", bop_test_targets(scenes))
        write_bop_json(out / "bop" / "scene_ids.json", {r.scene.scene_id: r.name for r in kept if r.scene is not None})
        first = min((r for r in kept if r.scene is not None), key=lambda r: r.scene.scene_id)
        _write_camera_json(out / "bop" / "camera.json", first, params)
    if kept:
        entries = [SplitEntry(r.name, r.category, r.model.obj_id) for r in kept]
        write_splits(out / "splits", cope_split(entries, params))
    seqs = {}
    for r in kept:
        seqs[r.name] = dict(r.summary, metrics=(metrics or {}).get(r.name, {}))
    manifest = build_manifest(out, seqs, failed, all_params if all_params is not None else params)
    write_manifest(out, manifest)
    return manifest


def _write_camera_json(path: Path, r: SequenceResult, params: ReleaseParams) -> None:
    import json

    from dynopets.io.atomic import atomic_write_text

    doc = dict(r.camera, depth_scale=params.bop_depth_scale_mm)
    atomic_write_text(path, json.dumps(doc, sort_keys=True, indent=2) + "\n")


def safe_name(seq: SequenceAnnotation) -> str:
    """The sequence name, or the session folder's name if the session cannot be opened."""
    try:
        return seq.seq_name
    except Exception:  # a corrupt session is reported by the export, not here
        return seq.name or Path(seq.session).name


def assign_scene_ids(seqs: list[SequenceAnnotation]) -> list[int]:
    """Scene ids: the given ones, others 1, 2, ... in name order skipping used ids; names must be unique."""
    names = [safe_name(s) for s in seqs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ReleaseError(f"sequence names {dup} appear twice; every sequence needs its own name")
    given = [s.scene_id for s in seqs if s.scene_id is not None]
    if len(set(given)) != len(given):
        raise ReleaseError(f"scene ids {sorted(given)} contain duplicates")
    used, nxt = set(given), 1
    ids: dict[str, int] = {}
    for n, s in sorted(zip(names, seqs), key=lambda x: x[0]):
        if s.scene_id is not None:
            ids[n] = s.scene_id
            continue
        while nxt in used:
            nxt += 1
        ids[n] = nxt
        used.add(nxt)
    return [ids[n] for n in names]


def export_release(
    sequences: list[SequenceAnnotation],
    out: str | os.PathLike,
    params: ReleaseParams,
    formats: tuple[str, ...] = FORMATS,
    all_params: Any = None,
    metrics: dict[str, dict[str, Any]] | None = None,
    failed: dict[str, str] | None = None,
    progress: bool = False,
) -> dict[str, Any]:
    """Export a whole release into ``out`` (built in a temporary folder, renamed when complete).

    Parameters
    ----------
    sequences : list of SequenceAnnotation
    out : path
        Release folder (replaced if it exists).
    params : ReleaseParams
    formats : tuple of str
    all_params : Params or dict, optional
        The full parameters, recorded in the manifest.
    metrics : dict, optional
        Per-sequence metrics for the manifest.
    failed : dict, optional
        Sequences that failed upstream (name -> reason); they make the release incomplete.
    progress : bool

    Returns
    -------
    manifest : dict
    """
    formats = parse_formats(formats)
    failed = dict(failed or {})
    ids = assign_scene_ids(sequences)
    results = []
    with atomic_dir(out, replaces=("manifest.json",)) as tmp:
        for seq, sid in zip(sequences, ids):
            name = safe_name(seq)
            try:
                results.append(export_sequence(seq, tmp, sid, params, formats, progress))
            except Exception as e:  # isolate: one bad sequence must not stop the release
                failed[name] = f"{type(e).__name__}: {e}"
                _remove(tmp, [f"bop/{params.bop_split}/{sid:06d}", f"h5/{name}.h5", f"tum/{name}"])
        manifest = finalize_release(tmp, results, failed, params, all_params, metrics, formats)
    return manifest
