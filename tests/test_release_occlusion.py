"""Hysteresis visibility parts on hand-built cases: occluder-area seeds and the depth-camera ray test for holes."""

from __future__ import annotations

import numpy as np

from dynopets.release.occlusion import hole_state_from_depth_camera, visible_hysteresis

K = np.array([[300.0, 0, 40.0], [0, 300.0, 30.0], [0, 0, 1]])


def _grid(w: int = 40, h: int = 30):
    v, u = np.mgrid[0:h, 0:w]
    return u.ravel(), v.ravel()


def test_unseeded_weak_blob_is_an_occluder_only_when_large_enough():
    """A fingertip 10 mm above the surface never passes BOP's 15 mm, but 12 connected pixels are no noise."""
    u, v = _grid()
    dm = np.full(u.shape, 600.0)
    ds = dm.copy()
    blob = (u >= 10) & (u < 14) & (v >= 10) & (v < 13)  # 12 px, 10 mm in front
    speck = (u == 30) & (v == 20)  # one noisy pixel, also 10 mm in front
    ds[blob | speck] -= 10.0
    norm = np.ones(u.shape)
    vis_off = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 3.0, min_area=0)
    assert vis_off.all()  # no strong seed: the plain hysteresis keeps everything visible
    vis = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 3.0, min_area=8)
    assert not vis[blob].any() and vis[speck].all() and vis[~blob].all()
    too_small = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 3.0, min_area=13)
    assert too_small.all()


def test_known_hole_states_override_the_nearest_pixel_rule():
    u, v = _grid()
    dm = np.full(u.shape, 600.0)
    ds = dm.copy()
    ds[u < 10] -= 40.0  # an occluder on the left
    hole = (u >= 10) & (u < 13)  # holes right beside it: the nearest measured pixel is hidden for u = 10
    ds[hole] = 0.0
    norm = np.ones(u.shape)
    base = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 6.0)
    assert not base[hole & (u == 10)].any()
    state = np.full(u.shape, -1, np.int8)
    state[hole] = 0  # the depth camera saw the surface there
    vis = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 6.0, hole_state=state)
    assert vis[hole].all() and not vis[u < 10].any()


def test_ray_test_visible_hidden_unknown_with_closed_form_geometry():
    """Depth camera = RGB camera shifted by b along x (same K): a point at depth z appears f b / z px apart.

    Model points on a plane at 600 mm project f b / z = 25 px to the left in the depth image; an occluder at
    z_occ re-projects f b / z_occ px to the right of its depth column.
    """
    b, z_obj = 0.05, 600.0
    T_d2c = np.eye(4)
    T_d2c[0, 3] = b  # X_c = X_d + (b, 0, 0)
    H, W = 60, 80
    ud = np.arange(W)[None, :].repeat(H, 0)

    def state(raw, u_c):
        u_c = np.asarray(u_c)
        return hole_state_from_depth_camera(u_c, np.full(len(u_c), 30), np.full(len(u_c), z_obj), K,
                                            raw.astype(float), K, T_d2c, 5.0, 15.0)

    raw = np.full((H, W), z_obj)
    raw[:, 48:54] = 0.0  # a hole of the depth camera itself
    # u_c = 65 -> depth column 40: plane all around, nothing in front -> visible; u_c = 75 -> column 50: no data
    assert list(state(raw, [65, 75])) == [0, -1]
    # an occluder 20 mm in front (z 580) over depth columns < 30: it re-projects 300 * 50 / 580 = 25.86 px to
    # the right, so depth column 19 lands at RGB 44.86, within half a sample diagonal (0.71 px) of u_c = 45,
    # whose model point projects to column 20 -> the occluder is on the RGB ray: hidden
    near = np.where(ud < 30, 580.0, z_obj)
    assert state(near, [45])[0] == 1
    # an occluder 100 mm in front (z 500) re-projects 30 px to the right: from columns 19-21 it lands at
    # 49-51, not on u_c = 45 (parallax): it hides the point from the depth camera only -> unknown, not hidden
    far = np.where(ud < 30, 500.0, z_obj)
    assert state(far, [45])[0] == -1
    # at the occluder's edge: in RGB it ends at 29.5 + 25.86 = 55.36 px, so 55 is under it and 56 beside it
    assert list(state(near, [55, 56])) == [1, 0]
