"""Session format: round trip, lazy access and every defect `dynopets check` must name."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from dynopets.session import Session, SessionError
from dynopets.session.check import check_session

from conftest import write_tiny_session


def test_round_trip_same_arrays(tiny_session):
    root, data = tiny_session
    s = Session(root)
    assert s.n_frames == len(data["t"])
    np.testing.assert_array_equal(s.timestamps, data["t"])
    for i, f in enumerate(s.iter_frames()):
        np.testing.assert_array_equal(f.rgb, data["rgb"][i])
        np.testing.assert_allclose(f.depth, data["depth"][i], atol=1e-6)
        np.testing.assert_array_equal(f.mask, data["mask"][i])
    m = s.mocap_camera
    np.testing.assert_allclose(m.t, data["t_mocap"], atol=1e-6)
    np.testing.assert_allclose(m.T, data["T_mocap"], atol=1e-6)
    assert check_session(root).ok


def _expect(root: Path, *fragments: str) -> None:
    rep = check_session(root)
    assert not rep.ok, "defect not detected"
    msg = "\n".join(rep.errors)
    for frag in fragments:
        assert frag in msg, f"{frag!r} not in:\n{msg}"


def test_missing_frame(tiny_session):
    root, _ = tiny_session
    (root / "rgb" / "000003.png").unlink()
    _expect(root, "000003.png", "frame 3", "missing or unreadable")


@pytest.mark.parametrize("sub, read", [("rgb", "rgb"), ("depth", "depth_raw"), ("masks", "mask")])
def test_missing_image_is_named_without_opencv_noise(tiny_session, capfd, sub, read):
    """A missing frame file raises our error (file, frame, fix) and OpenCV prints nothing on stderr."""
    root, _ = tiny_session
    s = Session(root)
    path = next(p for p in sorted((root / sub).iterdir()) if p.name.startswith("000002"))
    path.unlink()
    capfd.readouterr()
    with pytest.raises(SessionError, match=r"000002\.png: frame 2: .*missing or unreadable"):
        getattr(s, read)(2)
    err = capfd.readouterr().err
    assert "findDecoder" not in err and "WARN" not in err, err


def test_corrupt_frame(tiny_session):
    root, _ = tiny_session
    (root / "depth" / "000002.png").write_bytes(b"\x89PNG garbage")
    _expect(root, "depth/000002.png", "frame 2")


def test_truncated_rgb_frame(tiny_session):
    root, _ = tiny_session
    p = root / "rgb" / "000001.png"
    p.write_bytes(p.read_bytes()[:200])
    _expect(root, "rgb/000001.png", "frame 1", "truncated")


def test_depth_size_mismatch(tiny_session):
    root, _ = tiny_session
    import cv2

    cv2.imwrite(str(root / "depth" / "000001.png"), np.ones((31, 40), np.uint16))
    _expect(root, "000001.png", "frame 1", "depth size 40x31", "sensor.depth 40x30")


def test_rgb_size_mismatch(tiny_session):
    root, _ = tiny_session
    import cv2

    cv2.imwrite(str(root / "rgb" / "000004.png"), np.zeros((50, 64, 3), np.uint8))
    _expect(root, "rgb/000004.png", "frame 4", "RGB size 64x50")


def test_non_monotonic_timestamps(tiny_session):
    root, _ = tiny_session
    p = root / "frames.csv"
    lines = p.read_text().splitlines()
    parts = lines[4].split(",")
    parts[1] = "0.0"
    lines[4] = ",".join(parts)
    p.write_text("\n".join(lines) + "\n")
    _expect(root, "frames.csv", "frame 3", "strictly increase")


def test_mocap_nan_and_dropout(tiny_session):
    root, _ = tiny_session
    p = root / "mocap" / "camera_body.csv"
    lines = p.read_text().splitlines()
    lines[10] = lines[10].split(",")[0] + ",nan,0,0,0,0,0,1"
    del lines[30:60]  # 30 rows at 120 Hz = 0.25 s dropout
    p.write_text("\n".join(lines) + "\n")
    _expect(root, "camera_body.csv", "NaN", "lines 11", "dropout")


def test_empty_mask(tiny_session):
    root, _ = tiny_session
    import cv2

    cv2.imwrite(str(root / "masks" / "000005.png"), np.zeros((48, 64), np.uint8))
    _expect(root, "masks/000005.png", "frame 5", "mask is empty")


def test_yaml_wrong_type(tiny_session):
    root, _ = tiny_session
    doc = yaml.safe_load((root / "session.yaml").read_text())
    doc["sensor"]["fps"] = "fifteen"
    (root / "session.yaml").write_text(yaml.safe_dump(doc))
    _expect(root, "session.yaml", "sensor.fps")
    with pytest.raises(SessionError, match="sensor.fps"):
        Session(root)


def test_unknown_unit(tiny_session):
    root, _ = tiny_session
    doc = yaml.safe_load((root / "session.yaml").read_text())
    doc["object"]["scan_units"] = "furlong"
    (root / "session.yaml").write_text(yaml.safe_dump(doc))
    _expect(root, "object.scan_units", "furlong")


def test_unknown_key_is_rejected(tiny_session):
    root, _ = tiny_session
    doc = yaml.safe_load((root / "session.yaml").read_text())
    doc["sensor"]["fsp"] = 15
    (root / "session.yaml").write_text(yaml.safe_dump(doc))
    _expect(root, "sensor.fsp")


def test_missing_scan(tiny_session):
    root, _ = tiny_session
    (root / "cad" / "raw_scan.ply").unlink()
    _expect(root, "raw_scan.ply", "missing")


def test_cli_check_exit_codes(tmp_path):
    root = tmp_path / "s"
    write_tiny_session(root)
    ok = subprocess.run([sys.executable, "-m", "dynopets", "check", str(root)], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    (root / "rgb" / "000001.png").unlink()
    bad = subprocess.run([sys.executable, "-m", "dynopets", "check", str(root)], capture_output=True, text=True)
    assert bad.returncode == 1
    assert "000001.png" in bad.stderr
    gone = subprocess.run([sys.executable, "-m", "dynopets", "check", str(tmp_path / "nope")], capture_output=True, text=True)
    assert gone.returncode == 1 and "session.yaml" in gone.stderr


def test_lazy_iteration_holds_no_frames(tiny_session):
    root, _ = tiny_session
    s = Session(root)
    # the session object keeps only file names and timestamps
    assert not any(isinstance(v, np.ndarray) and v.ndim >= 2 for v in vars(s).values())


def test_flagged_empty_mask_is_a_warning_not_an_error(tiny_session):
    """An empty mask that masks/flags.json flags 'empty' (object fully hidden) is a warning; unflagged it is an error."""
    import json

    import cv2

    root, _ = tiny_session
    cv2.imwrite(str(root / "masks" / "000005.png"), np.zeros((48, 64), np.uint8))
    _expect(root, "masks/000005.png", "frame 5", "mask is empty")
    (root / "masks" / "flags.json").write_text(json.dumps({"frames": {"5": {"flags": ["empty"]}}}))
    rep = check_session(root)
    assert not any("mask is empty" in e for e in rep.errors)
    assert any("frame 5" in w and "mask is empty" in w for w in rep.warnings)
