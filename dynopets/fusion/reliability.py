"""Automatic reliability: measure every absolute edge, decide which to down-weight.

One round (called by :func:`dynopets.fusion.fuse.fuse` after each LM solve):

1. :func:`measure` computes, per frame, the chain disagreement (absolute pose vs
   the neighbours' absolute poses carried along the relative-only trajectory),
   the reprojected-box jitter (pixels) and the prior's residual at the fused
   solution (mm, deg, whitened);
2. :func:`decide` compares each score with its threshold
   ``max(floor, median + z * 1.4826 * MAD)`` (frozen at the round where the
   criterion is first used, statistics over the frames then trusted) and lowers
   the information of the frames over it: ``unreliable_information`` when the
   worst ratio score / threshold is below ``severe_factor``, else
   ``outlier_information``.

Trusted frames are the predictors of the chain and box criteria, so each round
that removes bad frames sharpens the next one (a burst is peeled from its ends).
Decisions only ever lower an information value, which makes the iteration
reach a fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from dynopets.fusion.config import FusionParams, ReliabilityParams
from dynopets.fusion.graph import build_graph, components, initial_values, prior_information, solve
from dynopets.fusion.precision import chain_sigmas, chain_thresholds, unit_weight_sigma  # noqa: F401  (re-exported)
from dynopets.fusion.residuals import (
    absolute_residuals,
    box_jitter,
    chain_disagreement,
    project_corners,
    robust_threshold,
)
from dynopets.geometry.se3 import inv_T


def relative_only(
    frames: NDArray[np.int64], T_o2c_abs: NDArray[np.float64], ei: NDArray[np.int64], ej: NDArray[np.int64],
    Z: NDArray[np.float64], info: NDArray[np.float64], params: FusionParams,
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Relative-only trajectory: relative edges plus one gauge prior per component.

    Parameters
    ----------
    frames : ndarray of int, shape (N,)
    T_o2c_abs : ndarray, shape (N, 4, 4)
        Only the first frame of each component is used (its gauge).
    ei, ej, Z, info : accepted relative edges.
    params : FusionParams

    Returns
    -------
    T_o2c_rel : ndarray, shape (N, 4, 4)
        Identity for frames in no edge.
    comp : ndarray of int, shape (N,)
        Component label; -1 for frames in no edge.
    """
    n = len(frames)
    T_rel = np.tile(np.eye(4), (n, 1, 1))
    comp = np.full(n, -1, dtype=np.int64)
    if len(ei) == 0:
        return T_rel, comp
    label = components(frames, ei, ej)
    deg = np.bincount(np.searchsorted(frames, np.concatenate([ei, ej])), minlength=n)
    comp = np.where(deg > 0, label, -1)
    anchor = np.zeros(n, dtype=bool)
    _, first = np.unique(label, return_index=True)
    anchor[first] = True
    anchor &= deg > 0
    X_abs = inv_T(T_o2c_abs)
    X0 = initial_values(frames, X_abs, anchor, ei, ej, Z)
    # a hard gauge: 1e3 x the edges' typical information (an information of 1 left the gauge a near-null
    # direction next to edges of 1e4-1e8, and Levenberg-Marquardt crawled along it to the iteration cap)
    gauge = 1e3 * max(float(np.median(np.abs(np.diagonal(info, axis1=1, axis2=2)).max(axis=1))), 1.0)
    g = build_graph(
        frames, X_abs, prior_information(T_o2c_abs, gauge * anchor.astype(float), "camera"), anchor, ei, ej, Z, info,
        params.graph.model_copy(update={"robust_kernel": "none", "relative_robust_kernel": "none"}),  # Gaussian: s0 needs it
    )
    used = deg > 0
    res = solve(g, frames[used], X0[used], params.lm)
    T_rel[used] = inv_T(res.X)
    return T_rel, comp


@dataclass
class Thresholds:
    """Frozen thresholds (NaN = criterion not yet in use)."""

    chain_mm: float = np.nan
    chain_deg: float = np.nan
    box_px: float = np.nan
    residual_mm: float = np.nan
    residual_deg: float = np.nan

    def as_dict(self) -> dict[str, float | None]:
        return {k: (None if not np.isfinite(v) else round(float(v), 6)) for k, v in self.__dict__.items()}


@dataclass
class Scores:
    """Per-frame scores of one round; all arrays shape (N,), NaN = not measurable."""

    chain_mm: NDArray[np.float64]
    chain_deg: NDArray[np.float64]
    chain_support: NDArray[np.float64]
    box_px: NDArray[np.float64]
    box_support: NDArray[np.float64]
    residual_mm: NDArray[np.float64]
    residual_deg: NDArray[np.float64]
    residual_whitened: NDArray[np.float64]
    chain_sigma_mm: NDArray[np.float64] | None = None
    chain_sigma_deg: NDArray[np.float64] | None = None
    extra: dict = field(default_factory=dict)


def measure(
    T_o2c_abs: NDArray[np.float64], T_o2c_fused: NDArray[np.float64], node_info: NDArray[np.float64],
    has_prior: NDArray[np.bool_], T_o2c_rel: NDArray[np.float64], comp: NDArray[np.int64],
    trusted: NDArray[np.bool_], t: NDArray[np.float64], uv_abs: NDArray[np.float64] | None, rp: ReliabilityParams,
    chain_sigma: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
) -> Scores:
    """All per-frame scores for the current trusted set and fused solution.

    Parameters
    ----------
    T_o2c_abs, T_o2c_fused, T_o2c_rel : ndarray, shape (N, 4, 4)
    node_info : ndarray, shape (N, 6, 6)
        Current prior information (for the whitened residual).
    has_prior, trusted : ndarray of bool, shape (N,)
    comp : ndarray of int, shape (N,)
    t : ndarray, shape (N,)
    uv_abs : ndarray, shape (N, 8, 2) or None
        Box corners projected with the absolute poses; None disables the box criterion.
    rp : ReliabilityParams
    chain_sigma : (ndarray, ndarray), optional
        ``(sigma_deg, sigma_mm)`` of every neighbour's chain prediction, shape (N, 2 * chain_window)
        (:func:`chain_sigmas`).

    Returns
    -------
    scores : Scores
    """
    n = len(t)
    sd, sm = chain_sigma if chain_sigma is not None else (None, None)
    ch = chain_disagreement(T_o2c_abs, T_o2c_rel, comp, trusted, rp.chain_window, sd, sm)
    low = ch["support"] < rp.chain_min_support
    ch["trans_mm"][low] = np.nan
    ch["rot_deg"][low] = np.nan
    if uv_abs is not None:
        bx = box_jitter(uv_abs, t, trusted, rp.box_window, rp.box_degree, rp.box_min_support, rp.box_irls_iterations)
    else:
        bx = {"px": np.full(n, np.nan), "support": np.zeros(n)}
    r = absolute_residuals(T_o2c_abs, T_o2c_fused, node_info)
    for k in r:
        r[k][~has_prior] = np.nan
    return Scores(ch["trans_mm"], ch["rot_deg"], ch["support"], bx["px"], bx["support"], r["trans_mm"], r["rot_deg"], r["whitened"],
                  ch["sigma_mm"], ch["sigma_deg"])


def update_thresholds(thr: Thresholds, s: Scores, trusted: NDArray[np.bool_], rnd: int, rp: ReliabilityParams) -> Thresholds:
    """Fill thresholds of criteria used for the first time at round ``rnd`` (1-based)."""
    z = rp.z_threshold
    if not np.isfinite(thr.chain_mm):
        thr.chain_mm = robust_threshold(s.chain_mm, trusted, z, rp.chain_floor_mm)
        thr.chain_deg = robust_threshold(s.chain_deg, trusted, z, rp.chain_floor_deg)
        thr.box_px = robust_threshold(s.box_px, trusted, z, rp.box_floor_px)
    if rp.use_residual and rnd >= 2 and not np.isfinite(thr.residual_mm):
        thr.residual_mm = robust_threshold(s.residual_mm, trusted, z, rp.residual_floor_mm)
        thr.residual_deg = robust_threshold(s.residual_deg, trusted, z, rp.residual_floor_deg)
    return thr


def _ratio(x: NDArray[np.float64], thr) -> NDArray[np.float64]:
    thr = np.broadcast_to(np.asarray(thr, dtype=np.float64), x.shape)
    good = np.isfinite(thr) & (thr > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(good, np.nan_to_num(x / np.where(good, thr, 1.0), nan=0.0), 0.0)


def decide(
    s: Scores, thr: Thresholds, candidates: NDArray[np.bool_], rp: ReliabilityParams
) -> tuple[NDArray[np.float64], list[list[dict]]]:
    """Severity and reasons of every candidate frame over a threshold.

    Parameters
    ----------
    s : Scores
    thr : Thresholds
    candidates : ndarray of bool, shape (N,)
        Frames the automatic checks may change (prior present, not overridden).
    rp : ReliabilityParams

    Returns
    -------
    severity : ndarray, shape (N,)
        Worst ratio score / threshold; 0 where no criterion fires or not a candidate.
    reasons : list of list of dict
        Per frame, one dict per criterion over its threshold.
    """
    crit = {
        "chain": (("chain_mm", "mm"), ("chain_deg", "deg")),
        "box_jitter": (("box_px", "px"),),
        "residual": (("residual_mm", "mm"), ("residual_deg", "deg")),
    }
    n = len(candidates)
    severity = np.zeros(n)
    reasons: list[list[dict]] = [[] for _ in range(n)]
    cm, cd = chain_thresholds(s, thr, rp)
    per_frame = {"chain_mm": cm, "chain_deg": cd}
    for name, parts in crit.items():
        ths = {a: per_frame.get(a, np.full(n, getattr(thr, a))) for a, _ in parts}
        ratios = np.stack([_ratio(getattr(s, a), ths[a]) for a, _ in parts])
        worst = ratios.max(axis=0)
        fire = candidates & (worst > 1.0)
        for i in np.flatnonzero(fire):
            d = {"criterion": name}
            for (a, unit), rr in zip(parts, ratios[:, i]):
                d[f"value_{unit}"] = round(float(getattr(s, a)[i]), 4)
                d[f"threshold_{unit}"] = round(float(ths[a][i]), 4)
            reasons[i].append(d)
        severity = np.where(fire, np.maximum(severity, worst), severity)
    return severity, reasons


def reason_text(reasons: list[dict]) -> str:
    """One-line text of a frame's reasons, e.g. ``chain 23.1mm/4.20deg > 6.0mm/2.50deg``."""
    out = []
    for d in reasons:
        vals = "/".join(f"{d[k]:.4g}{k.split('_')[1]}" for k in d if k.startswith("value_"))
        ths = "/".join(f"{d[k]:.4g}{k.split('_')[1]}" for k in d if k.startswith("threshold_"))
        out.append(f"{d['criterion']} {vals} > {ths}")
    return "; ".join(out)


def project_abs(T_o2c_abs: NDArray[np.float64], K: NDArray[np.float64] | None, corners: NDArray[np.float64] | None):
    """Corners of the object's box projected with the absolute poses, or None if K or the box is unknown."""
    if K is None or corners is None:
        return None
    return project_corners(T_o2c_abs, np.asarray(K, np.float64), np.asarray(corners, np.float64))
