"""Automatic reliability: the scores against known answers, and detection/accuracy on synthetic truth."""

import numpy as np
import pytest

from dynopets.fusion.config import FusionParams
from dynopets.fusion.fuse import fuse
from dynopets.fusion.inputs import AbsolutePoses
from dynopets.fusion.residuals import (
    box_corners,
    box_jitter,
    chain_disagreement,
    project_corners,
    robust_threshold,
)
from dynopets.fusion.synth import make_problem, pose_errors, rpe, smooth_trajectory
from dynopets.geometry import make_T, se3_exp, so3_exp

P = FusionParams()
K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])


def test_robust_threshold_known_values():
    s = np.array([1.0, 2.0, 3.0, 4.0, 100.0])
    # median 3, MAD 1 -> 3 + 2 * 1.4826
    assert robust_threshold(s, np.ones(5, bool), 2.0, 0.0) == pytest.approx(3 + 2 * 1.4826)
    assert robust_threshold(s, np.ones(5, bool), 2.0, 50.0) == 50.0
    assert robust_threshold(np.full(3, np.nan), np.ones(3, bool), 2.0, 7.0) == 7.0


def test_box_jitter_equals_weighted_polyfit_without_irls():
    rng = np.random.default_rng(0)
    n, w, d = 25, 4, 2
    t = np.cumsum(rng.uniform(0.05, 0.1, n))
    uv = rng.normal(size=(n, 8, 2)) * 3 + np.linspace(0, 50, n)[:, None, None]
    trusted = rng.uniform(size=n) > 0.2
    res = box_jitter(uv, t, trusted, w, d, 3, irls_iterations=0)
    for i in range(n):
        nb = [k for k in range(max(0, i - w), min(n, i + w + 1)) if k != i and trusted[k]]
        if len(nb) < max(3, d + 2):
            assert np.isnan(res["px"][i])
            continue
        pred = np.empty((8, 2))
        for c in range(8):
            for a in range(2):
                coef = np.polyfit(t[nb] - t[i], uv[nb, c, a], d)
                pred[c, a] = coef[-1]
        want = np.linalg.norm(uv[i] - pred, axis=1).mean()
        assert res["px"][i] == pytest.approx(want, rel=1e-6, abs=1e-6)


def test_box_jitter_measures_an_injected_shift_and_ignores_smooth_motion():
    T = smooth_trajectory(60, seed=3)
    corners = box_corners(np.array([0.04, 0.06, 0.04]))
    t = np.arange(60) / 15.0
    trusted = np.ones(60, bool)
    base = box_jitter(project_corners(T, K, corners), t, trusted, 4, 2, 5)["px"]
    # smooth (fast: up to ~10 deg/frame) motion is followed by the local fit; the ends extrapolate
    assert np.nanmax(base[4:-4]) < 0.5 and np.nanmax(base) < 1.5
    T2 = T.copy()
    T2[30, :3, 3] += [0.02, 0, 0]  # 2 cm sideways at ~0.55 m
    px = box_jitter(project_corners(T2, K, corners), t, trusted, 4, 2, 5)["px"]
    z = np.einsum("ij,mj->mi", T[30, :3, :3], corners)[:, 2] + T[30, 2, 3]
    expect = np.mean(600 * 0.02 / z)
    assert px[30] == pytest.approx(expect, rel=0.05)
    others = np.delete(px, 30)
    assert np.nanmax(others) < 0.05 * expect  # the Tukey weights keep the shifted frame out of its neighbours' fits


def test_chain_disagreement_recovers_injected_error():
    rng = np.random.default_rng(2)
    n = 40
    T = smooth_trajectory(n, seed=1)
    G = se3_exp(rng.normal(size=6) * 0.3)  # unknown gauge of the relative-only trajectory
    T_rel = T @ G
    T_abs = T.copy()
    T_abs[20] = T[20] @ se3_exp([0, 0, 0, 0.012, -0.01, 0.005])  # pure translation, object frame
    T_abs[25] = T[25] @ se3_exp([0.1, 0.05, 0, 0, 0, 0])  # pure rotation about the object origin
    res = chain_disagreement(T_abs, T_rel, np.zeros(n, np.int64), np.ones(n, bool), 8)
    assert res["trans_mm"][20] == pytest.approx(np.linalg.norm([12, 10, 5]), rel=1e-6)
    assert res["rot_deg"][25] == pytest.approx(np.degrees(np.hypot(0.1, 0.05)), rel=1e-6)
    ok = np.ones(n, bool)
    ok[[20, 25]] = False
    assert res["trans_mm"][ok].max() < 1e-6 and res["rot_deg"][ok].max() < 1e-6


def _run(seed, **kw):
    pr = make_problem(300, seed=seed, **kw)
    r = fuse(pr.abs_poses, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    return pr, r


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_reliability_detection_and_accuracy(seed):
    pr, r = _run(seed)
    dw = r.downweighted
    good = ~pr.injected
    assert pr.bad.sum() >= 15
    assert dw[pr.bad].mean() >= 0.90, np.flatnonzero(pr.bad & ~dw)
    assert dw[good].mean() <= 0.05
    ta, ra = pose_errors(pr.abs_poses.T_o2c, pr.T_o2c_true)
    tf, rf = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
    _, rpa = rpe(pr.abs_poses.T_o2c, pr.T_o2c_true)
    _, rpf = rpe(r.T_o2c_fused, pr.T_o2c_true)
    assert tf.max() <= 0.6 * ta.max()
    assert tf.mean() <= 1.0 * ta.mean()
    assert rpf.mean() <= 1.0 * rpa.mean()
    assert r.converged
    assert all(d["reasons"] for d in r.decisions if d["source"] == "auto")


def test_without_reliability_the_maximum_stays():
    """The automatic checks are what lowers the maximum: the smoother flags alone do not."""
    pr = make_problem(300, seed=0)
    off = FusionParams.model_validate({"reliability": {"enabled": False}})
    r_off = fuse(pr.abs_poses, pr.edges, off, K=pr.K, box_corners_o=pr.corners)
    r_on = fuse(pr.abs_poses, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    ta, _ = pose_errors(pr.abs_poses.T_o2c, pr.T_o2c_true)
    t_off, _ = pose_errors(r_off.T_o2c_fused, pr.T_o2c_true)
    t_on, _ = pose_errors(r_on.T_o2c_fused, pr.T_o2c_true)
    assert t_off.max() > 0.6 * ta.max()
    assert t_on.max() < 0.5 * t_off.max()


@pytest.mark.slow
@pytest.mark.parametrize("kw", [dict(rel_mm=2.0, rel_deg=0.5), dict(n_bursts=3, burst_len=(12, 20)), dict(outlier_rate=0.08, n_bursts=4)])
def test_reliability_harder_problems(kw):
    for seed in (3, 4):
        pr, r = _run(seed, **kw)
        dw = r.downweighted
        assert dw[pr.bad].mean() >= 0.90
        assert dw[~pr.injected].mean() <= 0.05
        ta, _ = pose_errors(pr.abs_poses.T_o2c, pr.T_o2c_true)
        tf, _ = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
        assert tf.max() <= 0.6 * ta.max() and tf.mean() <= ta.mean()


def test_deterministic():
    pr = make_problem(120, seed=5)
    a = fuse(pr.abs_poses, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    b = fuse(pr.abs_poses, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    assert np.array_equal(a.T_o2c_fused, b.T_o2c_fused) and a.level == b.level and np.array_equal(a.cov, b.cov)


def test_mask_flags_downweight_and_no_box_note():
    pr = make_problem(80, seed=6, outlier_rate=0.0, n_bursts=0)
    r = fuse(pr.abs_poses, pr.edges, P, mask_flags={10: ["empty"], 11: []})
    assert r.level[10] == "unreliable" and r.source[10] == "mask" and "empty" in r.reasons[10]
    assert r.level[11] == "reliable"
    assert any("box-jitter criterion off" in n for n in r.notes)


def test_frames_only_in_edges_get_poses_from_the_chain():
    pr = make_problem(60, seed=7, outlier_rate=0.0, n_bursts=0, jitter_mm=0.0, jitter_deg=0.0)
    keep = np.ones(60, bool)
    keep[[20, 21, 22]] = False
    ap = pr.abs_poses
    sub = AbsolutePoses(ap.frame_index[keep], ap.t[keep], ap.T_o2c[keep], [f for f, k in zip(ap.flags, keep) if k], "sub")
    r = fuse(sub, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    assert list(r.frame_index) == list(range(60))
    assert not r.has_abs[20] and r.level[20] == "none"
    tf, rf = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
    assert tf[20:23].max() < 3.0 and rf[20:23].max() < 0.5
    assert r.t[21] == pytest.approx(21 / 15.0)


def test_smoother_flags_set_initial_levels():
    pr = make_problem(60, seed=8, outlier_rate=0.0, n_bursts=0)
    flags = list(pr.abs_poses.flags)
    flags[5], flags[6], flags[7] = "rejected_outlier", "no_measurement", "symmetry_remapped"
    ap = AbsolutePoses(pr.abs_poses.frame_index, pr.abs_poses.t, pr.abs_poses.T_o2c, flags, "x")
    r = fuse(ap, pr.edges, P, K=pr.K, box_corners_o=pr.corners)
    assert r.level[5] == "unreliable" and r.information[5] == 1000.0 and r.source[5] == "smoother"
    assert r.level[6] == "outlier" and r.level[7] == "reliable" and r.information[7] == 1e5


def test_fused_priors_only_equals_input():
    """Without relative edges each node is its prior (a check of the prior's convention)."""
    T = np.stack([make_T(so3_exp([0.1 * k, 0.2, 0]), [0.01 * k, 0, 0.5]) for k in range(5)])
    ap = AbsolutePoses(np.arange(5), np.arange(5) / 15.0, T, ["accepted"] * 5, "x")
    r = fuse(ap, None, P)
    np.testing.assert_allclose(r.T_o2c_fused, T, atol=1e-9)
    np.testing.assert_allclose(np.linalg.inv(r.cov[0]), np.linalg.inv(r.cov[0]).T, rtol=1e-9)


def test_detection_does_not_depend_on_relative_information_scale():
    """The chain score uses the relative-only trajectory, whose shape does not depend on the edges' information
    scale: with the paper's isotropic 1e2 the same frames are found when the chain's precision is ignored
    (chain_sigma_z = 0). With the default, 1e2 (0.1 m / 0.1 rad per edge) makes the chain imprecise, which
    only matters where it is less precise than typical (see test_fusion_edges)."""
    from dynopets.relative.edges import RelativeEdges

    pr = make_problem(300, seed=9)
    e = pr.edges
    weak = RelativeEdges(e.i, e.j, e.Z, np.tile(np.eye(6) * 1e2, (len(e.i), 1, 1)), e.n_inliers, e.rmse, list(e.reason))
    P0 = P.model_copy(update={"reliability": P.reliability.model_copy(update={"chain_sigma_z": 0.0})})
    r = fuse(pr.abs_poses, weak, P0, K=pr.K, box_corners_o=pr.corners)
    dw = r.downweighted
    assert dw[pr.bad].mean() >= 0.9 and dw[~pr.injected].mean() <= 0.05
    ta, _ = pose_errors(pr.abs_poses.T_o2c, pr.T_o2c_true)
    tf, _ = pose_errors(r.T_o2c_fused, pr.T_o2c_true)
    assert tf.mean() <= ta.mean()
