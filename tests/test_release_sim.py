"""Release export of a simulated session: visibility against the simulator's exact masks (hand occlusion).

The reference visible fraction is the exact mask (``ground_truth/masks``, the object where neither
the hand nor the scene hides it) over the full silhouette on the 3x canvas (``px_count_all``, whose
count is checked analytically in ``test_release_bop.py``).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from dynopets.config import load_params
from dynopets.release.bop_json import read_bop_scene
from dynopets.release.export import export_release
from dynopets.release.h5 import read_h5
from dynopets.release.model import load_object_model
from dynopets.release.sequence import SequenceAnnotation
from dynopets.session.ground_truth import load_ground_truth

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def sim_release(tmp_path_factory):
    from dynopets.sim.simulate import simulate_session

    tmp = tmp_path_factory.mktemp("simrel")
    sp = load_params().sim.model_copy(update={"width": 320, "height": 240})
    sess = simulate_session(tmp / "sim", sp, frames=24, seed=3)
    gt = load_ground_truth(sess)
    model = load_object_model(gt.root / gt.model_file, 1)
    n = len(gt.T_o2c)
    seq = SequenceAnnotation(sess, gt.T_o2c, np.ones(n, bool), model, gt.T_c2m, None, gt.T_c2cb)
    params = load_params()
    man = export_release([seq], tmp / "rel", params.release, all_params=params)
    return tmp / "rel", gt, seq, man, params


def _fractions(rel, gt, method_vf=None):
    sc = read_bop_scene(rel / "bop" / "test" / "000001")
    ours, ref = [], []
    for k, fid in enumerate(gt.frame_index):
        info = sc.gt_info[int(fid)][0]
        exact = cv2.imread(str(gt.root / "masks" / f"{int(fid):06d}.png"), cv2.IMREAD_GRAYSCALE) > 127
        if info["px_count_all"] == 0:
            continue
        ours.append(info["visib_fract"])
        ref.append(exact.sum() / info["px_count_all"])
    return np.array(ours), np.array(ref)


def test_visib_fract_agrees_with_exact_masks(sim_release):
    rel, gt, seq, man, params = sim_release
    ours, ref = _fractions(rel, gt)
    err = np.abs(ours - ref)
    assert len(err) >= 20 and ref.min() < 0.97  # the hand hides part of the object
    assert err.max() <= 0.02, err  # issue 9 acceptance: every frame within 0.02


def test_hysteresis_beats_plain_bop_on_hand_occlusion(sim_release, tmp_path):
    """The plain BOP test counts fingers on the surface and sensor holes as visible: biased high."""
    rel, gt, seq, man, params = sim_release
    rp = params.release.model_copy(update={"visib_method": "bop"})
    export_release([seq], tmp_path / "bop", rp, formats=("bop",))
    ours, ref = _fractions(rel, gt)
    bop, _ = _fractions(tmp_path / "bop", gt)
    assert np.mean(bop - ref) > np.abs(np.mean(ours - ref))
    assert np.all(bop >= ours - 1e-12)  # hysteresis only adds hidden pixels to BOP's


def test_sim_round_trip_and_gripper_frames(sim_release):
    rel, gt, seq, man, _ = sim_release
    assert man["status"] == "complete"
    sc = read_bop_scene(rel / "bop" / "test" / "000001")
    assert np.array_equal(sc.im_ids, gt.frame_index)  # dropped frames keep their indices
    assert np.abs(sc.T_o2c - gt.T_o2c).max() < 1e-9 and np.abs(sc.T_c2m - gt.T_c2m).max() < 1e-9
    h = read_h5(rel / "h5" / f"{seq.seq_name}.h5")
    assert np.abs(h.Object_to_camera - gt.T_o2c).max() == 0.0
    # gripper_to_world is the camera body's Mocap pose T_cb2m = T_c2m @ inv(T_c2cb)
    T_cb2m = gt.T_c2m @ np.linalg.inv(gt.T_c2cb)
    assert np.abs(h.gripper_to_world - T_cb2m).max() < 1e-9  # gt.yaml stores T_c2cb to 12 digits
    assert np.array_equal(h.frame_tstamps, gt.t_device)


def test_cli_export_with_calibration_uses_mocap(sim_release, tmp_path):
    """Camera poses from the session's Mocap + calibration (ground_truth/gt.yaml layout) match the truth."""
    from typer.testing import CliRunner

    from dynopets.cli import app
    from dynopets.geometry import inv_T, rot_angle_deg
    from dynopets.io.tum import write_tum

    rel, gt, seq, _, _ = sim_release
    write_tum(tmp_path / "poses.tum", gt.t_device, gt.T_o2c, digits=17)
    res = CliRunner().invoke(app, [
        "release", "export", "--session", str(seq.session), "--poses", str(tmp_path / "poses.tum"),
        "--model", str(gt.root / "model"), "--calib", str(gt.root / "gt.yaml"), "--obj-id", "3",
        "--out", str(tmp_path / "rel"), "--format", "bop,h5"])
    assert res.exit_code == 0, res.output
    sc = read_bop_scene(tmp_path / "rel" / "bop" / "test" / "000001")
    ok = np.isfinite(sc.T_w2c).all(axis=(1, 2))
    assert ok.sum() >= len(ok) - 2  # Mocap covers the take (dropouts are short)
    d = inv_T(gt.T_c2m[ok]) @ sc.T_c2m[ok]
    assert rot_angle_deg(d[:, :3, :3]).max() < 0.2 and np.linalg.norm(d[:, :3, 3], axis=1).max() < 0.002
    h = read_h5(tmp_path / "rel" / "h5" / f"{seq.seq_name}.h5")
    assert np.abs(h.gripper_to_cam_constant - inv_T(gt.T_c2cb)).max() < 1e-9 and not h.gripper_is_camera
