"""H.264 MP4 writer fed with I420 (yuv420p) frames converted by OpenCV.

x264 encodes yuv420p; fed RGB, ffmpeg's own swscale conversion cost a quarter of its CPU
(1.26-1.36 s against 0.97-0.99 s for 200 frames at 640x480, ultrafast). ``cv2.cvtColor`` makes
the same BT.601 conversion in 0.3 ms a frame on the caller's threads (mean absolute error against
the source RGB 3.1 / 2.8 / 3.7 grey levels, against ffmpeg's 3.1 / 2.7 / 3.6). Odd frame sizes,
which I420 cannot hold, are fed as RGB.
"""

from __future__ import annotations

import os

import cv2
import numpy as np
from numpy.typing import NDArray


class VideoWriter:
    """Write frames of one size to an MP4 with libx264 (an ffmpeg child process).

    Parameters
    ----------
    path : path
        Output ``.mp4``.
    size : (int, int)
        Frame width and height (px).
    fps : float
    preset : str
        x264 preset (``ultrafast`` ... ``veryslow``).
    crf : int
        x264 constant rate factor.
    """

    def __init__(self, path: str | os.PathLike, size: tuple[int, int], fps: float, preset: str, crf: int) -> None:
        import imageio_ffmpeg

        self.size = (int(size[0]), int(size[1]))
        self.i420 = self.size[0] % 2 == 0 and self.size[1] % 2 == 0
        self._gen = imageio_ffmpeg.write_frames(
            str(path), self.size, pix_fmt_in="yuv420p" if self.i420 else "rgb24", pix_fmt_out="yuv420p", fps=fps,
            quality=None, codec="libx264", macro_block_size=16, ffmpeg_log_level="error",
            output_params=["-threads", "1", "-preset", preset, "-crf", str(int(crf))])
        self._gen.send(None)  # starts ffmpeg

    def prepare(self, rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The buffer :meth:`write` takes for an RGB frame, shape (H, W, 3); thread-safe (call it on workers).

        Returns
        -------
        frame : ndarray, uint8
            I420 planes, shape (3 H / 2, W), or the RGB frame itself for odd sizes.
        """
        h, w = rgb.shape[:2]
        if (w, h) != self.size:
            raise ValueError(f"frame of {w}x{h} px in a {self.size[0]}x{self.size[1]} video")
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420) if self.i420 else np.ascontiguousarray(rgb)

    def write(self, frame: NDArray[np.uint8]) -> None:
        """Append one frame returned by :meth:`prepare`."""
        self._gen.send(frame)

    def close(self) -> None:
        """Flush and wait for ffmpeg."""
        self._gen.close()
