"""masked_cloud back-projects only the depth window that can reach the mask: the same points, in the same order."""

from __future__ import annotations

import numpy as np
import pytest

from dynopets.absolute.cloud import Camera, masked_cloud
from dynopets.geometry import make_T, so3_exp


def _cams(W=640, H=480, wd=480, hd=360):
    Kc = np.array([[563.0, 0, 321.9], [0, 563.1, 243.2], [0, 0, 1]])
    Kd = np.array([[349.5, 0, 237.9], [0, 349.5, 181.2], [0, 0, 1]])
    return Camera(Kd, np.zeros(5), wd, hd), Camera(Kc, np.zeros(5), W, H)


def _same(a, b):
    (pa, ca), (pb, cb) = a, b
    assert pa.shape == pb.shape and np.array_equal(pa, pb)
    assert (ca is None) == (cb is None)
    if ca is not None:
        assert ca.shape == cb.shape and np.array_equal(ca, cb)


@pytest.mark.parametrize("stride", [1, 2])
@pytest.mark.parametrize("baseline", [True, False])  # without a baseline the window is tight (no parallax)
def test_window_gives_the_whole_image_points(stride, baseline):
    cam_d, cam_c = _cams()
    rng = np.random.default_rng(11)
    T = make_T(so3_exp(np.array([0.0002, -0.0212, 0.0007])), np.array([-0.0317, -0.0063, 0.0014]) if baseline else np.zeros(3))
    # a scene: background wall, an object in front, holes
    hd, wd = 360, 480
    depth = np.full((hd, wd), 1.8, np.float32) + rng.normal(0, 0.01, (hd, wd)).astype(np.float32)
    depth[120:250, 150:300] = 0.55 + rng.normal(0, 0.002, (130, 150)).astype(np.float32)
    depth[rng.random((hd, wd)) < 0.05] = 0
    K = cam_d.K.copy()
    if stride > 1:
        depth = depth[::stride, ::stride]
        K[:2] /= stride
    cam = Camera(K, cam_d.dist, depth.shape[1], depth.shape[0])
    rgb = rng.integers(0, 255, (480, 640, 3), dtype=np.uint8)
    masks = []
    m = np.zeros((480, 640), bool)
    m[170:330, 200:380] = True  # over the object
    masks.append(m)
    m = np.zeros((480, 640), bool)
    m[0:40, 600:640] = True  # at the image corner
    m[300:310, 10:30] = True  # and a second blob far away
    masks.append(m)
    m = np.zeros((480, 640), bool)
    m[200, 200] = True  # erodes to nothing
    masks.append(m)
    masks.append(rng.random((480, 640)) < 0.002)  # scattered
    # a ring of wall just outside the object's silhouette: its blocks also hold the nearer object points,
    # which hide it in the z-buffer; a window that missed them would keep the ring
    import cv2

    obj, _ = masked_cloud(depth, cam, T, cam_c, np.ones((480, 640), bool), None, 0.2, 1.0, 0, 1, crop=False)
    uv = np.round(obj[:, :2] / obj[:, 2:] * [cam_c.K[0, 0], cam_c.K[1, 1]] + cam_c.K[:2, 2]).astype(int)
    sil = np.zeros((480, 640), np.uint8)
    sil[uv[:, 1], uv[:, 0]] = 1
    sil = cv2.morphologyEx(sil, cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    ring = cv2.dilate(sil, np.ones((9, 9), np.uint8)).astype(bool) & ~sil.astype(bool)
    masks.append(ring)
    n_points = []
    for mask in masks:
        for erode in (0, 2):
            for col in (None, rgb):
                for block in (1, 2, 3, 8):
                    args = (depth, cam, T, cam_c, mask, col, 0.2, 3.0, erode, block)
                    _same(masked_cloud(*args), masked_cloud(*args, crop=False))
        n_points.append(len(masked_cloud(depth, cam, T, cam_c, mask, None, 0.2, 3.0, 2)[0]))
    assert n_points[0] > 1000 and n_points[1] > 50 and n_points[2] == 0, n_points
    # the ring loses points to the z-buffer (its blocks' object points) that it keeps without the object
    ring_pts = masked_cloud(depth, cam, T, cam_c, ring, None, 0.2, 3.0, 0, 8)[0]
    alone = masked_cloud(depth, cam, T, cam_c, ring, None, 1.0, 3.0, 0, 8)[0]  # the object's depth excluded
    assert len(ring_pts) < len(alone), (len(ring_pts), len(alone))


def test_no_window_with_distortion_still_correct():
    cam_d, cam_c = _cams()
    cam_c = Camera(cam_c.K, np.array([0.05, -0.01, 0, 0, 0]), 640, 480)
    depth = np.full((360, 480), 0.7, np.float32)
    mask = np.zeros((480, 640), bool)
    mask[200:260, 300:360] = True
    args = (depth, cam_d, np.eye(4), cam_c, mask, None, 0.2, 3.0, 1)
    a = masked_cloud(*args)
    _same(a, masked_cloud(*args, crop=False))
    assert len(a[0]) > 100
