"""Symmetric objects in the fusion: angle synchronisation over the edges, aligned priors, fused accuracy."""

from __future__ import annotations

import numpy as np
import pytest

from dynopets.absolute.symmetry import SymmetryGroup
from dynopets.config import load_params
from dynopets.fusion.fuse import fuse
from dynopets.fusion.inputs import AbsolutePoses
from dynopets.fusion.symmetry import align_to_edges, synchronise_angles
from dynopets.fusion.synth import make_problem
from dynopets.geometry.se3 import inv_T, so3_log
from dynopets.metrics.session_eval import nearest_to_truth, pose_errors

CAN = SymmetryGroup(axis=np.array([0.0, 1.0, 0.0]), offset=np.array([0.004, 0.0, -0.003]))


def _wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def test_synchronise_recovers_angles_up_to_gauge_and_ignores_an_outlier_edge():
    rng = np.random.default_rng(3)
    n = 60
    phi = np.cumsum(rng.normal(0, 0.4, n))  # wraps several times around
    a = np.r_[np.arange(n - 1), np.arange(n - 2), np.arange(n - 5)]
    b = np.r_[np.arange(1, n), np.arange(2, n), np.arange(5, n)]
    delta = _wrap(phi[b] - phi[a] + rng.normal(0, np.radians(0.3), len(a)))
    delta[10] = _wrap(delta[10] + 2.0)  # one grossly wrong edge
    est, res = synchronise_angles(n, a, b, delta, np.radians(2.0))
    d = _wrap(est - phi)
    d = _wrap(d - np.arctan2(np.sin(d).mean(), np.cos(d).mean()))  # the gauge is free
    assert np.degrees(np.abs(d)).max() < 1.5  # 0.3 deg per edge accumulates along the chain
    assert np.degrees(np.abs(_wrap(np.diff(est) - np.diff(phi)))).max() < 0.6
    assert abs(np.degrees(res[10])) > 90  # the outlier edge is left with its error, not spread
    assert np.degrees(np.abs(np.delete(res, 10))).max() < 1.5
    # gauge: circular mean of the corrections is zero
    assert abs(np.arctan2(np.sin(est).mean(), np.cos(est).mean())) < 1e-9


def test_synchronise_leaves_isolated_nodes_alone():
    est, res = synchronise_angles(5, np.array([0, 1]), np.array([1, 2]), np.array([0.3, -0.1]), 0.05)
    assert est[3] == 0.0 and est[4] == 0.0
    assert np.allclose(_wrap(est[1] - est[0]), 0.3) and np.allclose(_wrap(est[2] - est[1]), -0.1)
    assert np.allclose(res, 0.0, atol=1e-9)


def test_align_to_edges_makes_arbitrary_symmetry_angles_consistent():
    pr = make_problem(120, seed=4, outlier_rate=0.0, n_bursts=0, jitter_mm=0.0, jitter_deg=0.0, rel_mm=1e-6, rel_deg=1e-6)
    T = pr.T_o2c_true
    rng = np.random.default_rng(0)
    phi_true = np.cumsum(rng.normal(0, 0.3, len(T)))  # the smoother's wandering, arbitrary angle
    T_abs = T @ CAN.continuous(phi_true)
    e = pr.edges
    T_al, phi_deg, res = align_to_edges(T_abs, np.ones(len(T), bool), e.i, e.j, e.Z, CAN)
    # every aligned pose is the truth times one common symmetry transform
    common = inv_T(T) @ T_al
    ang = np.degrees(np.linalg.norm(so3_log(np.swapaxes(common[:, :3, :3], 1, 2) @ common[0, :3, :3]), axis=1))
    assert ang.max() < 1e-4
    assert np.abs(common[:, :3, 3] - common[0, :3, 3]).max() < 1e-7
    assert np.nanmax(np.abs(res)) < 1e-4
    # and it is only a rotation about the axis: the same observation
    T_m = nearest_to_truth(T_al, T_abs, CAN)
    assert np.abs(T_m - T_abs).max() < 1e-9


def test_align_is_a_no_op_without_continuous_symmetry():
    pr = make_problem(30, seed=1)
    T_al, phi, _ = align_to_edges(pr.abs_poses.T_o2c, np.ones(30, bool), pr.edges.i, pr.edges.j, pr.edges.Z, SymmetryGroup())
    assert np.array_equal(T_al, pr.abs_poses.T_o2c) and not phi.any()


@pytest.mark.parametrize("seed", [0, 1])
def test_fusing_a_symmetric_object_with_wandering_prior_angles(seed):
    """Priors whose angle about the axis wanders (as a smoother's does) fuse to the truth only when aligned."""
    pr = make_problem(240, seed=seed)
    T = pr.T_o2c_true
    rng = np.random.default_rng(seed + 10)
    phi = np.cumsum(rng.normal(0, np.radians(3.0), len(T)))
    ap = pr.abs_poses
    ap_sym = AbsolutePoses(ap.frame_index, ap.t, ap.T_o2c @ CAN.continuous(phi), ap.flags, "synthetic-sym")
    P = load_params().fusion
    err = {}
    for name, s in (("aligned", CAN), ("plain", None)):
        r = fuse(ap_sym, pr.edges, P, K=pr.K, box_corners_o=pr.corners, sym=s)
        et, _ = pose_errors(nearest_to_truth(r.T_o2c_fused, T, CAN), T)
        good = ~pr.injected
        err[name] = (float(np.mean(et[good])), float(np.max(et)), float(np.mean(r.downweighted[good])))
    ea, ep = err["aligned"], err["plain"]
    et_abs, _ = pose_errors(nearest_to_truth(ap_sym.T_o2c, T, CAN), T)
    assert ea[0] < 0.8 * float(np.mean(et_abs[~pr.injected]))  # fused beats the priors on the mean
    assert ea[2] < 0.05  # few good frames down-weighted
    assert ea[0] < ep[0] and ea[1] < ep[1]
