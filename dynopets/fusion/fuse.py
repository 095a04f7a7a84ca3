"""Fusion entry point: weights, rounds of solve / measure / down-weight, marginals.

:func:`fuse` is what the CLI and the flow call. Weight levels of a frame's
absolute prior: ``reliable`` (``graph.reliable_information``), ``unreliable``,
``outlier``, ``none`` (no prior). Sources, applied in this order: the smoother's
flag, the mask flags, the manual overrides (fixed from then on), the automatic
checks (which only ever lower a level).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.config import FusionParams
from dynopets.fusion.edgecheck import screen_session
from dynopets.fusion.errors import FusionError
from dynopets.fusion.anchoring import anchor_unobserved, depth_witness
from dynopets.fusion.graph import (
    build_graph, check_constrained, frame_ranges, initial_values, marginal_covariances, prior_information, solve,
)
from dynopets.fusion.inputs import AbsolutePoses
from dynopets.fusion.overrides import LoadedOverrides, resolve_overrides
from dynopets.fusion.motion import motion_edges
from dynopets.fusion.symmetry import align_to_edges
from dynopets.fusion.reliability import (
    Scores, Thresholds, chain_sigmas, decide, measure, project_abs, reason_text, relative_only, update_thresholds,
)
from dynopets.geometry.se3 import check_poses, GeometryError, inv_T
from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.relative.edges import RelativeEdges

LEVELS = ("reliable", "unreliable", "outlier", "none")
RANK = {k: r for r, k in enumerate(LEVELS)}


@dataclass
class FusionResult:
    """Everything the fusion decided and estimated; arrays are per node (frame), shape (N, ...).

    Attributes
    ----------
    frame_index, t : ndarray, shape (N,)
    T_o2c_abs : ndarray, shape (N, 4, 4)
        Absolute input (identity where ``has_abs`` is False).
    has_abs : ndarray of bool
    T_o2c_fused : ndarray, shape (N, 4, 4)
    cov : ndarray, shape (N, 6, 6) or None
        Marginal covariance in the node tangent of ``X = T_c2o`` (= left, camera-frame
        perturbation of ``T_o2c``), ``[omega, v]``.
    input_flag : list of str
    level : list of str
        Final weight level per frame (see :data:`LEVELS`).
    information : ndarray, shape (N,)
        Final prior information diagonal (0 = no prior).
    source : list of str
        What set the final level: ``smoother``, ``mask``, ``override``, ``auto`` or ``''``.
    reasons : list of str
        Human-readable reasons per frame.
    decided_round : ndarray of int
        Round of the automatic decision (0 = none).
    scores : Scores
        Final-round scores.
    thresholds : Thresholds
    decisions : list of dict
        Every decision with its source and reasons.
    rounds : list of dict
        LM iterations and errors per round.
    converged : bool
        True if the reliability iteration reached a fixed point.
    overrides : dict or None
        File, sha256 and the overridden frames.
    notes : list of str
    edges_rejected : list of dict
        Relative edges removed by the screening (ends, disagreement, thresholds, box scores).
    edges_restored : list of dict
        Edges rejected at first and restored (``restored_round``) because an end was down-weighted later.
    anchors : list of Anchor
        Depth alignments tried (:mod:`dynopets.fusion.anchors`), used or not.
    """

    frame_index: NDArray[np.int64]
    t: NDArray[np.float64]
    T_o2c_abs: NDArray[np.float64]
    has_abs: NDArray[np.bool_]
    T_o2c_fused: NDArray[np.float64]
    cov: NDArray[np.float64] | None
    input_flag: list[str]
    level: list[str]
    information: NDArray[np.float64]
    source: list[str]
    reasons: list[str]
    decided_round: NDArray[np.int64]
    scores: Scores
    thresholds: Thresholds
    decisions: list[dict] = field(default_factory=list)
    rounds: list[dict] = field(default_factory=list)
    converged: bool = True
    overrides: dict | None = None
    notes: list[str] = field(default_factory=list)
    edges_rejected: list[dict] = field(default_factory=list)
    edges_restored: list[dict] = field(default_factory=list)
    anchors: list = field(default_factory=list)

    @property
    def downweighted(self) -> NDArray[np.bool_]:
        """Frames whose final level is not ``reliable``, shape (N,)."""
        return np.array([lv != "reliable" for lv in self.level])


def _edges_arrays(edges: RelativeEdges | None) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    if edges is None or len(edges.i) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 4, 4)), np.zeros((0, 6, 6))
    a = edges.accepted
    ei, ej = np.asarray(edges.i, np.int64)[a], np.asarray(edges.j, np.int64)[a]
    Z, L = np.asarray(edges.Z, np.float64)[a], np.asarray(edges.info, np.float64)[a]
    rows = np.flatnonzero(a)
    if np.any(ei == ej):
        raise FusionError(f"relative edge {int(rows[np.argmax(ei == ej)])} links frame {int(ei[ei == ej][0])} to itself")
    try:
        check_poses(Z, "relative edges Z")
    except GeometryError as e:
        raise FusionError(f"{e} (index among accepted edges)") from None
    bad = ~np.isfinite(L).all(axis=(1, 2)) | (np.abs(L - np.swapaxes(L, 1, 2)).max(axis=(1, 2)) > 1e-6 * (1 + np.abs(L).max(axis=(1, 2))))
    if not bad.any():
        ev = np.linalg.eigvalsh(0.5 * (L + np.swapaxes(L, 1, 2)))
        bad = ev[:, 0] < -1e-9 * np.maximum(ev[:, -1], 1.0)
    if bad.any():
        k = int(np.argmax(bad))
        raise FusionError(f"relative edge {int(rows[k])} ({int(ei[k])}->{int(ej[k])}): information is not finite, symmetric, positive semi-definite")
    return ei, ej, Z, 0.5 * (L + np.swapaxes(L, 1, 2))


def fuse(
    abs_poses: AbsolutePoses, edges: RelativeEdges | None, params: FusionParams, K: NDArray[np.float64] | None = None,
    box_corners_o: NDArray[np.float64] | None = None, overrides: LoadedOverrides | None = None,
    mask_flags: dict[int, list[str]] | None = None, progress: bool = False, sym: SymmetryGroup | None = None,
    anchors=None,
) -> FusionResult:
    """Fuse absolute and relative poses in a pose graph, with automatic reliability.

    Parameters
    ----------
    abs_poses : AbsolutePoses
        Refined absolute ``T_o2c`` with smoother flags.
    edges : RelativeEdges or None
        Only accepted edges are used; their frame indices must be frames of the session.
    params : FusionParams
    K : ndarray, shape (3, 3), optional
        RGB intrinsics; with ``box_corners_o`` enables the box-jitter criterion.
    box_corners_o : ndarray, shape (8, 3), optional
        The object's tight 3D box in the object frame (m).
    overrides : LoadedOverrides, optional
    mask_flags : dict, optional
        Frame index -> names of mask flags (from ``masks/flags.json``).
    progress : bool
        Show a rich progress bar over rounds.
    sym : SymmetryGroup, optional
        The object's symmetries; with a continuous one (and ``graph.symmetry_align``) the
        absolute poses are first rotated about the axis into the relative edges' angle
        (:func:`dynopets.fusion.symmetry.align_to_edges`); ``T_o2c_abs`` holds the aligned poses.
    anchors : DepthAnchors, optional
        With ``params.anchors.enabled``: after the reliability's fixed point, the frames the graph
        barely observes are aligned to their masked depth and anchored (one more solve; see
        :mod:`dynopets.fusion.anchors`); with ``anchors.witness`` a reliable prior blamed only by the
        chain or residual criterion stays reliable when its depth corroborates it.

    Returns
    -------
    result : FusionResult

    Raises
    ------
    FusionError
        Invalid edges, an under-constrained graph, bad overrides.
    """
    gp, rp = params.graph, params.reliability
    ei, ej, Z, L = _edges_arrays(edges)
    frames = np.union1d(abs_poses.frame_index, np.concatenate([ei, ej])).astype(np.int64)
    n = len(frames)
    if n == 0:
        raise FusionError("nothing to fuse: no absolute pose and no relative edge")
    has_abs = np.isin(frames, abs_poses.frame_index)
    pa = np.searchsorted(abs_poses.frame_index, frames[has_abs])
    T_abs = np.tile(np.eye(4), (n, 1, 1))
    T_abs[has_abs] = abs_poses.T_o2c[pa]
    t = np.interp(frames, abs_poses.frame_index, abs_poses.t) if len(abs_poses.t) > 1 else frames.astype(float)
    t[has_abs] = abs_poses.t[pa]
    notes: list[str] = []
    T_box = T_abs  # the box criterion judges the smoother's poses as they are (their symmetry angle is smooth in time)
    if sym is not None and sym.axis is not None and gp.symmetry_align and len(ei):
        T_abs, sym_phi, sym_res = align_to_edges(T_abs, has_abs, np.searchsorted(frames, ei), np.searchsorted(frames, ej), Z, sym,
                                                 gp.symmetry_huber_deg)
        notes.append(f"continuous symmetry: absolute poses rotated about the axis into the relative edges' angle "
                     f"(median |phi| {np.median(np.abs(sym_phi[has_abs])):.1f} deg, max {np.abs(sym_phi).max():.1f}; "
                     f"edge residual median {np.nanmedian(np.abs(sym_res)):.2f} deg)")
    flag = ["no_measurement"] * n
    for k, p in zip(np.flatnonzero(has_abs), pa):
        flag[k] = abs_poses.flags[p]
    level = [gp.flag_level[f] if h else "none" for f, h in zip(flag, has_abs)]
    source = ["smoother" if lv != "reliable" else "" for lv in level]
    reasons = [f"smoother flag {f}" if lv != "reliable" else "" for f, lv in zip(flag, level)]
    custom_info = np.full(n, np.nan)
    if gp.rejected_smoother_information and abs_poses.cov is not None:
        for k, q in zip(np.flatnonzero(has_abs), pa):
            if flag[k] == "rejected_outlier" and level[k] == "unreliable":
                C = abs_poses.cov[q]
                var = max(np.linalg.eigvalsh(C[:3, :3])[-1], np.linalg.eigvalsh(C[3:, 3:])[-1], 1e-300)
                custom_info[k] = float(np.clip(1.0 / var, gp.unreliable_information, gp.reliable_information))
                reasons[k] += f" (information {custom_info[k]:.3g} from the smoother's covariance)"
    decisions: list[dict] = [
        {"frame": int(frames[k]), "source": "smoother", "flag": flag[k], "level": level[k]} for k in range(n) if source[k]
    ]
    if mask_flags and rp.mask_flag_level != "ignore":
        for k in range(n):
            mf = mask_flags.get(int(frames[k]), [])
            if mf and has_abs[k] and RANK[rp.mask_flag_level] > RANK[level[k]]:
                level[k], source[k] = rp.mask_flag_level, "mask"
                reasons[k] = "mask flagged: " + ", ".join(mf)
                decisions.append({"frame": int(frames[k]), "source": "mask", "flags": list(mf), "level": level[k]})
    fixed = np.zeros(n, bool)
    ov_doc = None
    if overrides is not None:
        per = resolve_overrides(overrides, frames)
        pos = {int(f): k for k, f in enumerate(frames)}
        for f, o in sorted(per.items()):
            k = pos[f]
            if not has_abs[k] and o.action != "drop":
                raise FusionError(f"{overrides.path}: entries[{o.entry}]: frame {f} has no absolute pose to {o.action}")
            level[k] = {"drop": "none", "downweight": "unreliable", "reliable": "reliable"}[o.action]
            custom_info[k] = o.information if o.information is not None else np.nan
            fixed[k], source[k] = True, "override"
            reasons[k] = f"override entries[{o.entry}] {o.action}" + (f" ({o.comment})" if o.comment else "")
            decisions.append({"frame": f, "source": "override", "action": o.action, "entry": o.entry, "comment": o.comment, "level": level[k]})
        ov_doc = {"file": overrides.path, "sha256": overrides.sha256, "frames": sorted(per), "n_entries": len(overrides.overrides.entries)}

    info_of = {"reliable": gp.reliable_information, "unreliable": gp.unreliable_information, "outlier": gp.outlier_information, "none": 0.0}

    def lam_now() -> NDArray[np.float64]:
        lam = np.array([info_of[lv] for lv in level])
        return np.where(np.isfinite(custom_info) & (lam > 0), custom_info, lam)

    edges_rejected: list[dict] = []
    if rp.enabled:
        uv = project_abs(T_box, K, box_corners_o)
        if uv is not None:
            uv[~has_abs] = np.nan
        else:
            notes.append("box-jitter criterion off: no camera intrinsics or object box given")
        if rp.edge_check and len(ei):
            if uv is None:
                notes.append("relative-edge screening off: it needs the box-jitter criterion")
            else:
                keep, edges_rejected = screen_session(frames, T_abs, has_abs & (lam_now() > 0), level, t, uv, ei, ej, Z, rp)
                if edges_rejected:
                    notes.append(f"{len(edges_rejected)} relative edges rejected: they disagree with the absolute poses at both ends, "
                                 "which pass the box test")
    all_edges = (ei, ej, Z, L)
    keep = np.ones(len(ei), bool) if not edges_rejected else keep
    ei, ej, Z, L = (a[keep] for a in all_edges)
    check_constrained(frames, lam_now() > 0, ei, ej)
    mot = motion_edges(abs_poses, frames, T_abs, sym, gp.motion_information_scale) if gp.motion_edges else None
    if gp.motion_edges and mot is None:
        notes.append("motion edges off: the absolute input has no smoother cross-covariances (refined.npz cov_cross_gtsam)")

    def graph_now(node_info: NDArray[np.float64], lam: NDArray[np.float64]):
        """The factor graph of the current levels: priors, relative edges, motion edges between reliable priors."""
        if mot is None:
            return build_graph(frames, X_abs, node_info, lam > 0, ei, ej, Z, L, gp)
        # a reliable prior, or a frame only the smoother judged (it rejected the measurement, or had none, so its
        # refined pose and motion there are the motion model's interpolation, not a wrong measurement followed)
        rel = np.array([lv == "reliable" or src == "smoother" for lv, src in zip(level, source)])
        m = rel[mot.pa] & rel[mot.pb]
        return build_graph(frames, X_abs, node_info, lam > 0, np.r_[ei, mot.i[m]], np.r_[ej, mot.j[m]],
                           np.concatenate([Z, mot.Z[m]]), np.concatenate([L, mot.info[m]]), gp)

    use_witness = bool(anchors is not None and params.anchors.enabled and params.anchors.witness and rp.enabled
                       and anchors.available)
    witnessed = np.zeros(n, bool)

    def _witnessed(k: int, rnd: int) -> bool:
        """A reliable prior blamed only by chain/residual, corroborated by its depth: the decision is dropped."""
        if level[k] != "reliable" or any(r["criterion"] not in ("chain", "residual") for r in why[k]):
            return False
        if witnessed[k]:
            return True
        ok, rec = depth_witness(anchors, params.anchors, int(frames[k]), T_abs[k], inv_T(X[k]), why[k])
        rec["round"] = rnd
        decisions.append(rec)
        witnessed[k] = ok
        return ok

    X_abs = inv_T(T_abs)
    X = initial_values(frames, X_abs, has_abs, ei, ej, Z)
    if rp.enabled:
        T_rel, comp = relative_only(frames, T_abs, ei, ej, Z, L, params)
        csig = chain_sigmas(frames, T_rel, comp, ei, ej, Z, L, rp)
        if len(all_edges[0]) == 0:
            notes.append("chain criterion off: no accepted relative edge")
    thr = Thresholds()
    rounds: list[dict] = []
    decided = np.zeros(n, np.int64)
    converged, dirty, res, g, scores = False, True, None, None, None
    bar = None
    if progress:
        from rich.progress import Progress

        bar = Progress(transient=True)
        bar.start()
        task = bar.add_task("fusion rounds", total=rp.max_rounds if rp.enabled else 1)
    try:
        for rnd in range(1, (rp.max_rounds if rp.enabled else 1) + 1):
            lam = lam_now()
            node_info = prior_information(T_abs, lam, gp.prior_frame, gp.prior_rotation_scale)
            if dirty:
                g = graph_now(node_info, lam)
                res = solve(g, frames, X, params.lm)
                X = res.X
            trusted = np.array([lv == "reliable" for lv in level]) & has_abs
            T_fused = inv_T(X)
            rinfo = {"round": rnd, "solved": dirty, "lm_iterations": res.iterations, "initial_error": res.initial_error,
                     "final_error": res.final_error, "n_reliable": int(trusted.sum()), "n_new_decisions": 0}
            rounds.append(rinfo)
            if dirty and rnd == 1 and res.iterations == 0 and res.initial_error > 1e-9:
                notes.append(f"Levenberg-Marquardt made no step from the initial error {res.initial_error:.4g}: GTSAM found "
                             "the linearised system indeterminate or ill-conditioned; the fused poses are the initial values")
            if bar is not None:
                bar.advance(task)
            if not rp.enabled:
                scores = Scores(*(np.full(n, np.nan) for _ in range(8)))
                converged = True
                break
            scores = measure(T_abs, T_fused, node_info, lam > 0, T_rel, comp, trusted, t, uv, rp, csig)
            thr = update_thresholds(thr, scores, trusted, rnd, rp)
            cand = (lam > 0) & has_abs & ~fixed
            sev, why = decide(scores, thr, cand, rp)
            new = np.where(sev >= rp.severe_factor, "outlier", np.where(sev > 0, "unreliable", ""))
            changed = [k for k in range(n) if new[k] and RANK[new[k]] > RANK[level[k]]]
            if use_witness:
                changed = [k for k in changed if not _witnessed(k, rnd)]
            for k in changed:
                level[k], source[k], decided[k] = str(new[k]), "auto", rnd
                custom_info[k] = np.nan  # an automatic decision sets the level's own information
                reasons[k] = reason_text(why[k])
                decisions.append({"frame": int(frames[k]), "source": "auto", "round": rnd, "level": level[k],
                                  "severity": round(float(sev[k]), 4), "reasons": why[k]})
            rinfo["n_new_decisions"] = len(changed)
            dirty = bool(changed)
            if changed and not keep.all():  # a rejection assumed both ends reliable: undo it once an end is not
                rel = np.array([lv == "reliable" for lv in level])
                a_, b_ = np.searchsorted(frames, all_edges[0]), np.searchsorted(frames, all_edges[1])
                back = ~keep & ~(rel[a_] & rel[b_])
                if back.any():
                    keep = keep | back
                    ei, ej, Z, L = (a[keep] for a in all_edges)
                    T_rel, comp = relative_only(frames, T_abs, ei, ej, Z, L, params)
                    csig = chain_sigmas(frames, T_rel, comp, ei, ej, Z, L, rp)
                    restored = {(int(all_edges[0][e]), int(all_edges[1][e])) for e in np.flatnonzero(back)}
                    for d in edges_rejected:
                        if tuple(d["edge"]) in restored:
                            d["restored_round"] = rnd
                    rinfo["n_edges_restored"] = len(restored)
            if not changed and (rnd >= 2 or not rp.use_residual):
                converged = True
                break
        if not converged:  # the last round changed weights: solve once more so the output matches them
            lam = lam_now()
            node_info = prior_information(T_abs, lam, gp.prior_frame, gp.prior_rotation_scale)
            g = graph_now(node_info, lam)
            res = solve(g, frames, X, params.lm)
            X = res.X
            trusted = np.array([lv == "reliable" for lv in level]) & has_abs
            scores = measure(T_abs, inv_T(X), node_info, lam > 0, T_rel, comp, trusted, t, uv, rp, csig)
            rounds.append({"round": len(rounds) + 1, "solved": True, "lm_iterations": res.iterations, "initial_error": res.initial_error,
                           "final_error": res.final_error, "n_reliable": int(trusted.sum()), "n_new_decisions": 0, "final_only": True})
            notes.append(f"reliability did not reach a fixed point in {rp.max_rounds} rounds")
    finally:
        if bar is not None:
            bar.stop()
    anchor_list: list = []
    if anchors is not None and params.anchors.enabled:
        lam = lam_now()
        anchor_list, res_a, g_a = anchor_unobserved(anchors, params, frames, X, T_abs, has_abs, level, ei, ej, notes,
                                     lambda: graph_now(prior_information(T_abs, lam, gp.prior_frame, gp.prior_rotation_scale), lam), witnessed)
        if res_a is not None:
            res, g = res_a, g_a
            X = res.X
            rounds.append({"round": len(rounds) + 1, "solved": True, "lm_iterations": res.iterations, "initial_error": res.initial_error,
                           "final_error": res.final_error, "n_reliable": int(sum(lv == "reliable" for lv in level)),
                           "n_new_decisions": 0, "depth_anchors": int(sum(a.used for a in anchor_list))})
    edges_restored = [d for d in edges_rejected if "restored_round" in d]
    edges_rejected = [d for d in edges_rejected if "restored_round" not in d]
    if edges_restored:
        notes.append(f"{len(edges_restored)} rejected relative edges restored: an end was down-weighted later")
    cov = marginal_covariances(g, res.values, frames) if params.compute_marginals else None
    lam = lam_now()
    if ov_doc is not None and any(level[k] == "none" for k in range(n) if fixed[k]):
        notes.append(f"override dropped priors of frames {frame_ranges([int(frames[k]) for k in range(n) if fixed[k] and level[k] == 'none'])}")
    return FusionResult(
        frames, t, T_abs, has_abs, inv_T(X), cov, flag, level, lam, source, reasons, decided, scores, thr,
        decisions, rounds, converged, ov_doc, notes, edges_rejected, edges_restored, anchor_list,
    )

