"""Motion edges: the smoother's own frame-to-frame motion with its RTS cross-covariance information."""

from __future__ import annotations

import numpy as np
import pytest

from dynopets.absolute.config import SmootherParams
from dynopets.absolute.estimates import AbsoluteEstimates
from dynopets.absolute.smoother import flag_label, smooth_estimates
from dynopets.absolute.synthetic import corrupt
from dynopets.config import load_params
from dynopets.fusion.fuse import fuse
from dynopets.fusion.inputs import AbsolutePoses
from dynopets.fusion.motion import free_direction_removed
from dynopets.fusion.synth import make_problem, pose_errors, rpe


def test_free_direction_removed_is_the_cost_minimised_along_that_direction():
    """x^T L' x == min_s (x + s u)^T L (x + s u): the direction u costs nothing, the rest is kept (checked by a
    numerical minimiser, independent of the closed form)."""
    from scipy.optimize import minimize_scalar

    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 6, 6))
    L = A @ np.swapaxes(A, 1, 2) + 0.1 * np.eye(6)
    u = rng.normal(size=(3, 6))
    Lp = free_direction_removed(L, u)
    assert np.abs(np.einsum("nij,nj->ni", Lp, u)).max() < 1e-9 * np.abs(L).max()
    for k in range(3):
        for _ in range(5):
            x = rng.normal(size=6)
            best = minimize_scalar(lambda s: (x + s * u[k]) @ L[k] @ (x + s * u[k]), tol=1e-12).fun
            assert x @ Lp[k] @ x == pytest.approx(best, rel=1e-6, abs=1e-10)
    assert np.all(np.linalg.eigvalsh(Lp) > -1e-9 * np.abs(L).max())


def _smoothed_problem(seed: int):
    """Truth and edges from the synthetic fusion problem; absolute poses from a real smoother run."""
    pr = make_problem(240, seed=seed, outlier_rate=0.0, n_bursts=0)
    T = pr.T_o2c_true
    t = pr.abs_poses.t
    Tm, _ = corrupt(T, seed, sigma_rot_deg=1.0, sigma_t=(0.002, 0.002, 0.004))
    p = SmootherParams(meas_corr_time_s=0.0, meas_sigma_rot_deg=1.0, meas_sigma_t_m=(0.002, 0.002, 0.004),
                       sigma_acc=0.3, sigma_ang_acc=1.0)  # the motion of make_problem
    est = AbsoluteEstimates(pr.abs_poses.frame_index, t, Tm, np.ones(len(t)), np.ones(len(t), bool), "synthetic")
    r = smooth_estimates(est, p)
    ap = AbsolutePoses(r.frame_index, r.t, r.T_refined, [flag_label(f) for f in r.flags], "smoothed",
                       r.cov_pose_gtsam, r.cov_cross_gtsam)
    return pr, ap


@pytest.mark.parametrize("seed", [0, 1])
def test_motion_edges_keep_the_smoothers_frame_to_frame_precision(seed):
    pr, ap = _smoothed_problem(seed)
    T = pr.T_o2c_true
    P = load_params().fusion
    out = {}
    for on in (True, False):
        gp = P.graph.model_copy(update={"motion_edges": on})
        r = fuse(ap, pr.edges, P.model_copy(update={"graph": gp}), K=pr.K, box_corners_o=pr.corners)
        out[on] = (float(np.mean(rpe(r.T_o2c_fused, T)[1])), float(np.mean(pose_errors(r.T_o2c_fused, T)[0])))
        if on:
            assert not any("motion edges off" in n for n in r.notes)
    ref_rpe = float(np.mean(rpe(ap.T_o2c, T)[1]))
    ref_ate = float(np.mean(pose_errors(ap.T_o2c, T)[0]))
    assert out[True][0] < out[False][0]  # the increments are better with the smoother's correlation
    assert out[True][0] <= 1.05 * ref_rpe  # and no worse than the smoother's own (within 5 %)
    assert out[True][1] < ref_ate  # the relative edges still improve the absolute accuracy


def test_motion_edges_need_the_cross_covariances():
    pr, ap = _smoothed_problem(0)
    ap2 = AbsolutePoses(ap.frame_index, ap.t, ap.T_o2c, ap.flags, "no cross", ap.cov, None)
    r = fuse(ap2, pr.edges, load_params().fusion, K=pr.K, box_corners_o=pr.corners)
    assert any("motion edges off" in n for n in r.notes)


def test_symmetric_motion_edges_converge_and_help():
    """Continuous symmetry: the motion edges carry no information about the axis (up to a 1e-6 floor that
    keeps GTSAM's LM well-posed); the priors' angle wanders like a smoother's; LM must make real steps and
    the fused poses beat the priors."""
    from dynopets.absolute.symmetry import SymmetryGroup
    from dynopets.metrics.session_eval import nearest_to_truth

    can = SymmetryGroup(axis=np.array([0.0, 1.0, 0.0]), offset=np.array([0.004, 0.0, -0.003]))
    pr, ap = _smoothed_problem(1)
    T = pr.T_o2c_true
    phi = np.cumsum(np.random.default_rng(5).normal(0, np.radians(3.0), len(T)))
    aps = AbsolutePoses(ap.frame_index, ap.t, ap.T_o2c @ can.continuous(phi), ap.flags, "sym", ap.cov, ap.cov_cross)
    r = fuse(aps, pr.edges, load_params().fusion, K=pr.K, box_corners_o=pr.corners, sym=can)
    assert not any("made no step" in n for n in r.notes)
    assert r.rounds[0]["lm_iterations"] > 0 and r.rounds[0]["final_error"] < 0.5 * r.rounds[0]["initial_error"]
    ef, _ = pose_errors(nearest_to_truth(r.T_o2c_fused, T, can), T)
    ea, _ = pose_errors(nearest_to_truth(aps.T_o2c, T, can), T)
    assert ef.mean() < ea.mean()
