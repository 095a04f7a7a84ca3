"""Masked RGB-D visual odometry of the static background (for clock synchronisation).

Per frame: SIFT (default; sub-pixel keypoints, measured 2-6x more accurate
relative rotations than ORB on simulated sessions) or ORB features (OpenCV)
outside the dilated object mask (the hand is
usually near the object, so the dilation is generous), with depth from the
depth image registered to the RGB camera; features on depth edges (3 x 3 depth
range above 5 %) are dropped. Per frame pair (i, j): Hamming matching with
Lowe's ratio test (L2 for SIFT, Hamming for ORB) and one match per feature, a RANSAC rigid 3D-3D fit (Kabsch,
vectorised over hypotheses; depth-dependent inlier threshold) that keeps the
dominant static background and rejects fast movers, a Kabsch refit on the
inliers, then the reprojection error of frame j's 3D points in frame i, since
pixel positions are about 10x more precise than depth: a RANSAC PnP (EPnP,
``pnp_ransac_px``) selects the static consensus in pixels, which rejects slow
movers that pass the 3D threshold (the holder's textured forearm, attached to
the masked object but far outside the mask dilation: on a simulated capture it
biased the clock offset by +2.1 ms, see docs/calibration.md), then
Levenberg-Marquardt (``solvePnPRefineLM``) with inliers re-selected at
``reproj_sigmas`` robust sigmas of the reprojection error.

Pairs are registered directly (not chained), so their errors do not accumulate.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.calib.config import VOParams
from dynopets.geometry import make_T


@dataclass
class FrameFeatures:
    """Features of one frame.

    Attributes
    ----------
    uv : ndarray, shape (K, 2), float32
        Keypoint pixels (RGB image).
    desc : ndarray, shape (K, D)
        Descriptors (SIFT: float32, D = 128; ORB: uint8, D = 32).
    P : ndarray, shape (K, 3), float64
        Back-projected points in the RGB camera frame (metres).
    """

    uv: NDArray[np.float32]
    desc: NDArray
    P: NDArray[np.float64]


def make_detector(p: VOParams) -> cv2.Feature2D:
    """The feature detector/descriptor of ``p.detector``."""
    if p.detector == "sift":
        return cv2.SIFT_create(nfeatures=p.n_features)
    return cv2.ORB_create(nfeatures=p.n_features)


def frame_features(rgb: NDArray[np.uint8], depth_c: NDArray[np.float32], K: NDArray, exclude: NDArray[np.bool_] | None,
                   p: VOParams, detector: cv2.Feature2D | None = None) -> FrameFeatures:
    """Features with depth, outside ``exclude`` (dilated by ``p.mask_dilate_px``).

    Parameters
    ----------
    rgb : ndarray, shape (H, W, 3), uint8
    depth_c : ndarray, shape (H, W), float32
        Depth registered to the RGB camera (metres, 0 = none).
    K : ndarray, shape (3, 3)
        RGB intrinsics.
    exclude : ndarray of bool, shape (H, W), optional
        Object mask (dynamic pixels).
    p : VOParams
    detector : cv2.Feature2D, optional
        Reused detector (default :func:`make_detector`).

    Returns
    -------
    features : FrameFeatures
    """
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    ok = (depth_c > p.min_depth_m) & (depth_c < p.max_depth_m)
    d = np.where(ok, depth_c, 0).astype(np.float32)
    ker = np.ones((3, 3), np.uint8)
    dmax = cv2.dilate(d, ker)
    dmin = cv2.erode(np.where(ok, d, np.float32(1e6)), ker)
    ok &= (dmax - dmin) < 0.05 * d
    if exclude is not None and exclude.any():
        k = 2 * p.mask_dilate_px + 1
        ex = cv2.dilate(exclude.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))) > 0
        ok &= ~ex
    det = detector if detector is not None else make_detector(p)
    kps, desc = det.detectAndCompute(gray, ok.astype(np.uint8) * 255)
    if desc is None or len(kps) == 0:
        return FrameFeatures(np.zeros((0, 2), np.float32), np.zeros((0, 32), np.uint8), np.zeros((0, 3)))
    uv = np.array([k.pt for k in kps], dtype=np.float32)
    iu = np.clip(np.rint(uv[:, 0]).astype(int), 0, d.shape[1] - 1)
    iv = np.clip(np.rint(uv[:, 1]).astype(int), 0, d.shape[0] - 1)
    z = d[iv, iu].astype(np.float64)
    good = ok[iv, iu] & (z > 0)
    uv, desc, z = uv[good], desc[good], z[good]
    x = (uv[:, 0] - K[0, 2]) / K[0, 0] * z
    y = (uv[:, 1] - K[1, 2]) / K[1, 1] * z
    return FrameFeatures(uv, desc, np.stack([x, y, z], axis=1))


def match_features(a: FrameFeatures, b: FrameFeatures, ratio: float) -> tuple[NDArray, NDArray]:
    """Nearest neighbours passing Lowe's ratio test, one match per feature of b; index arrays into a and b."""
    if len(a.desc) < 2 or len(b.desc) < 2:
        return np.zeros(0, int), np.zeros(0, int)
    norm = cv2.NORM_HAMMING if a.desc.dtype == np.uint8 else cv2.NORM_L2
    ab = cv2.BFMatcher(norm).knnMatch(a.desc, b.desc, k=2)
    m = np.array([(x[0].queryIdx, x[0].trainIdx, x[0].distance) for x in ab
                  if len(x) == 2 and x[0].distance < ratio * x[1].distance]).reshape(-1, 3)
    if len(m) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    m = m[np.argsort(m[:, 2], kind="stable")]
    _, first = np.unique(m[:, 1], return_index=True)  # best match per feature of b
    m = m[np.sort(first)]
    return m[:, 0].astype(int), m[:, 1].astype(int)


def kabsch(P: NDArray, Q: NDArray) -> tuple[NDArray, NDArray]:
    """Batched rigid fit ``Q ~ R P + t`` (Kabsch/Umeyama without scale).

    Parameters
    ----------
    P, Q : ndarray, shape (..., M, 3)

    Returns
    -------
    R : ndarray, shape (..., 3, 3)
    t : ndarray, shape (..., 3)
    """
    mp, mq = P.mean(axis=-2, keepdims=True), Q.mean(axis=-2, keepdims=True)
    H = np.swapaxes(P - mp, -1, -2) @ (Q - mq)
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.swapaxes(Vt, -1, -2) @ np.swapaxes(U, -1, -2)))
    D = np.zeros(H.shape)
    D[..., 0, 0] = 1
    D[..., 1, 1] = 1
    D[..., 2, 2] = np.where(d == 0, 1, d)
    R = np.swapaxes(Vt, -1, -2) @ D @ np.swapaxes(U, -1, -2)
    t = mq[..., 0, :] - np.einsum("...ij,...j->...i", R, mp[..., 0, :])
    return R, t


def relative_pose(fi: FrameFeatures, fj: FrameFeatures, K: NDArray, p: VOParams,
                  rng: np.random.Generator) -> tuple[NDArray | None, int]:
    """Rigid motion ``T_j2i`` (points of frame j into frame i) of the static background.

    Returns
    -------
    T_j2i : ndarray, shape (4, 4), or None when fewer than ``p.min_inliers`` inliers
    n_inliers : int
    """
    ia, ib = match_features(fi, fj, p.ratio_test)
    if len(ia) < max(p.min_inliers, 3):
        return None, int(len(ia))
    Pi, Pj = fi.P[ia], fj.P[ib]
    z = np.maximum(Pi[:, 2], Pj[:, 2])
    thr = p.inlier_m * np.maximum(z**2, 0.25)
    s = rng.integers(0, len(ia), size=(p.ransac_iters, 3))
    R, t = kabsch(Pj[s], Pi[s])
    d = (R @ Pj.T) + (t[:, :, None] - Pi.T[None])  # (hypotheses, 3, M)
    err2 = np.einsum("hkm,hkm->hm", d, d)
    h = int(np.argmax((err2 < thr**2).sum(axis=1)))
    inl = err2[h] < thr**2
    for _ in range(2):
        if inl.sum() < 3:
            break
        R1, t1 = kabsch(Pj[inl], Pi[inl])
        inl = np.linalg.norm(Pj @ R1.T + t1 - Pi, axis=1) < thr
    n = int(inl.sum())
    if n < p.min_inliers:
        return None, n
    R1, t1 = kabsch(Pj[inl], Pi[inl])
    if not p.refine_pnp:
        return make_T(R1, t1), n
    P3, uv = Pj[inl].astype(np.float64), fi.uv[ia][inl].astype(np.float64)
    Kf = np.asarray(K, float)
    rvec, _ = cv2.Rodrigues(R1)
    tvec = t1.reshape(3, 1).copy()
    keep = np.ones(n, bool)
    if p.pnp_ransac_px > 0:
        # slow movers (a forearm) pass the 3D threshold, which must allow for depth noise; pixels are ~10x
        # more precise: the static consensus in pixel space, then re-selection at 3 robust sigmas
        ok, rv, tv, cons = cv2.solvePnPRansac(P3, uv, Kf, None, iterationsCount=p.pnp_ransac_iters,
                                              reprojectionError=p.pnp_ransac_px, confidence=0.999, flags=cv2.SOLVEPNP_EPNP)
        if ok and cons is not None and len(cons) >= p.min_inliers:
            rvec, tvec = rv, tv
            keep = np.zeros(n, bool)
            keep[cons.ravel()] = True
    rvec, tvec = cv2.solvePnPRefineLM(P3[keep], uv[keep], Kf, np.zeros(5), rvec, tvec)
    for _ in range(p.reproj_iters):
        sel = reprojection_inliers(P3, uv, Kf, rvec, tvec, p)
        if sel.sum() < p.min_inliers:
            break
        keep = sel
        rvec, tvec = cv2.solvePnPRefineLM(P3[keep], uv[keep], Kf, np.zeros(5), rvec, tvec)
    return make_T(cv2.Rodrigues(rvec)[0], tvec.ravel()), int(keep.sum())


def reprojection_inliers(P: NDArray, uv: NDArray, K: NDArray, rvec: NDArray, tvec: NDArray, p: VOParams) -> NDArray[np.bool_]:
    """Points whose reprojection error is below ``max(p.reproj_min_px, p.reproj_sigmas * sigma)``.

    ``sigma`` is the robust per-axis pixel noise from the median residual norm (for isotropic
    Gaussian noise the norm is Rayleigh distributed, median ``1.1774 sigma``).

    Parameters
    ----------
    P : ndarray, shape (M, 3)
        Points of frame j (metres).
    uv : ndarray, shape (M, 2)
        Their matched pixels in frame i.
    K : ndarray, shape (3, 3)
    rvec, tvec : ndarray, shape (3, 1)
        Current ``T_j2i``.
    p : VOParams

    Returns
    -------
    keep : ndarray of bool, shape (M,)
    """
    pr, _ = cv2.projectPoints(P, rvec, tvec, K, np.zeros(5))
    r = np.linalg.norm(pr[:, 0] - uv, axis=1)
    sigma = float(np.median(r)) / 1.1774
    return r < max(p.reproj_min_px, p.reproj_sigmas * sigma)
