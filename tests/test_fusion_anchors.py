"""Depth anchors: information frame, degeneracy-aware ICP, alignment on simulated depth, use in the pose graph."""

from __future__ import annotations

import gtsam
import numpy as np
from scipy.spatial import cKDTree

from dynopets.absolute.model import ModelCloud
from dynopets.config import load_params
from dynopets.fusion.anchoring import check_model_frame
from dynopets.fusion.anchors import Anchor, DepthAnchors, align_degeneracy_aware, alignment_information, node_information
from dynopets.fusion.fuse import fuse
from dynopets.fusion.synth import make_problem, pose_errors
from dynopets.geometry import inv_T, make_T, so3_exp
from dynopets.relative.edges import RelativeEdges
from dynopets.session import Session
from dynopets.session.ground_truth import load_ground_truth
from sim_helpers import session as sim_session

P = load_params().fusion


def _cloud(points: np.ndarray, normals: np.ndarray) -> ModelCloud:
    c = points.mean(axis=0)
    return ModelCloud(points, normals, None, None, None, float(2 * np.linalg.norm(points - c, axis=1).max()), cKDTree(points),
                      0.001, 0.03)


def _box_model(rng) -> ModelCloud:
    """Points and outward normals on the faces of a 6 x 4 x 3 cm box."""
    h = np.array([0.03, 0.02, 0.015])
    pts, nrm = [], []
    for ax in range(3):
        for s in (-1, 1):
            p = rng.uniform(-h, h, size=(1500, 3))
            p[:, ax] = s * h[ax]
            n = np.zeros((1500, 3))
            n[:, ax] = s
            pts.append(p)
            nrm.append(n)
    return _cloud(np.concatenate(pts), np.concatenate(nrm))


def test_node_information_is_the_cost_hessian_in_gtsam_node_tangent():
    """J^T J of the left object-frame perturbation, moved by Ad(X), equals the finite-difference Hessian of the
    point-to-plane cost over GTSAM's right perturbation X.retract(xi) (independent of our adjoint)."""
    rng = np.random.default_rng(0)
    model = _box_model(rng)
    X = make_T(so3_exp([0.3, -0.5, 0.2]), [0.02, -0.01, -0.6])  # T_c2o
    inner = (np.abs(model.points) < np.array([0.03, 0.02, 0.015]) - 0.002).sum(axis=1) == 2  # 2 mm from the box's edges
    k = rng.choice(np.flatnonzero(inner), 300, replace=False)
    q, nq = model.points[k], model.normals[k]
    src = (q - X[:3, 3]) @ X[:3, :3]  # camera-frame points exactly on the model: X @ src = q
    H, sigma2, n_in = alignment_information(src, model, X, 0.005)
    assert n_in == len(src)
    sigma2 = max(sigma2, 1e-12)  # H = J^T J / sigma2 (residuals ~0: matched to nearby points of the same faces)

    def cost(xi):
        Y = gtsam.Pose3(X).retract(xi).matrix()
        r = (((src @ Y[:3, :3].T + Y[:3, 3]) - q) * nq).sum(axis=1)
        return float(r @ r)

    h = 1e-5
    num = np.zeros((6, 6))
    E = np.eye(6) * h
    for a in range(6):
        for b in range(6):
            num[a, b] = (cost(E[a] + E[b]) - cost(E[a] - E[b]) - cost(-E[a] + E[b]) + cost(-E[a] - E[b])) / (4 * h * h)
    L = node_information(H * sigma2, X, 1.0, 1e-12)
    assert np.allclose(L, num / 2, rtol=1e-4, atol=1e-6 * np.abs(num).max())


def _cylinder_side(rng, n=2500):
    """The front half of a cylinder's side (radius 3 cm, height 10 cm, axis y through x = 0.02), seen from -z."""
    th = rng.uniform(np.pi, 2 * np.pi, n)
    y = rng.uniform(-0.05, 0.05, n)
    nrm = np.stack([np.cos(th), np.zeros(n), np.sin(th)], 1)
    pts = np.stack([0.02 + 0.03 * np.cos(th), y, 0.03 * np.sin(th)], 1)
    return pts, nrm


def test_degeneracy_aware_icp_fixes_constrained_directions_and_stays_put_along_the_axis():
    rng = np.random.default_rng(1)
    pts, nrm = _cylinder_side(rng)
    model = _cloud(pts, nrm)
    X_true = make_T(np.eye(3), [0.0, 0.0, 0.5])  # T_c2o
    src = (pts[::5] - X_true[:3, 3]) @ X_true[:3, :3]
    src = src + rng.normal(0, 0.0005, src.shape)
    # start 3 mm off in x (constrained), 6 mm along the axis and 4 deg about it (both free)
    about_axis = make_T(so3_exp([0, np.radians(4.0), 0]), [0, 0, 0])
    offset = make_T(np.eye(3), [0.02, 0, 0]) @ about_axis @ make_T(np.eye(3), [-0.02, 0, 0])  # about the cylinder's own axis
    X0 = make_T(np.eye(3), [0.003, 0.006, 0.0]) @ offset @ X_true
    X, fit = align_degeneracy_aware(src, model, X0, 0.01, 30, 0.004, 1e-7, 0.1)
    assert fit > 0.95
    D0, D = X0 @ inv_T(X_true), X @ inv_T(X_true)  # the error as a motion in frame o
    # the x offset is removed; the axis slide and the spin about the axis are left as they were (no drift)
    c = np.array([0.02, 0, 0])  # a point on the axis, in frame o: its image under D shows the axis' move
    move0, move = D0[:3, :3] @ c + D0[:3, 3] - c, D[:3, :3] @ c + D[:3, 3] - c
    assert abs(move[0]) < 0.5e-3 and abs(move[2]) < 0.5e-3
    assert abs(move[1] - move0[1]) < 0.5e-3
    assert abs(np.degrees(np.arctan2(D[0, 2], D[0, 0])) - np.degrees(np.arctan2(D0[0, 2], D0[0, 0]))) < 0.3
    H, _, _ = alignment_information(src, model, X, 0.01)
    w = np.linalg.eigvalsh(H)
    assert w[0] < 1e-3 * w[-1] and w[1] < 1e-3 * w[-1]  # two free directions carry (almost) no information


def _sim():
    root = sim_session("anchors_camera", frames=20, seed=4, object_name="camera")
    s = Session(root)
    gt = load_ground_truth(root)
    row = {int(f): k for k, f in enumerate(gt.frame_index)}
    T = np.stack([gt.T_o2c[row[int(f)]] for f in s.frame_ids])
    model = next((root / "ground_truth" / "model").glob("model.*"))
    return root, s, T, model


def test_anchors_pull_perturbed_poses_to_the_truth_on_simulated_depth():
    root, s, T, model = _sim()
    A = DepthAnchors(root, model, P.anchors)
    rng = np.random.default_rng(2)
    before, after, used = [], [], 0
    for k, f in enumerate(s.frame_ids):
        d = rng.normal(size=3)
        T0 = make_T(so3_exp(np.radians(1.0) * rng.normal(size=3) / np.sqrt(3)), 0.006 * d / np.linalg.norm(d)) @ T[k]
        a = A.align(int(f), T0)
        if not a.used:
            continue
        used += 1
        before.append(np.linalg.norm(T0[:3, 3] - T[k][:3, 3]))
        after.append(np.linalg.norm(inv_T(a.T_c2o)[:3, 3] - T[k][:3, 3]))
        assert np.all(np.linalg.eigvalsh(a.info) >= P.anchors.min_eigenvalue * (1 - 1e-9))
    assert used >= 0.8 * len(s.frame_ids)
    assert np.median(after) < 1.5e-3 < np.median(before)


def test_worker_processes_do_not_change_the_anchors():
    root, s, T, model = _sim()
    f = [int(x) for x in s.frame_ids[:8]]
    T0 = [make_T(np.eye(3), [0.004, -0.002, 0.003]) @ T[k] for k in range(8)]
    one = DepthAnchors(root, model, P.anchors.model_copy(update={"workers": 1})).align_all(f, T0, [None] * 8)
    two = DepthAnchors(root, model, P.anchors.model_copy(update={"workers": 2})).align_all(f, T0, T[:8])
    ref = DepthAnchors(root, model, P.anchors.model_copy(update={"workers": 1})).align_all(f, T0, T[:8])
    for a, b in zip(two, ref):
        assert np.array_equal(a.T_c2o, b.T_c2o) and np.array_equal(a.info, b.info) and a.reason == b.reason
    assert len(one) == 8


def test_model_frame_check_refuses_a_model_in_another_frame():
    root, s, T, model = _sim()
    A = DepthAnchors(root, model, P.anchors)
    ok, note = check_model_frame(A, s.frame_ids, T, 6)
    assert ok and note.startswith("depth anchor check")
    swap = make_T(so3_exp([0, 0, np.pi / 2]), [0, 0, 0])  # poses of a model whose x and y axes are exchanged
    ok, note = check_model_frame(A, s.frame_ids, T @ swap, 6)
    assert not ok and "depth anchors off" in note


class _TruthAnchors:
    """An anchor source that reports the true pose (with small noise) for every frame it is asked about."""

    available = True

    def __init__(self, T_true, used=True, seed=0):
        self.T, self.used, self.rng, self.asked = T_true, used, np.random.default_rng(seed), []
        self.p = P.anchors

    def align_all(self, frames, T, T_alt):
        return [self.align(f, t, a) for f, t, a in zip(frames, T, T_alt)]

    def align(self, frame, T_o2c, T_o2c_alt=None):
        self.asked.append(int(frame))
        noise = make_T(so3_exp(np.radians(0.1) * self.rng.normal(size=3)), 0.0003 * self.rng.normal(size=3))
        X = inv_T(noise @ self.T[frame])
        info = np.diag([1 / np.radians(0.2) ** 2] * 3 + [1 / 0.0005**2] * 3)
        D = T_o2c @ X  # initial pose relative to the anchored one
        mm, deg = float(np.linalg.norm(inv_T(X)[:3, 3] - T_o2c[:3, 3]) * 1e3), float(np.degrees(np.arccos(np.clip((np.trace(D[:3, :3]) - 1) / 2, -1, 1))))
        return Anchor(int(frame), X, info if self.used else np.zeros((6, 6)), 200, 1.0, 1.0, mm, deg, self.used,
                      "" if self.used else "gated")


def _burst_without_edges():
    pr = make_problem(n=120, seed=3, n_bursts=0, outlier_rate=0.0)
    gap = np.arange(50, 62)
    T_abs = pr.abs_poses.T_o2c.copy()
    bump = np.sin(np.pi * (np.arange(len(gap)) + 0.5) / len(gap))
    for b, k in zip(bump, gap):
        T_abs[k] = make_T(so3_exp([0, 0, np.radians(6) * b]), [0.02 * b, 0, 0]) @ T_abs[k]
    flags = list(pr.abs_poses.flags)
    for k in gap:
        flags[k] = "rejected_outlier"
    e = pr.edges
    keep = ~(np.isin(e.i, gap) | np.isin(e.j, gap))
    edges = RelativeEdges(e.i[keep], e.j[keep], e.Z[keep], e.info[keep], e.n_inliers[keep], e.rmse[keep],
                          [r for r, k in zip(e.reason, keep) if k])
    ap = type(pr.abs_poses)(pr.abs_poses.frame_index, pr.abs_poses.t, T_abs, flags, "synthetic")
    return pr, ap, edges, gap


def test_anchors_correct_a_burst_the_graph_does_not_observe():
    pr, ap, edges, gap = _burst_without_edges()
    params = P.model_copy(update={"graph": P.graph.model_copy(update={"motion_edges": False})})
    plain = fuse(ap, edges, params, K=pr.K, box_corners_o=pr.corners)
    src = _TruthAnchors(pr.T_o2c_true)
    anch = fuse(ap, edges, params, K=pr.K, box_corners_o=pr.corners, anchors=src)
    assert set(gap) <= set(src.asked)
    e0, _ = pose_errors(plain.T_o2c_fused, pr.T_o2c_true)
    e1, _ = pose_errors(anch.T_o2c_fused, pr.T_o2c_true)
    assert e0[gap].max() > 10.0 and e1[gap].max() < 3.0  # mm; the anchors carry 0.1 deg of noise (~1 mm at 0.6 m)
    assert all(a.used for a in anch.anchors) and {a.frame for a in anch.anchors} >= set(gap.tolist())
    assert any("depth anchors:" in n for n in anch.notes)
    # anchors that fail their gates change nothing
    off = fuse(ap, edges, params, K=pr.K, box_corners_o=pr.corners, anchors=_TruthAnchors(pr.T_o2c_true, used=False))
    assert np.allclose(off.T_o2c_fused, plain.T_o2c_fused, atol=1e-12)


def test_depth_witness_keeps_a_good_prior_that_wrong_edges_blame_and_not_a_bad_one():
    pr = make_problem(n=120, seed=5, n_bursts=0, outlier_rate=0.0)
    e = pr.edges
    Z = e.Z.copy()
    good, bad = 60, 90
    turn = make_T(so3_exp([np.radians(4.0), 0, 0]), [0, 0, 0])
    # every edge of frame 60 says it is turned 4 deg (Z_ij = inv(X_i) X_j): its chain disagrees with its good prior
    for k in np.flatnonzero(e.j == good):
        Z[k] = Z[k] @ turn
    for k in np.flatnonzero(e.i == good):
        Z[k] = inv_T(turn) @ Z[k]
    edges = RelativeEdges(e.i, e.j, Z, e.info, e.n_inliers, e.rmse, list(e.reason))
    T_abs = pr.abs_poses.T_o2c.copy()
    T_abs[bad] = make_T(np.eye(3), [0, 0, 0.012]) @ pr.T_o2c_true[bad]  # a wrong prior 12 mm along the view ray (the box hardly moves)
    ap = type(pr.abs_poses)(pr.abs_poses.frame_index, pr.abs_poses.t, T_abs, list(pr.abs_poses.flags), "synthetic")
    params = P.model_copy(update={"graph": P.graph.model_copy(update={"motion_edges": False})})
    plain = fuse(ap, edges, params, K=pr.K, box_corners_o=pr.corners)
    assert plain.level[good] != "reliable" and plain.level[bad] != "reliable"  # the chain blames both
    wit = fuse(ap, edges, params, K=pr.K, box_corners_o=pr.corners, anchors=_TruthAnchors(pr.T_o2c_true))
    rec = {d["frame"]: d for d in wit.decisions if d.get("source") == "depth_witness"}
    assert rec[good]["corroborated"] and wit.level[good] == "reliable"
    assert not rec[bad]["corroborated"] and wit.level[bad] != "reliable"
    e0, _ = pose_errors(plain.T_o2c_fused, pr.T_o2c_true)
    e1, _ = pose_errors(wit.T_o2c_fused, pr.T_o2c_true)
    assert e1[good] <= e0[good] + 0.2
