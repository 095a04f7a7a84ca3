"""Depth consistency of absolute estimates against simulated depth and masks (ground-truth poses known)."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from dynopets.absolute.config import DepthCheckParams
from dynopets.absolute.depthcheck import _hysteresis, session_consistency, surface_samples
from dynopets.absolute.estimates import AbsoluteEstimates
from dynopets.absolute.smoother import Flag, smooth_estimates
from dynopets.config import load_params
from dynopets.geometry import make_T, so3_exp
from dynopets.session import Session
from dynopets.session.ground_truth import load_ground_truth
from sim_helpers import session as sim_session

P = DepthCheckParams()


def _setup():
    root = sim_session("depthcheck_mug", frames=40, seed=3, object_name="mug")
    s = Session(root)
    gt = load_ground_truth(root)
    row = {int(f): k for k, f in enumerate(gt.frame_index)}
    T = np.stack([gt.T_o2c[row[int(f)]] for f in s.frame_ids])
    model = next((root / "ground_truth" / "model").glob("model.*"))
    return s, T, model


def test_surface_samples_are_area_uniform_on_the_triangles():
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [5, 0, 0], [2, 2, 0]], float)  # areas 0.5 and 3
    F = np.array([[0, 1, 2], [3, 4, 5]])
    p, n = surface_samples(V, F, 8000, 0)
    first = (p[:, 0] + p[:, 1] <= 1 + 1e-12) & (p[:, 0] <= 1 + 1e-12)
    assert abs(first.mean() - 0.5 / 3.5) < 0.015
    second = p[~first]
    assert (second[:, 1] >= -1e-12).all() and (second[:, 1] <= 2 + 1e-12).all() and (second[:, 0] >= 2 - 1e-12).all()
    assert np.allclose(np.linalg.norm(n, axis=1), 1) and np.allclose(np.abs(n[:, 2]), 1)


def test_true_poses_agree_and_offset_poses_contradict():
    s, T, model = _setup()
    ok = np.ones(len(T), bool)
    c_true = session_consistency(s, s.frame_ids, T, ok, model, P)
    shift = make_T(np.eye(3), [0.03, 0.0, 0.0])
    c_shift = session_consistency(s, s.frame_ids, shift @ T, ok, model, P)
    turn = make_T(so3_exp([np.radians(30.0), 0.0, 0.0]), [0, 0, 0])  # about x (the mug is nearly symmetric about y)
    c_turn = session_consistency(s, s.frame_ids, T @ turn, ok, model, P)
    judged = np.isfinite(c_true.score)
    assert judged.mean() > 0.8
    # at 320x240 a third of a small object's points lie near its silhouette, where depth pixels mix; the
    # threshold is relative to the session's own median, so only the separation matters
    assert np.nanmedian(c_true.score) < 0.45 and np.nanmedian(c_true.median_mm) < 8.0
    both = judged & np.isfinite(c_shift.score)
    assert (c_shift.score[both] > c_true.score[both]).mean() > 0.9
    assert np.nanmedian(c_shift.score) > np.nanmedian(c_true.score) + 0.3
    assert np.nanmedian(c_turn.score) > np.nanmedian(c_true.score) + 0.15
    assert not c_true.veto.any() and c_true.note == ""


def test_a_burst_is_vetoed_with_its_ramps_and_nothing_else():
    s, T, model = _setup()
    Tb = T.copy()
    bump = np.sin(np.pi * (np.arange(10) + 0.5) / 10)  # frames 15-24, peak 4 cm along the optical axis and x
    for k, b in zip(range(15, 25), bump):
        Tb[k] = make_T(np.eye(3), b * np.array([0.03, 0.0, 0.03])) @ T[k]
    c = session_consistency(s, s.frame_ids, Tb, np.ones(len(T), bool), model, P)
    big = np.zeros(len(T), bool)
    big[15:25] = bump * np.hypot(0.03, 0.03) > 0.02
    assert c.veto[big].all()
    assert not c.veto[:15].any() and not c.veto[25:].any()


def test_a_model_in_another_frame_vetoes_nothing_and_says_so(tmp_path):
    s, T, model = _setup()
    m = o3d.io.read_triangle_mesh(str(model))
    m.rotate(so3_exp([np.radians(90.0), 0, 0]), center=(0, 0, 0))
    m.translate((0.0, 0.05, 0.0))
    wrong = tmp_path / "wrong.ply"
    o3d.io.write_triangle_mesh(str(wrong), m)
    c = session_consistency(s, s.frame_ids, T, np.ones(len(T), bool), wrong, P)
    assert not c.veto.any() and "not in the poses' object frame" in c.note


def test_hysteresis_grows_vetoes_over_consecutive_suspects_only():
    sc = np.array([0.1, 0.3, 0.5, 0.9, 0.4, 0.1, 0.4, 0.1, np.nan, 0.95])
    judged = np.isfinite(sc)
    v = _hysteresis(sc, judged, 0.8, 0.25)
    assert v.tolist() == [False, True, True, True, True, False, False, False, False, True]


def test_smoother_never_uses_vetoed_measurements():
    s, T, _ = _setup()
    est = AbsoluteEstimates(s.frame_ids, s.timestamps, T, np.ones(len(T)), np.ones(len(T), bool), "truth")
    veto = np.zeros(len(T), bool)
    veto[[10, 11, 30]] = True
    r = smooth_estimates(est, load_params().absolute.smoother, veto=veto)
    assert all(r.flags[k] & Flag.DEPTH_VETO and r.flags[k] & Flag.REJECTED for k in (10, 11, 30))
    assert not (r.flags[~veto] & Flag.DEPTH_VETO).any()
    assert r.count(Flag.DEPTH_VETO) == 3


def test_poses_in_another_axis_convention_get_a_frame_hint():
    from dynopets.absolute.framehint import cube_rotations

    root = sim_session("framehint_bottle", frames=20, seed=2, object_name="bottle")
    s = Session(root)
    gt = load_ground_truth(root)
    row = {int(f): k for k, f in enumerate(gt.frame_index)}
    T = np.stack([gt.T_o2c[row[int(f)]] for f in s.frame_ids])
    model = next((root / "ground_truth" / "model").glob("model.*"))
    V = np.asarray(o3d.io.read_triangle_mesh(str(model)).vertices)
    long_ax = int(np.argmax(np.ptp(V, axis=0)))
    other = (long_ax + 1) % 3
    R = np.eye(3)  # T_o2x: a quarter turn that lays the bottle's long axis along another axis
    c_, s_ = 0.0, 1.0
    R[[long_ax, long_ax, other, other], [long_ax, other, long_ax, other]] = [c_, -s_, s_, c_]
    T_x2o = np.eye(4)
    T_x2o[:3, :3] = R.T
    ok = np.ones(len(T), bool)
    c = session_consistency(s, s.frame_ids, T @ T_x2o, ok, model, P)
    assert "not in the poses' object frame" in c.note and "fit the model with its axes rotated" in c.note
    got = np.array(eval(c.note.split("with R = ")[1].split(":")[0]), float)
    assert any(np.allclose(got, Q) for Q in cube_rotations())
    assert np.allclose(np.abs(got[:, long_ax]), np.abs(R[:, long_ax]))  # the long axis found (up to the bottle's symmetry)
    assert "axes rotated" not in session_consistency(s, s.frame_ids, T, ok, model, P).note
