"""Depth-to-RGB registration against hand-built geometry, a ray-cast scene and a brute-force splat."""

import numpy as np
import pytest

from dynopets.calib.config import RegistrationParams
from dynopets.calib.depth_registration import register_depth
from dynopets.geometry import make_T, so3_exp
from tests.calib_synth import K_matrix, look_at, room_scene

POINT = RegistrationParams(splat="point", bleed_filter="off", slope_correction=False)
FOOT_NOFILTER = RegistrationParams(bleed_filter="off", slope_correction=False)


def _K(f, cx, cy):
    return np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]])


@pytest.mark.parametrize("params", [POINT, FOOT_NOFILTER])
def test_identity_extrinsic_same_intrinsics_is_identity(params):
    K = _K(500, 159.5, 119.5)
    d = np.random.default_rng(0).uniform(0.5, 2.0, (240, 320)).astype(np.float32)
    d[10:20, 10:20] = 0
    out = register_depth(d, K, np.eye(4), K, (240, 320), params)
    np.testing.assert_allclose(out, d, rtol=1e-6)


@pytest.mark.parametrize("params", [POINT, RegistrationParams()])
def test_plane_shift_matches_analytic_and_zbuffer_keeps_nearest(params):
    # fronto-parallel plane at 1 m, depth camera 5 cm to the left of the RGB camera
    Kd, Kc = _K(400, 160, 120), _K(500, 160, 120)
    d = np.full((240, 320), 1.0, np.float32)
    d[100:140, 140:180] = 0.5  # a near square occludes the plane
    T = np.eye(4)
    T[0, 3] = -0.05  # p_c = p_d - 5 cm in x
    out = register_depth(d, Kd, T, Kc, (240, 320), params)
    valid = out > 0
    # every value is one of the two true depths (nothing invented)
    assert np.all(np.isclose(out[valid], 1.0) | np.isclose(out[valid], 0.5))
    # the near square lands shifted by -f*0.05/0.5 = -50 px; its centre holds 0.5 (nearest wins)
    assert np.isclose(out[120, 160 - 50], 0.5)
    assert np.isclose(out[120, 300], 1.0)


def _square_scene(ratio=1.6):
    """Near square (0.5 m) over a far plane (1.5 m); RGB samples `ratio` times finer than depth."""
    Kd, Kc = _K(300, 160, 120), _K(300 * ratio, 160, 120)
    d = np.full((240, 320), 1.5, np.float32)
    d[80:160, 110:210] = 0.5
    T = np.eye(4)
    T[:2, 3] = [0.023, 0.011]
    # ground truth in the RGB camera: the near square's image
    u = (np.arange(320) - 160) / Kc[0, 0]
    v = (np.arange(240) - 120) / Kc[1, 1]
    X = u[None, :] * 0.5 - 0.023 + 0 * v[:, None]  # back to the depth frame at z = 0.5
    Y = v[:, None] * 0.5 - 0.011 + 0 * X
    ud, vd = X / 0.5 * 300 + 160, Y / 0.5 * 300 + 120
    near = (ud >= 109.5) & (ud < 209.5) & (vd >= 79.5) & (vd < 159.5)
    return Kd, Kc, d, T, near


def test_point_splat_bleeds_and_filter_zeroes_bleeding():
    Kd, Kc, d, T, near = _square_scene()
    raw = register_depth(d, Kd, T, Kc, (240, 320), POINT)
    inner = near.copy()
    inner[:3], inner[-3:], inner[:, :3], inner[:, -3:] = False, False, False, False
    import cv2
    inner = cv2.erode(inner.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    bleed_raw = np.isclose(raw, 1.5) & inner
    assert bleed_raw.sum() > 200  # the problem exists: background shows through pinholes
    for mode in ("opening", "edge"):
        filt = register_depth(d, Kd, T, Kc, (240, 320), RegistrationParams(splat="point", bleed_filter=mode))
        assert (np.isclose(filt, 1.5) & inner).sum() == 0  # ... and is removed, not filled
        assert np.all(np.isclose(filt[filt > 0], 0.5) | np.isclose(filt[filt > 0], 1.5))
        # the far plane away from the square keeps (almost) all its point samples
        far = ~cv2.dilate(near.astype(np.uint8), np.ones((9, 9), np.uint8)).astype(bool)
        assert (filt[far] > 0).sum() >= 0.99 * (raw[far] > 0).sum()


def test_edge_filter_clears_the_far_side_of_silhouettes():
    Kd, Kc, d, T, near = _square_scene()
    out = register_depth(d, Kd, T, Kc, (240, 320), RegistrationParams(bleed_filter="edge"))
    import cv2
    ring = cv2.dilate(near.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool) & ~near
    assert not np.isclose(out[ring], 1.5).any()  # no background value right next to the near square
    assert np.isclose(out[near & (out > 0)], 0.5).all()


def test_footprint_splat_has_no_pinholes_and_no_bleeding():
    Kd, Kc, d, T, near = _square_scene()
    out = register_depth(d, Kd, T, Kc, (240, 320), FOOT_NOFILTER)
    import cv2
    inner = cv2.erode(near.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert np.all(np.isclose(out[inner], 0.5))
    assert (out[~near] == 0).mean() < 0.2  # only the disoccluded strip beside the square is empty


def _brute_force(depth, Kd, T, Kc, H, W, half_u, half_v):
    """Independent per-sample loop of the footprint splat with an explicit z-buffer."""
    out = np.full((H, W), np.inf)
    for vd in range(depth.shape[0]):
        for ud in range(depth.shape[1]):
            z = float(depth[vd, ud])
            if z <= 0:
                continue
            p = T[:3, :3] @ (z * np.linalg.solve(Kd, [ud, vd, 1.0])) + T[:3, 3]
            if p[2] <= 1e-4:
                continue
            uc = Kc[0, 0] * p[0] / p[2] + Kc[0, 2]
            vc = Kc[1, 1] * p[1] / p[2] + Kc[1, 2]
            su, sv = half_u, half_v  # constant footprint half-size (see depth_registration._grid)
            for iv in range(H):
                for iu in range(W):
                    if uc - su < iu <= uc + su and vc - sv < iv <= vc + sv:
                        out[iv, iu] = min(out[iv, iu], p[2])
    out[np.isinf(out)] = 0
    return out


def test_vectorised_splat_equals_brute_force():
    rng = np.random.default_rng(3)
    Kd, Kc = _K(40, 15.5, 11.5), _K(55, 16.0, 12.0)
    d = rng.uniform(0.6, 1.2, (24, 32)).astype(np.float32)
    d[rng.random(d.shape) < 0.1] = 0
    T = make_T(so3_exp([0.01, -0.02, 0.015]), [0.03, -0.01, 0.005])
    p = RegistrationParams(bleed_filter="off", slope_correction=False)
    fast = register_depth(d, Kd, T, Kc, (24, 32), p)
    half = 0.5 * 55 / 40 + p.footprint_margin_px
    slow = _brute_force(d, Kd, T, Kc, 24, 32, half, half)
    differ = ~np.isclose(fast, slow, atol=1e-5)
    assert differ.sum() <= 2  # float32 vs float64 ties on footprint boundaries only
    assert (fast > 0).sum() > 0.8 * fast.size


def test_raycast_scene_against_rgb_frame_depth():
    """Acceptance-style check on an exact ray-cast room (depth 1 mm quantised)."""
    sc = room_scene()
    H, W = 240, 320
    Kd, Kc = K_matrix(237.5, 159.5, 119.5), K_matrix(305, 160.5, 119.0)
    T_d2c = make_T(so3_exp([0.004, -0.006, 0.002]), [-0.025, 0.0005, 0.001])
    T_c2w = look_at([0.0, 0.2, 1.2], [0.2, 1.0, 0.8])
    gt = sc.render(Kc, T_c2w, H, W)
    dd = np.round(sc.render(Kd, T_c2w @ T_d2c, H, W) / 0.001) * 0.001
    out = register_depth(dd.astype(np.float32), Kd, T_d2c, Kc, (H, W))
    has = gt > 0
    both = has & (out > 0)
    err = np.abs(out - gt)
    assert np.median(err[both]) <= 0.002
    assert (both & (err > 0.01)).sum() < 0.01 * has.sum()
    assert both.sum() > 0.9 * has.sum()


def test_slope_correction_on_a_tilted_plane():
    """A plane tilted 60 deg (depth changes ~6 mm per RGB pixel): exact depth at pixel centres with the correction."""
    Kd, Kc = _K(300, 160, 120), _K(460, 160, 120)
    n = np.array([0.0, np.sin(np.radians(60)), -np.cos(np.radians(60))])  # plane n . p = -d in the depth frame
    d0 = 1.0
    v, u = np.mgrid[0:240, 0:320].astype(float)
    ray = np.stack([(u - 160) / 300, (v - 120) / 300, np.ones_like(u)], -1)
    z = d0 / -(ray @ n) * 1.0
    T = np.eye(4)
    T[:3, 3] = [0.02, 0.004, 0.0]
    depth = np.where((z > 0.3) & (z < 4), z, 0).astype(np.float32)
    # reference: the same plane seen from the RGB camera (plane moves with the camera shift)
    rc = np.stack([(u - 160) / 460, (v - 120) / 460, np.ones_like(u)], -1)
    # p_c = p_d + t; plane in the RGB frame: n . (p_c - t) = -d0
    zc_true = (-d0 + n @ T[:3, 3]) / (rc @ n)
    for corr, tol in ((False, 0.002), (True, 0.0002)):
        out = register_depth(depth, Kd, T, Kc, (240, 320), RegistrationParams(slope_correction=corr, bleed_filter="off"))
        m = (out > 0) & (zc_true > 0.35) & (zc_true < 3.5)
        m[:5], m[-5:], m[:, :5], m[:, -5:] = False, False, False, False
        err = np.abs(out - zc_true)[m]
        if corr:
            assert np.median(err) < tol and np.percentile(err, 99) < 5 * tol
        else:
            assert np.median(err) > 0.0005  # without it, the footprint offsets show on the slope


def test_slope_correction_only_up_to_slope_max_pixels():
    """640x480 RGB is above the default limit (speed): identical to no correction; a higher limit applies it."""
    Kd, Kc = _K(300, 160, 120), _K(610, 320, 240)
    v, u = np.mgrid[0:240, 0:320].astype(np.float32)
    depth = (0.8 + 0.004 * u + 0.002 * v).astype(np.float32)  # slanted plane-like ramp
    T = make_T(so3_exp([0.0, 0.01, 0.0]), [0.02, 0.0, 0.0])
    size = (480, 640)
    assert size[0] * size[1] > RegistrationParams().slope_max_pixels
    off = register_depth(depth, Kd, T, Kc, size, RegistrationParams(slope_correction=False))
    np.testing.assert_array_equal(register_depth(depth, Kd, T, Kc, size), off)
    on = register_depth(depth, Kd, T, Kc, size, RegistrationParams(slope_max_pixels=10**7))
    assert np.abs(on - off)[(on > 0) & (off > 0)].max() > 1e-4


@pytest.mark.parametrize("params", [POINT, FOOT_NOFILTER, RegistrationParams(), RegistrationParams(bleed_filter="opening"),
                                    RegistrationParams(slope_max_pixels=10**7)])
@pytest.mark.parametrize("size", [(240, 320), (480, 640)])
def test_roi_equals_the_full_warp_inside_and_is_zero_outside(params, size):
    """A region of interest changes nothing inside it: the same values bit for bit (a ray-cast room)."""
    H, W = size
    Kd = K_matrix(0.62 * W, 0.5 * W - 2.3, 0.5 * H + 1.7)
    Kc = K_matrix(0.88 * W, 0.5 * W + 1.1, 0.5 * H - 0.6)
    T = make_T(so3_exp(np.array([0.004, -0.021, 0.003])), np.array([-0.032, -0.006, 0.0014]))
    rng = np.random.default_rng(7)
    d = rng.uniform(0.4, 2.5, (3 * H // 4, 3 * W // 4)).astype(np.float32)
    d[d < 0.6] = 0  # holes
    hd, wd = d.shape
    d[hd // 3 : hd // 2, wd // 3 : wd // 2] = 0.45  # a near block: edges for the bleed filter and the z-buffer
    full = register_depth(d, Kd, T, Kc, size, params)
    vv, uu = np.nonzero(np.isclose(full, 0.45, atol=0.01))
    assert len(uu) > 100, "the near block must be in view"
    around = (int(uu.min()) - 9, int(vv.min()) - 7, int(uu.max()) + 12, int(vv.max()) + 5)  # the block's edges
    rois = [(0, 0, W, H), around, (W - 60, H - 50, W + 40, H + 30), (-5, -9, 20, 11), (70, 70, 71, 71), (50, 50, 50, 90)]
    for r in rois:
        out = register_depth(d, Kd, T, Kc, size, params, roi=r)
        u0, v0, u1, v1 = max(0, r[0]), max(0, r[1]), min(W, r[2]), min(H, r[3])
        inside = np.zeros((H, W), bool)
        inside[v0:v1, u0:u1] = True
        assert np.array_equal(out[inside], full[inside]), r
        assert not out[~inside].any(), r
        if r == rois[1]:  # not vacuous: a region with depth, holes and the near block's edge
            z = out[inside]
            assert (z > 0).mean() > 0.2 and (z == 0).any() and np.isclose(z, 0.45, atol=0.01).any() and (z > 0.6).any()
