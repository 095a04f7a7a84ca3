"""Screening of relative edges against the absolute poses at both ends.

A relative edge that is wrong (tracks on the hand, the object leaving the view, a degenerate registration)
but claims a high information does more harm than a wrong absolute pose: the chain criterion carries its
error to the frames around it, blames their (correct) absolute poses, and once those are down-weighted the
fused poses follow the bad edge. The relative stage's information cannot reveal it (it describes the noise of
a correct registration), and where the edge is a bridge of the relative graph no cycle of edges can either.
The absolute poses can: the edge predicts frame b's pose from frame a's,

    T_o2c[b] = inv(Z_ab) @ T_o2c[a]      (Z_ab = T_o2c[a] @ inv(T_o2c[b]), docs/fusion.md)

so ``E_ab = inv(T_abs[b]) @ inv(Z_ab) @ T_abs[a]`` is the identity up to the absolute noise of two frames
plus the edge's error; its translation (mm, object origin) and rotation angle (deg) are the edge's
*disagreement*.

A large disagreement means that the edge or one of the two absolute poses is wrong. The decision is left to
an independent witness, the box-jitter criterion (temporal consistency of the absolute poses alone, no
relative edge involved): the edge is rejected only when **both** ends' absolute poses pass the box test
(score finite and at most its threshold), and only when removing it leaves its two ends connected through
other edges, or cuts off only a piece that its own edges do not corroborate (a rejection set that cuts off a
segment whose internal edges agree with its absolute poses is the signature of a stretch of wrong absolute
poses, whose edges must stay so that the chain criterion can see it; ``edge_segment_min_edges``). An end whose edges are mostly suspect, and at least
``edge_frame_min_suspect`` of them, is itself the likely culprit (a wrong absolute pose the box test missed:
several edges against one pose), so its edges stay. Otherwise the edge stays and the frame criteria handle
the suspicious absolute pose as before. Threshold: ``max(floor, median + z * 1.4826 * MAD)`` over the edges
between trusted frames (``edge_floor_mm``, ``edge_floor_deg``, ``z_threshold``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.config import ReliabilityParams
from dynopets.fusion.residuals import box_jitter, robust_threshold
from dynopets.geometry.se3 import inv_T, so3_log


def edge_disagreement(
    T_o2c_abs: NDArray[np.float64], pa: NDArray[np.int64], pb: NDArray[np.int64], Z: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Disagreement of each relative edge with the absolute poses at its ends.

    Parameters
    ----------
    T_o2c_abs : ndarray, shape (N, 4, 4)
    pa, pb : ndarray of int, shape (E,)
        Rows of the edge ends.
    Z : ndarray, shape (E, 4, 4)
        ``Z_ab = T_o2c[a] @ inv(T_o2c[b])``.

    Returns
    -------
    mm, deg : ndarray, shape (E,)
        Translation (object origin, mm) and rotation angle (deg) of ``inv(T_abs[b]) @ inv(Z) @ T_abs[a]``.
    """
    E = inv_T(T_o2c_abs[pb]) @ inv_T(Z) @ T_o2c_abs[pa]
    return np.linalg.norm(E[:, :3, 3], axis=1) * 1e3, np.degrees(np.linalg.norm(so3_log(E[:, :3, :3]), axis=1))


def _splitting(
    n: int, pa: NDArray[np.int64], pb: NDArray[np.int64], reject: NDArray[np.bool_], suspect: NDArray[np.bool_], min_edges: int,
    max_frames: int,
) -> NDArray[np.bool_]:
    """Rejected edges that cut off a coherent segment of the relative graph (to be kept).

    If removing the rejected edges disconnects a part of the graph, and that part (the smaller side, in
    frames) holds at least ``min_edges`` internal edges that agree with its absolute poses and at most
    ``max_frames`` frames, the part is a coherent segment whose absolute poses may be offset from their
    surroundings as a whole: the signature of a stretch of wrong absolute poses (a burst with a smooth
    error profile passes the box test), not of wrong edges. Its crossing edges are restored so that the
    chain criterion can see the segment. A sparsely linked piece (fewer corroborating edges) cannot be told
    apart that way, and a part longer than the chain criterion's reach (``max_frames`` = 2 x chain_window)
    would not be seen by it anyway: their rejections stand.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    keep_back = np.zeros(len(pa), bool)
    while True:
        on = ~reject | keep_back
        _, lab = connected_components(coo_matrix((np.ones(int(on.sum())), (pa[on], pb[on])), shape=(n, n)), directed=False)
        size = np.bincount(lab, minlength=lab.max() + 1)
        inner = on & ~suspect & (lab[pa] == lab[pb])
        corroborated = np.bincount(lab[pa[inner]], minlength=len(size))
        cross = np.flatnonzero(reject & ~keep_back & (lab[pa] != lab[pb]))
        small = np.where(size[lab[pa[cross]]] <= size[lab[pb[cross]]], lab[pa[cross]], lab[pb[cross]])
        back = cross[(corroborated[small] >= min_edges) & (size[small] <= max_frames)]
        if len(back) == 0:
            return keep_back
        keep_back[back] = True


def screen_edges(
    T_o2c_abs: NDArray[np.float64], testable: NDArray[np.bool_], trusted: NDArray[np.bool_],
    box_px: NDArray[np.float64], box_threshold: float, pa: NDArray[np.int64], pb: NDArray[np.int64],
    Z: NDArray[np.float64], rp: ReliabilityParams,
) -> tuple[NDArray[np.bool_], dict]:
    """Which relative edges to reject.

    Parameters
    ----------
    T_o2c_abs : ndarray, shape (N, 4, 4)
    testable : ndarray of bool, shape (N,)
        Frames with an absolute prior (edges with an end outside are never rejected).
    trusted : ndarray of bool, shape (N,)
        Frames whose edges set the threshold statistics.
    box_px : ndarray, shape (N,)
        Box-jitter scores against the trusted neighbours (NaN = not measurable).
    box_threshold : float
    pa, pb, Z : edges (rows of the ends, measurements), shapes (E,), (E,), (E, 4, 4).
    rp : ReliabilityParams

    Returns
    -------
    reject : ndarray of bool, shape (E,)
    info : dict
        ``mm``, ``deg`` (E,) disagreements, ``threshold_mm``, ``threshold_deg``, ``suspect`` (E,) bool.
    """
    mm, deg = edge_disagreement(T_o2c_abs, pa, pb, Z)
    both = trusted[pa] & trusted[pb]
    thr_mm = robust_threshold(mm, both, rp.z_threshold, rp.edge_floor_mm)
    thr_deg = robust_threshold(deg, both, rp.z_threshold, rp.edge_floor_deg)
    suspect = testable[pa] & testable[pb] & ((mm > thr_mm) | (deg > thr_deg))
    vouched = np.isfinite(box_px) & (box_px <= box_threshold) & testable
    n_all = np.bincount(np.r_[pa, pb], minlength=len(T_o2c_abs))
    n_sus = np.bincount(np.r_[pa[suspect], pb[suspect]], minlength=len(T_o2c_abs))
    blamed = (n_sus >= rp.edge_frame_min_suspect) & (2 * n_sus > n_all)  # the frame disagrees with most of its edges
    reject = suspect & vouched[pa] & vouched[pb] & ~blamed[pa] & ~blamed[pb]
    reject &= ~_splitting(len(T_o2c_abs), pa, pb, reject, suspect, rp.edge_segment_min_edges, 2 * rp.chain_window)
    return reject, {"mm": mm, "deg": deg, "threshold_mm": thr_mm, "threshold_deg": thr_deg, "suspect": suspect}


def screen_session(frames, T_abs, testable, level, t, uv, ei, ej, Z, rp) -> tuple[NDArray[np.bool_], list[dict]]:
    """Relative-edge screening (:mod:`dynopets.fusion.edgecheck`): kept-edge mask and one record per rejection."""
    trusted = np.array([lv == "reliable" for lv in level]) & testable
    bx = box_jitter(uv, t, trusted, rp.box_window, rp.box_degree, rp.box_min_support, rp.box_irls_iterations)["px"]
    box_thr = robust_threshold(bx, trusted, rp.z_threshold, rp.box_floor_px)
    pa, pb = np.searchsorted(frames, ei), np.searchsorted(frames, ej)
    reject, inf = screen_edges(T_abs, testable, trusted, bx, box_thr, pa, pb, Z, rp)
    recs = [{"edge": [int(ei[e]), int(ej[e])], "source": "auto", "criterion": "edge_vs_absolute", "action": "reject",
             "value_mm": round(float(inf["mm"][e]), 4), "value_deg": round(float(inf["deg"][e]), 4),
             "threshold_mm": round(float(inf["threshold_mm"]), 4), "threshold_deg": round(float(inf["threshold_deg"]), 4),
             "box_px": [round(float(bx[pa[e]]), 4), round(float(bx[pb[e]]), 4)], "box_threshold_px": round(float(box_thr), 4)}
            for e in np.flatnonzero(reject)]
    return ~reject, recs
