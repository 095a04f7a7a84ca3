"""Rerun recording and MP4 of an annotated session (one ``frame`` timeline).

Shows RGB with the reprojected box and axes of every source (raw, refined, rel,
fused, and ground truth where it exists), depth and mask, the 3D trajectories of
all sources in the camera frame, residual time series and the flagged frames.

In the recording the boxes and axes are line strips of their own (``camera/rgb/boxes/<source>``,
``camera/rgb/axes/fused``) over the session's RGB (``camera/rgb/image``), so each source can be
shown or hidden in the viewer; a JPEG frame goes in as the file's own bytes (no decoding or
re-encoding). The MP4 has them drawn into the pixels (:func:`dynopets.viz.overlay.overlay_frame`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import rerun as rr
from numpy.typing import NDArray

from dynopets.session.loader import Session, as_session
from dynopets.session.prefetch import prefetched
from dynopets.viz.overlay import AXIS_COLORS, AXIS_PAIRS, EDGES, SOURCE_COLORS, axis_points, box_corners, overlay_frame
from dynopets.geometry.quat import matrix_to_quat_xyzw
from dynopets.viz.rr import open_recording, rgb_image, set_frame, trajectory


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

    For the MP4 each frame is decoded and its overlay drawn once, on two worker threads; the encoder
    (an ffmpeg child process) runs in parallel with the Python work. Poses, boxes, series and flags of
    all frames go to rerun as columns (one message per entity); its images are the session's JPEG
    bytes (other formats: decoded and JPEG-encoded). Both files appear atomically (written under a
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
        Of the rerun images of sessions whose RGB is not JPEG.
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
        from dynopets.viz.video import VideoWriter

        mp4 = Path(mp4)
        tmp_v = mp4.with_name(f".{mp4.stem}.partial.mp4")
        sen = s.meta.sensor
        writer = VideoWriter(tmp_v, (sen.rgb.width, sen.rgb.height), sen.fps, video_preset, video_crf)
    bar, task = _progress(s.n_frames, f"diagnostics {s.name}", progress)
    ok = False
    try:
        if rec is not None:  # every per-frame pose, box, series value and flag in one columnar message per entity
            _log_columns(rec, s, sources, series, flags)
            _log_boxes(rec, s, sources, box_size)

        def load(i: int) -> tuple:
            """Frame ``i``'s MP4 overlay (drawn, as I420), and its rerun image, mask and depth; on a worker thread."""
            want_img = rec is not None and i % every_nth == 0
            video = jpeg = rgb = None
            if writer is not None:
                rgb = s.rgb(i)
                img = overlay_frame(rgb, {k: T[i] for k, T in sources.items()}, s.K_rgb, box_size,
                                    label=f"frame {int(s.frame_ids[i])} {flags[i]}")
                video = writer.prepare(img)  # I420 for the encoder
            if not want_img:
                return video, None, None, None
            jpeg = rgb_image(s, i, rgb, jpeg_quality)
            # the archetypes' arrow conversion happens here, off the logging thread
            mask = s.mask(i)
            seg = None if mask is None else rr.SegmentationImage(mask.astype(np.uint8))
            return video, jpeg, seg, _depth_archetype(s, i)

        # two threads decode, draw and encode (OpenCV and Pillow release the GIL) while this one logs and
        # feeds the encoder; results come in frame order, so the files do not depend on the threads
        for i, (video, jpeg, seg, depth) in prefetched(load, range(s.n_frames), ahead=6, workers=2):
            if jpeg is not None:
                _log_images(rec, s, i, jpeg, seg, depth)
            if writer is not None:
                writer.write(video)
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


#: line widths of the boxes in the recording (UI points; the fused box and axes bolder, as in the MP4)
_BOX_RADIUS, _FUSED_RADIUS = -0.75, -1.25


def _log_static(rec, s: Session, sources: dict[str, NDArray[np.float64]]) -> None:
    rec.log("camera", rr.ViewCoordinates.RDF, static=True)
    sen = s.meta.sensor
    rec.log("camera/rgb", rr.Pinhole(image_from_camera=s.K_rgb, resolution=[sen.rgb.width, sen.rgb.height], image_plane_distance=0.1), static=True)
    for name, T in sources.items():
        col = SOURCE_COLORS.get(name, (200, 200, 200))
        rec.log(f"camera/trajectories/{name}", trajectory(T, col), static=True)
        # the style of the per-frame strips (one color and width for all of them)
        rec.log(f"camera/rgb/boxes/{name}", rr.LineStrips2D.from_fields(
            colors=[col], radii=[_FUSED_RADIUS if name == "fused" else _BOX_RADIUS]), static=True)
    if "fused" in sources:
        rec.log("camera/rgb/axes/fused", rr.LineStrips2D.from_fields(colors=AXIS_COLORS, radii=[_FUSED_RADIUS]), static=True)


def box_strips(T_o2c: NDArray[np.float64], K: NDArray[np.float64], size: NDArray[np.float64],
               axes: bool = False) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """The reprojected box (or axes) of every frame as 2-point line strips, for one rerun column.

    The same projection as the MP4's :func:`dynopets.viz.overlay.draw_pose` (without its rounding
    to whole pixels); a frame whose pose is not finite, or has a point behind the camera, has none.

    Parameters
    ----------
    T_o2c : ndarray, shape (N, 4, 4)
    K : ndarray, shape (3, 3)
    size : ndarray, shape (3,)
        Box edge lengths (m).
    axes : bool
        The object's x, y, z axes (half the largest edge long) instead of the 12 box edges.

    Returns
    -------
    strips : ndarray, shape (S, 2, 2), float32
        Pixel end points, frames in order.
    counts : ndarray, shape (N,)
        Strips per frame (12 or 3, or 0).
    """
    T = np.asarray(T_o2c, np.float64)
    pts, pairs = (axis_points(size), AXIS_PAIRS) if axes else (box_corners(size), EDGES)
    P = np.einsum("nij,mj->nmi", T[:, :3, :3], pts) + T[:, None, :3, 3]  # (N, M, 3) camera frame
    with np.errstate(invalid="ignore", divide="ignore"):
        uv = np.einsum("ij,nmj->nmi", K, P)[..., :2] / P[..., 2:3]
        ok = np.isfinite(uv).all(axis=(1, 2)) & (P[..., 2] > 1e-6).all(axis=1)
    idx = np.array(pairs)
    strips = uv[ok][:, idx].reshape(-1, 2, 2).astype(np.float32)
    return strips, np.where(ok, len(pairs), 0).astype(np.int64)


def _log_boxes(rec, s: Session, sources: dict[str, NDArray[np.float64]], box_size: NDArray[np.float64]) -> None:
    """Every source's box per frame (and the fused axes) as line strips over the RGB, one column each; a frame
    without a pose has an empty list, so the viewer does not keep showing the previous frame's box there."""
    index = _time_columns(s, np.arange(s.n_frames))
    columns = [(f"camera/rgb/boxes/{name}", T, False) for name, T in sources.items()]
    if "fused" in sources:
        columns.append(("camera/rgb/axes/fused", sources["fused"], True))
    for entity, T, axes in columns:
        strips, counts = box_strips(T, s.K_rgb, box_size, axes=axes)
        rec.send_columns(entity, indexes=index, columns=rr.LineStrips2D.columns(strips=strips).partition(counts))


def _time_columns(s: Session, rows: NDArray[np.int64]) -> list:
    return [rr.TimeColumn("frame", sequence=s.frame_ids[rows].astype(np.int64)),
            rr.TimeColumn("device_time", duration=s.timestamps[rows].astype(np.float64))]


def _log_columns(rec, s: Session, sources: dict, series: dict, flags: list[str]) -> None:
    """Poses (``camera/objects/<source>``, finite frames only), series and flags of all frames, as columns."""
    for name, T in sources.items():
        rows = np.flatnonzero(np.isfinite(T).all(axis=(1, 2)))
        if len(rows):
            rec.send_columns(f"camera/objects/{name}", indexes=_time_columns(s, rows),
                             columns=rr.Transform3D.columns(translation=T[rows, :3, 3], quaternion=matrix_to_quat_xyzw(T[rows, :3, :3])))
    for name, v in series.items():
        rows = np.flatnonzero(np.isfinite(v))
        if len(rows):
            rec.send_columns(f"series/{name}", indexes=_time_columns(s, rows), columns=rr.Scalars.columns(scalars=v[rows].astype(np.float64)))
    rows = np.array([i for i, f in enumerate(flags) if f], dtype=np.int64)
    if len(rows):
        rec.send_columns("flags", indexes=_time_columns(s, rows),
                         columns=rr.TextLog.columns(text=[f"frame {int(s.frame_ids[i])}: {flags[i]}" for i in rows], level=["WARN"] * len(rows)))
        rec.send_columns("series/flagged", indexes=_time_columns(s, rows), columns=rr.Scalars.columns(scalars=np.ones(len(rows))))


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _depth_archetype(s: Session, i: int):
    """Frame ``i``'s raw depth for rerun: the session's own 16-bit PNG as it is (no decoding, no
    re-encoding; 135 KB a frame at 640x480 against 614 KB raw), else the decoded uint16 image."""
    meter = 1.0 / s.meta.sensor.depth_scale_m  # native units per metre
    blob = s.depth_path(i).read_bytes()
    if blob.startswith(_PNG_SIGNATURE):
        return rr.EncodedDepthImage(blob=blob, media_type=rr.components.MediaType.PNG, meter=meter)
    return rr.DepthImage(s.depth_raw(i), meter=meter)


def _log_images(rec, s: Session, i: int, jpeg, seg, depth) -> None:
    """Frame ``i``'s RGB, mask (None: the session has none) and depth (archetypes built by the worker threads)."""
    set_frame(rec, int(s.frame_ids[i]), float(s.timestamps[i]))
    rec.log("camera/rgb/image", jpeg)
    if seg is not None:
        rec.log("camera/rgb/mask", seg)
    rec.log("depth", depth)
