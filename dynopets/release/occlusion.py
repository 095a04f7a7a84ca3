"""Which silhouette pixels of a rendered model are visible in a depth image.

Two tests, both on distances along the ray (``dist = z * sqrt(1 + x_n^2 + y_n^2)``)
and ``diff = dist_model - dist_scene`` (positive: the scene is in front of the model):

``bop`` (BOP toolkit ``visibility._estimate_visib_mask``; Hodan et al., ECCVW 2016, eq. 14)
    visible iff ``diff <= delta``; pixels without depth are visible (``bop19``) or not (``bop18``).
    This is what ``scripts/calc_gt_info.py`` computes.

``hysteresis`` (dynopets; the default)
    The BOP test misses two kinds of occluder that hand-held objects always have: fingers resting
    on the surface (closer than ``delta``), and the holes real sensors leave along depth edges
    (``bop19`` counts every hole as visible). This test keeps BOP's ``diff > delta`` as *strong*
    evidence of occlusion and extends it like Canny's hysteresis thresholds: a pixel with
    ``diff > delta_low`` is hidden too when it is 8-connected to a strong pixel through such
    pixels (an occluder is a connected surface; noise alone rarely exceeds ``delta`` and needs a
    seed to grow). A connected weak region of at least ``min_area`` pixels is an occluder even
    without a strong pixel (noise cannot form one). A pixel without depth is first tested along
    the raw depth camera's ray (:func:`hole_state_from_depth_camera`); if that cannot decide, it
    takes the state of the nearest measured silhouette pixel within ``hole_radius`` pixels, and
    beyond that radius follows ``bop19`` / ``bop18``. With no hole and no near-surface occluder
    both tests agree; the hysteresis test only ever adds hidden pixels to BOP's.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.release.errors import ReleaseError


@lru_cache(maxsize=16)
def _ray_norm(fx: float, fy: float, cx: float, cy: float, w: int, h: int) -> NDArray[np.float64]:
    xn = (np.arange(w) - cx) / fx
    yn = (np.arange(h) - cy) / fy
    return np.sqrt(1.0 + xn[None, :] ** 2 + yn[:, None] ** 2)


def ray_norm(K: NDArray, size: tuple[int, int]) -> NDArray[np.float64]:
    """``sqrt(1 + x_n^2 + y_n^2)`` per pixel, shape (H, W): ray distance per unit z-depth (cached)."""
    return _ray_norm(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), int(size[1]), int(size[0]))


def visible_bop(d_scene: NDArray, d_model: NDArray, norm: NDArray, delta: float, mode: str = "bop19") -> NDArray[np.bool_]:
    """BOP visibility test, element-wise.

    Parameters
    ----------
    d_scene, d_model : ndarray, same shape
        Measured and rendered z-depth (mm), 0 = none.
    norm : ndarray, same shape
        :func:`ray_norm` at the same pixels.
    delta : float
        Tolerance (mm).
    mode : {"bop19", "bop18"}

    Returns
    -------
    visible : ndarray of bool, same shape
    """
    diff = (d_model - d_scene) * norm  # same pixel, same ray: dist difference = z difference * norm
    if mode == "bop19":
        return ((diff <= delta) | (d_scene == 0)) & (d_model > 0)
    if mode == "bop18":
        return (diff <= delta) & (d_scene > 0) & (d_model > 0)
    raise ReleaseError(f"unknown visibility mode {mode!r}; use bop19 or bop18")


def visib_mask(d_scene_mm: NDArray, d_model_mm: NDArray, K: NDArray, delta_mm: float, mode: str = "bop19") -> NDArray[np.bool_]:
    """BOP visible-surface mask from depth images.

    Parameters
    ----------
    d_scene_mm, d_model_mm : ndarray, shape (H, W)
        Measured and rendered z-depth (mm), 0 = none.
    K : ndarray, shape (3, 3)
    delta_mm : float
    mode : {"bop19", "bop18"}

    Returns
    -------
    visib : ndarray, shape (H, W), bool
    """
    d_s = np.asarray(d_scene_mm, dtype=np.float64)
    return visible_bop(d_s, np.asarray(d_model_mm, dtype=np.float64), ray_norm(K, d_s.shape), delta_mm, mode)


def visible_hysteresis(
    u: NDArray[np.integer],
    v: NDArray[np.integer],
    d_scene: NDArray,
    d_model: NDArray,
    norm: NDArray,
    delta: float,
    delta_low: float,
    hole_radius: float,
    holes_visible: bool = True,
    self_radius: int = 0,
    min_area: int = 0,
    hole_state: NDArray[np.int8] | None = None,
) -> NDArray[np.bool_]:
    """Hysteresis visibility test on the silhouette pixels (see the module docstring).

    Parameters
    ----------
    u, v : ndarray, shape (M,)
        Silhouette pixels (column, row), in the image.
    d_scene, d_model, norm : ndarray, shape (M,)
        Measured and rendered z-depth (mm, 0 = none) and :func:`ray_norm` there.
    delta : float
        Strong occlusion threshold (mm), BOP's delta.
    delta_low : float
        Weak threshold (mm), ``<= delta``.
    hole_radius : float
        A hole takes the state of the nearest measured pixel within this many pixels.
    holes_visible : bool
        State of holes farther than that (``bop19``: True).
    self_radius : int
        Self-occlusion tolerance (pixels): next to a depth edge of the model itself (the
        nearest model surface within this radius is more than ``delta`` in front), occlusion
        is measured against that nearer surface, so a registered depth that is the object
        itself, displaced across its own depth edge by the registration's footprint, is not
        an occluder. 0: the pixel's own model depth only.
    min_area : int
        A weak component (``diff > delta_low``) of at least this many pixels is an occluder
        even without a strong pixel (a fingertip seen end-on never exceeds ``delta``); 0: off.
    hole_state : ndarray, shape (M,), int8, optional
        Per pixel, for holes: 0 visible, 1 hidden, -1 unknown (:func:`hole_state_from_depth_camera`);
        known states override the nearest-measured-pixel rule.

    Returns
    -------
    visible : ndarray, shape (M,), bool
    """
    M = len(u)
    if M == 0:
        return np.zeros(0, bool)
    if delta_low > delta:
        raise ReleaseError(f"visib_delta_low_mm ({delta_low}) must not exceed visib_delta_mm ({delta})")
    cu, cv = u - u.min(), v - v.min()
    h, w = int(cv.max()) + 1, int(cu.max()) + 1
    measured = d_scene > 0
    d_front = np.asarray(d_model, dtype=np.float64)
    if self_radius > 0:  # nearest model surface within self_radius px (off-silhouette pixels: +inf)
        zm = np.full((h + 2 * self_radius, w + 2 * self_radius), np.inf, np.float32)
        zm[cv + self_radius, cu + self_radius] = d_front
        k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * self_radius + 1, 2 * self_radius + 1))
        zmin = cv2.erode(zm, k, borderType=cv2.BORDER_CONSTANT, borderValue=np.inf)
        zmin = zmin[cv + self_radius, cu + self_radius].astype(np.float64)
        edge = (d_front - zmin) * norm > delta  # a depth edge of the model itself within the radius
        d_front = np.where(edge, zmin, d_front)
    diff = (d_front - d_scene) * norm
    strong = measured & (diff > delta)
    weak = measured & (diff > delta_low)
    hidden = np.zeros(M, bool)
    if strong.any() or (min_area > 0 and weak.sum() >= min_area):
        img = np.zeros((h, w), np.uint8)
        img[cv[weak], cu[weak]] = 1
        n_lab, lab = cv2.connectedComponents(img, connectivity=8)
        L = lab[cv, cu]
        seeds = np.zeros(n_lab, bool)
        seeds[L[strong]] = True
        if min_area > 0:
            seeds |= np.bincount(L[weak], minlength=n_lab) >= min_area
        seeds[0] = False
        hidden = weak & seeds[L]
    hole = ~measured
    if hole.any():
        state = np.full(hole.sum(), not holes_visible)
        if measured.any():
            src = np.ones((h, w), np.uint8)
            src[cv[measured], cu[measured]] = 0  # distance transform: distance to the nearest zero pixel
            dist, lab = cv2.distanceTransformWithLabels(src, cv2.DIST_L2, 5, labelType=cv2.DIST_LABEL_PIXEL)
            of_label = np.zeros(lab.max() + 1, bool)
            of_label[lab[cv[measured], cu[measured]]] = hidden[measured]
            near = dist[cv[hole], cu[hole]] <= hole_radius
            state = np.where(near, of_label[lab[cv[hole], cu[hole]]], state)
        if hole_state is not None:
            known = hole_state[hole] >= 0
            state = np.where(known, hole_state[hole] == 1, state)
        hidden[hole] = state
    return ~hidden


def hole_state_from_depth_camera(
    u: NDArray[np.integer],
    v: NDArray[np.integer],
    z_model_mm: NDArray,
    K_c: NDArray,
    depth_d_mm: NDArray,
    K_d: NDArray,
    T_d2c: NDArray,
    delta_low: float,
    delta: float,
) -> NDArray[np.int8]:
    """State of registered-depth holes from the raw depth camera: 0 visible, 1 hidden, -1 unknown.

    A hole of the registered depth at RGB pixel ``p`` is tested along the depth camera's ray
    to the model point ``X_p`` (``p`` back-projected at the model depth). Let ``D`` be the raw
    depths of the 3x3 depth pixels around ``X_p``'s projection (an occluder edge within one
    depth pixel of the ray) and ``z_d`` the depth of ``X_p`` in the depth camera:

    - some measured ``D < z_d - delta`` whose point ``Y`` re-projects into the RGB camera within
      half a depth sample's diagonal (``sqrt(1/2) max(1, f_c / f_d)`` px) of ``p``: an occluder
      lies on ``p``'s RGB ray -> hidden;
    - otherwise, at least one measured ``D`` and none ``< z_d - delta_low``: the depth camera saw
      the model surface around ``X_p`` with nothing in front; the hole is a registration pinhole
      or a parallax disocclusion -> visible;
    - otherwise (no measurement, an occluder near the ray that does not cover ``p``, outside the
      depth image) -> unknown (the caller's rule).

    Parameters
    ----------
    u, v : ndarray, shape (M,)
        Hole pixels in the RGB image (column, row).
    z_model_mm : ndarray, shape (M,)
        Model z-depth there (mm, RGB camera).
    K_c, K_d : ndarray, shape (3, 3)
        RGB and depth camera matrices.
    depth_d_mm : ndarray, shape (Hd, Wd)
        Raw depth in the depth camera (mm), 0 = none.
    T_d2c : ndarray, shape (4, 4)
        Depth camera -> RGB camera (metres).
    delta_low, delta : float
        Consistency and occlusion tolerances (mm).

    Returns
    -------
    state : ndarray, shape (M,), int8
    """
    M = len(u)
    state = np.full(M, -1, np.int8)
    if M == 0:
        return state
    z = np.asarray(z_model_mm, np.float64)
    X_c = np.stack([(u - K_c[0, 2]) / K_c[0, 0] * z, (v - K_c[1, 2]) / K_c[1, 1] * z, z], axis=1)
    T = np.asarray(T_d2c, np.float64)
    R_cd, t_cd = T[:3, :3].T, -T[:3, :3].T @ (T[:3, 3] * 1000.0)  # RGB -> depth camera, mm
    X_d = X_c @ R_cd.T + t_cd
    zd = X_d[:, 2]
    ok = zd > 1e-6
    ud = np.rint(K_d[0, 0] * X_d[:, 0] / np.where(ok, zd, 1.0) + K_d[0, 2]).astype(np.int64)
    vd = np.rint(K_d[1, 1] * X_d[:, 1] / np.where(ok, zd, 1.0) + K_d[1, 2]).astype(np.int64)
    Hd, Wd = depth_d_mm.shape
    ok &= (ud >= 0) & (ud < Wd) & (vd >= 0) & (vd < Hd)
    n_meas = np.zeros(M, np.int64)
    n_front = np.zeros(M, np.int64)
    covers = np.zeros(M, bool)
    tol = np.sqrt(0.5) * max(1.0, float(K_c[0, 0] / K_d[0, 0]))  # half the diagonal of a depth sample in RGB px
    for dv_ in (-1, 0, 1):  # the 3x3 depth pixels around the projection: an occluder edge within a depth pixel
        for du_ in (-1, 0, 1):
            a, b = np.clip(ud + du_, 0, Wd - 1), np.clip(vd + dv_, 0, Hd - 1)
            D = np.where(ok, depth_d_mm[b, a], 0.0).astype(np.float64)
            m = D > 0
            n_meas += m
            n_front += m & (D < zd - delta_low)
            occ = m & (D < zd - delta)
            if occ.any():
                Y_d = np.stack([(a[occ] - K_d[0, 2]) / K_d[0, 0] * D[occ], (b[occ] - K_d[1, 2]) / K_d[1, 1] * D[occ],
                                D[occ]], axis=1)
                Y_c = Y_d @ T[:3, :3].T + T[:3, 3] * 1000.0
                qu = K_c[0, 0] * Y_c[:, 0] / Y_c[:, 2] + K_c[0, 2]
                qv = K_c[1, 1] * Y_c[:, 1] / Y_c[:, 2] + K_c[1, 2]
                covers[np.flatnonzero(occ)[np.hypot(qu - u[occ], qv - v[occ]) <= tol]] = True
    state[ok & (n_meas > 0) & (n_front == 0)] = 0
    state[ok & covers] = 1
    return state
