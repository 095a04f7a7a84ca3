"""Simulated FoundationPose and CoTracker outputs follow their configured error models."""

from __future__ import annotations

import numpy as np

from dynopets.geometry import rot_angle_deg, so3_exp
from dynopets.session import Session
from dynopets.session.ground_truth import load_ground_truth
from dynopets.sim.estimators import foundationpose
from tests.sim_helpers import session, sim_params


def _read_fp(ses):
    d = ses.root / ses.meta.estimates.foundationpose / "ob_in_cam"
    return np.stack([np.loadtxt(d / f"{i:06d}.txt") for i in ses.frame_ids])


def _errors(T_est, T_gt):
    dr = rot_angle_deg(np.swapaxes(T_gt[:, :3, :3], 1, 2) @ T_est[:, :3, :3])
    dt = np.linalg.norm(T_est[:, :3, 3] - T_gt[:, :3, 3], axis=1)
    return np.atleast_1d(dr), dt


def test_fp_files_and_event_errors():
    s = session("std", frames=40, validation=True, params=(("write_gt_rgb_depth", True),))
    ses, gt = Session(s), load_ground_truth(s)
    T = _read_fp(ses)
    assert T.shape == (ses.n_frames, 4, 4) and np.allclose(T[:, 3], [0, 0, 0, 1])
    dr, dt = _errors(T, gt.T_o2c)
    rows = {int(i): k for k, i in enumerate(gt.frame_index)}
    bad = [rows[i] for i in gt.events["fp_outlier"] + gt.events["fp_burst"]]
    assert len(bad) >= 5  # at least one burst in a 40-frame session
    assert all((dr[k] > 4.0) or (dt[k] > 0.008) for k in bad)
    good = np.setdiff1d(np.arange(len(T)), bad + [rows[i] for i in gt.events.get("fp_flip", [])])
    assert np.median(dr[good]) < 2.0 and np.median(dt[good]) < 0.008


def test_fp_jitter_scale_and_symmetry_flips():
    # the error model on a long synthetic ground truth (no rendering needed)
    p = sim_params()
    n = 2000
    rng = np.random.default_rng(0)
    T_gt = np.tile(np.eye(4), (n, 1, 1))
    T_gt[:, :3, :3] = so3_exp(rng.normal(size=(n, 3)))
    T_gt[:, 2, 3] = 0.6
    sym = [{"axis": [0.0, 1.0, 0.0], "offset": [0.0, 0.0, 0.0]}]
    T_est, ev = foundationpose(T_gt, np.ones(n), p, np.random.default_rng(1), sym, [])
    dr, dt = _errors(T_est, T_gt)
    special = set(ev["fp_outlier"]) | set(ev["fp_burst"]) | set(ev["fp_flip"])
    normal = np.array(sorted(set(range(n)) - special))
    # rotation: 3 axes of sigma s -> RMS angle sqrt(3) s; translation RMS = |sigma_xyz|
    rms_r = np.sqrt(np.mean(dr[normal] ** 2))
    rms_t = np.sqrt(np.mean(dt[normal] ** 2))
    assert abs(rms_r - np.sqrt(3) * p.fp_rot_sigma_deg) < 0.15 * np.sqrt(3) * p.fp_rot_sigma_deg
    assert abs(rms_t - np.linalg.norm(p.fp_trans_sigma_m)) < 0.15 * np.linalg.norm(p.fp_trans_sigma_m)
    # white jitter + AR(1) wander: lag-1 autocorrelation of the x translation error near (1 - white_frac) * a
    pairs = normal[np.isin(normal + 1, normal)]
    e = (T_est[:, 0, 3] - T_gt[:, 0, 3])[pairs]
    e1 = (T_est[:, 0, 3] - T_gt[:, 0, 3])[pairs + 1]
    assert abs(np.corrcoef(e, e1)[0, 1] - (1.0 - p.fp_white_frac) * p.fp_ar_coeff) < 0.1
    assert len(ev["fp_outlier"]) == round(p.fp_outlier_rate * n)
    # flips: large plain rotation error, but the symmetry axis and the position agree
    f = np.array(ev["fp_flip"])
    assert len(f) > 0
    assert np.median(dr[f]) > 20
    y_gt, y_est = T_gt[f, :3, 1], T_est[f, :3, 1]
    ang = np.degrees(np.arccos(np.clip(np.sum(y_gt * y_est, axis=1), -1, 1)))
    assert ang.max() < 5 and dt[f].max() < 0.03


def test_cotracker_tracks_follow_projections():
    s = session("std", frames=40, validation=True, params=(("write_gt_rgb_depth", True),))
    ses, gt = Session(s), load_ground_truth(s)
    z = np.load(ses.root / ses.meta.estimates.cotracker)
    tr, vis = z["tracks"], z["visibility"]
    assert tr.dtype == np.float32 and vis.dtype == bool and int(z["query_frame"]) == 0
    assert tr.shape == (ses.n_frames, sim_params().ct_points, 2) and vis.shape == tr.shape[:2]
    g = np.load(gt.root / "cotracker_gt.npz")
    P = g["points_o"]
    K = ses.K_rgb
    for k in range(ses.n_frames):  # independent projection of the 3D points
        pc = P @ gt.T_o2c[k, :3, :3].T + gt.T_o2c[k, :3, 3]
        uv = pc[:, :2] / pc[:, 2:] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        assert np.abs(uv - g["tracks_true"][k]).max() < 1e-6
    vt = g["visibility_true"]
    assert vt[0].all() and (~vt).any()  # all queries visible in frame 0, some occluded later
    err = np.linalg.norm(tr - g["tracks_true"], axis=2)
    assert np.median(err[1:][vt[1:]]) < 1.5 and np.median(err[1:][vt[1:]]) > 0.2
    assert 0.9 < (vis == vt).mean() < 0.995
    # visible true tracks land on the exact mask
    hits = []
    for k in range(0, ses.n_frames, 5):
        m = gt.mask(ses.frame_ids[k])
        u, v = np.rint(g["tracks_true"][k][vt[k]]).astype(int).T
        hits.append(m[v, u].mean())
    assert np.mean(hits) > 0.97


def test_fp_discrete_flips_are_box_symmetries():
    from dynopets.sim.objects import builtin_object

    box = builtin_object("box")
    p = sim_params()
    n = 600
    T_gt = np.tile(np.eye(4), (n, 1, 1))
    T_gt[:, 2, 3] = 0.7
    T_est, ev = foundationpose(T_gt, np.ones(n), p, np.random.default_rng(2), [], box.sym_discrete)
    f = ev["fp_flip"]
    assert len(f) > 0
    for k in f:
        D = np.linalg.inv(T_gt[k]) @ T_est[k]
        best = min(rot_angle_deg(D[:3, :3].T @ S[:3, :3]) for S in box.sym_discrete)
        assert best < 4.0 and rot_angle_deg(D[:3, :3]) > 170
