"""Depth-to-RGB registration: warp a depth image into the RGB camera.

Each valid depth pixel is back-projected with the depth intrinsics, moved into
the RGB camera with ``T_d2c`` and projected with the RGB intrinsics. Two splat
modes:

``footprint`` (default)
    The depth pixel's square footprint ``[u-1/2, u+1/2] x [v-1/2, v+1/2]`` is
    projected into the RGB image (first-order: scaled by
    ``(f_c / f_d) * (z_d / z_c)`` about the projected centre (exact for a
    pure translation between the cameras, first order for small rotations),
    plus a small
    ``margin``) and every RGB pixel whose centre falls inside it receives the
    sample's depth. This is the rectangle splat of RGB-D drivers (e.g.
    librealsense's ``align``). When the RGB camera samples the scene more
    finely than the depth camera (``f_c > f_d``), plain point splatting
    leaves pinholes in every surface; footprints tile the surface instead.
``point``
    Nearest pixel only (the classic forward warp; pinholes when ``f_c > f_d``).

Slope correction (default up to ``slope_max_pixels`` RGB pixels, i.e. 320x240 but
not 640x480, where it would halve the speed for 0.4 mm): the sample's depth is its value at the projected
centre; on a slanted surface a covered pixel up to ~0.8 px away sees another
depth. Each covered pixel gets ``z + g_u du + g_v dv`` with the depth gradient
per RGB pixel from central differences in the depth image (zero across depth
edges and holes). On noise-free simulated depth (1 mm quantisation) it took the
median error from 0.66 to 0.26 mm at 640x480 (1.26 to 0.26 mm at 320x240).

Collisions are resolved by a z-buffer (``np.minimum.at``: the nearest surface
wins). Pixels that receive no depth stay 0: nothing is interpolated.

Background bleeding: where a nearer surface is sampled with holes, farther
samples can land in those holes; and along silhouettes the background sample
of a depth pixel straddling the edge lands on RGB pixels of the object (the
edge is known to half a depth pixel only). Two filters, both on the registered
depth with holes as +inf and the threshold ``gap_abs + gap_rel * z``:

``opening``
    A grey-level opening (erosion then dilation, ``k x k``) removes every far
    "peak" narrower than the structuring element: a pixel deeper than the
    opening lies in a hole of a nearer surface and is zeroed. Background
    regions wider than the element are untouched.
``edge`` (default)
    A pixel deeper than the minimum of its ``k x k`` neighbourhood is zeroed:
    the above, plus a one-pixel band on the far side of every depth edge, where
    the value may belong to either surface. On simulated sessions this cut
    wrong-surface values from 0.48 % to 0.16 % of pixels for 0.7 % coverage.

Zeroed pixels are holes; nothing is filled.

Lens distortion is ignored (both images are assumed rectified; undistort
first for sensors with significant distortion).
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np
from numpy.typing import NDArray

from dynopets.calib.config import RegistrationParams
from dynopets.geometry.frustum import slab_box_in_depth

_DEFAULT = RegistrationParams()


@lru_cache(maxsize=8)
def _grid(key: tuple) -> tuple:
    """Per-pixel constants of the warp for one (K_d, K_c, T_d2c, size, margin).

    With the depth ray ``a = R @ K_d^-1 [u, v, 1]`` and ``p_c = z a + t``, the
    RGB column of a point is ``u_c = (z A_u + B_u) / (z a_z + t_z)``, shifted by
    +1 so that truncation equals floor for the clipped, non-negative footprint
    edges ``u_c +- h`` (``h`` constant: the ``z_d / z_c`` factor of the footprint
    size differs from 1 by ``t_z / z``, a few thousandths of a pixel).
    """
    fxd, fyd, cxd, cyd, wd, hd, fxc, fyc, cxc, cyc, R, t = key
    R = np.asarray(R, dtype=np.float64).reshape(3, 3)
    t = np.asarray(t, dtype=np.float64)
    u = (np.arange(wd, dtype=np.float64) - cxd) / fxd
    v = (np.arange(hd, dtype=np.float64) - cyd) / fyd
    ray = np.stack([np.tile(u, hd), np.repeat(v, wd), np.ones(hd * wd)])
    a = R @ ray
    Au = fxc * a[0] + (cxc + 1.0) * a[2]
    Av = fyc * a[1] + (cyc + 1.0) * a[2]
    f32 = lambda x: np.ascontiguousarray(x, dtype=np.float32)  # noqa: E731
    return (
        f32(a[2]),
        f32(Au),
        f32(Av),
        np.float32(fxc * t[0] + (cxc + 1.0) * t[2]),
        np.float32(fyc * t[1] + (cyc + 1.0) * t[2]),
        np.float32(t[2]),
    )


def _proj(z, A, B, inv):
    x = z * A
    x += B
    x *= inv
    return x


def _index(x, hi):
    return np.clip(x, 0, hi).astype(np.int32)


def _slopes(zc, ok, shape, rel, su, sv):
    """Depth gradient per RGB pixel (du, dv) of every sample, from central differences in the depth image.

    ``su, sv``: RGB pixels per depth pixel (``f_c / f_d``; the small ``z_d / z_c`` and
    rotation terms are neglected). Zero where a neighbour is missing or the depth
    jumps by more than ``rel * z`` (an edge: no common surface). Missing samples are
    NaN in the filtered image, so every comparison with them is false.
    """
    Z = np.where(ok, zc, np.float32(np.nan)).reshape(shape)
    lim = np.abs(Z)
    lim *= np.float32(0.5) * rel  # half differences are compared with rel * z / 2
    g = []
    for ker, scale in ((_KU, su), (_KV, sv)):
        dz = cv2.filter2D(Z, -1, ker, borderType=cv2.BORDER_CONSTANT)  # (Z[+1] - Z[-1]) / 2, 0 beyond the border
        with np.errstate(invalid="ignore"):
            keep = np.abs(dz) < lim
        dz *= np.float32(1.0 / scale)
        g.append(np.where(keep, dz, np.float32(0.0)).ravel())
    return g


_KU = np.array([[-0.5, 0.0, 0.5]], np.float32)
_KV = np.ascontiguousarray(_KU.T)


def _roi_region(roi: tuple[int, int, int, int], p: RegistrationParams, size_c: tuple[int, int]) -> tuple[tuple, tuple] | None:
    """The ROI clipped to the image, ``(u0, v0, u1, v1)``, and the region whose splat values it needs,
    ``(eu0, eu1, ev0, ev1)`` (the ROI grown by the bleed filter's reach); None when the ROI is empty."""
    H, W = size_c
    ru0, rv0 = max(0, int(roi[0])), max(0, int(roi[1]))
    ru1, rv1 = min(W, int(roi[2])), min(H, int(roi[3]))
    if ru1 <= ru0 or rv1 <= rv0:
        return None
    g = 0 if p.bleed_filter == "off" else (p.bleed_kernel // 2) * (2 if p.bleed_filter == "opening" else 1)
    return (ru0, rv0, ru1, rv1), (max(0, ru0 - g), min(W, ru1 + g), max(0, rv0 - g), min(H, rv1 + g))


def _roi_window(region: tuple[int, int, int, int], p: RegistrationParams, z: NDArray, az: NDArray, K_d: NDArray,
                K_c: NDArray, T: NDArray, shape_d: tuple[int, int], half_u: float, half_v: float) -> tuple[int, int, int, int] | None:
    """Depth rows ``[r0, r1)`` and columns ``[c0, c1)`` holding every sample whose footprint can reach ``region``.

    The samples' RGB depths lie in ``[z_min a_z,min + t_z, z_max a_z,max + t_z]`` (this frame's valid depth
    range; ``a_z`` the rays' z in the RGB frame); the window is
    :func:`dynopets.geometry.frustum.slab_box_in_depth` of the region grown by the footprint (plus 2 px) at
    those depths. None: no sample at all; the whole image when the slab reaches behind a camera.
    """
    hd, wd = shape_d
    pos = z[z > 0]
    if len(pos) == 0:
        return None
    eu0, eu1, ev0, ev1 = region
    tz = float(T[2, 3])
    azmin, azmax = float(az.min()), float(az.max())
    if azmin <= 0:
        return 0, hd, 0, wd
    zlo = max(float(pos.min()) * azmin + tz, p.min_depth_m)
    zhi = float(pos.max()) * azmax + tz
    if zhi <= zlo:
        return None
    box = slab_box_in_depth(K_c, K_d, T, (eu0 - half_u - 2.0, eu1 + half_u + 1.0), (ev0 - half_v - 2.0, ev1 + half_v + 1.0),
                            (zlo, zhi), shape_d)
    if box is None:
        return 0, hd, 0, wd
    r0, r1, c0, c1 = box
    return None if c1 <= c0 or r1 <= r0 else box


def register_depth(
    depth_d: NDArray[np.floating],
    K_d: NDArray[np.floating],
    T_d2c: NDArray[np.floating],
    K_c: NDArray[np.floating],
    size_c: tuple[int, int],
    params: RegistrationParams | None = None,
    roi: tuple[int, int, int, int] | None = None,
) -> NDArray[np.float32]:
    """Warp depth from the depth camera into the RGB camera with a z-buffer.

    Parameters
    ----------
    depth_d : ndarray, shape (Hd, Wd)
        Z-depth in the depth camera, metres; 0 = no measurement.
    K_d : ndarray, shape (3, 3)
        Depth camera intrinsics.
    T_d2c : ndarray, shape (4, 4)
        Depth camera frame -> RGB camera frame.
    K_c : ndarray, shape (3, 3)
        RGB camera intrinsics.
    size_c : (int, int)
        RGB image size ``(H, W)``.
    params : RegistrationParams, optional
        Splat mode, footprint margin and bleed filter (defaults: ``params.yaml``
        defaults of ``calib.registration``).
    roi : (u0, v0, u1, v1), optional
        Only the RGB pixels ``u0 <= u < u1, v0 <= v < v1`` are wanted (e.g. around the
        tracks): they get exactly the values of the full warp, every other pixel is 0.
        Only the samples whose footprint reaches the region (grown by the bleed filter's
        reach) are splatted, which is most of the cost.

    Returns
    -------
    depth_c : ndarray, shape (H, W), float32
        Z-depth in the RGB camera, metres; 0 where no depth landed.
    """
    p = _DEFAULT if params is None else params
    H, W = int(size_c[0]), int(size_c[1])
    hd, wd = depth_d.shape
    T = np.asarray(T_d2c, dtype=np.float64)
    K_d = np.asarray(K_d, dtype=np.float64)
    K_c = np.asarray(K_c, dtype=np.float64)
    if p.splat == "footprint":
        half_u = 0.5 * K_c[0, 0] / K_d[0, 0] + p.footprint_margin_px
        half_v = 0.5 * K_c[1, 1] / K_d[1, 1] + p.footprint_margin_px
    else:  # point: a one-pixel footprint = exactly the nearest pixel
        half_u = half_v = 0.5
    key = (
        K_d[0, 0], K_d[1, 1], K_d[0, 2], K_d[1, 2], wd, hd, K_c[0, 0], K_c[1, 1], K_c[0, 2], K_c[1, 2],
        tuple(T[:3, :3].ravel().tolist()), tuple(T[:3, 3].tolist()),
    )
    az, Au, Av, Bu, Bv, tz = _grid(key)
    hu, hv = np.float32(half_u), np.float32(half_v)
    z = np.ascontiguousarray(depth_d, dtype=np.float32).ravel()
    slopes = p.slope_correction and H * W <= p.slope_max_pixels
    if roi is not None:
        clipped = _roi_region(roi, p, (H, W))
        if clipped is None:
            return np.zeros((H, W), np.float32)
        (ru0, rv0, ru1, rv1), (eu0, eu1, ev0, ev1) = clipped
    if roi is not None and not slopes:  # (the slopes read depth-image neighbours: whole image)
        win = _roi_window((eu0, eu1, ev0, ev1), p, z, az, K_d, K_c, T, (hd, wd), half_u, half_v)
        if win is None:
            return np.zeros((H, W), np.float32)
        if win != (0, hd, 0, wd):  # only the depth pixels that can reach the region; elementwise below
            r0, r1, c0, c1 = win
            z, az, Au, Av = (np.ascontiguousarray(a.reshape(hd, wd)[r0:r1, c0:c1]).ravel() for a in (z, az, Au, Av))
    zc = z * az
    zc += tz
    ok = zc > np.float32(p.min_depth_m)
    ok &= z > 0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = np.float32(1.0) / zc
        # projected centres (+1-shifted pixel coordinates), footprint edges, first covered column/row, counts
        uc, vc = _proj(z, Au, Bu, inv), _proj(z, Av, Bv, inv)
        u0, nu = _index(uc - hu, W), _index(uc + hu, W)
        v0, nv = _index(vc - hv, H), _index(vc + hv, H)
    nu -= u0
    nv -= v0
    nu *= ok
    if slopes:  # first-order depth at each covered pixel centre
        gu, gv = _slopes(zc, ok, (hd, wd), np.float32(p.slope_edge_rel), K_c[0, 0] / K_d[0, 0], K_c[1, 1] / K_d[1, 1])
        with np.errstate(invalid="ignore", over="ignore"):  # invalid samples (nu = 0) go to the dump slot
            du0 = u0.astype(np.float32)
            du0 += np.float32(1.0)
            du0 -= uc
            dv0 = v0.astype(np.float32)
            dv0 += np.float32(1.0)
            dv0 -= vc
            du0 *= gu
            dv0 *= gv
            du0 += dv0
            zc = zc + du0
    else:
        gu = gv = None
    if roi is not None:
        # samples covering columns [u0, u0 + nu) and rows [v0, v0 + nv) of that region (nu = 0: invalid)
        sel = np.flatnonzero((nu > 0) & (u0 < eu1) & (u0 + nu > eu0) & (v0 < ev1) & (v0 + nv > ev0))
        zc, u0, v0, nu, nv = zc.take(sel), u0.take(sel), v0.take(sel), nu.take(sel), nv.take(sel)
        if gu is not None:
            gu, gv = gu.take(sel), gv.take(sel)
    lin0 = v0 * W
    lin0 += u0
    dump = H * W
    buf = np.full(H * W + 1, np.inf, dtype=np.float32)
    n_u, n_v = int(nu.max(initial=0)), int(nv.max(initial=0))
    for du in range(n_u):
        mu = nu > du
        # depth of every sample at footprint column du (slope term), then row dv: whole-array passes are
        # cheaper than gathering the gradients per footprint cell
        z_u = zc if gu is None or du == 0 else zc + np.float32(du) * gu
        for dv in range(n_v):
            m = mu & (nv > dv)
            z_uv = z_u if gv is None or dv == 0 else z_u + np.float32(dv) * gv
            if du == 0 and dv == 0:
                with np.errstate(invalid="ignore"):  # invalid samples (NaN depth with the slope term) hit the dump slot
                    np.minimum.at(buf, np.where(m, lin0, dump), z_uv)
            else:
                idx = np.flatnonzero(m)
                np.minimum.at(buf, lin0.take(idx) + (dv * W + du), z_uv.take(idx))
    img = buf[:dump].reshape(H, W)
    if p.bleed_filter != "off":
        ker = np.ones((p.bleed_kernel, p.bleed_kernel), np.uint8)
        ref = cv2.erode(img, ker)
        if p.bleed_filter == "opening":
            ref = cv2.dilate(ref, ker)
        with np.errstate(invalid="ignore", over="ignore"):
            ref *= np.float32(1.0 + p.bleed_gap_rel)
            ref += np.float32(p.bleed_gap_abs_m)
        img[img > ref] = np.inf
    img[img == np.inf] = 0.0
    if roi is not None:
        out = np.zeros((H, W), np.float32)
        out[rv0:rv1, ru0:ru1] = img[rv0:rv1, ru0:ru1]
        return out
    return img
