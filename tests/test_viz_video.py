"""The MP4 writer (I420 fed by OpenCV) and the rerun depth archetype of the diagnostics."""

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
