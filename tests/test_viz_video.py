"""The MP4 writer (I420 fed by OpenCV) and the rerun archetypes of the diagnostics (depth, RGB, box strips)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.mark.parametrize("size", [(64, 48), (65, 47)])
def test_video_writer_round_trip(tmp_path, size):
    """Frames come back close to what was written, for even (I420 input) and odd (RGB input) sizes."""
    import imageio.v2 as imageio

    from dynopets.viz.video import VideoWriter

    w, h = size
    yy, xx = np.mgrid[0:h, 0:w]
    frames = [np.stack([(xx * 4 + k * 10) % 256, (yy * 5) % 256, np.full_like(xx, 128)], -1).astype(np.uint8) for k in range(8)]
    vw = VideoWriter(tmp_path / "v.mp4", (w, h), 15.0, "ultrafast", 10)
    assert vw.i420 == (w % 2 == 0 and h % 2 == 0)
    for f in frames:
        vw.write(vw.prepare(f))
    vw.close()
    r = imageio.get_reader(tmp_path / "v.mp4")
    got = [r.get_data(i) for i in range(len(frames))]
    r.close()
    import cv2

    for g, f in zip(got, frames):
        # sizes off the 16 px macro block are scaled up to it (as imageio always did): scale back to compare
        assert g.shape[0] % 16 == 0 and g.shape[1] % 16 == 0 and g.shape[0] >= h and g.shape[1] >= w
        err = np.abs(cv2.resize(g, (w, h), interpolation=cv2.INTER_AREA).astype(float) - f).mean()
        assert err < (6.0 if (w, h) == g.shape[1::-1] else 15.0), err
    with pytest.raises(ValueError, match="frame of"):
        VideoWriter(tmp_path / "x.mp4", (w, h), 15.0, "ultrafast", 10).prepare(frames[0][:-2])


def test_depth_goes_to_rerun_as_the_session_png(tmp_path):
    """The PNG bytes of the session are logged as they are; another format falls back to the decoded image."""
    import cv2
    import rerun as rr

    from dynopets.viz.annotate_log import _depth_archetype

    depth = (np.arange(12 * 16, dtype=np.uint16).reshape(12, 16) * 7)
    png = tmp_path / "d.png"
    cv2.imwrite(str(png), depth)

    class _S:  # the two things _depth_archetype reads of a Session
        class meta:
            class sensor:
                depth_scale_m = 0.001

        def __init__(self, path):
            self.path = path

        def depth_path(self, i):
            return self.path

        def depth_raw(self, i):
            return depth

    a = _depth_archetype(_S(png), 0)
    assert isinstance(a, rr.EncodedDepthImage)
    blob = a.blob.as_arrow_array().to_pylist()[0]
    assert bytes(blob) == png.read_bytes()
    np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(bytes(blob), np.uint8), cv2.IMREAD_UNCHANGED), depth)
    tif = tmp_path / "d.tiff"
    cv2.imwrite(str(tif), depth)
    assert isinstance(_depth_archetype(_S(tif), 0), rr.DepthImage)


def test_diagnostics_of_a_session_without_masks(tmp_path):
    """Masks are optional: the recording then has depth, RGB and boxes for every frame and no mask entity."""
    import yaml

    from dynopets.config import load_params
    from dynopets.session import Session
    from dynopets.sim.simulate import simulate_session
    from dynopets.viz.annotate_log import write_diagnostics
    from dynopets.viz.rr import rrd_summary

    sim = load_params().sim.model_copy(update={"width": 160, "height": 120})
    root = simulate_session(tmp_path / "s", sim, frames=5, seed=2, object_name="mug")
    doc = yaml.safe_load((root / "session.yaml").read_text())
    doc.pop("masks", None)
    (root / "session.yaml").write_text(yaml.safe_dump(doc, sort_keys=False))
    s = Session(root)
    assert s.mask(0) is None
    T = np.tile(np.eye(4), (s.n_frames, 1, 1))
    T[:, 2, 3] = 0.5
    T[1] = np.nan  # no pose in frame 1: its row holds no strips (the viewer must not keep frame 0's box)
    write_diagnostics(s, tmp_path / "d.rrd", tmp_path / "d.mp4", {"raw": T, "fused": T}, np.array([0.05, 0.05, 0.05]),
                      [""] * s.n_frames)
    rows = rrd_summary(tmp_path / "d.rrd")
    assert rows["/camera/rgb/image"] == rows["/depth"] == s.n_frames
    # one temporal row per frame, plus the static style row
    assert rows["/camera/rgb/boxes/raw"] == rows["/camera/rgb/boxes/fused"] == rows["/camera/rgb/axes/fused"] == s.n_frames + 1
    assert "/camera/rgb/mask" not in rows
    assert (tmp_path / "d.mp4").stat().st_size > 0


def test_box_strips_are_the_mp4_overlay_projection():
    """The recording's box and axis strips are the corners :func:`project` gives the MP4's drawing, per frame;
    frames with no pose or a corner behind the camera have none."""
    from dynopets.geometry.se3 import make_T
    from dynopets.viz.annotate_log import box_strips
    from dynopets.viz.overlay import EDGES, box_corners, project
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(3)
    K = np.array([[500.0, 0, 320], [0, 505.0, 240], [0, 0, 1]])
    size = np.array([0.08, 0.05, 0.12])
    n = 7
    T = np.stack([make_T(Rotation.random(random_state=k).as_matrix(), rng.normal(0, 0.05, 3) + [0, 0, 0.6]) for k in range(n)])
    T[2] = np.nan
    T[4, 2, 3] = 0.03  # the box straddles the camera plane
    for axes in (False, True):
        strips, counts = box_strips(T, K, size, axes=axes)
        m = 3 if axes else 12
        assert counts.tolist() == [m, m, 0, m, 0, m, m]
        got = iter(strips.reshape(-1, m, 2, 2))
        L = size.max() / 2
        pts = np.array([[0, 0, 0], [L, 0, 0], [0, L, 0], [0, 0, L]]) if axes else box_corners(size)
        pairs = [(0, 1), (0, 2), (0, 3)] if axes else EDGES
        for k in range(n):
            if counts[k] == 0:
                continue
            uv = project(pts, T[k], K)
            want = np.array([[uv[a], uv[b]] for a, b in pairs])
            np.testing.assert_allclose(next(got), want, atol=1e-3)  # float32 pixels


def test_jpeg_frames_go_to_rerun_as_their_bytes(tmp_path):
    """A JPEG RGB file is logged as it is; another format is decoded and JPEG-compressed."""
    import cv2
    import rerun as rr

    from dynopets.viz.rr import rgb_image

    img = (np.arange(24 * 32 * 3, dtype=np.uint8).reshape(24, 32, 3) * 5)
    paths = {"jpg": tmp_path / "f.jpg", "png": tmp_path / "f.png"}
    for p in paths.values():
        cv2.imwrite(str(p), img)

    class _S:
        def __init__(self, path):
            self.path = path

        def rgb_path(self, i):
            return self.path

        def rgb(self, i):
            return cv2.cvtColor(cv2.imread(str(self.path)), cv2.COLOR_BGR2RGB)

    a = rgb_image(_S(paths["jpg"]), 0, None, 85)
    assert isinstance(a, rr.EncodedImage)
    assert bytes(a.blob.as_arrow_array().to_pylist()[0]) == paths["jpg"].read_bytes()
    b = bytes(rgb_image(_S(paths["png"]), 0, None, 85).blob.as_arrow_array().to_pylist()[0])
    assert b.startswith(b"\xff\xd8\xff") and b != paths["png"].read_bytes()  # compressed from the decoded pixels
    back = cv2.cvtColor(cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    assert np.abs(back.astype(float) - img).mean() < 12
