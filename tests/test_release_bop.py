"""BOP export against a hand-built scene with analytic ground truth, and the BOP importer round trip."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from release_scene import BOX, analytic_counts, box_mesh, rig, write_box_session

from dynopets.geometry import inv_T
from dynopets.release.bop_json import bop_json_text, read_bop_scene, read_models_info, read_test_targets
from dynopets.release.config import ReleaseParams
from dynopets.release.errors import ReleaseError
from dynopets.release.export import export_release
from dynopets.release.model import compute_model_info, diameter, load_object_model
from dynopets.release.sequence import SequenceAnnotation
from dynopets.release.occlusion import visib_mask, visible_hysteresis
from dynopets.release.visibility import ModelRenderer, bbox_xywh

N = 8
INVALID_POSE, INVALID_CAM = 2, 3


@pytest.fixture(scope="module")
def box_release(tmp_path_factory) -> tuple[Path, dict, SequenceAnnotation]:
    tmp = tmp_path_factory.mktemp("boxrel")
    truth = write_box_session(tmp / "boxseq", n=N)
    valid = np.ones(N, bool)
    valid[INVALID_POSE] = False
    cam_ok = np.ones(N, bool)
    cam_ok[INVALID_CAM] = False
    seq = SequenceAnnotation(tmp / "boxseq", truth["T_o2c"], valid, load_object_model(truth["model_dir"], 7),
                             truth["T_c2m"], cam_ok, None, scene_id=3)
    man = export_release([seq], tmp / "rel", ReleaseParams())
    assert man["status"] == "complete", man["failed"]
    return tmp / "rel", truth, seq


def test_visibility_matches_analytic_occlusion(box_release):
    rel, truth, seq = box_release
    sc = read_bop_scene(rel / "bop" / "test" / "000003")
    errs = []
    for i in np.flatnonzero(seq.valid):
        info = sc.gt_info[int(sc.im_ids[i])][0]
        n_all, n_img, n_vis = analytic_counts(truth["T_o2c"][i], truth["x_occ"][i])
        # whole silhouette (3x canvas) equals the convex hull count up to pixels whose centre is on an edge
        assert abs(info["px_count_all"] - n_all) <= max(2, 0.002 * n_all), (i, info, n_all)
        assert info["px_count_visib"] <= info["px_count_all"]
        errs.append(abs(info["visib_fract"] - n_vis / n_all))
    # default "hysteresis" test: the acceptance bound of issue 9
    assert max(errs) <= 0.02, errs
    # the truncated frame: silhouette extends past the image, so visib_fract < in-image fraction
    last = sc.gt_info[N - 1][0]
    n_all, n_img, _ = analytic_counts(truth["T_o2c"][N - 1], truth["x_occ"][N - 1])
    assert n_img < n_all and last["px_count_all"] > n_img
    assert last["bbox_obj"][0] + last["bbox_obj"][2] >= rig()[0]  # box reaches past the right border


def test_masks_match_gt_info(box_release):
    rel, _, seq = box_release
    sc = read_bop_scene(rel / "bop" / "test" / "000003")
    for i in np.flatnonzero(seq.valid):
        im = int(sc.im_ids[i])
        info = sc.gt_info[im][0]
        m = cv2.imread(str(rel / f"bop/test/000003/mask/{im:06d}_000000.png"), cv2.IMREAD_GRAYSCALE) > 0
        mv = cv2.imread(str(rel / f"bop/test/000003/mask_visib/{im:06d}_000000.png"), cv2.IMREAD_GRAYSCALE) > 0
        assert mv.sum() == info["px_count_visib"] and not (mv & ~m).any()
        ys, xs = np.nonzero(mv)
        assert info["bbox_visib"] == [xs.min(), ys.min(), xs.max() - xs.min(), ys.max() - ys.min()]
    # no masks for the invalid frame
    assert not (rel / f"bop/test/000003/mask/{INVALID_POSE:06d}_000000.png").exists()


def test_bop_round_trip_poses_1e9(box_release):
    rel, truth, seq = box_release
    sc = read_bop_scene(rel / "bop" / "test" / "000003")
    assert list(sc.im_ids) == list(range(N))
    assert np.array_equal(sc.valid, seq.valid)
    assert np.abs(sc.T_o2c[seq.valid] - truth["T_o2c"][seq.valid]).max() < 1e-9
    assert (sc.obj_id[seq.valid] == 7).all() and sc.obj_id[INVALID_POSE] == 0
    ok = seq.T_c2m_valid
    assert np.abs(sc.T_c2m[ok] - truth["T_c2m"][ok]).max() < 1e-9
    assert np.isnan(sc.T_w2c[INVALID_CAM]).all()
    _, _, Kc, _ = rig()
    assert np.allclose(sc.K, Kc) and np.allclose(sc.depth_scale_mm, 0.1)
    # world -> camera is the inverse of the camera pose (BOP P_w2i = K [R_w2c, t_w2c])
    assert np.abs(sc.T_w2c[0] - inv_T(truth["T_c2m"][0])).max() < 1e-9


def test_depth_is_registered_into_rgb_camera(box_release):
    """BOP depth (mm) equals the box depth ray cast directly in the RGB camera (independent of registration)."""
    import open3d as o3d

    rel, truth, seq = box_release
    W, H, Kc, _ = rig()
    i = 5  # box fully visible
    sc = o3d.t.geometry.RaycastingScene()
    sc.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(box_mesh().transform(truth["T_o2c"][i])))
    uu, vv = np.meshgrid(np.arange(W), np.arange(H))
    d = np.stack([(uu - Kc[0, 2]) / Kc[0, 0], (vv - Kc[1, 2]) / Kc[1, 1], np.ones((H, W))], -1)
    rays = np.concatenate([np.zeros_like(d), d], -1).reshape(-1, 6).astype(np.float32)
    z = sc.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().reshape(H, W) * 1000.0
    depth = cv2.imread(str(rel / f"bop/test/000003/depth/{i:06d}.png"), cv2.IMREAD_UNCHANGED) * 0.1
    m = np.isfinite(z) & (depth > 0)
    m &= cv2.erode(np.isfinite(z).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0  # away from edges
    assert m.sum() > 1000
    assert np.median(np.abs(depth[m] - z[m])) < 1.0  # 1 mm session quantisation


def test_models_and_targets(box_release):
    rel, _, seq = box_release
    info = read_models_info(rel / "bop" / "models" / "models_info.json")[7]
    assert info["diameter"] == pytest.approx(1000 * np.linalg.norm(BOX), rel=1e-9)
    assert [info[f"size_{k}"] for k in "xyz"] == pytest.approx(list(1000 * BOX))
    assert [info[f"min_{k}"] for k in "xyz"] == pytest.approx(list(-500 * BOX))
    import open3d as o3d

    mm = o3d.io.read_triangle_mesh(str(rel / "bop" / "models" / "obj_000007.ply"))
    assert np.allclose(np.asarray(mm.vertices), seq.model.vertices * 1000, atol=1e-3)
    targets = read_test_targets(rel / "bop" / "test_targets_bop19.json")
    assert [t["im_id"] for t in targets] == [i for i in range(N) if i != INVALID_POSE]
    assert all(t["scene_id"] == 3 and t["obj_id"] == 7 and t["inst_count"] == 1 for t in targets)
    cam = json.loads((rel / "bop" / "camera.json").read_text())
    assert (cam["width"], cam["height"]) == rig()[:2]


def test_bop_json_layout_and_exact_floats():
    x = 0.1 + 0.2  # not representable in few digits
    text = bop_json_text({10: [{"a": x}], 2: [], 1: {"b": np.float64(1 / 3)}})
    lines = text.splitlines()
    assert lines[0] == "{" and lines[-1] == "}" and lines[1].startswith('  "1"') and lines[3].startswith('  "10"')
    doc = json.loads(text)
    assert doc["10"][0]["a"] == x and doc["1"]["b"] == 1 / 3
    with pytest.raises(ValueError):
        bop_json_text({1: {"t": float("nan")}})


def test_visib_mask_modes_and_bbox():
    K = np.array([[100.0, 0, 2], [0, 100.0, 2], [0, 0, 1]])
    d_model = np.zeros((5, 5))
    d_model[1:4, 1:4] = 500.0
    d_scene = np.full((5, 5), 500.0)
    d_scene[1, 1] = 400.0  # occluder 100 mm in front
    d_scene[2, 2] = 490.0  # within delta: visible
    d_scene[3, 3] = 0.0  # no measurement
    v19 = visib_mask(d_scene, d_model, K, 15.0, "bop19")
    v18 = visib_mask(d_scene, d_model, K, 15.0, "bop18")
    assert not v19[1, 1] and v19[2, 2] and v19[3, 3] and v19.sum() == 8
    assert not v18[3, 3] and v18.sum() == 7
    assert bbox_xywh(*np.nonzero(v19)[::-1]) == [1, 1, 2, 2]
    assert bbox_xywh(np.array([]), np.array([])) == [-1, -1, -1, -1]


def test_renderer_behind_camera_and_offscreen():
    mesh = box_mesh()
    from dynopets.release.model import ObjectModel

    m = ObjectModel(1, np.asarray(mesh.vertices), np.asarray(mesh.triangles))
    ren = ModelRenderer(m)
    _, _, K, _ = rig()
    T = np.eye(4)
    T[2, 3] = -1.0  # behind the camera
    r = ren.render(T, K, (240, 320))
    assert r.px_count_all == 0 and not r.depth().any() and r.bbox_obj == [-1, -1, -1, -1]
    T[:3, 3] = [2.0, 0.0, 0.5]  # far off to the side: beyond the 3x canvas
    assert ren.render(T, K, (240, 320)).px_count_all == 0
    T[:3, 3] = [0.0, 0.0, 0.5]
    r = ren.render(T, K, (240, 320))
    assert np.allclose(r.z.min(), 0.5 - BOX[2] / 2, atol=1e-6)  # front face z-depth


def test_model_info_and_unit_check(tmp_path):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(400, 3))
    brute = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1).max())
    assert diameter(pts) == pytest.approx(brute, rel=1e-12)
    import open3d as o3d

    o3d.io.write_triangle_mesh(str(tmp_path / "model.ply"), box_mesh())
    info = compute_model_info(np.asarray(box_mesh().vertices))
    (tmp_path / "models_info.json").write_text(json.dumps({"4": dict(info, symmetries_discrete=[np.eye(4).ravel().tolist()])}))
    m = load_object_model(tmp_path, 4)
    assert "symmetries_discrete" in m.info  # the CAD stage's entry is used as is
    (tmp_path / "models_info.json").write_text(json.dumps({"4": {k: v / 1000 for k, v in info.items()}}))
    with pytest.raises(ReleaseError, match="diameter"):
        load_object_model(tmp_path, 4)  # entry in metres instead of mm
    with pytest.raises(ReleaseError, match="obj_id must be >= 1"):
        load_object_model(tmp_path / "model.ply", 0)


def test_hysteresis_grows_occluders_and_resolves_holes():
    """A finger: 30 mm in front at its root, 8 mm at the tip on the surface; an isolated 8 mm bump; holes."""
    H, W = 20, 40
    vv, uu = np.mgrid[0:H, 0:W]
    d_model = np.full((H, W), 600.0)
    d_scene = d_model.copy()
    d_scene[5:15, 0:6] -= 30.0  # finger root: strong evidence
    d_scene[5:15, 6:14] -= 8.0  # finger tip resting on the surface: within BOP's delta
    d_scene[5:15, 30:34] -= 8.0  # an isolated 8 mm bump (noise, texture): no seed, stays visible
    d_scene[7:13, 9:11] = 0.0  # holes on the finger (a dark nail, a depth dropout)
    d_scene[0:9, 20:29] = 0.0  # a large hole far from any occluder (centre 4+ px from measured pixels)
    u, v = uu.ravel(), vv.ravel()
    ds, dm, norm = d_scene.ravel(), d_model.ravel(), np.ones(H * W)
    vis = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 3.0).reshape(H, W)
    assert not vis[5:15, 0:14].any()  # root, tip and the holes on the finger hidden
    assert vis[5:15, 30:34].all() and vis[0:9, 20:29].all() and vis[0:5].all() and vis[15:].all()
    assert vis.sum() == H * W - 10 * 14
    # plain BOP: only the root is hidden
    bop = visib_mask(d_scene, d_model, np.array([[1e9, 0, 0], [0, 1e9, 0], [0, 0, 1.0]]), 15.0)
    assert bop.sum() == H * W - 10 * 6 and bop[7:13, 9:11].all()
    # holes beyond the radius follow the mode
    vis18 = visible_hysteresis(u, v, ds, dm, norm, 15.0, 5.0, 3.0, holes_visible=False).reshape(H, W)
    changed = vis & ~vis18
    assert changed[4, 24] and changed.sum() == (~vis18[0:9, 20:29]).sum() and not changed[:, :20].any()
    # block sides next to measured pixels take their state (row 0 is the image border: no neighbour above)
    assert not changed[8, 20:29].any() and not changed[0:9, 20].any() and not changed[0:9, 28].any()


def test_bop_visibility_test_is_exact_on_analytic_occlusion(tmp_path):
    truth = write_box_session(tmp_path / "boxseq", n=N)
    valid = np.ones(N, bool)
    seq = SequenceAnnotation(tmp_path / "boxseq", truth["T_o2c"], valid, load_object_model(truth["model_dir"], 7),
                             truth["T_c2m"], np.ones(N, bool), None, scene_id=3)
    export_release([seq], tmp_path / "rel", ReleaseParams().model_copy(update={"visib_method": "bop"}))
    sc = read_bop_scene(tmp_path / "rel" / "bop" / "test" / "000003")
    errs = []
    for i in range(N - 1):
        info = sc.gt_info[int(sc.im_ids[i])][0]
        n_all, _, n_vis = analytic_counts(truth["T_o2c"][i], truth["x_occ"][i])
        errs.append(abs(info["visib_fract"] - n_vis / n_all))
    assert max(errs) <= 0.01, errs  # pixels whose centre lies on the occluder edge
