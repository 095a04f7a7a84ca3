"""Using depth anchors in the pose graph: which frames, the model-frame check, the depth witness.

:func:`anchor_unobserved` runs after the reliability's fixed point: it aligns (with
:class:`dynopets.fusion.anchors.DepthAnchors`) every frame in no accepted relative edge, every
prior that ended below ``reliable``, every prior the depth witness corroborated and every
``every_n``-th frame, adds the alignments that pass their gates as prior factors and solves once
more. Before that, ``check_frames`` trusted frames are aligned the same way: if most fail the
gates, the model is not in the poses' frame (or the depth does not see it) and no anchor is
used, with a note. :func:`depth_witness` is called during the reliability rounds.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.anchors import DepthAnchors
from dynopets.fusion.config import AnchorParams, FusionParams
from dynopets.fusion.graph import add_priors, solve
from dynopets.geometry.se3 import inv_T

Array = NDArray[np.float64]


def check_model_frame(source: DepthAnchors, frames: NDArray[np.int64], T_o2c: Array, n: int) -> tuple[bool, str]:
    """Align ``n`` evenly spread frames with trusted poses; their corrections must be small.

    Parameters
    ----------
    source : DepthAnchors
    frames : ndarray of int, shape (M,)
        Frames whose fused poses are trusted (reliable priors).
    T_o2c : ndarray, shape (M, 4, 4)
    n : int
        How many to align (0 = skip the check).

    Returns
    -------
    ok : bool
    note : str
        The median correction and fitness of the check frames.
    """
    if n <= 0 or len(frames) == 0:
        return True, ""
    pick = np.unique(np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int))
    got = source.align_all([int(frames[k]) for k in pick], [T_o2c[k] for k in pick], [None] * len(pick))
    good = [a for a in got if np.isfinite(a.correction_mm)]
    if not good:
        return False, f"depth anchors off: none of {len(got)} check frames with reliable poses has {source.p.min_points} masked depth points"
    mm = float(np.median([a.correction_mm for a in good]))
    deg = float(np.median([a.correction_deg for a in good]))
    used = sum(a.used for a in good)
    text = (f"{len(good)} reliable frames aligned to their depth: median correction {mm:.2f} mm / {deg:.2f} deg, "
            f"{used} pass the gates")
    fine = [a.rmse_mm for a in good if a.used]
    if fine:
        text += f", median RMSE {float(np.median(fine)):.2f} mm"
    if 2 * used < len(good):
        return False, ("depth anchors off: the model does not fit the depth at frames the fusion trusts (" + text +
                       "); is the model in the poses' frame?")
    return True, "depth anchor check: " + text


def anchor_unobserved(anchors: DepthAnchors, params: FusionParams, frames, X, T_abs, has_abs, level, ei, ej, notes: list[str], make_graph,
                      witnessed=None):
    """Depth anchors for the frames the graph barely observes, then one more solve (called by :func:`dynopets.fusion.fuse.fuse`).

    ``frames`` (N,), ``X`` (N, 4, 4) node values ``T_c2o`` after the reliability's fixed point,
    ``T_abs`` (N, 4, 4) absolute priors ``T_o2c``, ``has_abs`` (N,), ``level`` the final weight
    levels, ``ei, ej`` the relative edges in the graph; notes are appended to ``notes``.

    Each frame is aligned from its fused pose and from its absolute prior (``T_abs``), keeping
    the better fit. ``make_graph()`` builds the graph of the final levels. Returns the anchors tried and the
    solve and its graph (None, None when no anchor is used).
    """
    ap = params.anchors
    if not anchors.available:
        notes.append("depth anchors off: the session has no masks")
        return [], None, None
    n = len(frames)
    covered = np.zeros(n, bool)
    covered[np.searchsorted(frames, ei)] = True
    covered[np.searchsorted(frames, ej)] = True
    reliable = np.array([lv == "reliable" for lv in level]) & has_abs
    cand = ~covered | (~reliable if ap.frames == "uncovered_or_unreliable" else False)
    if witnessed is not None and ap.anchor_witnessed:
        cand |= witnessed  # priors the depth corroborated against the chain: the depth also pulls them
    if ap.every_n > 0:
        cand[:: ap.every_n] = True  # sparse anchors everywhere: the depth holds the relative chains' drift
    if not cand.any():
        return [], None, None
    T_now = inv_T(X)
    trusted = reliable & covered
    if trusted.sum() < ap.check_frames:  # few frames both reliable and in edges: any reliable, else any prior
        trusted = reliable if reliable.sum() >= ap.check_frames else has_abs
    ok, note = check_model_frame(anchors, frames[trusted], T_now[trusted], ap.check_frames)
    if note:
        notes.append(note)
    if not ok:
        return [], None, None
    ks = np.flatnonzero(cand)
    tried = anchors.align_all([int(frames[k]) for k in ks], [T_now[k] for k in ks], [T_abs[k] if has_abs[k] else None for k in ks])
    used = [a for a in tried if a.used]
    why = [f"{int((~covered).sum())} in no relative edge", f"{int((~reliable & covered).sum())} with a down-weighted prior"]
    if ap.every_n > 0:
        why.append(f"every {ap.every_n}th frame")
    notes.append(f"depth anchors: {len(used)} of {len(tried)} frames ({', '.join(why)}) aligned to their masked depth "
                 "and anchored")
    if not used:
        return tried, None, None
    g = make_graph()
    add_priors(g, np.array([a.frame for a in used]), np.stack([a.T_c2o for a in used]), np.stack([a.info for a in used]),
               ap.robust_kernel, ap.robust_k)
    return tried, solve(g, frames, X, params.lm), g


def depth_witness(
    source: DepthAnchors, p: AnchorParams, frame: int, T_prior: Array, T_fused: Array, reasons: list[dict],
) -> tuple[bool, dict]:
    """Does the frame's depth corroborate an absolute prior the chain or residual criterion blames?

    The prior is aligned to the frame's masked depth (from the prior and from the fused pose,
    :meth:`DepthAnchors.align`). It is corroborated when the alignment passes its gates and
    moves the prior by at most ``witness_fraction`` of the smallest threshold the blaming
    criteria applied (mm and deg). Wrong relative edges (few tracks, a hand) then cannot push
    a prior the depth confirms out of the graph.

    Parameters
    ----------
    source : DepthAnchors
    p : AnchorParams
    frame : int
    T_prior, T_fused : ndarray, shape (4, 4)
        The absolute prior and the current fused pose, ``T_o2c``.
    reasons : list of dict
        The criteria that fired (:func:`dynopets.fusion.reliability.decide`), with ``threshold_mm`` /
        ``threshold_deg``.

    Returns
    -------
    corroborated : bool
    record : dict
        Frame, correction, gates and the criteria overruled (for the report's decisions).
    """
    a = source.align(frame, T_prior, T_fused)
    g_mm = p.witness_fraction * min(r.get("threshold_mm", np.inf) for r in reasons)
    g_deg = p.witness_fraction * min(r.get("threshold_deg", np.inf) for r in reasons)
    ok = bool(a.used and a.correction_mm <= g_mm and a.correction_deg <= g_deg)
    rec = {"frame": int(frame), "source": "depth_witness", "corroborated": ok,
           "correction_mm": round(a.correction_mm, 4) if np.isfinite(a.correction_mm) else None,
           "correction_deg": round(a.correction_deg, 4) if np.isfinite(a.correction_deg) else None,
           "gate_mm": round(float(g_mm), 4), "gate_deg": round(float(g_deg), 4),
           "criteria": [r["criterion"] for r in reasons]}
    if not a.used:
        rec["anchor"] = a.reason
    return ok, rec
