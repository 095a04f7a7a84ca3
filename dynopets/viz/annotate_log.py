"""Rerun recording and MP4 of an annotated session (one ``frame`` timeline).

Shows RGB with the reprojected box and axes of every source (raw, refined, rel,
fused, and ground truth where it exists), depth and mask, the 3D trajectories of
all sources in the camera frame, residual time series and the flagged frames.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from dynopets.session.loader import Session, as_session
from dynopets.session.prefetch import prefetched
from dynopets.viz.overlay import SOURCE_COLORS, overlay_frame
from dynopets.viz.rr import open_recording, set_frame, trajectory, transform


def _progress(total: int, what: str, enabled: bool):
    if not enabled:
        return None, None
    from rich.progress import Progress

    bar = Progress(transient=True)
    bar.start()
    return bar, bar.add_task(what, total=total)


def write_diagnostics(
    session: str | os.PathLike | Session,
    rrd: str | os.PathLike | None,
    mp4: str | os.PathLike | None,
    sources: dict[str, NDArray[np.float64]],
    box_size: NDArray[np.float64],
    flags: list[str],
    series: dict[str, NDArray[np.float64]] | None = None,
    every_nth: int = 1,
    jpeg_quality: int = 85,
    video_preset: str = "ultrafast",
    video_crf: int = 20,
    progress: bool = False,
) -> None:
    """Write the rerun recording and/or the MP4 overlay in one pass over the frames.

    Each frame is decoded and its overlay drawn once; the MP4 encoder (an ffmpeg child process)
    runs in parallel with the Python work. Both files appear atomically (written under a
    temporary name, renamed at the end, removed on failure).

    Parameters
    ----------
    session : path or Session
        Session folder, or an open session (e.g. with a frame cache).
    rrd, mp4 : path or None
        ``.rrd`` / ``.mp4`` to write; None = skip.
    sources : dict
        Source name -> ``T_o2c`` per frame, shape (N, 4, 4), NaN = none.
    box_size : ndarray, shape (3,)
        Tight canonical box (m).
    flags : list of str, length N
        Per-frame decision label (e.g. fusion level, or "" when reliable).
    series : dict, optional
        Name -> per-frame values, shape (N,) (residuals, jitter, ...), rerun only.
    every_nth : int
        Log the images of every n-th frame to rerun (poses and series always; the MP4 has all frames).
    jpeg_quality : int
        Of the rerun overlay images.
    video_preset : str
        x264 preset of the MP4 (``ultrafast`` ... ``veryslow``).
    video_crf : int
        x264 constant rate factor of the MP4 (0-51, lower = better and larger).
    """
    s = as_session(session)
    series = series or {}
    tmp_r = tmp_v = rec = writer = None
    if rrd is not None:
        rrd = Path(rrd)
        tmp_r = rrd.with_name(f".{rrd.name}.partial")
        rec = open_recording(f"{s.name}-annotation", tmp_r)
        _log_static(rec, s, sources)
    if mp4 is not None:
        import imageio.v2 as imageio

        mp4 = Path(mp4)
        tmp_v = mp4.with_name(f".{mp4.stem}.partial.mp4")
        writer = imageio.get_writer(str(tmp_v), fps=s.meta.sensor.fps, codec="libx264", quality=None, macro_block_size=16,
                                    ffmpeg_params=["-threads", "1", "-preset", video_preset, "-crf", str(int(video_crf))],
                                    ffmpeg_log_level="error")
    bar, task = _progress(s.n_frames, f"diagnostics {s.name}", progress)
    ok = False
    try:
        def load(i: int) -> tuple:
            """The images frame ``i`` needs (decoded ahead, on a second thread)."""
            want_img = rec is not None and i % every_nth == 0
            rgb = s.rgb(i) if writer is not None or want_img else None
            return want_img, rgb, s.mask(i) if want_img else None, s.depth_raw(i) if want_img else None

        for i, (want_img, rgb, mask, depth) in prefetched(load, range(s.n_frames)):
            img = None
            if rgb is not None:
                img = overlay_frame(rgb, {k: T[i] for k, T in sources.items()}, s.K_rgb, box_size,
                                    label=f"frame {int(s.frame_ids[i])} {flags[i]}")
            if rec is not None:
                _log_frame(rec, s, i, sources, series, flags, img if want_img else None, jpeg_quality, mask, depth)
            if writer is not None:
                writer.append_data(img)
            if bar is not None:
                bar.advance(task)
        ok = True
    finally:
        if bar is not None:
            bar.stop()
        if rec is not None:
            rec.flush()
            rec.disconnect()
        if writer is not None:
            writer.close()
        for tmp, final in ((tmp_r, rrd), (tmp_v, mp4)):
            if tmp is None:
                continue
            if ok:
                os.replace(tmp, final)
            elif Path(tmp).exists():
                Path(tmp).unlink()


def _log_static(rec, s: Session, sources: dict[str, NDArray[np.float64]]) -> None:
    rec.log("camera", rr.ViewCoordinates.RDF, static=True)
    sen = s.meta.sensor
    rec.log("camera/rgb", rr.Pinhole(image_from_camera=s.K_rgb, resolution=[sen.rgb.width, sen.rgb.height], image_plane_distance=0.1), static=True)
    for name, T in sources.items():
        rec.log(f"camera/trajectories/{name}", trajectory(T, SOURCE_COLORS.get(name, (200, 200, 200))), static=True)


def _log_frame(rec, s: Session, i: int, sources: dict, series: dict, flags: list[str], img, jpeg_quality: int,
               mask: NDArray[np.bool_] | None, depth_raw: NDArray[np.uint16] | None) -> None:
    set_frame(rec, int(s.frame_ids[i]), float(s.timestamps[i]))
    for name, T in sources.items():
        if np.isfinite(T[i]).all():
            rec.log(f"camera/objects/{name}", transform(T[i]))
    for name, v in series.items():
        if np.isfinite(v[i]):
            rec.log(f"series/{name}", rr.Scalars([float(v[i])]))
    if flags[i]:
        rec.log("flags", rr.TextLog(f"frame {int(s.frame_ids[i])}: {flags[i]}", level="WARN"))
        rec.log("series/flagged", rr.Scalars([1.0]))
    if img is not None:
        rec.log("camera/rgb/overlay", rr.Image(img).compress(jpeg_quality=jpeg_quality))
        if mask is not None:
            rec.log("camera/rgb/mask", rr.SegmentationImage(mask.astype(np.uint8)))
        # raw uint16 depth with its scale: half the bytes of float metres
        rec.log("depth", rr.DepthImage(depth_raw, meter=1.0 / s.meta.sensor.depth_scale_m))
