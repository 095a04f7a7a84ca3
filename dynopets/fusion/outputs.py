"""Fusion artifacts, each written atomically.

``OUT/``:

* ``fused_T_o2c.tum`` - fused trajectory (TUM ``t tx ty tz qx qy qz qw``, ``T_o2c``, metres);
* ``fusion_frames.csv`` - per frame: input flag, final weight level and information, who
  decided it and why, the scores (mm, deg, px), and the depth anchor where one was tried
  (``used`` or why not, its correction of the fused pose in mm / deg, ICP fitness and RMSE);
* ``fusion_cov.npz`` - ``frame_index`` (N,), ``t`` (N,), ``cov`` (N, 6, 6) marginal
  covariance in ``[omega, v]`` of the left camera-frame perturbation of ``T_o2c``
  (= GTSAM node tangent of ``X = T_c2o``), rad^2 / m^2;
* ``fusion_report.json`` - rounds (LM iterations, errors), final error, thresholds,
  counts, every decision with its reasons, the depth anchors (tried, used, why not), overrides (file, sha256, frames), inputs.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from dynopets.config.base import Section

from dynopets.fusion.fuse import LEVELS, FusionResult
from dynopets.io.atomic import atomic_write_bytes, atomic_write_text
from dynopets.io.tum import write_tum

FRAMES_CSV_COLUMNS = [
    "index", "t", "input_flag", "level", "information", "source", "decided_round",
    "residual_mm", "residual_deg", "residual_whitened", "chain_mm", "chain_deg", "chain_support",
    "chain_sigma_mm", "chain_sigma_deg",
    "box_px", "box_support", "reasons",
    "anchor", "anchor_mm", "anchor_deg", "anchor_fitness", "anchor_rmse_mm",
]


def file_sha256(path: str | os.PathLike) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _num(x: float, fmt: str = "{:.4f}") -> str:
    return "" if not np.isfinite(x) else fmt.format(float(x))


def frames_csv_text(r: FusionResult) -> str:
    """The per-frame table as CSV text (reasons quoted)."""
    s = r.scores
    lines = [",".join(FRAMES_CSV_COLUMNS)]
    anchor = {a.frame: a for a in r.anchors}
    for k in range(len(r.frame_index)):
        why = r.reasons[k].replace('"', "'")
        a = anchor.get(int(r.frame_index[k]))
        acol = ['""', "", "", "", ""] if a is None else [
            '"used"' if a.used else '"' + ("not used: " + a.reason).replace('"', "'") + '"',
            _num(a.correction_mm), _num(a.correction_deg), _num(a.fitness), _num(a.rmse_mm)]
        lines.append(",".join([
            str(int(r.frame_index[k])), f"{r.t[k]:.9f}", r.input_flag[k], r.level[k], f"{r.information[k]:.6g}",
            r.source[k], str(int(r.decided_round[k])),
            _num(s.residual_mm[k]), _num(s.residual_deg[k]), _num(s.residual_whitened[k]),
            _num(s.chain_mm[k]), _num(s.chain_deg[k]), _num(s.chain_support[k], "{:.0f}"),
            _num(np.nan if s.chain_sigma_mm is None else s.chain_sigma_mm[k]),
            _num(np.nan if s.chain_sigma_deg is None else s.chain_sigma_deg[k]),
            _num(s.box_px[k]), _num(s.box_support[k], "{:.0f}"), f'"{why}"', *acol,
        ]))
    return "\n".join(lines) + "\n"


def report_dict(r: FusionResult, params: Section | None = None, inputs: dict | None = None) -> dict:
    """The JSON report as a dict (see module docstring)."""
    from dynopets.config.params import params_digest  # lazy: the root model imports this area's config

    level_counts = {lv: int(sum(1 for x in r.level if x == lv)) for lv in LEVELS}
    src = sorted(set(r.source) - {""})
    return {
        "format_version": 1,
        "n_frames": int(len(r.frame_index)),
        "n_with_absolute": int(r.has_abs.sum()),
        "converged": bool(r.converged),
        "n_rounds": len(r.rounds),
        "lm_iterations_total": int(sum(x["lm_iterations"] for x in r.rounds if x.get("solved"))),
        "final_error": r.rounds[-1]["final_error"] if r.rounds else None,
        "rounds": r.rounds,
        "thresholds": r.thresholds.as_dict(),
        "level_counts": level_counts,
        "source_counts": {s: int(sum(1 for x in r.source if x == s)) for s in src},
        "overrides": r.overrides,
        "decisions": r.decisions,
        "depth_anchors": {
            "tried": len(r.anchors),
            "used": int(sum(a.used for a in r.anchors)),
            "frames_used": [a.frame for a in r.anchors if a.used],
            "not_used": [{"frame": a.frame, "reason": a.reason} for a in r.anchors if not a.used],
        },
        "n_edges_rejected": len(r.edges_rejected),
        "edges_rejected": r.edges_rejected,
        "edges_restored": r.edges_restored,
        "notes": r.notes,
        "params_sha256": params_digest(params) if params is not None else None,
        "inputs": inputs or {},
        "conventions": {
            "trajectory": "T_o2c (object -> RGB camera), metres, TUM quaternion x y z w",
            "covariance": "[omega, v] of the left camera-frame perturbation T_true = exp(eps) @ T_o2c (GTSAM node tangent of X = T_c2o)",
        },
    }


def write_outputs(out: str | os.PathLike, r: FusionResult, params: Section | None = None, inputs: dict | None = None) -> dict[str, Path]:
    """Write all fusion artifacts into ``out`` (each file atomically).

    Parameters
    ----------
    out : path
        Output folder (created).
    r : FusionResult
    params : Section, optional
        The fusion parameters (their sha256 goes into the report).
    inputs : dict, optional
        Input files and their sha256, recorded as given.

    Returns
    -------
    paths : dict
        Artifact name -> path.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {
        "fused_tum": write_tum(out / "fused_T_o2c.tum", r.t, r.T_o2c_fused),
        "frames_csv": atomic_write_text(out / "fusion_frames.csv", frames_csv_text(r)),
    }
    if r.cov is not None:
        buf = io.BytesIO()
        np.savez(buf, frame_index=r.frame_index, t=r.t, cov=r.cov,
                 convention=np.array("[omega, v], left camera-frame perturbation of T_o2c (node tangent of T_c2o)"))
        paths["cov_npz"] = atomic_write_bytes(out / "fusion_cov.npz", buf.getvalue())
    doc = report_dict(r, params, inputs)
    paths["report"] = atomic_write_text(out / "fusion_report.json", json.dumps(doc, indent=2, sort_keys=False, allow_nan=False) + "\n")
    return paths
