"""Relative-edge robustness of the fusion: chain precision (vs GTSAM marginals), edge screening, weak chains.

Known answers: an injected bad relative edge must be the one rejected; a chain made imprecise (and noisy
according to that imprecision) must not make correct absolute poses look bad; the chain precision equals
the covariance GTSAM's marginals give for the same graph.
"""

from __future__ import annotations

import gtsam
import numpy as np
import pytest

from dynopets.config import load_params
from dynopets.fusion.fuse import fuse
from dynopets.fusion.precision import chain_precision
from dynopets.fusion.synth import make_problem, pose_errors
from dynopets.geometry.se3 import adjoint, inv_T, make_T, se3_exp, se3_log, so3_exp
from dynopets.relative.edges import RelativeEdges

P = load_params().fusion


def _with(**kw):
    return P.model_copy(update={"reliability": P.reliability.model_copy(update=kw)})


def _edges(e: RelativeEdges, keep, Z=None, info=None) -> RelativeEdges:
    keep = np.asarray(keep)
    Z = e.Z if Z is None else Z
    info = e.info if info is None else info
    return RelativeEdges(e.i[keep], e.j[keep], Z[keep], info[keep], e.n_inliers[keep], e.rmse[keep],
                         [e.reason[k] for k in np.flatnonzero(keep)])


def test_chain_precision_matches_gtsam_marginals():
    """Noise-free edges, linearised at the truth: the deviation of frame i's prediction by frame k equals the
    object-frame covariance of node k's GTSAM marginal when frame i is held by a (very strong) prior."""
    pr = make_problem(12, seed=3, outlier_rate=0.0, n_bursts=0)
    e = pr.edges
    T = pr.T_o2c_true
    X = inv_T(T)
    Z = T[e.i] @ inv_T(T[e.j])
    rng = np.random.default_rng(0)
    info = []
    for _ in range(len(e.i)):  # anisotropic, correlated information
        A = rng.normal(size=(6, 6)) * np.r_[[300.0] * 3, [3000.0] * 3][:, None]
        info.append(A @ A.T + np.diag([1e3] * 3 + [1e5] * 3))
    info = np.array(info)
    sd, sm = chain_precision(X, e.i, e.j, info, np.ones(12, bool), window=15)
    w = 15
    for i in (0, 5, 11):
        g = gtsam.NonlinearFactorGraph()
        g.add(gtsam.PriorFactorPose3(i, gtsam.Pose3(X[i]), gtsam.noiseModel.Isotropic.Sigma(6, 1e-7)))
        for a, b, z, L in zip(e.i, e.j, Z, info):
            g.add(gtsam.BetweenFactorPose3(int(a), int(b), gtsam.Pose3(z), gtsam.noiseModel.Gaussian.Information(L)))
        v = gtsam.Values()
        for k in range(12):
            v.insert(k, gtsam.Pose3(X[k]))
        m = gtsam.Marginals(g, v)
        for k in range(12):
            if k == i:
                continue
            C = m.marginalCovariance(k)
            S = adjoint(X[k]) @ C @ adjoint(X[k]).T
            q = k - i + w if k < i else k - i + w - 1
            want_deg = np.degrees(np.sqrt(np.linalg.eigvalsh(S[:3, :3])[-1]))
            want_mm = np.sqrt(np.linalg.eigvalsh(S[3:, 3:])[-1]) * 1e3
            assert sd[i, q] == pytest.approx(want_deg, rel=1e-4)
            assert sm[i, q] == pytest.approx(want_mm, rel=1e-4)
    assert np.isinf(sd[0, :w]).all()  # rows before the session start


def _bridge_problem(seed: int = 1):
    """Clean absolute poses; frames 101-109 have no edge except frame 105, linked to 100 by a wrong edge
    (4 deg, 20 mm) and to 110 by a correct one: a sparsely tracked stretch, as where the object leaves the view."""
    pr = make_problem(200, seed=seed, outlier_rate=0.0, n_bursts=0)
    e = pr.edges
    outside = ~(((e.i > 100) & (e.i < 110)) | ((e.j > 100) & (e.j < 110)) | ((e.i <= 100) & (e.j >= 110)))
    Z = e.Z.copy()
    k = int(np.flatnonzero((e.i == 100) & (e.j == 105))[0])
    Z[k] = Z[k] @ se3_exp(np.r_[np.radians([3.0, -2.6, 0.0]), [0.02, 0.0, 0.0]])
    keep = outside | ((e.i == 100) & (e.j == 105)) | ((e.i == 105) & (e.j == 110))
    return pr, _edges(e, keep, Z=Z)


def test_bad_sparse_edge_is_rejected_and_harmless():
    pr, edges = _bridge_problem()
    r = fuse(pr.abs_poses, edges, P, K=pr.K, box_corners_o=pr.corners)
    rej = [d["edge"] for d in r.edges_rejected]
    assert [100, 105] in rej
    assert len(rej) - 1 <= 0.01 * len(edges.i)  # a few good edges in the tail of the absolute noise, no more
    et, _ = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
    ea, _ = pose_errors(pr.abs_poses.T_o2c, pr.T_o2c_true)
    assert r.level[105] == "reliable"
    assert et[95:116].max() <= ea[95:116].max() + 1e-9
    # the same problem without the screening (and without the relative edges' robust kernel, which softens
    # it): frame 105 is blamed through the wrong edge and follows it, ending worse than any absolute pose around it
    P0 = _with(edge_check=False)
    P0 = P0.model_copy(update={"graph": P0.graph.model_copy(update={"relative_robust_kernel": "none"})})
    r0 = fuse(pr.abs_poses, edges, P0, K=pr.K, box_corners_o=pr.corners)
    e0, _ = pose_errors(r0.T_o2c_fused, pr.T_o2c_true)
    assert r0.level[105] != "reliable" and e0[105] > 1.5 * et[105] and e0[105] > ea[95:116].max()


def test_edge_screening_keeps_edges_of_a_bad_absolute_pose():
    """A wrong absolute pose (that the smoother missed) disagrees with all its edges: the frame is blamed,
    its edges stay, and it is down-weighted and corrected."""
    pr = make_problem(200, seed=2, outlier_rate=0.0, n_bursts=0)
    T = pr.abs_poses.T_o2c.copy()
    T[80] = T[80] @ se3_exp(np.r_[np.radians([0.0, 0.0, 6.0]), [0.0, 0.0, 0.0]])  # 6 deg about the box's z: box moves
    ap = type(pr.abs_poses)(pr.abs_poses.frame_index, pr.abs_poses.t, T, list(pr.abs_poses.flags), "synthetic")
    r = fuse(ap, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    assert not any(80 in d["edge"] for d in r.edges_rejected)
    assert r.level[80] != "reliable"
    _, er = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
    assert er[80] < 1.0


def test_imprecise_chain_does_not_blame_correct_poses():
    """Edges of frames 100-140 are weak in rotation (sigma 2 deg per axis) and noisy accordingly. With the
    chain precision, the correct absolute poses there are not blamed; ignoring it (chain_sigma_z = 0) blames
    some (the test can fail)."""
    pr = make_problem(240, seed=4, outlier_rate=0.0, n_bursts=0)
    e = pr.edges
    rng = np.random.default_rng(11)
    seg = (e.i >= 100) & (e.j <= 140)
    T = pr.T_o2c_true
    Z, info = e.Z.copy(), e.info.copy()
    sig = np.r_[np.radians([2.0] * 3), [0.0006] * 3]
    for k in np.flatnonzero(seg):
        xi = rng.normal(size=6) * sig
        Z[k] = T[e.i[k]] @ inv_T(T[e.j[k]]) @ se3_exp(-xi)
        info[k] = np.diag(1.0 / sig**2)
    edges = _edges(e, np.ones(len(e.i), bool), Z=Z, info=info)
    r = fuse(pr.abs_poses, edges, P, K=pr.K, box_corners_o=pr.corners)
    r0 = fuse(pr.abs_poses, edges, _with(chain_sigma_z=0.0), K=pr.K, box_corners_o=pr.corners)
    auto = lambda res: sum(1 for k in range(100, 141) if res.source[k] == "auto")  # noqa: E731
    assert auto(r) <= 1
    assert auto(r0) >= 3
    assert np.nanmedian(r.scores.chain_sigma_deg[105:136]) > 1.0


@pytest.mark.parametrize("scale", [1.0, 100.0, 1e-2])
def test_unit_weight_sigma_recovers_information_scale(scale):
    """Edges drawn from their own information give s0 ~ 1; information c times too large gives s0 ~ sqrt(c)
    (the deviations from the information are then sqrt(c) too small, and s0 restores them); an
    under-confident information is not corrected (s0 >= 1)."""
    from dynopets.fusion.fuse import _edges_arrays
    from dynopets.fusion.reliability import relative_only, unit_weight_sigma

    pr = make_problem(400, seed=7, outlier_rate=0.0, n_bursts=0)
    ei, ej, Z, L = _edges_arrays(pr.edges)
    frames = np.arange(400)
    L = L * scale
    T_rel, _ = relative_only(frames, pr.abs_poses.T_o2c, ei, ej, Z, L, P)
    s0 = unit_weight_sigma(inv_T(T_rel), ei, ej, Z, L, 400, 1)
    assert s0 == pytest.approx(max(1.0, np.sqrt(scale)), rel=0.15)


def test_smoother_rejected_frames_take_the_smoothers_information(tmp_path):
    """A rejected frame's prior is the smoother's interpolation: its information is min(1/var_rot, 1/var_trans)
    of the smoother's covariance (largest eigenvalues), clipped to [unreliable, reliable]; read from refined.npz."""
    from dynopets.fusion.inputs import read_absolute

    pr = make_problem(60, seed=8, outlier_rate=0.0, n_bursts=0)
    flags = list(pr.abs_poses.flags)
    flags[10] = flags[20] = flags[30] = "rejected_outlier"
    cov = np.tile(np.diag([1e-6] * 3 + [1e-8] * 3), (60, 1, 1))
    cov[10] = np.diag([np.radians(0.5) ** 2, 1e-6, 1e-6, 4e-6, 1e-6, 1e-6])  # 0.5 deg dominates: 1/var = 13131
    cov[20] = np.diag([1.0] * 3 + [1.0] * 3)  # far too uncertain: clipped up to unreliable (1e3)
    f = tmp_path / "refined.npz"
    np.savez(f, T_o2c=pr.abs_poses.T_o2c, frame_index=pr.abs_poses.frame_index, t=pr.abs_poses.t,
             flags=np.array(flags), cov_pose_gtsam=cov)
    ap = read_absolute(f)
    assert ap.cov is not None and ap.cov.shape == (60, 6, 6)
    r = fuse(ap, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    assert r.level[10] == "unreliable" and r.information[10] == pytest.approx(1.0 / np.radians(0.5) ** 2)
    assert r.information[20] == pytest.approx(P.graph.unreliable_information)
    assert r.information[30] == pytest.approx(P.graph.reliable_information)  # 1e6 clipped down to reliable
    off = P.model_copy(update={"graph": P.graph.model_copy(update={"rejected_smoother_information": False})})
    r0 = fuse(ap, pr.edges, off, K=pr.K, box_corners_o=pr.corners)
    assert r0.information[10] == pytest.approx(P.graph.unreliable_information)


def _relative_only_vs_fixed_gauge(n: int, rel_mm: float, rel_deg: float) -> tuple[float, float]:
    """Max rotation (rad) / translation (m) difference between ``relative_only`` and an independent
    Gauss-Newton solve of the same edges with the first frame held exactly (gtsam.NonlinearEquality)."""
    from dynopets.fusion.fuse import _edges_arrays
    from dynopets.fusion.reliability import relative_only

    pr = make_problem(n, seed=11, outlier_rate=0.0, n_bursts=0, skips=(1, 2, 5, 10, 20), rel_mm=rel_mm, rel_deg=rel_deg)
    ei, ej, Z, L = _edges_arrays(pr.edges)
    frames = np.arange(n)
    T_abs = pr.abs_poses.T_o2c.copy()
    T_abs[1:] = T_abs[1:] @ make_T(so3_exp(np.array([0.3, -0.2, 0.1])), np.array([0.05, 0.02, -0.04]))  # poor starts
    T_rel, comp = relative_only(frames, T_abs, ei, ej, Z, L, P)
    assert (comp == 0).all()
    g = gtsam.NonlinearFactorGraph()
    X_abs = inv_T(T_abs)
    g.add(gtsam.NonlinearEqualityPose3(0, gtsam.Pose3(X_abs[0])))
    for a, b, z, info in zip(ei, ej, Z, L):
        g.add(gtsam.BetweenFactorPose3(int(a), int(b), gtsam.Pose3(z), gtsam.noiseModel.Gaussian.Information(info)))
    init = gtsam.Values()
    X = X_abs[0]
    init.insert(0, gtsam.Pose3(X))
    for k in range(1, n):  # chain the consecutive edges
        e = int(np.flatnonzero((ei == k - 1) & (ej == k))[0])
        X = X @ Z[e]
        init.insert(k, gtsam.Pose3(X))
    gp = gtsam.GaussNewtonParams()
    gp.setMaxIterations(50)
    gp.setRelativeErrorTol(1e-14)
    gp.setAbsoluteErrorTol(1e-14)
    sol = gtsam.GaussNewtonOptimizer(g, init, gp).optimize()
    ref = np.array([inv_T(sol.atPose3(k).matrix()) for k in range(n)])
    d = np.array([se3_log(inv_T(a) @ b) for a, b in zip(T_rel, ref)])
    return float(np.abs(d[:, :3]).max()), float(np.abs(d[:, 3:]).max())


def test_relative_only_converges_to_the_fixed_gauge_solution():
    """The gauge prior of the relative-only solve must be hard enough that no near-null direction remains
    for Levenberg-Marquardt to crawl along: its result equals the exactly-fixed-gauge solution."""
    rot, trans = _relative_only_vs_fixed_gauge(500, 0.1, 0.02)
    assert rot < np.radians(1e-4)
    assert trans < 1e-6
