"""Write a canonicalisation result as one output folder, atomically.

Layout (docs/cad.md, "Outputs")::

    DIR/
      model.obj, model.mtl, model_texture.<ext>   canonical mesh, frame o, metres, texture kept
      model_nocs.obj, model_nocs.mtl              NOCS copy: box diagonal 1, centred at 0 (NOCS colour = p + 0.5)
      models_info.json                            BOP entry {"<obj_id>": {...}} in mm
      bbox.json                                   tight canonical box (3D IoU)
      T_s2o.txt                                   4x4, scan frame (metres) -> o
      cad.json                                    full record: units, cleaning, rule, decisions, override, symmetries
      before_after.png                            scan before / after with axes
      cad.rrd                                     rerun recording (optional)

Everything is built in a temporary sibling folder and renamed into place, so
a failure leaves no partial folder. Apart from ``cad.rrd``, the files are
byte-identical for identical input and parameters.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from dynopets.cad.bbox import box_corners
from dynopets.cad.canonicalize import CanonResult
from dynopets.cad.config import CadParams
from dynopets.cad.mesh import write_obj
from dynopets.config.params import params_digest
from dynopets.io.atomic import atomic_dir

FORMAT = "dynopets-cad-1"


def _r(x, nd: int = 9):
    """Round floats recursively (stable JSON)."""
    if isinstance(x, dict):
        return {k: _r(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_r(v, nd) for v in x]
    if isinstance(x, np.ndarray):
        return _r(x.tolist(), nd)
    if isinstance(x, (float, np.floating)):
        v = round(float(x), nd)
        return 0.0 if v == 0 else v
    if isinstance(x, np.integer):
        return int(x)
    return x


def dumps(obj) -> str:
    """JSON with lists of numbers on one line (readable matrices), stable key order as built."""
    def enc(x, ind):
        pad = " " * ind
        if isinstance(x, dict):
            if not x:
                return "{}"
            items = [f"{pad} {json.dumps(k)}: {enc(v, ind + 1)}" for k, v in x.items()]
            return "{\n" + ",\n".join(items) + "\n" + pad + "}"
        if isinstance(x, list):
            if all(not isinstance(v, (dict, list)) for v in x) or all(
                    isinstance(v, list) and all(not isinstance(w, (dict, list)) for w in v) for v in x):
                return json.dumps(x)
            return "[\n" + ",\n".join(f"{pad} {enc(v, ind + 1)}" for v in x) + "\n" + pad + "]"
        return json.dumps(x)
    return enc(obj, 0) + "\n"


def models_info_entry(res: CanonResult) -> dict:
    """BOP ``models_info.json`` entry (mm): diameter, min/size per axis, symmetries.

    ``symmetries_discrete`` holds flattened row-major 4x4 matrices with the
    translation in mm; ``symmetries_continuous`` holds ``axis`` and ``offset`` (mm).
    Keys without symmetries are omitted, as in BOP.
    """
    mm = 1000.0
    e = {"diameter": res.diameter_m * mm}
    for i, a in enumerate("xyz"):
        e[f"min_{a}"] = res.bbox_lo[i] * mm
        e[f"size_{a}"] = res.size_m[i] * mm
    if res.symmetries.continuous:
        e["symmetries_continuous"] = [{"axis": c["axis"], "offset": [v * mm for v in c["offset"]]}
                                      for c in res.symmetries.continuous]
    if res.symmetries.discrete:
        out = []
        for S in res.symmetries.discrete:
            S = S.copy()
            S[:3, 3] *= mm
            out.append(S.ravel().tolist())
        e["symmetries_discrete"] = out
    return _r(e, 6)


def record(res: CanonResult, p: CadParams, source_sha256: str | None = None) -> dict:
    """The ``cad.json`` record (metres unless a key says mm)."""
    sym = res.symmetries
    return _r({
        "format": FORMAT,
        "name": res.name,
        "obj_id": res.obj_id,
        "category": res.category,
        "source": res.raw.source,
        "source_sha256": source_sha256,
        "units": res.clean.units,
        "units_reason": res.clean.units_reason,
        "unit_to_m": res.clean.unit_to_m,
        "cleaning": {k: v for k, v in vars(res.clean).items() if k not in ("units", "units_reason", "unit_to_m")},
        "rule": res.frame.rule,
        "decisions": res.frame.decisions,
        "R_auto": res.R_auto,
        "override": res.override,
        "T_s2o": res.T_s2o,
        "bbox": {"lo_m": res.bbox_lo, "hi_m": res.bbox_hi, "size_m": res.size_m},
        "diameter_m": res.diameter_m,
        "nocs_scale": res.nocs_scale,
        "symmetries": {
            "tol_mean_m": sym.tol_m, "tol_p95_m": sym.tol_p95_m, "tol_p99_m": sym.tol_p99_m,
            "continuous": sym.continuous,
            "discrete": [S for S in sym.discrete],
            "discrete_mean_m": sym.discrete_residual_m,
            "texture_consistent": sym.texture_consistent,
            "tested": sym.tested,
        },
        "mesh": {"vertices": len(res.mesh.vertices), "triangles": len(res.mesh.triangles),
                 "textured": res.mesh.textured, "vertex_colors": res.mesh.vertex_colors is not None},
        "params_sha256": params_digest(p),
    })


def bbox_record(res: CanonResult) -> dict:
    """Tight canonical box: the axis-aligned box of the vertices in frame ``o`` (metres and mm)."""
    c = box_corners(res.bbox_lo, res.bbox_hi)
    return _r({"frame": "o", "definition": "axis-aligned box of the canonical mesh vertices; centre = origin",
               "lo_m": res.bbox_lo, "hi_m": res.bbox_hi, "size_m": res.size_m,
               "corners_m": c, "corner_order": "index bits (x, y, z): 0 = lo, 1 = hi",
               "size_mm": res.size_m * 1000.0})


def write_outputs(res: CanonResult, out: str | os.PathLike, p: CadParams, rrd: bool = True,
                  source_path: str | os.PathLike | None = None) -> Path:
    """Write the output folder of one object atomically.

    Parameters
    ----------
    res : CanonResult
    out : path
        Output folder (replaced if it exists).
    p : CadParams
    rrd : bool
        Also write ``cad.rrd`` (rerun).
    source_path : path, optional
        Raw scan file; its sha256 goes into ``cad.json``.

    Returns
    -------
    out : Path
    """
    from dynopets.cad.figures import before_after_png

    sha = None
    if source_path is not None and Path(source_path).is_file():
        sha = hashlib.sha256(Path(source_path).read_bytes()).hexdigest()
    out = Path(out)
    with atomic_dir(out, replaces=("models_info.json", "model.obj")) as tmp:
        write_obj(res.mesh, tmp / "model.obj", "model")
        nocs = replace(res.mesh, vertices=res.mesh.vertices * res.nocs_scale)
        write_obj(nocs, tmp / "model_nocs.obj", "model_nocs", texture_name="model_texture")
        dump = lambda name, obj: (tmp / name).write_text(dumps(obj), encoding="utf-8")  # noqa: E731
        dump("models_info.json", {str(res.obj_id): models_info_entry(res)})
        dump("bbox.json", bbox_record(res))
        dump("cad.json", record(res, p, sha))
        (tmp / "T_s2o.txt").write_text("\n".join(" ".join(f"{v:.12f}" for v in row) for row in res.T_s2o) + "\n")
        before_after_png(res, tmp / "before_after.png", p.png_points, p.seed)
        if rrd:
            from dynopets.viz.cad import log_cad

            log_cad(res, tmp / "cad.rrd")
    return out


def read_record(folder: str | os.PathLike) -> dict:
    """Read ``cad.json`` of an output folder (raises CadError if it is not one)."""
    from dynopets.cad.errors import CadError

    f = Path(folder) / "cad.json"
    if not f.exists():
        raise CadError(f"{folder}: not a cad output folder (no cad.json); create one with `dynopets cad canonicalize`")
    doc = json.loads(f.read_text(encoding="utf-8"))
    if doc.get("format") != FORMAT:
        raise CadError(f"{f}: unknown format {doc.get('format')!r} (expected {FORMAT})")
    return doc
